//! TempDATA (the paper; reference code DongsuLeeTech/TempDATA `src/agents/TempDATA.py`): a temporal-distance representation phi, a decoder h and a
//! latent Gaussian dynamics model zeta, and a skill-conditioned IQL + AWR policy trained on the
//! offline data augmented with model rollouts decoded back to states.
//!
//! Training runs three phases in sequence: `repr` (phi), `model` (h and zeta on frozen phi),
//! `policy` (skill value, twin critics, actor; rollouts added on the schedule of
//! [`TempdataConfig`]). At test time the skill toward a goal is
//! w* = (phi(g) − phi(s)) / ‖phi(g) − phi(s)‖.
//!
//! With `tempdata.policy = "gciql"` (the paper's goal-conditioned variant) the policy phase trains
//! GC-IQL's value and actor instead, on the same augmented data with the goal-based reward
//! ‖phi(s) − phi(g)‖ − ‖phi(s′) − phi(g)‖ (phi frozen; 0 where the goal is the state itself,
//! see [`progress_reward`]); rollouts then follow its actor toward
//! goals drawn as its actor goals are, and acting is its actor's.
//!
//! On pixel benchmarks the networks read images ([`networks`]), the decoder draws them, and the
//! rollout buffer keeps the decoded images as bytes ([`buffer`]). Every batch of every phase
//! takes one random-crop offset per sample with probability `p_aug`, as the reference's
//! `GCDataset` crops every batch it hands out.

mod buffer;
pub mod config;
pub(crate) mod losses;
pub(crate) mod networks;
mod rollout;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};
use rand_distr::{Distribution, StandardNormal};

use super::config::{AgentKind, GcIqlConfig, PolicyLearner, RunSettings, TempdataConfig};
use super::flat::Rewards;
use super::{to_matrix, to_tensor, Agent, FlatAgent, Metrics};
use crate::data::{crop_shifts, sample_goal_batch, Dataset, GoalBatch, Matrix, Shift};
use crate::nn::{polyak_update, Adam, AdamConfig, ImageShape, ParamStore, Taped};
use crate::rng;
use buffer::RolloutBuffer;
use losses::Batch;
use networks::{NetworkSpec, Networks};

/// The checkpoint folder of the goal-conditioned policy learner (its own weights, targets and
/// optimiser, beside TempDATA's).
const GOAL_POLICY_DIR: &str = "goal_policy";

/// The TempDATA agent.
pub struct TempData {
    cfg: TempdataConfig,
    seed: u64,
    policy_steps: u64,
    batch_size: usize,
    tau: f64,
    /// Pixel benchmarks: the probability of a random crop per batch.
    p_aug: f64,
    data: Arc<Dataset>,
    device: Device,
    store: ParamStore,
    nets: Networks,
    /// Target copies: phi (both members) and the twin critics.
    target: HashMap<String, Tensor>,
    opts: Optimisers,
    /// Decoded model rollouts.
    buffer: RolloutBuffer,
    /// The goal-conditioned policy learner and its values (`tempdata.policy = "gciql"`).
    goal_policy: Option<(FlatAgent, GcIqlConfig)>,
    /// phi member 0 of every dataset transition's s and s′, for the skill policy's intrinsic
    /// reward: built at the first policy step, dropped when weights are loaded.
    phi_table: Option<PhiTable>,
}

/// phi member 0 of the dataset's observations and next observations, `(rows, skill_dim)` each.
/// On the CPU a frozen forward's rows do not depend on the rows beside them (once there are
/// enough of them for the GEMM's matrix kernel, see [`phi_table_chunks`]), so a batch's rows read
/// from the table have the bits a forward over the batch gives.
struct PhiTable {
    s: Tensor,
    s2: Tensor,
}

/// Rows per forward while the table is built.
const PHI_TABLE_CHUNK: usize = 4096;

impl PhiTable {
    /// phi of the observations at `idx` (`next`: of their next observations).
    fn rows(&self, idx: &[usize], next: bool) -> candle_core::Result<Tensor> {
        let table = if next { &self.s2 } else { &self.s };
        let idx: Vec<u32> = idx.iter().map(|&i| i as u32).collect();
        let n = idx.len();
        table.index_select(&Tensor::from_vec(idx, n, table.device())?, 0)
    }

