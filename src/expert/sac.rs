//! Soft actor-critic (Haarnoja et al. 2018, with the learned temperature of the 2019 version) on
//! the shared nn blocks: a tanh-squashed Gaussian actor with state-dependent log-std, twin
//! critics with Polyak targets, and one Adam over all parameters (the three losses touch
//! disjoint parameters: each loss sees the other networks only through detached copies).

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor, Var, D};
use rand::Rng as _;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::data::Matrix;
use crate::nn::{Mlp, MlpConfig, ParamStore, Trainable};
use crate::rng;

const LOG_2PI: f64 = 1.837_877_066_409_345_5;
const LOG_STD_RANGE: (f64, f64) = (-5.0, 2.0);

/// SAC hyper-parameters (the SAC paper's defaults unless noted).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    pub hidden: Vec<usize>,
    pub batch_size: usize,
    pub lr: f64,
    pub discount: f64,
    pub tau: f64,
    /// Entropy target per action dimension (−1 per dimension: −|A|).
    pub target_entropy_per_dim: f64,
    pub initial_log_alpha: f64,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: vec![256, 256],
            batch_size: 256,
            lr: 3e-4,
            discount: 0.99,
            tau: 0.005,
            target_entropy_per_dim: -1.0,
            initial_log_alpha: 0.0,
        }
    }
}

/// A batch of transitions for one update.
pub struct SacBatch {
    pub obs: Matrix,
    pub actions: Matrix,
    pub rewards: Vec<f32>,
    pub next_obs: Matrix,
    /// 1 where the episode ended by falling (no bootstrap), else 0.
    pub dones: Vec<f32>,
}

pub struct Sac {
    cfg: SacConfig,
    device: Device,
    params: Trainable,
    actor: Mlp,
    critics: Vec<Mlp>,
    log_alpha: Var,
    act_dim: usize,
    seed: u64,
}

