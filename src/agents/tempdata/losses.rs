//! TempDATA's losses, one function per phase, each returning (loss, metrics).

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor, D};

use super::networks::RolloutModel;
use super::Networks;
use crate::agents::config::{SmoothingForm, TempdataConfig};
use crate::agents::losses::{awr, double_v, expectile_loss, Awr, DoubleV};
use crate::agents::mopo::ensemble::StateEnsemble;
use crate::agents::{scalar, Metrics};
use crate::nn::Taped;

/// V(s, g) = −sqrt(max(‖a − b‖², 1e−6)) for latent rows a, b.
///
/// # Shapes
/// `a, b: (batch, skill_dim)` → `(batch)`.
fn latent_value(a: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    (a - b)?.sqr()?.sum(D::Minus1)?.maximum(1e-6)?.sqrt()?.neg()
}

/// A batch of transitions as network inputs (state rows, or images in 0..=255).
pub struct Batch {
    pub s: Tensor,
    pub a: Tensor,
    pub s2: Tensor,
}

/// Phase 1 (`repr_update`): the expectile double-V loss toward the shortest-path distance, plus
/// the transition-level term keeping consecutive latents within d0. `success` is 1 where the goal
/// `g` is the state itself. The online phi run outside the graph, their backward in `taped`.
pub fn repr_loss(
    nets: &Networks,
    target: &HashMap<String, Tensor>,
    cfg: &TempdataConfig,
    (s, s2, g): (&Tensor, &Tensor, &Tensor),
    success: &[f32],
    dev: &Device,
    taped: &mut Taped,
) -> candle_core::Result<(Tensor, Metrics)> {
    let success = Tensor::from_slice(success, success.len(), dev)?;
    let bsz = s.dim(0)?;
    // One forward per network over the stacked rows [s; s′; g] (bigger matmuls, fewer ops).
    let stacked = Tensor::cat(&[s, s2, g], 0)?;
    let split = |t: &Tensor| -> candle_core::Result<(Tensor, Tensor, Tensor)> {
        Ok((
            t.narrow(0, 0, bsz)?,
            t.narrow(0, bsz, bsz)?,
            t.narrow(0, 2 * bsz, bsz)?,
        ))
    };
    // Target values V̄_i(s′, g) and V̄_i(s, g): the target copy holds detached tensors, so
    // nothing here carries gradient.
    let target_values = |i: usize| -> candle_core::Result<(Tensor, Tensor)> {
        let (ps, ps2, pg) = split(&nets.phi(i, &stacked, Some(target))?)?;
        Ok((latent_value(&ps2, &pg)?, latent_value(&ps, &pg)?))
    };
    let (next0, current0) = target_values(0)?;
    let (next1, current1) = target_values(1)?;
    // Online V_i(s, g). Only member 0's phi(s′) enters the loss (the transition term), so member
    // 1 runs on [s; g].
    let (phi_s, phi_s2, phi_g) = split(&nets.phi_taped(0, &stacked, taped)?)?;
    let online0 = latent_value(&phi_s, &phi_g)?;
    let member1 = nets.phi_taped(1, &Tensor::cat(&[s, g], 0)?, taped)?;
    let online1 = latent_value(&member1.narrow(0, 0, bsz)?, &member1.narrow(0, bsz, bsz)?)?;
    let v_mean = scalar(&online0.mean_all()?)? / 2.0 + scalar(&online1.mean_all()?)? / 2.0;
    let DoubleV {
        loss: value_loss,
        adv,
        ..
    } = double_v(
        &[online0, online1],
        &[next0, next1],
        &[current0, current1],
        &success,
        None,
        cfg.discount,
        cfg.expectile,
    )?;

    // Transition term on member 0: phi(s) held constant, phi(s′) carries the gradient.
    let diff = (phi_s2 - phi_s.detach())?;
    let per_sample_hinge = || -> candle_core::Result<Tensor> {
        ((diff.sqr()?.sum(D::Minus1)? + 1e-12)?.sqrt()? - cfg.smoothing_threshold)?.relu()
    };
    let smoothing = match cfg.smoothing_form {
        SmoothingForm::Squared => per_sample_hinge()?.sqr()?.mean_all()?,
        SmoothingForm::PerSample => per_sample_hinge()?.mean_all()?,
        SmoothingForm::BatchFrobenius => {
            ((diff.sqr()?.sum_all()? + 1e-12)?.sqrt()? - cfg.smoothing_threshold)?.relu()?
        }
    };
    let loss = (&value_loss + (&smoothing * cfg.smoothing_coef)?)?;
    let metrics = vec![
        ("repr/value_loss".into(), scalar(&value_loss)?),
        ("repr/smoothing".into(), scalar(&smoothing)?),
        ("repr/v_mean".into(), v_mean),
        ("repr/adv_mean".into(), scalar(&adv.mean_all()?)?),
    ];
    Ok((loss, metrics))
}

