//! HIQL (Park et al., 2023), as its reference code defines it (seohongpark/HIQL
//! `src/agents/hiql.py`, `src/special_networks.py`, `src/gc_dataset.py`; `use_waypoints 1`,
//! `use_rep 1`, `rep_type concat`), on state observations:
//!
//! - a goal representation ψ(g, s): a LayerNorm MLP on concat(g, s), scaled to length √rep_dim;
//! - a two-member value V(s, ψ(g, s)) trained with the expectile double-V loss. Its target copy
//!   covers the value MLPs only; the targets read ψ with the current parameters;
//! - a low-level AWR policy π(a | s, ψ(g_low, s)) toward the state `way_steps` ahead, with
//!   advantage V(s′, g_low) − V(s, g_low);
//! - a high-level AWR policy π(z | s, g) that regresses ψ(s_target, s) of the state `way_steps`
//!   ahead (capped at the goal), with advantage V(s_target, g) − V(s, g).
//!
//! ψ learns from the value loss alone unless `policy_train_rep`. At evaluation the high level
//! proposes a subgoal representation at every step, renormalised to length √rep_dim, and the
//! low level acts toward it (HIQL `jaxrl_m/evaluation.py`).
//!
//! Where ours differs from the reference: the norm of ψ is floored at 1e-12 (the reference
//! divides by it as is), and non-finite losses stop the run with an error instead of being
//! zeroed by `optax.zero_nans`.

pub mod config;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use candle_core::{Device, Tensor, D};

use super::config::{HiqlConfig, RunSettings};
use super::losses::{awr, double_v};
use super::{scalar, to_matrix, to_tensor, Agent, Metrics};
use crate::data::{sample_goal_batch, waypoint_indices, Dataset, Matrix};
use crate::nn::{GaussianHead, Mlp, MlpConfig, ParamStore, Params, Taped, Trainable};
use crate::rng;

/// The HIQL agent.
pub struct Hiql {
    cfg: HiqlConfig,
    seed: u64,
    steps: u64,
    batch_size: usize,
    tau: f64,
    data: Arc<Dataset>,
    device: Device,
    params: Trainable,
    goal_rep: Mlp,
    values: [Mlp; 2],
    actor: GaussianHead,
    high_actor: GaussianHead,
}

/// A tensor's rows scaled to length √k (the norm floored at 1e-12).
fn to_sphere(y: &Tensor, k: usize) -> candle_core::Result<Tensor> {
    let norm = y.sqr()?.sum_keepdim(D::Minus1)?.sqrt()?.maximum(1e-12)?;
    y.broadcast_div(&norm)? * (k as f64).sqrt()
}

/// The dataset's observations at `idx` as a `(len, obs_dim)` tensor.
fn observation_rows(data: &Dataset, idx: &[usize], dev: &Device) -> candle_core::Result<Tensor> {
    let mut m = Matrix::with_cols(data.obs_dim());
    for &i in idx {
        m.push_row(data.observations.row(i));
    }
    to_tensor(&m, dev)
}

impl Hiql {
    /// HIQL on the run's settings and `[hiql]`.
    pub fn new(
        run: &RunSettings,
        h: &HiqlConfig,
        data: Arc<Dataset>,
        device: &Device,
    ) -> candle_core::Result<Hiql> {
        let (o, a, k) = (data.obs_dim(), data.act_dim(), h.rep_dim);
        if h.goal_dims > o {
            return Err(candle_core::Error::Msg(format!(
                "hiql.goal_dims = {} but observations have {o} columns",
                h.goal_dims
            )));
        }
        if run.encoder.is_some() {
            return Err(candle_core::Error::Msg(
                "hiql supports state observations only (encoder = \"none\")".into(),
            ));
        }
        let gd = if h.goal_dims > 0 { h.goal_dims } else { o };
        let mut store = ParamStore::new(device.clone(), run.seed);
        let goal_rep = Mlp::new(
            &mut store,
            "goal_rep",
            MlpConfig::layer_norm(gd + o, &run.value_hidden, k),
        )?;
        let value = |store: &mut ParamStore, i: usize| {
            Mlp::new(
                store,
                &format!("value{i}"),
                MlpConfig::layer_norm(o + k, &run.value_hidden, 1),
            )
        };
        let values = [value(&mut store, 0)?, value(&mut store, 1)?];
        let actor = GaussianHead::new(&mut store, "actor", o + k, &run.actor_hidden, a, -5.0)?;
        let high_actor =
            GaussianHead::new(&mut store, "high_actor", o + gd, &run.actor_hidden, k, -5.0)?;
        // One Adam over every network and one summed loss, as the reference; the targets copy
        // the value MLPs only.
        let params = Trainable::new(store, ["value0", "value1"], run.lr)?;
        Ok(Hiql {
            cfg: h.clone(),
            seed: run.seed,
            steps: run.steps,
            batch_size: run.batch_size,
            tau: run.tau,
            data,
            device: device.clone(),
            params,
            goal_rep,
            values,
            actor,
            high_actor,
        })
    }

