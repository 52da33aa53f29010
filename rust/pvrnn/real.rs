//! The floating-point type of the engine: f32 in the hot path, f64 for gradient checks.

use num_traits::Float;
use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{AddAssign, MulAssign, SubAssign};

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

use super::fused::Recursion;
use super::gemm::Strided;

/// A float the engine runs on. Implemented for `f32` and `f64`.
pub trait Real:
    Float + Default + Debug + Sum + AddAssign + SubAssign + MulAssign + Send + Sync + 'static
{
    /// Converts a constant.
    fn c(v: f64) -> Self;
    /// As f64 (for reporting).
    fn f64(self) -> f64;
    /// a * b + c: fused for f32 (the kernels' AVX2+FMA builds turn it into one instruction),
    /// plain for f64 (whose libm fma would be slow; f64 serves the gradient checks).
    fn madd(a: Self, b: Self, c: Self) -> Self;
    /// tanh of one value, inlined into the element-wise loops (which then vectorise for f32:
    /// [`super::fastmath`]'s branch-free version; libm's for f64).
    fn tanh1(x: Self) -> Self;
    /// exp of one value, as [`Real::tanh1`].
    fn exp1(x: Self) -> Self;
    /// In-place tanh of a slice (vectorised for f32, libm for f64).
    fn tanh_slice(x: &mut [Self]);
    /// In-place exp of a slice (vectorised for f32, libm for f64).
    fn exp_slice(x: &mut [Self]);
    /// Y = X W + beta Y (see [`super::gemm`]).
    fn gemm(
        m: usize,
        k: usize,
        n: usize,
        x: Strided<Self>,
        w: &[Self],
        beta: Self,
        y: &mut [Self],
    ) {
        Self::gemm_ld(m, k, n, x, w, n, beta, y)
    }
    /// [`Real::gemm`] with W's rows `ldw >= n` apart (the same bits as the dense W).
    #[allow(clippy::too_many_arguments)]
    fn gemm_ld(
        m: usize,
        k: usize,
        n: usize,
        x: Strided<Self>,
        w: &[Self],
        ldw: usize,
        beta: Self,
        y: &mut [Self],
    ) {
        super::gemm::gemm_body(m, k, n, x, w, ldw, beta, y)
    }
    /// Fills `out` with `scale` times N(0, 1) draws from `rng`: the ziggurat of `rand_distr`
    /// (one 64-bit draw per value) for f64; for f32 the vectorised Box-Muller of
    /// [`super::noise`] (32 bits per value, drawn in bulk into `bits`).
    fn fill_normals<R: Rng + ?Sized>(
        rng: &mut R,
        scale: f64,
        out: &mut [Self],
        _bits: &mut Vec<u32>,
    ) {
        for e in out {
            let v: f64 = StandardNormal.sample(rng);
            *e = Self::c(v * scale);
        }
    }
    /// The batch-1 forward recursion of eq. 3 with the leaky step fused into each step's
    /// product ([`super::fused::recursion`]; `inputs`: zd, top, b); false, doing nothing,
    /// where that does not apply (f64, or no AVX2 lone rows), leaving it to the unfused path.
    fn fused_recursion(
        _r: &Recursion<Self>,
        _inputs: (&[Self], &[Self], &[Self]),
        _h: &mut [Self],
        _d: &mut [Self],
    ) -> bool {
        false
    }
    /// Its backward twin ([`super::fused::recursion_back`]; `inputs`: g, d).
    fn fused_recursion_back(
        _r: &Recursion<Self>,
        _inputs: (&[Self], &[Self]),
        _dh_next: &mut [Self],
        _du: &mut [Self],
    ) -> bool {
        false
    }
    /// The same product through a packing GEMM (matrixmultiply), better for tall-and-narrow Y.
    fn gemm_packed(
        m: usize,
        k: usize,
        n: usize,
        x: Strided<Self>,
        w: &[Self],
        beta: Self,
        y: &mut [Self],
    );
}

/// `Real::gemm_packed` through matrixmultiply's `sgemm` or `dgemm`.
macro_rules! packed_gemm {
    ($f:ident) => {
        fn gemm_packed(
            m: usize,
            k: usize,
            n: usize,
            x: Strided<Self>,
            w: &[Self],
            beta: Self,
            y: &mut [Self],
        ) {
            super::gemm::check(m, k, n, &x, w, n, y);
            let (rs, cs, ns) = (x.rs as isize, x.cs as isize, n as isize);
            // SAFETY: shapes and lengths checked above; y is a distinct borrow.
            unsafe {
                matrixmultiply::$f(
                    m,
                    k,
                    n,
                    1.0,
                    x.data.as_ptr(),
                    rs,
                    cs,
                    w.as_ptr(),
                    ns,
                    1,
                    beta,
                    y.as_mut_ptr(),
                    ns,
                    1,
                )
            }
        }
    };
}

impl Real for f32 {
    #[inline]
    fn c(v: f64) -> Self {
        v as f32
    }
    #[inline]
    fn f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn madd(a: Self, b: Self, c: Self) -> Self {
        a.mul_add(b, c)
    }
    #[inline(always)]
    fn tanh1(x: Self) -> Self {
        super::fastmath::tanh32(x)
    }
    #[inline(always)]
    fn exp1(x: Self) -> Self {
        super::fastmath::exp32(x)
    }
    fn tanh_slice(x: &mut [Self]) {
        super::fastmath::tanh_f32(x)
    }
    fn exp_slice(x: &mut [Self]) {
        super::fastmath::exp_f32(x)
    }
    fn gemm_ld(
        m: usize,
        k: usize,
        n: usize,
        x: Strided<Self>,
        w: &[Self],
        ldw: usize,
        beta: Self,
        y: &mut [Self],
    ) {
        super::gemm::gemm_f32_ld(m, k, n, x, w, ldw, beta, y)
    }
    fn fill_normals<R: Rng + ?Sized>(
        rng: &mut R,
        scale: f64,
        out: &mut [Self],
        bits: &mut Vec<u32>,
    ) {
        super::noise::fill_normals(rng, scale as f32, out, bits)
    }
    fn fused_recursion(
        r: &Recursion<Self>,
        inputs: (&[Self], &[Self], &[Self]),
        h: &mut [Self],
        d: &mut [Self],
    ) -> bool {
        super::fused::recursion(r, inputs, h, d)
    }
    fn fused_recursion_back(
        r: &Recursion<Self>,
        inputs: (&[Self], &[Self]),
        dh_next: &mut [Self],
        du: &mut [Self],
    ) -> bool {
        super::fused::recursion_back(r, inputs, dh_next, du)
    }
    packed_gemm!(sgemm);
}

impl Real for f64 {
    #[inline]
    fn c(v: f64) -> Self {
        v
    }
    #[inline]
    fn f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn madd(a: Self, b: Self, c: Self) -> Self {
        a * b + c
    }
    #[inline(always)]
    fn tanh1(x: Self) -> Self {
        x.tanh()
    }
    #[inline(always)]
    fn exp1(x: Self) -> Self {
        x.exp()
    }
    fn tanh_slice(x: &mut [Self]) {
        x.iter_mut().for_each(|v| *v = v.tanh());
    }
    fn exp_slice(x: &mut [Self]) {
        x.iter_mut().for_each(|v| *v = v.exp());
    }
    packed_gemm!(dgemm);
}