/// Phase 2 (`dec_update`): decoder reconstruction and latent-dynamics negative log-likelihood,
/// both on phi member 0 held constant. With a naive latent the encoder trains with the decoder
/// on reconstruction, and the dynamics fits its codes held constant; with state rollouts the
/// loss is the state model's negative log-likelihood. With `diagnostics`, the metrics also hold
/// the decoded one-step fidelity (a decoder pass that nothing trains on).
pub fn model_loss(
    nets: &Networks,
    cfg: &TempdataConfig,
    b: &Batch,
    diagnostics: bool,
    taped: &mut Taped,
) -> candle_core::Result<(Tensor, Metrics)> {
    let Batch { s, a, s2 } = b;
    let bsz = s.dim(0)?;
    let model = match nets.rollout_model()? {
        RolloutModel::Latent(m) => m,
        RolloutModel::State(ensemble) => return state_model_loss(ensemble, b, diagnostics),
    };
    let both = Tensor::cat(&[s, s2], 0)?;
    let zz = match &model.encoder {
        // The naive code keeps its graph: reconstruction is what trains the encoder.
        Some(e) => e.forward(&both)?,
        None => nets.phi_frozen(0, &both)?,
    };
    let (z, z2) = (zz.narrow(0, 0, bsz)?, zz.narrow(0, bsz, bsz)?);
    let recon_target = nets.recon_target(s, cfg.reference_decoder_div255)?;
    let decoder_loss = (model.decoder.forward_taped(&z, taped)? - &recon_target)?
        .sqr()?
        .mean_all()?;
    let (z, z2) = (z.detach(), z2.detach());
    let za = Tensor::cat(&[&z, a], D::Minus1)?;
    let (predicted_latent, log_prob) = model.dynamics.mean_and_log_prob_taped(&za, &z2, taped)?;
    let nll = log_prob.mean_all()?.neg()?;
    let loss = ((&decoder_loss * cfg.recon_coef)? + &nll)?;
    let mut metrics = vec![
        ("model/decoder_mse".into(), scalar(&decoder_loss)?),
        ("model/dynamics_nll".into(), scalar(&nll)?),
    ];
    if !diagnostics {
        return Ok((loss, metrics));
    }
    // Fidelity of a rollout step (a diagnostic, not trained on): the decoded predicted next state
    // D(mean ζ(phi(s), a)) against the true s′, beside how far s′ is from s. A model error near or
    // above the step size means rollout transitions are mostly model error.
    let predicted = model.decoder.forward_frozen(&predicted_latent.detach())?;
    let next_target = nets.recon_target(s2, cfg.reference_decoder_div255)?;
    let next_error = rms(&(&predicted - &next_target)?)?;
    let step_size = rms(&(&next_target - &recon_target)?)?;
    metrics.push(("model/next_state_rmse".into(), next_error));
    metrics.push(("model/step_rms".into(), step_size));
    Ok((loss, metrics))
}

/// Root mean square of every entry.
fn rms(t: &Tensor) -> candle_core::Result<f64> {
    Ok(scalar(&t.sqr()?.mean_all()?)?.sqrt())
}

/// The state-space rollout model's loss (MBPO's Gaussian likelihood), with the same fidelity
/// diagnostics as the latent model's.
fn state_model_loss(
    ensemble: &StateEnsemble,
    b: &Batch,
    diagnostics: bool,
) -> candle_core::Result<(Tensor, Metrics)> {
    let Batch { s, a, s2 } = b;
    let (loss, mut metrics) = ensemble.loss(&[(s.clone(), a.clone(), s2.clone())])?;
    if !diagnostics {
        return Ok((loss, metrics));
    }
    let predicted = &ensemble.predict(s, a)?.next_mean[0];
    metrics.push(("model/next_state_rmse".into(), rms(&(predicted - s2)?)?));
    metrics.push(("model/step_rms".into(), rms(&(s2 - s)?)?));
    Ok((loss, metrics))
}

