//! Row-major matrix helpers on plain slices, backed by faer's GEMM (always `Par::Seq`: at
//! these sizes faer's own threading is slower; we split batches across threads instead).

use faer::{Accum, MatMut, MatRef, Par};
use std::collections::BTreeMap;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use crate::real::Real;

/// One f32 product as [`gemm`] saw it: `[m, k] · [k, n]`, operands transposed or not, `dst`
/// accumulated or not. `updatebench` records the shapes of one update and replays each alone,
/// so "% of the GEMM rate" is measured at the update's own shapes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Shape {
    pub m: usize,
    pub n: usize,
    pub k: usize,
    pub ta: bool,
    pub tb: bool,
    pub add: bool,
}

static RECORD: AtomicBool = AtomicBool::new(false);
static SHAPES: Mutex<BTreeMap<Shape, u64>> = Mutex::new(BTreeMap::new());

#[cfg(feature = "oracle")]
/// Starts (clearing what was recorded) or stops recording the f32 products' shapes.
pub fn record_shapes(on: bool) {
    if on && let Ok(mut s) = SHAPES.lock() {
        s.clear();
    }
    RECORD.store(on, Ordering::SeqCst);
}

#[cfg(feature = "oracle")]
/// The shapes recorded since [`record_shapes`]`(true)`, with how often each occurred.
pub fn recorded_shapes() -> BTreeMap<Shape, u64> {
    SHAPES.lock().map(|s| s.clone()).unwrap_or_default()
}

#[cfg(feature = "oracle")]
/// Seconds per product of `shape` on contiguous random-ish f32 data, alone on this thread
/// (best of three timings of `reps` products).
pub fn time_shape(shape: Shape, reps: usize) -> f64 {
    let Shape {
        m,
        n,
        k,
        ta,
        tb,
        add,
    } = shape;
    let a: Vec<f32> = (0..m * k).map(|i| ((i % 17) as f32 - 8.0) * 0.01).collect();
    let b: Vec<f32> = (0..k * n).map(|i| ((i % 13) as f32 - 6.0) * 0.01).collect();
    let mut d = vec![0f32; m * n];
    // The operand `[rows, cols]`, stored as itself or as its transpose.
    fn op(data: &[f32], rows: usize, cols: usize, tr: bool) -> Op<'_, f32> {
        if tr {
            t(data, cols, rows)
        } else {
            crate::linalg::n(data, rows, cols)
        }
    }
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t0 = std::time::Instant::now();
        for _ in 0..reps.max(1) {
            gemm(&mut d, op(&a, m, k, ta), op(&b, k, n, tb), add);
        }
        best = best.min(t0.elapsed().as_secs_f64() / reps.max(1) as f64);
    }
    std::hint::black_box(&d);
    best
}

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
    let (a_t, b_t) = (a.t, b.t);
    let a = a.view();
    let b = b.view();
    let (m, n) = (a.nrows(), b.ncols());
    debug_assert_eq!(a.ncols(), b.nrows());
    crate::prof::count_flops(2 * (m * n * a.ncols()) as u64);
    if RECORD.load(Ordering::Relaxed)
        && std::mem::size_of::<T>() == 4
        && let Ok(mut s) = SHAPES.lock()
    {
        let shape = Shape {
            m,
            n,
            k: a.ncols(),
            ta: a_t,
            tb: b_t,
            add,
        };
        *s.entry(shape).or_insert(0) += 1;
    }
    let d = MatMut::from_row_major_slice_mut(&mut dst[..m * n], m, n);
    let accum = if add { Accum::Add } else { Accum::Replace };
    faer::linalg::matmul::matmul(d, accum, a, b, T::lit(1.0), Par::Seq);
}

#[cfg(feature = "oracle")]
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