    /// phi member 0 of a policy batch's `s` and `s2`, whose first `data.len()` rows are the
    /// dataset transitions `data` (read from the table) and whose remaining rows are rollouts
    /// (computed, in one forward over both).
    fn batch_pairs(
        &self,
        nets: &Networks,
        data: &[usize],
        s: &Tensor,
        s2: &Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let n = data.len();
        let (rows, rows2) = (s.dim(0)?, s2.dim(0)?);
        let extra = rows
            .checked_sub(n)
            .filter(|_| rows == rows2)
            .ok_or_else(|| {
                candle_core::Error::Msg(format!(
                    "phi table: a batch of {rows} and {rows2} rows cannot hold {n} dataset rows"
                ))
            })?;
        let (zs, zs2) = (self.rows(data, false)?, self.rows(data, true)?);
        if extra == 0 {
            return Ok((zs, zs2));
        }
        let both = Tensor::cat(&[s.narrow(0, n, extra)?, s2.narrow(0, n, extra)?], 0)?;
        let computed = nets.phi_frozen(0, &both)?;
        Ok((
            Tensor::cat(&[zs, computed.narrow(0, 0, extra)?], 0)?,
            Tensor::cat(&[zs2, computed.narrow(0, extra, extra)?], 0)?,
        ))
    }
}

/// Row ranges of the table's build: chunks of [`PHI_TABLE_CHUNK`] rows, a short tail merged
/// into the chunk before it (a forward over very few rows can take another GEMM kernel, whose
/// rows need not match a batch's bits).
fn phi_table_chunks(rows: usize) -> Vec<std::ops::Range<usize>> {
    let mut out: Vec<_> = (0..rows)
        .step_by(PHI_TABLE_CHUNK)
        .map(|a| a..(a + PHI_TABLE_CHUNK).min(rows))
        .collect();
    if out.len() > 1 && out.last().is_some_and(|r| r.len() < PHI_TABLE_MIN_TAIL) {
        let tail = out.pop().expect("more than one chunk");
        out.last_mut().expect("more than one chunk").end = tail.end;
    }
    out
}

/// The smallest tail chunk built on its own.
const PHI_TABLE_MIN_TAIL: usize = 64;

/// One optimiser per phase, or the reference's single optimiser for everything. (One value per
/// agent, built once: the variants' size difference costs nothing.)
#[allow(clippy::large_enum_variant)]
enum Optimisers {
    PerPhase {
        repr: Adam,
        model: Adam,
        policy: Adam,
    },
    Single(Adam),
}

impl Optimisers {
    fn get(&mut self, phase: &str) -> &mut Adam {
        match self {
            Optimisers::Single(a) => a,
            Optimisers::PerPhase {
                repr,
                model,
                policy,
            } => match phase {
                "repr" => repr,
                "model" => model,
                _ => policy,
            },
        }
    }
}

impl TempData {
    /// TempDATA on the run's settings and `[tempdata]`, with `[gciql]` for its goal-conditioned
    /// learner (`tempdata.policy = "gciql"`).
    pub fn new(
        run: &RunSettings,
        t: &TempdataConfig,
        gciql: &GcIqlConfig,
        data: Arc<Dataset>,
        device: &Device,
    ) -> candle_core::Result<TempData> {
        let (o, a) = (data.obs_dim(), data.act_dim());
        let mut store = ParamStore::new(device.clone(), run.seed);
        let image = data
            .frames
            .as_ref()
            .filter(|_| run.encoder.is_some())
            .map(|f| ImageShape {
                height: f.pixels.height,
                width: f.pixels.width,
                channels: 3,
            });
        let nets = Networks::new(
            &mut store,
            &NetworkSpec::tempdata(run, t),
            o,
            a,
            image,
            Some(&data),
        )?;
        let mut target = HashMap::new();
        for prefix in ["phi0", "phi1", "critic0", "critic1"] {
            target.extend(store.snapshot(prefix)?);
        }
        let adam = AdamConfig {
            lr: run.lr,
            ..Default::default()
        };
        let group = |prefixes: &[&str]| {
            prefixes
                .iter()
                .flat_map(|p| store.params_under(p))
                .collect::<Vec<_>>()
        };
        let opts = if t.reference_single_optimizer {
            let mut all = Adam::new(store.params().to_vec(), adam)?;
            all.dense = true;
            Optimisers::Single(all)
        } else {
            Optimisers::PerPhase {
                repr: Adam::new(group(&["phi0", "phi1"]), adam)?,
                model: Adam::new(
                    group(&["decoder", "dynamics", "ae_encoder", "model", "model0"]),
                    adam,
                )?,
                policy: Adam::new(group(&["skill_value", "critic0", "critic1", "actor"]), adam)?,
            }
        };
        let goal_policy = match t.policy {
            PolicyLearner::Skill => None,
            PolicyLearner::Gciql => Some((
                FlatAgent::new(AgentKind::Gciql, run, gciql, data.clone(), device)?,
                gciql.clone(),
            )),
        };
        Ok(TempData {
            goal_policy,
            cfg: t.clone(),
            seed: run.seed,
            policy_steps: run.steps,
            batch_size: run.batch_size,
            tau: run.tau,
            p_aug: run.p_aug,
            buffer: RolloutBuffer::new(o, a, image.map(|i| (i.height, i.width))),
            data,
            device: device.clone(),
            store,
            nets,
            target,
            opts,
            phi_table: None,
        })
    }

