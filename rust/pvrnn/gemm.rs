//! The one matrix-multiply kernel of the engine: Y (m x n) = X (m x k) W (k x n) + beta Y, with W
//! row-major and X addressed through strides (so X may be a transposed view). The shapes here are
//! skinny (k or n as small as 2) or short (m = 1 for a single planning sample), where general
//! GEMM packing costs more than the arithmetic; instead a tile of 4 x 16 of Y stays in registers
//! across the whole k loop, streaming W's rows from L1/L2 (spec/performance.md "How").

use super::real::Real;

/// X with strides: element (r, j) at `data[r * rs + j * cs]`.
#[derive(Clone, Copy)]
pub struct Strided<'a, F> {
    pub data: &'a [F],
    pub rs: usize,
    pub cs: usize,
}

/// Panics unless X, W and Y hold an (m x k), (k x n) and (m x n) matrix (a bug, not user input).
#[inline]
pub fn check<F>(m: usize, k: usize, n: usize, x: &Strided<F>, w: &[F], y: &[F]) {
    if m > 0 && k > 0 {
        let last = (m - 1) * x.rs + (k - 1) * x.cs;
        assert!(last < x.data.len(), "X too short");
    }
    assert!(w.len() >= k * n && y.len() >= m * n, "W or Y too short");
}

/// Y = X W + beta Y (generic body; see [`gemm_f32`] for the dispatching entry point).
#[inline(always)]
pub fn gemm_body<F: Real>(
    m: usize,
    k: usize,
    n: usize,
    x: Strided<F>,
    w: &[F],
    beta: F,
    y: &mut [F],
) {
    check(m, k, n, &x, w, y);
    // Long reductions (weight gradients sum over all rows) go in chunks of KC rows of W, so
    // that the chunk stays in L1/L2 while every tile of Y passes over it.
    const KC: usize = 256;
    let mut k0 = 0;
    let mut beta = beta;
    loop {
        let kc = KC.min(k - k0);
        let xk = Strided {
            data: &x.data[(k0 * x.cs).min(x.data.len())..],
            ..x
        };
        let wk = &w[k0 * n..];
        let mut r0 = 0;
        while r0 + 4 <= m {
            row_block::<F, 4>(r0, kc, n, xk, wk, beta, y);
            r0 += 4;
        }
        while r0 < m {
            row_block::<F, 1>(r0, kc, n, xk, wk, beta, y);
            r0 += 1;
        }
        k0 += kc;
        beta = F::one();
        if k0 >= k {
            break;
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
    beta: F,
    y: &mut [F],
) {
    let mut c0 = 0;
    while c0 + 16 <= n {
        tile::<F, RB, 16>(r0, c0, k, n, x, w, beta, y);
        c0 += 16;
    }
    while c0 + 4 <= n {
        tile::<F, RB, 4>(r0, c0, k, n, x, w, beta, y);
        c0 += 4;
    }
    while c0 < n {
        tile::<F, RB, 1>(r0, c0, k, n, x, w, beta, y);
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
    beta: F,
    y: &mut [F],
) {
    let mut acc = [[F::zero(); CB]; RB];
    for j in 0..k {
        let wr: &[F; CB] = w[j * n + c0..j * n + c0 + CB].try_into().unwrap();
        for (r, a) in acc.iter_mut().enumerate() {
            // SAFETY: (r0 + r, j) is inside X, checked once in gemm_body.
            let xv = unsafe { *x.data.get_unchecked((r0 + r) * x.rs + j * x.cs) };
            for c in 0..CB {
                a[c] += xv * wr[c];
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

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gemm_avx2(
    m: usize,
    k: usize,
    n: usize,
    x: Strided<f32>,
    w: &[f32],
    beta: f32,
    y: &mut [f32],
) {
    gemm_body(m, k, n, x, w, beta, y)
}

/// Y = X W + beta Y for f32 with the AVX2+FMA build of the kernel when the CPU has it.
pub fn gemm_f32(
    m: usize,
    k: usize,
    n: usize,
    x: Strided<f32>,
    w: &[f32],
    beta: f32,
    y: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if super::fastmath::has_avx2_fma() {
        // SAFETY: the CPU supports AVX2 and FMA (checked above).
        return unsafe { gemm_avx2(m, k, n, x, w, beta, y) };
    }
    gemm_body(m, k, n, x, w, beta, y)
}

#[cfg(test)]
mod tests {
    use super::*;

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
