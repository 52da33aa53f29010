//! Dense kernels on row-major matrices: the three GEMM shapes of the forward and backward passes
//! and the element-wise maps. Batches are stored as rows (one row per sequence and step).

use super::gemm::Strided;
use super::real::Real;

/// Which kernel: measured shape by shape (`cargo run --release --example gemm_shapes`, idle
/// machine): the register-tiled kernel wins every product with row-major X (up to 2.4x at n = 6),
/// the packing GEMM (matrixmultiply) the long weight-gradient reductions with a large output.
///
/// Y (m x n) = X (m x k) W + beta Y with W (k x n) row-major. A layer applied to m row vectors
/// takes its transposed weights here (see [`Arch::transpose_weights`](super::params::Arch)).
#[inline]
pub fn xw<F: Real>(m: usize, k: usize, n: usize, x: &[F], w: &[F], beta: F, y: &mut [F]) {
    xw_ld(m, k, n, x, w, n, beta, y)
}

/// [`xw`] with W's rows `ldw >= n` apart (a padded copy: [`super::padded`]); same bits.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn xw_ld<F: Real>(
    m: usize,
    k: usize,
    n: usize,
    x: &[F],
    w: &[F],
    ldw: usize,
    beta: F,
    y: &mut [F],
) {
    assert!(x.len() >= m * k);
    let x = Strided {
        data: x,
        rs: k,
        cs: 1,
    };
    F::gemm_ld(m, k, n, x, w, ldw, beta, y)
}

/// C (m x n) += A^T B with A (k x m) and B (k x n) row-major: a weight gradient summed over k rows.
#[inline]
pub fn atb_acc<F: Real>(k: usize, m: usize, n: usize, a: &[F], b: &[F], c: &mut [F]) {
    assert!(a.len() >= k * m);
    let x = Strided {
        data: a,
        rs: 1,
        cs: m,
    };
    if m >= 32 && n >= 16 {
        F::gemm_packed(m, k, n, x, b, F::one(), c)
    } else {
        F::gemm(m, k, n, x, b, F::one(), c)
    }
}

/// Adds the column sums of X (rows x n) to `acc` (a bias gradient).
#[inline]
pub fn col_sum_acc<F: Real>(n: usize, x: &[F], acc: &mut [F]) {
    for row in x.chunks_exact(n) {
        for (a, &v) in acc.iter_mut().zip(row) {
            *a += v;
        }
    }
}

/// Adds bias `b` (n) to every row of Y (rows x n).
#[inline]
pub fn add_bias<F: Real>(n: usize, b: &[F], y: &mut [F]) {
    for row in y.chunks_exact_mut(n) {
        for (v, &bb) in row.iter_mut().zip(b) {
            *v += bb;
        }
    }
}

/// Y = b broadcast over rows (Y rows x n).
#[inline]
pub fn set_bias<F: Real>(n: usize, b: &[F], y: &mut [F]) {
    for row in y.chunks_exact_mut(n) {
        row.copy_from_slice(b);
    }
}

/// In-place tanh.
#[inline]
pub fn tanh_inplace<F: Real>(x: &mut [F]) {
    F::tanh_slice(x)
}

/// out = exp(x).
#[inline]
pub fn exp_into<F: Real>(x: &[F], out: &mut [F]) {
    out.copy_from_slice(x);
    F::exp_slice(out)
}

/// out (n x m) = transpose of w (m x n), row-major.
pub fn transpose<F: Real>(m: usize, n: usize, w: &[F], out: &mut [F]) {
    for i in 0..m {
        for j in 0..n {
            out[j * m + i] = w[i * n + j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_shapes_agree_with_loops() {
        let (m, k, n) = (3, 4, 2);
        let x: Vec<f64> = (0..m * k).map(|i| i as f64 * 0.5 - 1.0).collect();
        let w2: Vec<f64> = (0..k * n).map(|i| (i as f64).cos()).collect();
        let mut y = vec![0.0; m * n];
        xw(m, k, n, &x, &w2, 0.0, &mut y);
        for i in 0..m {
            for j in 0..n {
                let e: f64 = (0..k).map(|p| x[i * k + p] * w2[p * n + j]).sum();
                assert!((y[i * n + j] - e).abs() < 1e-12);
            }
        }
        // C (k x n) += A^T B with A (m x k), B (m x n)
        let b: Vec<f64> = (0..m * n).map(|i| i as f64).collect();
        let mut c = vec![1.0; k * n];
        atb_acc(m, k, n, &x, &b, &mut c);
        for i in 0..k {
            for j in 0..n {
                let e: f64 = 1.0 + (0..m).map(|p| x[p * k + i] * b[p * n + j]).sum::<f64>();
                assert!((c[i * n + j] - e).abs() < 1e-12);
            }
        }
        let mut t = vec![0.0; k * m];
        transpose(m, k, &x, &mut t);
        for i in 0..m {
            for j in 0..k {
                assert_eq!(t[j * m + i], x[i * k + j], "({i}, {j})");
            }
        }
    }
}
