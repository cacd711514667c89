//! Convolutional encoders for pixel observations (TempDATA `jaxrl_m/vision/VisualEncoders.py`; HILP's `impala_small`):
//!
//! - [`EncoderKind::Conv`], the reference `VisualEncoder`: /255, then Conv 32 → 64 → 128 (3×3,
//!   stride 2, `SAME`, GELU after each), flatten, Dense 1024 with no activation. 64×64 becomes
//!   8×8×128.
//! - [`EncoderKind::ImpalaSmall`], HILP's `impala_small`: /255, then three stacks of (16, 32, 32)
//!   channels. Each stack is Conv 3×3 → max-pool 3×3 stride 2 → one residual block
//!   (ReLU → Conv → ReLU → Conv, plus the skip). Then ReLU and flatten. 64×64 becomes 8×8×32.
//!
//! Images come in as flat rows of `H·W·C` values in 0..=255, in row-major HWC order (the order the
//! renderer writes). Extra per-sample context (a skill, an action) can be broadcast over the
//! image as more channels before the /255, as the reference's `unsqueeze_context` does.
//!
//! Every convolution is patches × kernel on NHWC ([`super::patches`]), one GEMM per layer.

use std::collections::HashMap;

use candle_core::{Tensor, Var, D};
use serde::{Deserialize, Serialize};

use super::layers::Dense;
use super::patches::{bias_gelu, max_pool, patches, Window};
use super::store::ParamStore;

/// Which pixel encoder sits in front of the networks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EncoderKind {
    /// The reference `VisualEncoder` (3 stride-2 convs + Dense 1024).
    Conv,
    /// HILP's IMPALA-small (3 conv/max-pool/residual stacks).
    ImpalaSmall,
}

crate::choice::impl_choice!(EncoderKind {
    Conv => "conv", "the reference VisualEncoder (3 stride-2 convs + Dense 1024)";
    ImpalaSmall => "impala-small", "HILP's IMPALA-small (3 conv/max-pool/residual stacks)";
});

/// Image geometry: height, width, channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ImageShape {
    pub height: usize,
    pub width: usize,
    pub channels: usize,
}

impl ImageShape {
    /// 64×64 RGB, the pixel Kitchen's observations.
    pub const KITCHEN: ImageShape = ImageShape {
        height: 64,
        width: 64,
        channels: 3,
    };

    /// Values per flat image row.
    pub fn len(&self) -> usize {
        self.height * self.width * self.channels
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A square convolution with `SAME` padding on NHWC, kernel stored as (k·k·C_in, C_out).
#[derive(Clone)]
struct Conv2d {
    name: String,
    window: Window,
    kernel: Var,
    bias: Var,
}

/// What follows a convolution.
#[derive(Clone, Copy, PartialEq)]
enum After {
    Nothing,
    Gelu,
}

impl Conv2d {
    fn new(
        store: &mut ParamStore,
        name: &str,
        input: usize,
        output: usize,
        window: Window,
    ) -> candle_core::Result<Conv2d> {
        let fan_in = window.size * window.size * input;
        let kernel = store.fan_in_weight(&format!("{name}.kernel"), fan_in, output)?;
        let bias = store.constant(&format!("{name}.bias"), output, 0.0)?;
        Ok(Conv2d {
            name: name.into(),
            window,
            kernel,
            bias,
        })
    }

    fn forward(
        &self,
        x: &Tensor,
        after: After,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        let (kernel, bias) = match params {
            Some(p) => (
                lookup(p, &format!("{}.kernel", self.name))?,
                lookup(p, &format!("{}.bias", self.name))?,
            ),
            None => (self.kernel.as_tensor(), self.bias.as_tensor()),
        };
        let cols = patches(x, self.window, 0.0)?;
        let (b, ho, wo, row) = cols.dims4()?;
        let out = cols.reshape((b * ho * wo, row))?.matmul(kernel)?;
        let out = match after {
            After::Gelu => bias_gelu(&out, bias)?,
            After::Nothing => out.broadcast_add(bias)?,
        };
        out.reshape((b, ho, wo, kernel.dim(1)?))
    }
}

fn lookup<'a>(params: &'a HashMap<String, Tensor>, name: &str) -> candle_core::Result<&'a Tensor> {
    params
        .get(name)
        .ok_or_else(|| candle_core::Error::Msg(format!("target copy lacks parameter {name}")))
}

/// One IMPALA stack: conv, pool, residual block.
#[derive(Clone)]
struct ImpalaStack {
    conv: Conv2d,
    res: [Conv2d; 2],
}

