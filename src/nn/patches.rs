//! Image patches (im2col) on NHWC tensors, with a scatter-add backward, and a fused bias + GELU.
//!
//! A convolution is then one GEMM over the patch rows, which runs at candle's GEMM speed. candle's
//! own CPU `conv2d` runs well below it, and its backward goes through `conv_transpose2d`. Both
//! kernels here work one image at a time across cores. The backward writes each image's gradient
//! alone, so results do not depend on the thread count.
//!
//! Padding follows flax/TensorFlow `SAME`: the output is ⌈n / stride⌉ wide and the pad goes after
//! the image when it is odd (64 → 32 with a 3×3 stride-2 window pads one column on the right).

use candle_core::{CpuStorage, CustomOp1, CustomOp2, CustomOp3, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::fused::gelu_and_grad;
use super::inplace::contiguous;

/// A square window moved with a stride, padded `SAME`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub size: usize,
    pub stride: usize,
}

impl Window {
    /// Output length along an axis of length `n`.
    pub fn out(self, n: usize) -> usize {
        n.div_ceil(self.stride)
    }

    /// Padding before the first element along an axis of length `n`.
    fn pad_before(self, n: usize) -> usize {
        ((self.out(n) - 1) * self.stride + self.size).saturating_sub(n) / 2
    }
}

/// The input pixel `(y, x)` that window position `(oy, ox)` reads at offset `(dy, dx)`, if inside.
#[inline(always)]
fn source(
    w: Window,
    (h, wd): (usize, usize),
    (oy, ox): (usize, usize),
    (dy, dx): (usize, usize),
) -> Option<(usize, usize)> {
    let y = (oy * w.stride + dy).checked_sub(w.pad_before(h))?;
    let x = (ox * w.stride + dx).checked_sub(w.pad_before(wd))?;
    (y < h && x < wd).then_some((y, x))
}

/// `(B, H, W, C) → (B, Ho, Wo, k·k·C)`: every output position's window, rows (dy, dx, c), with
/// `fill` outside the image.
struct Patches {
    window: Window,
    fill: f32,
}

impl CustomOp1 for Patches {
    fn name(&self) -> &'static str {
        "patches"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (b, h, w, c) = l.shape().dims4()?;
        let x = contiguous(s, l, "patches")?;
        let win = self.window;
        let (ho, wo, k) = (win.out(h), win.out(w), win.size);
        let row = k * k * c;
        let mut out = vec![self.fill; b * ho * wo * row];
        out.par_chunks_mut(ho * wo * row)
            .zip(x.par_chunks(h * w * c))
            .for_each(|(dst, img)| {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let cell = &mut dst[(oy * wo + ox) * row..][..row];
                        for dy in 0..k {
                            for dx in 0..k {
                                if let Some((y, x)) = source(win, (h, w), (oy, ox), (dy, dx)) {
                                    cell[(dy * k + dx) * c..][..c]
                                        .copy_from_slice(&img[(y * w + x) * c..][..c]);
                                }
                            }
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, ho, wo, row))))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let (b, h, w, c) = arg.dims4()?;
        let back = PatchesBackward {
            window: self.window,
            input: (b, h, w, c),
        };
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&back)?))
    }
}

/// The adjoint of [`Patches`]: each patch entry's gradient added back onto the pixel it read.
struct PatchesBackward {
    window: Window,
    input: (usize, usize, usize, usize),
}

impl CustomOp1 for PatchesBackward {
    fn name(&self) -> &'static str {
        "patches_backward"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let g = contiguous(s, l, "patches_backward")?;
        let (b, h, w, c) = self.input;
        let win = self.window;
        let (ho, wo, k) = (win.out(h), win.out(w), win.size);
        let row = k * k * c;
        let mut out = vec![0f32; b * h * w * c];
        out.par_chunks_mut(h * w * c)
            .zip(g.par_chunks(ho * wo * row))
            .for_each(|(img, src)| {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let cell = &src[(oy * wo + ox) * row..][..row];
                        for dy in 0..k {
                            for dx in 0..k {
                                if let Some((y, x)) = source(win, (h, w), (oy, ox), (dy, dx)) {
                                    let px = &mut img[(y * w + x) * c..][..c];
                                    for (p, v) in px.iter_mut().zip(&cell[(dy * k + dx) * c..][..c])
                                    {
                                        *p += v;
                                    }
                                }
                            }
                        }
                    }
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, h, w, c))))
    }

    /// The adjoint of the scatter-add is the gather: the patches of the output gradient.
    fn bwd(
        &self,
        _arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&Patches {
            window: self.window,
            fill: 0.0,
        })?))
    }
}

