//! Row-major matrix helpers on plain slices, backed by faer's GEMM (always `Par::Seq`: at
//! these sizes faer's own threading is slower; we split batches across threads instead).

use faer::{Accum, MatMut, MatRef, Par};

use crate::real::Real;

/// A row-major operand: `data` holds `rows × cols` values; `t` means "use its transpose".
#[derive(Clone, Copy)]
pub struct Op<'a, T> {
    pub data: &'a [T],
    pub rows: usize,
    pub cols: usize,
    /// Row stride (≥ cols; = cols when contiguous).
    pub ld: usize,
    pub t: bool,
}

/// `a` as stored, `[rows, cols]`.
pub fn n<T>(data: &[T], rows: usize, cols: usize) -> Op<'_, T> {
    Op {
        data,
        rows,
        cols,
        ld: cols,
        t: false,
    }
}

/// The transpose of a stored `[rows, cols]` matrix (so the operand is `[cols, rows]`).
pub fn t<T>(data: &[T], rows: usize, cols: usize) -> Op<'_, T> {
    Op {
        data,
        rows,
        cols,
        ld: cols,
        t: true,
    }
}

/// Columns `c0..c0 + cols` of a stored `[rows, ld]` matrix.
pub fn cols<T>(data: &[T], rows: usize, ld: usize, c0: usize, cols: usize) -> Op<'_, T> {
    Op {
        data: &data[c0..],
        rows,
        cols,
        ld,
        t: false,
    }
}

impl<'a, T: Real> Op<'a, T> {
    fn view(self) -> MatRef<'a, T> {
        let m = if self.ld == self.cols {
            MatRef::from_row_major_slice(&self.data[..self.rows * self.cols], self.rows, self.cols)
        } else {
            let len = (self.rows - 1) * self.ld + self.cols;
            MatRef::from_row_major_slice_with_stride(
                &self.data[..len],
                self.rows,
                self.cols,
                self.ld,
            )
        };
        if self.t { m.transpose() } else { m }
    }
}

/// `dst = a·b` (or `dst += a·b` with `add`), `dst` row-major `[m, n]`.
pub fn gemm<T: Real>(dst: &mut [T], a: Op<'_, T>, b: Op<'_, T>, add: bool) {
    let a = a.view();
    let b = b.view();
    let (m, n) = (a.nrows(), b.ncols());
    debug_assert_eq!(a.ncols(), b.nrows());
    crate::prof::count_flops(2 * (m * n * a.ncols()) as u64);
    let d = MatMut::from_row_major_slice_mut(&mut dst[..m * n], m, n);
    let accum = if add { Accum::Add } else { Accum::Replace };
    faer::linalg::matmul::matmul(d, accum, a, b, T::lit(1.0), Par::Seq);
}

/// Copies `rows` rows of width `w` from `src` (row stride `w`) into columns `col..col + w` of
/// `dst` (row stride `dst_w`).
pub fn put_cols<T: Copy>(
    dst: &mut [T],
    dst_w: usize,
    col: usize,
    src: &[T],
    w: usize,
    rows: usize,
) {
    for r in 0..rows {
        dst[r * dst_w + col..r * dst_w + col + w].copy_from_slice(&src[r * w..(r + 1) * w]);
    }
}
