//! Goal-conditioned environments behind one trait.
//!
//! Every environment re-creates a D4RL benchmark from the published facts (observation layout,
//! action bounds, goals, success rule, episode length), so real D4RL files train and evaluate
//! against it. Environments are made by name through [`EnvFactory`], which compiles the MuJoCo
//! model once and hands out any number of instances (one per worker thread).

pub mod antmaze;
pub mod kitchen;
pub mod layouts;
pub mod maze;
mod pointmaze;

use std::sync::Arc;

pub use antmaze::{AntMaze, AntMazeVariant};
pub use maze::{Cell, Grid, Maze, MazeFrame};
pub use pointmaze::{PointMaze, PointMazeVariant};

use crate::sim::{Model, SimError, SimState};

/// Static facts about an environment.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvSpec {
    /// Registry name, e.g. `antmaze-medium`.
    pub name: String,
    /// The D4RL environment id it reproduces.
    pub d4rl_id: String,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// Per-dimension action bounds; actions outside are clipped.
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    /// Time limit of one evaluation episode, in env steps.
    pub max_episode_steps: usize,
    /// Distance to the goal (x-y, world units) within which the episode counts as a success.
    pub success_radius: f64,
    /// Whether the episode ends on success (AntMaze, as in D4RL) or runs to the limit (maze2d).
    pub terminate_on_success: bool,
    /// Seconds of simulated time per env step.
    pub control_dt: f64,
}

/// What one env step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub obs: Vec<f32>,
    /// The D4RL sparse reward: 1 on success, else 0.
    pub reward: f32,
    /// Within `success_radius` of the goal after this step.
    pub success: bool,
    /// x-y distance to the goal after this step.
    pub distance: f64,
    /// The episode ended by the task (success with `terminate_on_success`).
    pub terminated: bool,
    /// The episode hit `max_episode_steps`.
    pub truncated: bool,
}

/// Errors of environment construction and stepping.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("unknown environment {name:?}; known: {}", known.join(", "))]
    Unknown { name: String, known: Vec<String> },
    #[error("action has {got} dimensions, {env} takes {expected}")]
    ActionShape { env: String, expected: usize, got: usize },
    #[error("action[{index}] is {value}: NaN or infinite actions are not simulated")]
    NonFiniteAction { index: usize, value: f32 },
    #[error("{env}: step() called before reset()")]
    NotReset { env: String },
    #[error("{env}: observation has {got} values, at least {expected} (qpos then qvel) are needed")]
    ObsShape { env: String, expected: usize, got: usize },
    #[error("{env}: goal {goal:?} is outside the maze or inside a wall")]
    BadGoal { env: String, goal: [f64; 2] },
    #[error("controller failed: {why}")]
    Controller { why: String },
    #[error(transparent)]
    Sim(#[from] SimError),
}

/// A goal-conditioned environment. Reset with a seed, then step until `terminated || truncated`.
pub trait Env: Send {
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode. The same seed gives the same start, goal and (with the same actions)
    /// bit-identical trajectory.
    fn reset(&mut self, seed: u64) -> Vec<f32>;

    /// Applies one action (clipped to the bounds; NaN/inf is an error) and advances one env step.
    fn step(&mut self, action: &[f32]) -> Result<Step, EnvError>;

    /// The current observation.
    fn observation(&self) -> Vec<f32>;

    /// The goal's x-y in observation coordinates.
    fn goal_xy(&self) -> [f64; 2];

    /// Moves the goal (e.g. for data collection or custom evaluation goals).
    fn set_goal_xy(&mut self, goal: [f64; 2]) -> Result<(), EnvError>;

    /// The goal as a full observation, built as HIQL/TempDATA do: the goal x-y in front of the
    /// remaining dimensions of `reference` (they use the dataset's first observation), or of the
    /// environment's nominal rest pose when no reference is given.
    fn goal_observation(&self, reference: Option<&[f32]>) -> Vec<f32>;

    /// The robot's current x-y.
    fn position_xy(&self) -> [f64; 2];

    /// Env steps taken in the current episode.
    fn elapsed_steps(&self) -> usize;

    /// Full simulator state (for checkpointing a rollout or branching from it).
    fn sim_state(&self) -> SimState;

    /// Restores a state from [`Env::sim_state`]; the episode step counter is left unchanged.
    fn set_sim_state(&mut self, state: &SimState) -> Result<(), EnvError>;

    /// The maze the robot moves in.
    fn maze(&self) -> &Maze;

    /// The simulator state an observation describes (for replaying or rendering stored data):
    /// the current state with qpos and qvel taken from the observation, which for the maze
    /// families is exactly `[qpos, qvel]`.
    fn state_from_observation(&self, obs: &[f32]) -> Result<SimState, EnvError> {
        let mut s = self.sim_state();
        let (nq, nv) = (s.qpos.len(), s.qvel.len());
        if obs.len() < nq + nv {
            return Err(EnvError::ObsShape { env: self.spec().name.clone(), expected: nq + nv, got: obs.len() });
        }
        s.qpos.iter_mut().zip(&obs[..nq]).for_each(|(q, &o)| *q = o as f64);
        s.qvel.iter_mut().zip(&obs[nq..nq + nv]).for_each(|(q, &o)| *q = o as f64);
        Ok(s)
    }
}