/// Phase 3 (`update`, HILP-style): skill value (expectile on the target critic's advantage),
/// twin critics toward r + γ·V(s′, z) with the intrinsic reward (phi(s′) − phi(s))·z, and the
/// AWR actor. Networks on data inputs run taped in `taped`. `phi_pairs`: phi member 0 of
/// [s; s′] where the caller has it (a table of the dataset's), else computed here.
#[allow(clippy::too_many_arguments)]
pub fn policy_loss(
    nets: &Networks,
    target: &HashMap<String, Tensor>,
    cfg: &TempdataConfig,
    b: &Batch,
    z: &Tensor,
    phi_pairs: Option<&Tensor>,
    dev: &Device,
    taped: &mut Taped,
) -> candle_core::Result<(Tensor, Metrics)> {
    let Batch { s, a, s2 } = b;
    let bsz = s.dim(0)?;
    // Intrinsic reward with phi frozen.
    let pp = match phi_pairs {
        Some(pp) => pp.clone(),
        None => nets.phi_frozen(0, &Tensor::cat(&[s, s2], 0)?)?,
    };
    let reward = ((pp.narrow(0, bsz, bsz)? - pp.narrow(0, 0, bsz)?)? * z)?.sum(D::Minus1)?;

    let tq: Vec<Tensor> = (0..2)
        .map(|i| nets.critic(i, s, z, a, Some(target)))
        .collect::<candle_core::Result<_>>()?;
    let q_min = tq[0].minimum(&tq[1])?;
    // V(s′, z) is the critics' target, held constant: its rows get no backward.
    let vv = nets.skill_value(
        &Tensor::cat(&[s, s2], 0)?,
        &Tensor::cat(&[z, z], 0)?,
        bsz,
        taped,
    )?;
    let v = vv.narrow(0, 0, bsz)?;
    let adv = (&q_min - &v)?;
    let value_loss = expectile_loss(&adv, &adv, cfg.skill_expectile)?;

    // Critic target uses the current value of s′, held constant; no done mask.
    let v_next = vv.narrow(0, bsz, bsz)?.detach();
    let y = (&reward + (v_next * cfg.skill_discount)?)?;
    let mut critic_loss = Tensor::zeros((), DType::F32, dev)?;
    for i in 0..2 {
        let q = nets.critic_taped(i, s, z, a, taped)?;
        critic_loss = (critic_loss + (q - &y)?.sqr()?.mean_all()?)?;
    }

    let adv_actor = adv.detach();
    let log_prob = nets
        .actor
        .log_prob_taped(&nets.actor_input(s, z)?, a, taped)?;
    let actor = awr(&adv_actor, &log_prob, cfg.skill_temperature)?;
    let weight_ess = actor.effective_fraction()?;
    let Awr {
        loss: actor_loss,
        weight: w,
        ..
    } = actor;
    let loss = ((&value_loss + &critic_loss)? + &actor_loss)?;
    let metrics = vec![
        ("skill/value_loss".into(), scalar(&value_loss)?),
        ("skill/critic_loss".into(), scalar(&critic_loss)?),
        ("skill/actor_loss".into(), scalar(&actor_loss)?),
        ("skill/reward_mean".into(), scalar(&reward.mean_all()?)?),
        ("skill/adv_mean".into(), scalar(&adv_actor.mean_all()?)?),
        ("skill/weight_mean".into(), scalar(&w.mean_all()?)?),
        ("skill/weight_ess_frac".into(), weight_ess),
    ];
    Ok((loss, metrics))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agents::config::Preset;
    use crate::agents::tempdata::networks::NetworkSpec;
    use crate::agents::{AgentKind, TrainConfig};
    use crate::nn::ParamStore;

    /// The repr loss on taped phi (member 1 on [s; g] only) gives the graph path's loss and
    /// gradients, up to the rounding of sums over fewer rows.
    #[test]
    fn taped_repr_loss_matches_the_graph_path() {
        let dev = Device::Cpu;
        let cfg = TrainConfig::preset(Preset::Quick, AgentKind::Tempdata, "antmaze-umaze");
        let mut store = ParamStore::new(dev.clone(), 11);
        let nets = Networks::new(
            &mut store,
            &NetworkSpec::tempdata(&cfg.run_settings(), &cfg.tempdata),
            29,
            8,
            None,
            None,
        )
        .unwrap();
        let target: HashMap<String, Tensor> = ["phi0", "phi1"]
            .iter()
            .flat_map(|p| store.snapshot(p).unwrap())
            .collect();
        let rows = |k: f32| Tensor::randn(k, 1.0, (64, 29), &dev).unwrap();
        let (s, s2, g) = (rows(0.0), rows(0.1), rows(0.5));
        let success: Vec<f32> = (0..64).map(|i| (i % 9 == 0) as u8 as f32).collect();
        let run = |mut taped: Taped| {
            let (loss, _) = repr_loss(
                &nets,
                &target,
                &cfg.tempdata,
                (&s, &s2, &g),
                &success,
                &dev,
                &mut taped,
            )
            .unwrap();
            let value = loss.to_scalar::<f32>().unwrap();
            let grads = taped.backward(&loss).unwrap();
            (value, grads)
        };
        let (graph_loss, graph) = run(Taped::graph());
        let (taped_loss, taped) = run(Taped::default());
        assert!(
            (graph_loss - taped_loss).abs() <= 1e-6 * graph_loss.abs(),
            "{graph_loss} vs {taped_loss}"
        );
        let values = |g: &candle_core::backprop::GradStore, v: &candle_core::Var| {
            let t = g.get(v.as_tensor()).unwrap();
            t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
        };
        for (name, var) in store
            .params_under("phi0")
            .iter()
            .chain(&store.params_under("phi1"))
        {
            let (want, got) = (values(&graph, var), values(&taped, var));
            let scale = want.iter().fold(0f32, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "{name}: a zero gradient proves nothing");
            for (a, b) in got.iter().zip(&want) {
                assert!((a - b).abs() <= 1e-5 * scale, "{name}: {a} vs {b}");
            }
        }
    }

    /// TempDATA's phi value loss and its transition term on the reference's numbers
    /// (`tools/jax-reference/golden_losses.py`: the reference `compute_value_loss` in JAX on
    /// fixed phi weights and batch): the value loss, and the term in each of its three forms.
    #[test]
    fn repr_loss_gives_the_reference_numbers() {
        use crate::agents::config::SmoothingForm;
        use crate::agents::losses::tests::{close, floats, golden};
        let golden = golden();
        let g = &golden["repr"];
        let dim = |k: &str| g[k].as_u64().unwrap() as usize;
        let (obs, width, depth, skill) =
            (dim("obs_dim"), dim("width"), dim("depth"), dim("skill_dim"));
        let dev = Device::Cpu;
        let mut cfg = TrainConfig::preset(Preset::Quick, AgentKind::Tempdata, "pointmaze-umaze");
        cfg.value_hidden = vec![width; depth];
        let t = &mut cfg.tempdata;
        t.skill_dim = skill;
        t.discount = g["discount"].as_f64().unwrap();
        t.expectile = g["expectile"].as_f64().unwrap();
        t.smoothing_coef = g["smoothing_coef"].as_f64().unwrap();
        t.smoothing_threshold = g["smoothing_threshold"].as_f64().unwrap();
        let mut store = ParamStore::new(dev.clone(), 3);
        let nets = Networks::new(
            &mut store,
            &NetworkSpec::tempdata(&cfg.run_settings(), &cfg.tempdata),
            obs,
            2,
            None,
            None,
        )
        .unwrap();
        let tensor = |v: &serde_json::Value| {
            let shape: Vec<usize> = v["shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|d| d.as_u64().unwrap() as usize)
                .collect();
            Tensor::from_vec(floats(&v["data"]), shape, &dev).unwrap()
        };
        let mut phi_params = 0;
        for (name, var) in store
            .params_under("phi0")
            .iter()
            .chain(&store.params_under("phi1"))
        {
            var.set(&tensor(&g["online"][name])).unwrap();
            phi_params += 1;
        }
        assert_eq!(phi_params, 2 * (2 * (depth + 1) + 2 * depth));
        let target: HashMap<String, Tensor> = g["target"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), tensor(v)))
            .collect();
        let rows = |k: &str| {
            let r = g["inputs"][k].as_array().unwrap();
            let flat: Vec<f32> = r.iter().flat_map(floats).collect();
            Tensor::from_vec(flat, (r.len(), obs), &dev).unwrap()
        };
        let (s, s2, goal) = (rows("s"), rows("s_next"), rows("g"));
        let success = floats(&g["inputs"]["success"]);
        let out = &g["outputs"];
        for (form, key) in [
            (SmoothingForm::BatchFrobenius, "batch_frobenius"),
            (SmoothingForm::PerSample, "per_sample"),
            (SmoothingForm::Squared, "squared"),
        ] {
            let mut c = cfg.tempdata.clone();
            c.smoothing_form = form;
            let (loss, metrics) = repr_loss(
                &nets,
                &target,
                &c,
                (&s, &s2, &goal),
                &success,
                &dev,
                &mut Taped::default(),
            )
            .unwrap();
            let get = |k: &str| metrics.iter().find(|(m, _)| m == k).unwrap().1;
            close(key, get("repr/value_loss"), &out["value_loss"]);
            close(key, get("repr/v_mean"), &out["v_mean"]);
            close(key, get("repr/adv_mean"), &out["adv_mean"]);
            close(key, get("repr/smoothing"), &out["smoothing"][key]);
            close(
                key,
                loss.to_scalar::<f32>().unwrap() as f64,
                &out["total"][key],
            );
        }
    }
}
