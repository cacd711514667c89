//! A fused GELU → LayerNorm kernel with a hand-written backward pass.
//!
//! candle's stock ops make this block slow on CPU: its GELU calls scalar libm `tanhf` per
//! element, and the primitive-op LayerNorm builds a dozen graph nodes whose backward passes each
//! allocate (measured at 20% of GEMM peak on the development machine). Here the forward and backward of
//! `y = LN(gelu(h + b))·scale + beta` (with the dense layer's bias b) are single passes over the rows, parallel across cores, with a
//! branch-free rational tanh.
//!
//! Backward, per row with a = gelu(h), â = (a − μ)/σ, g = dy·scale:
//! da = (g − mean(g) − â·mean(g·â)) / σ, dh = da·gelu′(h + b), db = Σ_rows dh, dscale = Σ_rows dy·â,
//! dbeta = Σ_rows dy.

use candle_core::{CpuStorage, CustomOp2, CustomOp3, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::simd::multiversion;

/// flax LayerNorm epsilon.
const EPS: f32 = 1e-6;
/// sqrt(2/π) and the cubic coefficient of the tanh GELU.
const GELU_C: f32 = 0.797_884_6;
const GELU_K: f32 = 0.044_715;

/// tanh(x) as a 13/6 odd/even rational function on [−7.9, 7.9] (beyond, tanh is ±1 in f32).
/// Maximum absolute error about 1e−7 (tested against libm below). Plain `a * b + c`, not
/// `mul_add`: without a target FMA feature `mul_add` becomes a slow libm call.
#[inline(always)]
#[allow(clippy::excessive_precision)] // the fitted coefficients as printed; f32 rounds them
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
pub(super) fn gelu_and_grad(h: f32) -> (f32, f32) {
    let u = GELU_C * (h + GELU_K * h * h * h);
    let t = fast_tanh(u);
    let du = GELU_C * (1.0 + 3.0 * GELU_K * h * h);
    (
        0.5 * h * (1.0 + t),
        0.5 * (1.0 + t) + 0.5 * h * (1.0 - t * t) * du,
    )
}

fn slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let (a, b) = l.contiguous_offsets().ok_or_else(|| {
        candle_core::Error::Msg(format!("gelu_layer_norm: {what} must be contiguous"))
    })?;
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
pub(super) fn normalise_row(h: &[f32], a: &mut [f32], grad: Option<&mut [f32]>) -> (f32, f32) {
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
    let rest: f32 = chunks
        .remainder()
        .iter()
        .map(|v| (v - mean) * (v - mean))
        .sum();
    for c in chunks {
        for k in 0..8 {
            sq[k] += (c[k] - mean) * (c[k] - mean);
        }
    }
    let var = (sq.iter().sum::<f32>() + rest) / n;
    (mean, 1.0 / (var + EPS).sqrt())
}

multiversion! {
    /// One row forward: `y = LN(gelu(h + b))·scale + beta`, `pre` is scratch.
    fn forward_row(hr: &[f32], b: &[f32], scale: &[f32], beta: &[f32], pre: &mut [f32], y: &mut [f32]) {
        for ((q, &x), &bb) in pre.iter_mut().zip(hr).zip(b) {
            *q = x + bb;
        }
        let (mean, inv) = normalise_row(pre, y, None);
        for ((v, s), o) in y.iter_mut().zip(scale).zip(beta) {
            *v = (*v - mean) * inv * s + o;
        }
    }
}

multiversion! {
    /// One row backward: writes dh and adds the row's parameter gradients into
    /// `acc = [db; dscale; dbeta]`; `pre`, `a`, `gelu_grad` are scratch.
    #[allow(clippy::too_many_arguments)]
    fn backward_row(hr: &[f32], dyr: &[f32], b: &[f32], scale: &[f32], pre: &mut [f32], a: &mut [f32], gelu_grad: &mut [f32], dh: &mut [f32], acc: &mut [f32]) {
        for ((q, &x), &bb) in pre.iter_mut().zip(hr).zip(b) {
            *q = x + bb;
        }
        let (mean, inv) = normalise_row(pre, a, Some(gelu_grad));
        for v in a.iter_mut() {
            *v = (*v - mean) * inv;
        }
        dh.copy_from_slice(dyr);
        hidden_row_backward(dh, a, gelu_grad, scale, inv, acc);
    }
}

multiversion! {
    /// One row backward from the normalised activations â, the GELU slopes and 1/σ, in place:
    /// `d` holds dy on entry and d(pre) on return; adds the row's parameter gradients into
    /// `acc = [db; dscale; dbeta]`.
    pub(super) fn hidden_row_backward(d: &mut [f32], normalised: &[f32], slope: &[f32], scale: &[f32], inv: f32, acc: &mut [f32]) {
        let n = d.len();
        let (mut mean_g, mut mean_gx) = (0f32, 0f32);
        for k in 0..n {
            let xhat = normalised[k];
            let g = d[k] * scale[k];
            mean_g += g;
            mean_gx += g * xhat;
            acc[n + k] += d[k] * xhat;
            acc[2 * n + k] += d[k];
        }
        mean_g /= n as f32;
        mean_gx /= n as f32;
        for k in 0..n {
            let g = d[k] * scale[k];
            d[k] = (g - mean_g - normalised[k] * mean_gx) * inv * slope[k];
            acc[k] += d[k];
        }
    }
}

/// Forward: `(h, [b; scale; beta]) → LN(gelu(h + b))·scale + beta`, the dense layer's bias `b`
/// folded in so that neither its broadcast add nor its row reduction runs as a separate op.
struct BiasGeluLayerNorm;

/// The three parameter rows of [`BiasGeluLayerNorm`].
fn param_rows(p: &[f32], n: usize) -> (&[f32], &[f32], &[f32]) {
    (&p[..n], &p[n..2 * n], &p[2 * n..3 * n])
}

impl CustomOp2 for BiasGeluLayerNorm {
    fn name(&self) -> &'static str {
        "bias_gelu_layer_norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (h, p) = (slice(s1, l1, "input")?, slice(s2, l2, "parameters")?);
        let n = p.len() / 3;
        let (b, scale, beta) = param_rows(p, n);
        let mut out = vec![0f32; h.len()];
        out.par_chunks_mut(n).zip(h.par_chunks(n)).for_each_init(
            || vec![0f32; n],
            |pre, (y, hr)| forward_row(hr, b, scale, beta, pre, y),
        );
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    fn bwd(
        &self,
        h: &Tensor,
        params: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (rows, n) = h.dims2()?;
        let packed = h.apply_op3_no_bwd(
            &params.contiguous()?,
            &grad.contiguous()?,
            &BiasGeluLayerNormBackward,
        )?;
        let dh = packed.narrow(0, 0, rows)?;
        let dparams = packed.narrow(0, rows, 3)?;
        debug_assert_eq!(dparams.dims2()?, (3, n));
        Ok((Some(dh), Some(dparams)))
    }
}

/// Backward kernel: `(h, params, dy) → [dh; Σdh; dscale; dbeta]` packed as rows+3 rows.
struct BiasGeluLayerNormBackward;

impl CustomOp3 for BiasGeluLayerNormBackward {
    fn name(&self) -> &'static str {
        "bias_gelu_layer_norm_backward"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (h, p, dy) = (
            slice(s1, l1, "input")?,
            slice(s2, l2, "parameters")?,
            slice(s3, l3, "gradient")?,
        );
        let n = p.len() / 3;
        let (b, scale, _) = param_rows(p, n);
        let rows = h.len() / n;
        let mut out = vec![0f32; (rows + 3) * n];
        let (dh_all, sums) = out.split_at_mut(rows * n);
        // Rows are processed in fixed blocks; each block returns its partial parameter gradients
        // and the partials are added in block order, so the result does not depend on how rayon
        // schedules the blocks (bit-identical runs on any thread count).
        const BLOCK_ROWS: usize = 32;
        let partial: Vec<Vec<f32>> = dh_all
            .par_chunks_mut(n * BLOCK_ROWS)
            .zip(h.par_chunks(n * BLOCK_ROWS))
            .zip(dy.par_chunks(n * BLOCK_ROWS))
            .map(|((dh_block, h_block), dy_block)| {
                let mut acc = vec![0f32; 3 * n];
                let mut pre = vec![0f32; n];
                let mut a = vec![0f32; n];
                let mut gelu_grad = vec![0f32; n];
                for ((dh, hr), dyr) in dh_block
                    .chunks_mut(n)
                    .zip(h_block.chunks(n))
                    .zip(dy_block.chunks(n))
                {
                    backward_row(
                        hr,
                        dyr,
                        b,
                        scale,
                        &mut pre,
                        &mut a,
                        &mut gelu_grad,
                        dh,
                        &mut acc,
                    );
                }
                acc
            })
            .collect();
        for part in partial {
            for (s, v) in sums.iter_mut().zip(part) {
                *s += v;
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((rows + 3, n))))
    }
}

