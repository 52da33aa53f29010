//! Frozen weights copied into padded, 64-byte-aligned rows, for the planning engine's products.
//!
//! The GEMM kernel streams W row by row in 16-lane loads. A row of d floats is 4d bytes: at
//! d = 60 that is 240, so three rows in four start inside a 64-byte cache line and every load
//! from them straddles two lines, which costs two loads. The lone-row (batch-1) W_dd product is
//! bound by those loads (1x60x60: 113 -> 90 ns on aligned rows, 1x40x40: 72 -> 54 ns), and
//! the output layer's products (70x60x50, 70x50x60) run 8-10% faster. Here W_dd (both
//! orientations) and W_out (both) are copied into rows padded to whole lines
//! ([`PaddedMatrix`]) and the products read them with a row stride
//! ([`super::kernels::xw_ld`]). The stride changes no arithmetic: the results are the same bits
//! (tests/padded_weights.rs). For engines, whose weights are frozen: training updates its
//! weights every epoch and does not use this.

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

/// The padded copies of a network's weights (`w` and its transpose `wt`,
/// [`Arch::transpose_weights`]) that the passes use when a tape has them.
#[derive(Debug, Clone)]
pub struct PaddedWeights<F> {
    /// Per layer W_dd^T (d_{t-1} -> h): the forward step's d_{t-1} W_dd^T.
    pub w_dd_t: Vec<PaddedMatrix<F>>,
    /// Per layer W_dd (dF/du_{t+1} -> dF/dd_t): the backward step's du_{t+1} W_dd.
    pub w_dd: Vec<PaddedMatrix<F>>,
    /// W_out^T (d^1 -> logits) and W_out (dF/dlogits -> dF/dd^1).
    pub w_out_t: PaddedMatrix<F>,
    pub w_out: PaddedMatrix<F>,
}

impl<F: Real> PaddedWeights<F> {
    pub fn new(arch: &Arch, w: &[F], wt: &[F]) -> Self {
        let dd = |src: &[F]| {
            arch.layers
                .iter()
                .zip(&arch.slots)
                .map(|(la, s)| PaddedMatrix::new(la.d, la.d, &src[s.w_dd.clone()]))
                .collect()
        };
        let (units, d0) = (arch.units(), arch.layers[0].d);
        PaddedWeights {
            w_dd_t: dd(wt),
            w_dd: dd(w),
            w_out_t: PaddedMatrix::new(d0, units, &wt[arch.w_out.clone()]),
            w_out: PaddedMatrix::new(units, d0, &w[arch.w_out.clone()]),
        }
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