    /// Builds the phi table on first use, when phi stays fixed through the policy phase: state
    /// observations, and one optimiser per phase (with the reference's single optimiser, phi
    /// keeps moving on its Adam moments). Whether there is a table.
    fn build_phi_table(&mut self) -> candle_core::Result<bool> {
        let fixed = !self.pixels() && matches!(self.opts, Optimisers::PerPhase { .. });
        if !fixed {
            return Ok(false);
        }
        if self.phi_table.is_none() {
            let phi_of = |m: &Matrix| -> candle_core::Result<Tensor> {
                let parts = phi_table_chunks(m.rows)
                    .into_iter()
                    .map(|r| {
                        let rows = &m.data[r.start * m.cols..r.end * m.cols];
                        let x = Tensor::from_slice(rows, (r.len(), m.cols), &self.device)?;
                        self.nets.phi_frozen(0, &x)
                    })
                    .collect::<candle_core::Result<Vec<_>>>()?;
                Tensor::cat(&parts, 0)
            };
            self.phi_table = Some(PhiTable {
                s: phi_of(&self.data.observations)?,
                s2: phi_of(&self.data.next_observations)?,
            });
        }
        Ok(true)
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
    pub fn rollouts(&self) -> usize {
        self.buffer.len()
    }

    /// The rollouts of a state agent.
    pub fn state_rollouts(&self) -> Option<&crate::data::Transitions> {
        match &self.buffer {
            RolloutBuffer::States(t) => Some(t),
            RolloutBuffer::Images { .. } => None,
        }
    }

    /// The rollouts of a pixel agent: every stored image and each transition's rows, and the
    /// actions.
    pub fn image_rollouts(&self) -> Option<(&crate::data::Frames, &Matrix)> {
        match &self.buffer {
            RolloutBuffer::States(_) => None,
            RolloutBuffer::Images { frames, actions } => Some((frames, actions)),
        }
    }

    /// Whether the agent reads images.
    fn pixels(&self) -> bool {
        self.nets.pixels()
    }

    /// The crop offsets of `step`'s batch of `rows` samples (pixels only, with probability p_aug).
    fn shifts(&self, step: u64, rows: usize) -> Option<Vec<Shift>> {
        if !self.pixels() {
            return None;
        }
        crop_shifts(self.p_aug, rows, &mut rng::stream(self.seed, "crop", step))
    }

    /// The observations (or next observations) of dataset transitions `idx`: state rows, or
    /// their images cropped by `shifts`.
    fn observations(&self, idx: &[usize], next: bool, shifts: Option<&[Shift]>) -> Matrix {
        match self.data.frames.as_ref().filter(|_| self.pixels()) {
            Some(f) => f.transition_images(idx, next, shifts),
            None => {
                let m = if next {
                    &self.data.next_observations
                } else {
                    &self.data.observations
                };
                let mut out = Matrix::with_cols(m.cols);
                idx.iter().for_each(|&i| out.push_row(m.row(i)));
                out
            }
        }
    }

    /// Dataset transitions `idx` as a batch of tensors, with rows `extra` appended.
    fn batch(
        &self,
        idx: &[usize],
        shifts: Option<&[Shift]>,
        extra: Option<buffer::Rows>,
    ) -> candle_core::Result<Batch> {
        let mut s = self.observations(idx, false, shifts);
        let mut s2 = self.observations(idx, true, shifts);
        let mut a = Matrix::with_cols(self.data.act_dim());
        idx.iter()
            .for_each(|&i| a.push_row(self.data.actions.row(i)));
        if let Some((es, ea, es2)) = extra {
            s.extend(&es);
            a.extend(&ea);
            s2.extend(&es2);
        }
        let dev = &self.device;
        Ok(Batch {
            s: to_tensor(&s, dev)?,
            a: to_tensor(&a, dev)?,
            s2: to_tensor(&s2, dev)?,
        })
    }

    /// Random unit skills, one per row (fresh each step, or one fixed batch with the
    /// reference's frozen-skills quirk).
    fn skills(&self, step: u64, rows: usize) -> candle_core::Result<Tensor> {
        let stream_step = if self.cfg.reference_frozen_skills {
            0
        } else {
            step
        };
        let mut r = rng::stream(self.seed, "skills", stream_step);
        random_unit_rows(&mut r, rows, self.cfg.skill_dim, &self.device)
    }

    fn repr_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let mut r = rng::stream(self.seed, "batch", step);
        let b = sample_goal_batch(
            &self.data,
            &self.cfg.goal_mix(),
            0.0,
            self.batch_size,
            &mut r,
        );
        let dev = &self.device;
        let (s, s2, g) = if self.pixels() {
            let shifts = self.shifts(step, b.indices.len());
            let sh = shifts.as_deref();
            (
                self.observations(&b.indices, false, sh),
                self.observations(&b.indices, true, sh),
                self.observations(&b.goal_indices, false, sh),
            )
        } else {
            (b.observations, b.next_observations, b.goals)
        };
        let (s, s2, g) = (
            to_tensor(&s, dev)?,
            to_tensor(&s2, dev)?,
            to_tensor(&g, dev)?,
        );
        let mut taped = Taped::default();
        let (loss, metrics) = losses::repr_loss(
            &self.nets,
            &self.target,
            &self.cfg,
            (&s, &s2, &g),
            &b.success,
            dev,
            &mut taped,
        )?;
        let grads = taped.backward(&loss)?;
        self.opts.get("repr").step(&grads)?;
        polyak_update(&mut self.target, &self.store, self.tau)?;
        Ok(metrics)
    }

