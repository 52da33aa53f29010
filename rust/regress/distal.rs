//! The distal step and the travel-time cost (spec/planning.md "Distal step", "TTM"; paper eq. 14).
//!
//! p_t = softmax over window rows t >= 2 of (marker_t / temperature), marker_t the decoded distal
//! marker; expected distal step = sum_t t p_t. TTM: gamma = sum_t r_t p_t with the ramp
//! r_t = (t - t_first) / (W - 1), added as k * gamma and differentiated exactly back to the
//! softmax output of the marker dimension.

use crate::pvrnn::softmax::Coding;
use crate::pvrnn::Real;

/// Temperature of the distal softmax (the reference's 0.02).
pub const DISTAL_TEMPERATURE: f64 = 0.02;

/// Decoded marker of every row of one sample (rows of the window, batch-interleaved tape).
pub fn marker_values<F: Real>(
    coding: &Coding,
    x: &[F],
    steps: usize,
    batch: usize,
    b: usize,
    marker_dim: usize,
    out: &mut [f64],
) {
    let (units, bins) = (coding.units(), coding.bins);
    let mut block = vec![0.0; bins];
    for (t, o) in out.iter_mut().enumerate().take(steps) {
        let base = (t * batch + b) * units + marker_dim * bins;
        for (v, &xi) in block.iter_mut().zip(&x[base..base + bins]) {
            *v = xi.f64();
        }
        *o = coding.decode_block(&block);
    }
}

/// p_t over rows 1.. of a window (row 0 gets 0), from decoded markers.
pub fn distal_probs(markers: &[f64], temperature: f64, p: &mut [f64]) {
    p[0] = 0.0;
    let m = markers[1..]
        .iter()
        .fold(f64::NEG_INFINITY, |a, &b| a.max(b));
    let mut sum = 0.0;
    for (pi, &mk) in p[1..].iter_mut().zip(&markers[1..]) {
        *pi = ((mk - m) / temperature).exp();
        sum += *pi;
    }
    p[1..].iter_mut().for_each(|v| *v /= sum);
}

/// gamma = sum_t r_t p_t with r_t = t / (W - 1).
pub fn ttm_gamma(p: &[f64]) -> f64 {
    let w = p.len();
    if w < 2 {
        return 0.0;
    }
    p.iter()
        .enumerate()
        .map(|(t, &pt)| pt * t as f64 / (w - 1) as f64)
        .sum()
}

/// Adds d(k * gamma)/dx for one sample to `gx` (rows x units): through the softmax over rows,
/// the 1/temperature scale and the decoding weights of the marker's bins.
#[allow(clippy::too_many_arguments)]
pub fn add_ttm_grad<F: Real>(
    coding: &Coding,
    p: &[f64],
    k: f64,
    temperature: f64,
    batch: usize,
    b: usize,
    marker_dim: usize,
    gx: &mut [F],
) {
    let w = p.len();
    let gamma = ttm_gamma(p);
    let (units, bins) = (coding.units(), coding.bins);
    for (t, &pt) in p.iter().enumerate().skip(1) {
        let r = t as f64 / (w - 1) as f64;
        let dm = k * pt * (r - gamma) / temperature;
        let base = (t * batch + b) * units + marker_dim * bins;
        for i in 0..bins {
            gx[base + i] += F::c(dm * coding.decode_weight(i));
        }
    }
}

/// Expected distal step (1-based window row) and the peak probability.
pub fn expected_step(p: &[f64]) -> (f64, f64) {
    let e = p
        .iter()
        .enumerate()
        .map(|(t, &pt)| (t + 1) as f64 * pt)
        .sum();
    let peak = p.iter().fold(0.0f64, |a, &b| a.max(b));
    (e, peak)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_peak_gives_its_step() {
        let mut m = vec![0.0; 10];
        m[6] = 0.8;
        let mut p = vec![0.0; 10];
        distal_probs(&m, DISTAL_TEMPERATURE, &mut p);
        let (e, peak) = expected_step(&p);
        assert!((e - 7.0).abs() < 1e-6 && peak > 0.99);
        assert!((ttm_gamma(&p) - 6.0 / 9.0).abs() < 1e-6);
        assert_eq!(p[0], 0.0);
    }
}
