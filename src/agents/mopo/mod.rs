//! MOPO (Yu et al., 2020, "MOPO: Model-based Offline Policy Optimization") in the goal-conditioned
//! form the TempDATA paper compares against on AntMaze: a state-space dynamics model, rollouts
//! penalised by its uncertainty, and a model-free learner on the mix of data and rollouts.
//!
//! - `model` phase: an ensemble of Gaussian dynamics models (s, a) → s′ − s ([`ensemble`]),
//!   each member on its own batch, a held-out slice of the data kept out of training to rank
//!   the members (MOPO's elites).
//! - `policy` phase: GC-IQL ([`FlatAgent`], with the `[gciql]` values). Every `rollout_every`
//!   updates, `rollout_starts` dataset states are rolled out `rollout_length` steps with the
//!   current stochastic actor toward a goal drawn as the actor's goals are (a future state of
//!   the start's trajectory, or a random state). Each step takes a random elite's sample; its
//!   uncertainty is u(s, a) = max_k ‖σ_k(s, a)‖₂ over every member (MOPO's max-aleatoric
//!   penalty). Each batch is `real_ratio` data and the rest rollouts, both relabelled the same
//!   way (on a rollout: itself, a later state of the rollout, or a random rollout state); a
//!   rollout row's reward is the goal-reaching −1 minus λ·u(s, a), and its actor's advantage
//!   V(s′, g_a) − V(s, g_a) − λ·u(s, a): MOPO's policy maximises the penalised reward itself
//!   (`fake_env.py`, then SAC's Q), and the V(s′) − V(s) form would cancel any penalty that is
//!   a reward of the step alone. (Relabelling a rollout row's
//!   actor goal with the goal its rollout was generated toward measured worse: 22–24% against
//!   38–84% on pointmaze-umaze at 20k updates, training seeds 0 and 1.)
//!
//! The model predicts no reward: goal-conditioned rewards come from relabelling, not from the
//! data, so MOPO's reward head has nothing to learn here. MBPO's weight decay on the model is
//! not applied. Where we depart from MOPO's `bnn.py`: the model's targets are standardised as
//! its inputs are, so the learned log-variance bounds and the elites' held-out error are in
//! standardised units (MOPO standardises the inputs only); the penalty u(s, a) is taken back to
//! state units, as MOPO's is.

mod buffer;
pub mod config;
pub(crate) mod ensemble;

use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor};
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};

use super::config::{AgentKind, GcIqlConfig, MopoConfig, RunSettings};
use super::flat::Rewards;
use super::{to_matrix, to_tensor, Agent, FlatAgent, Metrics};
use crate::data::{rollout_goal, sample_goal_batch, Dataset, GoalBatch, Matrix, Transitions};
use crate::nn::{Adam, AdamConfig, ParamStore};
use crate::rng;
use buffer::{Addition, ModelRollouts};
use ensemble::StateEnsemble;

/// Start states per forward pass of a rollout addition (bounds memory).
const CHUNK: usize = 4096;

/// The MOPO agent.
pub struct Mopo {
    cfg: MopoConfig,
    gciql: GcIqlConfig,
    seed: u64,
    batch_size: usize,
    data: Arc<Dataset>,
    device: Device,
    policy: FlatAgent,
    store: ParamStore,
    model: StateEnsemble,
    model_opt: Adam,
    /// Dataset rows the model never trains on, and a flag per row.
    holdout: Vec<usize>,
    held_out: Vec<bool>,
    rollouts: ModelRollouts,
    policy_steps: u64,
}

