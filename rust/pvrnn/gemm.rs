//! The one matrix-multiply kernel of the engine: Y (m x n) = X (m x k) W (k x n) + beta Y, with W
//! row-major (its rows `ldw >= n` apart: a padded copy, `padded.rs`) and X addressed through
//! strides (so X may be a transposed view). The shapes here are
//! skinny (k or n as small as 2) or short (m = 1 for a single planning sample), where general
//! GEMM packing costs more than the arithmetic; instead a tile of Y (6 x 16 or 4 x 16 on AVX2)
//! stays in registers across the whole k loop, streaming W's rows from L1/L2
//! (spec/performance.md "How").
//!
//! Rounding: every element of Y is one FMA chain over k in order, from zero, then added to
//! beta Y (the order of the authors' library, which tests/reference.rs checks bit for bit), in
//! every build and tile shape; the one exception is a product with a single row (a batch-1
//! planning step), whose k the AVX2 and AVX-512 kernels split over two chains (it is
//! latency-bound; the portable build does not, so batch-1 planning rounds differently there).
//! k beyond 256 goes in chunks, each added to Y.

use super::real::Real;

/// X with strides: element (r, j) at `data[r * rs + j * cs]`.
#[derive(Clone, Copy)]
pub struct Strided<'a, F> {
    pub data: &'a [F],
    pub rs: usize,
    pub cs: usize,
}

/// Panics unless X, W and Y hold an (m x k), (k x n, rows `ldw` apart) and (m x n) matrix (a
/// bug, not user input).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn check<F>(m: usize, k: usize, n: usize, x: &Strided<F>, w: &[F], ldw: usize, y: &[F]) {
    if m > 0 && k > 0 {
        let last = (m - 1) * x.rs + (k - 1) * x.cs;
        assert!(last < x.data.len(), "X too short");
    }
    assert!(ldw >= n, "W's row stride below its width");
    let w_len = if k == 0 { 0 } else { (k - 1) * ldw + n };
    assert!(w.len() >= w_len && y.len() >= m * n, "W or Y too short");
}

/// Rows of W per chunk of a long reduction (weight gradients sum over all rows): the chunk stays
/// in L1/L2 while every tile of Y passes over it.
pub const KC: usize = 256;

/// The (k0, kc) chunks of a k-long reduction, in order; one empty chunk when k = 0 (so that
/// beta still scales Y). Each kernel applies beta in the first chunk and accumulates after it.
#[inline(always)]
fn k_chunks(k: usize) -> impl Iterator<Item = (usize, usize)> {
    (0..k.max(1))
        .step_by(KC)
        .map(move |k0| (k0, KC.min(k - k0)))
}

