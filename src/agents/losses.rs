//! Loss pieces shared by the agents, and the goal-conditioned losses of GC-IQL and HIQL, one
//! function per loss (HIQL `src/agents/hiql.py` `compute_value_loss`, `compute_actor_loss`,
//! `compute_high_actor_loss`), each returning the loss and its metrics.

use candle_core::Tensor;

use super::{scalar, Metrics};

/// Expectile weights: τ where `adv ≥ 0`, 1 − τ elsewhere.
///
/// # Shapes
/// `adv: (batch)` → `(batch)`.
pub fn expectile_weight(adv: &Tensor, expectile: f64) -> candle_core::Result<Tensor> {
    let pos = adv.ge(0.0)?.to_dtype(candle_core::DType::F32)?;
    // w = (1 − τ) + (2τ − 1)·1[adv ≥ 0]
    pos.affine(2.0 * expectile - 1.0, 1.0 - expectile)
}

/// The expectile-weighted squared error `mean(w(adv)·diff²)`.
pub fn expectile_loss(adv: &Tensor, diff: &Tensor, expectile: f64) -> candle_core::Result<Tensor> {
    (expectile_weight(adv, expectile)? * diff.sqr()?)?.mean_all()
}

/// AWR weights `min(exp(β·adv), 100)`.
pub fn awr_weight(adv: &Tensor, temperature: f64) -> candle_core::Result<Tensor> {
    (adv * temperature)?.exp()?.minimum(100.0)
}

/// The expectile double-V loss with the advantage it weights by, before any metric is read.
pub struct DoubleV {
    /// Σ_i mean(w(adv)·(q_i − V_i)²), the scalar loss.
    pub loss: Tensor,
    /// q − mean_i V̄_i(s, g): the target minimum's backup against the target mean, `(batch)`.
    pub adv: Tensor,
    /// mean_i V̄_i(s, g), `(batch)`.
    pub target_mean: Tensor,
}

/// The goal-reaching expectile double-V loss (HIQL `compute_value_loss`): reward −1 until the
/// goal and a done mask there, the target minimum for the backup, and the target mean for the
/// expectile's advantage.
///
/// `online`, `next_target`, `target`: V_i(s, g), V̄_i(s′, g) and V̄_i(s, g) per member;
/// `success`: 1 where the goal is the state itself (the done mask); `reward`: each row's reward,
/// or `None` for the goal-reaching −1 until the goal and 0 there (MOPO lowers it by λ·u(s, a) on
/// model rows; TempDATA's goal-conditioned learner gives the decrease of the temporal distance).
///
/// # Shapes
/// every tensor `(batch)` → a scalar loss.
pub fn double_v(
    online: &[Tensor; 2],
    next_target: &[Tensor; 2],
    target: &[Tensor; 2],
    success: &Tensor,
    reward: Option<&Tensor>,
    discount: f64,
    expectile: f64,
) -> candle_core::Result<DoubleV> {
    let mask = success.affine(-1.0, 1.0)?; // 0 at the goal
    let reward = match reward {
        Some(r) => r.clone(),
        None => success.affine(1.0, -1.0)?, // −1 until the goal
    };
    let backup = |next: &Tensor| &reward + (&mask * discount)?.mul(next)?;
    let q = backup(&next_target[0].minimum(&next_target[1])?)?;
    let target_mean = ((&target[0] + &target[1])? * 0.5)?;
    let adv = (&q - &target_mean)?;
    let mut loss = Tensor::zeros((), candle_core::DType::F32, success.device())?;
    for i in 0..2 {
        let qi = backup(&next_target[i])?;
        loss = (loss + expectile_loss(&adv, &(qi - &online[i])?, expectile)?)?;
    }
    Ok(DoubleV {
        loss,
        adv,
        target_mean,
    })
}

impl DoubleV {
    /// The loss and the target mean, as `value/loss` and `value/v_mean`.
    pub fn metrics(&self) -> candle_core::Result<Metrics> {
        Ok(vec![
            ("value/loss".into(), scalar(&self.loss)?),
            (
                "value/v_mean".into(),
                scalar(&self.target_mean.mean_all()?)?,
            ),
        ])
    }
}

