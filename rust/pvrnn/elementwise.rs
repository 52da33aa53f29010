//! The element-wise loops of the forward and backward passes, each over whole slices.
//!
//! Written as functions of separate slices so the compiler knows they do not overlap and
//! vectorises them (inlined into their callers, the several-way zips stayed scalar: too many
//! pointers for the run-time overlap checks). On x86-64 each has an AVX2 build chosen at run
//! time (8 lanes). Neither build contracts a * b + c into an FMA on its own; where a loop wants
//! one it says so (`Real::madd`: for f32 an exact fused multiply-add in both builds, so both
//! give the same bits; for f64, used by the gradient checks, a plain a * b + c).

use super::real::Real;

/// Defines `pub fn $name<F: Real>(args)` whose body is compiled twice, portable and AVX2+FMA
/// (8 lanes), and picks by the CPU's features. A function that gives `[len: expr]` gets a third
/// build, AVX-512 (16 lanes), taken when that length is at least [`WIDE512_MIN`]: on short
/// slices (one batch-1 step) it measured no faster. Every lane does the same operations in
/// every build, so all of them give the same bits.
macro_rules! elementwise {
    ($(#[$doc:meta])* pub fn $name:ident<F: Real>($($a:ident: $t:ty),* $(,)?) [len: $len:expr] $body:block) => {
        elementwise!(@emit [$(#[$doc])*] $name ($($a: $t),*) $body {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f,avx2,fma")]
            #[allow(clippy::too_many_arguments)]
            unsafe fn wide512<F: Real>($($a: $t),*) {
                body($($a),*)
            }
            #[cfg(target_arch = "x86_64")]
            if $len >= WIDE512_MIN
                && super::fastmath::has_avx2_fma()
                && crate::pvrnn::gemm::has_avx512()
            {
                // SAFETY: the CPU has AVX-512F, AVX2 and FMA (checked above).
                return unsafe { wide512($($a),*) };
            }
        });
    };
    ($(#[$doc:meta])* pub fn $name:ident<F: Real>($($a:ident: $t:ty),* $(,)?) $body:block) => {
        elementwise!(@emit [$(#[$doc])*] $name ($($a: $t),*) $body {});
    };
    // The function itself; `$first` runs before the 8-lane dispatch (the 16-lane build, if any).
    (@emit [$(#[$doc:meta])*] $name:ident ($($a:ident: $t:ty),*) $body:block { $($first:tt)* }) => {
        $(#[$doc])*
        #[allow(clippy::too_many_arguments)]
        pub fn $name<F: Real>($($a: $t),*) {
            #[inline(always)]
            #[allow(clippy::too_many_arguments)]
            fn body<F: Real>($($a: $t),*) $body
            $($first)*
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2,fma")]
            #[allow(clippy::too_many_arguments)]
            unsafe fn wide<F: Real>($($a: $t),*) {
                body($($a),*)
            }
            #[cfg(target_arch = "x86_64")]
            if super::fastmath::has_avx2_fma() {
                // SAFETY: the CPU has AVX2 and FMA (checked above).
                return unsafe { wide($($a),*) };
            }
            body($($a),*)
        }
    };
}

/// The shortest slice on which an `elementwise!` function with a `len` runs 16 lanes wide.
pub const WIDE512_MIN: usize = 512;

elementwise! {
    /// One step of the leaky integrator of eq. 3: with v = ((u + zd) + top) + b (u = W_dd d_{t-1},
    /// zd = W_zd z_t, top = W_top d^{l+1}_t; summed in the authors' order), h = keep h_prev + inv v
    /// with one rounding (a fused multiply-add), d = tanh h. In blocks of 8, or of 16 where
    /// AVX-512 runs (the last one overlapping the one before when n is not a multiple: the same
    /// values are written twice), so the tanh never runs one lane at a time.
    pub fn leaky_step<F: Real>(keep: F, inv: F, h_prev: &[F], inp: Inputs<'_, F>, h: &mut [F], d: &mut [F]) {
        let n = h.len();
        if n < 8 {
            for i in 0..n {
                let v = F::madd(keep, h_prev[i], inv * (((inp.u[i] + inp.zd[i]) + inp.top[i]) + inp.b[i]));
                h[i] = v;
                d[i] = F::tanh1(v);
            }
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if n >= 16 && crate::pvrnn::gemm::has_avx512() && super::fastmath::has_avx2_fma() {
            // SAFETY: the CPU has AVX-512F, AVX2 and FMA (checked above).
            return unsafe { leaky_step16(keep, inv, h_prev, inp, h, d) };
        }
        leaky_blocks::<F, 8>(keep, inv, h_prev, inp, h, d)
    }
}

/// [`leaky_step`] in blocks of 16 for AVX-512 (n >= 16; the same operations per value, so
/// the same bits as the 8-lane blocks).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn leaky_step16<F: Real>(
    keep: F,
    inv: F,
    h_prev: &[F],
    inp: Inputs<'_, F>,
    h: &mut [F],
    d: &mut [F],
) {
    leaky_blocks::<F, 16>(keep, inv, h_prev, inp, h, d)
}

/// [`leaky_step`] in blocks of N (n >= N; the last block overlaps the one before when n is not
/// a multiple of N: the same values are written twice).
#[inline(always)]
fn leaky_blocks<F: Real, const N: usize>(
    keep: F,
    inv: F,
    h_prev: &[F],
    inp: Inputs<'_, F>,
    h: &mut [F],
    d: &mut [F],
) {
    let n = h.len();
    let starts = (0..n + 1 - N)
        .step_by(N)
        .chain((!n.is_multiple_of(N)).then_some(n - N));
    for i in starts {
        let r = i..i + N;
        leaky_block::<F, N>(
            keep,
            inv,
            &h_prev[r.clone()],
            inp.at(r.clone()),
            &mut h[r.clone()],
            &mut d[r],
        );
    }
}

/// The four inputs of a [`leaky_step`], each one step's (batch x d) slice.
#[derive(Clone, Copy)]
pub struct Inputs<'a, F> {
    pub u: &'a [F],
    pub zd: &'a [F],
    pub top: &'a [F],
    pub b: &'a [F],
}

impl<'a, F> Inputs<'a, F> {
    #[inline(always)]
    fn at(self, r: std::ops::Range<usize>) -> Self {
        Inputs {
            u: &self.u[r.clone()],
            zd: &self.zd[r.clone()],
            top: &self.top[r.clone()],
            b: &self.b[r],
        }
    }
}

/// [`leaky_step`] on N units (8 or 16: one or two vector registers' worth).
#[inline(always)]
fn leaky_block<F: Real, const N: usize>(
    keep: F,
    inv: F,
    hp: &[F],
    inp: Inputs<'_, F>,
    h: &mut [F],
    d: &mut [F],
) {
    let block = |x: &'_ [F]| -> [F; N] { x.try_into().expect("N") };
    let (hp, u, zd, top, b) = (
        block(hp),
        block(inp.u),
        block(inp.zd),
        block(inp.top),
        block(inp.b),
    );
    let (h, d): (&mut [F; N], &mut [F; N]) = (h.try_into().expect("N"), d.try_into().expect("N"));
    for j in 0..N {
        let v = F::madd(keep, hp[j], inv * (((u[j] + zd[j]) + top[j]) + b[j]));
        h[j] = v;
        d[j] = F::tanh1(v);
    }
}

elementwise! {
    /// One step backwards through eq. 3: with g = dF/dd_t from outside the recursion and
    /// u = W_dd^T du_{t+1}, dh = (g + u)(1 - d_t^2) + keep dh_{t+1}; writes dh (into `dh_next`,
    /// for the step before) and du_t = inv dh.
    pub fn leaky_step_back<F: Real>(keep: F, inv: F, g: &[F], u: &[F], d: &[F], dh_next: &mut [F], du: &mut [F]) [len: du.len()] {
        let n = du.len();
        let (g, u, d, dh_next) = (&g[..n], &u[..n], &d[..n], &mut dh_next[..n]);
        for i in 0..n {
            let dh = (g[i] + u[i]) * (F::one() - d[i] * d[i]) + keep * dh_next[i];
            dh_next[i] = dh;
            du[i] = inv * dh;
        }
    }
}

elementwise! {
    /// The posterior of eq. 5 from A: mu = tanh(A_mu), sigma = exp(A_sigma), z = mu + sigma eps.
    pub fn posterior_z<F: Real>(
        a_mu: &[F], a_sigma: &[F], eps: &[F], mu: &mut [F], sigma: &mut [F], z: &mut [F],
    ) [len: z.len()] {
        let n = z.len();
        let (a_mu, a_sigma, eps) = (&a_mu[..n], &a_sigma[..n], &eps[..n]);
        let (mu, sigma) = (&mut mu[..n], &mut sigma[..n]);
        for i in 0..n {
            mu[i] = F::tanh1(a_mu[i]);
            sigma[i] = F::exp1(a_sigma[i]);
            z[i] = mu[i] + sigma[i] * eps[i];
        }
    }
}

elementwise! {
    /// dF/dA through mu_q = tanh(A_mu), sigma_q = exp(A_sigma), z = mu_q + sigma_q eps (eq. 5):
    /// g_mu = (dz + dKL/dmu_q)(1 - mu_q^2), g_sigma = dz sigma_q eps + dKL/dlog sigma_q.
    pub fn latent_grads<F: Real>(
        dz: &[F], dmu_q: &[F], ds_q: &[F], mu_q: &[F], sigma_q: &[F], eps: &[F],
        g_mu: &mut [F], g_sigma: &mut [F],
    ) [len: g_mu.len()] {
        let n = g_mu.len();
        let (dz, dmu_q, ds_q) = (&dz[..n], &dmu_q[..n], &ds_q[..n]);
        let (mu_q, sigma_q, eps, g_sigma) = (&mu_q[..n], &sigma_q[..n], &eps[..n], &mut g_sigma[..n]);
        for i in 0..n {
            let m = mu_q[i];
            g_mu[i] = (dz[i] + dmu_q[i]) * (F::one() - m * m);
            g_sigma[i] = dz[i] * sigma_q[i] * eps[i] + ds_q[i];
        }
    }
}

elementwise! {
    /// Derivatives of c KL[q || p] (eq. 11, per unit) with respect to mu_q, log sigma_q and the
    /// prior's pre-activations (mu_p = tanh(pre_mu), sigma_p = exp(pre_s)); with `fixed_prior`
    /// (N(0, 1) on an initial window's first row) the prior's are zero.
    pub fn kl_grads<F: Real>(
        c: F, fixed_prior: bool,
        mu_q: &[F], sigma_q: &[F], mu_p: &[F], sigma_p: &[F],
        dmu_q: &mut [F], ds_q: &mut [F], dpre_mu: &mut [F], dpre_s: &mut [F],
    ) [len: dmu_q.len()] {
        let n = dmu_q.len();
        let (mu_q, sigma_q, mu_p, sigma_p) = (&mu_q[..n], &sigma_q[..n], &mu_p[..n], &sigma_p[..n]);
        let (ds_q, dpre_mu, dpre_s) = (&mut ds_q[..n], &mut dpre_mu[..n], &mut dpre_s[..n]);
        // One pass; the loop-invariant branch is hoisted by the compiler.
        for i in 0..n {
            let inv_vp = F::one() / (sigma_p[i] * sigma_p[i]);
            let diff = mu_q[i] - mu_p[i];
            let vq = sigma_q[i] * sigma_q[i];
            dmu_q[i] = c * diff * inv_vp;
            ds_q[i] = c * (vq * inv_vp - F::one());
            if !fixed_prior {
                let mp = mu_p[i];
                dpre_mu[i] = -c * diff * inv_vp * (F::one() - mp * mp);
                dpre_s[i] = c * (F::one() - (diff * diff + vq) * inv_vp);
            }
        }
        if fixed_prior {
            dpre_mu.fill(F::zero());
            dpre_s.fill(F::zero());
        }
    }
}

elementwise! {
    /// The KL[q || p] terms of eq. 11 per unit (summed per row by the caller):
    /// log(sigma_p / sigma_q) + (diff^2 + sigma_q^2) / (2 sigma_p^2) - 1/2, with
    /// log sigma_p = s_p and log sigma_q = A_sigma.
    pub fn kl_terms<F: Real>(
        s_p: &[F], a_sigma: &[F], mu_q: &[F], mu_p: &[F], sigma_q: &[F], sigma_p: &[F],
        out: &mut [F],
    ) [len: out.len()] {
        let n = out.len();
        let (s_p, a_sigma, mu_q, mu_p) = (&s_p[..n], &a_sigma[..n], &mu_q[..n], &mu_p[..n]);
        let (sigma_q, sigma_p) = (&sigma_q[..n], &sigma_p[..n]);
        let half = F::c(0.5);
        for i in 0..n {
            let diff = mu_q[i] - mu_p[i];
            let (sq, sp) = (sigma_q[i], sigma_p[i]);
            out[i] = s_p[i] - a_sigma[i] + (diff * diff + sq * sq) / (F::c(2.0) * sp * sp) - half;
        }
    }
}

elementwise! {
    /// The Adam update (bias-corrected: `lr1` = lr / (1 - beta1^t), `c2` = 1 / (1 - beta2^t)):
    /// m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g^2, p -= lr1 m / (sqrt(c2 v) + eps).
    pub fn adam_update<F: Real>(
        b1: F, b2: F, c2: F, lr1: F, eps: F, g: &[F], m: &mut [F], v: &mut [F], p: &mut [F],
    ) [len: p.len()] {
        let n = p.len();
        let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
        let (one_b1, one_b2) = (F::one() - b1, F::one() - b2);
        for i in 0..n {
            m[i] = b1 * m[i] + one_b1 * g[i];
            v[i] = b2 * v[i] + one_b2 * g[i] * g[i];
            p[i] -= lr1 * m[i] / ((v[i] * c2).sqrt() + eps);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values in (-1, 1) that differ from element to element.
    fn vals(n: usize, seed: usize) -> Vec<f32> {
        (0..n)
            .map(|i| (((i * 7919 + seed * 104_729) % 2003) as f32 / 1001.5 - 1.0) * 0.999)
            .collect()
    }

    /// Every function with a `len` gives the same bits in one long call (the 16-lane build
    /// where AVX-512 runs) as in short calls (the 8-lane build).
    #[test]
    fn long_and_short_calls_give_the_same_bits() {
        let n = 4 * WIDE512_MIN + 37;
        let chunks = |f: &mut dyn FnMut(std::ops::Range<usize>)| {
            f(0..n);
            let mut i = 0;
            while i < n {
                let j = (i + 61).min(n);
                f(i..j);
                i = j;
            }
        };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (a, b, c, d) = (vals(n, 1), vals(n, 2), vals(n, 3), vals(n, 4));
        let pos = |v: &[f32]| v.iter().map(|x| x.abs() + 0.05).collect::<Vec<_>>();
        let (pa, pb) = (pos(&a), pos(&b));
        let mut outs: Vec<Vec<Vec<u32>>> = Vec::new();
        chunks(&mut |r| {
            let (mut dh, mut du) = (c[r.clone()].to_vec(), vec![0.0; r.len()]);
            leaky_step_back(
                0.75,
                0.25,
                &a[r.clone()],
                &b[r.clone()],
                &d[r.clone()],
                &mut dh,
                &mut du,
            );
            let (mut mu, mut sg, mut z) =
                (vec![0.0; r.len()], vec![0.0; r.len()], vec![0.0; r.len()]);
            posterior_z(
                &a[r.clone()],
                &b[r.clone()],
                &c[r.clone()],
                &mut mu,
                &mut sg,
                &mut z,
            );
            let (mut gm, mut gs) = (vec![0.0; r.len()], vec![0.0; r.len()]);
            latent_grads(
                &a[r.clone()],
                &b[r.clone()],
                &c[r.clone()],
                &d[r.clone()],
                &pa[r.clone()],
                &b[r.clone()],
                &mut gm,
                &mut gs,
            );
            let mut k = [
                vec![0.0; r.len()],
                vec![0.0; r.len()],
                vec![0.0; r.len()],
                vec![0.0; r.len()],
            ];
            let [k0, k1, k2, k3] = &mut k;
            kl_grads(
                0.5,
                false,
                &a[r.clone()],
                &pa[r.clone()],
                &c[r.clone()],
                &pb[r.clone()],
                k0,
                k1,
                k2,
                k3,
            );
            let mut kt = vec![0.0; r.len()];
            kl_terms(
                &b[r.clone()],
                &c[r.clone()],
                &a[r.clone()],
                &d[r.clone()],
                &pa[r.clone()],
                &pb[r.clone()],
                &mut kt,
            );
            let (mut m, mut v, mut p) = (
                b[r.clone()].to_vec(),
                pa[r.clone()].to_vec(),
                c[r.clone()].to_vec(),
            );
            adam_update(
                0.9,
                0.999,
                1.5,
                0.01,
                1e-4,
                &a[r.clone()],
                &mut m,
                &mut v,
                &mut p,
            );
            let all = [
                dh,
                du,
                mu,
                sg,
                z,
                gm,
                gs,
                k0.clone(),
                k1.clone(),
                k2.clone(),
                k3.clone(),
                kt,
                m,
                v,
                p,
            ];
            if r.len() == n {
                outs.push(all.iter().map(|x| bits(x)).collect());
            } else if outs.len() == 1 {
                outs.push(all.iter().map(|x| bits(x)).collect());
            } else {
                for (o, x) in outs[1].iter_mut().zip(&all) {
                    o.extend(bits(x));
                }
            }
        });
        for (i, (long, short)) in outs[0].iter().zip(&outs[1]).enumerate() {
            assert_eq!(long, short, "output {i}");
        }
    }

    #[test]
    fn leaky_steps_match_the_formulas() {
        for n in [1, 5, 8, 20, 37, 60] {
            leaky_steps_of(n);
        }
    }

    fn leaky_steps_of(n: usize) {
        let v = |s: f32| (0..n).map(|i| (i as f32 * s).sin()).collect::<Vec<f32>>();
        let (hp, u, p, g, d) = (v(0.3), v(0.7), v(1.1), v(0.5), v(0.9));
        let (top, b) = (v(1.3), v(0.1));
        let (mut h, mut dd) = (vec![0.0; n], vec![0.0; n]);
        let inp = Inputs {
            u: &u,
            zd: &p,
            top: &top,
            b: &b,
        };
        leaky_step(0.75, 0.25, &hp, inp, &mut h, &mut dd);
        let (mut dhn, mut du) = (v(0.2), vec![0.0; n]);
        let dhn0 = dhn.clone();
        leaky_step_back(0.75, 0.25, &g, &u, &d, &mut dhn, &mut du);
        for i in 0..n {
            let want = 0.75f32.mul_add(hp[i], 0.25 * (((u[i] + p[i]) + top[i]) + b[i]));
            assert_eq!(h[i], want);
            assert!(
                (dd[i] - want.tanh()).abs() <= 2.6e-7,
                "{} vs {}",
                dd[i],
                want.tanh()
            );
            let dh = (g[i] + u[i]) * (1.0 - d[i] * d[i]) + 0.75 * dhn0[i];
            assert_eq!(dhn[i], dh);
            assert_eq!(du[i], 0.25 * dh);
        }
    }

    #[test]
    fn kl_terms_and_grads_agree_with_a_difference_quotient() {
        // c KL of one unit against its derivative in mu_q, log sigma_q, pre_mu, pre_s (f64).
        let kl = |aq: f64, lq: f64, pm: f64, ps: f64| {
            let mut o = [0.0];
            kl_terms(
                &[ps],
                &[lq],
                &[aq],
                &[pm.tanh()],
                &[lq.exp()],
                &[ps.exp()],
                &mut o,
            );
            o[0]
        };
        let (mq, lq, pm, ps, c): (f64, f64, f64, f64, f64) = (0.3, -0.4, 0.2, 0.1, 1.7);
        let grads = |fixed: bool| {
            let (mut a, mut b, mut cc, mut dd) = ([0.0], [0.0], [0.0], [0.0]);
            let (q, p) = ([lq.exp()], [ps.exp()]);
            kl_grads(
                c,
                fixed,
                &[mq],
                &q,
                &[pm.tanh()],
                &p,
                &mut a,
                &mut b,
                &mut cc,
                &mut dd,
            );
            [a[0], b[0], cc[0], dd[0]]
        };
        let g = grads(false);
        let h = 1e-6;
        let fd = [
            (kl(mq + h, lq, pm, ps) - kl(mq - h, lq, pm, ps)) / (2.0 * h),
            (kl(mq, lq + h, pm, ps) - kl(mq, lq - h, pm, ps)) / (2.0 * h),
            (kl(mq, lq, pm + h, ps) - kl(mq, lq, pm - h, ps)) / (2.0 * h),
            (kl(mq, lq, pm, ps + h) - kl(mq, lq, pm, ps - h)) / (2.0 * h),
        ];
        for (got, want) in g.iter().zip(fd) {
            assert!((got - c * want).abs() < 1e-8, "{got} vs {}", c * want);
        }
        let fixed = grads(true);
        assert_eq!(fixed, [g[0], g[1], 0.0, 0.0]);
    }
}