impl Mopo {
    /// MOPO on the run's settings and `[mopo]`, its policy GC-IQL with `[gciql]`.
    pub fn new(
        run: &RunSettings,
        m: &MopoConfig,
        gciql: &GcIqlConfig,
        data: Arc<Dataset>,
        device: &Device,
    ) -> candle_core::Result<Mopo> {
        if run.encoder.is_some() {
            return Err(candle_core::Error::Msg(
                "mopo supports state observations only (encoder = \"none\")".into(),
            ));
        }
        if data.len() < 2 {
            return Err(candle_core::Error::Msg(format!(
                "mopo needs at least 2 transitions to hold some out, the dataset has {}",
                data.len()
            )));
        }
        let policy = FlatAgent::new(AgentKind::Gciql, run, gciql, data.clone(), device)?;
        // Its own init stream: the model's weights do not shift the policy's.
        let mut store =
            ParamStore::new(device.clone(), rng::stream_seed(run.seed, "mopo-model", 0));
        let model = StateEnsemble::new(&mut store, &data, m.ensemble, &m.model_hidden)?;
        let model_opt = Adam::new(
            store.params().to_vec(),
            AdamConfig {
                lr: m.model_lr,
                ..Default::default()
            },
        )?;
        // MBPO holds out 20% of the data, at most `holdout` rows.
        let n_holdout = m.holdout.min(data.len() / 5).max(1);
        let mut r = rng::stream(run.seed, "holdout", 0);
        let mut held_out = vec![false; data.len()];
        let mut holdout = Vec::with_capacity(n_holdout);
        while holdout.len() < n_holdout {
            let i = r.random_range(0..data.len());
            if !held_out[i] {
                held_out[i] = true;
                holdout.push(i);
            }
        }
        Ok(Mopo {
            cfg: m.clone(),
            gciql: gciql.clone(),
            seed: run.seed,
            batch_size: run.batch_size,
            rollouts: ModelRollouts::new(data.obs_dim(), data.act_dim(), m.buffer_capacity),
            data,
            device: device.clone(),
            policy,
            store,
            model,
            model_opt,
            holdout,
            held_out,
            policy_steps: run.steps,
        })
    }