/// The `SAME`-padded windows of an NHWC image batch, differentiable in `x`.
///
/// # Shapes
/// `x: (B, H, W, C)` → `(B, ⌈H/s⌉, ⌈W/s⌉, k·k·C)`, the last axis ordered (dy, dx, c).
pub fn patches(x: &Tensor, window: Window, fill: f32) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op1(Patches { window, fill })
}

/// The adjoint of [`patches`]: every patch entry added onto the pixel of an `(h, w)` image it
/// covers, differentiable in `cols`. A transposed convolution is one GEMM into patch rows followed
/// by this (see `nn::decoder`).
///
/// # Shapes
/// `cols: (B, ⌈h/s⌉, ⌈w/s⌉, k·k·C)` → `(B, h, w, C)`.
pub fn unpatches(
    cols: &Tensor,
    window: Window,
    (h, w): (usize, usize),
) -> candle_core::Result<Tensor> {
    let (b, ho, wo, row) = cols.dims4()?;
    let k2 = window.size * window.size;
    if (ho, wo) != (window.out(h), window.out(w)) || row % k2 != 0 {
        return Err(candle_core::Error::Msg(format!("unpatches: patch grid {ho}×{wo}×{row} does not fit a {h}×{w} image with {}×{} windows, stride {}", window.size, window.size, window.stride)));
    }
    cols.contiguous()?.apply_op1(PatchesBackward {
        window,
        input: (b, h, w, row / k2),
    })
}

/// `SAME` max-pooling on NHWC: each output the largest input in its window (padding never wins).
/// The backward sends each output's gradient to the input it took (the first one on ties).
struct MaxPool {
    window: Window,
}

/// For each output of a max-pool, the flat input index it took (per image).
fn max_pool_argmax(x: &[f32], (h, w, c): (usize, usize, usize), win: Window) -> Vec<u32> {
    let (ho, wo, k) = (win.out(h), win.out(w), win.size);
    let mut arg = vec![0u32; ho * wo * c];
    for oy in 0..ho {
        for ox in 0..wo {
            let cell = &mut arg[(oy * wo + ox) * c..][..c];
            let mut best = vec![f32::NEG_INFINITY; c];
            for dy in 0..k {
                for dx in 0..k {
                    if let Some((y, xx)) = source(win, (h, w), (oy, ox), (dy, dx)) {
                        let base = (y * w + xx) * c;
                        for ch in 0..c {
                            let v = x[base + ch];
                            if v > best[ch] {
                                best[ch] = v;
                                cell[ch] = (base + ch) as u32;
                            }
                        }
                    }
                }
            }
        }
    }
    arg
}

impl CustomOp1 for MaxPool {
    fn name(&self) -> &'static str {
        "max_pool"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> candle_core::Result<(CpuStorage, Shape)> {
        let (b, h, w, c) = l.shape().dims4()?;
        let x = contiguous(s, l, "max_pool")?;
        let (ho, wo) = (self.window.out(h), self.window.out(w));
        let mut out = vec![0f32; b * ho * wo * c];
        out.par_chunks_mut(ho * wo * c)
            .zip(x.par_chunks(h * w * c))
            .for_each(|(dst, img)| {
                for (o, &i) in dst
                    .iter_mut()
                    .zip(&max_pool_argmax(img, (h, w, c), self.window))
                {
                    *o = img[i as usize];
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, ho, wo, c))))
    }

    fn bwd(
        &self,
        arg: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(arg.contiguous()?.apply_op2_no_bwd(
            &grad.contiguous()?,
            &MaxPoolBackward {
                window: self.window,
            },
        )?))
    }
}

/// `(x, dy) → dx` of [`MaxPool`] (the argmax recomputed from x).
struct MaxPoolBackward {
    window: Window,
}

