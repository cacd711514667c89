//! The flat goal-conditioned baselines, as HIQL's code defines them (seohongpark/HIQL `src/agents/hiql.py`, `main.py`):
//!
//! - **GC-IQL**: a two-member goal-conditioned value V(s, g) (LayerNorm MLPs on concat(s, g))
//!   trained with the expectile double-V loss and a target copy; an AWR actor π(a | s, g_a) with
//!   advantage V(s′, g_a) − V(s, g_a) (ensemble mean), weights min(exp(β·adv), 100).
//! - **GCBC**: the same actor with every weight 1 (no value).
//!
//! The actor's goal g_a is a uniform future state of the trajectory (random with probability
//! `actor_p_randomgoal`); the value's goal comes from the geometric / random / current mix.
//!
//! On pixel benchmarks each network (the actor, each value member) has its own encoder in
//! front. Its input is the observation image and the goal image stacked as six channels, the way
//! HIQL concatenates observation and goal on the last axis before its encoder. Every sample's
//! images share one random-crop offset.

pub mod config;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor, D};

use super::config::{AgentKind, GcIqlConfig, RunSettings};
use super::losses::{awr, double_v};
use super::{scalar, to_matrix, to_tensor, Agent, Metrics};
use crate::data::{crop_shifts, sample_goal_batch, Dataset, GoalBatch, Matrix};
use crate::nn::{
    GaussianHead, ImageShape, Mlp, MlpConfig, ParamStore, Params, PixelEncoder, Taped, Trainable,
};
use crate::rng;

/// Per-row rewards of a batch for [`FlatAgent::update`]: toward each value goal, optionally
/// toward each actor goal, and optionally a penalty taken off each row's actor advantage.
#[derive(Clone, Copy)]
pub(crate) struct Rewards<'a> {
    pub value: &'a [f32],
    pub actor: Option<&'a [f32]>,
    /// Subtracted from the actor's advantage row by row (MOPO's λ·u(s, a) on model rows: the
    /// policy optimises the penalised reward r − λ·u, which the V(s′) − V(s) form would cancel).
    pub actor_penalty: Option<&'a [f32]>,
}

/// GC-IQL or GCBC.
pub struct FlatAgent {
    kind: AgentKind,
    cfg: GcIqlConfig,
    seed: u64,
    steps: u64,
    batch_size: usize,
    tau: f64,
    data: Arc<Dataset>,
    device: Device,
    params: Trainable,
    values: Vec<Mlp>,
    actor: GaussianHead,
    /// Pixel benchmarks: the encoders of the value members and of the actor.
    encoders: Option<Encoders>,
    p_aug: f64,
}

struct Encoders {
    image: ImageShape,
    values: Vec<PixelEncoder>,
    actor: PixelEncoder,
}

impl FlatAgent {
    /// GC-IQL (two value members) or GCBC (none) on the run's settings and `[gciql]`: MOPO and
    /// TempDATA's goal-conditioned learner build their GC-IQL so too.
    pub fn new(
        kind: AgentKind,
        run: &RunSettings,
        cfg: &GcIqlConfig,
        data: Arc<Dataset>,
        device: &Device,
    ) -> candle_core::Result<FlatAgent> {
        let (o, a) = (data.obs_dim(), data.act_dim());
        if cfg.goal_dims > o {
            return Err(candle_core::Error::Msg(format!(
                "gciql.goal_dims = {} but observations have {o} columns",
                cfg.goal_dims
            )));
        }
        let mut store = ParamStore::new(device.clone(), run.seed);
        let members = if kind == AgentKind::Gciql { 2 } else { 0 };
        let encoders = match run.encoder {
            None => None,
            Some(encoder) => {
                let frames = data
                    .frames
                    .as_ref()
                    .ok_or_else(|| super::missing_pixels(encoder))?;
                let p = &frames.pixels;
                // Observation and goal images side by side as channels.
                let pair = ImageShape {
                    height: p.height,
                    width: p.width,
                    channels: 6,
                };
                let values = (0..members)
                    .map(|i| {
                        PixelEncoder::new(
                            &mut store,
                            &format!("value{i}.encoder"),
                            encoder,
                            pair,
                            0,
                        )
                    })
                    .collect::<candle_core::Result<_>>()?;
                let actor = PixelEncoder::new(&mut store, "actor.encoder", encoder, pair, 0)?;
                Some(Encoders {
                    image: ImageShape {
                        channels: 3,
                        ..pair
                    },
                    values,
                    actor,
                })
            }
        };
        let goal_in = if cfg.goal_dims > 0 { cfg.goal_dims } else { o };
        let value_in = encoders
            .as_ref()
            .map_or(o + goal_in, |e| e.actor.output_dim());
        let values: Vec<Mlp> = (0..members)
            .map(|i| {
                Mlp::new(
                    &mut store,
                    &format!("value{i}"),
                    MlpConfig::layer_norm(value_in, &run.value_hidden, 1),
                )
            })
            .collect::<candle_core::Result<_>>()?;
        let actor = GaussianHead::new(&mut store, "actor", value_in, &run.actor_hidden, a, -5.0)?;
        let targets = (0..members).map(|i| format!("value{i}"));
        let params = Trainable::new(store, targets, run.lr)?;
        Ok(FlatAgent {
            kind,
            cfg: cfg.clone(),
            seed: run.seed,
            steps: run.steps,
            batch_size: run.batch_size,
            tau: run.tau,
            data,
            device: device.clone(),
            params,
            values,
            actor,
            encoders,
            p_aug: run.p_aug,
        })
    }

