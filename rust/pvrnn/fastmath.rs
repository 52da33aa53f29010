//! Vectorisable tanh and exp for f32 slices, in f32 arithmetic.
//!
//! tanh is the 13/6-degree rational minimax approximation of Gonnet (2014) that Eigen uses for
//! float arrays, evaluated with fused multiply-adds, clamped at +-7.99881172 (where it reaches 1)
//! and the identity below |x| = 4e-4. The authors' library computes its tanh this way, so with it
//! this crate's forward pass reproduces their outputs bit for bit wherever the sums agree
//! (`tests/reference.rs`). It is within 4 ulp (2.6e-7 absolute) of the correctly rounded tanh
//! (tested against f64); the exp-based tanh it replaced was within 2.
//!
//! exp reduces the argument as x = n ln 2 + r with |r| <= ln(2)/2 (Cody-Waite: n ln2_hi is exact)
//! and evaluates e^r - 1 by its Taylor polynomial to degree 7 (truncation below 2e-8 relative);
//! exp = (1 + q) 2^n, the power applied in two halves so subnormal results round once. It is
//! within 1 ulp of the correctly rounded value. The loops are branch-free so the compiler
//! vectorises them 8 lanes wide; on x86-64 an AVX2+FMA build of each is chosen at run time.

const LOG2E: f32 = std::f32::consts::LOG2_E;
/// ln 2 split: the high part has 9 significant bits, so n * LN2_HI is exact for |n| < 2^15.
const LN2_HI: f32 = 355.0 / 512.0;
const LN2_LO: f32 = -2.121_944_4e-4;
/// 1.5 * 2^23: adding it rounds an f32 of magnitude < 2^22 to an integer.
const ROUND: f32 = 12_582_912.0;