/// Every registered environment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvId {
    Point(PointMazeVariant),
    Ant(AntMazeVariant),
}

impl EnvId {
    /// All environments, in the order `tempdata envs` lists them.
    pub fn all() -> Vec<EnvId> {
        let mut v: Vec<EnvId> = PointMazeVariant::ALL.iter().map(|&p| EnvId::Point(p)).collect();
        v.extend(AntMazeVariant::ALL.iter().map(|&a| EnvId::Ant(a)));
        v
    }

    /// The registry name.
    pub fn name(self) -> &'static str {
        match self {
            EnvId::Point(p) => p.name(),
            EnvId::Ant(a) => a.name(),
        }
    }

    /// Looks a name up. D4RL ids (`antmaze-medium-diverse-v2`, `maze2d-umaze-v1`) are accepted
    /// too: they map to the environment their evaluation uses.
    pub fn parse(name: &str) -> Result<EnvId, EnvError> {
        let lower = name.trim().to_ascii_lowercase();
        let canonical = canonical_name(&lower);
        EnvId::all().into_iter().find(|id| id.name() == canonical).ok_or_else(|| EnvError::Unknown {
            name: name.to_string(),
            known: EnvId::all().iter().map(|id| id.name().to_string()).collect(),
        })
    }
}

/// Strips D4RL dataset suffixes: `antmaze-large-play-v2` → `antmaze-large`,
/// `maze2d-medium-v1` → `pointmaze-medium`.
fn canonical_name(name: &str) -> String {
    let name = name.strip_prefix("maze2d-").map(|rest| format!("pointmaze-{rest}")).unwrap_or(name.to_string());
    let mut parts: Vec<&str> = name.split('-').collect();
    parts.retain(|p| !matches!(*p, "play" | "diverse" | "sparse" | "dense") && !is_version(p));
    parts.join("-")
}

fn is_version(part: &str) -> bool {
    part.len() >= 2 && part.starts_with('v') && part[1..].chars().all(|c| c.is_ascii_digit())
}

/// Compiles an environment's model once and makes instances that share it.
#[derive(Clone)]
pub struct EnvFactory {
    id: EnvId,
    model: Arc<Model>,
    spec: EnvSpec,
}

impl EnvFactory {
    /// Compiles the model of the named environment.
    pub fn new(name: &str) -> Result<EnvFactory, EnvError> {
        Self::from_id(EnvId::parse(name)?)
    }

    pub fn from_id(id: EnvId) -> Result<EnvFactory, EnvError> {
        let (model, spec) = match id {
            EnvId::Point(v) => (PointMaze::compile(v)?, v.spec()),
            EnvId::Ant(v) => (AntMaze::compile(v)?, v.spec()),
        };
        Ok(EnvFactory { id, model: Arc::new(model), spec })
    }

    pub fn id(&self) -> EnvId {
        self.id
    }
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    /// The shared compiled model (for benchmarks and tools that step it directly).
    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    /// A new, independent instance (needs `reset` before `step`).
    pub fn make(&self) -> Result<Box<dyn Env>, EnvError> {
        Ok(match self.id {
            EnvId::Point(v) => Box::new(PointMaze::new(v, self.model.clone())?),
            EnvId::Ant(v) => Box::new(AntMaze::new(v, self.model.clone())?),
        })
    }
}

/// Shorthand: compile and make one instance of the named environment.
pub fn make(name: &str) -> Result<Box<dyn Env>, EnvError> {
    EnvFactory::new(name)?.make()
}

/// Checks an action's length and finiteness and clips it into `[low, high]`.
pub(crate) fn clip_action(spec: &EnvSpec, action: &[f32], out: &mut [f64]) -> Result<(), EnvError> {
    if action.len() != spec.act_dim {
        return Err(EnvError::ActionShape { env: spec.name.clone(), expected: spec.act_dim, got: action.len() });
    }
    for (i, &a) in action.iter().enumerate() {
        if !a.is_finite() {
            return Err(EnvError::NonFiniteAction { index: i, value: a });
        }
        out[i] = a.clamp(spec.action_low[i], spec.action_high[i]) as f64;
    }
    Ok(())
}

/// Euclidean distance between two x-y points.
pub fn xy_distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn d4rl_ids_resolve() {
        assert_eq!(EnvId::parse("antmaze-medium-diverse-v2").unwrap().name(), "antmaze-medium");
        assert_eq!(EnvId::parse("antmaze-ultra-play-v0").unwrap().name(), "antmaze-ultra");
        assert_eq!(EnvId::parse("maze2d-large-v1").unwrap().name(), "pointmaze-large");
        assert_eq!(EnvId::parse("PointMaze-UMaze").unwrap().name(), "pointmaze-umaze");
        let err = EnvId::parse("antmaze-huge").unwrap_err().to_string();
        assert!(err.contains("antmaze-huge") && err.contains("antmaze-umaze"), "{err}");
    }
}
