//! TempDATA (algorithm.md §2–§7): a temporal-distance representation phi, a decoder h and a
//! latent Gaussian dynamics model zeta, and a skill-conditioned IQL + AWR policy trained on the
//! offline data augmented with model rollouts decoded back to states.
//!
//! Training runs three phases in sequence: `repr` (phi), `model` (h and zeta on frozen phi),
//! `policy` (skill value, twin critics, actor; rollouts added on the schedule of
//! [`TempdataConfig`]). At test time the skill toward a goal is
//! w* = (phi(g) − phi(s)) / ‖phi(g) − phi(s)‖.

mod losses;
mod rollout;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor, D};
use rand_distr::{Distribution, StandardNormal};

use super::config::{TempdataConfig, TrainConfig};
use super::{to_matrix, to_tensor, Agent, Metrics};
use crate::data::{sample_goal_batch, Dataset, Matrix, Transitions};
use crate::nn::{load_targets, polyak_update, Adam, AdamConfig, GaussianHead, Mlp, MlpConfig, ParamStore};
use crate::rng;

/// The TempDATA agent.
pub struct TempData {
    cfg: TempdataConfig,
    seed: u64,
    policy_steps: u64,
    batch_size: usize,
    tau: f64,
    data: Arc<Dataset>,
    device: Device,
    store: ParamStore,
    nets: Networks,
    /// Target copies: phi (both members) and the twin critics.
    target: HashMap<String, Tensor>,
    opts: Optimisers,
    /// Decoded model rollouts.
    buffer: Transitions,
}

/// All networks of the agent.
pub(crate) struct Networks {
    /// phi ensemble; member 0 is the representation used downstream.
    pub phi: Vec<Mlp>,
    pub decoder: Mlp,
    pub dynamics: GaussianHead,
    pub skill_value: Mlp,
    pub critics: Vec<Mlp>,
    pub actor: GaussianHead,
}

/// One optimiser per phase, or the reference's single optimiser for everything.
enum Optimisers {
    PerPhase { repr: Adam, model: Adam, policy: Adam },
    Single(Adam),
}

impl Optimisers {
    fn get(&mut self, phase: &str) -> &mut Adam {
        match self {
            Optimisers::Single(a) => a,
            Optimisers::PerPhase { repr, model, policy } => match phase {
                "repr" => repr,
                "model" => model,
                _ => policy,
            },
        }
    }
}

impl TempData {
    pub fn new(cfg: &TrainConfig, data: Arc<Dataset>, device: &Device) -> candle_core::Result<TempData> {
        if let Some(e) = cfg.encoder {
            return Err(candle_core::Error::Msg(format!("TempDATA with a pixel encoder ({e:?}) is not built yet: train gcbc or gciql on pixel benchmarks")));
        }
        let t = &cfg.tempdata;
        let (o, a, z) = (data.obs_dim(), data.act_dim(), t.skill_dim);
        let mut store = ParamStore::new(device.clone(), cfg.seed);
        let phi = (0..2).map(|i| Mlp::new(&mut store, &format!("phi{i}"), MlpConfig::layer_norm(o, &cfg.value_hidden, z))).collect::<candle_core::Result<Vec<_>>>()?;
        let decoder = Mlp::new(&mut store, "decoder", MlpConfig::layer_norm(z, &cfg.value_hidden, o))?;
        let dynamics = GaussianHead::new(&mut store, "dynamics", z + a, &cfg.actor_hidden, z, -5.0)?;
        let skill_value = Mlp::new(&mut store, "skill_value", MlpConfig::layer_norm(o + z, &cfg.value_hidden, 1))?;
        let critics = (0..2).map(|i| Mlp::new(&mut store, &format!("critic{i}"), MlpConfig::layer_norm(o + z + a, &cfg.value_hidden, 1))).collect::<candle_core::Result<Vec<_>>>()?;
        let actor = GaussianHead::new(&mut store, "actor", o + z, &cfg.actor_hidden, a, -5.0)?;
        let mut target = HashMap::new();
        for prefix in ["phi0", "phi1", "critic0", "critic1"] {
            target.extend(store.snapshot(prefix)?);
        }
        let adam = AdamConfig { lr: cfg.lr, ..Default::default() };
        let group = |prefixes: &[&str]| prefixes.iter().flat_map(|p| store.params_under(p)).collect::<Vec<_>>();
        let opts = if t.reference_single_optimizer {
            let mut all = Adam::new(store.params().to_vec(), adam)?;
            all.dense = true;
            Optimisers::Single(all)
        } else {
            Optimisers::PerPhase {
                repr: Adam::new(group(&["phi0", "phi1"]), adam)?,
                model: Adam::new(group(&["decoder", "dynamics"]), adam)?,
                policy: Adam::new(group(&["skill_value", "critic0", "critic1", "actor"]), adam)?,
            }
        };
        Ok(TempData {
            cfg: t.clone(),
            seed: cfg.seed,
            policy_steps: cfg.steps,
            batch_size: cfg.batch_size,
            tau: cfg.tau,
            buffer: Transitions::new(o, a),
            data,
            device: device.clone(),
            store,
            nets: Networks { phi, decoder, dynamics, skill_value, critics, actor },
            target,
            opts,
        })
    }

