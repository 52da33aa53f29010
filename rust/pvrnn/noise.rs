//! Standard normal noise in f32 for the reparameterisation z = mu + sigma eps (eq. 5): the
//! Box-Muller transform on pairs of 32-bit uniforms, in branch-free f32 arithmetic that the
//! compiler vectorises 8 lanes wide (an AVX2+FMA build is chosen at run time, as in
//! [`super::fastmath`]).
//!
//! A planning iteration draws a fresh eps for every latent unit of every window row (840 values
//! at Experiment 1's sizes). The ziggurat of `rand_distr` takes one 64-bit draw and a table walk
//! per value (about 4.4 ns here); this takes one 32-bit draw per value from the same generator,
//! filled in bulk, and a vectorised transform. With u1 in (0, 1] on a 2^-24 grid the radius
//! sqrt(-2 ln u1) stops at sqrt(48 ln 2) = 5.77, so |eps| <= 5.77 (a tail of probability 8e-9
//! is cut).

use rand::{Rng, RngExt};

const TWO_POW_M24: f32 = 1.0 / 16_777_216.0;
const LN2: f32 = std::f32::consts::LN_2;
const FRAC_PI_2: f32 = std::f32::consts::FRAC_PI_2;

/// ln x for x in (0, 1] (normal floats): x = m 2^e with m in [sqrt(1/2), sqrt(2)), then
/// ln m = 2 atanh(s), s = (m - 1)/(m + 1), |s| <= 0.172, by its series to s^9 (truncation
/// below 4e-9 relative; the f32 rounding, about 6e-8, dominates).
#[inline(always)]
fn ln_unit(x: f32) -> f32 {
    let bits = x.to_bits();
    // shift m's range so that m >= sqrt(1/2): subtract the bits of sqrt(1/2) before splitting
    let off = bits.wrapping_sub(0x3f35_04f3);
    let e = (off as i32) >> 23;
    let m = f32::from_bits(bits.wrapping_sub((e as u32) << 23));
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let mut p = s2.mul_add(1.0 / 9.0, 1.0 / 7.0);
    p = s2.mul_add(p, 1.0 / 5.0);
    p = s2.mul_add(p, 1.0 / 3.0);
    p = s2.mul_add(p, 1.0);
    (e as f32).mul_add(LN2, 2.0 * s * p)
}

/// (cos, sin) of 2 pi u for u in [0, 1): reduced to r in [-pi/4, pi/4] and a quadrant k, with
/// the Taylor series of sin r to r^9 and cos r to r^10 (truncation errors below 2e-9 and
/// 1.2e-10; the f32 rounding, about 6e-8, dominates).
#[inline(always)]
fn cos_sin_turn(u: f32) -> (f32, f32) {
    let q = 4.0 * u;
    let k = (q + 0.5) as i32; // q + 0.5 >= 0: truncation is floor
    let r = (q - k as f32) * FRAC_PI_2;
    let r2 = r * r;
    let mut s = r2.mul_add(1.0 / 362_880.0, -1.0 / 5_040.0);
    s = r2.mul_add(s, 1.0 / 120.0);
    s = r2.mul_add(s, -1.0 / 6.0);
    let sin = (r * r2).mul_add(s, r);
    let mut c = r2.mul_add(-1.0 / 3_628_800.0, 1.0 / 40_320.0);
    c = r2.mul_add(c, -1.0 / 720.0);
    c = r2.mul_add(c, 1.0 / 24.0);
    c = r2.mul_add(c, -0.5);
    let cos = r2.mul_add(c, 1.0);
    // rotate by k quarter turns (k in 0..=4; 4 is a whole turn)
    let k = k & 3;
    let (c1, s1) = if k & 1 == 1 { (-sin, cos) } else { (cos, sin) };
    if k & 2 == 2 {
        (-c1, -s1)
    } else {
        (c1, s1)
    }
}

/// Two N(0, 1) values from two 32-bit uniforms (Box-Muller).
#[inline(always)]
fn pair(a: u32, b: u32) -> (f32, f32) {
    let u1 = ((a >> 8) as f32 + 1.0) * TWO_POW_M24;
    let u2 = (b >> 8) as f32 * TWO_POW_M24;
    let radius = (-2.0 * ln_unit(u1)).sqrt();
    let (c, s) = cos_sin_turn(u2);
    (radius * c, radius * s)
}

