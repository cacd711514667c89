//! HILP (Park et al., 2024, "Foundation Policies with Hilbert Representations"), goal-conditioned
//! variant, as its reference code defines it (seohongpark/HILP `hilp_gcrl/src/agents/hilp.py`):
//! the temporal-distance representation phi and the skill policy learn together, in one update
//! on one batch. No decoder, no dynamics, no rollouts: what TempDATA adds to HILP.
//!
//! It shares TempDATA's networks and losses: the phi value loss (the expectile double-V toward
//! the shortest-path distance, without the transition-level term), and the skill value, twin
//! critics and AWR actor on the intrinsic reward (phi(s′) − phi(s))·z with phi held constant.
//! Both losses are summed into one Adam step over every network, and both target copies (phi and
//! the critics) are averaged toward the parameters from before the step, as the reference does.
//! Skills are fresh unit vectors every update (HILP's fixed master branch). Acting is TempDATA's:
//! the skill w* = (phi(g) − phi(s)) / ‖phi(g) − phi(s)‖.

pub mod config;

use std::path::Path;
use std::sync::Arc;

use candle_core::Device;

use super::config::{HilpConfig, RunSettings, TempdataConfig};
use super::tempdata::losses::{policy_loss, repr_loss, Batch};
use super::tempdata::networks::{NetworkSpec, Networks};
use super::tempdata::random_unit_rows;
use super::{to_matrix, to_tensor, Agent, Metrics};
use crate::data::{sample_goal_batch, Dataset, Matrix};
use crate::nn::{ParamStore, Taped, Trainable};
use crate::rng;

/// The HILP agent.
pub struct Hilp {
    /// HILP's values in the shape of the shared losses ([`super::config::HilpConfig::as_tempdata`]).
    cfg: TempdataConfig,
    seed: u64,
    steps: u64,
    batch_size: usize,
    tau: f64,
    data: Arc<Dataset>,
    device: Device,
    params: Trainable,
    nets: Networks,
}

impl Hilp {
    /// HILP on the run's settings and `[hilp]`.
    pub fn new(
        run: &RunSettings,
        cfg: &HilpConfig,
        data: Arc<Dataset>,
        device: &Device,
    ) -> candle_core::Result<Hilp> {
        if run.encoder.is_some() {
            return Err(candle_core::Error::Msg(
                "hilp supports state observations only (encoder = \"none\")".into(),
            ));
        }
        let mut store = ParamStore::new(device.clone(), run.seed);
        let nets = Networks::new(
            &mut store,
            &NetworkSpec::hilp(run, cfg),
            data.obs_dim(),
            data.act_dim(),
            None,
            None,
        )?;
        let params = Trainable::new(store, ["phi0", "phi1", "critic0", "critic1"], run.lr)?;
        Ok(Hilp {
            cfg: cfg.as_tempdata(),
            seed: run.seed,
            steps: run.steps,
            batch_size: run.batch_size,
            tau: run.tau,
            data,
            device: device.clone(),
            params,
            nets,
        })
    }
}

impl Agent for Hilp {
    fn total_steps(&self) -> u64 {
        self.steps
    }

    fn phase(&self, _step: u64) -> &'static str {
        "policy"
    }

    fn train_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let b = sample_goal_batch(
            &self.data,
            &self.cfg.goals,
            0.0,
            self.batch_size,
            &mut rng::stream(self.seed, "batch", step),
        );
        let dev = &self.device;
        let batch = Batch {
            s: to_tensor(&b.observations, dev)?,
            a: to_tensor(&b.actions, dev)?,
            s2: to_tensor(&b.next_observations, dev)?,
        };
        let g = to_tensor(&b.goals, dev)?;
        let mut taped = Taped::default();
        let (repr, mut metrics) = repr_loss(
            &self.nets,
            &self.params.target,
            &self.cfg,
            (&batch.s, &batch.s2, &g),
            &b.success,
            dev,
            &mut taped,
        )?;
        let z = random_unit_rows(
            &mut rng::stream(self.seed, "skills", step),
            b.indices.len(),
            self.cfg.skill_dim,
            dev,
        )?;
        let (policy, policy_metrics) = policy_loss(
            &self.nets,
            &self.params.target,
            &self.cfg,
            &batch,
            &z,
            None, // phi trains beside the policy
            dev,
            &mut taped,
        )?;
        metrics.extend(policy_metrics);
        let grads = taped.backward(&(repr + policy)?)?;
        // The reference averages the targets toward the parameters before this update.
        self.params.polyak(self.tau)?;
        self.params.step(&grads)?;
        Ok(metrics)
    }

    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        let s = to_tensor(obs, &self.device)?;
        to_matrix(&self.nets.act_toward(&s, &to_tensor(goals, &self.device)?)?)
    }

    fn distance(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        let s = to_tensor(obs, &self.device)?;
        let d = self
            .nets
            .latent_distance(&s, &to_tensor(goals, &self.device)?)?;
        Ok(Some(d.to_vec1::<f32>()?))
    }

    fn skill_policy(&self) -> Option<super::SkillPolicy<'_>> {
        Some(super::SkillPolicy {
            nets: &self.nets,
            device: &self.device,
        })
    }

    fn save(&self, dir: &Path) -> candle_core::Result<()> {
        self.params.save(dir)
    }

    fn load(&mut self, dir: &Path) -> candle_core::Result<()> {
        self.params.load(dir)
    }

    fn num_params(&self) -> usize {
        self.params.size()
    }
}