/// Advantage-weighted regression `−mean(min(exp(β·adv), 100)·log π)` (HIQL
/// `compute_actor_loss` / `compute_high_actor_loss`); `adv` is a constant.
pub struct Awr {
    /// The scalar loss.
    pub loss: Tensor,
    /// The clipped weights `min(exp(β·adv), 100)`, `(batch)`.
    pub weight: Tensor,
    /// The advantages the weights came from, `(batch)`.
    pub adv: Tensor,
}

/// [`Awr`]'s loss and weights.
///
/// # Shapes
/// `adv, log_prob: (batch)` → a scalar loss.
pub fn awr(adv: &Tensor, log_prob: &Tensor, temperature: f64) -> candle_core::Result<Awr> {
    let weight = awr_weight(adv, temperature)?;
    let loss = (weight.clone() * log_prob)?.mean_all()?.neg()?;
    Ok(Awr {
        loss,
        weight,
        adv: adv.clone(),
    })
}

impl Awr {
    /// The weights' effective sample size as a fraction of the batch, (Σw)² / (n·Σw²): 1 when
    /// every weight is equal (behaviour cloning, whatever their mean), 1/n when one row takes
    /// all the weight. The weights' mean alone cannot say how far AWR is from cloning. Summed in
    /// f64 after dividing by the largest weight, so tiny weights do not underflow their squares;
    /// a batch whose every weight underflowed to 0 in f32 reports 1.
    pub fn effective_fraction(&self) -> candle_core::Result<f64> {
        let w: Vec<f32> = self.weight.flatten_all()?.to_vec1()?;
        let max = w.iter().copied().fold(0f32, f32::max) as f64;
        if w.is_empty() || max <= 0.0 {
            return Ok(1.0);
        }
        let (sum, sum_sq) = w.iter().fold((0.0, 0.0), |(s, q), &x| {
            let r = x as f64 / max;
            (s + r, q + r * r)
        });
        Ok(sum * sum / (w.len() as f64 * sum_sq))
    }

