//! The reference `VisualDecoder` (TempDATA `jaxrl_m/vision/VisualEncoders.py`): a latent back to an image.
//!
//! LN-MLP (hidden widths, final layer activated) → Dense to a (H/16)×(W/16)×128 grid → GELU →
//! four transposed convolutions (128, 64, 32, 3 channels; 3×3, stride 2, GELU between) → tanh.
//! 64×64×3 images start from a 4×4×128 grid. The output is the image divided by 255 (the
//! reference's reconstruction target), in flat row-major HWC rows like the encoders' input.
//!
//! A transposed convolution here is the exact adjoint of this crate's `SAME` convolution: one GEMM
//! from each input pixel to its k·k·C_out patch, then the patches added onto the 2× larger image
//! ([`super::patches::unpatches`]). flax's `ConvTranspose` pads its dilated input by its own rule,
//! so the two place the kernel's taps up to one pixel apart; both are learned 2× upsamplings.

use candle_core::{Tensor, Var};

use super::conv::ImageShape;
use super::layers::{Activation, Dense, Mlp, MlpConfig};
use super::patches::{bias_gelu, unpatches, Window};
use super::store::ParamStore;

/// Channels of the transposed convolutions, first to last.
const DECONV_CHANNELS: [usize; 4] = [128, 64, 32, 3];
/// Channels of the grid the Dense layer produces.
const GRID_CHANNELS: usize = 128;

/// A 3×3 stride-2 transposed convolution on NHWC, kernel stored as (C_in, k·k·C_out).
struct ConvTranspose2d {
    window: Window,
    kernel: Var,
    bias: Var,
}

impl ConvTranspose2d {
    fn new(
        store: &mut ParamStore,
        name: &str,
        input: usize,
        output: usize,
    ) -> candle_core::Result<ConvTranspose2d> {
        let window = Window { size: 3, stride: 2 };
        let taps = window.size * window.size;
        let kernel = store.fan_in_matrix(
            &format!("{name}.kernel"),
            taps * input,
            (input, taps * output),
        )?;
        let bias = store.constant(&format!("{name}.bias"), output, 0.0)?;
        Ok(ConvTranspose2d {
            window,
            kernel,
            bias,
        })
    }

    /// `(B, h, w, C_in)` → `(B, 2h, 2w, C_out)`, GELU after the bias when `gelu`.
    fn forward(&self, x: &Tensor, gelu: bool) -> candle_core::Result<Tensor> {
        let (b, h, w, c) = x.dims4()?;
        let cols = x
            .reshape((b * h * w, c))?
            .matmul(self.kernel.as_tensor())?
            .reshape((b, h, w, self.kernel.dim(1)?))?;
        let s = self.window.stride;
        let up = unpatches(&cols, self.window, (h * s, w * s))?;
        let out = up.dim(3)?;
        let flat = up.reshape((b * h * s * w * s, out))?;
        let y = if gelu {
            bias_gelu(&flat, self.bias.as_tensor())?
        } else {
            flat.broadcast_add(self.bias.as_tensor())?
        };
        y.reshape((b, h * s, w * s, out))
    }
}

/// Latent rows → image rows (values are the image / 255, in (−1, 1) from the tanh).
pub struct PixelDecoder {
    image: ImageShape,
    grid: (usize, usize),
    mlp: Mlp,
    dense: Dense,
    deconvs: Vec<ConvTranspose2d>,
}

