//! A fused GELU → LayerNorm kernel with a hand-written backward pass.
//!
//! candle's stock ops make this block slow on CPU: its GELU calls scalar libm `tanhf` per
//! element, and the primitive-op LayerNorm builds a dozen graph nodes whose backward passes each
//! allocate (engineering.md measured 20% of GEMM peak). Here the forward and backward of
//! `y = LN(gelu(h))·scale + bias` are single passes over the rows, parallel across cores, with a
//! branch-free rational tanh.
//!
//! Backward, per row with a = gelu(h), â = (a − μ)/σ, g = dy·scale:
//! da = (g − mean(g) − â·mean(g·â)) / σ, dh = da·gelu′(h), dscale = Σ_rows dy·â, dbias = Σ_rows dy.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};
use rayon::prelude::*;

/// flax LayerNorm epsilon.
const EPS: f32 = 1e-6;
/// sqrt(2/π) and the cubic coefficient of the tanh GELU.
const GELU_C: f32 = 0.797_884_6;
const GELU_K: f32 = 0.044_715;

/// tanh(x) as a 13/6 odd/even rational function on [−7.9, 7.9] (beyond, tanh is ±1 in f32).
/// Maximum absolute error about 1e−7 (tested against libm below). Plain `a * b + c`, not
/// `mul_add`: without a target FMA feature `mul_add` becomes a slow libm call.
#[inline(always)]
pub fn fast_tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    let x = x.clamp(-CLAMP, CLAMP);
    let x2 = x * x;
    let p = x2 * -2.760_768_5e-16 + 2.000_187_9e-13;
    let p = p * x2 + -8.604_671_5e-11;
    let p = p * x2 + 5.122_297e-8;
    let p = p * x2 + 1.485_722_4e-5;
    let p = p * x2 + 6.372_619_3e-4;
    let p = p * x2 + 4.893_524_6e-3;
    let p = p * x;
    let q = x2 * 1.198_258_4e-6 + 1.185_347e-4;
    let q = q * x2 + 2.268_434_6e-3;
    let q = q * x2 + 4.893_525e-3;
    p / q
}

/// tanh-approximate GELU and its derivative.
#[inline(always)]
fn gelu_and_grad(h: f32) -> (f32, f32) {
    let u = GELU_C * (h + GELU_K * h * h * h);
    let t = fast_tanh(u);
    let du = GELU_C * (1.0 + 3.0 * GELU_K * h * h);
    (0.5 * h * (1.0 + t), 0.5 * (1.0 + t) + 0.5 * h * (1.0 - t * t) * du)
}

fn slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let (a, b) = l.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg(format!("gelu_layer_norm: {what} must be contiguous")))?;
    Ok(&s.as_slice::<f32>()?[a..b])
}

/// Sum with eight independent accumulators, so the loop vectorises without fast-math.
#[inline(always)]
fn sum8(xs: &[f32]) -> f32 {
    let mut acc = [0f32; 8];
    let chunks = xs.chunks_exact(8);
    let rest: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for k in 0..8 {
            acc[k] += c[k];
        }
    }
    acc.iter().sum::<f32>() + rest
}

/// Per row: a = gelu(h) (and gelu′(h) when asked); returns (mean, 1/σ) of a.
#[inline(always)]
fn normalise_row(h: &[f32], a: &mut [f32], grad: Option<&mut [f32]>) -> (f32, f32) {
    let n = h.len() as f32;
    // Element-wise maps first (vectorisable), reductions after.
    match grad {
        Some(g) => {
            for ((hi, ai), gi) in h.iter().zip(a.iter_mut()).zip(g.iter_mut()) {
                let (v, d) = gelu_and_grad(*hi);
                *ai = v;
                *gi = d;
            }
        }
        None => {
            for (hi, ai) in h.iter().zip(a.iter_mut()) {
                *ai = gelu_and_grad(*hi).0;
            }
        }
    }
    let mean = sum8(a) / n;
    let mut sq = [0f32; 8];
    let chunks = a.chunks_exact(8);
    let rest: f32 = chunks.remainder().iter().map(|v| (v - mean) * (v - mean)).sum();
    for c in chunks {
        for k in 0..8 {
            sq[k] += (c[k] - mean) * (c[k] - mean);
        }
    }
    let var = (sq.iter().sum::<f32>() + rest) / n;
    (mean, 1.0 / (var + EPS).sqrt())
}