/// `out = scale * z` from the uniforms in `bits` (two per pair of outputs): pair i fills
/// `out[i]` (cosine) and `out[m + i]` (sine), m = half of `out` rounded up, so that every loop
/// runs over contiguous lanes.
#[inline(always)]
fn transform(bits: &[u32], scale: f32, out: &mut [f32]) {
    let m = out.len().div_ceil(2);
    let (a, b) = bits.split_at(m);
    let (lo, hi) = out.split_at_mut(m);
    for (((l, h), &x), &y) in lo.iter_mut().zip(hi.iter_mut()).zip(a).zip(b) {
        let (z0, z1) = pair(x, y);
        *l = scale * z0;
        *h = scale * z1;
    }
    if lo.len() > hi.len() {
        lo[m - 1] = scale * pair(a[m - 1], b[m - 1]).0;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn transform_avx2(bits: &[u32], scale: f32, out: &mut [f32]) {
    transform(bits, scale, out)
}

/// Fills `out` with `scale` times N(0, 1) draws from `rng` (32 bits per value, drawn in bulk
/// into `bits`, which grows as needed).
pub fn fill_normals<R: Rng + ?Sized>(
    rng: &mut R,
    scale: f32,
    out: &mut [f32],
    bits: &mut Vec<u32>,
) {
    let need = out.len().div_ceil(2) * 2;
    bits.resize(need, 0);
    rng.fill(&mut bits[..]);
    #[cfg(target_arch = "x86_64")]
    if super::fastmath::has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { transform_avx2(bits, scale, out) };
    }
    transform(bits, scale, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn ln_and_turns_are_accurate() {
        for i in 1..=100_000u32 {
            let x = i as f32 / 100_000.0;
            let e = (ln_unit(x) as f64 - (x as f64).ln()).abs();
            assert!(e <= 2e-7 * (x as f64).ln().abs().max(1.0), "ln {x}: {e:e}");
            let u = (i - 1) as f32 / 100_000.0;
            let (c, s) = cos_sin_turn(u);
            let t = 2.0 * std::f64::consts::PI * u as f64;
            assert!((c as f64 - t.cos()).abs() < 5e-7, "cos {u}");
            assert!((s as f64 - t.sin()).abs() < 5e-7, "sin {u}");
        }
        assert!((ln_unit(1.0)).abs() < 1e-7 && ln_unit(TWO_POW_M24).is_finite());
    }

    /// The standard normal CDF (Abramowitz-Stegun 7.1.26 erf, error below 1.5e-7).
    fn phi(x: f64) -> f64 {
        let t = 1.0 / (1.0 + 0.327_591_1 * x.abs() / 2f64.sqrt());
        let poly = t
            * (0.254_829_592
                + t * (-0.284_496_736
                    + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
        let erf = 1.0 - poly * (-(x * x) / 2.0).exp();
        0.5 * (1.0 + erf.copysign(x))
    }

    #[test]
    fn draws_are_standard_normal() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut z, mut bits) = (vec![0.0f32; 1_000_001], Vec::new());
        fill_normals(&mut rng, 1.0, &mut z, &mut bits);
        let n = z.len() as f64;
        let mean = z.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = z.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
        let kurt = z.iter().map(|&v| (v as f64 - mean).powi(4)).sum::<f64>() / n / (var * var);
        assert!(
            mean.abs() < 0.004 && (var - 1.0).abs() < 0.005,
            "{mean} {var}"
        );
        assert!((kurt - 3.0).abs() < 0.03, "kurtosis {kurt}");
        let mut s: Vec<f64> = z.iter().map(|&v| v as f64).collect();
        s.sort_by(f64::total_cmp);
        let ks = s
            .iter()
            .enumerate()
            .map(|(i, &v)| {
                (phi(v) - i as f64 / n)
                    .abs()
                    .max((phi(v) - (i + 1) as f64 / n).abs())
            })
            .fold(0.0, f64::max);
        assert!(ks < 0.002, "Kolmogorov-Smirnov distance {ks}");
        let tail = s.iter().filter(|v| v.abs() > 3.0).count() as f64 / n;
        assert!((tail - 0.0027).abs() < 0.0004, "P(|z| > 3) = {tail}");
        // the same stream gives the same values, scaled (an odd count: the last pair's sine
        // is dropped)
        let (mut one, mut half) = (vec![0.0f32; 7], vec![0.0f32; 7]);
        fill_normals(&mut ChaCha8Rng::seed_from_u64(3), 1.0, &mut one, &mut bits);
        fill_normals(&mut ChaCha8Rng::seed_from_u64(3), 0.5, &mut half, &mut bits);
        for (h, v) in half.iter().zip(&one) {
            assert_eq!(*h, 0.5 * v);
        }
        assert!(one.iter().all(|v| v.is_finite() && *v != 0.0));
    }
}
