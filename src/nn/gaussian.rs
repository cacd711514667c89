//! The reference `Policy` / `DynamicModel` head: a ReLU trunk (activated output), a mean layer
//! with init scale 1e-2, and a state-independent learned log-std clipped to [log_std_min, 2].
//! No tanh squashing.

use candle_core::{Tensor, Var, D};

use super::layers::{Dense, Mlp, MlpConfig};
use super::store::ParamStore;
use super::taped::Taped;

/// A diagonal Gaussian conditioned on its input.
#[derive(Clone)]
pub struct GaussianHead {
    trunk: Mlp,
    mean: Dense,
    log_std: Var,
    log_std_min: f64,
    output: usize,
}

/// log(2π).
const LOG_2PI: f64 = 1.837_877_066_409_345_5;

impl GaussianHead {
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        input: usize,
        hidden: &[usize],
        output: usize,
        log_std_min: f64,
    ) -> candle_core::Result<GaussianHead> {
        let trunk = Mlp::new(
            store,
            &format!("{name}.trunk"),
            MlpConfig::relu(input, hidden, true),
        )?;
        let last = *hidden.last().unwrap_or(&input);
        let mean = Dense::new(store, &format!("{name}.mean"), last, output, 1e-2)?;
        let log_std = store.constant(&format!("{name}.log_std"), output, 0.0)?;
        Ok(GaussianHead {
            trunk,
            mean,
            log_std,
            log_std_min,
            output,
        })
    }

    pub fn output_dim(&self) -> usize {
        self.output
    }

    /// The mean (the temperature-0 action).
    ///
    /// # Shapes
    /// `x: (batch, input)` → `(batch, output)`.
    pub fn mean(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.mean.forward(&self.trunk.forward(x)?)
    }

    /// The mean with the parameters held constant (rollouts, evaluation): no graph.
    pub fn mean_frozen(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.trunk.forward_frozen_then(x, &self.mean)
    }

    /// The clipped log-std vector.
    pub fn log_std(&self) -> candle_core::Result<Tensor> {
        self.log_std.as_tensor().clamp(self.log_std_min, 2.0)
    }

    /// Log-density of `y` under N(mean(x), diag(exp(log_std))²), summed over dimensions.
    ///
    /// # Shapes
    /// `x: (batch, input)`, `y: (batch, output)` → `(batch)`.
    pub fn log_prob(&self, x: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
        self.log_density(&self.mean(x)?, y)
    }

    /// [`GaussianHead::log_prob`] with the trunk's backward taped in `taped`.
    pub fn log_prob_taped(
        &self,
        x: &Tensor,
        y: &Tensor,
        taped: &mut Taped,
    ) -> candle_core::Result<Tensor> {
        Ok(self.mean_and_log_prob_taped(x, y, taped)?.1)
    }

    /// The mean (still in the graph) and [`GaussianHead::log_prob_taped`], for a caller that
    /// also reads the mean.
    pub fn mean_and_log_prob_taped(
        &self,
        x: &Tensor,
        y: &Tensor,
        taped: &mut Taped,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let mean = self.trunk.forward_taped_then(x, &self.mean, taped)?;
        let log_prob = self.log_density(&mean, y)?;
        Ok((mean, log_prob))
    }

    fn log_density(&self, mean: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
        let log_std = self.log_std()?;
        let z = (y - mean)?.broadcast_div(&log_std.exp()?)?;
        let per_dim = (z.sqr()? * -0.5)?.broadcast_sub(&log_std)?;
        per_dim.sum(D::Minus1)? - 0.5 * LOG_2PI * self.output as f64
    }
}
