//! The LayerNorm MLP (Dense → bias + GELU + LayerNorm → … → Dense) with a forward that keeps
//! its own tape and a hand-written backward, both outside candle's autograd graph.
//!
//! Why: at the sizes CPU runs use (widths 128–256, 768 stacked rows) the graph costs as much as
//! the products. Each op allocates a zero-filled output, the backward of every product reads a
//! transposed copy, and the fused GELU-LayerNorm backward recomputes its forward. Here a forward
//! keeps what its backward needs (each layer's input, the normalised activations, the GELU
//! slopes, 1/σ per row), scratch comes from buffers the network keeps between steps, and
//! products read transposes by stride.
//!
//! Use: [`Mlp::forward_taped`](super::Mlp::forward_taped) returns the output as a fresh `Var`
//! with its [`Tape`]; the loss is built on the `Var` with candle ops; [`Taped::backward`] runs
//! the loss's backward, then each tape's, adding the parameters' gradients into the same
//! `GradStore` that the optimiser reads. The arithmetic is that of the graph path (the same
//! products, the same per-row kernels, the same fixed 32-row blocks for the parameter sums), so
//! results do not depend on the thread count.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use candle_core::{backprop::GradStore, Device, Storage, Tensor, Var};
use rayon::prelude::*;

use super::fused::{hidden_row_backward, normalise_row};
use super::gemm::{matmul, Op};
use super::simd::multiversion;

/// Rows per block of the parameter-gradient sums: partial sums are added in block order, so the
/// result does not depend on how rayon schedules the blocks.
const BLOCK_ROWS: usize = 32;

/// Scratch buffers kept between steps, by length (a training step asks for the same sizes each
/// time). A buffer's old contents are stale but initialised; every user overwrites it.
#[derive(Clone, Default)]
pub(crate) struct Buffers(Arc<Mutex<HashMap<usize, Vec<Vec<f32>>>>>);

impl Buffers {
    fn take(&self, len: usize) -> Vec<f32> {
        let reused = self
            .0
            .lock()
            .expect("invariant: no panic while the pool is locked")
            .get_mut(&len)
            .and_then(Vec::pop);
        reused.unwrap_or_else(|| vec![0f32; len])
    }

    fn give(&self, buf: Vec<f32>) {
        if buf.is_empty() {
            return;
        }
        self.0
            .lock()
            .expect("invariant: no panic while the pool is locked")
            .entry(buf.len())
            .or_default()
            .push(buf);
    }
}

/// What follows a layer's `x·W + b`.
pub(crate) enum After {
    /// Nothing (an output layer).
    Nothing,
    /// ReLU (the plain MLPs of policies and dynamics).
    Relu,
    /// GELU, then LayerNorm with this scale and offset.
    GeluLayerNorm(Tensor, Tensor),
}

/// One layer's parameters as the kernels read them: weight (in×out), bias, and what follows.
pub(crate) struct LayerParams {
    pub weight: Tensor,
    pub bias: Tensor,
    pub after: After,
    pub input: usize,
    pub output: usize,
}

/// A read lock on a contiguous f32 CPU tensor's values.
struct Read<'a> {
    storage: candle_core::StorageRef<'a>,
    range: (usize, usize),
}