    /// Dataset transitions `idx` as tensors (s, a, s′).
    fn transitions(&self, idx: &[usize]) -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        let t = Transitions::from_dataset(&self.data, idx);
        let dev = &self.device;
        Ok((
            to_tensor(&t.observations, dev)?,
            to_tensor(&t.actions, dev)?,
            to_tensor(&t.next_observations, dev)?,
        ))
    }

    fn model_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let mut r = rng::stream(self.seed, "model-batch", step);
        let batches = (0..self.model.len())
            .map(|_| {
                let idx: Vec<usize> = (0..self.cfg.model_batch_size)
                    .map(|_| loop {
                        let i = r.random_range(0..self.data.len());
                        if !self.held_out[i] {
                            break i;
                        }
                    })
                    .collect();
                self.transitions(&idx)
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        let (loss, metrics) = self.model.loss(&batches)?;
        let grads = loss.backward()?;
        self.model_opt.step(&grads)?;
        Ok(metrics)
    }

    /// The `elites` members with the lowest held-out error, and that error per member.
    fn elites(&self) -> candle_core::Result<(Vec<usize>, Vec<f64>)> {
        let (s, a, s2) = self.transitions(&self.holdout)?;
        let mse = self.model.mse(&s, &a, &s2)?;
        let mut order: Vec<usize> = (0..mse.len()).collect();
        order.sort_by(|&i, &j| mse[i].total_cmp(&mse[j]).then(i.cmp(&j)));
        order.truncate(self.cfg.elites);
        Ok((order, mse))
    }

    /// One rollout addition (`rollout_starts` rollouts of `rollout_length` steps), and the
    /// elites' held-out error.
    fn generate(&self, step: u64) -> candle_core::Result<(Addition, f64)> {
        let (elites, mse) = self.elites()?;
        let elite_mse = elites.iter().map(|&k| mse[k]).sum::<f64>() / elites.len() as f64;
        let h = self.cfg.rollout_length;
        let (o, a_dim) = (self.data.obs_dim(), self.data.act_dim());
        let mut r = rng::stream(self.seed, "rollout", step);
        let mut add = Addition {
            observations: Matrix::with_cols(o),
            actions: Matrix::with_cols(a_dim),
            next_observations: Matrix::with_cols(o),
            uncertainty: Vec::new(),
            length: h,
        };
        let dev = &self.device;
        let mut done = 0;
        while done < self.cfg.rollout_starts {
            let rows = CHUNK.min(self.cfg.rollout_starts - done);
            let mut start = Matrix::with_cols(o);
            let mut goal = Matrix::with_cols(o);
            for _ in 0..rows {
                let i = r.random_range(0..self.data.len());
                start.push_row(self.data.observations.row(i));
                let g = rollout_goal(&self.data, i, self.gciql.actor_p_randomgoal, &mut r);
                goal.push_row(self.data.observations.row(g));
            }
            let g = to_tensor(&goal, dev)?;
            let mut s = to_tensor(&start, dev)?;
            // Step-major records of this chunk, reordered rollout by rollout below.
            let mut steps = Vec::with_capacity(h);
            for _ in 0..h {
                let mut normal = |n: usize, cols: usize| -> candle_core::Result<Tensor> {
                    let v: Vec<f32> = (0..n * cols)
                        .map(|_| StandardNormal.sample(&mut r))
                        .collect();
                    Tensor::from_vec(v, (n, cols), dev)
                };
                let a = self.policy.sample_actions(&s, &g, &normal(rows, a_dim)?)?;
                let p = self.model.predict(&s, &a)?;
                let u = p.penalty()?.to_vec1::<f32>()?;
                let eps = to_matrix(&normal(rows, o)?)?;
                let means: Vec<Matrix> = p
                    .next_mean
                    .iter()
                    .map(to_matrix)
                    .collect::<candle_core::Result<_>>()?;
                let stds: Vec<Matrix> = p
                    .std
                    .iter()
                    .map(to_matrix)
                    .collect::<candle_core::Result<_>>()?;
                let mut next = Matrix::with_cols(o);
                for row in 0..rows {
                    let k = elites[r.random_range(0..elites.len())];
                    let v: Vec<f32> = (0..o)
                        .map(|c| means[k].row(row)[c] + stds[k].row(row)[c] * eps.row(row)[c])
                        .collect();
                    next.push_row(&v);
                }
                let s_next = to_tensor(&next, dev)?;
                steps.push((to_matrix(&s)?, to_matrix(&a)?, next, u));
                s = s_next;
            }
            for row in 0..rows {
                for (so, ao, no, u) in &steps {
                    add.observations.push_row(so.row(row));
                    add.actions.push_row(ao.row(row));
                    add.next_observations.push_row(no.row(row));
                    add.uncertainty.push(u[row]);
                }
            }
            done += rows;
        }
        Ok((add, elite_mse))
    }

    /// The batch of policy update `step`: `real_ratio` dataset rows and the rest rollout rows
    /// (all dataset rows before the first addition), with each row's value reward, the
    /// goal-reaching −1 (0 at the goal) and on rollout rows minus λ·u(s, a), and each row's
    /// actor penalty, λ·u(s, a) on rollout rows and 0 on dataset rows. MOPO's policy optimises
    /// the penalised reward, so its actor sees the penalty of the action it weights.
    fn policy_batch(&self, step: u64) -> (GoalBatch, Vec<f32>, Vec<f32>) {
        let mut r = rng::stream(self.seed, "batch", step);
        let real = if self.rollouts.is_empty() {
            self.batch_size
        } else {
            (self.cfg.real_ratio * self.batch_size as f64).round() as usize
        };
        let mix = &self.gciql.goals;
        let p_random = self.gciql.actor_p_randomgoal;
        let mut b = sample_goal_batch(&self.data, mix, p_random, real, &mut r);
        let mut reward: Vec<f32> = b.success.iter().map(|&s| s - 1.0).collect();
        let mut penalty = vec![0.0; real];
        if real < self.batch_size {
            let m = sample_goal_batch(
                self.rollouts.dataset(),
                mix,
                p_random,
                self.batch_size - real,
                &mut r,
            );
            let u = &self.rollouts.dataset().rewards;
            let lambda = self.cfg.penalty as f32;
            for (&i, &s) in m.indices.iter().zip(&m.success) {
                let p = lambda * u[i];
                reward.push((s - 1.0) - p);
                penalty.push(p);
            }
            b.append(m);
        }
        (b, reward, penalty)
    }

    fn policy_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let p = step - self.cfg.model_steps;
        let mut metrics = Metrics::new();
        if p.is_multiple_of(self.cfg.rollout_every) {
            let (add, elite_mse) = self.generate(step)?;
            self.rollouts.push(add);
            metrics.push(("model/elite_holdout_mse".into(), elite_mse));
        }
        let (b, reward, penalty) = self.policy_batch(step);
        let rewards = Rewards {
            value: &reward,
            actor: None,
            actor_penalty: Some(&penalty),
        };
        metrics.extend(self.policy.update(&b, Some(rewards), step)?);
        metrics.push(("rollout/buffer_size".into(), self.rollouts.len() as f64));
        metrics.push((
            "rollout/uncertainty_mean".into(),
            self.rollouts.mean_uncertainty(),
        ));
        Ok(metrics)
    }
}

impl Agent for Mopo {
    fn total_steps(&self) -> u64 {
        self.cfg.model_steps + self.policy_steps
    }

