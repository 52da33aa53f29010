//! The recurrent weights of eq. 3 laid out for batch-1 passes (one planning sample).
//!
//! At batch 1 each step's W_dd product is a lone row times a d x d matrix, run with the whole
//! output row in registers (`gemm`'s lone-row kernel), and it is bound by its weight loads. A row
//! of W_dd holds d floats: at d = 60 that is 240 bytes, so three rows in four start inside a
//! 64-byte cache line and every 16-lane load from them straddles two lines, which costs two
//! loads. Here both W_dd^T (forward) and W_dd (backward) are copied into rows padded with zeros
//! to a whole number of 16-lane lines and aligned to 64 bytes. The kernel computes every real
//! column by the same FMA chain over k as on the unpadded matrix, so the results are the same
//! bits (test below and `tests/lone_row.rs`); the padded columns only fill the scratch row.

use super::params::Arch;
use super::real::Real;

/// Floats per cache line of f32 (and per AVX-512 register).
pub const LANES: usize = 16;

/// One 64-byte-aligned line of `LANES` floats (128 bytes for f64).
#[repr(C, align(64))]
#[derive(Debug, Clone, Copy)]
struct Line<F>([F; LANES]);

/// A row-major matrix whose rows start on line boundaries (columns zero-padded to `stride`).
#[derive(Debug, Clone)]
pub struct PaddedMatrix<F> {
    lines: Vec<Line<F>>,
    pub rows: usize,
    pub cols: usize,
    /// Floats per row: `cols` rounded up to a multiple of [`LANES`].
    pub stride: usize,
}

impl<F: Real> PaddedMatrix<F> {
    /// Copies the row-major `rows` x `cols` matrix `m`.
    pub fn new(rows: usize, cols: usize, m: &[F]) -> Self {
        assert_eq!(m.len(), rows * cols, "matrix size");
        let stride = cols.div_ceil(LANES) * LANES;
        let mut p = PaddedMatrix {
            lines: vec![Line([F::zero(); LANES]); rows * stride / LANES],
            rows,
            cols,
            stride,
        };
        let flat = p.flat_mut();
        for (dst, src) in flat.chunks_exact_mut(stride).zip(m.chunks_exact(cols)) {
            dst[..cols].copy_from_slice(src);
        }
        p
    }

    /// All rows x stride floats, row-major.
    pub fn flat(&self) -> &[F] {
        // SAFETY: `Line<F>` is `repr(C)` around `[F; LANES]`, and its size (64 or 128 bytes) is a
        // multiple of its alignment, so the lines are contiguous floats with no gaps.
        unsafe {
            std::slice::from_raw_parts(self.lines.as_ptr().cast::<F>(), self.lines.len() * LANES)
        }
    }

    fn flat_mut(&mut self) -> &mut [F] {
        // SAFETY: as in `flat`; the borrow of `self` is exclusive.
        unsafe {
            std::slice::from_raw_parts_mut(
                self.lines.as_mut_ptr().cast::<F>(),
                self.lines.len() * LANES,
            )
        }
    }
}

/// One layer's W_dd in both orientations, padded (see the module docs).
#[derive(Debug, Clone)]
pub struct LoneRow<F> {
    /// W_dd^T (d_{t-1} -> h): the forward step's y = d_{t-1} W_dd^T.
    pub forward: PaddedMatrix<F>,
    /// W_dd (dF/du_{t+1} -> dF/dd_t): the backward step's y = du_{t+1} W_dd.
    pub backward: PaddedMatrix<F>,
}

impl<F: Real> LoneRow<F> {
    /// Every layer's padded W_dd from the weights `w` and their transpose `wt`
    /// ([`Arch::transpose_weights`]). Layers of at most 8 units get none: their product runs
    /// in one 8-lane register, which padding would turn into a 16-lane one (another kernel).
    pub fn for_layers(arch: &Arch, w: &[F], wt: &[F]) -> Vec<Option<LoneRow<F>>> {
        arch.layers
            .iter()
            .zip(&arch.slots)
            .map(|(la, s)| {
                (la.d > 8).then(|| LoneRow {
                    forward: PaddedMatrix::new(la.d, la.d, &wt[s.w_dd.clone()]),
                    backward: PaddedMatrix::new(la.d, la.d, &w[s.w_dd.clone()]),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_aligned_padded_copies() {
        let m: Vec<f32> = (0..60 * 60).map(|i| i as f32).collect();
        let p = PaddedMatrix::new(60, 60, &m);
        assert_eq!(p.stride, 64);
        let f = p.flat();
        assert_eq!(f.len(), 60 * 64);
        assert_eq!(f.as_ptr() as usize % 64, 0);
        for r in 0..60 {
            assert_eq!(&f[r * 64..r * 64 + 60], &m[r * 60..(r + 1) * 60]);
            assert!(f[r * 64 + 60..(r + 1) * 64].iter().all(|&v| v == 0.0));
        }
        let c = p.clone();
        assert_eq!(c.flat(), p.flat());
        assert_eq!(c.flat().as_ptr() as usize % 64, 0);
        let q = PaddedMatrix::new(3, 16, &vec![1.0f64; 48]);
        assert_eq!(q.stride, 16);
        assert_eq!(q.flat().as_ptr() as usize % 64, 0);
    }
}