impl<'a> Read<'a> {
    fn new(t: &'a Tensor, what: &str) -> candle_core::Result<Read<'a>> {
        let (storage, layout) = t.storage_and_layout();
        let range = layout.contiguous_offsets().ok_or_else(|| {
            candle_core::Error::Msg(format!("taped MLP: {what} must be contiguous"))
        })?;
        match &*storage {
            Storage::Cpu(s) if s.as_slice::<f32>().is_ok() => Ok(Read { storage, range }),
            _ => Err(candle_core::Error::Msg(format!(
                "taped MLP: {what} must be an f32 tensor on the CPU"
            ))),
        }
    }

    fn slice(&self) -> &[f32] {
        match &*self.storage {
            Storage::Cpu(s) => match s.as_slice::<f32>() {
                Ok(v) => &v[self.range.0..self.range.1],
                Err(_) => unreachable!("checked in Read::new"),
            },
            _ => unreachable!("checked in Read::new"),
        }
    }
}

/// What one layer's backward needs from its forward.
struct LayerTape {
    /// The layer's input, rows × in.
    input: Vec<f32>,
    /// GELU-LayerNorm layers: the normalised activations â and the GELU slopes, rows × out,
    /// and 1/σ per row. ReLU layers: the slopes (1 where x·W + b ≥ 0, as candle's ReLU
    /// gradient). Empty otherwise.
    normalised: Vec<f32>,
    slope: Vec<f32>,
    inv_std: Vec<f32>,
}

/// An MLP forward's record, to run its backward once the loss's gradient at the output is known.
pub struct Tape {
    rows: usize,
    /// Rows `grad_rows..rows` are held constant: their output gradient must be zero, and the
    /// backward leaves them out (their parameter-gradient terms are exact zeros).
    grad_rows: usize,
    params: Vec<LayerParams>,
    layers: Vec<LayerTape>,
    buffers: Buffers,
}

multiversion! {
    /// One hidden row forward: `p += b` in place, â = LN(gelu(p)) before its affine, the GELU
    /// slopes, and `y = â·scale + beta`; returns 1/σ. With `slope` empty the slopes are skipped.
    /// The arithmetic is the fused op's (`fused::normalise_row`), so the bits are the same.
    #[allow(clippy::too_many_arguments)]
    fn hidden_row(p: &mut [f32], b: &[f32], scale: &[f32], beta: &[f32], normalised: &mut [f32], slope: &mut [f32], y: &mut [f32], inv_out: &mut f32) {
        for (x, &bb) in p.iter_mut().zip(b) {
            *x += bb;
        }
        let grad = if slope.is_empty() { None } else { Some(slope) };
        let (mean, inv) = normalise_row(p, normalised, grad);
        for (((a, yy), s), o) in normalised.iter_mut().zip(y.iter_mut()).zip(scale).zip(beta) {
            *a = (*a - mean) * inv;
            *yy = *a * s + o;
        }
        *inv_out = inv;
    }
}

multiversion! {
    /// `y = max(y, 0)` in place, with the slope candle's ReLU backward uses (1 where y ≥ 0).
    fn relu_with_slope(y: &mut [f32], slope: &mut [f32]) {
        for (v, s) in y.iter_mut().zip(slope.iter_mut()) {
            *s = if *v >= 0.0 { 1.0 } else { 0.0 };
            *v = v.max(0.0);
        }
    }
}

/// A plain or ReLU layer's backward at its output: `d *= slope` (when there are slopes) and the
/// bias gradient, the column sums of `d` in row order. Rows split for the product, columns for
/// the sums, so every element and every sum is computed as on one thread.
fn relu_backward(d: &mut [f32], slope: &[f32], o: usize) -> Vec<f32> {
    let mut db = vec![0f32; o];
    let sum_columns = |first: usize, db: &mut [f32], d: &[f32]| {
        let n = db.len();
        for row in d.chunks(o) {
            for (s, v) in db.iter_mut().zip(&row[first..first + n]) {
                *s += v;
            }
        }
    };
    if rayon::current_num_threads() > 1 {
        if !slope.is_empty() {
            let span = o * BLOCK_ROWS;
            d.par_chunks_mut(span)
                .zip(slope.par_chunks(span))
                .for_each(|(dd, ss)| dd.iter_mut().zip(ss).for_each(|(dv, sv)| *dv *= sv));
        }
        let width = o.div_ceil(rayon::current_num_threads()).max(16);
        let d = &*d;
        db.par_chunks_mut(width)
            .enumerate()
            .for_each(|(c, dbc)| sum_columns(c * width, dbc, d));
    } else {
        for (dv, sv) in d.iter_mut().zip(slope) {
            *dv *= sv;
        }
        sum_columns(0, &mut db, d);
    }
    db
}

/// `y = x·W + b` for every row, and for a hidden layer the GELU-LayerNorm after it. Returns y
/// and the layer's tape (its input `x`; with `keep`, the normalised activations, slopes and 1/σ).
fn layer_forward(
    p: &LayerParams,
    x: Vec<f32>,
    rows: usize,
    keep: bool,
    buffers: &Buffers,
) -> candle_core::Result<(Vec<f32>, LayerTape)> {
    let (i, o) = (p.input, p.output);
    let mut product = buffers.take(rows * o);
    let w = Read::new(&p.weight, "weight")?;
    matmul(&mut product, &x, Op::N, w.slice(), Op::N, rows, o, i, false);
    let mut tape = LayerTape {
        input: x,
        normalised: Vec::new(),
        slope: Vec::new(),
        inv_std: Vec::new(),
    };
    let b = Read::new(&p.bias, "bias")?;
    let b = b.slice();
    let (scale, beta) = match &p.after {
        After::GeluLayerNorm(scale, beta) => (scale, beta),
        After::Nothing | After::Relu => {
            let relu = matches!(p.after, After::Relu);
            let mut slope = if relu && keep {
                buffers.take(rows * o)
            } else {
                Vec::new()
            };
            // Each element is computed alone, so splitting the rows cannot change a bit.
            let block = |(pb, sb): (&mut [f32], &mut [f32])| {
                for row in pb.chunks_mut(o) {
                    for (v, bb) in row.iter_mut().zip(b) {
                        *v += bb;
                    }
                }
                if relu && !sb.is_empty() {
                    relu_with_slope(pb, sb);
                } else if relu {
                    pb.iter_mut().for_each(|v| *v = v.max(0.0));
                }
            };
            let span = o * BLOCK_ROWS;
            if rayon::current_num_threads() > 1 {
                let slope_blocks: Vec<&mut [f32]> = if slope.is_empty() {
                    product.chunks(span).map(|_| &mut [][..]).collect()
                } else {
                    slope.chunks_mut(span).collect()
                };
                product
                    .par_chunks_mut(span)
                    .zip(slope_blocks)
                    .for_each(block);
            } else {
                block((&mut product, &mut slope));
            }
            tape.slope = slope;
            return Ok((product, tape));
        }
    };
    let (scale, beta) = (
        Read::new(scale, "LayerNorm scale")?,
        Read::new(beta, "LayerNorm offset")?,
    );
    let (s, bt) = (scale.slice(), beta.slice());
    let mut y = buffers.take(rows * o);
    let mut normalised = buffers.take(rows * o);
    let mut slope = if keep {
        buffers.take(rows * o)
    } else {
        Vec::new()
    };
    let mut inv_std = buffers.take(rows);
    // Without a tape the slopes are skipped: each row gets an empty slope slice.
    let slope_rows: Vec<&mut [f32]> = if keep {
        slope.chunks_mut(o).collect()
    } else {
        (0..rows).map(|_| &mut [][..]).collect()
    };
    product
        .par_chunks_mut(o)
        .zip(normalised.par_chunks_mut(o))
        .zip(slope_rows)
        .zip(y.par_chunks_mut(o))
        .zip(inv_std.par_iter_mut())
        .with_min_len(BLOCK_ROWS)
        .for_each(|((((pr, nr), sr), yr), inv)| hidden_row(pr, b, s, bt, nr, sr, yr, inv));
    buffers.give(product);
    if keep {
        tape.normalised = normalised;
        tape.slope = slope;
        tape.inv_std = inv_std;
    } else {
        buffers.give(normalised);
        buffers.give(inv_std);
    }
    Ok((y, tape))
}

/// A forward pass's output rows and their shape, with the tape when one was kept.
struct Output {
    values: Vec<f32>,
    shape: (usize, usize),
    tape: Option<Tape>,
}

/// The forward pass over `params` on the rows of `x` (`cols` wide); with `taped` it keeps the
/// tape for the backward.
fn run(
    params: Vec<LayerParams>,
    x: &[f32],
    cols: usize,
    buffers: &Buffers,
    taped: bool,
) -> candle_core::Result<Output> {
    let rows = x.len() / cols.max(1);
    let first = params
        .first()
        .ok_or_else(|| candle_core::Error::Msg("taped MLP: no layers".into()))?;
    if cols != first.input {
        return Err(candle_core::Error::Msg(format!(
            "taped MLP: input has {cols} columns, the first layer takes {}",
            first.input
        )));
    }
    let mut h = buffers.take(rows * cols);
    h.copy_from_slice(x);
    let mut layers = Vec::new();
    for p in &params {
        let (y, layer) = layer_forward(p, h, rows, taped, buffers)?;
        h = y;
        if taped {
            layers.push(layer);
        } else {
            buffers.give(layer.input);
        }
    }
    let out_cols = params.last().map_or(cols, |p| p.output);
    let tape = taped.then(|| Tape {
        rows,
        grad_rows: rows,
        params,
        layers,
        buffers: buffers.clone(),
    });
    Ok(Output {
        values: h,
        shape: (rows, out_cols),
        tape,
    })
}

/// [`run`] on a tensor's rows.
fn run_on(
    params: Vec<LayerParams>,
    x: &Tensor,
    buffers: &Buffers,
    taped: bool,
) -> candle_core::Result<Output> {
    let x = x.contiguous()?;
    let read = Read::new(&x, "input")?;
    run(params, read.slice(), x.dim(1)?, buffers, taped)
}

/// The forward pass without a tape (a target copy, an evaluation): no graph, no gradient.
pub(crate) fn forward(
    params: Vec<LayerParams>,
    x: &Tensor,
    buffers: &Buffers,
) -> candle_core::Result<Tensor> {
    let out = run_on(params, x, buffers, false)?;
    Tensor::from_vec(out.values, out.shape, &Device::Cpu)
}

/// The forward pass with a tape, recorded in `taped`; the output is a leaf of the loss's graph.
/// Rows from `grad_rows` on are held constant (the loss reads them detached): the backward
/// skips them, and fails if one of them receives a gradient.
pub(crate) fn forward_taped(
    params: Vec<LayerParams>,
    x: &Tensor,
    buffers: &Buffers,
    taped: &mut Taped,
    grad_rows: usize,
) -> candle_core::Result<Tensor> {
    if x.track_op() {
        // The input needs its own gradient: the pass joins the graph as one op whose backward
        // runs the tape, returns the input's gradient and leaves the parameters' in the sink.
        let op = TapedOp {
            params: Mutex::new(Some(params)),
            buffers: buffers.clone(),
            tape: Mutex::new(None),
            sink: taped.sink.clone(),
            grad_rows,
        };
        return x.contiguous()?.apply_op1(op);
    }
    let out = run_on(params, x, buffers, true)?;
    let var = Var::from_vec(out.values, out.shape, &Device::Cpu)?;
    let t = var.as_tensor().clone();
    let mut tape = out.tape.expect("invariant: run keeps a tape when asked");
    tape.grad_rows = grad_rows.min(tape.rows);
    taped.tapes.push((var, tape));
    Ok(t)
}

/// Parameter gradients left by [`TapedOp`]s' backward passes, for [`Taped::backward`].
type Sink = Arc<Mutex<Vec<(Tensor, Tensor)>>>;

/// A taped forward as one graph op, for an input that needs its own gradient.
struct TapedOp {
    /// Taken by the forward.
    params: Mutex<Option<Vec<LayerParams>>>,
    buffers: Buffers,
    /// Left by the forward, taken by the backward.
    tape: Mutex<Option<Tape>>,
    sink: Sink,
    /// As [`Tape::grad_rows`].
    grad_rows: usize,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock()
        .expect("invariant: no panic while a taped op is locked")
}

impl candle_core::CustomOp1 for TapedOp {
    fn name(&self) -> &'static str {
        "taped_mlp"
    }

