//! The batch-1 recursions of eq. 3 with the leaky step fused into the lone-row product (f32,
//! AVX2+FMA): each step's W_dd product leaves its sums in registers, and the step's state is
//! computed from them there, instead of a product call writing a scratch row and an
//! element-wise call reading it back. A batch-1 planning iteration makes about 420 such steps.
//!
//! The same operations in the same order as the unfused path ([`super::gemm`]'s lone row, then
//! [`super::elementwise::leaky_step`] or `leaky_step_back`), so the same bits (tested below).
//! Used where the lone rows run on AVX2 (not where the AVX-512 kernel does), for k up to one
//! reduction chunk; `TGLEAN_NO_FUSED=1` turns it off, for comparisons.

/// One layer's recursion: n units over `steps` steps, its W_dd (transposed forwards, plain
/// backwards) with rows `ldw` apart, and the leaky integrator's keep = 1 - 1/tau and inv = 1/tau.
#[derive(Clone, Copy)]
pub struct Recursion<'a, F> {
    pub n: usize,
    pub w: &'a [F],
    pub ldw: usize,
    pub steps: usize,
    pub keep: F,
    pub inv: F,
}

impl<F> Recursion<'_, F> {
    /// Whether the fused kernels run it here, its W long enough (a bug otherwise).
    fn runs(&self) -> bool {
        let (n, ldw) = (self.n, self.ldw);
        if !applies(n) {
            return false;
        }
        assert!(ldw >= n && self.w.len() >= (n - 1) * ldw + n, "W too short");
        true
    }
}

/// Forward, steps 0 .. steps: h_{t+1} = fma(keep, h_t, inv (((W_dd d_t + zd_t) + top_t) + b)),
/// d_{t+1} = tanh h_{t+1} (slots of `h` and `d`; `r.w` is W_dd^T). `inputs`: (zd, top, b).
/// Returns false, doing nothing, where the fused kernel does not apply.
pub fn recursion(
    r: &Recursion<f32>,
    inputs: (&[f32], &[f32], &[f32]),
    h: &mut [f32],
    d: &mut [f32],
) -> bool {
    if !r.runs() {
        return false;
    }
    let (rows, (zd, top, b)) = (r.steps * r.n, inputs);
    assert!(
        zd.len().min(top.len()) >= rows && b.len() >= r.n,
        "inputs too short"
    );
    assert!(h.len().min(d.len()) >= rows + r.n, "state too short");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: AVX2 and FMA are present (`applies`); the lengths are checked above.
    unsafe {
        avx2::forward(r, inputs, h, d);
    }
    true
}

/// Backward, steps steps - 1 .. 0: with u = W_dd du_{t+1} (zero at the last step),
/// dh = (g_t + u)(1 - d_{t+1}^2) + keep dh_next, then dh_next = dh and du_t = inv dh (`r.w` is
/// W_dd; `inputs`: (g, d), d with its start slot). Returns false, doing nothing, where the
/// fused kernel does not apply.
pub fn recursion_back(
    r: &Recursion<f32>,
    inputs: (&[f32], &[f32]),
    dh_next: &mut [f32],
    du: &mut [f32],
) -> bool {
    if !r.runs() {
        return false;
    }
    let (rows, (g, d)) = (r.steps * r.n, inputs);
    assert!(g.len() >= rows && d.len() >= rows + r.n, "inputs too short");
    assert!(
        dh_next.len() >= r.n && du.len() >= rows,
        "outputs too short"
    );
    #[cfg(target_arch = "x86_64")]
    // SAFETY: AVX2 and FMA are present (`applies`); the lengths are checked above.
    unsafe {
        avx2::backward(r, inputs, dh_next, du);
    }
    true
}