impl CustomOp2 for MaxPoolBackward {
    fn name(&self) -> &'static str {
        "max_pool_backward"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (b, h, w, c) = l1.shape().dims4()?;
        let (x, g) = (
            contiguous(s1, l1, "max_pool_backward")?,
            contiguous(s2, l2, "max_pool_backward")?,
        );
        let (ho, wo) = (self.window.out(h), self.window.out(w));
        let mut out = vec![0f32; b * h * w * c];
        out.par_chunks_mut(h * w * c)
            .zip(x.par_chunks(h * w * c))
            .zip(g.par_chunks(ho * wo * c))
            .for_each(|((dx, img), dy)| {
                for (&i, &v) in max_pool_argmax(img, (h, w, c), self.window).iter().zip(dy) {
                    dx[i as usize] += v;
                }
            });
        Ok((CpuStorage::F32(out), Shape::from((b, h, w, c))))
    }
}

/// `SAME`-padded max-pooling, differentiable in `x`.
///
/// # Shapes
/// `x: (B, H, W, C)` → `(B, ⌈H/s⌉, ⌈W/s⌉, C)`.
pub fn max_pool(x: &Tensor, window: Window) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op1(MaxPool { window })
}

/// `gelu(h + b)` (tanh form) with `b` broadcast over rows, as one pass each way.
struct BiasGelu;

impl CustomOp2 for BiasGelu {
    fn name(&self) -> &'static str {
        "bias_gelu"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (h, b) = (
            contiguous(s1, l1, "bias_gelu")?,
            contiguous(s2, l2, "bias_gelu")?,
        );
        let n = b.len();
        let mut out = vec![0f32; h.len()];
        out.par_chunks_mut(n * 64)
            .zip(h.par_chunks(n * 64))
            .for_each(|(y, x)| {
                for (yr, xr) in y.chunks_mut(n).zip(x.chunks(n)) {
                    for ((o, &v), &bb) in yr.iter_mut().zip(xr).zip(b) {
                        *o = gelu_and_grad(v + bb).0;
                    }
                }
            });
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }

    fn bwd(
        &self,
        h: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let rows = h.dim(0)?;
        let packed = h.apply_op3_no_bwd(b, &grad.contiguous()?, &BiasGeluBackward)?;
        Ok((
            Some(packed.narrow(0, 0, rows)?),
            Some(packed.narrow(0, rows, 1)?.squeeze(0)?),
        ))
    }
}

/// `(h, b, dy) → [dh; Σ_rows dh]`. Row blocks are summed in block order (thread-count independent).
struct BiasGeluBackward;

impl CustomOp3 for BiasGeluBackward {
    fn name(&self) -> &'static str {
        "bias_gelu_backward"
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
        let (h, b, dy) = (
            contiguous(s1, l1, "bias_gelu")?,
            contiguous(s2, l2, "bias_gelu")?,
            contiguous(s3, l3, "bias_gelu")?,
        );
        let n = b.len();
        let rows = h.len() / n;
        let mut out = vec![0f32; (rows + 1) * n];
        let (dh, sum) = out.split_at_mut(rows * n);
        const BLOCK_ROWS: usize = 64;
        let partial: Vec<Vec<f32>> = dh
            .par_chunks_mut(n * BLOCK_ROWS)
            .zip(h.par_chunks(n * BLOCK_ROWS))
            .zip(dy.par_chunks(n * BLOCK_ROWS))
            .map(|((d, x), g)| {
                let mut acc = vec![0f32; n];
                for ((dr, xr), gr) in d.chunks_mut(n).zip(x.chunks(n)).zip(g.chunks(n)) {
                    for k in 0..n {
                        dr[k] = gr[k] * gelu_and_grad(xr[k] + b[k]).1;
                        acc[k] += dr[k];
                    }
                }
                acc
            })
            .collect();
        for part in partial {
            sum.iter_mut().zip(part).for_each(|(s, v)| *s += v);
        }
        Ok((CpuStorage::F32(out), Shape::from((rows + 1, n))))
    }
}

