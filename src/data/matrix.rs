//! A row-major `f32` matrix: the struct-of-arrays storage of every per-transition field.

/// `rows × cols` values, row-major.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Matrix {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f32>,
}

impl Matrix {
    /// Wraps `data`; panics if the length is not `rows * cols` (a programming error).
    pub fn new(rows: usize, cols: usize, data: Vec<f32>) -> Matrix {
        assert_eq!(
            data.len(),
            rows * cols,
            "invariant: matrix data length = rows * cols"
        );
        Matrix { rows, cols, data }
    }

    /// An empty matrix with `cols` columns, ready for [`Matrix::push_row`].
    pub fn with_cols(cols: usize) -> Matrix {
        Matrix {
            rows: 0,
            cols,
            data: Vec::new(),
        }
    }

    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.cols..(i + 1) * self.cols]
    }

    pub fn push_row(&mut self, row: &[f32]) {
        assert_eq!(
            row.len(),
            self.cols,
            "invariant: pushed row has the matrix's width"
        );
        self.data.extend_from_slice(row);
        self.rows += 1;
    }

    /// Appends all rows of `other` (same width).
    pub fn extend(&mut self, other: &Matrix) {
        assert_eq!(
            other.cols, self.cols,
            "invariant: appended matrix has the same width"
        );
        self.data.extend_from_slice(&other.data);
        self.rows += other.rows;
    }

    /// The first non-finite entry, as (row, col, value).
    pub fn find_non_finite(&self) -> Option<(usize, usize, f32)> {
        let cols = self.cols.max(1);
        self.data
            .iter()
            .position(|v| !v.is_finite())
            .map(|i| (i / cols, i % cols, self.data[i]))
    }
}