/// Y = X W + beta Y, W's rows `ldw` apart (generic body; see [`gemm_f32`] for the dispatching
/// entry point).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn gemm_body<F: Real>(
    m: usize,
    k: usize,
    n: usize,
    x: Strided<F>,
    w: &[F],
    ldw: usize,
    beta: F,
    y: &mut [F],
) {
    check(m, k, n, &x, w, ldw, y);
    for (k0, kc) in k_chunks(k) {
        let beta = if k0 == 0 { beta } else { F::one() };
        let xk = Strided {
            data: &x.data[(k0 * x.cs).min(x.data.len())..],
            ..x
        };
        let wk = &w[(k0 * ldw).min(w.len())..];
        let mut r0 = 0;
        while r0 + 4 <= m {
            row_block::<F, 4>(r0, kc, n, xk, wk, ldw, beta, y);
            r0 += 4;
        }
        while r0 < m {
            row_block::<F, 1>(r0, kc, n, xk, wk, ldw, beta, y);
            r0 += 1;
        }
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn row_block<F: Real, const RB: usize>(
    r0: usize,
    k: usize,
    n: usize,
    x: Strided<F>,
    w: &[F],
    ldw: usize,
    beta: F,
    y: &mut [F],
) {
    let mut c0 = 0;
    while c0 + 16 <= n {
        tile::<F, RB, 16>(r0, c0, k, n, x, w, ldw, beta, y);
        c0 += 16;
    }
    while c0 + 4 <= n {
        tile::<F, RB, 4>(r0, c0, k, n, x, w, ldw, beta, y);
        c0 += 4;
    }
    while c0 < n {
        tile::<F, RB, 1>(r0, c0, k, n, x, w, ldw, beta, y);
        c0 += 1;
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tile<F: Real, const RB: usize, const CB: usize>(
    r0: usize,
    c0: usize,
    k: usize,
    n: usize,
    x: Strided<F>,
    w: &[F],
    ldw: usize,
    beta: F,
    y: &mut [F],
) {
    let mut acc = [[F::zero(); CB]; RB];
    for j in 0..k {
        let wr: &[F; CB] = w[j * ldw + c0..j * ldw + c0 + CB].try_into().unwrap();
        for (r, a) in acc.iter_mut().enumerate() {
            // SAFETY: (r0 + r, j) is inside X, checked once in gemm_body.
            let xv = unsafe { *x.data.get_unchecked((r0 + r) * x.rs + j * x.cs) };
            for c in 0..CB {
                a[c] = F::madd(xv, wr[c], a[c]);
            }
        }
    }
    for (r, a) in acc.iter().enumerate() {
        let yr = &mut y[(r0 + r) * n + c0..(r0 + r) * n + c0 + CB];
        if beta == F::zero() {
            yr.copy_from_slice(a);
        } else {
            for (yv, &av) in yr.iter_mut().zip(a) {
                *yv = beta * *yv + av;
            }
        }
    }
}

/// One k chunk of a product for the SIMD kernels: X's and W's pointers already offset to the
/// chunk, W's rows `ldw` apart, beta for this chunk.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Chunk {
    m: usize,
    k: usize,
    n: usize,
    ldw: usize,
    xp: *const f32,
    rs: usize,
    cs: usize,
    wp: *const f32,
    beta: f32,
    /// W's slice reaches a whole register past its last row's n-th column (a padded copy), so
    /// the last register of a row loads unmasked (its extra lanes are never stored).
    padded: bool,
}

#[cfg(target_arch = "x86_64")]
impl Chunk {
    /// Rows `k0 .. k0 + kc` (`kk`) of the reduction Y = X W + beta Y: beta in the first chunk,
    /// 1 after it (the earlier chunks are in Y).
    #[allow(clippy::too_many_arguments)]
    fn new(
        m: usize,
        n: usize,
        x: &Strided<f32>,
        w: &[f32],
        ldw: usize,
        beta: f32,
        kk: (usize, usize),
        padded: bool,
    ) -> Chunk {
        let (k0, kc) = kk;
        Chunk {
            m,
            k: kc,
            n,
            ldw,
            xp: x.data[(k0 * x.cs).min(x.data.len())..].as_ptr(),
            rs: x.rs,
            cs: x.cs,
            wp: w[(k0 * ldw).min(w.len())..].as_ptr(),
            beta: if k0 == 0 { beta } else { 1.0 },
            padded,
        }
    }
}

/// The f32 kernel in AVX2+FMA intrinsics: tiles of 6 rows x 16 columns (12 ymm accumulators:
/// two FMA pipes of latency 4 need 8 chains in flight), the last columns partial, or 12 x 8
/// when Y is at most 8 wide; 4 or 5 rows left take the same tiles 4 rows high; fewer, single
/// rows. Measured on a Zen 3 core against 4-row tiles alone, alternating in one
/// process: 1.14-1.29x on the planner's 70-row and training's 1890-row products, 1.08-1.12x on
/// the 6-wide ones. On padded W (the engines' copies) the last register of a row loads
/// unmasked: the 6 x 16 tile's mask no longer spills an accumulator, and the lone row loses its
/// masked loads (planning 1.04x at 1, 4 and 16 samples, alternating in one process). Single
/// rows enter through [`avx2::lone_row`], a small function of their own: batch-1 planning
/// 1.03x (same measurement).
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2 {
    use super::{Chunk, Strided};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn gemm(
        m: usize,
        k: usize,
        n: usize,
        x: Strided<f32>,
        w: &[f32],
        ldw: usize,
        beta: f32,
        y: &mut [f32],
    ) {
        super::check(m, k, n, &x, w, ldw, y);
        let padded = reaches_padding(k, n, ldw, w);
        for kk in super::k_chunks(k) {
            let chunk = Chunk::new(m, n, &x, w, ldw, beta, kk, padded);
            let mut r0 = 0;
            while r0 < m {
                if m - r0 < 4 {
                    // Single rows (a batch-1 recursion step, or a tail of rows): the whole row
                    // of Y in registers; k split over two FMA chains only for a lone row.
                    row_wide(r0, &chunk, m == 1, y);
                    r0 += 1;
                    continue;
                }
                if n <= 8 && m - r0 >= 12 {
                    // One register wide: 12 rows keep 12 chains in flight.
                    masked_tile::<12, 1>(&chunk, r0, 0, n, y);
                    r0 += 12;
                    continue;
                }
                if m - r0 >= 6 {
                    row_block::<6>(&chunk, r0, y);
                    r0 += 6;
                } else {
                    row_block::<4>(&chunk, r0, y);
                    r0 += 4;
                }
            }
        }
    }

    /// Y = x W + beta Y for a single row x (a batch-1 step's matrix-vector product): [`gemm`]'s
    /// lone-row path as a function of its own, whose entry costs less than the general
    /// kernel's (a batch-1 planning iteration makes about 420 of these calls).
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn lone_row(
        k: usize,
        n: usize,
        x: Strided<f32>,
        w: &[f32],
        ldw: usize,
        beta: f32,
        y: &mut [f32],
    ) {
        super::check(1, k, n, &x, w, ldw, y);
        let padded = reaches_padding(k, n, ldw, w);
        for kk in super::k_chunks(k) {
            let chunk = Chunk::new(1, n, &x, w, ldw, beta, kk, padded);
            row_wide(0, &chunk, true, y);
        }
    }

    /// RB rows of Y across all columns: tiles of RB x 16 (at RB = 6, 12 ymm accumulators, so
    /// the two FMA pipes never wait on a chain's latency), the last 1-15 columns as RB x 16 or
    /// RB x 8 with a masked last register. Every element is still one FMA chain over k in order.
    #[inline(always)]
    unsafe fn row_block<const RB: usize>(t: &Chunk, r0: usize, y: &mut [f32]) {
        let mut c0 = 0;
        while c0 + 16 <= t.n {
            tile_m::<RB, 2, false, false>(t, r0, c0, 16, y);
            c0 += 16;
        }
        match t.n - c0 {
            0 => {}
            left if left > 8 => masked_tile::<RB, 2>(t, r0, c0, left, y),
            8 => tile_m::<RB, 1, false, false>(t, r0, c0, 8, y),
            left => masked_tile::<RB, 1>(t, r0, c0, left, y),
        }
    }

    /// [`tile_m`] with its last register partial: stored lane by lane ([`store_lanes`]), and
    /// loaded masked unless W is padded.
    #[inline(always)]
    unsafe fn masked_tile<const RB: usize, const NV: usize>(
        t: &Chunk,
        r0: usize,
        c0: usize,
        cols: usize,
        y: &mut [f32],
    ) {
        if t.padded {
            tile_m::<RB, NV, true, false>(t, r0, c0, cols, y)
        } else {
            tile_m::<RB, NV, true, true>(t, r0, c0, cols, y)
        }
    }

    /// RB rows x `cols` columns (8 (NV - 1) < cols <= 8 NV; the last register partial when
    /// MASKED, stored by [`store_lanes`], and loaded masked when also MASK_LOADS: a register of mask would push RB = 6,
    /// NV = 2 past the 16 ymm registers, spilling an accumulator) of Y in registers across the
    /// k loop.
    #[inline(always)]
    unsafe fn tile_m<
        const RB: usize,
        const NV: usize,
        const MASKED: bool,
        const MASK_LOADS: bool,
    >(
        t: &Chunk,
        r0: usize,
        c0: usize,
        cols: usize,
        y: &mut [f32],
    ) {
        let lanes = (cols - 8 * (NV - 1)) as i32;
        let mask = _mm256_cmpgt_epi32(
            _mm256_set1_epi32(lanes),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        let mut acc = [[_mm256_setzero_ps(); NV]; RB];
        let mut wrow = t.wp.add(c0);
        let mut xo = t.xp.add(r0 * t.rs);
        for _ in 0..t.k {
            let mut wv = [_mm256_setzero_ps(); NV];
            for (v, wvv) in wv.iter_mut().enumerate() {
                *wvv = if MASK_LOADS && v + 1 == NV {
                    _mm256_maskload_ps(wrow.add(8 * v), mask)
                } else {
                    _mm256_loadu_ps(wrow.add(8 * v))
                };
            }
            for (r, accr) in acc.iter_mut().enumerate() {
                let xv = _mm256_set1_ps(*xo.add(r * t.rs));
                for (av, &wvv) in accr.iter_mut().zip(&wv) {
                    *av = _mm256_fmadd_ps(xv, wvv, *av);
                }
            }
            wrow = wrow.add(t.ldw);
            xo = xo.add(t.cs);
        }
        let cols = Cols {
            c0,
            lanes: lanes as usize,
            mask,
        };
        for (r, accr) in acc.iter().enumerate() {
            let mut fin = StoreY {
                y: y.as_mut_ptr().add((r0 + r) * t.n),
                beta: t.beta,
            };
            fin.finish::<NV>(cols, accr);
        }
    }

    /// One row of Y, in chunks of up to 64 columns held in up to 8 ymm accumulators (the last
    /// one partial). A batch-1 matrix-vector product (`split`: m == 1) is latency-bound on the FMA
    /// chains, so it splits k over two accumulator sets (even and odd k, summed at the end), in
    /// chunks of up to 40 columns: the same rounding as the AVX-512 kernel's lone row, so
    /// batch-1 planning gives the same bits with either kernel (the chunking changes no bits).
    #[inline(always)]
    unsafe fn row_wide(r0: usize, t: &Chunk, split: bool, y: &mut [f32]) {
        let mut fin = StoreY {
            y: y.as_mut_ptr().add(r0 * t.n),
            beta: t.beta,
        };
        let row = Chunk {
            xp: t.xp.add(r0 * t.rs),
            ..*t
        };
        row_wide_with(&row, split, &mut fin)
    }

    /// [`row_wide`] with each chunk's sums handed to `fin` (row `t.xp` of X).
    #[inline(always)]
    unsafe fn row_wide_with<Fin: Finish>(t: &Chunk, split: bool, fin: &mut Fin) {
        // A lone row takes at most 40 columns at a time: their 2 x 5 accumulators fit the 16
        // ymm registers beside the two x broadcasts. A row of 40 (the middle layer) runs as one
        // chunk, since a chunk of 8 columns alone would wait on its 2 chains' latency; wider rows
        // run as chunks of 32 (60 = 32 + 28, two chunks of 8 accumulators).
        let chunk = match (split, t.n) {
            (true, n) if n <= 40 => 40,
            (true, _) => 32,
            _ => 64,
        };
        let mut c0 = 0;
        while c0 < t.n {
            let cols = (t.n - c0).min(chunk);
            let a = (c0, cols);
            match (cols.div_ceil(8), split) {
                (1, true) => wide_loads::<1, 2, Fin>(t, a, fin),
                (2, true) => wide_loads::<2, 2, Fin>(t, a, fin),
                (3, true) => wide_loads::<3, 2, Fin>(t, a, fin),
                (4, true) => wide_loads::<4, 2, Fin>(t, a, fin),
                (5, true) => wide_loads::<5, 2, Fin>(t, a, fin),
                (1, false) => wide_loads::<1, 1, Fin>(t, a, fin),
                (2, false) => wide_loads::<2, 1, Fin>(t, a, fin),
                (3, false) => wide_loads::<3, 1, Fin>(t, a, fin),
                (4, false) => wide_loads::<4, 1, Fin>(t, a, fin),
                (5, _) => wide_loads::<5, 1, Fin>(t, a, fin),
                (6, _) => wide_loads::<6, 1, Fin>(t, a, fin),
                (7, _) => wide_loads::<7, 1, Fin>(t, a, fin),
                _ => wide_loads::<8, 1, Fin>(t, a, fin),
            }
            c0 += cols;
        }
    }

    /// The columns of a single row's chunk: NV registers from column c0, the last one with
    /// `lanes` wanted lanes (`mask`).
    #[derive(Clone, Copy)]
    pub(crate) struct Cols {
        pub c0: usize,
        pub lanes: usize,
        pub mask: __m256i,
    }

    impl Cols {
        /// Whether register v of nv is whole.
        #[inline(always)]
        fn whole(&self, v: usize, nv: usize) -> bool {
            v + 1 < nv || self.lanes == 8
        }

        /// Register v of nv from a row at `p` (its column 0): the wanted lanes only for the
        /// last one, so no read passes the row's end.
        #[inline(always)]
        pub unsafe fn load(&self, p: *const f32, v: usize, nv: usize) -> __m256 {
            let q = p.add(self.c0 + 8 * v);
            if self.whole(v, nv) {
                _mm256_loadu_ps(q)
            } else {
                _mm256_maskload_ps(q, self.mask)
            }
        }

        /// Stores register v of nv into a row at `p` (its wanted lanes).
        #[inline(always)]
        pub unsafe fn store(&self, p: *mut f32, v: usize, nv: usize, x: __m256) {
            let q = p.add(self.c0 + 8 * v);
            if self.whole(v, nv) {
                _mm256_storeu_ps(q, x)
            } else {
                store_lanes(q, self.lanes, x)
            }
        }
    }

    /// What a single row's chunk does with its sums (the NV registers of `cols`).
    pub(crate) trait Finish {
        unsafe fn finish<const NV: usize>(&mut self, cols: Cols, sum: &[__m256; NV]);
    }

    /// The plain product's finish: Y = sum + beta Y on a row of Y.
    struct StoreY {
        y: *mut f32,
        beta: f32,
    }

    impl Finish for StoreY {
        #[inline(always)]
        unsafe fn finish<const NV: usize>(&mut self, cols: Cols, sum: &[__m256; NV]) {
            let bv = _mm256_set1_ps(self.beta);
            for (v, &sv) in sum.iter().enumerate() {
                let out = if self.beta == 0.0 {
                    sv
                } else {
                    _mm256_fmadd_ps(bv, cols.load(self.y, v, NV), sv)
                };
                cols.store(self.y, v, NV, out);
            }
        }
    }

    /// x W for the single row at `x` (k <= [`super::KC`], one chunk) with each chunk of its
    /// columns handed to `fin`: the lone-row product's sums, the same bits as [`lone_row`]'s,
    /// finished by the caller (the batch-1 recursions of `fused.rs`).
    #[inline(always)]
    pub(crate) unsafe fn lone_row_with<Fin: Finish>(
        k: usize,
        n: usize,
        x: *const f32,
        w: &[f32],
        ldw: usize,
        fin: &mut Fin,
    ) {
        debug_assert!(k <= super::KC && ldw >= n);
        let t = Chunk {
            m: 1,
            k,
            n,
            ldw,
            xp: x,
            rs: 0,
            cs: 1,
            wp: w.as_ptr(),
            beta: 0.0,
            padded: reaches_padding(k, n, ldw, w),
        };
        row_wide_with(&t, true, fin)
    }

    /// [`wide`] with its last register loaded unmasked when W is padded.
    #[inline(always)]
    unsafe fn wide_loads<const NV: usize, const KS: usize, Fin: Finish>(
        t: &Chunk,
        a: (usize, usize),
        fin: &mut Fin,
    ) {
        if t.padded {
            wide::<NV, KS, false, Fin>(t, a, fin)
        } else {
            wide::<NV, KS, true, Fin>(t, a, fin)
        }
    }

    /// Columns c0 .. c0 + cols (8 (NV - 1) < cols <= 8 NV) of the row at `t.xp` (`a`: c0,
    /// cols), with k split KS ways; the last register loaded masked when MASK_LOADS. The sums
    /// go to `fin`.
    #[inline(always)]
    unsafe fn wide<const NV: usize, const KS: usize, const MASK_LOADS: bool, Fin: Finish>(
        t: &Chunk,
        a: (usize, usize),
        fin: &mut Fin,
    ) {
        let (c0, cols) = a;
        let (k, ldw, xr, cs, wp) = (t.k, t.ldw, t.xp, t.cs, t.wp);
        let lanes = cols - 8 * (NV - 1);
        let mask = _mm256_cmpgt_epi32(
            _mm256_set1_epi32(lanes as i32),
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
        );
        let mut acc = [[_mm256_setzero_ps(); NV]; KS];
        let mut j = 0;
        while j + KS <= k {
            for (s, accs) in acc.iter_mut().enumerate() {
                let xv = _mm256_set1_ps(*xr.add((j + s) * cs));
                let wrow = wp.add((j + s) * ldw + c0);
                for (v, av) in accs.iter_mut().enumerate().take(NV - 1) {
                    *av = _mm256_fmadd_ps(xv, _mm256_loadu_ps(wrow.add(8 * v)), *av);
                }
                let wl = last_register::<MASK_LOADS>(wrow.add(8 * (NV - 1)), mask);
                accs[NV - 1] = _mm256_fmadd_ps(xv, wl, accs[NV - 1]);
            }
            j += KS;
        }
        while j < k {
            let xv = _mm256_set1_ps(*xr.add(j * cs));
            let wrow = wp.add(j * ldw + c0);
            for (v, av) in acc[0].iter_mut().enumerate().take(NV - 1) {
                *av = _mm256_fmadd_ps(xv, _mm256_loadu_ps(wrow.add(8 * v)), *av);
            }
            let wl = last_register::<MASK_LOADS>(wrow.add(8 * (NV - 1)), mask);
            acc[0][NV - 1] = _mm256_fmadd_ps(xv, wl, acc[0][NV - 1]);
            j += 1;
        }
        let mut sum = acc[0];
        for accs in &acc[1..] {
            for (s, &av) in sum.iter_mut().zip(accs) {
                *s = _mm256_add_ps(*s, av);
            }
        }
        fin.finish::<NV>(Cols { c0, lanes, mask }, &sum);
    }

    /// Stores the first `lanes` (1..=8) lanes of `v` at `p`: one plain store when all 8 are
    /// wanted, else plain stores of 4, 2 and 1 lanes (a masked store costs more on AMD cores).
    #[inline(always)]
    unsafe fn store_lanes(p: *mut f32, lanes: usize, v: __m256) {
        if lanes == 8 {
            _mm256_storeu_ps(p, v);
            return;
        }
        let (mut x, mut q, mut left) = (_mm256_castps256_ps128(v), p, lanes);
        if left >= 4 {
            _mm_storeu_ps(q, x);
            x = _mm256_extractf128_ps::<1>(v);
            q = q.add(4);
            left -= 4;
        }
        if left >= 2 {
            _mm_storel_epi64(q.cast(), _mm_castps_si128(x));
            x = _mm_movehl_ps(x, x);
            q = q.add(2);
            left -= 2;
        }
        if left == 1 {
            _mm_store_ss(q, x);
        }
    }

    /// Whether W (k rows `ldw` apart) reaches a whole ymm register past its last row's n-th
    /// column, so every row's last register can load unmasked (a padded copy).
    #[inline(always)]
    fn reaches_padding(k: usize, n: usize, ldw: usize, w: &[f32]) -> bool {
        k == 0 || (k - 1) * ldw + n.next_multiple_of(8) <= w.len()
    }

    /// The last register of a row of W: masked to the row's columns, or (MASKED = false, W
    /// padded) a plain load whose extra lanes reach the padding and are never stored.
    #[inline(always)]
    unsafe fn last_register<const MASKED: bool>(p: *const f32, mask: __m256i) -> __m256 {
        if MASKED {
            _mm256_maskload_ps(p, mask)
        } else {
            _mm256_loadu_ps(p)
        }
    }
}

/// The f32 kernel in AVX-512F intrinsics: a chunk of up to 64 columns of Y (NV zmm, the last
/// one masked, so no scalar or narrow tails) times RB rows stays in registers across the k loop;
/// RB grows as the chunk narrows so that at least 8 accumulators hide the FMA latency. The
/// x values enter as broadcasts folded into the FMAs.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::{Chunk, Strided};
    use std::arch::x86_64::*;

    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn gemm(
        m: usize,
        k: usize,
        n: usize,
        x: Strided<f32>,
        w: &[f32],
        ldw: usize,
        beta: f32,
        y: &mut [f32],
    ) {
        super::check(m, k, n, &x, w, ldw, y);
        for kk in super::k_chunks(k) {
            let a = Chunk::new(m, n, &x, w, ldw, beta, kk, false);
            let mut c0 = 0;
            while c0 < n {
                let cols = (n - c0).min(64);
                match cols.div_ceil(16) {
                    1 => rows::<1, 8>(&a, c0, cols, y),
                    2 => rows::<2, 8>(&a, c0, cols, y),
                    3 => rows::<3, 6>(&a, c0, cols, y),
                    _ => rows::<4, 4>(&a, c0, cols, y),
                }
                c0 += cols;
            }
        }
    }

    #[inline(always)]
    unsafe fn rows<const NV: usize, const RB: usize>(
        a: &Chunk,
        c0: usize,
        cols: usize,
        y: &mut [f32],
    ) {
        let mut r0 = 0;
        while r0 + RB <= a.m {
            tile::<NV, RB>(a, r0, c0, cols, y);
            r0 += RB;
        }
        if a.m == 1 {
            row::<NV, 2>(a, 0, c0, cols, y);
            return;
        }
        while r0 < a.m {
            row::<NV, 1>(a, r0, c0, cols, y);
            r0 += 1;
        }
    }

    /// The lanes of the last of NV 16-lane registers that hold columns (16 (NV - 1) < cols <= 16 NV).
    #[inline(always)]
    fn tail_mask<const NV: usize>(cols: usize) -> __mmask16 {
        let last = cols - 16 * (NV - 1);
        if last >= 16 {
            0xffff
        } else {
            (1u16 << last) - 1
        }
    }

    /// One row of Y (a batch-1 step, or a tile's remainder row). With KS = 2 (a lone row: it is
    /// latency-bound) the even and odd k go to two sets of accumulators, so the FMA chains are
    /// half as long; with KS = 1 every output is one FMA chain over k in order, as in the tiles.
    #[inline(always)]
    unsafe fn row<const NV: usize, const KS: usize>(
        a: &Chunk,
        r0: usize,
        c0: usize,
        cols: usize,
        y: &mut [f32],
    ) {
        let mask = tail_mask::<NV>(cols);
        let load = |wrow: *const f32, v: usize| {
            if v + 1 == NV {
                _mm512_maskz_loadu_ps(mask, wrow.add(16 * v))
            } else {
                _mm512_loadu_ps(wrow.add(16 * v))
            }
        };
        let mut acc = [[_mm512_setzero_ps(); NV]; KS];
        let xo = a.xp.add(r0 * a.rs);
        let mut kk = 0;
        while kk + KS <= a.k {
            for (s, accs) in acc.iter_mut().enumerate() {
                let wrow = a.wp.add((kk + s) * a.ldw + c0);
                let xv = _mm512_set1_ps(*xo.add((kk + s) * a.cs));
                for (v, av) in accs.iter_mut().enumerate() {
                    *av = _mm512_fmadd_ps(xv, load(wrow, v), *av);
                }
            }
            kk += KS;
        }
        while kk < a.k {
            let wrow = a.wp.add(kk * a.ldw + c0);
            let xv = _mm512_set1_ps(*xo.add(kk * a.cs));
            for (v, av) in acc[0].iter_mut().enumerate() {
                *av = _mm512_fmadd_ps(xv, load(wrow, v), *av);
            }
            kk += 1;
        }
        let bv = _mm512_set1_ps(a.beta);
        let yp = y.as_mut_ptr().add(r0 * a.n + c0);
        for v in 0..NV {
            let mv = if v + 1 == NV { mask } else { 0xffff };
            let mut sum = acc[0][v];
            for accs in &acc[1..] {
                sum = _mm512_add_ps(sum, accs[v]);
            }
            let out = if a.beta == 0.0 {
                sum
            } else {
                _mm512_fmadd_ps(bv, _mm512_maskz_loadu_ps(mv, yp.add(16 * v)), sum)
            };
            _mm512_mask_storeu_ps(yp.add(16 * v), mv, out);
        }
    }

    /// Rows r0 .. r0 + RB, columns c0 .. c0 + cols (16 (NV - 1) < cols <= 16 NV).
    #[inline(always)]
    unsafe fn tile<const NV: usize, const RB: usize>(
        a: &Chunk,
        r0: usize,
        c0: usize,
        cols: usize,
        y: &mut [f32],
    ) {
        let mask = tail_mask::<NV>(cols);
        let mut acc = [[_mm512_setzero_ps(); NV]; RB];
        let mut wrow = a.wp.add(c0);
        let mut xo = a.xp.add(r0 * a.rs);
        for _ in 0..a.k {
            let mut wv = [_mm512_setzero_ps(); NV];
            for (v, wvv) in wv.iter_mut().enumerate().take(NV - 1) {
                *wvv = _mm512_loadu_ps(wrow.add(16 * v));
            }
            wv[NV - 1] = _mm512_maskz_loadu_ps(mask, wrow.add(16 * (NV - 1)));
            for (r, accr) in acc.iter_mut().enumerate() {
                let xv = _mm512_set1_ps(*xo.add(r * a.rs));
                for (av, &wvv) in accr.iter_mut().zip(&wv) {
                    *av = _mm512_fmadd_ps(xv, wvv, *av);
                }
            }
            wrow = wrow.add(a.ldw);
            xo = xo.add(a.cs);
        }
        let bv = _mm512_set1_ps(a.beta);
        for (r, accr) in acc.iter().enumerate() {
            let yp = y.as_mut_ptr().add((r0 + r) * a.n + c0);
            for (v, &av) in accr.iter().enumerate() {
                let mv = if v + 1 == NV { mask } else { 0xffff };
                let out = if a.beta == 0.0 {
                    av
                } else {
                    _mm512_fmadd_ps(bv, _mm512_maskz_loadu_ps(mv, yp.add(16 * v)), av)
                };
                _mm512_mask_storeu_ps(yp.add(16 * v), mv, out);
            }
        }
    }
}

/// Y = X W + beta Y for f32 with the AVX-512 or AVX2+FMA build of the kernel when the CPU has it.
pub fn gemm_f32(
    m: usize,
    k: usize,
    n: usize,
    x: Strided<f32>,
    w: &[f32],
    beta: f32,
    y: &mut [f32],
) {
    gemm_f32_ld(m, k, n, x, w, n, beta, y)
}

/// [`gemm_f32`] with W's rows `ldw >= n` floats apart (a padded, aligned copy: `padded.rs`).
/// The stride changes no arithmetic: every element of Y is the same FMA chain as at `ldw = n`.
#[allow(clippy::too_many_arguments)]
pub fn gemm_f32_ld(
    m: usize,
    k: usize,
    n: usize,
    x: Strided<f32>,
    w: &[f32],
    ldw: usize,
    beta: f32,
    y: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = super::fastmath::has_avx2_fma();
        // n <= 8 fits one 8-lane register: the AVX2 kernel does it with half-width FMAs, where
        // the AVX-512 one would mask off half of every 16-lane one (measured ~20% slower).
        if has_avx512() && (n > 8 || !avx2) {
            // SAFETY: the CPU supports AVX-512F (checked above).
            return unsafe { avx512::gemm(m, k, n, x, w, ldw, beta, y) };
        }
        if avx2 && m == 1 {
            // SAFETY: the CPU supports AVX2 and FMA (checked above).
            return unsafe { avx2::lone_row(k, n, x, w, ldw, beta, y) };
        }
        if avx2 {
            // SAFETY: the CPU supports AVX2 and FMA (checked above).
            return unsafe { avx2::gemm(m, k, n, x, w, ldw, beta, y) };
        }
    }
    gemm_body(m, k, n, x, w, ldw, beta, y)
}

/// Whether the AVX-512 kernel runs here (`TGLEAN_NO_AVX512=1` turns it off, for comparisons).
#[cfg(target_arch = "x86_64")]
#[inline]
pub fn has_avx512() -> bool {
    use std::sync::OnceLock;
    static ON: OnceLock<bool> = OnceLock::new();
    *ON.get_or_init(|| {
        std::is_x86_feature_detected!("avx512f") && std::env::var_os("TGLEAN_NO_AVX512").is_none()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f32_kernel_matches_the_generic_one() {
        for (m, k, n) in [
            (1, 60, 60),
            (1, 40, 40),
            (1, 20, 20),
            (3, 7, 130),
            (13, 300, 70),
            (17, 9, 33),
            (8, 5, 16),
            (2, 5, 9),
            (27, 60, 60),
            (70, 6, 60),
            (5, 300, 21),
            (9, 17, 50),
            (6, 600, 2),
            (4, 0, 3),
            (1, 5, 7),
            (2, 3, 19),
        ] {
            let x: Vec<f32> = (0..m * k)
                .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1)
                .collect();
            let w: Vec<f32> = (0..k * n)
                .map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.2)
                .collect();
            for (rs, cs) in [(k, 1), (1, m)] {
                for beta in [0.0f32, 1.0, 0.5] {
                    let y0: Vec<f32> = (0..m * n).map(|i| (i % 3) as f32).collect();
                    let (mut a, mut b) = (y0.clone(), y0.clone());
                    let xs = Strided { data: &x, rs, cs };
                    gemm_body(m, k, n, xs, &w, n, beta, &mut b);
                    gemm_f32(m, k, n, xs, &w, beta, &mut a);
                    let mut outs = vec![("dispatched", a)];
                    #[cfg(target_arch = "x86_64")]
                    {
                        if crate::pvrnn::fastmath::has_avx2_fma() {
                            let mut c = y0.clone();
                            // SAFETY: AVX2 and FMA are present (checked).
                            unsafe { avx2::gemm(m, k, n, xs, &w, n, beta, &mut c) };
                            outs.push(("avx2", c));
                        }
                        if std::is_x86_feature_detected!("avx512f") {
                            let mut c = y0.clone();
                            // SAFETY: AVX-512F is present (checked).
                            unsafe { avx512::gemm(m, k, n, xs, &w, n, beta, &mut c) };
                            outs.push(("avx512", c));
                        }
                    }
                    for (name, a) in &outs {
                        for (p, q) in a.iter().zip(&b) {
                            assert!(
                                (p - q).abs() <= 1e-4 * (1.0 + q.abs()),
                                "{name} {m}x{k}x{n}: {p} vs {q}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// A product Y = X W with W's rows the given stride apart.
    type Kernel<'a> = dyn Fn(&[f32], usize, &mut [f32]) + 'a;

    /// W with rows `ldw > n` apart (the gap filled with NaN, so a read of it shows) gives the
    /// same bits as the dense W, in every build of the kernel.
    #[test]
    fn a_row_stride_on_w_changes_no_bits() {
        for (m, k, n, ldw) in [
            (1, 60, 60, 64),
            (1, 40, 40, 48),
            (1, 20, 20, 32),
            (16, 60, 60, 64),
            (70, 60, 50, 64),
            (70, 50, 60, 64),
            (5, 300, 21, 32),
            (9, 17, 5, 16),
        ] {
            let x: Vec<f32> = (0..m * k)
                .map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1)
                .collect();
            let w: Vec<f32> = (0..k * n)
                .map(|i| ((i * 5 % 11) as f32 - 5.0) * 0.2)
                .collect();
            let mut wp = vec![f32::NAN; k * ldw];
            for j in 0..k {
                wp[j * ldw..j * ldw + n].copy_from_slice(&w[j * n..(j + 1) * n]);
            }
            let xs = Strided {
                data: &x,
                rs: k,
                cs: 1,
            };
            for beta in [0.0f32, 1.0] {
                let y0: Vec<f32> = (0..m * n).map(|i| (i % 3) as f32).collect();
                let run = |f: &Kernel| {
                    let (mut dense, mut strided) = (y0.clone(), y0.clone());
                    f(&w, n, &mut dense);
                    f(&wp, ldw, &mut strided);
                    for (p, q) in dense.iter().zip(&strided) {
                        assert_eq!(p.to_bits(), q.to_bits(), "{m}x{k}x{n} ldw {ldw}");
                    }
                };
                run(&|w, ld, y| gemm_body(m, k, n, xs, w, ld, beta, y));
                run(&|w, ld, y| gemm_f32_ld(m, k, n, xs, w, ld, beta, y));
                #[cfg(target_arch = "x86_64")]
                {
                    if crate::pvrnn::fastmath::has_avx2_fma() {
                        // SAFETY: AVX2 and FMA are present (checked).
                        run(&|w, ld, y| unsafe { avx2::gemm(m, k, n, xs, w, ld, beta, y) });
                    }
                    if std::is_x86_feature_detected!("avx512f") {
                        // SAFETY: AVX-512F is present (checked).
                        run(&|w, ld, y| unsafe { avx512::gemm(m, k, n, xs, w, ld, beta, y) });
                    }
                }
            }
        }
    }

    /// The rounding contract of the header, element by element in scalar FMAs: per k chunk one
    /// chain over k in order (a lone row in the SIMD kernels: a chain over the even k plus one
    /// over the odd k), then Y = chain (beta = 0) or fma(beta, Y, chain) (the portable build:
    /// beta Y + chain, two roundings); later chunks add.
    #[allow(clippy::too_many_arguments)]
    fn contract(
        m: usize,
        k: usize,
        n: usize,
        x: &[f32],
        w: &[f32],
        beta: f32,
        y: &mut [f32],
        split: bool,
        fused: bool,
    ) {
        for r in 0..m {
            for c in 0..n {
                let mut out = y[r * n + c];
                for (ci, (k0, kc)) in k_chunks(k).enumerate() {
                    let chain = |par: Option<usize>| {
                        (0..kc)
                            .filter(|j| par.is_none_or(|p| j % 2 == p))
                            .fold(0.0f32, |a, j| {
                                x[r * k + k0 + j].mul_add(w[(k0 + j) * n + c], a)
                            })
                    };
                    let sum = if split {
                        chain(Some(0)) + chain(Some(1))
                    } else {
                        chain(None)
                    };
                    let b = if ci == 0 { beta } else { 1.0 };
                    out = if ci == 0 && b == 0.0 {
                        sum
                    } else if fused {
                        b.mul_add(out, sum)
                    } else {
                        b * out + sum
                    };
                }
                y[r * n + c] = out;
            }
        }
    }

    #[test]
    fn f32_kernels_keep_the_rounding_contract_bit_for_bit() {
        let mut shapes = vec![
            (1, 60, 60),
            (1, 40, 40),
            (1, 20, 20),
            (1, 300, 70),
            (70, 60, 50),
        ];
        for n in [
            1, 2, 5, 6, 8, 9, 15, 16, 17, 24, 31, 32, 33, 40, 47, 50, 60, 64, 65, 70,
        ] {
            for m in [1, 2, 3, 4, 5, 6, 7, 11, 12, 13] {
                shapes.push((m, 7 + n % 5, n));
            }
        }
        for (m, k, n) in shapes {
            let x: Vec<f32> = (0..m * k)
                .map(|i| (((i * 7919) % 1009) as f32 / 1009.0 - 0.5) * 1.7)
                .collect();
            let w: Vec<f32> = (0..k * n)
                .map(|i| (((i * 104_729) % 997) as f32 / 997.0 - 0.5) * 0.9)
                .collect();
            let xs = Strided {
                data: &x,
                rs: k,
                cs: 1,
            };
            for beta in [0.0f32, 1.0, 0.37] {
                let y0: Vec<f32> = (0..m * n)
                    .map(|i| ((i % 17) as f32 - 8.0) * 0.113)
                    .collect();
                let mut outs = Vec::new();
                let mut g = y0.clone();
                gemm_body(m, k, n, xs, &w, n, beta, &mut g);
                outs.push(("generic", false, false, g));
                #[cfg(target_arch = "x86_64")]
                {
                    if crate::pvrnn::fastmath::has_avx2_fma() {
                        let mut c = y0.clone();
                        // SAFETY: AVX2 and FMA are present (checked).
                        unsafe { avx2::gemm(m, k, n, xs, &w, n, beta, &mut c) };
                        outs.push(("avx2", m == 1, true, c));
                        // W padded (rows 16-aligned, as `padded.rs`), the padding NaN: the
                        // unmasked loads of the last register must leave no trace in Y.
                        let ld = n.next_multiple_of(16);
                        let mut wp = vec![f32::NAN; k * ld];
                        for (dst, src) in wp.chunks_exact_mut(ld).zip(w.chunks_exact(n)) {
                            dst[..n].copy_from_slice(src);
                        }
                        let mut c = y0.clone();
                        // SAFETY: as above.
                        unsafe { avx2::gemm(m, k, n, xs, &wp, ld, beta, &mut c) };
                        outs.push(("avx2 padded", m == 1, true, c));
                        if m == 1 {
                            for (name, wl, l) in
                                [("avx2 lone row", &w, n), ("avx2 lone row padded", &wp, ld)]
                            {
                                let mut c = y0.clone();
                                // SAFETY: as above.
                                unsafe { avx2::lone_row(k, n, xs, wl, l, beta, &mut c) };
                                outs.push((name, true, true, c));
                            }
                        }
                    }
                    if std::is_x86_feature_detected!("avx512f") {
                        let mut c = y0.clone();
                        // SAFETY: AVX-512F is present (checked).
                        unsafe { avx512::gemm(m, k, n, xs, &w, n, beta, &mut c) };
                        outs.push(("avx512", m == 1, true, c));
                    }
                }
                for (name, split, fused, got) in outs {
                    let mut want = y0.clone();
                    contract(m, k, n, &x, &w, beta, &mut want, split, fused);
                    for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                        assert_eq!(
                            a.to_bits(),
                            b.to_bits(),
                            "{name} {m}x{k}x{n} beta {beta} element {i}: {a} vs {b}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn matches_a_plain_loop_for_every_tile_shape_and_stride() {
        for (m, k, n) in [
            (1, 60, 60),
            (27, 60, 60),
            (5, 7, 21),
            (3, 40, 20),
            (4, 1, 3),
            (9, 17, 50),
        ] {
            let xd: Vec<f64> = (0..m * k)
                .map(|i| ((i * 7 % 13) as f64 - 6.0) * 0.1)
                .collect();
            let w: Vec<f64> = (0..k * n)
                .map(|i| ((i * 5 % 11) as f64 - 5.0) * 0.2)
                .collect();
            for transposed in [false, true] {
                // X stored row-major (m x k) or as the transpose of a row-major (k x m).
                let (data, rs, cs) = if transposed {
                    let mut t = vec![0.0; m * k];
                    for r in 0..m {
                        for j in 0..k {
                            t[j * m + r] = xd[r * k + j];
                        }
                    }
                    (t, 1, m)
                } else {
                    (xd.clone(), k, 1)
                };
                for beta in [0.0, 1.0, 0.5] {
                    let mut y: Vec<f64> = (0..m * n).map(|i| i as f64).collect();
                    let y0 = y.clone();
                    gemm_body(
                        m,
                        k,
                        n,
                        Strided {
                            data: &data,
                            rs,
                            cs,
                        },
                        &w,
                        n,
                        beta,
                        &mut y,
                    );
                    for r in 0..m {
                        for c in 0..n {
                            let e = beta * y0[r * n + c]
                                + (0..k).map(|j| xd[r * k + j] * w[j * n + c]).sum::<f64>();
                            assert!(
                                (y[r * n + c] - e).abs() < 1e-9,
                                "{m}x{k}x{n} beta {beta} t {transposed}"
                            );
                        }
                    }
                }
            }
        }
    }
}