impl ImpalaStack {
    fn forward(
        &self,
        x: &Tensor,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        let h = max_pool(
            &self.conv.forward(x, After::Nothing, params)?,
            Window { size: 3, stride: 2 },
        )?;
        let r = self.res[0].forward(&h.relu()?, After::Nothing, params)?;
        let r = self.res[1].forward(&r.relu()?, After::Nothing, params)?;
        h + r
    }
}

#[derive(Clone)]
enum Layers {
    Conv { convs: Vec<Conv2d>, dense: Dense },
    Impala(Vec<ImpalaStack>),
}

/// A pixel encoder: flat image rows (plus optional context channels) → feature rows.
#[derive(Clone)]
pub struct PixelEncoder {
    pub name: String,
    image: ImageShape,
    context: usize,
    layers: Layers,
    output: usize,
}

impl PixelEncoder {
    /// An encoder for images of `image` with `context` extra broadcast channels.
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        kind: EncoderKind,
        image: ImageShape,
        context: usize,
    ) -> candle_core::Result<PixelEncoder> {
        let s2 = Window { size: 3, stride: 2 };
        let s1 = Window { size: 3, stride: 1 };
        let mut channels = image.channels + context;
        let (mut h, mut w) = (image.height, image.width);
        let (layers, output) = match kind {
            EncoderKind::Conv => {
                let mut convs = Vec::new();
                for (i, out) in [32, 64, 128].into_iter().enumerate() {
                    convs.push(Conv2d::new(
                        store,
                        &format!("{name}.conv{i}"),
                        channels,
                        out,
                        s2,
                    )?);
                    (channels, h, w) = (out, s2.out(h), s2.out(w));
                }
                let dense =
                    Dense::new_fan_in(store, &format!("{name}.dense"), h * w * channels, 1024)?;
                (Layers::Conv { convs, dense }, 1024)
            }
            EncoderKind::ImpalaSmall => {
                let mut stacks = Vec::new();
                for (i, out) in [16, 32, 32].into_iter().enumerate() {
                    let p = format!("{name}.stack{i}");
                    let conv = Conv2d::new(store, &format!("{p}.conv"), channels, out, s1)?;
                    let res = [
                        Conv2d::new(store, &format!("{p}.res0"), out, out, s1)?,
                        Conv2d::new(store, &format!("{p}.res1"), out, out, s1)?,
                    ];
                    stacks.push(ImpalaStack { conv, res });
                    (channels, h, w) = (out, s2.out(h), s2.out(w));
                }
                (Layers::Impala(stacks), h * w * channels)
            }
        };
        Ok(PixelEncoder {
            name: name.into(),
            image,
            context,
            layers,
            output,
        })
    }

    /// Features per image.
    pub fn output_dim(&self) -> usize {
        self.output
    }

    pub fn image(&self) -> ImageShape {
        self.image
    }

    fn run(
        &self,
        images: &Tensor,
        context: Option<&Tensor>,
        params: Option<&HashMap<String, Tensor>>,
    ) -> candle_core::Result<Tensor> {
        let ImageShape {
            height,
            width,
            channels,
        } = self.image;
        let rows = images.dim(0)?;
        if images.dim(1)? != self.image.len() {
            return Err(candle_core::Error::Msg(format!("{}: image rows hold {} values, the encoder expects {height}×{width}×{channels} = {}", self.name, images.dim(1)?, self.image.len())));
        }
        let mut x = images.reshape((rows, height, width, channels))?;
        match (context, self.context) {
            (None, 0) => {}
            (Some(c), n) if c.dims() == [rows, n] => {
                let planes = c
                    .reshape((rows, 1, 1, n))?
                    .broadcast_as((rows, height, width, n))?;
                x = Tensor::cat(&[&x, &planes.contiguous()?], D::Minus1)?;
            }
            (c, n) => {
                return Err(candle_core::Error::Msg(format!(
                    "{}: context {:?} given, the encoder takes ({rows}, {n})",
                    self.name,
                    c.map(|c| c.dims().to_vec())
                )))
            }
        }
        // The reference divides image and context planes alike.
        let x = (x / 255.0)?;
        match &self.layers {
            Layers::Conv { convs, dense } => {
                let mut h = x;
                for c in convs {
                    h = c.forward(&h, After::Gelu, params)?;
                }
                let flat = h.flatten_from(1)?;
                match params {
                    Some(p) => dense.forward_with(&flat, p),
                    None => dense.forward(&flat),
                }
            }
            Layers::Impala(stacks) => {
                let mut h = x;
                for s in stacks {
                    h = s.forward(&h, params)?;
                }
                h.relu()?.flatten_from(1)
            }
        }
    }

    /// # Shapes
    /// `images: (batch, H·W·C)` with values in 0..=255, `context: (batch, k)` when the encoder
    /// was built with k context channels → `(batch, output_dim)`.
    pub fn forward(
        &self,
        images: &Tensor,
        context: Option<&Tensor>,
    ) -> candle_core::Result<Tensor> {
        self.run(images, context, None)
    }

    /// Forward with the parameters of a target copy (same names).
    pub fn forward_with(
        &self,
        images: &Tensor,
        context: Option<&Tensor>,
        params: &HashMap<String, Tensor>,
    ) -> candle_core::Result<Tensor> {
        self.run(images, context, Some(params))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn encoder(kind: EncoderKind, context: usize) -> (ParamStore, PixelEncoder) {
        let mut store = ParamStore::new(Device::Cpu, 3);
        let e = PixelEncoder::new(&mut store, "enc", kind, ImageShape::KITCHEN, context).unwrap();
        (store, e)
    }

    fn images(rows: usize) -> Tensor {
        Tensor::rand(0f32, 255.0, (rows, ImageShape::KITCHEN.len()), &Device::Cpu).unwrap()
    }

    #[test]
    fn encoders_have_the_reference_shapes_and_sizes() {
        let (store, e) = encoder(EncoderKind::Conv, 0);
        assert_eq!(e.output_dim(), 1024);
        assert_eq!(e.forward(&images(2), None).unwrap().dims(), &[2, 1024]);
        // 3·3·(3·32 + 32·64 + 64·128) + biases + 8·8·128·1024 + 1024.
        assert_eq!(
            store.size(),
            9 * (3 * 32 + 32 * 64 + 64 * 128) + 32 + 64 + 128 + 8192 * 1024 + 1024
        );
        let (_, e) = encoder(EncoderKind::ImpalaSmall, 0);
        assert_eq!(e.output_dim(), 8 * 8 * 32);
        assert_eq!(e.forward(&images(2), None).unwrap().dims(), &[2, 2048]);
    }

    /// Every parameter of both encoders gets a gradient (the first layers included), and a step
    /// against it lowers the loss.
    #[test]
    fn every_layer_learns() {
        for kind in [EncoderKind::Conv, EncoderKind::ImpalaSmall] {
            let (store, e) = encoder(kind, 2);
            let x = images(3);
            let ctx = Tensor::new(&[[1f32, 0.0], [0.0, 1.0], [1.0, 1.0]], &Device::Cpu).unwrap();
            let loss = |e: &PixelEncoder| {
                e.forward(&x, Some(&ctx))
                    .unwrap()
                    .sqr()
                    .unwrap()
                    .mean_all()
                    .unwrap()
            };
            let before = loss(&e);
            let grads = before.backward().unwrap();
            for (name, var) in store.params() {
                let g = grads
                    .get(var.as_tensor())
                    .unwrap_or_else(|| panic!("{kind:?}: {name} has no gradient"));
                let norm = g
                    .sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(norm > 0.0, "{kind:?}: {name} gradient is zero");
            }
            for (_, var) in store.params() {
                let g = grads.get(var.as_tensor()).unwrap();
                var.set(&(var.as_tensor() - (g * 1e-3).unwrap()).unwrap())
                    .unwrap();
            }
            let (b, a) = (
                before.to_scalar::<f32>().unwrap(),
                loss(&e).to_scalar::<f32>().unwrap(),
            );
            assert!(a < b, "{kind:?}: loss {b} → {a}");
        }
    }

    #[test]
    fn target_copies_give_the_online_output_and_bad_shapes_are_named() {
        let (store, e) = encoder(EncoderKind::ImpalaSmall, 0);
        let x = images(2);
        let copy = store.snapshot("enc").unwrap();
        let diff = (e.forward(&x, None).unwrap() - e.forward_with(&x, None, &copy).unwrap())
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        assert_eq!(diff.to_scalar::<f32>().unwrap(), 0.0);
        let wrong = Tensor::zeros((2, 100), candle_core::DType::F32, &Device::Cpu).unwrap();
        let err = e.forward(&wrong, None).unwrap_err().to_string();
        assert!(err.contains("100") && err.contains("64×64×3"), "{err}");
        let ctx = Tensor::zeros((2, 4), candle_core::DType::F32, &Device::Cpu).unwrap();
        assert!(e
            .forward(&x, Some(&ctx))
            .unwrap_err()
            .to_string()
            .contains("context"));
    }
}