    /// The network input for observations `s` and goals `g`: their concatenation (of the goal's
    /// first `goal_dims` columns only, when set), or on pixels
    /// the two images stacked as six channels (row-major HWC, so a channel concat per pixel).
    fn join(&self, s: &Tensor, g: &Tensor) -> candle_core::Result<Tensor> {
        match &self.encoders {
            None if self.cfg.goal_dims > 0 => Tensor::cat(
                &[s, &g.narrow(D::Minus1, 0, self.cfg.goal_dims)?],
                D::Minus1,
            ),
            None => Tensor::cat(&[s, g], D::Minus1),
            Some(e) => {
                let (b, im) = (s.dim(0)?, e.image);
                let hw = (b, im.height, im.width, 3);
                Tensor::cat(&[&s.reshape(hw)?, &g.reshape(hw)?], D::Minus1)?
                    .reshape((b, im.height * im.width * 6))
            }
        }
    }

    /// Value member `i`'s input features (its encoder's output on pixels).
    fn value_features(
        &self,
        i: usize,
        x: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        match (&self.encoders, params) {
            (None, _) => Ok(x.clone()),
            (Some(e), None) => e.values[i].forward(x, None),
            (Some(e), Some(p)) => e.values[i].forward_with(x, None, p),
        }
    }

    fn actor_features(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        match &self.encoders {
            None => Ok(x.clone()),
            Some(e) => e.actor.forward(x, None),
        }
    }

    /// The batch's observations, next observations, value goals and actor goals as tensors:
    /// state rows, or on pixels the images (one crop offset per sample, with probability `p_aug`
    /// per batch).
    pub(crate) fn batch_inputs(
        &self,
        b: &GoalBatch,
        step: u64,
    ) -> candle_core::Result<[Tensor; 4]> {
        let dev = &self.device;
        let Some(frames) = self
            .data
            .frames
            .as_ref()
            .filter(|_| self.encoders.is_some())
        else {
            return Ok([
                to_tensor(&b.observations, dev)?,
                to_tensor(&b.next_observations, dev)?,
                to_tensor(&b.goals, dev)?,
                to_tensor(&b.actor_goals, dev)?,
            ]);
        };
        let shifts = crop_shifts(
            self.p_aug,
            b.indices.len(),
            &mut rng::stream(self.seed, "crop", step),
        );
        let images = |idx: &[usize], next: bool| {
            to_tensor(&frames.transition_images(idx, next, shifts.as_deref()), dev)
        };
        Ok([
            images(&b.indices, false)?,
            images(&b.indices, true)?,
            images(&b.goal_indices, false)?,
            images(&b.actor_goal_indices, false)?,
        ])
    }