    fn phase(&self, step: u64) -> &'static str {
        if step < self.cfg.model_steps {
            "model"
        } else {
            "policy"
        }
    }

    fn train_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        if step < self.cfg.model_steps {
            self.model_step(step)
        } else {
            self.policy_step(step)
        }
    }

    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        self.policy.act(obs, goals)
    }

    fn distance(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        self.policy.distance(obs, goals)
    }

    fn save(&self, dir: &Path) -> candle_core::Result<()> {
        self.policy.save(dir)?;
        self.store.save(&dir.join("model_params.safetensors"))?;
        self.model_opt
            .save(&dir.join("optimizer_model.safetensors"))?;
        self.rollouts
            .save(&dir.join("rollouts.safetensors"), &self.device)
    }

    fn load(&mut self, dir: &Path) -> candle_core::Result<()> {
        self.policy.load(dir)?;
        self.store.load(&dir.join("model_params.safetensors"))?;
        self.model_opt
            .load(&dir.join("optimizer_model.safetensors"))?;
        self.rollouts
            .load(&dir.join("rollouts.safetensors"), &self.device)
    }

    fn num_params(&self) -> usize {
        self.policy.num_params() + self.store.size()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::config::TrainConfig;

    /// MOPO with 8-unit networks on six 5-step trajectories of a 3-D state, its model phase done
    /// and one rollout addition in the buffer.
    fn agent_with_rollouts(penalty: f64) -> Mopo {
        let n = 30;
        let col = |f: &dyn Fn(usize) -> f32, cols: usize| {
            Matrix::new(n, cols, (0..n * cols).map(f).collect())
        };
        let data = Dataset::assemble(
            col(&|k| (k as f32 * 0.37).sin(), 3),
            col(&|k| (k as f32 * 0.37 + 0.2).sin(), 3),
            col(&|k| (k as f32 * 0.91).cos(), 2),
            vec![0.0; n],
            vec![false; n],
            (0..n).map(|i| i % 5 == 4).collect(),
            None,
        );
        let mut cfg = TrainConfig {
            agent: AgentKind::Mopo,
            value_hidden: vec![8],
            actor_hidden: vec![8],
            batch_size: 20,
            steps: 10,
            ..Default::default()
        };
        cfg.mopo = MopoConfig {
            model_steps: 3,
            ensemble: 3,
            elites: 2,
            model_hidden: vec![8],
            holdout: 5,
            rollout_starts: 12,
            buffer_capacity: 1_000,
            real_ratio: 0.25,
            penalty,
            ..MopoConfig::default()
        };
        let mut m = Mopo::new(
            &cfg.run_settings(),
            &cfg.mopo,
            &cfg.gciql,
            Arc::new(data),
            &Device::Cpu,
        )
        .unwrap();
        for step in 0..3 {
            m.train_step(step).unwrap();
        }
        let (add, _) = m.generate(3).unwrap();
        m.rollouts.push(add);
        m
    }

    /// The actor's advantage on a rollout row is lowered by λ·u(s, a), the penalty of the very
    /// action it weights; dataset rows are not penalised.
    #[test]
    fn the_actors_advantage_on_rollout_rows_moves_with_the_penalty() {
        let advantage = |lambda: f64| -> (Vec<f32>, Vec<f32>) {
            let m = agent_with_rollouts(lambda);
            let (b, reward, penalty) = m.policy_batch(3);
            let [s, s2, _, ga] = m.policy.batch_inputs(&b, 3).unwrap();
            let rewards = Rewards {
                value: &reward,
                actor: None,
                actor_penalty: Some(&penalty),
            };
            let adv = m
                .policy
                .actor_advantage(&s, &s2, &ga, Some(rewards))
                .unwrap();
            (adv.to_vec1::<f32>().unwrap(), penalty)
        };
        let (none, zero) = advantage(0.0);
        let (some, penalty) = advantage(2.0);
        let real = 5; // real_ratio 0.25 of 20
        assert!(zero.iter().all(|&p| p == 0.0));
        assert!(penalty[..real].iter().all(|&p| p == 0.0));
        assert!(penalty[real..].iter().all(|&p| p > 0.0), "{penalty:?}");
        for (i, ((a, b), p)) in none.iter().zip(&some).zip(&penalty).enumerate() {
            assert!((a - p - b).abs() < 1e-5, "row {i}: {a} − {p} vs {b}");
        }
    }
}
