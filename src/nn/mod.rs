//! Neural-network building blocks on candle: layers, the MLP variants of the reference code,
//! the Gaussian policy head, Adam with serialisable state, Polyak averaging, and a parameter
//! store that saves and loads safetensors.
//!
//! Every network is built through a [`ParamStore`], which names each parameter
//! (`actor.layer0.weight`, ...) so that the optimiser, target copies and checkpoints all work by
//! name. The device is a parameter everywhere: CPU now, CUDA later.

mod adam;
mod conv;
mod decoder;
mod fused;
mod gaussian;
#[allow(unsafe_code)]
mod gemm;
mod inplace;
mod layers;
mod patches;
mod simd;
mod store;
mod taped;
mod trainable;

pub use adam::{Adam, AdamConfig};
pub use conv::{EncoderKind, ImageShape, PixelEncoder};
pub use decoder::PixelDecoder;
pub use fused::bias_gelu_layer_norm;
pub use gaussian::GaussianHead;
pub use layers::{layer_norm, Activation, Dense, Mlp, MlpConfig, Params};
pub use patches::{bias_gelu, patches, Window};
pub use store::{load_targets, polyak_update, ParamStore};
pub use taped::{Tape, Taped};
pub use trainable::Trainable;

/// Errors of the network code (candle errors carry their own text).
pub type Result<T> = candle_core::Result<T>;