    /// The goal columns the networks see.
    fn goal_part(&self, g: &Tensor) -> candle_core::Result<Tensor> {
        if self.cfg.goal_dims > 0 {
            g.narrow(D::Minus1, 0, self.cfg.goal_dims)
        } else {
            Ok(g.clone())
        }
    }

    /// ψ(target, base) (HIQL `RelativeRepresentation`, `rep_type concat`) with `params`.
    ///
    /// # Shapes
    /// `target, base: (batch, obs_dim)` → `(batch, rep_dim)`.
    fn psi(
        &self,
        target: &Tensor,
        base: &Tensor,
        mut params: Params<'_>,
    ) -> candle_core::Result<Tensor> {
        let x = Tensor::cat(&[&self.goal_part(target)?, base], D::Minus1)?;
        to_sphere(&params.forward(&self.goal_rep, &x)?, self.cfg.rep_dim)
    }

    /// V_i(s, z) for both members, for a goal representation z, with `params`.
    ///
    /// # Shapes
    /// `s: (batch, obs_dim)`, `z: (batch, rep_dim)` → per member `(batch)`.
    fn value(
        &self,
        s: &Tensor,
        z: &Tensor,
        mut params: Params<'_>,
    ) -> candle_core::Result<[Tensor; 2]> {
        let x = Tensor::cat(&[s, z], D::Minus1)?;
        Ok([
            params.forward(&self.values[0], &x)?.squeeze(D::Minus1)?,
            params.forward(&self.values[1], &x)?.squeeze(D::Minus1)?,
        ])
    }

    /// The high level's subgoal representation for each observation and goal, on the sphere of
    /// radius √rep_dim (temperature 0).
    ///
    /// # Shapes
    /// `obs, goals: (batch, obs_dim)` → `(batch, rep_dim)`.
    pub fn subgoal_rep(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        let s = to_tensor(obs, &self.device)?;
        to_matrix(&self.subgoal(&s, &to_tensor(goals, &self.device)?)?)
    }

    fn subgoal(&self, s: &Tensor, g: &Tensor) -> candle_core::Result<Tensor> {
        let x = Tensor::cat(&[s, &self.goal_part(g)?], D::Minus1)?;
        to_sphere(&self.high_actor.mean_frozen(&x)?, self.cfg.rep_dim)
    }

    /// The three losses of update `step` on its batch (value, low-level actor, high-level
    /// actor), each still attached to the graph, and their metrics; the online networks'
    /// backward is taped in `taped`.
    fn losses(&self, step: u64, taped: &mut Taped) -> candle_core::Result<([Tensor; 3], Metrics)> {
        let b = self.batch(step)?;
        // ψ(g, s) with gradient into ψ: the value loss's input, and (detached) every other
        // loss's constant ψ(g, s).
        let psi = self.psi(&b.g, &b.s, Params::Online(taped))?;
        let fixed = self.fixed_reps(&b)?;
        let (value_loss, mut metrics) = self.value_loss(&b, &psi, &fixed, taped)?;
        let (adv_low, adv_high) = self.advantages(&b, &fixed)?;
        let (low_loss, low_metrics) = self.low_actor_loss(&b, &fixed, &adv_low, taped)?;
        let (high_loss, high_metrics) = self.high_actor_loss(&b, &fixed, &adv_high, taped)?;
        metrics.extend(low_metrics);
        metrics.extend(high_metrics);
        Ok(([value_loss, low_loss, high_loss], metrics))
    }

    /// Update `step`'s batch: goal-relabelled transitions and the waypoint rows `way_steps`
    /// ahead (HIQL `gc_dataset.py` `sample`).
    fn batch(&self, step: u64) -> candle_core::Result<HiqlBatch> {
        let b = sample_goal_batch(
            &self.data,
            &self.cfg.goals,
            self.cfg.high_p_randomgoal,
            self.batch_size,
            &mut rng::stream(self.seed, "batch", step),
        );
        let (low_idx, target_idx) = waypoint_indices(&self.data, &b, self.cfg.way_steps);
        let dev = &self.device;
        Ok(HiqlBatch {
            s: to_tensor(&b.observations, dev)?,
            s2: to_tensor(&b.next_observations, dev)?,
            a: to_tensor(&b.actions, dev)?,
            g: to_tensor(&b.goals, dev)?,
            g_high: to_tensor(&b.actor_goals, dev)?,
            g_low: observation_rows(&self.data, &low_idx, dev)?,
            s_target: observation_rows(&self.data, &target_idx, dev)?,
            success: Tensor::from_slice(&b.success, b.indices.len(), dev)?,
        })
    }