    /// V_i(s, g) for each member, from the target copy, online held constant, or online with
    /// its backward taped.
    ///
    /// # Shapes
    /// `s, g: (batch, obs_dim)` → per member `(batch)`.
    fn value(
        &self,
        s: &Tensor,
        g: &Tensor,
        mut params: Params<'_>,
    ) -> candle_core::Result<Vec<Tensor>> {
        let x = self.join(s, g)?;
        let mut out = Vec::with_capacity(self.values.len());
        for (i, v) in self.values.iter().enumerate() {
            let features = self.value_features(i, &x, params.copy())?;
            out.push(params.forward(v, &features)?.squeeze(D::Minus1)?);
        }
        Ok(out)
    }

    /// Actions drawn from the actor: clip(mean + σ·noise, ±1) for standard-normal `noise`
    /// (MOPO rolls its model out with the current stochastic policy).
    ///
    /// # Shapes
    /// `obs, goals: (batch, obs_dim)`, `noise: (batch, act_dim)` → `(batch, act_dim)`.
    pub(crate) fn sample_actions(
        &self,
        obs: &Tensor,
        goals: &Tensor,
        noise: &Tensor,
    ) -> candle_core::Result<Tensor> {
        let x = self.actor_features(&self.join(obs, goals)?)?;
        let std = self.actor.log_std()?.exp()?;
        Ok((self.actor.mean_frozen(&x)? + noise.broadcast_mul(&std)?)?
            .clamp(-1.0, 1.0)?
            .detach())
    }

    /// The actor's advantage per row, a constant (graph-free forward over the stacked rows
    /// [(s′, g_a); (s, g_a)] with the current values): the ensemble mean of
    /// r_a + γ·V(s′, g_a) − V(s, g_a) where `rewards` gives actor rewards, else of HIQL's
    /// V(s′, g_a) − V(s, g_a); minus the rows' actor penalty where there is one.
    ///
    /// # Shapes
    /// `s, s2, ga`: the batch's network inputs → `(batch)`.
    pub(crate) fn actor_advantage(
        &self,
        s: &Tensor,
        s2: &Tensor,
        ga: &Tensor,
        rewards: Option<Rewards<'_>>,
    ) -> candle_core::Result<Tensor> {
        let dev = &self.device;
        let bsz = s.dim(0)?;
        let row_tensor = |r: &[f32]| Tensor::from_slice(r, r.len(), dev);
        let actor_reward = rewards.and_then(|r| r.actor).map(row_tensor).transpose()?;
        let penalty = rewards
            .and_then(|r| r.actor_penalty)
            .map(row_tensor)
            .transpose()?;
        let current: HashMap<String, Tensor> = (0..self.values.len())
            .flat_map(|i| self.params.store.detached(&format!("value{i}")))
            .collect();
        let x = Tensor::cat(&[&self.join(s2, ga)?, &self.join(s, ga)?], 0)?;
        let mut adv = Tensor::zeros(bsz, candle_core::DType::F32, dev)?;
        for (i, v) in self.values.iter().enumerate() {
            let out = v
                .forward_with(&self.value_features(i, &x, Some(&current))?, &current)?
                .squeeze(D::Minus1)?;
            let next = out.narrow(0, 0, bsz)?;
            let next = match &actor_reward {
                Some(_) => (next * self.cfg.discount)?,
                None => next,
            };
            adv = (adv + (next - out.narrow(0, bsz, bsz)?)?)?;
        }
        let mut adv = (adv * (1.0 / self.values.len() as f64))?;
        if let Some(r) = &actor_reward {
            adv = (adv + r)?;
        }
        if let Some(p) = &penalty {
            adv = (adv - p)?;
        }
        Ok(adv)
    }