    /// One model update; with `diagnostics`, also the decoded one-step fidelity metrics.
    fn model_step(&mut self, step: u64, diagnostics: bool) -> candle_core::Result<Metrics> {
        let mut r = rng::stream(self.seed, "batch", step);
        let idx: Vec<usize> = (0..self.batch_size)
            .map(|_| rand::Rng::random_range(&mut r, 0..self.data.len()))
            .collect();
        let batch = self.batch(&idx, self.shifts(step, idx.len()).as_deref(), None)?;
        let mut taped = Taped::default();
        let (loss, metrics) =
            losses::model_loss(&self.nets, &self.cfg, &batch, diagnostics, &mut taped)?;
        let grads = taped.backward(&loss)?;
        self.opts.get("model").step(&grads)?;
        Ok(metrics)
    }

    /// Rows of `step`'s policy batch drawn from the rollout buffer (none while it is empty).
    fn rollout_rows(&self) -> usize {
        if self.buffer.is_empty() {
            0
        } else {
            (self.cfg.rollout_percent * self.batch_size as f64).round() as usize
        }
    }

    /// One rollout addition as the schedule makes it at `step`: `rollout_fraction` × the
    /// dataset's rows, rolled out from dataset states and added to the buffer. Returns the
    /// number of rows added.
    pub fn add_rollouts(&mut self, step: u64) -> candle_core::Result<usize> {
        let n = (self.cfg.rollout_fraction * self.data.len() as f64).round() as usize;
        let new = rollout::generate(self, step, n)?;
        self.buffer.extend(&new);
        Ok(n)
    }