/// Forward: `(h, scale, bias) → LN(gelu(h))·scale + bias`.
struct GeluLayerNorm;

impl CustomOp3 for GeluLayerNorm {
    fn name(&self) -> &'static str {
        "gelu_layer_norm"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout, s3: &CpuStorage, l3: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (h, scale, bias) = (slice(s1, l1, "input")?, slice(s2, l2, "scale")?, slice(s3, l3, "bias")?);
        let n = scale.len();
        let mut out = vec![0f32; h.len()];
        out.par_chunks_mut(n).zip(h.par_chunks(n)).for_each(|(y, hr)| {
            let (mean, inv) = normalise_row(hr, y, None);
            for ((v, s), b) in y.iter_mut().zip(scale).zip(bias) {
                *v = (*v - mean) * inv * s + b;
            }
        });
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    fn bwd(&self, h: &Tensor, scale: &Tensor, _bias: &Tensor, _res: &Tensor, grad: &Tensor) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (rows, n) = h.dims2()?;
        let packed = h.apply_op3_no_bwd(&scale.contiguous()?, &grad.contiguous()?, &GeluLayerNormBackward)?;
        let dh = packed.narrow(0, 0, rows)?;
        let dscale = packed.narrow(0, rows, 1)?.reshape(n)?;
        let dbias = packed.narrow(0, rows + 1, 1)?.reshape(n)?;
        Ok((Some(dh), Some(dscale), Some(dbias)))
    }
}

/// Backward kernel: `(h, scale, dy) → [dh; dscale; dbias]` packed as rows+2 rows.
struct GeluLayerNormBackward;

impl CustomOp3 for GeluLayerNormBackward {
    fn name(&self) -> &'static str {
        "gelu_layer_norm_backward"
    }

    fn cpu_fwd(&self, s1: &CpuStorage, l1: &Layout, s2: &CpuStorage, l2: &Layout, s3: &CpuStorage, l3: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (h, scale, dy) = (slice(s1, l1, "input")?, slice(s2, l2, "scale")?, slice(s3, l3, "gradient")?);
        let n = scale.len();
        let rows = h.len() / n;
        let mut out = vec![0f32; (rows + 2) * n];
        let (dh_all, sums) = out.split_at_mut(rows * n);
        // Rows are processed in fixed blocks; each block returns its partial dscale / dbias and
        // the partials are added in block order, so the result does not depend on how rayon
        // schedules the blocks (bit-identical runs on any thread count).
        const BLOCK_ROWS: usize = 32;
        let partial: Vec<Vec<f32>> = dh_all
            .par_chunks_mut(n * BLOCK_ROWS)
            .zip(h.par_chunks(n * BLOCK_ROWS))
            .zip(dy.par_chunks(n * BLOCK_ROWS))
            .map(|((dh_block, h_block), dy_block)| {
                let mut acc = vec![0f32; 2 * n];
                let mut a = vec![0f32; n];
                let mut gelu_grad = vec![0f32; n];
                for ((dh, hr), dyr) in dh_block.chunks_mut(n).zip(h_block.chunks(n)).zip(dy_block.chunks(n)) {
                    let (mean, inv) = normalise_row(hr, &mut a, Some(&mut gelu_grad));
                    let (mut mean_g, mut mean_gx) = (0f32, 0f32);
                    for k in 0..n {
                        let xhat = (a[k] - mean) * inv;
                        a[k] = xhat;
                        let g = dyr[k] * scale[k];
                        mean_g += g;
                        mean_gx += g * xhat;
                        acc[k] += dyr[k] * xhat;
                        acc[n + k] += dyr[k];
                    }
                    mean_g /= n as f32;
                    mean_gx /= n as f32;
                    for k in 0..n {
                        let g = dyr[k] * scale[k];
                        dh[k] = (g - mean_g - a[k] * mean_gx) * inv * gelu_grad[k];
                    }
                }
                acc
            })
            .collect();
        for p in partial {
            for (s, v) in sums.iter_mut().zip(p) {
                *s += v;
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((rows + 2, n))))
    }
}