    fn policy_start(&self) -> u64 {
        self.cfg.repr_steps + self.cfg.model_steps
    }

    /// Global steps at which rollouts are added: policy progress rollout_start,
    /// rollout_start + rollout_every, ... (below 1).
    pub fn rollout_steps(&self) -> Vec<u64> {
        let mut out = Vec::new();
        if self.cfg.rollout_every <= 0.0 || self.cfg.rollout_fraction <= 0.0 {
            return out;
        }
        let mut p = self.cfg.rollout_start;
        while p < 1.0 - 1e-9 {
            out.push(self.policy_start() + (p * self.policy_steps as f64).round() as u64);
            p += self.cfg.rollout_every;
        }
        out
    }

    /// Rollout transitions generated so far.
    pub fn buffer(&self) -> &Transitions {
        &self.buffer
    }

    /// Random unit skills, one per row (fresh each step, or one fixed batch with the
    /// reference's frozen-skills quirk).
    fn skills(&self, step: u64, rows: usize) -> candle_core::Result<Tensor> {
        let stream_step = if self.cfg.reference_frozen_skills { 0 } else { step };
        let mut r = rng::stream(self.seed, "skills", stream_step);
        random_unit_rows(&mut r, rows, self.cfg.skill_dim, &self.device)
    }

    /// phi member 0 of observations.
    pub fn phi(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        self.nets.phi[0].forward(obs)
    }

    fn repr_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let mut r = rng::stream(self.seed, "batch", step);
        let b = sample_goal_batch(&self.data, &self.cfg.goals, 0.0, self.batch_size, &mut r);
        let (loss, metrics) = losses::repr_loss(&self.nets, &self.target, &self.cfg, &b, &self.device)?;
        let grads = loss.backward()?;
        self.opts.get("repr").step(&grads)?;
        polyak_update(&mut self.target, &self.store, self.tau)?;
        Ok(metrics)
    }

    fn model_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let mut r = rng::stream(self.seed, "batch", step);
        let idx: Vec<usize> = (0..self.batch_size).map(|_| rand::Rng::random_range(&mut r, 0..self.data.len())).collect();
        let batch = Transitions::from_dataset(&self.data, &idx);
        let (loss, metrics) = losses::model_loss(&self.nets, &self.cfg, &batch, &self.device)?;
        let grads = loss.backward()?;
        self.opts.get("model").step(&grads)?;
        Ok(metrics)
    }

    fn policy_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        if self.rollout_steps().contains(&step) {
            let n = (self.cfg.rollout_fraction * self.data.len() as f64).round() as usize;
            let new = rollout::generate(self, step, n)?;
            self.buffer.extend(&new);
        }
        let mut r = rng::stream(self.seed, "batch", step);
        let from_buffer = if self.buffer.is_empty() { 0 } else { (self.cfg.rollout_percent * self.batch_size as f64).round() as usize };
        let idx: Vec<usize> = (0..self.batch_size - from_buffer).map(|_| rand::Rng::random_range(&mut r, 0..self.data.len())).collect();
        let mut batch = Transitions::from_dataset(&self.data, &idx);
        if from_buffer > 0 {
            batch.extend(&self.buffer.sample(from_buffer, &mut r));
        }
        let z = self.skills(step, batch.len())?;
        let (loss, mut metrics) = losses::policy_loss(&self.nets, &self.target, &self.cfg, &batch, &z, &self.device)?;
        let grads = loss.backward()?;
        self.opts.get("policy").step(&grads)?;
        polyak_update(&mut self.target, &self.store, self.tau)?;
        metrics.push(("rollout/buffer_size".into(), self.buffer.len() as f64));
        Ok(metrics)
    }
}