    fn policy_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        if self.rollout_steps().contains(&step) {
            self.add_rollouts(step)?;
        }
        if self.goal_policy.is_some() {
            return self.goal_policy_step(step);
        }
        let mut r = rng::stream(self.seed, "batch", step);
        let from_buffer = self.rollout_rows();
        let idx: Vec<usize> = (0..self.batch_size - from_buffer)
            .map(|_| rand::Rng::random_range(&mut r, 0..self.data.len()))
            .collect();
        let shifts = self.shifts(step, self.batch_size);
        let (data_shifts, buffer_shifts) = match &shifts {
            Some(v) => (Some(&v[..idx.len()]), Some(&v[idx.len()..])),
            None => (None, None),
        };
        let extra =
            (from_buffer > 0).then(|| self.buffer.sample(from_buffer, &mut r, buffer_shifts));
        let batch = self.batch(&idx, data_shifts, extra)?;
        let z = self.skills(step, batch.s.dim(0)?)?;
        let phi_pairs = self.phi_pairs(&idx, &batch)?;
        let mut taped = Taped::default();
        let (loss, mut metrics) = losses::policy_loss(
            &self.nets,
            &self.target,
            &self.cfg,
            &batch,
            &z,
            phi_pairs.as_ref(),
            &self.device,
            &mut taped,
        )?;
        let grads = taped.backward(&loss)?;
        self.opts.get("policy").step(&grads)?;
        polyak_update(&mut self.target, &self.store, self.tau)?;
        metrics.push(("rollout/buffer_size".into(), self.buffer.len() as f64));
        Ok(metrics)
    }
}

impl TempData {
    /// phi member 0 of the batch's [s; s′], the dataset rows (`idx`, first) read from the phi
    /// table and the rollout rows after them computed; `None` without a table.
    fn phi_pairs(&mut self, idx: &[usize], batch: &Batch) -> candle_core::Result<Option<Tensor>> {
        if !self.build_phi_table()? {
            return Ok(None);
        }
        let table = self
            .phi_table
            .as_ref()
            .expect("invariant: build_phi_table built it");
        let (zs, zs2) = table.batch_pairs(&self.nets, idx, &batch.s, &batch.s2)?;
        Ok(Some(Tensor::cat(&[zs, zs2], 0)?))
    }

    /// The goal-conditioned policy update: GC-IQL on data rows relabelled as GC-IQL relabels
    /// them and rollout rows toward random dataset states, each rewarded by its progress toward
    /// its value goal and toward its actor goal in phi member 0's distance.
    fn goal_policy_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let mut r = rng::stream(self.seed, "batch", step);
        let from_buffer = self.rollout_rows();
        let (_, g) = self
            .goal_policy
            .as_ref()
            .expect("invariant: called with a goal-conditioned policy");
        let mut b = sample_goal_batch(
            &self.data,
            &g.goals,
            g.actor_p_randomgoal,
            self.batch_size - from_buffer,
            &mut r,
        );
        let n = b.indices.len();
        if from_buffer > 0 {
            let (s, a, s2) = self.buffer.sample(from_buffer, &mut r, None);
            let o = self.data.obs_dim();
            let mut m = GoalBatch {
                indices: vec![0; from_buffer],
                observations: s,
                next_observations: s2,
                actions: a,
                goal_indices: Vec::with_capacity(from_buffer),
                goals: Matrix::with_cols(o),
                success: vec![0.0; from_buffer],
                actor_goals: Matrix::with_cols(o),
                actor_goal_indices: Vec::with_capacity(from_buffer),
                actor_goal_random: vec![true; from_buffer],
            };
            for _ in 0..from_buffer {
                let (gv, ga) = (
                    rand::Rng::random_range(&mut r, 0..self.data.len()),
                    rand::Rng::random_range(&mut r, 0..self.data.len()),
                );
                m.goal_indices.push(gv);
                m.goals.push_row(self.data.observations.row(gv));
                m.actor_goal_indices.push(ga);
                m.actor_goals.push_row(self.data.observations.row(ga));
            }
            b.append(m);
        }
        let (s, s2) = (
            to_tensor(&b.observations, &self.device)?,
            to_tensor(&b.next_observations, &self.device)?,
        );
        // phi of the states once, of each goal set once; no graph (phi is frozen here). Dataset
        // rows and every goal (a dataset state) come from the phi table where there is one.
        let tabled = self.build_phi_table()?;
        let dev = &self.device;
        let ((zs, zs2), (zg, zga)) = if tabled {
            let table = self
                .phi_table
                .as_ref()
                .expect("invariant: build_phi_table built it");
            (
                table.batch_pairs(&self.nets, &b.indices[..n], &s, &s2)?,
                (
                    table.rows(&b.goal_indices, false)?,
                    table.rows(&b.actor_goal_indices, false)?,
                ),
            )
        } else {
            let phi = |x: &Tensor| self.nets.phi_frozen(0, x);
            (
                (phi(&s)?, phi(&s2)?),
                (
                    phi(&to_tensor(&b.goals, dev)?)?,
                    phi(&to_tensor(&b.actor_goals, dev)?)?,
                ),
            )
        };
        let value_reward = progress_reward(&zs, &zs2, &zg, Some(&b.success))?;
        let actor_reward = progress_reward(&zs, &zs2, &zga, None)?;
        let (policy, _) = self
            .goal_policy
            .as_mut()
            .expect("invariant: called with a goal-conditioned policy");
        let mut metrics = policy.update(
            &b,
            Some(Rewards {
                value: &value_reward,
                actor: Some(&actor_reward),
                actor_penalty: None,
            }),
            step,
        )?;
        let mean = value_reward.iter().map(|&x| x as f64).sum::<f64>() / value_reward.len() as f64;
        metrics.push(("policy/reward_mean".into(), mean));
        metrics.push(("rollout/buffer_size".into(), self.buffer.len() as f64));
        Ok(metrics)
    }
}

