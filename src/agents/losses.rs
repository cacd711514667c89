//! Loss pieces shared by the agents.

use candle_core::Tensor;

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

#[cfg(test)]
mod tests {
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
}