    /// The advantage's mean, the weights' mean and effective fraction, and the loss, named under
    /// `prefix` (`actor`, `high_actor`).
    pub fn metrics(&self, prefix: &str) -> candle_core::Result<Metrics> {
        Ok(vec![
            (format!("{prefix}/adv_mean"), scalar(&self.adv.mean_all()?)?),
            (
                format!("{prefix}/weight_mean"),
                scalar(&self.weight.mean_all()?)?,
            ),
            (
                format!("{prefix}/weight_ess_frac"),
                self.effective_fraction()?,
            ),
            (format!("{prefix}/loss"), scalar(&self.loss)?),
        ])
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn expectile_loss_matches_hand_computed_numbers() {
        let d = Device::Cpu;
        let adv = Tensor::new(&[1.0f32, -2.0, 0.0, 3.0], &d).unwrap();
        let diff = Tensor::new(&[0.5f32, -1.0, 2.0, 1.0], &d).unwrap();
        // τ = 0.9: weights 0.9, 0.1, 0.9, 0.9; squares 0.25, 1, 4, 1 → (0.225 + 0.1 + 3.6 + 0.9) / 4.
        let l = expectile_loss(&adv, &diff, 0.9)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!((l - 1.20625).abs() < 1e-6, "{l}");
        let w = awr_weight(&Tensor::new(&[0.0f32, 1.0, 10.0], &d).unwrap(), 1.0)
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert!(
            (w[0] - 1.0).abs() < 1e-6 && (w[1] - std::f32::consts::E).abs() < 1e-5 && w[2] == 100.0
        );
    }

    fn t(v: &[f32]) -> Tensor {
        Tensor::new(v, &Device::Cpu).unwrap()
    }

    /// [`double_v`]'s loss with its metrics, as the agents read them.
    fn double_v_loss(
        online: &[Tensor; 2],
        next: &[Tensor; 2],
        target: &[Tensor; 2],
        success: &Tensor,
        reward: Option<&Tensor>,
        discount: f64,
        expectile: f64,
    ) -> candle_core::Result<(Tensor, Metrics)> {
        let v = double_v(online, next, target, success, reward, discount, expectile)?;
        let metrics = v.metrics()?;
        Ok((v.loss, metrics))
    }

    /// [`awr`]'s loss with its metrics under `prefix`.
    fn awr_loss(
        prefix: &str,
        adv: &Tensor,
        log_prob: &Tensor,
        temperature: f64,
    ) -> candle_core::Result<(Tensor, Metrics)> {
        let a = awr(adv, log_prob, temperature)?;
        let metrics = a.metrics(prefix)?;
        Ok((a.loss, metrics))
    }

    /// Golden numbers worked by hand. Row 0 reaches its goal (success 1: reward 0, no backup);
    /// the others back up γ·min(V̄′) − 1.
    #[test]
    fn double_v_loss_matches_hand_computed_numbers() {
        let online = [t(&[0.0, -1.0, -2.0]), t(&[0.5, -1.5, -2.0])];
        let next = [t(&[-9.0, -1.0, -3.0]), t(&[-8.0, -2.0, -1.0])];
        let cur = [t(&[-1.0, -2.0, -2.0]), t(&[-1.0, -1.0, -4.0])];
        let success = t(&[1.0, 0.0, 0.0]);
        let (loss, metrics) =
            double_v_loss(&online, &next, &cur, &success, None, 0.5, 0.8).unwrap();
        // q = [0, −1 + 0.5·(−2), −1 + 0.5·(−3)] = [0, −2, −2.5]; target mean [−1, −1.5, −3]
        // → adv [1, −0.5, 0.5], weights [0.8, 0.2, 0.8].
        // member 0: q0 = [0, −1.5, −2.5], diff [0, −0.5, −0.5] → (0 + 0.05 + 0.2) / 3
        // member 1: q1 = [0, −2, −1.5], diff [−0.5, −0.5, 0.5] → (0.2 + 0.05 + 0.2) / 3
        let want = (0.25 + 0.45) / 3.0;
        let got = loss.to_scalar::<f32>().unwrap();
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        assert_eq!(metrics[0].0, "value/loss");
        assert!((metrics[1].1 - (-5.5 / 3.0)).abs() < 1e-6, "{metrics:?}");
    }

    /// Given rewards replace the −1 / 0 of goal reaching; the mask still ends the backup at the
    /// goal. Rewards [0, −1.5, −2] (τ = 0.5, so every weight is 0.5).
    #[test]
    fn double_v_loss_takes_given_rewards() {
        let online = [t(&[0.0, -1.0, -2.0]), t(&[0.0, -1.0, -2.0])];
        let next = [t(&[-1.0, -1.0, -1.0]), t(&[-1.0, -1.0, -1.0])];
        let success = t(&[1.0, 0.0, 0.0]);
        let reward = t(&[0.0, -1.5, -2.0]);
        let (loss, _) =
            double_v_loss(&online, &next, &next, &success, Some(&reward), 1.0, 0.5).unwrap();
        // q = [0, −1.5 − 1, −2 − 1] = [0, −2.5, −3]; diff [0, −1.5, −1] per member
        // → 2 · 0.5 · (0 + 2.25 + 1) / 3.
        let want = 3.25 / 3.0;
        let got = loss.to_scalar::<f32>().unwrap();
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }

    #[test]
    fn awr_loss_weights_log_probs_and_clips_at_100() {
        let adv = t(&[0.0, 1.0, 50.0]);
        let log_prob = t(&[-1.0, -2.0, -0.5]);
        let (loss, metrics) = awr_loss("high_actor", &adv, &log_prob, 2.0).unwrap();
        let e2 = std::f64::consts::E.powi(2);
        let want = (1.0 + 2.0 * e2 + 0.5 * 100.0) / 3.0;
        let got = loss.to_scalar::<f32>().unwrap() as f64;
        assert!((got - want).abs() < 1e-4, "{got} vs {want}");
        let names: Vec<&str> = metrics.iter().map(|m| m.0.as_str()).collect();
        assert_eq!(
            names,
            [
                "high_actor/adv_mean",
                "high_actor/weight_mean",
                "high_actor/weight_ess_frac",
                "high_actor/loss"
            ]
        );
        assert!((metrics[1].1 - (1.0 + e2 + 100.0) / 3.0).abs() < 1e-4);
        // Weights 1, e², 100: (Σw)² / (3·Σw²).
        let (sum, sum_sq) = (1.0 + e2 + 100.0, 1.0 + e2 * e2 + 1e4);
        assert!(
            (metrics[2].1 - sum * sum / (3.0 * sum_sq)).abs() < 1e-5,
            "{metrics:?}"
        );
    }

    /// Equal weights are behaviour cloning at any mean: the effective fraction is 1 for a constant
    /// advantage, and falls as one row's weight grows.
    #[test]
    fn effective_fraction_is_one_for_equal_weights_whatever_their_mean() {
        let log_prob = t(&[-1.0, -1.0, -1.0, -1.0]);
        for adv in [-0.5f32, 0.0, 0.3] {
            let a = awr(&t(&[adv; 4]), &log_prob, 3.0).unwrap();
            assert!(
                (a.effective_fraction().unwrap() - 1.0).abs() < 1e-6,
                "adv {adv}"
            );
        }
        let spread = awr(&t(&[0.0, 0.0, 0.0, 1.0]), &log_prob, 3.0).unwrap();
        let e3 = 3f64.exp();
        let want = (3.0 + e3).powi(2) / (4.0 * (3.0 + e3 * e3));
        let got = spread.effective_fraction().unwrap();
        assert!((got - want).abs() < 1e-5 && got < 0.5, "{got} vs {want}");
    }

    /// The reference numbers of `tools/jax-reference/golden_losses.py` (HIQL's
    /// `compute_value_loss` and `compute_actor_loss` in JAX, float32, on fixed inputs).
    pub(crate) fn golden() -> serde_json::Value {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tools/jax-reference/golden_losses.json");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_str(&text).unwrap()
    }

    /// A JSON list of numbers as f32.
    pub(crate) fn floats(v: &serde_json::Value) -> Vec<f32> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect()
    }

