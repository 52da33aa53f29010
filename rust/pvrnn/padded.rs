//! Frozen weights copied into padded, 64-byte-aligned rows, for the planning engine's products.
//!
//! The GEMM kernel streams W row by row in 16-lane loads. A row of d floats is 4d bytes: at
//! d = 60 that is 240, so three rows in four start inside a 64-byte cache line and every load
//! from them straddles two lines, which costs two loads. The lone-row (batch-1) W_dd product is
//! bound by those loads (1x60x60: 113 -> 90 ns on aligned rows, 1x40x40: 72 -> 54 ns), and
//! the output layer's products (70x60x50, 70x50x60) run 8-10% faster, the others 0-10%. Here
//! every weight matrix, in the orientation each product of the forward and backward passes
//! reads it, is copied into rows padded to whole lines ([`PaddedMatrix`]) and the products
//! read them with a row stride ([`super::kernels::xw_ld`]). The stride changes no arithmetic:
//! the results are the same bits (`regress::engine`'s test `padded_weights_change_no_bits`).
//! Engines, whose weights are frozen, copy once; training refreshes the copies after each
//! epoch's weight transpose ([`PaddedWeights::refresh`], about 100 KB, no allocation).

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
    /// Floats per row: `cols` rounded up to a multiple of [`LANES`].
    pub stride: usize,
    cols: usize,
}

impl<F: Real> PaddedMatrix<F> {
    /// Copies the row-major `rows` x `cols` matrix `m`.
    pub fn new(rows: usize, cols: usize, m: &[F]) -> Self {
        assert_eq!(m.len(), rows * cols, "matrix size");
        let stride = cols.div_ceil(LANES) * LANES;
        let mut p = PaddedMatrix {
            lines: vec![Line([F::zero(); LANES]); rows * stride / LANES],
            stride,
            cols,
        };
        if cols > 0 {
            let flat = p.flat_mut();
            for (dst, src) in flat.chunks_exact_mut(stride).zip(m.chunks_exact(cols)) {
                dst[..cols].copy_from_slice(src);
            }
        }
        p
    }