    /// One update on batch `b` (GC-IQL: value and actor; GCBC: actor), with the goal-reaching
    /// reward (−1 until the goal) unless `rewards` gives each row's reward toward its value goal
    /// and, optionally, toward its actor goal. With actor rewards the actor's advantage is
    /// r + γ·V(s′, g_a) − V(s, g_a); without, HIQL's V(s′, g_a) − V(s, g_a), in which a constant
    /// reward cancels.
    pub(crate) fn update(
        &mut self,
        b: &GoalBatch,
        rewards: Option<Rewards<'_>>,
        step: u64,
    ) -> candle_core::Result<Metrics> {
        let dev = &self.device;
        let [s, s2, g, ga] = self.batch_inputs(b, step)?;
        let a = to_tensor(&b.actions, dev)?;
        let mut metrics = Metrics::new();

        let mut taped = Taped::default();
        let actor_in = self.actor_features(&self.join(&s, &ga)?)?;
        let log_prob = self.actor.log_prob_taped(&actor_in, &a, &mut taped)?;
        let total = if self.kind == AgentKind::Gciql {
            let success = Tensor::from_slice(&b.success, b.success.len(), dev)?;
            let reward = rewards
                .map(|r| Tensor::from_slice(r.value, r.value.len(), dev))
                .transpose()?;
            let bsz = b.observations.rows;
            // Targets (no gradient: the target copy holds detached tensors), stacked [(s′, g); (s, g)].
            let tv = self.value(
                &Tensor::cat(&[&s2, &s], 0)?,
                &Tensor::cat(&[&g, &g], 0)?,
                Params::Copy(&self.params.target),
            )?;
            let half = |from: usize| -> candle_core::Result<[Tensor; 2]> {
                Ok([tv[0].narrow(0, from, bsz)?, tv[1].narrow(0, from, bsz)?])
            };
            let online = self.value(&s, &g, Params::Online(&mut taped))?;
            let value = double_v(
                &[online[0].clone(), online[1].clone()],
                &half(0)?,
                &half(bsz)?,
                &success,
                reward.as_ref(),
                self.cfg.discount,
                self.cfg.expectile,
            )?;
            let adv_a = self.actor_advantage(&s, &s2, &ga, rewards)?;
            let actor = awr(&adv_a, &log_prob, self.cfg.temperature)?;
            metrics.extend(value.metrics()?);
            metrics.extend(actor.metrics("actor")?);
            (value.loss + actor.loss)?
        } else {
            let actor_loss = log_prob.mean_all()?.neg()?;
            metrics.push(("actor/loss".into(), scalar(&actor_loss)?));
            actor_loss
        };
        let grads = taped.backward(&total)?;
        self.params.step(&grads)?;
        self.params.polyak(self.tau)?;
        Ok(metrics)
    }
}

impl FlatAgent {
    /// The batch of update `step`, relabelled by the value-goal mix and the actor-goal rule.
    fn batch(&self, step: u64) -> GoalBatch {
        let mut r = rng::stream(self.seed, "batch", step);
        sample_goal_batch(
            &self.data,
            &self.cfg.goals,
            self.cfg.actor_p_randomgoal,
            self.batch_size,
            &mut r,
        )
    }
}

impl Agent for FlatAgent {
    fn total_steps(&self) -> u64 {
        self.steps
    }

