//! TempDATA's networks and how each one reads its inputs.
//!
//! On state observations every network takes the concatenation of its inputs, as in the
//! reference. On pixels (TempDATA `jaxrl_m/vision/VisualEncoders.py`) phi, the skill value, each critic and the
//! actor have an encoder of their own in front, and the skill (and the critic's action) enter as
//! extra image channels broadcast over the image (`unsqueeze_context`). The dynamics model works
//! in latent space and has no encoder; the decoder draws images.

use std::collections::HashMap;

use candle_core::{Tensor, D};

use crate::agents::config::{HilpConfig, RolloutSpace, RunSettings, TempdataConfig};
use crate::agents::mopo::ensemble::StateEnsemble;
use crate::data::Dataset;
use crate::nn::{
    GaussianHead, ImageShape, Mlp, MlpConfig, ParamStore, PixelDecoder, PixelEncoder, Taped,
};

/// All networks of the agent.
pub(crate) struct Networks {
    /// phi ensemble; member 0 is the representation used downstream.
    phi: Vec<Mlp>,
    /// The rollout model (TempDATA; HILP has none).
    model: Option<RolloutModel>,
    skill_value: Mlp,
    critics: Vec<Mlp>,
    pub actor: GaussianHead,
    encoders: Option<Encoders>,
}

/// What the rollouts step through: a latent model, or a dynamics model on raw states. (One
/// value per agent, built once: the variants' size difference costs nothing.)
#[allow(clippy::large_enum_variant)]
pub(crate) enum RolloutModel {
    Latent(LatentModel),
    /// One Gaussian model (s, a) → s′ − s (MOPO's ensemble with one member).
    State(StateEnsemble),
}

/// The decoder h and the latent dynamics ζ, on phi's latent or (naive) on an encoder's own.
pub(crate) struct LatentModel {
    pub decoder: Decoder,
    pub dynamics: GaussianHead,
    /// The naive latent's encoder, trained with the decoder on reconstruction alone; `None`:
    /// the latent is phi member 0.
    pub encoder: Option<Mlp>,
}

impl LatentModel {
    /// The latent that the dynamics steps: the naive encoder's code, or phi member 0's.
    pub fn encode(&self, nets: &Networks, s: &Tensor) -> candle_core::Result<Tensor> {
        match &self.encoder {
            Some(e) => e.forward_frozen(s),
            None => nets.phi_frozen(0, s),
        }
    }
}

/// The pixel encoders, one per network that sees observations.
struct Encoders {
    phi: Vec<PixelEncoder>,
    skill_value: PixelEncoder,
    critics: Vec<PixelEncoder>,
    actor: PixelEncoder,
}

/// The decoder h: latent → state row, or latent → image / 255.
pub(crate) enum Decoder {
    State(Mlp),
    Pixels(PixelDecoder),
}

impl Decoder {
    /// The forward pass with the state decoder's backward taped in `taped`.
    pub fn forward_taped(&self, latent: &Tensor, taped: &mut Taped) -> candle_core::Result<Tensor> {
        match self {
            Decoder::State(m) => m.forward_taped(latent, taped),
            Decoder::Pixels(p) => p.forward(latent),
        }
    }

    /// The forward pass with the parameters held constant: no graph.
    pub fn forward_frozen(&self, latent: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Decoder::State(m) => m.forward_frozen(latent),
            Decoder::Pixels(p) => Ok(p.forward(latent)?.detach()),
        }
    }
}

/// The online parameters, or a target copy's.
fn mlp(
    m: &Mlp,
    x: &Tensor,
    params: Option<&HashMap<String, Tensor>>,
) -> candle_core::Result<Tensor> {
    match params {
        Some(p) => m.forward_with(x, p),
        None => m.forward(x),
    }
}

fn encode(
    e: &PixelEncoder,
    s: &Tensor,
    context: Option<&Tensor>,
    params: Option<&HashMap<String, Tensor>>,
) -> candle_core::Result<Tensor> {
    match params {
        Some(p) => e.forward_with(s, context, p),
        None => e.forward(s, context),
    }
}

