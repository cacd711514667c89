//! Row-major matrix products on plain slices, through the `gemm` crate that candle's CPU matmul
//! uses, with transposes read by stride instead of copied.

use gemm::Parallelism;

/// How an operand is read: as stored, or transposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Op {
    N,
    T,
}

/// `dst (m×n) = op(a) · op(b)` (or `+=` with `accumulate`), every matrix row-major and dense;
/// `op(a)` is m×k, `op(b)` is k×n. Threads as candle's matmul: all of rayon's when it has more
/// than one.
///
/// # Panics
/// When a slice's length does not match its shape: a caller's invariant, checked before the
/// product reads any memory.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    dst: &mut [f32],
    a: &[f32],
    a_op: Op,
    b: &[f32],
    b_op: Op,
    m: usize,
    n: usize,
    k: usize,
    accumulate: bool,
) {
    assert_eq!(dst.len(), m * n, "matmul: destination is not {m}x{n}");
    assert_eq!(a.len(), m * k, "matmul: left operand is not {m}x{k}");
    assert_eq!(b.len(), k * n, "matmul: right operand is not {k}x{n}");
    if m == 0 || n == 0 {
        return;
    }
    // (column stride, row stride) of op(x) viewed as rows × cols, x stored row-major.
    let strides = |op: Op, rows: usize, cols: usize| match op {
        Op::N => (1isize, cols as isize),
        Op::T => (rows as isize, 1isize),
    };
    let (a_cs, a_rs) = strides(a_op, m, k);
    let (b_cs, b_rs) = strides(b_op, k, n);
    let threads = rayon::current_num_threads();
    let parallelism = if threads > 1 {
        Parallelism::Rayon(threads)
    } else {
        Parallelism::None
    };
    // SAFETY: the lengths are checked above, so with these strides every index the product
    // reads (a: m×k, b: k×n) and writes (dst: m×n) is inside its slice; dst does not alias
    // the operands (one &mut and two & borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            if accumulate { 1.0 } else { 0.0 },
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], a_op: Op, b: &[f32], b_op: Op, m: usize, n: usize, k: usize) -> Vec<f32> {
        let at = |i: usize, p: usize| match a_op {
            Op::N => a[i * k + p],
            Op::T => a[p * m + i],
        };
        let bt = |p: usize, j: usize| match b_op {
            Op::N => b[p * n + j],
            Op::T => b[j * k + p],
        };
        let mut out = vec![0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k).map(|p| at(i, p) * bt(p, j)).sum();
            }
        }
        out
    }

    #[test]
    fn every_transpose_matches_the_definition() {
        let (m, n, k) = (13, 7, 29);
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.1)
            .collect();
        let b: Vec<f32> = (0..k * n)
            .map(|i| ((i * 5 % 13) as f32 - 6.0) * 0.1)
            .collect();
        for a_op in [Op::N, Op::T] {
            for b_op in [Op::N, Op::T] {
                let mut out = vec![f32::NAN; m * n];
                matmul(&mut out, &a, a_op, &b, b_op, m, n, k, false);
                let want = naive(&a, a_op, &b, b_op, m, n, k);
                for (x, y) in out.iter().zip(&want) {
                    assert!((x - y).abs() < 1e-4, "{a_op:?}{b_op:?}: {x} vs {y}");
                }
                // Accumulating adds the product to what is there.
                matmul(&mut out, &a, a_op, &b, b_op, m, n, k, true);
                for (x, y) in out.iter().zip(&want) {
                    assert!((x - 2.0 * y).abs() < 2e-4, "{a_op:?}{b_op:?} accumulate");
                }
            }
        }
    }
}