/// `LN(gelu(h))·scale + bias` over the last dimension, differentiable in all three inputs.
///
/// # Shapes
/// `h: (batch, n)`, `scale, bias: (n)` → `(batch, n)`.
pub fn gelu_layer_norm(h: &Tensor, scale: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    h.contiguous()?.apply_op3(&scale.contiguous()?, &bias.contiguous()?, GeluLayerNorm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::layers::layer_norm;
    use candle_core::{Device, Var};

    #[test]
    fn fast_tanh_matches_libm() {
        let mut worst = 0f32;
        for i in -20000..=20000 {
            let x = i as f32 * 0.001;
            worst = worst.max((fast_tanh(x) - x.tanh()).abs());
        }
        assert!(worst < 2e-6, "max error {worst}");
        assert_eq!(fast_tanh(50.0), fast_tanh(8.0));
    }

    /// Regression: the backward reduction once used rayon's `fold`, whose split points depend
    /// on scheduling, so resumed runs drifted from uninterrupted ones on two threads.
    #[test]
    fn backward_is_bit_identical_on_any_thread_count() {
        let d = Device::Cpu;
        let h = Var::from_tensor(&Tensor::randn(0f32, 2.0, (300, 64), &d).unwrap()).unwrap();
        let s = Var::from_tensor(&Tensor::randn(1f32, 0.3, 64, &d).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 0.3, 64, &d).unwrap()).unwrap();
        let w = Tensor::randn(0f32, 1.0, (300, 64), &d).unwrap();
        let grads = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let g = (gelu_layer_norm(h.as_tensor(), s.as_tensor(), b.as_tensor()).unwrap() * &w).unwrap().sum_all().unwrap().backward().unwrap();
                [&h, &s, &b].map(|v| g.get(v.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap())
            })
        };
        let one = grads(1);
        for threads in [2, 3, 4] {
            assert_eq!(grads(threads), one, "{threads} threads");
        }
    }

    #[test]
    fn forward_and_gradients_match_the_primitive_ops() {
        let d = Device::Cpu;
        let h = Var::from_tensor(&Tensor::randn(0f32, 2.0, (7, 13), &d).unwrap()).unwrap();
        let s = Var::from_tensor(&Tensor::randn(1f32, 0.3, 13, &d).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 0.3, 13, &d).unwrap()).unwrap();
        let w = Tensor::randn(0f32, 1.0, (7, 13), &d).unwrap();
        let fused = gelu_layer_norm(h.as_tensor(), s.as_tensor(), b.as_tensor()).unwrap();
        let plain = layer_norm(&h.as_tensor().gelu().unwrap(), s.as_tensor(), b.as_tensor()).unwrap();
        let diff = (&fused - &plain).unwrap().abs().unwrap().max_keepdim(1).unwrap().max_keepdim(0).unwrap();
        assert!(diff.flatten_all().unwrap().to_vec1::<f32>().unwrap()[0] < 1e-4);
        let gf = (fused * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gp = (plain * &w).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&h, &s, &b] {
            let a = gf.get(v.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let e = gp.get(v.as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
            for (x, y) in a.iter().zip(&e) {
                assert!((x - y).abs() < 1e-3 * (1.0 + y.abs()), "{x} vs {y}");
            }
        }
    }
}