/// Whether the fused kernels run for a layer of n units here.
fn applies(n: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::OnceLock;
        static ON: OnceLock<bool> = OnceLock::new();
        let on = *ON.get_or_init(|| {
            super::fastmath::has_avx2_fma()
                && !super::gemm::has_avx512()
                && std::env::var_os("TGLEAN_NO_FUSED").is_none()
        });
        on && (1..=super::gemm::KC).contains(&n)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = n;
        false
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::super::fastmath::tanh8;
    use super::super::gemm::avx2::{lone_row_with, Cols, Finish};
    use super::Recursion;
    use std::arch::x86_64::*;

    /// One forward step's finish: the leaky integrator and tanh on the product's sums.
    struct Leaky {
        keep: __m256,
        inv: __m256,
        h_prev: *const f32,
        zd: *const f32,
        top: *const f32,
        b: *const f32,
        h: *mut f32,
        d: *mut f32,
    }

    impl Finish for Leaky {
        #[inline(always)]
        unsafe fn finish<const NV: usize>(&mut self, cols: Cols, sum: &[__m256; NV]) {
            for (v, &u) in sum.iter().enumerate() {
                let ld = |p: *const f32| cols.load(p, v, NV);
                let x = _mm256_add_ps(
                    _mm256_add_ps(_mm256_add_ps(u, ld(self.zd)), ld(self.top)),
                    ld(self.b),
                );
                let hv = _mm256_fmadd_ps(self.keep, ld(self.h_prev), _mm256_mul_ps(self.inv, x));
                cols.store(self.h, v, NV, hv);
                cols.store(self.d, v, NV, tanh8(hv));
            }
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn forward(
        r: &Recursion<f32>,
        (zd, top, b): (&[f32], &[f32], &[f32]),
        h: &mut [f32],
        d: &mut [f32],
    ) {
        let (n, hp, dp) = (r.n, h.as_mut_ptr(), d.as_mut_ptr());
        for t in 0..r.steps {
            let mut fin = Leaky {
                keep: _mm256_set1_ps(r.keep),
                inv: _mm256_set1_ps(r.inv),
                h_prev: hp.add(t * n),
                zd: zd.as_ptr().add(t * n),
                top: top.as_ptr().add(t * n),
                b: b.as_ptr(),
                h: hp.add((t + 1) * n),
                d: dp.add((t + 1) * n),
            };
            lone_row_with(n, n, dp.add(t * n), r.w, r.ldw, &mut fin);
        }
    }

    /// One backward step's finish: through tanh and the leaky integrator.
    struct LeakyBack {
        keep: __m256,
        inv: __m256,
        g: *const f32,
        d: *const f32,
        dh_next: *mut f32,
        du: *mut f32,
    }

    impl Finish for LeakyBack {
        #[inline(always)]
        unsafe fn finish<const NV: usize>(&mut self, cols: Cols, sum: &[__m256; NV]) {
            let one = _mm256_set1_ps(1.0);
            for (v, &u) in sum.iter().enumerate() {
                let ld = |p: *const f32| cols.load(p, v, NV);
                let d = ld(self.d);
                let dh = _mm256_add_ps(
                    _mm256_mul_ps(
                        _mm256_add_ps(ld(self.g), u),
                        _mm256_sub_ps(one, _mm256_mul_ps(d, d)),
                    ),
                    _mm256_mul_ps(self.keep, ld(self.dh_next)),
                );
                cols.store(self.dh_next, v, NV, dh);
                cols.store(self.du, v, NV, _mm256_mul_ps(self.inv, dh));
            }
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn backward(
        r: &Recursion<f32>,
        (g, d): (&[f32], &[f32]),
        dh_next: &mut [f32],
        du: &mut [f32],
    ) {
        let (n, dup) = (r.n, du.as_mut_ptr());
        for t in (0..r.steps).rev() {
            let mut fin = LeakyBack {
                keep: _mm256_set1_ps(r.keep),
                inv: _mm256_set1_ps(r.inv),
                g: g.as_ptr().add(t * n),
                d: d.as_ptr().add((t + 1) * n),
                dh_next: dh_next.as_mut_ptr(),
                du: dup.add(t * n),
            };
            // the last step has no du_{t+1}: a product over k = 0, whose sums are zero
            let k = if t + 1 < r.steps { n } else { 0 };
            lone_row_with(k, n, dup.add((t + 1) * n), r.w, r.ldw, &mut fin);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::elementwise::{leaky_step, leaky_step_back, Inputs};
    use super::super::gemm::{gemm_f32_ld, Strided};
    use super::*;

    fn values(len: usize, seed: u32, scale: f32) -> Vec<f32> {
        (0..len)
            .map(|i| {
                let v = (i as u32).wrapping_mul(2_654_435_761).wrapping_add(seed) >> 8;
                (v as f32 / (1 << 24) as f32 - 0.5) * scale
            })
            .collect()
    }

    /// The unfused forward: the lone-row product, then the element-wise step.
    fn forward_unfused(
        r: &Recursion<f32>,
        (zd, top, b): (&[f32], &[f32], &[f32]),
        h: &mut [f32],
        d: &mut [f32],
    ) {
        let n = r.n;
        let mut u = vec![0.0; n];
        for t in 0..r.steps {
            let x = Strided {
                data: &d[t * n..(t + 1) * n],
                rs: n,
                cs: 1,
            };
            gemm_f32_ld(1, n, n, x, r.w, r.ldw, 0.0, &mut u);
            let rr = t * n..(t + 1) * n;
            let inp = Inputs {
                u: &u,
                zd: &zd[rr.clone()],
                top: &top[rr],
                b,
            };
            let (done, next) = h.split_at_mut((t + 1) * n);
            let d_next = &mut d[(t + 1) * n..][..n];
            leaky_step(r.keep, r.inv, &done[t * n..], inp, &mut next[..n], d_next);
        }
    }

    #[test]
    fn fused_recursions_give_the_unfused_bits() {
        if !applies(8) {
            // not vacuous in silence: the fused path does not run on this CPU (AVX-512 or no
            // AVX2), so there is nothing to compare
            eprintln!("fused_recursions_give_the_unfused_bits: skipped, the fused path is off on this CPU");
            return;
        }
        let steps = 9;
        for n in [1usize, 5, 8, 20, 33, 40, 41, 60, 67] {
            for ldw in [n, n.next_multiple_of(8) + 8] {
                let w = values(n * ldw, 1, 0.6);
                let (zd, top, b) = (
                    values(steps * n, 2, 1.0),
                    values(steps * n, 3, 1.0),
                    values(n, 4, 0.4),
                );
                let (keep, inv) = (1.0 - 1.0 / 3.0f32, 1.0 / 3.0f32);
                let start = values(n, 5, 2.0);
                let mut h = vec![0.0; (steps + 1) * n];
                h[..n].copy_from_slice(&start);
                let mut d = h.clone();
                d[..n].iter_mut().for_each(|v| *v = v.tanh());
                let (mut h2, mut d2) = (h.clone(), d.clone());
                let r = Recursion {
                    n,
                    w: &w,
                    ldw,
                    steps,
                    keep,
                    inv,
                };
                assert!(recursion(&r, (&zd, &top, &b), &mut h, &mut d));
                forward_unfused(&r, (&zd, &top, &b), &mut h2, &mut d2);
                for (i, (a, e)) in h.iter().zip(&h2).chain(d.iter().zip(&d2)).enumerate() {
                    assert_eq!(a.to_bits(), e.to_bits(), "forward n {n} ldw {ldw} [{i}]");
                }

                let g = values(steps * n, 6, 0.3);
                let (mut dh, mut du) = (vec![0.0; n], vec![0.0; steps * n]);
                assert!(recursion_back(&r, (&g, &d), &mut dh, &mut du));
                let (mut dh2, mut du2, mut u) = (vec![0.0; n], vec![0.0; steps * n], vec![0.0; n]);
                for t in (0..steps).rev() {
                    if t + 1 < steps {
                        let x = Strided {
                            data: &du2[(t + 1) * n..(t + 2) * n],
                            rs: n,
                            cs: 1,
                        };
                        gemm_f32_ld(1, n, n, x, &w, ldw, 0.0, &mut u);
                    } else {
                        u.fill(0.0);
                    }
                    let dt = &d[(t + 1) * n..(t + 2) * n];
                    let gt = &g[t * n..(t + 1) * n];
                    leaky_step_back(
                        keep,
                        inv,
                        gt,
                        &u,
                        dt,
                        &mut dh2,
                        &mut du2[t * n..(t + 1) * n],
                    );
                }
                for (i, (a, e)) in du.iter().zip(&du2).chain(dh.iter().zip(&dh2)).enumerate() {
                    assert_eq!(a.to_bits(), e.to_bits(), "backward n {n} ldw {ldw} [{i}]");
                }
            }
        }
    }
}