    /// |got − want| within 1e-5 relative (float32 sums in another order).
    pub(crate) fn close(what: &str, got: f64, want: &serde_json::Value) {
        let want = want.as_f64().unwrap();
        assert!(
            (got - want).abs() <= 1e-5 * want.abs().max(1e-3),
            "{what}: {got} vs the reference's {want}"
        );
    }

    #[test]
    fn double_v_loss_gives_the_reference_numbers() {
        let golden = golden();
        let cases = golden["double_v"].as_array().unwrap();
        assert_eq!(cases.len(), 2);
        for case in cases {
            let name = case["name"].as_str().unwrap();
            let inputs = &case["inputs"];
            let pair = |key: &str| -> [Tensor; 2] {
                let rows = inputs[key].as_array().unwrap();
                [t(&floats(&rows[0])), t(&floats(&rows[1]))]
            };
            let reward = (!inputs["reward"].is_null()).then(|| t(&floats(&inputs["reward"])));
            let (loss, metrics) = double_v_loss(
                &pair("online"),
                &pair("next_target"),
                &pair("target"),
                &t(&floats(&inputs["success"])),
                reward.as_ref(),
                case["discount"].as_f64().unwrap(),
                case["expectile"].as_f64().unwrap(),
            )
            .unwrap();
            let out = &case["outputs"];
            close(name, scalar(&loss).unwrap(), &out["loss"]);
            let v_mean = metrics.iter().find(|(k, _)| k == "value/v_mean").unwrap().1;
            close(name, v_mean, &out["v_mean"]);
        }
    }

    #[test]
    fn awr_loss_gives_the_reference_numbers() {
        let golden = golden();
        let cases = golden["awr"].as_array().unwrap();
        assert_eq!(cases.len(), 2);
        for case in cases {
            let name = case["name"].as_str().unwrap();
            let (adv, log_prob) = (
                t(&floats(&case["inputs"]["adv"])),
                t(&floats(&case["inputs"]["log_prob"])),
            );
            let (loss, metrics) = awr_loss(
                "actor",
                &adv,
                &log_prob,
                case["temperature"].as_f64().unwrap(),
            )
            .unwrap();
            let out = &case["outputs"];
            close(name, scalar(&loss).unwrap(), &out["loss"]);
            let get = |k: &str| metrics.iter().find(|(m, _)| m == k).unwrap().1;
            close(name, get("actor/weight_mean"), &out["weight_mean"]);
            close(name, get("actor/adv_mean"), &out["adv_mean"]);
        }
    }
}