    fn cpu_fwd(
        &self,
        storage: &candle_core::CpuStorage,
        layout: &candle_core::Layout,
    ) -> candle_core::Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let (rows, cols) = layout.shape().dims2()?;
        let x = super::inplace::contiguous(storage, layout, "taped MLP input")?;
        let params = lock(&self.params)
            .take()
            .ok_or_else(|| candle_core::Error::Msg("taped MLP: the op ran twice".into()))?;
        let mut out = run(params, x, cols, &self.buffers, true)?;
        debug_assert_eq!(out.shape.0, rows);
        if let Some(tape) = &mut out.tape {
            tape.grad_rows = self.grad_rows.min(rows);
        }
        *lock(&self.tape) = out.tape;
        Ok((candle_core::CpuStorage::F32(out.values), out.shape.into()))
    }

    fn bwd(
        &self,
        _arg: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        let tape = lock(&self.tape).take().ok_or_else(|| {
            candle_core::Error::Msg("taped MLP: a second backward through one forward".into())
        })?;
        let mut pairs = Vec::new();
        let dx = tape.backward_with(grad_res, true, &mut |p, g| {
            pairs.push((p.clone(), g));
            Ok(())
        })?;
        lock(&self.sink).extend(pairs);
        Ok(dx)
    }
}

/// Adds `grad` to the gradient already stored for `param`, or stores it.
fn add_grad(grads: &mut GradStore, param: &Tensor, grad: Tensor) -> candle_core::Result<()> {
    let sum = match grads.get(param) {
        Some(g) => (g + grad)?,
        None => grad,
    };
    grads.insert(param, sum);
    Ok(())
}

