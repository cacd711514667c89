//! Agents: TempDATA, HILP, HIQL, MOPO and the flat goal-conditioned baselines (GC-IQL, GCBC), behind one trait so
//! that `--agent` is the only difference in a comparison. Each agent owns its networks, its
//! optimisers and its view of the dataset, draws every batch from a per-step random stream, and
//! saves everything a resumed run needs.

pub mod config;
mod flat;
mod hilp;
mod hiql;
mod losses;
mod mopo;
pub mod presets;
pub mod rules;
pub mod tempdata;

use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};

pub use config::{AgentKind, TrainConfig};
pub use flat::FlatAgent;
pub use hilp::Hilp;
pub use hiql::Hiql;
pub use mopo::Mopo;
pub use tempdata::TempData;

use crate::data::{Dataset, Matrix};

/// Named scalar results of one update (`value/loss`, `actor/adv_mean`, ...).
pub type Metrics = Vec<(String, f64)>;

/// A trainable goal-conditioned agent.
pub trait Agent: Send {
    /// The total number of updates of a full run (all phases).
    fn total_steps(&self) -> u64;

    /// The phase that update `step` belongs to (`repr`, `model`, `policy`).
    fn phase(&self, step: u64) -> &'static str;

    /// Performs update number `step` (0-based). Batches and noise come from per-step streams of
    /// the run seed, so the result depends only on the seed, the step and the current weights.
    fn train_step(&mut self, step: u64) -> candle_core::Result<Metrics>;

    /// [`Agent::train_step`] for a step whose metrics are not logged (the training loop logs one
    /// step in `log_interval`, and reads the others only to stop on a non-finite value). The
    /// update is the same; an agent may leave out the metrics that are diagnostics only.
    fn train_step_unlogged(&mut self, step: u64) -> candle_core::Result<Metrics> {
        self.train_step(step)
    }

    /// Deterministic actions (temperature 0), clipped to [−1, 1].
    ///
    /// # Shapes
    /// `obs: (batch, obs_dim)`, `goals: (batch, obs_dim)` → `(batch, act_dim)`.
    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix>;

    /// The learned distance from each observation to its goal, or `None` for agents that learn
    /// none (GCBC). TempDATA and HILP: `||phi(s) − phi(g)||` (mean over the ensemble); GC-IQL: `−V(s, g)`
    /// and HIQL: `−V(s, ψ(g, s))` (mean over the ensemble), the discounted steps-to-go.
    ///
    /// # Shapes
    /// `obs: (batch, obs_dim)`, `goals: (batch, obs_dim)` → `batch` values.
    fn distance(&self, _obs: &Matrix, _goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        Ok(None)
    }

    /// The skill policy of an agent that acts along directions in phi's space (TempDATA's skill
    /// policy, HILP), which test-time planning steers; `None` for the others.
    fn skill_policy(&self) -> Option<SkillPolicy<'_>> {
        None
    }

    /// Writes weights, optimiser state and any buffers into `dir`.
    fn save(&self, dir: &Path) -> candle_core::Result<()>;

    /// Restores what [`Agent::save`] wrote.
    fn load(&mut self, dir: &Path) -> candle_core::Result<()>;

    /// Number of trainable parameters.
    fn num_params(&self) -> usize;
}

/// A policy conditioned on skills, unit directions in the space of phi (phi member 0, the one
/// the reference's evaluation steers by): the part of TempDATA and HILP that test-time planning
/// drives (`eval::plan`).
pub struct SkillPolicy<'a> {
    nets: &'a tempdata::networks::Networks,
    device: &'a Device,
}

impl SkillPolicy<'_> {
    /// Whether the networks read images (then planning would embed renders, not states).
    pub fn reads_pixels(&self) -> bool {
        self.nets.pixels()
    }

    /// phi(s) of each observation.
    ///
    /// # Shapes
    /// `obs: (batch, obs_dim)` → `(batch, skill_dim)`.
    pub fn embed(&self, obs: &Matrix) -> candle_core::Result<Matrix> {
        to_matrix(&self.nets.phi_frozen(0, &to_tensor(obs, self.device)?)?)
    }

    /// Deterministic actions along `skills`, clipped to [−1, 1].
    ///
    /// # Shapes
    /// `obs: (batch, obs_dim)`, `skills: (batch, skill_dim)` → `(batch, act_dim)`.
    pub fn act_along(&self, obs: &Matrix, skills: &Matrix) -> candle_core::Result<Matrix> {
        let s = to_tensor(obs, self.device)?;
        to_matrix(&self.nets.act_along(&s, &to_tensor(skills, self.device)?)?)
    }
}

/// Builds the agent that `cfg.agent` names.
pub fn build(
    cfg: &TrainConfig,
    data: Arc<Dataset>,
    device: &Device,
) -> candle_core::Result<Box<dyn Agent>> {
    let run = cfg.run_settings();
    Ok(match cfg.agent {
        AgentKind::Tempdata => Box::new(TempData::new(
            &run,
            &cfg.tempdata,
            &cfg.gciql,
            data,
            device,
        )?),
        AgentKind::Gciql | AgentKind::Gcbc => {
            Box::new(FlatAgent::new(cfg.agent, &run, &cfg.gciql, data, device)?)
        }
        AgentKind::Hiql => Box::new(Hiql::new(&run, &cfg.hiql, data, device)?),
        AgentKind::Hilp => Box::new(Hilp::new(&run, &cfg.hilp, data, device)?),
        AgentKind::Mopo => Box::new(Mopo::new(&run, &cfg.mopo, &cfg.gciql, data, device)?),
    })
}

/// Writes the online weights (`params.safetensors`) and the target copies
/// (`target.safetensors`) of a checkpoint into `dir`; each agent adds its optimiser state.
pub(crate) fn save_weights(
    dir: &Path,
    store: &crate::nn::ParamStore,
    target: &std::collections::HashMap<String, Tensor>,
) -> candle_core::Result<()> {
    store.save(&dir.join("params.safetensors"))?;
    candle_core::safetensors::save(target, dir.join("target.safetensors"))
}

/// Restores what [`save_weights`] wrote.
pub(crate) fn load_weights(
    dir: &Path,
    store: &crate::nn::ParamStore,
    target: &mut std::collections::HashMap<String, Tensor>,
    device: &Device,
) -> candle_core::Result<()> {
    store.load(&dir.join("params.safetensors"))?;
    crate::nn::load_targets(target, &dir.join("target.safetensors"), device)
}

/// A host matrix as a `(rows, cols)` tensor.
pub(crate) fn to_tensor(m: &Matrix, device: &Device) -> candle_core::Result<Tensor> {
    Tensor::from_slice(&m.data, (m.rows, m.cols), device)
}

/// A `(rows, cols)` tensor back to a host matrix.
pub(crate) fn to_matrix(t: &Tensor) -> candle_core::Result<Matrix> {
    let (rows, cols) = t.dims2()?;
    Ok(Matrix::new(rows, cols, t.flatten_all()?.to_vec1::<f32>()?))
}

/// A scalar tensor as f64 (for metrics).
pub(crate) fn scalar(t: &Tensor) -> candle_core::Result<f64> {
    Ok(t.to_scalar::<f32>()? as f64)
}

/// The error for a pixel encoder configured on a dataset without rendered observations.
pub(crate) fn missing_pixels(kind: crate::nn::EncoderKind) -> candle_core::Error {
    candle_core::Error::Msg(format!("encoder {kind:?} needs rendered observations, and the dataset has no `pixels`: render them with `tempdata dataset render`"))
}