/// `gelu(h + b)`, differentiable in both.
///
/// # Shapes
/// `h: (rows, n)`, `b: (n)` → `(rows, n)`.
pub fn bias_gelu(h: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    h.contiguous()?.apply_op2(&b.contiguous()?, BiasGelu)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn values(t: &Tensor) -> Vec<f32> {
        t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }

    /// A 3×3 stride-2 convolution through the patches equals candle's `conv2d` on the input
    /// padded as `SAME` pads it (nothing before, one row and column after), and the gradients
    /// of input and kernel agree too.
    #[test]
    fn patch_convolution_matches_candles_conv2d_with_same_padding() {
        let d = Device::Cpu;
        let (b, h, w, c, o) = (2, 9, 8, 3, 5);
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (b, h, w, c), &d).unwrap()).unwrap();
        let k = Var::from_tensor(&Tensor::randn(0f32, 0.3, (o, c, 3, 3), &d).unwrap()).unwrap();
        let weight = Tensor::randn(0f32, 1.0, (b, 5, 4, o), &d).unwrap();
        // Ours: NHWC patches times the kernel laid out (dy, dx, c) × o.
        let km = k
            .as_tensor()
            .permute((2, 3, 1, 0))
            .unwrap()
            .reshape((9 * c, o))
            .unwrap();
        let p = patches(x.as_tensor(), Window { size: 3, stride: 2 }, 0.0).unwrap();
        assert_eq!(p.dims(), &[b, 5, 4, 9 * c]);
        let ours = p
            .reshape((b * 20, 9 * c))
            .unwrap()
            .matmul(&km)
            .unwrap()
            .reshape((b, 5, 4, o))
            .unwrap();
        // candle: NCHW, SAME = pad (0, 1) on rows (9 → 5 needs (5−1)·2+3−9 = 2: one before, one after)
        // and (0, 1) on columns (8 → 4 needs 1: after).
        let nchw = x.as_tensor().permute((0, 3, 1, 2)).unwrap();
        let padded = nchw
            .pad_with_zeros(2, 1, 1)
            .unwrap()
            .pad_with_zeros(3, 0, 1)
            .unwrap();
        let theirs = padded
            .conv2d(k.as_tensor(), 0, 2, 1, 1)
            .unwrap()
            .permute((0, 2, 3, 1))
            .unwrap();
        let diff = values(&(&ours - &theirs).unwrap().abs().unwrap());
        assert!(
            diff.iter().all(|&v| v < 1e-5),
            "forward differs by {:?}",
            diff.iter().cloned().fold(0f32, f32::max)
        );
        let ga = (ours * &weight)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let gb = (theirs * &weight)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for v in [&x, &k] {
            let (a, e) = (
                values(ga.get(v.as_tensor()).unwrap()),
                values(gb.get(v.as_tensor()).unwrap()),
            );
            assert!(e.iter().any(|v| v.abs() > 1e-2));
            for (p, q) in a.iter().zip(&e) {
                assert!((p - q).abs() < 1e-4 * (1.0 + q.abs()), "{p} vs {q}");
            }
        }
    }

    /// `unpatches` is the adjoint of `patches`: ⟨patches(x), c⟩ = ⟨x, unpatches(c)⟩, and its
    /// gradient is the patches of the output gradient.
    #[test]
    fn unpatches_is_the_adjoint_of_patches_with_gradients() {
        let d = Device::Cpu;
        let win = Window { size: 3, stride: 2 };
        let (b, h, w, c) = (2, 8, 6, 3);
        let x = Tensor::randn(0f32, 1.0, (b, h, w, c), &d).unwrap();
        let cols =
            Var::from_tensor(&Tensor::randn(0f32, 1.0, (b, 4, 3, 9 * c), &d).unwrap()).unwrap();
        let dot = |a: &Tensor, b: &Tensor| {
            (a * b)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        let up = unpatches(cols.as_tensor(), win, (h, w)).unwrap();
        assert_eq!(up.dims(), &[b, h, w, c]);
        let (lhs, rhs) = (
            dot(&patches(&x, win, 0.0).unwrap(), cols.as_tensor()),
            dot(&x, &up),
        );
        assert!(
            (lhs - rhs).abs() < 1e-3 * (1.0 + lhs.abs()),
            "{lhs} vs {rhs}"
        );
        let g = (up * &x).unwrap().sum_all().unwrap().backward().unwrap();
        let expected = values(&patches(&x, win, 0.0).unwrap());
        assert_eq!(values(g.get(cols.as_tensor()).unwrap()), expected);
        let err = unpatches(cols.as_tensor(), win, (5, 5))
            .unwrap_err()
            .to_string();
        assert!(err.contains("5×5"), "{err}");
    }

    #[test]
    fn stride_one_windows_are_centred_and_filled_outside() {
        let d = Device::Cpu;
        let x = Tensor::arange(1f32, 5.0, &d)
            .unwrap()
            .reshape((1, 2, 2, 1))
            .unwrap();
        let p = patches(&x, Window { size: 3, stride: 1 }, -9.0).unwrap();
        assert_eq!(p.dims(), &[1, 2, 2, 9]);
        // Top-left output: its window is centred on pixel (0, 0), so row 0 and column 0 lie outside.
        assert_eq!(
            values(&p)[..9],
            [-9.0, -9.0, -9.0, -9.0, 1.0, 2.0, -9.0, 3.0, 4.0]
        );
    }

    /// The pooling kernel equals the max over the −∞-filled patches, with gradients.
    #[test]
    fn max_pool_matches_the_max_over_patches() {
        let d = Device::Cpu;
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (2, 7, 6, 3), &d).unwrap()).unwrap();
        let win = Window { size: 3, stride: 2 };
        let w = Tensor::randn(0f32, 1.0, (2, 4, 3, 3), &d).unwrap();
        let fast = max_pool(x.as_tensor(), win).unwrap();
        let slow = patches(x.as_tensor(), win, f32::NEG_INFINITY)
            .unwrap()
            .reshape((2, 4, 3, 9, 3))
            .unwrap()
            .max(3)
            .unwrap();
        assert_eq!(values(&fast), values(&slow));
        let gf = (fast * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gs = (slow * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let (a, e) = (
            values(gf.get(x.as_tensor()).unwrap()),
            values(gs.get(x.as_tensor()).unwrap()),
        );
        assert!(e.iter().any(|v| v.abs() > 0.1));
        for (p, q) in a.iter().zip(&e) {
            assert!((p - q).abs() < 1e-5, "{p} vs {q}");
        }
    }

    #[test]
    fn bias_gelu_matches_the_primitive_ops_with_gradients() {
        let d = Device::Cpu;
        let h = Var::from_tensor(&Tensor::randn(0f32, 2.0, (150, 7), &d).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 0.5, 7, &d).unwrap()).unwrap();
        let w = Tensor::randn(0f32, 1.0, (150, 7), &d).unwrap();
        let fused = bias_gelu(h.as_tensor(), b.as_tensor()).unwrap();
        let plain = h
            .as_tensor()
            .broadcast_add(b.as_tensor())
            .unwrap()
            .gelu()
            .unwrap();
        assert!(values(&(&fused - &plain).unwrap().abs().unwrap())
            .iter()
            .all(|&v| v < 1e-5));
        let gf = (fused * &w).unwrap().sum_all().unwrap().backward().unwrap();
        let gp = (plain * &w).unwrap().sum_all().unwrap().backward().unwrap();
        for v in [&h, &b] {
            for (p, q) in values(gf.get(v.as_tensor()).unwrap())
                .iter()
                .zip(&values(gp.get(v.as_tensor()).unwrap()))
            {
                assert!((p - q).abs() < 1e-4 * (1.0 + q.abs()), "{p} vs {q}");
            }
        }
    }

    #[test]
    fn gradients_are_bit_identical_on_any_thread_count() {
        let d = Device::Cpu;
        let x = Var::from_tensor(&Tensor::randn(0f32, 1.0, (5, 12, 12, 4), &d).unwrap()).unwrap();
        let b = Var::from_tensor(&Tensor::randn(0f32, 1.0, 36, &d).unwrap()).unwrap();
        let grads = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let p = patches(x.as_tensor(), Window { size: 3, stride: 2 }, 0.0)
                        .unwrap()
                        .reshape((180, 36))
                        .unwrap();
                    let g = bias_gelu(&p, b.as_tensor())
                        .unwrap()
                        .sqr()
                        .unwrap()
                        .sum_all()
                        .unwrap()
                        .backward()
                        .unwrap();
                    (
                        values(g.get(x.as_tensor()).unwrap()),
                        values(g.get(b.as_tensor()).unwrap()),
                    )
                })
        };
        let one = grads(1);
        assert_eq!(grads(2), one);
        assert_eq!(grads(3), one);
    }
}
