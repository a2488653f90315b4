//! Thin helpers over `faer::linalg::matmul::matmul` for row-major f32 slices.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Row-major `rows x cols` view of `s[..rows*cols]`.
pub(crate) fn rm(s: &[f32], rows: usize, cols: usize) -> MatRef<'_, f32> {
    MatRef::from_row_major_slice(&s[..rows * cols], rows, cols)
}

/// Mutable row-major `rows x cols` view of `s[..rows*cols]`.
pub(crate) fn rm_mut(s: &mut [f32], rows: usize, cols: usize) -> MatMut<'_, f32> {
    MatMut::from_row_major_slice_mut(&mut s[..rows * cols], rows, cols)
}

/// `dst = a * b` (`accumulate == false`) or `dst += a * b`.
pub(crate) fn gemm(
    dst: MatMut<'_, f32>,
    accumulate: bool,
    a: MatRef<'_, f32>,
    b: MatRef<'_, f32>,
    par: Par,
) {
    let accum = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    matmul(dst, accum, a, b, 1.0f32, par);
}

/// A `rows x cols` view of `s` starting at `offset` with arbitrary (non-negative) strides.
///
/// # Panics
/// When the view would reach past the end of `s`.
pub(crate) fn strided(
    s: &[f32],
    offset: usize,
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
) -> MatRef<'_, f32> {
    let last = offset + (rows.max(1) - 1) * row_stride + (cols.max(1) - 1) * col_stride;
    assert!(
        rows > 0 && cols > 0 && last < s.len(),
        "strided view out of bounds"
    );
    // SAFETY: every element `offset + i*row_stride + j*col_stride` for `i < rows, j < cols` is at most `last`,
    // which is in bounds of `s` (checked above); the view borrows `s` immutably for its lifetime.
    unsafe {
        MatRef::from_raw_parts(
            s.as_ptr().add(offset),
            rows,
            cols,
            row_stride as isize,
            col_stride as isize,
        )
    }
}