/// `rows` random unit vectors of dimension `dim`: n / ‖n‖ with n ~ N(0, I).
pub(crate) fn random_unit_rows(r: &mut rng::Rng, rows: usize, dim: usize, device: &Device) -> candle_core::Result<Tensor> {
    let mut v = Vec::with_capacity(rows * dim);
    for _ in 0..rows {
        let n: Vec<f32> = (0..dim).map(|_| StandardNormal.sample(r)).collect();
        let norm = n.iter().map(|x| x * x).sum::<f32>().sqrt().max(1e-12);
        v.extend(n.iter().map(|x| x / norm));
    }
    Tensor::from_vec(v, (rows, dim), device)
}

impl Agent for TempData {
    fn total_steps(&self) -> u64 {
        self.policy_start() + self.policy_steps
    }

    fn phase(&self, step: u64) -> &'static str {
        if step < self.cfg.repr_steps {
            "repr"
        } else if step < self.policy_start() {
            "model"
        } else {
            "policy"
        }
    }

    fn train_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        match self.phase(step) {
            "repr" => self.repr_step(step),
            "model" => self.model_step(step),
            _ => self.policy_step(step),
        }
    }

    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        let s = to_tensor(obs, &self.device)?;
        let g = to_tensor(goals, &self.device)?;
        let diff = (self.phi(&g)? - self.phi(&s)?)?;
        // The reference divides without an epsilon; a floor keeps s == g from producing NaN.
        let norm = diff.sqr()?.sum_keepdim(D::Minus1)?.sqrt()?.maximum(1e-6)?;
        let w = diff.broadcast_div(&norm)?;
        let x = Tensor::cat(&[&s, &w], D::Minus1)?;
        to_matrix(&self.nets.actor.mean(&x)?.clamp(-1.0, 1.0)?)
    }

    fn distance(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        let s = to_tensor(obs, &self.device)?;
        let g = to_tensor(goals, &self.device)?;
        let members = self
            .nets
            .phi
            .iter()
            .map(|phi| (phi.forward(&s)? - phi.forward(&g)?)?.sqr()?.sum(D::Minus1)?.sqrt())
            .collect::<candle_core::Result<Vec<_>>>()?;
        Ok(Some(Tensor::stack(&members, 0)?.mean(0)?.to_vec1::<f32>()?))
    }

    fn save(&self, dir: &Path) -> candle_core::Result<()> {
        self.store.save(&dir.join("params.safetensors"))?;
        candle_core::safetensors::save(&self.target, dir.join("target.safetensors"))?;
        match &self.opts {
            Optimisers::Single(a) => a.save(&dir.join("optimizer.safetensors"))?,
            Optimisers::PerPhase { repr, model, policy } => {
                repr.save(&dir.join("optimizer_repr.safetensors"))?;
                model.save(&dir.join("optimizer_model.safetensors"))?;
                policy.save(&dir.join("optimizer_policy.safetensors"))?;
            }
        }
        let b = &self.buffer;
        let map: HashMap<String, Tensor> = [
            ("observations", &b.observations),
            ("actions", &b.actions),
            ("next_observations", &b.next_observations),
        ]
        .into_iter()
        .map(|(k, m)| Ok((k.to_string(), Tensor::from_slice(&m.data, m.data.len(), &self.device)?)))
        .collect::<candle_core::Result<_>>()?;
        candle_core::safetensors::save(&map, dir.join("rollouts.safetensors"))
    }

    fn load(&mut self, dir: &Path) -> candle_core::Result<()> {
        self.store.load(&dir.join("params.safetensors"))?;
        load_targets(&mut self.target, &dir.join("target.safetensors"), &self.device)?;
        match &mut self.opts {
            Optimisers::Single(a) => a.load(&dir.join("optimizer.safetensors"))?,
            Optimisers::PerPhase { repr, model, policy } => {
                repr.load(&dir.join("optimizer_repr.safetensors"))?;
                model.load(&dir.join("optimizer_model.safetensors"))?;
                policy.load(&dir.join("optimizer_policy.safetensors"))?;
            }
        }
        let r = candle_core::safetensors::load(dir.join("rollouts.safetensors"), &self.device)?;
        let get = |k: &str, cols: usize| -> candle_core::Result<Matrix> {
            let v = r.get(k).ok_or_else(|| candle_core::Error::Msg(format!("{}: rollouts lack {k}", dir.display())))?.to_vec1::<f32>()?;
            Ok(Matrix::new(v.len() / cols.max(1), cols, v))
        };
        let (o, a) = (self.data.obs_dim(), self.data.act_dim());
        self.buffer = Transitions { observations: get("observations", o)?, actions: get("actions", a)?, next_observations: get("next_observations", o)? };
        Ok(())
    }

    fn num_params(&self) -> usize {
        self.store.size()
    }
}