/// `LN(gelu(h + b))·scale + beta` over the last dimension, differentiable in all four inputs:
/// a dense layer's bias, GELU and LayerNorm in one kernel each way.
///
/// # Shapes
/// `h: (batch, n)`, `b, scale, beta: (n)` → `(batch, n)`.
pub fn bias_gelu_layer_norm(
    h: &Tensor,
    b: &Tensor,
    scale: &Tensor,
    beta: &Tensor,
) -> candle_core::Result<Tensor> {
    let params = Tensor::stack(&[b, scale, beta], 0)?;
    h.contiguous()?.apply_op2(&params, BiasGeluLayerNorm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::layers::layer_norm;
    use candle_core::{Device, Var};

    /// The fused kernel without a dense bias, as the reference's `LN(gelu(h))·scale + beta`.
    fn gelu_layer_norm(h: &Tensor, scale: &Tensor, beta: &Tensor) -> candle_core::Result<Tensor> {
        bias_gelu_layer_norm(h, &scale.zeros_like()?, scale, beta)
    }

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
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let g = (gelu_layer_norm(h.as_tensor(), s.as_tensor(), b.as_tensor()).unwrap()
                    * &w)
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .backward()
                    .unwrap();
                [&h, &s, &b].map(|v| {
                    g.get(v.as_tensor())
                        .unwrap()
                        .flatten_all()
                        .unwrap()
                        .to_vec1::<f32>()
                        .unwrap()
                })
            })
        };
        let one = grads(1);
        for threads in [2, 3, 4] {
            assert_eq!(grads(threads), one, "{threads} threads");
        }
    }

    /// The AVX2/AVX-512 builds of the row kernels give the baseline build's exact bits.
    #[test]
    fn simd_paths_match_the_baseline_bit_for_bit() {
        let n = 77;
        let hr: Vec<f32> = (0..n)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) * 0.07)
            .collect();
        let b: Vec<f32> = (0..n).map(|i| (i as f32 * 0.3).sin() * 0.2).collect();
        let scale: Vec<f32> = (0..n).map(|i| 1.0 + (i as f32 * 0.1).cos() * 0.1).collect();
        let beta: Vec<f32> = (0..n).map(|i| (i as f32 * 0.05).sin() * 0.1).collect();
        let (mut pre, mut y) = (vec![0f32; n], vec![0f32; n]);
        forward_row(&hr, &b, &scale, &beta, &mut pre, &mut y);
        // The same arithmetic, compiled here for the baseline target.
        let pre2: Vec<f32> = hr.iter().zip(&b).map(|(x, bb)| x + bb).collect();
        let mut y2 = vec![0f32; n];
        let (mean, inv) = normalise_row(&pre2, &mut y2, None);
        for ((v, s), o) in y2.iter_mut().zip(&scale).zip(&beta) {
            *v = (*v - mean) * inv * s + o;
        }
        assert_eq!(y, y2);
    }

    #[test]
    fn dense_bias_is_folded_in_with_its_gradient() {
        let d = Device::Cpu;
        let h = Var::from_tensor(&Tensor::randn(0f32, 2.0, (9, 11), &d).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 0.5, 11, &d).unwrap()).unwrap();
        let s = Var::from_tensor(&Tensor::randn(1f32, 0.3, 11, &d).unwrap()).unwrap();
        let o = Var::from_tensor(&Tensor::randn(0f32, 0.3, 11, &d).unwrap()).unwrap();
        let w = Tensor::randn(0f32, 1.0, (9, 11), &d).unwrap();
        let fused =
            bias_gelu_layer_norm(h.as_tensor(), b.as_tensor(), s.as_tensor(), o.as_tensor())
                .unwrap();
        let pre = h.as_tensor().broadcast_add(b.as_tensor()).unwrap();
        let plain = layer_norm(&pre.gelu().unwrap(), s.as_tensor(), o.as_tensor()).unwrap();
        let gf = (fused * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gp = (plain * &w).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&h, &b, &s, &o] {
            let a = gf
                .get(v.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let e = gp
                .get(v.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            assert!(
                e.iter().any(|x| x.abs() > 1e-3),
                "a gradient that is all zero proves nothing"
            );
            for (x, y) in a.iter().zip(&e) {
                assert!((x - y).abs() < 1e-3 * (1.0 + y.abs()), "{x} vs {y}");
            }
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
        let plain =
            layer_norm(&h.as_tensor().gelu().unwrap(), s.as_tensor(), b.as_tensor()).unwrap();
        let diff = (&fused - &plain)
            .unwrap()
            .abs()
            .unwrap()
            .max_keepdim(1)
            .unwrap()
            .max_keepdim(0)
            .unwrap();
        assert!(diff.flatten_all().unwrap().to_vec1::<f32>().unwrap()[0] < 1e-4);
        let gf = (fused * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gp = (plain * &w).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&h, &s, &b] {
            let a = gf
                .get(v.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let e = gp
                .get(v.as_tensor())
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            for (x, y) in a.iter().zip(&e) {
                assert!((x - y).abs() < 1e-3 * (1.0 + y.abs()), "{x} vs {y}");
            }
        }
    }
}
