//! A bounds-checked, safe face on the `gemm` crate's strided matrix product (the kernel candle
//! itself uses on the CPU). This is the crate's only `unsafe` code: every view is checked to lie
//! inside its slice before the raw pointers are handed over.

#![allow(unsafe_code)]

use crate::{CoreError, Result};
use gemm::Parallelism;

/// A read-only matrix view: element (r, c) is `data[off + r * rs + c * cs]`.
#[derive(Debug, Clone, Copy)]
pub struct MatRef<'a> {
    data: &'a [f32],
    off: usize,
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

/// A writable matrix view, laid out like [`MatRef`].
#[derive(Debug)]
pub struct MatMut<'a> {
    data: &'a mut [f32],
    off: usize,
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

fn fits(len: usize, off: usize, rows: usize, cols: usize, rs: usize, cs: usize) -> bool {
    rows == 0 || cols == 0 || off + (rows - 1) * rs + (cols - 1) * cs < len
}

impl<'a> MatRef<'a> {
    /// Row-major `rows x cols` over the start of `data`.
    pub fn new(data: &'a [f32], rows: usize, cols: usize) -> Self {
        MatRef { data, off: 0, rows, cols, rs: cols, cs: 1 }
    }

    /// `rows x cols` starting at `off`, rows `rs` apart, columns contiguous.
    pub fn strided(data: &'a [f32], off: usize, rows: usize, cols: usize, rs: usize) -> Self {
        MatRef { data, off, rows, cols, rs, cs: 1 }
    }

    /// The transpose (no copy).
    pub fn t(self) -> Self {
        MatRef { rows: self.cols, cols: self.rows, rs: self.cs, cs: self.rs, ..self }
    }
}

impl<'a> MatMut<'a> {
    /// Row-major `rows x cols` over the start of `data`.
    pub fn new(data: &'a mut [f32], rows: usize, cols: usize) -> Self {
        MatMut { data, off: 0, rows, cols, rs: cols, cs: 1 }
    }

    /// `rows x cols` starting at `off`, rows `rs` apart, columns contiguous.
    pub fn strided(data: &'a mut [f32], off: usize, rows: usize, cols: usize, rs: usize) -> Self {
        MatMut { data, off, rows, cols, rs, cs: 1 }
    }
}

/// `dst = lhs * rhs`, or `dst += lhs * rhs` with `accumulate`; single-threaded (callers
/// parallelise over the batch).
pub fn matmul(dst: MatMut<'_>, lhs: MatRef<'_>, rhs: MatRef<'_>, accumulate: bool) -> Result<()> {
    let (m, n, k) = (dst.rows, dst.cols, lhs.cols);
    if lhs.rows != m || rhs.rows != k || rhs.cols != n {
        return Err(CoreError::Kernel(format!(
            "matmul shapes: dst {}x{}, lhs {}x{}, rhs {}x{}",
            dst.rows, dst.cols, lhs.rows, lhs.cols, rhs.rows, rhs.cols
        )));
    }
    let inside = fits(dst.data.len(), dst.off, m, n, dst.rs, dst.cs)
        && fits(lhs.data.len(), lhs.off, m, k, lhs.rs, lhs.cs)
        && fits(rhs.data.len(), rhs.off, k, n, rhs.rs, rhs.cs);
    if !inside {
        return Err(CoreError::Kernel("matmul view outside its buffer".into()));
    }
    if m == 0 || n == 0 {
        return Ok(());
    }
    if k == 0 {
        if !accumulate {
            for r in 0..m {
                for c in 0..n {
                    dst.data[dst.off + r * dst.rs + c * dst.cs] = 0.0;
                }
            }
        }
        return Ok(());
    }
    // SAFETY: the three views were checked above to address only elements inside their
    // slices (all strides are non-negative); `dst` is borrowed mutably, so it cannot alias
    // `lhs` or `rhs`; f32 is a type `gemm` supports.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr().add(dst.off),
            dst.cs as isize,
            dst.rs as isize,
            accumulate,
            lhs.data.as_ptr().add(lhs.off),
            lhs.cs as isize,
            lhs.rs as isize,
            rhs.data.as_ptr().add(rhs.off),
            rhs.cs as isize,
            rhs.rs as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut out = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        out
    }

    #[test]
    fn products_transposes_and_strides() {
        let a: Vec<f32> = (0..6).map(|v| v as f32).collect(); // 2x3
        let b: Vec<f32> = (0..12).map(|v| v as f32 * 0.5).collect(); // 3x4
        let mut d = vec![0.0; 8];
        matmul(MatMut::new(&mut d, 2, 4), MatRef::new(&a, 2, 3), MatRef::new(&b, 3, 4), false).unwrap();
        assert_eq!(d, naive(&a, &b, 2, 3, 4));
        // Accumulate, with the transpose of a 3x2 as lhs.
        let at: Vec<f32> = vec![0.0, 3.0, 1.0, 4.0, 2.0, 5.0];
        matmul(MatMut::new(&mut d, 2, 4), MatRef::new(&at, 3, 2).t(), MatRef::new(&b, 3, 4), true).unwrap();
        let twice: Vec<f32> = naive(&a, &b, 2, 3, 4).iter().map(|v| 2.0 * v).collect();
        assert_eq!(d, twice);
        // Row 1 of a 2-row strided destination inside a bigger buffer.
        let mut big = vec![-1.0; 16];
        matmul(MatMut::strided(&mut big, 4, 1, 4, 8), MatRef::strided(&a, 3, 1, 3, 3), MatRef::new(&b, 3, 4), false)
            .unwrap();
        assert_eq!(&big[4..8], &naive(&a, &b, 2, 3, 4)[4..8]);
        assert!(big[..4].iter().chain(&big[8..]).all(|v| *v == -1.0));
    }

    #[test]
    fn views_outside_the_buffer_are_errors() {
        let a = vec![0.0f32; 5];
        let b = vec![0.0f32; 12];
        let mut d = vec![0.0f32; 8];
        assert!(matmul(MatMut::new(&mut d, 2, 4), MatRef::new(&a, 2, 3), MatRef::new(&b, 3, 4), false).is_err());
        let a = vec![0.0f32; 6];
        assert!(matmul(MatMut::new(&mut d, 2, 4), MatRef::new(&a, 2, 3), MatRef::new(&b, 4, 3), false).is_err());
    }
}
