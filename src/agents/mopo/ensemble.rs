//! The probabilistic dynamics ensemble of MBPO and MOPO (Janner et al., 2019; Yu et al., 2020):
//! K swish MLPs, each predicting a diagonal Gaussian over the state change s′ − s from (s, a),
//! with inputs and outputs standardised by the dataset's statistics. Each log-variance is softly
//! held between two learned bounds shared by the members, as MBPO's `BNN` does.

use candle_core::{Device, Tensor, Var, D};

use crate::agents::{scalar, to_tensor, Metrics};
use crate::data::{Dataset, Matrix};
use crate::nn::{Activation, Mlp, MlpConfig, ParamStore};

/// MBPO's initial log-variance bounds.
const MAX_LOGVAR_INIT: f32 = 0.5;
const MIN_LOGVAR_INIT: f32 = -10.0;
/// Weight of the bound term `Σ max_logvar − Σ min_logvar` in the loss (MBPO 0.01).
const BOUND_COEF: f64 = 0.01;

/// The ensemble and its normalisation.
pub struct StateEnsemble {
    members: Vec<Mlp>,
    max_logvar: Var,
    min_logvar: Var,
    obs_dim: usize,
    /// Mean and standard deviation of the inputs [s, a] and of the targets s′ − s, `(1, n)`.
    input_stats: (Tensor, Tensor),
    target_stats: (Tensor, Tensor),
}

/// Per-member Gaussians over the next state.
pub struct Prediction {
    /// The predicted next state s + E[Δs] per member, `(batch, obs_dim)` each.
    pub next_mean: Vec<Tensor>,
    /// The standard deviation of that prediction in state units, per member.
    pub std: Vec<Tensor>,
}

/// Column means and standard deviations of `m` as `(1, cols)` tensors (std floored at 1e-6,
/// so a constant column does not divide by zero).
fn column_stats(m: &Matrix, device: &Device) -> candle_core::Result<(Tensor, Tensor)> {
    let t = to_tensor(m, device)?;
    let mean = t.mean_keepdim(0)?;
    let std = t
        .broadcast_sub(&mean)?
        .sqr()?
        .mean_keepdim(0)?
        .sqrt()?
        .maximum(1e-6)?;
    Ok((mean, std))
}

/// softplus(x) = log(1 + eˣ), written so that a large |x| neither overflows nor loses the tail.
fn softplus(x: &Tensor) -> candle_core::Result<Tensor> {
    x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
}

impl StateEnsemble {
    pub fn new(
        store: &mut ParamStore,
        data: &Dataset,
        members: usize,
        hidden: &[usize],
    ) -> candle_core::Result<StateEnsemble> {
        let (o, a) = (data.obs_dim(), data.act_dim());
        let device = store.device().clone();
        let mut inputs = Matrix::with_cols(o + a);
        let mut deltas = Matrix::with_cols(o);
        for i in 0..data.len() {
            let (s, s2) = (data.observations.row(i), data.next_observations.row(i));
            inputs.push_row(&[s, data.actions.row(i)].concat());
            deltas.push_row(&s2.iter().zip(s).map(|(n, c)| n - c).collect::<Vec<_>>());
        }
        let config = MlpConfig {
            input: o + a,
            widths: [hidden, &[2 * o]].concat(),
            activation: Activation::Swish,
            layer_norm: false,
            activate_final: false,
        };
        let members = (0..members)
            .map(|k| Mlp::new(store, &format!("model{k}"), config.clone()))
            .collect::<candle_core::Result<_>>()?;
        Ok(StateEnsemble {
            members,
            max_logvar: store.constant("model.max_logvar", o, MAX_LOGVAR_INIT)?,
            min_logvar: store.constant("model.min_logvar", o, MIN_LOGVAR_INIT)?,
            obs_dim: o,
            input_stats: column_stats(&inputs, &device)?,
            target_stats: column_stats(&deltas, &device)?,
        })
    }

    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Member `k`'s standardised mean and bounded log-variance for raw `s`, `a`.
    ///
    /// # Shapes
    /// `s: (batch, obs_dim)`, `a: (batch, act_dim)` → two `(batch, obs_dim)`.
    fn forward(&self, k: usize, s: &Tensor, a: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let (mean, std) = &self.input_stats;
        let x = Tensor::cat(&[s, a], D::Minus1)?
            .broadcast_sub(mean)?
            .broadcast_div(std)?;
        let out = self.members[k].forward(&x)?;
        let o = self.obs_dim;
        let raw = out.narrow(D::Minus1, o, o)?;
        let max = self.max_logvar.as_tensor();
        let min = self.min_logvar.as_tensor();
        let logvar = softplus(&max.broadcast_sub(&raw)?)?
            .neg()?
            .broadcast_add(max)?;
        let logvar = softplus(&logvar.broadcast_sub(min)?)?.broadcast_add(min)?;
        Ok((out.narrow(D::Minus1, 0, o)?, logvar))
    }