    /// Every ψ the losses hold constant, in one graph-free forward over the stacked (target,
    /// base) pairs of [`Rep`]. ψ(g, s) held constant is the online pass's output detached
    /// instead: on the CPU a row's forward does not depend on the rows beside it (batches of
    /// more than one row take the same GEMM kernel).
    fn fixed_reps(&self, b: &HiqlBatch) -> candle_core::Result<FixedReps> {
        let rep = self.params.store.detached("goal_rep");
        let all = self.psi(
            &Tensor::cat(
                &[&b.g, &b.g_low, &b.g_low, &b.g_high, &b.g_high, &b.s_target],
                0,
            )?,
            &Tensor::cat(&[&b.s2, &b.s2, &b.s, &b.s_target, &b.s, &b.s], 0)?,
            Params::Copy(&rep),
        )?;
        Ok(FixedReps {
            all,
            rows: b.s.dim(0)?,
        })
    }

    /// The value loss (HIQL `compute_value_loss`): V(s, ψ(g, s)) toward the targets
    /// V̄(s′, ψ(g, s′)) and V̄(s, ψ(g, s)), the gradient reaching ψ through `psi`.
    fn value_loss(
        &self,
        b: &HiqlBatch,
        psi: &Tensor,
        fixed: &FixedReps,
        taped: &mut Taped,
    ) -> candle_core::Result<(Tensor, Metrics)> {
        let n = fixed.rows;
        let online = self.value(&b.s, psi, Params::Online(taped))?;
        let tv = self.value(
            &Tensor::cat(&[&b.s2, &b.s], 0)?,
            &Tensor::cat(&[&fixed.get(Rep::GoalNext)?, &psi.detach()], 0)?,
            Params::Copy(&self.params.target),
        )?;
        let half = |from: usize| -> candle_core::Result<[Tensor; 2]> {
            Ok([tv[0].narrow(0, from, n)?, tv[1].narrow(0, from, n)?])
        };
        let value = double_v(
            &online,
            &half(0)?,
            &half(n)?,
            &b.success,
            None,
            self.cfg.discount,
            self.cfg.expectile,
        )?;
        let metrics = value.metrics()?;
        Ok((value.loss, metrics))
    }

    /// The actors' advantages from the current value (ensemble mean), as constants: low
    /// V(s′, g_low) − V(s, g_low), high V(s_target, g) − V(s, g), in one stacked forward.
    fn advantages(
        &self,
        b: &HiqlBatch,
        fixed: &FixedReps,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let current: HashMap<String, Tensor> = (0..2)
            .flat_map(|i| self.params.store.detached(&format!("value{i}")))
            .collect();
        let cv = self.value(
            &Tensor::cat(&[&b.s2, &b.s, &b.s_target, &b.s], 0)?,
            &Tensor::cat(
                &[Rep::LowNext, Rep::Low, Rep::HighAtTarget, Rep::High]
                    .map(|r| fixed.get(r))
                    .into_iter()
                    .collect::<candle_core::Result<Vec<_>>>()?,
                0,
            )?,
            Params::Copy(&current),
        )?;
        let mean_v = ((&cv[0] + &cv[1])? * 0.5)?;
        let block = |i: usize| mean_v.narrow(0, i * fixed.rows, fixed.rows);
        Ok(((block(0)? - block(1)?)?, (block(2)? - block(3)?)?))
    }

    /// The low-level actor's AWR (HIQL `compute_actor_loss`): π(a | s, ψ(g_low, s)), ψ held
    /// constant unless `policy_train_rep`.
    fn low_actor_loss(
        &self,
        b: &HiqlBatch,
        fixed: &FixedReps,
        adv_low: &Tensor,
        taped: &mut Taped,
    ) -> candle_core::Result<(Tensor, Metrics)> {
        let psi_low = if self.cfg.policy_train_rep {
            self.psi(&b.g_low, &b.s, Params::Online(taped))?
        } else {
            fixed.get(Rep::Low)?
        };
        let input = Tensor::cat(&[&b.s, &psi_low], D::Minus1)?;
        let log_prob = self.actor.log_prob_taped(&input, &b.a, taped)?;
        let actor = awr(adv_low, &log_prob, self.cfg.low_temperature)?;
        let metrics = actor.metrics("actor")?;
        Ok((actor.loss, metrics))
    }