/// Each row's progress toward its goal in phi's distance, d(s, g) − d(s′, g) with
/// d(x, g) = ‖phi(x) − phi(g)‖: the paper's goal-based reward as its text describes it, the
/// step's progress toward g (its equation prints the other sign, d(s′, g) − d(s, g), a cost that
/// a maximising learner would move away from g to collect). Rows whose goal is the state itself
/// (`success` 1) get 0: the goal is reached and the value's mask ends the return there, so
/// V(g, g)'s target is 0, as under the goal-reaching reward, not −d(s′, g).
///
/// # Shapes
/// `zs, zs2, zg: (batch, skill_dim)`, `success: batch` → `batch`.
fn progress_reward(
    zs: &Tensor,
    zs2: &Tensor,
    zg: &Tensor,
    success: Option<&[f32]>,
) -> candle_core::Result<Vec<f32>> {
    let d = |z: &Tensor| -> candle_core::Result<Tensor> {
        (z - zg)?.sqr()?.sum(candle_core::D::Minus1)?.sqrt()
    };
    let mut reward = (d(zs)? - d(zs2)?)?.to_vec1::<f32>()?;
    if let Some(success) = success {
        for (r, &at_goal) in reward.iter_mut().zip(success) {
            if at_goal == 1.0 {
                *r = 0.0;
            }
        }
    }
    Ok(reward)
}