    fn phase(&self, _step: u64) -> &'static str {
        "policy"
    }

    fn train_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let b = self.batch(step);
        self.update(&b, None, step)
    }

    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        let x = self.actor_features(&self.join(
            &to_tensor(obs, &self.device)?,
            &to_tensor(goals, &self.device)?,
        )?)?;
        to_matrix(&self.actor.mean_frozen(&x)?.clamp(-1.0, 1.0)?)
    }

    fn distance(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        if self.values.is_empty() {
            return Ok(None);
        }
        let v = self.value(
            &to_tensor(obs, &self.device)?,
            &to_tensor(goals, &self.device)?,
            Params::Frozen,
        )?;
        let mean = (Tensor::stack(&v, 0)?.mean(0)? * -1.0)?;
        Ok(Some(mean.to_vec1::<f32>()?))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::config::TrainConfig;

    /// GC-IQL with 8-unit networks on three 4-step trajectories of a 2-D state.
    fn tiny() -> FlatAgent {
        let n = 12;
        let col = |f: &dyn Fn(usize) -> f32, cols: usize| {
            Matrix::new(n, cols, (0..n * cols).map(f).collect())
        };
        let data = Dataset::assemble(
            col(&|k| (k as f32 * 0.37).sin(), 2),
            col(&|k| (k as f32 * 0.37 + 0.2).sin(), 2),
            col(&|k| (k as f32 * 0.91).cos(), 1),
            vec![0.0; n],
            vec![false; n],
            (0..n).map(|i| i % 4 == 3).collect(),
            None,
        );
        let cfg = TrainConfig {
            agent: AgentKind::Gciql,
            value_hidden: vec![8],
            actor_hidden: vec![8],
            batch_size: 6,
            ..Default::default()
        };
        let run = cfg.run_settings();
        FlatAgent::new(cfg.agent, &run, &cfg.gciql, Arc::new(data), &Device::Cpu).unwrap()
    }

    /// GCBC clones toward future states of the sample's own trajectory only (HIQL's GCBC
    /// commands: `--high_p_randomgoal 0`; OGBench `gcbc.py`: `actor_p_randomgoal=0.0`): every
    /// actor goal its presets sample lies after the state, at most at the trajectory's end.
    #[test]
    fn gcbc_presets_clone_toward_future_states_only() {
        use crate::agents::config::Preset;
        use crate::choice::Choice;
        let data = tiny().data.clone();
        for preset in Preset::ALL {
            for env in [
                "pointmaze-umaze",
                "antmaze-umaze",
                "kitchen-mixed",
                "visual-kitchen-mixed",
            ] {
                let cfg = TrainConfig::preset(*preset, AgentKind::Gcbc, env);
                assert_eq!(cfg.gciql.actor_p_randomgoal, 0.0, "{} {env}", preset.name());
                if env.starts_with("visual") {
                    continue; // the agent needs images; its preset is checked above
                }
                let run = RunSettings {
                    value_hidden: vec![8],
                    actor_hidden: vec![8],
                    batch_size: 16,
                    ..cfg.run_settings()
                };
                let agent = FlatAgent::new(
                    AgentKind::Gcbc,
                    &run,
                    &cfg.gciql,
                    data.clone(),
                    &Device::Cpu,
                )
                .unwrap();
                for step in 0..40 {
                    let b = agent.batch(step);
                    for (&i, &g) in b.indices.iter().zip(&b.actor_goal_indices) {
                        let last = data.trajectory_end(i);
                        assert!(
                            ((i + 1).min(last)..=last).contains(&g),
                            "{} {env} step {step}: state {i} (trajectory end {last}), actor goal {g}",
                            preset.name()
                        );
                    }
                    assert!(b.actor_goal_random.iter().all(|r| !r));
                }
            }
        }
    }

    fn adv_mean(m: &Metrics) -> f64 {
        m.iter().find(|(k, _)| k == "actor/adv_mean").unwrap().1
    }

    /// The actor's advantage is V(s′, g_a) − V(s, g_a) (ensemble mean) with the goal-reaching
    /// reward, and r_a + γ·V(s′, g_a) − V(s, g_a) when the batch gives actor rewards.
    #[test]
    fn actor_rewards_enter_the_advantage_with_the_discounted_next_value() {
        let mut r = rng::stream(0, "test", 0);
        let probe = tiny();
        let b = sample_goal_batch(&probe.data, &probe.cfg.goals, 0.3, 6, &mut r);
        let [s, s2, _, ga] = probe.batch_inputs(&b, 0).unwrap();
        let v = |x: &Tensor| -> Vec<f32> {
            let v = probe.value(x, &ga, Params::Frozen).unwrap();
            ((&v[0] + &v[1]).unwrap() * 0.5)
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
        };
        let (next, now) = (v(&s2), v(&s));
        let gamma = probe.cfg.discount as f32;
        let actor_reward = [0.5f32, -1.0, 0.25, 2.0, 0.0, -0.5];
        let want = |with: bool| -> f64 {
            (0..6)
                .map(|i| {
                    let r = if with { actor_reward[i] } else { 0.0 };
                    let g = if with { gamma } else { 1.0 };
                    (r + g * next[i] - now[i]) as f64
                })
                .sum::<f64>()
                / 6.0
        };
        let value_reward = vec![-1.0f32; 6];
        let with = tiny()
            .update(
                &b,
                Some(Rewards {
                    value: &value_reward,
                    actor: Some(&actor_reward),
                    actor_penalty: None,
                }),
                0,
            )
            .unwrap();
        let without = tiny().update(&b, None, 0).unwrap();
        assert!((adv_mean(&with) - want(true)).abs() < 1e-5, "{with:?}");
        assert!(
            (adv_mean(&without) - want(false)).abs() < 1e-5,
            "{without:?}"
        );
        assert!((want(true) - want(false)).abs() > 0.1);
    }
}
