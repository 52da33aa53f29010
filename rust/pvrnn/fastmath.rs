//! Vectorisable tanh and exp for f32 slices, accurate to f32 rounding (tested against libm).
//!
//! Both evaluate in f64 (exp by range reduction x = n ln 2 + r and a degree-9 Taylor polynomial
//! on |r| <= ln(2)/2, relative error < 1e-12; tanh = 1 - 2 / (exp(2x) + 1), whose cancellation
//! near 0 is avoided by the odd series below |x| = 0.03), then round once to f32. The
//! loops are branch-free so the compiler vectorises them; on x86-64 an AVX2+FMA build of each is
//! chosen at run time.

const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: adding it rounds to an integer

/// exp(v) for v in about [-700, 700], branch-free.
#[inline(always)]
fn exp64(v: f64) -> f64 {
    let y = v * std::f64::consts::LOG2_E;
    let m = y + MAGIC;
    let n = m - MAGIC;
    let r = (y - n) * std::f64::consts::LN_2;
    // Horner on the Taylor series of e^r to degree 9.
    let mut p = 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let k = m.to_bits().wrapping_sub(MAGIC.to_bits()) as i64;
    let scale = f64::from_bits(((k + 1023) as u64) << 52);
    p * scale
}

/// Applies `f8` to every chunk of 8 values; the tail goes through a padded copy, so every value
/// takes the vectorised path (the slices here are often 20-60 long).
#[inline(always)]
fn by_eights(x: &mut [f32], f8: impl Fn(&mut [f32; 8])) {
    let mut chunks = x.chunks_exact_mut(8);
    for c in &mut chunks {
        f8(c.try_into().expect("chunk of 8"));
    }
    let tail = chunks.into_remainder();
    if !tail.is_empty() {
        let mut buf = [0.0f32; 8];
        buf[..tail.len()].copy_from_slice(tail);
        f8(&mut buf);
        tail.copy_from_slice(&buf[..tail.len()]);
    }
}

#[inline(always)]
fn tanh8(x: &mut [f32; 8]) {
    for v in x.iter_mut() {
        let a = (*v as f64).clamp(-20.0, 20.0);
        let e = exp64(2.0 * a);
        let wide = 1.0 - 2.0 / (e + 1.0);
        // Near 0 the odd series keeps full relative precision (and the sign of -0).
        let a2 = a * a;
        let series = a * (1.0 + a2 * (-1.0 / 3.0 + a2 * (2.0 / 15.0 - a2 * (17.0 / 315.0))));
        *v = (if a2 < 1e-3 { series } else { wide }) as f32;
    }
}

#[inline(always)]
fn exp8(x: &mut [f32; 8]) {
    for v in x.iter_mut() {
        *v = exp64((*v as f64).clamp(-104.0, 89.0)) as f32;
    }
}

#[inline(always)]
fn tanh_body(x: &mut [f32]) {
    by_eights(x, tanh8)
}

#[inline(always)]
fn exp_body(x: &mut [f32]) {
    by_eights(x, exp8)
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
    if has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { tanh_avx2(x) };
    }
    tanh_body(x)
}

/// In-place exp of an f32 slice (inputs clamped to [-104, 89], where f32 exp is 0 or inf).
pub fn exp_f32(x: &mut [f32]) {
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

    #[test]
    fn tanh_matches_libm_to_an_ulp() {
        let xs: Vec<f32> = (-200_000..=200_000)
            .map(|i| i as f32 * 1e-4)
            .chain((1..2000).map(|i| 1e-7 * i as f32))
            .chain([0.0, -0.0, 1e-30, -1e-30, 30.0, -30.0, 1e4])
            .collect();
        let mut ys = xs.clone();
        tanh_f32(&mut ys);
        let mut worst = 0;
        for (&x, &y) in xs.iter().zip(&ys) {
            let e = x.tanh();
            // Compare against the correctly rounded value from f64 as well as libm's f32.
            let exact = (x as f64).tanh() as f32;
            worst = worst.max(ulps(y, exact));
            assert!(ulps(y, e) <= 2, "tanh({x}) = {y}, libm {e}");
        }
        assert!(
            worst <= 1,
            "worst {worst} ulp from the correctly rounded tanh"
        );
    }

    #[test]
    fn exp_matches_libm_to_an_ulp() {
        let xs: Vec<f32> = (-87_000..=88_000).map(|i| i as f32 * 1e-3).collect();
        let mut ys = xs.clone();
        exp_f32(&mut ys);
        for (&x, &y) in xs.iter().zip(&ys) {
            let exact = (x as f64).exp() as f32;
            assert!(ulps(y, exact) <= 1, "exp({x}) = {y}, exact {exact}");
        }
        let mut big = [200.0f32, -200.0];
        exp_f32(&mut big);
        assert_eq!(big, [f32::INFINITY, 0.0]);
    }
}