impl PixelDecoder {
    /// A decoder from `latent`-dim rows through `hidden` widths to `image` (H and W divisible by
    /// 16, 3 channels).
    pub fn new(
        store: &mut ParamStore,
        name: &str,
        latent: usize,
        hidden: &[usize],
        image: ImageShape,
    ) -> candle_core::Result<PixelDecoder> {
        let up = 1 << DECONV_CHANNELS.len();
        if !image.height.is_multiple_of(up)
            || !image.width.is_multiple_of(up)
            || image.channels != DECONV_CHANNELS[DECONV_CHANNELS.len() - 1]
        {
            return Err(candle_core::Error::Msg(format!("{name}: the decoder draws H×W×3 images with H and W divisible by {up}, not {}×{}×{}", image.height, image.width, image.channels)));
        }
        let grid = (image.height / up, image.width / up);
        let mlp_cfg = MlpConfig {
            input: latent,
            widths: hidden.to_vec(),
            activation: Activation::Gelu,
            layer_norm: true,
            activate_final: true,
        };
        let mlp = Mlp::new(store, &format!("{name}.mlp"), mlp_cfg)?;
        let dense = Dense::new_fan_in(
            store,
            &format!("{name}.dense"),
            mlp.output_dim(),
            grid.0 * grid.1 * GRID_CHANNELS,
        )?;
        let mut deconvs = Vec::new();
        let mut channels = GRID_CHANNELS;
        for (i, out) in DECONV_CHANNELS.into_iter().enumerate() {
            deconvs.push(ConvTranspose2d::new(
                store,
                &format!("{name}.deconv{i}"),
                channels,
                out,
            )?);
            channels = out;
        }
        Ok(PixelDecoder {
            image,
            grid,
            mlp,
            dense,
            deconvs,
        })
    }

    pub fn image(&self) -> ImageShape {
        self.image
    }

    /// # Shapes
    /// `latent: (batch, latent)` → `(batch, H·W·3)`, each value in (−1, 1).
    pub fn forward(&self, latent: &Tensor) -> candle_core::Result<Tensor> {
        let b = latent.dim(0)?;
        let (p, bias) = self
            .dense
            .product_and_bias(&self.mlp.forward(latent)?, None)?;
        let mut x = bias_gelu(&p, &bias)?.reshape((b, self.grid.0, self.grid.1, GRID_CHANNELS))?;
        let last = self.deconvs.len() - 1;
        for (i, d) in self.deconvs.iter().enumerate() {
            x = d.forward(&x, i < last)?;
        }
        x.tanh()?.reshape((b, self.image.len()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    /// The reference shape (32 → 64×64×3), every parameter gets a gradient, and a few Adam-free
    /// gradient steps toward one image lower the reconstruction error.
    #[test]
    fn decoder_draws_kitchen_images_and_learns() {
        let mut store = ParamStore::new(Device::Cpu, 5);
        let d = PixelDecoder::new(&mut store, "dec", 32, &[64, 64], ImageShape::KITCHEN).unwrap();
        let z = Tensor::randn(0f32, 1.0, (2, 32), &Device::Cpu).unwrap();
        let target = Tensor::rand(0f32, 1.0, (2, ImageShape::KITCHEN.len()), &Device::Cpu).unwrap();
        let loss = |d: &PixelDecoder| {
            (d.forward(&z).unwrap() - &target)
                .unwrap()
                .sqr()
                .unwrap()
                .mean_all()
                .unwrap()
        };
        let first = loss(&d);
        assert_eq!(d.forward(&z).unwrap().dims(), &[2, 64 * 64 * 3]);
        let mut last = first.to_scalar::<f32>().unwrap();
        for step in 0..5 {
            let l = loss(&d);
            let grads = l.backward().unwrap();
            for (name, var) in store.params() {
                let g = grads
                    .get(var.as_tensor())
                    .unwrap_or_else(|| panic!("{name} has no gradient"));
                if step == 0 {
                    assert!(
                        g.sqr()
                            .unwrap()
                            .sum_all()
                            .unwrap()
                            .to_scalar::<f32>()
                            .unwrap()
                            > 0.0,
                        "{name} gradient is zero"
                    );
                }
                var.set(&(var.as_tensor() - (g * 0.5).unwrap()).unwrap())
                    .unwrap();
            }
            last = loss(&d).to_scalar::<f32>().unwrap();
        }
        assert!(
            last < first.to_scalar::<f32>().unwrap() * 0.9,
            "loss {} → {last}",
            first.to_scalar::<f32>().unwrap()
        );
        let mut bad = ParamStore::new(Device::Cpu, 5);
        let err = PixelDecoder::new(
            &mut bad,
            "dec",
            32,
            &[64],
            ImageShape {
                height: 60,
                width: 64,
                channels: 3,
            },
        )
        .err()
        .unwrap()
        .to_string();
        assert!(err.contains("60×64×3"), "{err}");
    }
}