impl Tape {
    /// The backward pass from `dy`, the loss's gradient at the output, adding every parameter's
    /// gradient into `grads`. The input's gradient is not formed (the input is data).
    pub fn backward(self, dy: &Tensor, grads: &mut GradStore) -> candle_core::Result<()> {
        self.backward_with(dy, false, &mut |p, g| add_grad(grads, p, g))?;
        Ok(())
    }

    /// The backward pass from `dy`, handing each parameter's gradient to `emit`; with
    /// `input_grad`, also the input's gradient.
    fn backward_with(
        self,
        dy: &Tensor,
        input_grad: bool,
        emit: &mut dyn FnMut(&Tensor, Tensor) -> candle_core::Result<()>,
    ) -> candle_core::Result<Option<Tensor>> {
        let Tape {
            rows: all_rows,
            grad_rows: rows,
            params,
            layers,
            buffers,
        } = self;
        let dy = dy.contiguous()?;
        let dy = Read::new(&dy, "output gradient")?;
        let dy = dy.slice();
        let live = rows * (dy.len() / all_rows.max(1));
        if dy[live..].iter().any(|&v| v != 0.0) {
            return Err(candle_core::Error::Msg(format!(
                "taped MLP: rows {rows} to {all_rows} are held constant but received a gradient"
            )));
        }
        let mut d = buffers.take(live);
        d.copy_from_slice(&dy[..live]);
        for (idx, (p, t)) in params.iter().zip(layers).enumerate().rev() {
            let (i, o) = (p.input, p.output);
            let dev = &Device::Cpu;
            // The live rows of the tape (every tape buffer is row-major, or empty).
            let first = |v: &[f32], per_row: usize| -> std::ops::Range<usize> {
                0..v.len().min(rows * per_row)
            };
            let (input, normalised, slope, inv_std) = (
                &t.input[first(&t.input, i)],
                &t.normalised[first(&t.normalised, o)],
                &t.slope[first(&t.slope, o)],
                &t.inv_std[first(&t.inv_std, 1)],
            );
            // d holds dL/dy; turn it into dL/d(pre-activation) with the bias-side sums.
            match &p.after {
                After::Nothing | After::Relu => {
                    let db = relu_backward(&mut d, slope, o);
                    emit(&p.bias, Tensor::from_vec(db, o, dev)?)?;
                }
                After::GeluLayerNorm(scale, beta) => {
                    let s = Read::new(scale, "LayerNorm scale")?;
                    let s = s.slice();
                    let partial: Vec<Vec<f32>> = d
                        .par_chunks_mut(o * BLOCK_ROWS)
                        .zip(normalised.par_chunks(o * BLOCK_ROWS))
                        .zip(slope.par_chunks(o * BLOCK_ROWS))
                        .zip(inv_std.par_chunks(BLOCK_ROWS))
                        .map(|(((db, nb), sb), ib)| {
                            let mut acc = vec![0f32; 3 * o];
                            for (((dr, nr), sr), &inv) in
                                db.chunks_mut(o).zip(nb.chunks(o)).zip(sb.chunks(o)).zip(ib)
                            {
                                hidden_row_backward(dr, nr, sr, s, inv, &mut acc);
                            }
                            acc
                        })
                        .collect();
                    let mut acc = vec![0f32; 3 * o];
                    for part in partial {
                        for (s, v) in acc.iter_mut().zip(part) {
                            *s += v;
                        }
                    }
                    emit(&p.bias, Tensor::from_slice(&acc[..o], o, dev)?)?;
                    emit(scale, Tensor::from_slice(&acc[o..2 * o], o, dev)?)?;
                    emit(beta, Tensor::from_slice(&acc[2 * o..], o, dev)?)?;
                }
            }
            let mut dw = vec![0f32; i * o];
            matmul(&mut dw, input, Op::T, &d, Op::N, i, o, rows, false);
            emit(&p.weight, Tensor::from_vec(dw, (i, o), dev)?)?;
            if idx > 0 || input_grad {
                let mut dx = buffers.take(rows * i);
                let w = Read::new(&p.weight, "weight")?;
                matmul(&mut dx, &d, Op::N, w.slice(), Op::T, rows, i, o, false);
                buffers.give(std::mem::replace(&mut d, dx));
            }
            for buf in [t.input, t.normalised, t.slope, t.inv_std] {
                buffers.give(buf);
            }
        }
        if input_grad {
            let cols = params.first().map_or(0, |p| p.input);
            d.resize(all_rows * cols, 0.0);
            return Ok(Some(Tensor::from_vec(d, (all_rows, cols), &Device::Cpu)?));
        }
        buffers.give(d);
        Ok(None)
    }
}

/// Outputs computed outside the graph, as `Var`s, with the tapes that finish their backward.
#[derive(Default)]
pub struct Taped {
    tapes: Vec<(Var, Tape)>,
    sink: Sink,
    /// Run every network through candle's graph instead (the reference the taped passes are
    /// tested against).
    graph: bool,
}

impl Taped {
    /// A recorder that keeps no tapes: `forward_taped` runs the graph path.
    pub fn graph() -> Taped {
        Taped {
            tapes: Vec::new(),
            sink: Sink::default(),
            graph: true,
        }
    }

    /// Whether networks run through the graph instead of taping.
    pub fn uses_graph(&self) -> bool {
        self.graph
    }

    /// `loss.backward()` (which runs the backward of every taped op inside the graph), then
    /// each tape's backward from its output's gradient.
    pub fn backward(self, loss: &Tensor) -> candle_core::Result<GradStore> {
        let mut grads = loss.backward()?;
        for (param, grad) in lock(&self.sink).drain(..) {
            add_grad(&mut grads, &param, grad)?;
        }
        for (var, tape) in self.tapes {
            if let Some(dy) = grads.remove(var.as_tensor()) {
                tape.backward(&dy, &mut grads)?;
            }
        }
        Ok(grads)
    }
}
