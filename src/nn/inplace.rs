//! In-place element-wise updates for the optimiser and target networks.
//!
//! Written with candle's stock ops, one Adam step is ten tensor ops per parameter, each
//! allocating a fresh parameter-sized buffer; these kernels update the buffers where they are
//! in one pass each, parallel over fixed chunks (element-wise, so the result does not depend on
//! the thread count).

use candle_core::{CpuStorage, InplaceOp2, InplaceOp3, Layout, Tensor};
use rayon::prelude::*;

use super::simd::multiversion;

/// Elements per parallel chunk: large enough that scheduling costs nothing.
const CHUNK: usize = 1 << 14;

pub(super) fn contiguous<'a>(
    s: &'a CpuStorage,
    l: &Layout,
    op: &str,
) -> candle_core::Result<&'a [f32]> {
    let (a, b) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg(format!("{op}: operand must be contiguous")))?;
    Ok(&s.as_slice::<f32>()?[a..b])
}

fn contiguous_mut<'a>(
    s: &'a mut CpuStorage,
    l: &Layout,
    op: &str,
) -> candle_core::Result<&'a mut [f32]> {
    let (a, b) = l
        .contiguous_offsets()
        .ok_or_else(|| candle_core::Error::Msg(format!("{op}: target must be contiguous")))?;
    match s {
        CpuStorage::F32(v) => Ok(&mut v[a..b]),
        _ => Err(candle_core::Error::Msg(format!(
            "{op}: only f32 tensors are updated in place"
        ))),
    }
}

fn check_len(op: &str, dst: usize, src: usize) -> candle_core::Result<()> {
    if dst == src {
        Ok(())
    } else {
        Err(candle_core::Error::Msg(format!(
            "{op}: target has {dst} elements, source {src}"
        )))
    }
}

multiversion! {
    fn moment_chunk(m: &mut [f32], g: &[f32], decay: f32, rest: f32, square: bool) {
        if square {
            m.iter_mut().zip(g).for_each(|(m, &g)| *m = *m * decay + (g * g) * rest);
        } else {
            m.iter_mut().zip(g).for_each(|(m, &g)| *m = *m * decay + g * rest);
        }
    }
}

multiversion! {
    fn adam_chunk(p: &mut [f32], m: &[f32], v: &[f32], step: f32, inv_c2: f32, eps: f32) {
        for ((p, &m), &v) in p.iter_mut().zip(m).zip(v) {
            *p -= (m / ((v * inv_c2).sqrt() + eps)) * step;
        }
    }
}

multiversion! {
    fn polyak_chunk(t: &mut [f32], o: &[f32], tau: f32, keep: f32) {
        t.iter_mut().zip(o).for_each(|(t, &o)| *t = o * tau + *t * keep);
    }
}

/// `m ← decay·m + (1 − decay)·f(g)` with f = identity or square (Adam's two moments).
struct Moment {
    decay: f32,
    rest: f32,
    square: bool,
}

impl InplaceOp2 for Moment {
    fn name(&self) -> &'static str {
        "adam_moment"
    }
    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<()> {
        let g = contiguous(s2, l2, self.name())?;
        let m = contiguous_mut(s1, l1, self.name())?;
        check_len(self.name(), m.len(), g.len())?;
        let (decay, rest, square) = (self.decay, self.rest, self.square);
        m.par_chunks_mut(CHUNK)
            .zip(g.par_chunks(CHUNK))
            .for_each(|(m, g)| moment_chunk(m, g, decay, rest, square));
        Ok(())
    }
}

/// `p ← p − step·m / (sqrt(v·inv_c2) + eps)`.
struct AdamApply {
    step: f32,
    inv_c2: f32,
    eps: f32,
}

impl InplaceOp3 for AdamApply {
    fn name(&self) -> &'static str {
        "adam_apply"
    }
    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<()> {
        let (m, v) = (
            contiguous(s2, l2, self.name())?,
            contiguous(s3, l3, self.name())?,
        );
        let p = contiguous_mut(s1, l1, self.name())?;
        check_len(self.name(), p.len(), m.len())?;
        check_len(self.name(), p.len(), v.len())?;
        let (step, inv_c2, eps) = (self.step, self.inv_c2, self.eps);
        p.par_chunks_mut(CHUNK)
            .zip(m.par_chunks(CHUNK))
            .zip(v.par_chunks(CHUNK))
            .for_each(|((p, m), v)| adam_chunk(p, m, v, step, inv_c2, eps));
        Ok(())
    }
}

/// `t ← tau·o + (1 − tau)·t` (Polyak averaging of a target copy).
struct Polyak {
    tau: f32,
    keep: f32,
}

impl InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "polyak"
    }
    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<()> {
        let o = contiguous(s2, l2, self.name())?;
        let t = contiguous_mut(s1, l1, self.name())?;
        check_len(self.name(), t.len(), o.len())?;
        let (tau, keep) = (self.tau, self.keep);
        t.par_chunks_mut(CHUNK)
            .zip(o.par_chunks(CHUNK))
            .for_each(|(t, o)| polyak_chunk(t, o, tau, keep));
        Ok(())
    }
}

/// Adam's moment update, in place.
pub fn moment_update(m: &Tensor, g: &Tensor, decay: f64, square: bool) -> candle_core::Result<()> {
    m.inplace_op2(
        &g.contiguous()?,
        &Moment {
            decay: decay as f32,
            rest: (1.0 - decay) as f32,
            square,
        },
    )
}

/// Adam's parameter update from bias-corrected moments, in place.
pub fn adam_apply(
    p: &Tensor,
    m: &Tensor,
    v: &Tensor,
    step: f64,
    c2: f64,
    eps: f64,
) -> candle_core::Result<()> {
    p.inplace_op3(
        m,
        v,
        &AdamApply {
            step: step as f32,
            inv_c2: (1.0 / c2) as f32,
            eps: eps as f32,
        },
    )
}

/// Polyak averaging, in place.
pub fn polyak_in_place(target: &Tensor, online: &Tensor, tau: f64) -> candle_core::Result<()> {
    target.inplace_op2(
        &online.contiguous()?,
        &Polyak {
            tau: tau as f32,
            keep: (1.0 - tau) as f32,
        },
    )
}