    /// The standardised target (s′ − s − mean) / std.
    fn target(&self, s: &Tensor, s2: &Tensor) -> candle_core::Result<Tensor> {
        let (mean, std) = &self.target_stats;
        (s2 - s)?.broadcast_sub(mean)?.broadcast_div(std)
    }

    /// MBPO's loss: per member the Gaussian negative log-likelihood (up to constants)
    /// mean((μ − y)²·e^(−log σ²) + log σ²), summed over the members, plus 0.01·(Σ max − Σ min) of
    /// the log-variance bounds. Member k trains on its own batch `batches[k]` = (s, a, s′).
    pub fn loss(
        &self,
        batches: &[(Tensor, Tensor, Tensor)],
    ) -> candle_core::Result<(Tensor, Metrics)> {
        let mut loss = Tensor::zeros((), candle_core::DType::F32, self.max_logvar.device())?;
        let mut mse = 0.0;
        for (k, (s, a, s2)) in batches.iter().enumerate() {
            let (mean, logvar) = self.forward(k, s, a)?;
            let sq = (mean - self.target(s, s2)?)?.sqr()?;
            mse += scalar(&sq.mean_all()?)?;
            let nll = ((sq * logvar.neg()?.exp()?)? + &logvar)?.mean_all()?;
            loss = (loss + nll)?;
        }
        let bounds =
            (self.max_logvar.as_tensor().sum_all()? - self.min_logvar.as_tensor().sum_all()?)?;
        let loss = (loss + (bounds * BOUND_COEF)?)?;
        let metrics = vec![
            ("model/loss".into(), scalar(&loss)?),
            ("model/train_mse".into(), mse / batches.len() as f64),
        ];
        Ok((loss, metrics))
    }

    /// Each member's mean squared error (standardised units) of its mean on `(s, a, s′)`.
    pub fn mse(&self, s: &Tensor, a: &Tensor, s2: &Tensor) -> candle_core::Result<Vec<f64>> {
        let y = self.target(s, s2)?;
        (0..self.len())
            .map(|k| scalar(&(self.forward(k, s, a)?.0 - &y)?.sqr()?.mean_all()?))
            .collect()
    }

    /// Every member's Gaussian over s′, in state units, without a graph.
    pub fn predict(&self, s: &Tensor, a: &Tensor) -> candle_core::Result<Prediction> {
        let (mean, std) = &self.target_stats;
        let mut out = Prediction {
            next_mean: Vec::with_capacity(self.len()),
            std: Vec::with_capacity(self.len()),
        };
        for k in 0..self.len() {
            let (m, logvar) = self.forward(k, s, a)?;
            let delta = m.broadcast_mul(std)?.broadcast_add(mean)?;
            out.next_mean.push((s + delta)?.detach());
            out.std
                .push((logvar * 0.5)?.exp()?.broadcast_mul(std)?.detach());
        }
        Ok(out)
    }
}

impl Prediction {
    /// MOPO's uncertainty u(s, a) = max over members of ‖σ_k(s, a)‖₂, one value per row.
    pub fn penalty(&self) -> candle_core::Result<Tensor> {
        let norms = self
            .std
            .iter()
            .map(|s| s.sqr()?.sum(D::Minus1)?.sqrt())
            .collect::<candle_core::Result<Vec<_>>>()?;
        Tensor::stack(&norms, 0)?.max(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softplus_is_stable_at_both_ends() {
        let x = Tensor::new(&[-100.0f32, 0.0, 2.0, 100.0], &Device::Cpu).unwrap();
        let y = softplus(&x).unwrap().to_vec1::<f32>().unwrap();
        let want = [0.0, 2f32.ln(), (1.0 + 2f32.exp()).ln(), 100.0];
        for (g, w) in y.iter().zip(want) {
            assert!((g - w).abs() < 1e-5, "{y:?}");
        }
    }

    #[test]
    fn penalty_is_the_largest_std_norm_over_members() {
        let d = Device::Cpu;
        let p = Prediction {
            next_mean: vec![],
            std: vec![
                Tensor::new(&[[3.0f32, 4.0], [0.0, 1.0]], &d).unwrap(),
                Tensor::new(&[[1.0f32, 0.0], [0.0, 2.0]], &d).unwrap(),
            ],
        };
        assert_eq!(p.penalty().unwrap().to_vec1::<f32>().unwrap(), [5.0, 2.0]);
    }
}