    /// The high-level actor's AWR (HIQL `compute_high_actor_loss`): π(ψ(s_target, s) | s, g_high),
    /// with the reference's `high_mse` among its metrics.
    fn high_actor_loss(
        &self,
        b: &HiqlBatch,
        fixed: &FixedReps,
        adv_high: &Tensor,
        taped: &mut Taped,
    ) -> candle_core::Result<(Tensor, Metrics)> {
        let input = Tensor::cat(&[&b.s, &self.goal_part(&b.g_high)?], D::Minus1)?;
        let subgoal = fixed.get(Rep::Waypoint)?;
        let (mean, log_prob) = self
            .high_actor
            .mean_and_log_prob_taped(&input, &subgoal, taped)?;
        let actor = awr(adv_high, &log_prob, self.cfg.high_temperature)?;
        let mut metrics = actor.metrics("high_actor")?;
        let loss = actor.loss;
        // The reference's `high_mse`: the mean over rows and dimensions, of the mean the
        // likelihood already computed.
        let mse = (mean.detach() - &subgoal)?.sqr()?.mean_all()?;
        metrics.push(("high_actor/mse".into(), scalar(&mse)?));
        Ok((loss, metrics))
    }
}

/// One update's rows: the transition, its value goal `g`, the high level's goal `g_high`, the
/// low level's goal `g_low` and the high level's target `s_target` (`way_steps` ahead).
struct HiqlBatch {
    s: Tensor,
    s2: Tensor,
    a: Tensor,
    g: Tensor,
    g_high: Tensor,
    g_low: Tensor,
    s_target: Tensor,
    /// 1 where the value goal is the state itself.
    success: Tensor,
}

/// The (target, base) pairs whose ψ the losses hold constant, in their stacked order.
#[derive(Clone, Copy)]
enum Rep {
    /// ψ(g, s′): the value target's.
    GoalNext = 0,
    /// ψ(g_low, s′): the low advantage's V(s′, g_low).
    LowNext,
    /// ψ(g_low, s): the low advantage's V(s, g_low), and the low actor's input.
    Low,
    /// ψ(g_high, s_target): the high advantage's V(s_target, g).
    HighAtTarget,
    /// ψ(g_high, s): the high advantage's V(s, g).
    High,
    /// ψ(s_target, s): the high actor's regression target.
    Waypoint,
}

/// ψ of every [`Rep`] pair, stacked: block `k` holds rows `k·rows .. (k + 1)·rows`.
struct FixedReps {
    all: Tensor,
    rows: usize,
}

impl FixedReps {
    fn get(&self, rep: Rep) -> candle_core::Result<Tensor> {
        self.all.narrow(0, rep as usize * self.rows, self.rows)
    }
}

impl Agent for Hiql {
    fn total_steps(&self) -> u64 {
        self.steps
    }