/// x = n ln 2 + r: returns (r, n).
#[inline(always)]
fn reduce(x: f32) -> (f32, i32) {
    let m = x * LOG2E + ROUND;
    let n = m - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let k = (m.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    (r, k)
}

/// e^r - 1 for |r| <= 0.35 (Horner on the Taylor series to degree 7).
#[inline(always)]
fn expm1_small(r: f32) -> f32 {
    let mut p = 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    r + (r * r) * p
}

/// 2^k for k in [-126, 127].
#[inline(always)]
fn pow2(k: i32) -> f32 {
    f32::from_bits(((k + 127) as u32) << 23)
}

/// e^x for x in [-104, 89] (clamped there: beyond, f32 exp is 0 or inf).
#[inline(always)]
pub(crate) fn exp32(x: f32) -> f32 {
    let (r, k) = reduce(x.clamp(-104.0, 89.0));
    let h = k >> 1;
    (1.0 + expm1_small(r)) * pow2(h) * pow2(k - h)
}

/// Numerator coefficients (odd powers x^1 .. x^13) of the rational tanh.
const TANH_P: [f32; 7] = [
    4.893_524_6e-3,
    6.372_619_5e-4,
    1.485_722_35e-5,
    5.122_297_3e-8,
    -8.604_672e-11,
    2.000_188e-13,
    -2.760_768_4e-16,
];
/// Denominator coefficients (even powers x^0 .. x^6) of the rational tanh.
const TANH_Q: [f32; 4] = [4.893_525e-3, 2.268_434_7e-3, 1.185_347_1e-4, 1.198_258_4e-6];
/// The smallest input at which the rational tanh evaluates to 1 (with FMA).
const TANH_CLAMP: f32 = 7.998_811_7;
/// Below this |x|, tanh x = x to within half an ulp.
const TANH_TINY: f32 = 4e-4;

/// tanh x = x p(x^2) / q(x^2) on the clamped input, x itself for |x| < 4e-4 (Horner with FMA).
#[inline(always)]
pub(crate) fn tanh32(x: f32) -> f32 {
    // f32::clamp keeps a NaN a NaN.
    let c = x.clamp(-TANH_CLAMP, TANH_CLAMP);
    let x2 = c * c;
    let mut p = x2.mul_add(TANH_P[6], TANH_P[5]);
    for &a in TANH_P[..5].iter().rev() {
        p = x2.mul_add(p, a);
    }
    let mut q = x2.mul_add(TANH_Q[3], TANH_Q[2]);
    q = x2.mul_add(q, TANH_Q[1]);
    q = x2.mul_add(q, TANH_Q[0]);
    let r = (c * p) / q;
    if x.abs() < TANH_TINY {
        x
    } else {
        r
    }
}

/// [`tanh32`] on the 8 lanes of a register in AVX2+FMA intrinsics: the same operations in the
/// same order, so the same bits for every finite input (the fused recursions of `fused.rs`
/// keep their values in registers).
#[cfg(target_arch = "x86_64")]
#[inline(always)]
pub(crate) unsafe fn tanh8(x: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let set = _mm256_set1_ps;
    let c = _mm256_min_ps(set(TANH_CLAMP), _mm256_max_ps(set(-TANH_CLAMP), x));
    let x2 = _mm256_mul_ps(c, c);
    let mut p = _mm256_fmadd_ps(x2, set(TANH_P[6]), set(TANH_P[5]));
    for &a in TANH_P[..5].iter().rev() {
        p = _mm256_fmadd_ps(x2, p, set(a));
    }
    let mut q = _mm256_fmadd_ps(x2, set(TANH_Q[3]), set(TANH_Q[2]));
    q = _mm256_fmadd_ps(x2, q, set(TANH_Q[1]));
    q = _mm256_fmadd_ps(x2, q, set(TANH_Q[0]));
    let r = _mm256_div_ps(_mm256_mul_ps(c, p), q);
    let ax = _mm256_andnot_ps(set(-0.0), x);
    _mm256_blendv_ps(r, x, _mm256_cmp_ps::<_CMP_LT_OQ>(ax, set(TANH_TINY)))
}

/// Applies `$f` to every value, in chunks of `$n` (8, or 16 in the AVX-512 builds); the tail
/// goes through a padded copy, so every value takes the vectorised path (the slices here are
/// often 20-60 long). A macro rather than a function taking a closure: the closure's call was
/// not inlined into the AVX2+FMA build, so its `mul_add`s became calls to libm's fmaf.
macro_rules! by_chunks {
    ($x:expr, $f:path, $n:literal) => {{
        let x: &mut [f32] = $x;
        let mut chunks = x.chunks_exact_mut($n);
        for c in &mut chunks {
            c.iter_mut().for_each(|v| *v = $f(*v));
        }
        let tail = chunks.into_remainder();
        if !tail.is_empty() {
            let mut buf = [0.0f32; $n];
            buf[..tail.len()].copy_from_slice(tail);
            buf.iter_mut().for_each(|v| *v = $f(*v));
            tail.copy_from_slice(&buf[..tail.len()]);
        }
    }};
}

#[inline(always)]
fn tanh_body(x: &mut [f32]) {
    by_chunks!(x, tanh32, 8)
}

#[inline(always)]
fn exp_body(x: &mut [f32]) {
    by_chunks!(x, exp32, 8)
}

// The AVX-512 builds: 16 values a chunk, the same operations per value (the same bits).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn tanh_avx512(x: &mut [f32]) {
    by_chunks!(x, tanh32, 16)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn exp_avx512(x: &mut [f32]) {
    by_chunks!(x, exp32, 16)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tanh_avx2(x: &mut [f32]) {
    tanh_body(x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn exp_avx2(x: &mut [f32]) {
    exp_body(x)
}

/// Whether this CPU runs the AVX2+FMA builds.
#[inline]
pub fn has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// In-place tanh of an f32 slice.
pub fn tanh_f32(x: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if x.len() >= 16 && super::gemm::has_avx512() && has_avx2_fma() {
        // SAFETY: the CPU supports AVX-512F, AVX2 and FMA (checked above).
        return unsafe { tanh_avx512(x) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { tanh_avx2(x) };
    }
    tanh_body(x)
}

/// In-place exp of an f32 slice (inputs clamped to [-104, 89], where f32 exp is 0 or inf).
pub fn exp_f32(x: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if x.len() >= 16 && super::gemm::has_avx512() && has_avx2_fma() {
        // SAFETY: the CPU supports AVX-512F, AVX2 and FMA (checked above).
        return unsafe { exp_avx512(x) };
    }
    #[cfg(target_arch = "x86_64")]
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { exp_avx2(x) };
    }
    exp_body(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f32, b: f32) -> i64 {
        (a.to_bits() as i64 - b.to_bits() as i64).abs()
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn tanh8_gives_the_slice_tanh_bits() {
        if !has_avx2_fma() {
            return;
        }
        let xs: Vec<f32> = (-100_000..100_000)
            .map(|i| i as f32 * 1.1e-4)
            .chain((0..4000).map(|i| f32::from_bits(0x3000_0000 + i * 0x3f80)))
            .chain([0.0, -0.0, 3.9e-4, -3.9e-4, 4e-4, 7.99, 8.0, -8.0, 1e4, -1e4])
            .collect();
        let mut want = xs.clone();
        tanh_f32(&mut want);
        #[target_feature(enable = "avx2,fma")]
        unsafe fn lanes(x: &[f32], out: &mut [f32]) {
            use std::arch::x86_64::*;
            for (c, o) in x.chunks_exact(8).zip(out.chunks_exact_mut(8)) {
                _mm256_storeu_ps(o.as_mut_ptr(), tanh8(_mm256_loadu_ps(c.as_ptr())));
            }
        }
        let mut got = vec![0.0f32; xs.len()];
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        unsafe { lanes(&xs, &mut got) };
        let n = xs.len() / 8 * 8;
        for i in 0..n {
            assert_eq!(got[i].to_bits(), want[i].to_bits(), "tanh({})", xs[i]);
        }
    }

    #[test]
    fn tanh_within_four_ulp_of_correctly_rounded() {
        let xs: Vec<f32> = (-200_000..=200_000)
            .map(|i| i as f32 * 1e-4)
            .chain((1..2000).map(|i| 1e-7 * i as f32))
            .chain((0..4000).map(|i| f32::from_bits(0x3000_0000 + i * 0x3f80)))
            .chain([0.0, -0.0, 1e-30, -1e-30, 8.9, 9.0, 9.1, 30.0, -30.0, 1e4])
            .collect();
        // The dispatched build and the portable one (no FMA) both.
        let (mut ys, mut portable) = (xs.clone(), xs.clone());
        tanh_f32(&mut ys);
        tanh_body(&mut portable);
        let mut worst = 0;
        for (&x, &y) in xs.iter().zip(&ys).chain(xs.iter().zip(&portable)) {
            let exact = (x as f64).tanh() as f32;
            // A minimax fit, not correctly rounded: up to 4 ulp (2.6e-7 absolute) on every range,
            // and past the clamp (|x| > 7.9988) it is 1 while tanh is at most 4 ulp below.
            worst = worst.max(ulps(y, exact));
            assert!(
                ulps(y, exact) <= 4 && (y as f64 - (x as f64).tanh()).abs() <= 2.6e-7,
                "tanh({x}) = {y}, correctly rounded {exact}"
            );
            assert_eq!(
                y.is_sign_negative(),
                x.is_sign_negative(),
                "sign of tanh({x})"
            );
        }
        eprintln!("tanh: worst {worst} ulp");
        let mut nan = [f32::NAN, 1.0];
        tanh_f32(&mut nan);
        assert!(nan[0].is_nan(), "tanh(NaN) must be NaN");
        let mut nan = [f32::NAN];
        exp_f32(&mut nan);
        assert!(nan[0].is_nan(), "exp(NaN) must be NaN");
    }

    #[test]
    fn dispatched_and_portable_builds_agree_bit_for_bit() {
        let xs: Vec<f32> = (-300_000..=300_000).map(|i| i as f32 * 3.3e-4).collect();
        for f in [
            (tanh_f32 as fn(&mut [f32]), tanh_body as fn(&mut [f32])),
            (exp_f32, exp_body),
        ] {
            let (mut a, mut b) = (xs.clone(), xs.clone());
            f.0(&mut a);
            f.1(&mut b);
            assert!(a.iter().zip(&b).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
    }

    #[test]
    fn exp_matches_libm_to_an_ulp() {
        let xs: Vec<f32> = (-87_000..=88_000).map(|i| i as f32 * 1e-3).collect();
        let (mut ys, mut portable) = (xs.clone(), xs.clone());
        exp_f32(&mut ys);
        exp_body(&mut portable);
        let mut worst = 0;
        for (&x, &y) in xs.iter().zip(&ys).chain(xs.iter().zip(&portable)) {
            let exact = (x as f64).exp() as f32;
            worst = worst.max(ulps(y, exact));
            assert!(ulps(y, exact) <= 1, "exp({x}) = {y}, exact {exact}");
        }
        eprintln!("exp: worst {worst} ulp");
        // Subnormal results round once (the power of two is applied in two halves).
        let mut tiny: Vec<f32> = (0..1000).map(|i| -87.5 - i as f32 * 0.015).collect();
        let want: Vec<f32> = tiny.iter().map(|&x| (x as f64).exp() as f32).collect();
        exp_f32(&mut tiny);
        for (y, e) in tiny.iter().zip(&want) {
            assert!(ulps(*y, *e) <= 1, "subnormal exp: {y} vs {e}");
        }
        let mut big = [200.0f32, -200.0];
        exp_f32(&mut big);
        assert_eq!(big, [f32::INFINITY, 0.0]);
    }
}