/// What the networks' shapes depend on: TempDATA's from `[tempdata]`, HILP's from `[hilp]`.
#[derive(Debug, Clone)]
pub struct NetworkSpec<'a> {
    /// Widths of phi, the skill value, the critics and the decoder.
    pub value_hidden: &'a [usize],
    /// Widths of the actor and the dynamics.
    pub actor_hidden: &'a [usize],
    pub skill_dim: usize,
    pub encoder: Option<crate::nn::EncoderKind>,
    /// The rollout model's space; `None` for networks that never build one (HILP's).
    pub rollout_space: Option<RolloutSpace>,
}

impl<'a> NetworkSpec<'a> {
    /// TempDATA's networks.
    pub fn tempdata(run: &'a RunSettings, cfg: &TempdataConfig) -> NetworkSpec<'a> {
        NetworkSpec {
            value_hidden: &run.value_hidden,
            actor_hidden: &run.actor_hidden,
            skill_dim: cfg.skill_dim,
            encoder: run.encoder,
            rollout_space: Some(cfg.rollout_space),
        }
    }

    /// HILP's: TempDATA's shapes at `hilp.skill_dim` (it builds no rollout model).
    pub fn hilp(run: &'a RunSettings, cfg: &HilpConfig) -> NetworkSpec<'a> {
        NetworkSpec {
            value_hidden: &run.value_hidden,
            actor_hidden: &run.actor_hidden,
            skill_dim: cfg.skill_dim,
            encoder: run.encoder,
            rollout_space: None,
        }
    }
}

impl Networks {
    /// Networks for observations of `obs_dim` values, or for `image`s when `spec.encoder` is
    /// set, with the rollout model of `spec.rollout_space` when `model_data` is given (the state
    /// model standardises by its statistics). Encoders are named under their network
    /// (`phi0.encoder`, ...), so target copies and the per-phase optimisers take them with it.
    pub fn new(
        store: &mut ParamStore,
        cfg: &NetworkSpec<'_>,
        obs_dim: usize,
        act_dim: usize,
        image: Option<ImageShape>,
        model_data: Option<&Dataset>,
    ) -> candle_core::Result<Networks> {
        let (o, a, z) = (obs_dim, act_dim, cfg.skill_dim);
        let encoders = match (cfg.encoder, image) {
            (None, _) => None,
            (Some(kind), None) => return Err(crate::agents::missing_pixels(kind)),
            (Some(kind), Some(im)) => Some(Encoders {
                phi: (0..2)
                    .map(|i| PixelEncoder::new(store, &format!("phi{i}.encoder"), kind, im, 0))
                    .collect::<candle_core::Result<_>>()?,
                skill_value: PixelEncoder::new(store, "skill_value.encoder", kind, im, z)?,
                critics: (0..2)
                    .map(|i| {
                        PixelEncoder::new(store, &format!("critic{i}.encoder"), kind, im, z + a)
                    })
                    .collect::<candle_core::Result<_>>()?,
                actor: PixelEncoder::new(store, "actor.encoder", kind, im, z)?,
            }),
        };
        // Input widths of the heads: the encoder's features, or the concatenated rows.
        let features = encoders.as_ref().map(|e| e.actor.output_dim());
        let (phi_in, sz_in, sza_in) = features.map_or((o, o + z, o + z + a), |f| (f, f, f));
        let phi = (0..2)
            .map(|i| {
                Mlp::new(
                    store,
                    &format!("phi{i}"),
                    MlpConfig::layer_norm(phi_in, cfg.value_hidden, z),
                )
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        let model = match (model_data, cfg.rollout_space) {
            (None, _) => None,
            (Some(_), None) => {
                return Err(candle_core::Error::Msg(
                    "invariant: a rollout model needs a rollout space in the network spec".into(),
                ))
            }
            (Some(data), Some(RolloutSpace::State)) => Some(RolloutModel::State(
                StateEnsemble::new(store, data, 1, cfg.actor_hidden)?,
            )),
            (Some(_), Some(space)) => {
                let decoder = match image.filter(|_| encoders.is_some()) {
                    Some(im) => Decoder::Pixels(PixelDecoder::new(
                        store,
                        "decoder",
                        z,
                        cfg.value_hidden,
                        im,
                    )?),
                    None => Decoder::State(Mlp::new(
                        store,
                        "decoder",
                        MlpConfig::layer_norm(z, cfg.value_hidden, o),
                    )?),
                };
                let dynamics =
                    GaussianHead::new(store, "dynamics", z + a, cfg.actor_hidden, z, -5.0)?;
                let encoder = (space == RolloutSpace::Naive)
                    .then(|| {
                        Mlp::new(
                            store,
                            "ae_encoder",
                            MlpConfig::layer_norm(o, cfg.value_hidden, z),
                        )
                    })
                    .transpose()?;
                Some(RolloutModel::Latent(LatentModel {
                    decoder,
                    dynamics,
                    encoder,
                }))
            }
        };
        let skill_value = Mlp::new(
            store,
            "skill_value",
            MlpConfig::layer_norm(sz_in, cfg.value_hidden, 1),
        )?;
        let critics = (0..2)
            .map(|i| {
                Mlp::new(
                    store,
                    &format!("critic{i}"),
                    MlpConfig::layer_norm(sza_in, cfg.value_hidden, 1),
                )
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        let actor = GaussianHead::new(store, "actor", sz_in, cfg.actor_hidden, a, -5.0)?;
        Ok(Networks {
            phi,
            model,
            skill_value,
            critics,
            actor,
            encoders,
        })
    }

    /// Whether the networks read images.
    pub fn pixels(&self) -> bool {
        self.encoders.is_some()
    }

    /// The rollout model; an error for networks built without one.
    pub fn rollout_model(&self) -> candle_core::Result<&RolloutModel> {
        self.model
            .as_ref()
            .ok_or_else(|| candle_core::Error::Msg("these networks have no rollout model".into()))
    }

    /// The actor's deterministic action toward each goal along the skill
    /// w* = (phi(g) − phi(s)) / ‖phi(g) − phi(s)‖ (TempDATA and HILP alike).
    ///
    /// # Shapes
    /// `s, g: (batch, obs)` → `(batch, act_dim)`, clipped to [−1, 1].
    pub fn act_toward(&self, s: &Tensor, g: &Tensor) -> candle_core::Result<Tensor> {
        let diff = (self.phi_frozen(0, g)? - self.phi_frozen(0, s)?)?;
        // The reference divides without an epsilon; a floor keeps s == g from producing NaN.
        let norm = diff.sqr()?.sum_keepdim(D::Minus1)?.sqrt()?.maximum(1e-6)?;
        let w = diff.broadcast_div(&norm)?;
        self.act_along(s, &w)
    }

    /// The actor's deterministic action along skills `z`, clipped to [−1, 1].
    ///
    /// # Shapes
    /// `s: (batch, obs)`, `z: (batch, skill_dim)` → `(batch, act_dim)`.
    pub fn act_along(&self, s: &Tensor, z: &Tensor) -> candle_core::Result<Tensor> {
        self.actor
            .mean_frozen(&self.actor_input(s, z)?)?
            .clamp(-1.0, 1.0)
    }

    /// ‖phi(s) − phi(g)‖, the mean over both members: the learned temporal distance.
    ///
    /// # Shapes
    /// `s, g: (batch, obs)` → `(batch)`.
    pub fn latent_distance(&self, s: &Tensor, g: &Tensor) -> candle_core::Result<Tensor> {
        let members = (0..2)
            .map(|i| {
                (self.phi_frozen(i, s)? - self.phi_frozen(i, g)?)?
                    .sqr()?
                    .sum(D::Minus1)?
                    .sqrt()
            })
            .collect::<candle_core::Result<Vec<_>>>()?;
        Tensor::stack(&members, 0)?.mean(0)
    }

    /// phi member `i` of observations, online or from a target copy.
    ///
    /// # Shapes
    /// `s: (batch, obs)` → `(batch, skill_dim)`.
    pub fn phi(
        &self,
        i: usize,
        s: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        match &self.encoders {
            None => mlp(&self.phi[i], s, params),
            Some(e) => mlp(&self.phi[i], &encode(&e.phi[i], s, None, params)?, params),
        }
    }

    /// phi member `i` online, its backward taped in `taped` (on pixels the gradient goes on
    /// into the encoder through the graph).
    pub fn phi_taped(
        &self,
        i: usize,
        s: &Tensor,
        taped: &mut Taped,
    ) -> candle_core::Result<Tensor> {
        match &self.encoders {
            None => self.phi[i].forward_taped(s, taped),
            Some(e) => self.phi[i].forward_taped(&e.phi[i].forward(s, None)?, taped),
        }
    }

    /// phi member `i` online, held constant: no graph.
    pub fn phi_frozen(&self, i: usize, s: &Tensor) -> candle_core::Result<Tensor> {
        match &self.encoders {
            None => self.phi[i].forward_frozen(s),
            Some(_) => Ok(self.phi(i, s, None)?.detach()),
        }
    }

    /// V(s, z) → `(batch)`, its backward taped in `taped` where the input is data; rows from
    /// `grad_rows` on are held constant (read detached by the loss).
    pub fn skill_value(
        &self,
        s: &Tensor,
        z: &Tensor,
        grad_rows: usize,
        taped: &mut Taped,
    ) -> candle_core::Result<Tensor> {
        let x = match &self.encoders {
            None => Tensor::cat(&[s, z], D::Minus1)?,
            Some(e) => e.skill_value.forward(s, Some(z))?,
        };
        self.skill_value
            .forward_taped_rows(&x, grad_rows, taped)?
            .squeeze(D::Minus1)
    }

    /// Q_i(s, z, a), online or from a target copy → `(batch)`.
    pub fn critic(
        &self,
        i: usize,
        s: &Tensor,
        z: &Tensor,
        a: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        let x = match &self.encoders {
            None => Tensor::cat(&[s, z, a], D::Minus1)?,
            Some(e) => encode(
                &e.critics[i],
                s,
                Some(&Tensor::cat(&[z, a], D::Minus1)?),
                params,
            )?,
        };
        mlp(&self.critics[i], &x, params)?.squeeze(D::Minus1)
    }

    /// Q_i(s, z, a) online, its backward taped in `taped` where the input is data.
    pub fn critic_taped(
        &self,
        i: usize,
        s: &Tensor,
        z: &Tensor,
        a: &Tensor,
        taped: &mut Taped,
    ) -> candle_core::Result<Tensor> {
        let x = match &self.encoders {
            None => Tensor::cat(&[s, z, a], D::Minus1)?,
            Some(e) => e.critics[i].forward(s, Some(&Tensor::cat(&[z, a], D::Minus1)?))?,
        };
        self.critics[i].forward_taped(&x, taped)?.squeeze(D::Minus1)
    }

    /// The actor head's input for observations `s` and skills `z`.
    pub fn actor_input(&self, s: &Tensor, z: &Tensor) -> candle_core::Result<Tensor> {
        match &self.encoders {
            None => Tensor::cat(&[s, z], D::Minus1),
            Some(e) => e.actor.forward(s, Some(z)),
        }
    }

    /// The decoder's reconstruction target for observations `s`: images and (with the
    /// reference's quirk) states are divided by 255.
    pub fn recon_target(&self, s: &Tensor, div255_states: bool) -> candle_core::Result<Tensor> {
        if self.pixels() || div255_states {
            s / 255.0
        } else {
            Ok(s.clone())
        }
    }
}