impl Sac {
    pub fn new(
        cfg: &SacConfig,
        obs_dim: usize,
        act_dim: usize,
        seed: u64,
        device: &Device,
    ) -> candle_core::Result<Sac> {
        let mut store = ParamStore::new(device.clone(), rng::stream_seed(seed, "sac-init", 0));
        let actor = Mlp::new(
            &mut store,
            "actor",
            MlpConfig::relu(
                obs_dim,
                &[cfg.hidden.as_slice(), &[2 * act_dim]].concat(),
                false,
            ),
        )?;
        let critics = (0..2)
            .map(|i| {
                Mlp::new(
                    &mut store,
                    &format!("critic{i}"),
                    MlpConfig::relu(
                        obs_dim + act_dim,
                        &[cfg.hidden.as_slice(), &[1]].concat(),
                        false,
                    ),
                )
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        let log_alpha = store.constant("log_alpha", 1, cfg.initial_log_alpha as f32)?;
        let params = Trainable::new(store, ["critic0", "critic1"], cfg.lr)?
            .with_optimizer_file("adam.safetensors");
        Ok(Sac {
            cfg: cfg.clone(),
            device: device.clone(),
            params,
            actor,
            critics,
            log_alpha,
            act_dim,
            seed,
        })
    }

    fn tensor(&self, m: &Matrix) -> candle_core::Result<Tensor> {
        Tensor::from_slice(&m.data, (m.rows, m.cols), &self.device)
    }

    /// Mean and clamped log-std of the pre-tanh Gaussian.
    fn head(
        &self,
        obs: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let out = match params {
            Some(p) => self.actor.forward_with(obs, p)?,
            None => self.actor.forward(obs)?,
        };
        let mean = out.narrow(D::Minus1, 0, self.act_dim)?;
        let log_std = out
            .narrow(D::Minus1, self.act_dim, self.act_dim)?
            .clamp(LOG_STD_RANGE.0, LOG_STD_RANGE.1)?;
        Ok((mean, log_std))
    }

    /// Reparameterised sample a = tanh(μ + σ·ε) with its log-probability.
    fn sample(
        &self,
        obs: &Tensor,
        noise: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let (mean, log_std) = self.head(obs, params)?;
        let u = (mean + (log_std.exp()? * noise)?)?;
        let a = u.tanh()?;
        let gauss = ((noise.sqr()? * -0.5)? - &log_std)?.sum(D::Minus1)?
            - 0.5 * LOG_2PI * self.act_dim as f64;
        let squash = ((a.sqr()?.affine(-1.0, 1.0 + 1e-6))?.log()?).sum(D::Minus1)?;
        Ok((a, (gauss? - squash)?))
    }

    fn min_q(
        &self,
        obs: &Tensor,
        act: &Tensor,
        params: &HashMap<String, Tensor>,
    ) -> candle_core::Result<Tensor> {
        let x = Tensor::cat(&[obs, act], D::Minus1)?;
        let q0 = self.critics[0]
            .forward_with(&x, params)?
            .squeeze(D::Minus1)?;
        let q1 = self.critics[1]
            .forward_with(&x, params)?
            .squeeze(D::Minus1)?;
        q0.minimum(&q1)
    }

    fn noise(&self, rows: usize, name: &str, step: u64) -> candle_core::Result<Tensor> {
        let mut r = rng::stream(self.seed, name, step);
        let v: Vec<f32> = (0..rows * self.act_dim)
            .map(|_| r.sample::<f32, _>(StandardNormal))
            .collect();
        Tensor::from_slice(&v, (rows, self.act_dim), &self.device)
    }

    /// One gradient update on `b`; `step` seeds its noise. Returns named metrics.
    pub fn update(&mut self, b: &SacBatch, step: u64) -> candle_core::Result<Vec<(String, f64)>> {
        let n = b.obs.rows;
        let (s, a, s2) = (
            self.tensor(&b.obs)?,
            self.tensor(&b.actions)?,
            self.tensor(&b.next_obs)?,
        );
        let r = Tensor::from_slice(&b.rewards, n, &self.device)?;
        let not_done = Tensor::from_slice(&b.dones, n, &self.device)?.affine(-1.0, 1.0)?;
        let alpha = self.log_alpha.as_tensor().exp()?.detach();
        let alpha_s = alpha.to_vec1::<f32>()?[0] as f64;
        let actor_now = self.params.store.detached("actor");
        let critics_now: HashMap<String, Tensor> = (0..2)
            .flat_map(|i| self.params.store.detached(&format!("critic{i}")))
            .collect();

        // Critic target: r + γ·(1 − done)·(min Q_target(s′, a′) − α·log π(a′|s′)), a′ ~ π(s′).
        let (a2, logp2) = self.sample(
            &s2,
            &self.noise(n, "sac-target-noise", step)?,
            Some(&actor_now),
        )?;
        let soft_v = (self.min_q(&s2, &a2, &self.params.target)? - (logp2 * alpha_s)?)?;
        let y = (r + (not_done * self.cfg.discount)?.mul(&soft_v)?)?.detach();
        let x = Tensor::cat(&[&s, &a], D::Minus1)?;
        let mut critic_loss = Tensor::zeros((), candle_core::DType::F32, &self.device)?;
        let mut q_mean = 0.0;
        for c in &self.critics {
            let q = c.forward(&x)?.squeeze(D::Minus1)?;
            q_mean += q.mean_all()?.to_scalar::<f32>()? as f64 / 2.0;
            critic_loss = (critic_loss + (q - &y)?.sqr()?.mean_all()?)?;
        }

        // Actor: α·log π(ã|s) − min Q(s, ã) through the critics' current (detached) weights.
        let (a_new, logp) = self.sample(&s, &self.noise(n, "sac-actor-noise", step)?, None)?;
        let actor_loss =
            ((&logp * alpha_s)? - self.min_q(&s, &a_new, &critics_now)?)?.mean_all()?;

        // Temperature: drive the policy's entropy toward the target.
        let target_entropy = self.cfg.target_entropy_per_dim * self.act_dim as f64;
        let entropy_gap = (logp.detach() + target_entropy)?;
        let alpha_loss = self
            .log_alpha
            .as_tensor()
            .broadcast_mul(&entropy_gap)?
            .mean_all()?
            .neg()?;

        let total = ((&critic_loss + &actor_loss)? + &alpha_loss)?;
        let grads = total.backward()?;
        self.params.step(&grads)?;
        self.params.polyak(self.cfg.tau)?;
        Ok(vec![
            (
                "sac/critic_loss".into(),
                critic_loss.to_scalar::<f32>()? as f64,
            ),
            (
                "sac/actor_loss".into(),
                actor_loss.to_scalar::<f32>()? as f64,
            ),
            ("sac/alpha".into(), alpha_s),
            (
                "sac/entropy".into(),
                -(logp.mean_all()?.to_scalar::<f32>()? as f64),
            ),
            ("sac/q_mean".into(), q_mean),
        ])
    }

    /// Actions for a batch of inputs: the squashed mean (`explore = None`) or a sample seeded by
    /// `(name, step)`.
    pub fn act(&self, obs: &Matrix, explore: Option<(&str, u64)>) -> candle_core::Result<Matrix> {
        let x = self.tensor(obs)?;
        let a = match explore {
            None => self.head(&x, None)?.0.tanh()?,
            Some((name, step)) => self.sample(&x, &self.noise(obs.rows, name, step)?, None)?.0,
        };
        let (rows, cols) = a.dims2()?;
        Ok(Matrix::new(rows, cols, a.flatten_all()?.to_vec1::<f32>()?))
    }

    /// Saves weights, target critics and optimiser state into `dir`.
    pub fn save(&self, dir: &Path) -> candle_core::Result<()> {
        self.params.save(dir)
    }

    /// Restores what [`Sac::save`] wrote.
    pub fn load(&mut self, dir: &Path) -> candle_core::Result<()> {
        self.params.load(dir)
    }

    /// Loads only the actor (for evaluation and data collection from a weights file).
    pub fn load_weights(&mut self, path: &Path) -> candle_core::Result<()> {
        self.params.store.load_under(path, "actor")
    }

    /// The actor's weights from safetensors bytes (`source` names them in errors).
    pub fn load_weights_bytes(&mut self, bytes: &[u8], source: &str) -> candle_core::Result<()> {
        self.params.store.load_bytes_under(bytes, source, "actor")
    }

    /// Writes the actor's weights alone (the deployable controller).
    pub fn save_actor(&self, path: &Path) -> candle_core::Result<()> {
        let map: HashMap<String, Tensor> = self
            .params
            .store
            .params_under("actor")
            .into_iter()
            .map(|(n, v)| (n, v.as_tensor().clone()))
            .collect();
        candle_core::safetensors::save(&map, path)
    }
}