    fn phase(&self, _step: u64) -> &'static str {
        "policy"
    }

    fn train_step(&mut self, step: u64) -> candle_core::Result<Metrics> {
        let mut taped = Taped::default();
        let ([value_loss, low_loss, high_loss], metrics) = self.losses(step, &mut taped)?;
        let total = ((value_loss + low_loss)? + high_loss)?;
        let grads = taped.backward(&total)?;
        // The reference averages the target toward the parameters before this update.
        self.params.polyak(self.tau)?;
        self.params.step(&grads)?;
        Ok(metrics)
    }

    fn act(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Matrix> {
        let s = to_tensor(obs, &self.device)?;
        let z = self.subgoal(&s, &to_tensor(goals, &self.device)?)?;
        let x = Tensor::cat(&[&s, &z], D::Minus1)?;
        to_matrix(&self.actor.mean_frozen(&x)?.clamp(-1.0, 1.0)?)
    }

    fn distance(&self, obs: &Matrix, goals: &Matrix) -> candle_core::Result<Option<Vec<f32>>> {
        let s = to_tensor(obs, &self.device)?;
        let z = self.psi(&to_tensor(goals, &self.device)?, &s, Params::Frozen)?;
        let v = self.value(&s, &z, Params::Frozen)?;
        let mean = ((&v[0] + &v[1])? * -0.5)?;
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
    use crate::agents::config::Preset;
    use crate::agents::{AgentKind, TrainConfig};

    /// A small dataset of 4 trajectories of 40 steps drifting along x.
    fn data() -> Arc<Dataset> {
        let (mut o, mut n, mut a) = (
            Matrix::with_cols(3),
            Matrix::with_cols(3),
            Matrix::with_cols(2),
        );
        let mut dones = Vec::new();
        for t in 0..4 {
            for s in 0..40 {
                let x = s as f32 * 0.1;
                o.push_row(&[x, t as f32, 0.5]);
                n.push_row(&[x + 0.1, t as f32, 0.5]);
                a.push_row(&[0.3, -0.2]);
                dones.push(s == 39);
            }
        }
        Arc::new(Dataset::assemble(
            o,
            n,
            a,
            vec![0.0; 160],
            vec![false; 160],
            dones,
            None,
        ))
    }

    fn agent(sets: &[&str]) -> Hiql {
        let mut cfg = TrainConfig::preset(Preset::Quick, AgentKind::Hiql, "pointmaze-umaze");
        cfg.apply_overrides(&[
            "value_hidden=[16, 16]".into(),
            "actor_hidden=[16]".into(),
            "batch_size=32".into(),
        ])
        .unwrap();
        cfg.apply_overrides(&sets.iter().map(|s| s.to_string()).collect::<Vec<_>>())
            .unwrap();
        Hiql::new(&cfg.run_settings(), &cfg.hiql, data(), &Device::Cpu).unwrap()
    }

    /// The networks loss `which` (value, low actor, high actor) of update 0 reaches, by
    /// parameter-name prefix, through the taped passes or the graph alone.
    fn reached(h: &Hiql, which: usize, mut taped: Taped) -> Vec<&'static str> {
        let (losses, _) = h.losses(0, &mut taped).unwrap();
        let grads = taped.backward(&losses[which]).unwrap();
        ["goal_rep", "value0", "value1", "actor", "high_actor"]
            .into_iter()
            .filter(|net| {
                h.params.store.params_under(net).iter().any(|(_, v)| {
                    grads.get(v.as_tensor()).is_some_and(|g| {
                        g.abs()
                            .unwrap()
                            .sum_all()
                            .unwrap()
                            .to_scalar::<f32>()
                            .unwrap()
                            > 0.0
                    })
                })
            })
            .collect()
    }

    /// The gradient flow of the reference: ψ learns from the value loss only (unless
    /// `policy_train_rep`), each actor from its own loss, and no target is in any graph.
    #[test]
    fn gradients_reach_only_their_networks() {
        for taped in [Taped::default, Taped::graph] {
            let h = agent(&[]);
            assert_eq!(reached(&h, 0, taped()), ["goal_rep", "value0", "value1"]);
            assert_eq!(reached(&h, 1, taped()), ["actor"]);
            assert_eq!(reached(&h, 2, taped()), ["high_actor"]);
            let h = agent(&["hiql.policy_train_rep=true"]);
            assert_eq!(reached(&h, 1, taped()), ["goal_rep", "actor"]);
        }
    }

    /// The target copy moves toward the parameters from before each update: with τ = 0.5, after
    /// one update it is 0.5·θ₀ + 0.5·θ₀ = θ₀ (up to rounding), where averaging after the update
    /// would put it half way to θ₁.
    #[test]
    fn targets_average_the_parameters_before_the_update() {
        let mut h = agent(&["tau=0.5"]);
        let before = h.params.store.snapshot("value0").unwrap();
        h.train_step(0).unwrap();
        let name = "value0.layer0.weight";
        let diff = |a: &Tensor, b: &Tensor| {
            (a - b)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        assert!(diff(&h.params.target[name], &before[name]) < 1e-6);
        let online = h.params.store.snapshot("value0").unwrap();
        assert!(
            diff(&online[name], &before[name]) > 1e-4,
            "the update moved the value"
        );
    }

    #[test]
    fn subgoals_lie_on_the_sphere_and_distances_are_finite() {
        let mut h = agent(&["hiql.rep_dim=4"]);
        for step in 0..3 {
            h.train_step(step).unwrap();
        }
        let obs = Matrix::new(2, 3, vec![0.0, 0.0, 0.5, 1.0, 2.0, 0.5]);
        let goals = Matrix::new(2, 3, vec![3.0, 0.0, 0.5, 0.1, 2.0, 0.5]);
        let z = h.subgoal_rep(&obs, &goals).unwrap();
        for r in 0..2 {
            let norm = z.row(r).iter().map(|x| x * x).sum::<f32>().sqrt();
            assert!((norm - 2.0).abs() < 1e-4, "row {r}: {norm}");
        }
        let d = h.distance(&obs, &goals).unwrap().unwrap();
        assert!(d.len() == 2 && d.iter().all(|x| x.is_finite()), "{d:?}");
        let act = h.act(&obs, &goals).unwrap();
        assert!(act.data.iter().all(|x| (-1.0..=1.0).contains(x)));
    }
}