    /// Overwrites the copy with the row-major matrix `m` of the same shape (the padding stays
    /// zero); no allocation.
    pub fn refill(&mut self, m: &[F]) {
        let (stride, cols) = (self.stride, self.cols);
        let rows = self.lines.len() * LANES / stride.max(1);
        assert_eq!(m.len(), rows * cols, "matrix size");
        if cols > 0 {
            let flat = self.flat_mut();
            for (dst, src) in flat.chunks_exact_mut(stride).zip(m.chunks_exact(cols)) {
                dst[..cols].copy_from_slice(src);
            }
        }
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

/// One layer's weight matrices, padded, in the orientation each product reads them.
#[derive(Debug, Clone)]
pub struct PaddedLayer<F> {
    /// Forward (from the transposed weights): W_dd^T (d x d), W_zd^T (z x d), W_top^T
    /// (d_above x d; empty in the top layer), and the prior's merged [W_mu^T | W_sigma^T]
    /// (d x 2z, [`Arch::prior_slots_t`]).
    pub w_dd_t: PaddedMatrix<F>,
    pub w_zd_t: PaddedMatrix<F>,
    pub w_top_t: PaddedMatrix<F>,
    pub prior_t: PaddedMatrix<F>,
    /// Backward (from the weights): W_dd (d x d), W_zd (d x z), W_top (d x d_above), W_mu and
    /// W_sigma (z x d each).
    pub w_dd: PaddedMatrix<F>,
    pub w_zd: PaddedMatrix<F>,
    pub w_top: PaddedMatrix<F>,
    pub w_mu: PaddedMatrix<F>,
    pub w_sigma: PaddedMatrix<F>,
}

/// The padded copies of a network's weights (`w` and its transpose `wt`,
/// [`Arch::transpose_weights`]) that the passes use when a tape has them.
#[derive(Debug, Clone)]
pub struct PaddedWeights<F> {
    pub layers: Vec<PaddedLayer<F>>,
    /// W_out^T (d^1 -> logits) and W_out (dF/dlogits -> dF/dd^1).
    pub w_out_t: PaddedMatrix<F>,
    pub w_out: PaddedMatrix<F>,
}

impl<F: Real> PaddedWeights<F> {
    pub fn new(arch: &Arch, w: &[F], wt: &[F]) -> Self {
        let layers = (0..arch.n_layers())
            .map(|l| {
                let (la, s) = (&arch.layers[l], &arch.slots[l]);
                let (d, z, da) = (la.d, la.z, la.d_above);
                let (wp, _) = arch.prior_slots_t(l);
                PaddedLayer {
                    w_dd_t: PaddedMatrix::new(d, d, &wt[s.w_dd.clone()]),
                    w_zd_t: PaddedMatrix::new(z, d, &wt[s.w_zd.clone()]),
                    w_top_t: PaddedMatrix::new(da, d, &wt[s.w_top.clone()]),
                    prior_t: PaddedMatrix::new(d, 2 * z, &wt[wp]),
                    w_dd: PaddedMatrix::new(d, d, &w[s.w_dd.clone()]),
                    w_zd: PaddedMatrix::new(d, z, &w[s.w_zd.clone()]),
                    w_top: PaddedMatrix::new(d, da, &w[s.w_top.clone()]),
                    w_mu: PaddedMatrix::new(z, d, &w[s.w_mu.clone()]),
                    w_sigma: PaddedMatrix::new(z, d, &w[s.w_sigma.clone()]),
                }
            })
            .collect();
        let (units, d0) = (arch.units(), arch.layers[0].d);
        PaddedWeights {
            layers,
            w_out_t: PaddedMatrix::new(d0, units, &wt[arch.w_out.clone()]),
            w_out: PaddedMatrix::new(units, d0, &w[arch.w_out.clone()]),
        }
    }

    /// Overwrites every copy from new weights of the same network (training: once per
    /// epoch, after the weights' transpose); no allocation.
    pub fn refresh(&mut self, arch: &Arch, w: &[F], wt: &[F]) {
        for (l, pl) in self.layers.iter_mut().enumerate() {
            let s = &arch.slots[l];
            let (wp, _) = arch.prior_slots_t(l);
            pl.w_dd_t.refill(&wt[s.w_dd.clone()]);
            pl.w_zd_t.refill(&wt[s.w_zd.clone()]);
            pl.w_top_t.refill(&wt[s.w_top.clone()]);
            pl.prior_t.refill(&wt[wp]);
            pl.w_dd.refill(&w[s.w_dd.clone()]);
            pl.w_zd.refill(&w[s.w_zd.clone()]);
            pl.w_top.refill(&w[s.w_top.clone()]);
            pl.w_mu.refill(&w[s.w_mu.clone()]);
            pl.w_sigma.refill(&w[s.w_sigma.clone()]);
        }
        self.w_out_t.refill(&wt[arch.w_out.clone()]);
        self.w_out.refill(&w[arch.w_out.clone()]);
    }
}

/// `(matrix, row stride)` of a padded copy when there is one, else of the plain `rows x cols`
/// slice `plain`.
#[inline]
pub fn or_plain<'a, F: Real>(
    padded: Option<&'a PaddedMatrix<F>>,
    plain: &'a [F],
    cols: usize,
) -> (&'a [F], usize) {
    match padded {
        Some(p) => (p.flat(), p.stride),
        None => (plain, cols),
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
        let m2: Vec<f32> = m.iter().map(|v| -v).collect();
        let mut r = p.clone();
        r.refill(&m2);
        assert_eq!(r.flat().as_ptr() as usize % 64, 0);
        for row in 0..60 {
            assert_eq!(
                &r.flat()[row * 64..row * 64 + 60],
                &m2[row * 60..(row + 1) * 60]
            );
            assert!(r.flat()[row * 64 + 60..(row + 1) * 64]
                .iter()
                .all(|&v| v == 0.0));
        }
        let q = PaddedMatrix::new(3, 16, &vec![1.0f64; 48]);
        assert_eq!(q.stride, 16);
        assert_eq!(q.flat().as_ptr() as usize % 64, 0);
    }
}