/// `rows` random unit vectors of dimension `dim`: n / ‖n‖ with n ~ N(0, I).
pub(crate) fn random_unit_rows(
    r: &mut rng::Rng,
    rows: usize,
    dim: usize,
    device: &Device,
) -> candle_core::Result<Tensor> {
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
            "model" => self.model_step(step, true),
            _ => self.policy_step(step),
        }
    }

    fn train_step_unlogged(&mut self, step: u64) -> candle_core::Result<Metrics> {
        match self.phase(step) {
            "model" => self.model_step(step, false),
            _ => self.train_step(step),
        }
    }

    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        if let Some((policy, _)) = &self.goal_policy {
            return policy.act(obs, goals);
        }
        let s = to_tensor(obs, &self.device)?;
        let g = to_tensor(goals, &self.device)?;
        to_matrix(&self.nets.act_toward(&s, &g)?)
    }

    fn distance(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        let s = to_tensor(obs, &self.device)?;
        let g = to_tensor(goals, &self.device)?;
        Ok(Some(self.nets.latent_distance(&s, &g)?.to_vec1::<f32>()?))
    }

    fn skill_policy(&self) -> Option<super::SkillPolicy<'_>> {
        // With `policy = "gciql"` the actions come from a goal-conditioned actor, not skills.
        self.goal_policy.is_none().then_some(super::SkillPolicy {
            nets: &self.nets,
            device: &self.device,
        })
    }

    fn save(&self, dir: &Path) -> candle_core::Result<()> {
        super::save_weights(dir, &self.store, &self.target)?;
        match &self.opts {
            Optimisers::Single(a) => a.save(&dir.join("optimizer.safetensors"))?,
            Optimisers::PerPhase {
                repr,
                model,
                policy,
            } => {
                repr.save(&dir.join("optimizer_repr.safetensors"))?;
                model.save(&dir.join("optimizer_model.safetensors"))?;
                policy.save(&dir.join("optimizer_policy.safetensors"))?;
            }
        }
        if let Some((policy, _)) = &self.goal_policy {
            let sub = dir.join(GOAL_POLICY_DIR);
            std::fs::create_dir_all(&sub).map_err(|e| {
                candle_core::Error::Msg(format!("cannot create {}: {e}", sub.display()))
            })?;
            policy.save(&sub)?;
        }
        self.buffer
            .save(&dir.join("rollouts.safetensors"), &self.device)
    }

    fn load(&mut self, dir: &Path) -> candle_core::Result<()> {
        self.phi_table = None;
        super::load_weights(dir, &self.store, &mut self.target, &self.device)?;
        match &mut self.opts {
            Optimisers::Single(a) => a.load(&dir.join("optimizer.safetensors"))?,
            Optimisers::PerPhase {
                repr,
                model,
                policy,
            } => {
                repr.load(&dir.join("optimizer_repr.safetensors"))?;
                model.load(&dir.join("optimizer_model.safetensors"))?;
                policy.load(&dir.join("optimizer_policy.safetensors"))?;
            }
        }
        if let Some((policy, _)) = &mut self.goal_policy {
            policy.load(&dir.join(GOAL_POLICY_DIR))?;
        }
        self.buffer
            .load(&dir.join("rollouts.safetensors"), &self.device)
    }

    fn num_params(&self) -> usize {
        self.store.size() + self.goal_policy.as_ref().map_or(0, |(p, _)| p.num_params())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::config::{Preset, TrainConfig};
    use candle_core::D;

    /// 6 trajectories of 50 steps on a slow spiral, with a trajectory end every 50 rows.
    fn data() -> Arc<Dataset> {
        let (mut o, mut n, mut a) = (
            Matrix::with_cols(4),
            Matrix::with_cols(4),
            Matrix::with_cols(2),
        );
        let mut dones = Vec::new();
        for t in 0..6 {
            for s in 0..50 {
                let p = |k: usize| {
                    let x = (s + k) as f32 * 0.07 + t as f32;
                    [x.cos(), x.sin(), 0.1 * x, t as f32 * 0.2]
                };
                o.push_row(&p(0));
                n.push_row(&p(1));
                a.push_row(&[0.3, -0.2]);
                dones.push(s == 49);
            }
        }
        Arc::new(Dataset::assemble(
            o,
            n,
            a,
            vec![0.0; 300],
            vec![false; 300],
            dones,
            None,
        ))
    }

    fn agent(sets: &[&str]) -> TempData {
        let mut cfg = TrainConfig::preset(Preset::Quick, AgentKind::Tempdata, "pointmaze-umaze");
        let mut all: Vec<String> = [
            "value_hidden=[32, 32]",
            "actor_hidden=[32, 32]",
            "batch_size=40",
            "tempdata.skill_dim=8",
            "tempdata.repr_steps=3",
            "tempdata.model_steps=3",
            "steps=10",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        all.extend(sets.iter().map(|s| s.to_string()));
        cfg.apply_overrides(&all).unwrap();
        TempData::new(
            &cfg.run_settings(),
            &cfg.tempdata,
            &cfg.gciql,
            data(),
            &Device::Cpu,
        )
        .unwrap()
    }

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }

    /// The skill policy's phi of [s; s′] read from the table (dataset rows) and computed
    /// (rollout rows after them) has the bits of phi computed on the whole batch, and the table
    /// is skipped where phi keeps moving (the reference's single optimiser).
    #[test]
    fn the_phi_table_gives_the_batchs_own_phi() {
        let mut t = agent(&[]);
        for step in 0..6 {
            t.train_step(step).unwrap();
        }
        let idx: Vec<usize> = (0..30).map(|i| (i * 37 + 11) % 300).collect();
        // Ten rows after the dataset's, as rollout rows: states the table does not hold.
        let rollout = Matrix::new(10, 4, (0..40).map(|i| (i as f32 * 0.31).sin()).collect());
        let ra = Matrix::new(10, 2, vec![0.1; 20]);
        let rs2 = Matrix::new(
            10,
            4,
            (0..40).map(|i| (i as f32 * 0.31 + 0.2).sin()).collect(),
        );
        let batch = t.batch(&idx, None, Some((rollout, ra, rs2))).unwrap();
        let from_table = t.phi_pairs(&idx, &batch).unwrap().expect("a table");
        let direct = t
            .nets
            .phi_frozen(0, &Tensor::cat(&[&batch.s, &batch.s2], 0).unwrap())
            .unwrap();
        assert_eq!(from_table.dims(), direct.dims());
        assert_eq!(values(&from_table), values(&direct));
        // s′ differs from s, so a swapped half would not pass.
        let half = direct.dim(0).unwrap() / 2;
        let step = (direct.narrow(0, half, half).unwrap() - direct.narrow(0, 0, half).unwrap())
            .unwrap()
            .abs()
            .unwrap()
            .sum(D::Minus1)
            .unwrap();
        assert!(values(&step).iter().all(|&v| v > 0.0));

        let mut single = agent(&["tempdata.reference_single_optimizer=true"]);
        single.train_step(6).unwrap();
        assert!(single.phi_pairs(&idx, &batch).unwrap().is_none());
        assert!(single.phi_table.is_none());
    }

    /// The goal-conditioned policy's reward is the step's progress toward the goal in phi's
    /// distance, and 0 on rows whose goal is the state itself.
    #[test]
    fn the_goal_policys_reward_is_progress_and_zero_at_the_goal() {
        let dev = Device::Cpu;
        let t = |rows: &[[f32; 2]; 3]| Tensor::new(rows, &dev).unwrap();
        // Row 0 steps from 3 to 1 away from its goal; row 1's goal is its own state, which it
        // then leaves by 1; row 2 moves away from its goal by 2.
        let zs = t(&[[3.0, 0.0], [5.0, 5.0], [0.0, 1.0]]);
        let zs2 = t(&[[1.0, 0.0], [6.0, 5.0], [0.0, 3.0]]);
        let zg = t(&[[0.0, 0.0], [5.0, 5.0], [0.0, 0.0]]);
        let value = progress_reward(&zs, &zs2, &zg, Some(&[0.0, 1.0, 0.0])).unwrap();
        assert_eq!(value, [2.0, 0.0, -2.0]);
        // Actor goals carry no mask: the same rows' plain progress.
        let actor = progress_reward(&zs, &zs2, &zg, None).unwrap();
        assert_eq!(actor, [2.0, -1.0, -2.0]);
    }

    /// The table's build covers every row once, in order, and never forwards a short tail on
    /// its own.
    #[test]
    fn the_phi_tables_chunks_cover_every_row_without_a_short_tail() {
        let c = PHI_TABLE_CHUNK;
        for rows in [1, 63, c, c + 1, c + 63, c + 64, 3 * c + 1, 3 * c + 4000] {
            let chunks = phi_table_chunks(rows);
            let mut next = 0;
            for r in &chunks {
                assert_eq!(r.start, next, "{rows} rows: {chunks:?}");
                next = r.end;
            }
            assert_eq!(next, rows, "{rows} rows: {chunks:?}");
            if chunks.len() > 1 {
                assert!(
                    chunks.iter().all(|r| r.len() >= PHI_TABLE_MIN_TAIL),
                    "{chunks:?}"
                );
            }
        }
        assert_eq!(phi_table_chunks(c + 1), vec![0..c + 1]);
        assert_eq!(phi_table_chunks(c + 64), vec![0..c, c..c + 64]);
    }
}
