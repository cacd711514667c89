//! The kitchen behind the [`Env`] trait, as HIQL/HILP/TempDATA see it (D4RL `d4rl/kitchen/kitchen_envs.py`; HIQL `src/d4rl_utils.py`):
//! observations cut to the 30 robot and object coordinates (the env's goal half is dropped), the
//! goal observation = the dataset's first robot pose with the task's object goals, success = all
//! four task elements done, and the count of elements done reported with every step.

use std::sync::Arc;

use super::kitchen::{Kitchen, KitchenVariant, INIT_QPOS, NQ, NV, ROBOT_DOF, VISUAL_GOAL_ROBOT};
use super::{Env, EnvError, EnvSpec, Step};
use crate::sim::{Model, SimError, SimState};

/// `kitchen-{partial,mixed}` for agents and evaluation.
pub struct KitchenEnv {
    kitchen: Kitchen,
    spec: EnvSpec,
}

impl KitchenEnv {
    pub fn new(variant: KitchenVariant, model: Arc<Model>) -> Result<KitchenEnv, SimError> {
        Ok(KitchenEnv {
            kitchen: Kitchen::new(model, variant)?,
            spec: variant.spec(),
        })
    }

    /// `visual-kitchen-*`: the same env under the pixel benchmark's spec. Its state observations
    /// are what the images are rendered from; its goal state is HILP's fixed robot pose with the
    /// task's object goals.
    pub fn visual(variant: KitchenVariant, model: Arc<Model>) -> Result<KitchenEnv, SimError> {
        Ok(KitchenEnv {
            kitchen: Kitchen::new(model, variant)?,
            spec: variant.visual_spec(),
        })
    }

    /// The full D4RL environment underneath (60-dim observations, scripted-controller access).
    pub fn kitchen(&self) -> &Kitchen {
        &self.kitchen
    }
}

/// The agents' part of a 60-dim kitchen observation.
fn agent_view(mut obs: Vec<f32>) -> Vec<f32> {
    obs.truncate(NQ);
    obs
}

impl Env for KitchenEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        agent_view(self.kitchen.reset(seed))
    }

    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError> {
        let s = self.kitchen.step(action)?;
        Ok(Step {
            obs: agent_view(s.obs),
            reward: s.reward,
            success: s.terminated,
            distance: self.goal_distance(),
            subtasks: Some(s.completed),
            terminated: s.terminated,
            truncated: s.truncated,
        })
    }

    fn observation(&self) -> Vec<f32> {
        agent_view(self.kitchen.observation())
    }

    /// D4RL's reset observation `[30:60]` (zeros but for the task elements' goals) with the robot
    /// part replaced by `reference[..9]` (the dataset's first robot pose), or by the reset pose.
    /// The pixel benchmark ignores `reference`: its goal image shows HILP's fixed robot pose.
    fn goal_observation(&self, reference: Option<&[f32]>) -> Vec<f32> {
        let mut g: Vec<f32> = self
            .kitchen
            .variant()
            .goal_vector()
            .iter()
            .map(|&v| v as f32)
            .collect();
        if self.spec.pixels.is_some() {
            g[..ROBOT_DOF]
                .iter_mut()
                .zip(&VISUAL_GOAL_ROBOT)
                .for_each(|(g, &q)| *g = q as f32);
            return g;
        }
        match reference.filter(|r| r.len() >= ROBOT_DOF) {
            Some(r) => g[..ROBOT_DOF].copy_from_slice(&r[..ROBOT_DOF]),
            None => g[..ROBOT_DOF]
                .iter_mut()
                .zip(&INIT_QPOS)
                .for_each(|(g, &q)| *g = q as f32),
        }
        g
    }

    fn goal_distance(&self) -> f64 {
        self.kitchen
            .variant()
            .task_distance(self.kitchen.observed_qpos())
    }

    fn elapsed_steps(&self) -> usize {
        self.kitchen.elapsed_steps()
    }

    fn sim_state(&self) -> SimState {
        self.kitchen.data().state()
    }

    fn set_sim_state(&mut self, state: &SimState) -> Result<(), EnvError> {
        Ok(self.kitchen.restore(state)?)
    }

    /// D4RL kitchen observations hold qpos only: qvel is zero (as the pixel renderer sets it).
    fn state_from_observation(&self, obs: &[f32]) -> Result<SimState, EnvError> {
        if obs.len() < NQ {
            return Err(EnvError::ObsShape {
                env: self.spec.name.clone(),
                expected: NQ,
                got: obs.len(),
            });
        }
        let mut s = self.sim_state();
        s.qpos
            .iter_mut()
            .zip(&obs[..NQ])
            .for_each(|(q, &o)| *q = o as f64);
        s.qvel = vec![0.0; NV];
        Ok(s)
    }
}
