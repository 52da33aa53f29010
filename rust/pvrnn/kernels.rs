//! Dense kernels on row-major matrices: the three GEMM shapes of the forward and backward passes
//! and the element-wise maps. Batches are stored as rows (one row per sequence and step).

use super::real::Real;

/// Y (m x n) = X (m x k) W^T + beta Y, with W (n x k) row-major: a layer applied to m row vectors.
#[inline]
pub fn xwt<F: Real>(m: usize, k: usize, n: usize, x: &[F], w: &[F], beta: F, y: &mut [F]) {
    assert!(x.len() >= m * k && w.len() >= n * k && y.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    // SAFETY: bounds asserted above; y does not alias x or w (distinct borrows).
    unsafe {
        F::gemm(
            m,
            k,
            n,
            F::one(),
            x.as_ptr(),
            k as isize,
            1,
            w.as_ptr(),
            1,
            k as isize,
            beta,
            y.as_mut_ptr(),
            n as isize,
            1,
        )
    }
}

/// Y (m x n) = X (m x k) W + beta Y, with W (k x n) row-major: the transposed layer (backward).
#[inline]
pub fn xw<F: Real>(m: usize, k: usize, n: usize, x: &[F], w: &[F], beta: F, y: &mut [F]) {
    assert!(x.len() >= m * k && w.len() >= k * n && y.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    // SAFETY: bounds asserted above; y does not alias x or w.
    unsafe {
        F::gemm(
            m,
            k,
            n,
            F::one(),
            x.as_ptr(),
            k as isize,
            1,
            w.as_ptr(),
            n as isize,
            1,
            beta,
            y.as_mut_ptr(),
            n as isize,
            1,
        )
    }
}

/// C (m x n) += A^T B with A (k x m) and B (k x n) row-major: a weight gradient summed over k rows.
#[inline]
pub fn atb_acc<F: Real>(k: usize, m: usize, n: usize, a: &[F], b: &[F], c: &mut [F]) {
    assert!(a.len() >= k * m && b.len() >= k * n && c.len() >= m * n);
    if m == 0 || n == 0 || k == 0 {
        return;
    }
    // SAFETY: bounds asserted above; c does not alias a or b.
    unsafe {
        F::gemm(
            m,
            k,
            n,
            F::one(),
            a.as_ptr(),
            1,
            m as isize,
            b.as_ptr(),
            n as isize,
            1,
            F::one(),
            c.as_mut_ptr(),
            n as isize,
            1,
        )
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
    for v in x {
        *v = v.tanh();
    }
}

/// out = exp(x).
#[inline]
pub fn exp_into<F: Real>(x: &[F], out: &mut [F]) {
    for (o, &v) in out.iter_mut().zip(x) {
        *o = v.exp();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_shapes_agree_with_loops() {
        let (m, k, n) = (3, 4, 2);
        let x: Vec<f64> = (0..m * k).map(|i| i as f64 * 0.5 - 1.0).collect();
        let w: Vec<f64> = (0..n * k).map(|i| (i as f64).sin()).collect();
        let mut y = vec![0.0; m * n];
        xwt(m, k, n, &x, &w, 0.0, &mut y);
        for i in 0..m {
            for j in 0..n {
                let e: f64 = (0..k).map(|p| x[i * k + p] * w[j * k + p]).sum();
                assert!((y[i * n + j] - e).abs() < 1e-12);
            }
        }
        // xw with W (k x n)
        let w2: Vec<f64> = (0..k * n).map(|i| (i as f64).cos()).collect();
        xw(m, k, n, &x, &w2, 0.0, &mut y);
        for i in 0..m {
            for j in 0..n {
                let e: f64 = (0..k).map(|p| x[i * k + p] * w2[p * n + j]).sum();
                assert!((y[i * n + j] - e).abs() < 1e-12);
            }
        }
        // atb: C (k x n) += X^T (k x m)(m x n)... A is (m x k) here: C (k x n) += A^T B, B (m x n)
        let b: Vec<f64> = (0..m * n).map(|i| i as f64).collect();
        let mut c = vec![1.0; k * n];
        atb_acc(m, k, n, &x, &b, &mut c);
        for i in 0..k {
            for j in 0..n {
                let e: f64 = 1.0 + (0..m).map(|p| x[p * k + i] * b[p * n + j]).sum::<f64>();
                assert!((c[i * n + j] - e).abs() < 1e-12);
            }
        }
    }
}
