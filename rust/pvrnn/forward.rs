//! The forward pass (paper eqs. 3-7; spec/model.md "Forward step").
//!
//! In posterior mode z comes from A and the noise, so everything but the W_dd recursion is
//! independent of the recursion: each layer (top first) computes W_zd z and W_top d^{l+1} for all
//! rows (one GEMM each), runs the recursion step by step, then the prior of every row as one GEMM.
//! Prior mode (generation from the prior) is sequential in every term.
//!
//! Arithmetic order (so that outputs match the authors' library bit for bit, tests/reference.rs):
//! each product is one FMA chain over k in order starting from zero, the step's input sums as
//! ((W_dd d + W_zd z) + W_top d^{l+1}) + b_h, and h_t = fma(1 - 1/tau, h_{t-1}, input / tau).

use super::elementwise::{kl_terms, leaky_step, posterior_z as posterior_units, Inputs};
use super::fused::Recursion;
use super::kernels::{exp_into, set_bias, tanh_inplace, xw, xw_ld};
use super::padded::{or_plain, PaddedLayer};
use super::params::Arch;
use super::real::Real;
use super::tape::{LayerTape, Tape};

/// Posterior-mode forward pass over the tape's rows from its start state (slot 0).
///
/// `wt` holds the weights transposed ([`Arch::transpose_weights`]); `latent` is the flat A
/// vector of [`Arch::latent_slots`] for `tape.rows()` rows; the noise must already be in
/// `tape.layers[l].eps`.
pub fn forward_posterior<F: Real>(arch: &Arch, wt: &[F], latent: &[F], tape: &mut Tape<F>) {
    let w = wt;
    let (steps, batch, rows) = (tape.steps, tape.batch, tape.rows());
    fill_bias_rows(arch, w, tape);
    for l in (0..arch.n_layers()).rev() {
        let (lower, upper) = tape.layers.split_at_mut(l + 1);
        let lt = &mut lower[l];
        let above = upper.first().map(|u| &u.d[batch * arch.layers[l + 1].d..]);
        let (rmu, rsig) = arch.latent_slots(rows, l);
        posterior_z(&latent[rmu], &latent[rsig.clone()], lt);
        let pl = tape.padded.as_ref().map(|p| &p.layers[l]);
        layer_inputs(arch, l, w, pl, rows, above, lt);
        recursion(arch, l, w, pl, steps, batch, lt);
        prior_rows(arch, l, w, pl, rows, batch, tape.initial, lt);
        kl_rows(arch.layers[l].z, &latent[rsig], lt);
    }
    output(arch, w, tape);
}

/// Prior-mode forward pass (generation from the prior, eq. 4): z = mu_p + sigma_p * eps.
/// `wt` holds the weights transposed ([`Arch::transpose_weights`]).
pub fn forward_prior<F: Real>(arch: &Arch, wt: &[F], tape: &mut Tape<F>) {
    let w = wt;
    let (steps, batch) = (tape.steps, tape.batch);
    fill_bias_rows(arch, w, tape);
    for t in 0..steps {
        for l in (0..arch.n_layers()).rev() {
            let (lower, upper) = tape.layers.split_at_mut(l + 1);
            let lt = &mut lower[l];
            let above = upper.first().map(|u| {
                let n = arch.layers[l + 1].d;
                &u.d[(t + 1) * batch * n..(t + 2) * batch * n]
            });
            prior_step(arch, l, w, t, batch, tape.initial, above, lt);
        }
    }
    for lt in &mut tape.layers {
        lt.kl.fill(F::zero());
    }
    output(arch, w, tape);
}

/// b_h of every layer repeated for each batch row (`LayerTape::bias_rows`), once per pass.
fn fill_bias_rows<F: Real>(arch: &Arch, w: &[F], tape: &mut Tape<F>) {
    for (l, lt) in tape.layers.iter_mut().enumerate() {
        let (la, s) = (&arch.layers[l], &arch.slots[l]);
        set_bias(la.d, &w[s.b_h.clone()], &mut lt.bias_rows);
    }
}

/// mu_q = tanh(A_mu), sigma_q = exp(A_sigma), z = mu_q + sigma_q * eps (eq. 5).
fn posterior_z<F: Real>(a_mu: &[F], a_sigma: &[F], lt: &mut LayerTape<F>) {
    posterior_units(
        a_mu,
        a_sigma,
        &lt.eps,
        &mut lt.mu_q,
        &mut lt.sigma_q,
        &mut lt.zs,
    );
}

/// W_zd z and W_top d^{l+1} for all rows (the same-step top-down input of eq. 3), each from
/// zero.
fn layer_inputs<F: Real>(
    arch: &Arch,
    l: usize,
    w: &[F],
    pl: Option<&PaddedLayer<F>>,
    rows: usize,
    above: Option<&[F]>,
    lt: &mut LayerTape<F>,
) {
    let (la, s) = (&arch.layers[l], &arch.slots[l]);
    let (w_zd_t, ld) = or_plain(pl.map(|p| &p.w_zd_t), &w[s.w_zd.clone()], la.d);
    xw_ld(rows, la.z, la.d, &lt.zs, w_zd_t, ld, F::zero(), &mut lt.pre);
    if let Some(da) = above {
        let (w_top_t, ld) = or_plain(pl.map(|p| &p.w_top_t), &w[s.w_top.clone()], la.d);
        xw_ld(
            rows,
            la.d_above,
            la.d,
            da,
            w_top_t,
            ld,
            F::zero(),
            &mut lt.pre_top,
        );
    }
}

/// h_t = (1 - 1/tau) h_{t-1} + (1/tau)(W_dd d_{t-1} + W_zd z_t + W_top d^{l+1}_t + b_h),
/// d_t = tanh(h_t) (eq. 3). With `pl`, the W_dd^T products read its padded copy.
fn recursion<F: Real>(
    arch: &Arch,
    l: usize,
    w: &[F],
    pl: Option<&PaddedLayer<F>>,
    steps: usize,
    batch: usize,
    lt: &mut LayerTape<F>,
) {
    let (la, s) = (&arch.layers[l], &arch.slots[l]);
    let n = batch * la.d;
    let (w_dd_t, ldw) = or_plain(pl.map(|p| &p.w_dd_t), &w[s.w_dd.clone()], la.d);
    if batch == 1 {
        let inv = F::c(1.0 / la.tau);
        let r = Recursion {
            n: la.d,
            w: w_dd_t,
            ldw,
            steps,
            keep: F::one() - inv,
            inv,
        };
        let inputs = (&lt.pre[..], &lt.pre_top[..], &lt.bias_rows[..]);
        if F::fused_recursion(&r, inputs, &mut lt.h, &mut lt.d) {
            return;
        }
    }
    for t in 0..steps {
        xw_ld(
            batch,
            la.d,
            la.d,
            &lt.d[t * n..(t + 1) * n],
            w_dd_t,
            ldw,
            F::zero(),
            &mut lt.tmp,
        );
        step_state(la.tau, t, n, lt);
    }
}

/// Step t of eq. 3 from the W_dd product in `lt.tmp` and the inputs of row t.
fn step_state<F: Real>(tau: f64, t: usize, n: usize, lt: &mut LayerTape<F>) {
    let inv = F::c(1.0 / tau);
    let keep = F::one() - inv;
    let r = t * n..(t + 1) * n;
    let inp = Inputs {
        u: &lt.tmp[..n],
        zd: &lt.pre[r.clone()],
        top: &lt.pre_top[r],
        b: &lt.bias_rows,
    };
    let d_next = &mut lt.d[(t + 1) * n..];
    let (h_done, h_next) = lt.h.split_at_mut((t + 1) * n);
    leaky_step(
        keep,
        inv,
        &h_done[t * n..],
        inp,
        &mut h_next[..n],
        &mut d_next[..n],
    );
}

/// The prior of every row from d_{t-1} (eq. 4), both halves in one product; row 0 of an
/// initial window is N(0, 1).
#[allow(clippy::too_many_arguments)]
fn prior_rows<F: Real>(
    arch: &Arch,
    l: usize,
    w: &[F],
    pl: Option<&PaddedLayer<F>>,
    rows: usize,
    batch: usize,
    initial: bool,
    lt: &mut LayerTape<F>,
) {
    let la = &arch.layers[l];
    let (wp, bp) = arch.prior_slots_t(l);
    let pre = &mut lt.prior_pre[..rows * 2 * la.z];
    set_bias(2 * la.z, &w[bp], pre);
    let (prior_t, ld) = or_plain(pl.map(|p| &p.prior_t), &w[wp], 2 * la.z);
    xw_ld(rows, la.d, 2 * la.z, &lt.d, prior_t, ld, F::one(), pre);
    split_prior(la.z, pre, &mut lt.mu_p, &mut lt.s_p);
    tanh_inplace(&mut lt.mu_p);
    if initial {
        lt.mu_p[..batch * la.z].fill(F::zero());
        lt.s_p[..batch * la.z].fill(F::zero());
    }
    exp_into(&lt.s_p, &mut lt.sigma_p);
}

/// Splits rows of [mu | log sigma] pre-activations (2z each) into `mu` and `s` (z each). For
/// z <= 8 the rows are fixed-size arrays, so each copy is a few register moves rather than a
/// call to memcpy (of 8-48 bytes, 2 per row and layer: 420 calls a planning iteration).
fn split_prior<F: Real>(z: usize, pre: &[F], mu: &mut [F], s: &mut [F]) {
    match z {
        1 => split_rows::<F, 1>(pre, mu, s),
        2 => split_rows::<F, 2>(pre, mu, s),
        3 => split_rows::<F, 3>(pre, mu, s),
        4 => split_rows::<F, 4>(pre, mu, s),
        5 => split_rows::<F, 5>(pre, mu, s),
        6 => split_rows::<F, 6>(pre, mu, s),
        7 => split_rows::<F, 7>(pre, mu, s),
        8 => split_rows::<F, 8>(pre, mu, s),
        _ => {
            let rows = pre.chunks_exact(2 * z);
            for ((p, m), v) in rows.zip(mu.chunks_exact_mut(z)).zip(s.chunks_exact_mut(z)) {
                m.copy_from_slice(&p[..z]);
                v.copy_from_slice(&p[z..]);
            }
        }
    }
}

/// [`split_prior`] at a fixed z.
#[inline(always)]
fn split_rows<F: Real, const Z: usize>(pre: &[F], mu: &mut [F], s: &mut [F]) {
    let (mu, _) = mu.as_chunks_mut::<Z>();
    let (s, _) = s.as_chunks_mut::<Z>();
    for ((p, m), v) in pre.chunks_exact(2 * Z).zip(mu).zip(s) {
        let (pm, ps) = p.split_at(Z);
        *m = pm.try_into().expect("Z");
        *v = ps.try_into().expect("Z");
    }
}

/// KL[q || p] per row, summed over units (eq. 11); `a_sigma` = log sigma_q.
fn kl_rows<F: Real>(z: usize, a_sigma: &[F], lt: &mut LayerTape<F>) {
    let t = &mut lt.kl_terms[..a_sigma.len()];
    kl_terms(
        &lt.s_p,
        a_sigma,
        &lt.mu_q,
        &lt.mu_p,
        &lt.sigma_q,
        &lt.sigma_p,
        t,
    );
    for (kl, row) in lt.kl.iter_mut().zip(t.chunks_exact(z)) {
        *kl = row.iter().copied().sum();
    }
}

/// One step of one layer in prior mode.
#[allow(clippy::too_many_arguments)]
fn prior_step<F: Real>(
    arch: &Arch,
    l: usize,
    w: &[F],
    t: usize,
    batch: usize,
    initial: bool,
    above: Option<&[F]>,
    lt: &mut LayerTape<F>,
) {
    let (la, s) = (&arch.layers[l], &arch.slots[l]);
    let (nd, nz) = (batch * la.d, batch * la.z);
    let zr = t * nz..(t + 1) * nz;
    let d_prev = &lt.d[t * nd..(t + 1) * nd];
    if t == 0 && initial {
        lt.mu_p[zr.clone()].fill(F::zero());
        lt.s_p[zr.clone()].fill(F::zero());
    } else {
        let (wp, bp) = arch.prior_slots_t(l);
        let pre = &mut lt.prior_pre[2 * t * nz..2 * (t + 1) * nz];
        set_bias(2 * la.z, &w[bp], pre);
        xw(batch, la.d, 2 * la.z, d_prev, &w[wp], F::one(), pre);
        split_prior(la.z, pre, &mut lt.mu_p[zr.clone()], &mut lt.s_p[zr.clone()]);
        tanh_inplace(&mut lt.mu_p[zr.clone()]);
    }
    for j in zr.clone() {
        lt.sigma_p[j] = lt.s_p[j].exp();
        lt.zs[j] = lt.mu_p[j] + lt.sigma_p[j] * lt.eps[j];
    }
    let r = t * nd..(t + 1) * nd;
    xw(
        batch,
        la.z,
        la.d,
        &lt.zs[zr],
        &w[s.w_zd.clone()],
        F::zero(),
        &mut lt.pre[r.clone()],
    );
    if let Some(da) = above {
        xw(
            batch,
            la.d_above,
            la.d,
            da,
            &w[s.w_top.clone()],
            F::zero(),
            &mut lt.pre_top[r],
        );
    }
    let d_prev = &lt.d[t * nd..(t + 1) * nd];
    xw(
        batch,
        la.d,
        la.d,
        d_prev,
        &w[s.w_dd.clone()],
        F::zero(),
        &mut lt.tmp,
    );
    step_state(la.tau, t, nd, lt);
}

/// Output logits o = W_out d^1 + b_out and the softmax per block (eqs. 6-7): for all rows and
/// units, or with [`Tape::partial`] each run of rows ([`Tape::out_groups`]) over its span only,
/// in compact scratch (a column subset of the same product, and blocks that depend on their
/// own logits alone: the same bits in the blocks it computes), its probabilities then copied
/// into `x`.
fn output<F: Real>(arch: &Arch, w: &[F], tape: &mut Tape<F>) {
    let (rows, batch, bins) = (tape.rows(), tape.batch, arch.bins);
    let n0 = arch.layers[0].d;
    let units = arch.units();
    let d1 = &tape.layers[0].d[batch * n0..];
    let b_out = &w[arch.b_out.clone()];
    let padded = tape.padded.as_ref().map(|p| &p.w_out_t);
    let (w_out_t, ldw) = or_plain(padded, &w[arch.w_out.clone()], units);
    if !tape.partial {
        set_bias(units, b_out, &mut tape.logits);
        xw_ld(
            rows,
            n0,
            units,
            d1,
            w_out_t,
            ldw,
            F::one(),
            &mut tape.logits,
        );
        softmax_blocks(bins, units, &tape.logits, &mut tape.x, Some(&mut tape.lse));
        return;
    }
    if tape.out_tmp.len() < rows * units {
        // the first partial pass over this tape: its scratch, once
        tape.out_tmp.resize(rows * units, F::zero());
        tape.out_x.resize(rows * units, F::zero());
    }
    for (rr, span) in tape.out_groups.iter().filter(|(_, s)| !s.is_empty()) {
        let (m, nc) = (rr.len(), span.len());
        let logits = &mut tape.out_tmp[..m * nc];
        let probs = &mut tape.out_x[..m * nc];
        set_bias(nc, &b_out[span.clone()], logits);
        let x = &d1[rr.start * n0..];
        xw_ld(m, n0, nc, x, &w_out_t[span.start..], ldw, F::one(), logits);
        softmax_blocks(bins, nc, logits, probs, None);
        for (r, row) in rr.clone().zip(probs.chunks_exact(nc)) {
            tape.x[r * units + span.start..][..nc].copy_from_slice(row);
        }
    }
}

/// Softmax over each block of `bins` logits of every row of `units`; writes probabilities and,
/// when `lse` is given, each block's log-sum-exp (eq. 7). Each block is shifted by its own
/// maximum before exp, so a block's values depend on its logits alone and its sum is at
/// least 1; the exponentials of all rows are one vectorised pass.
pub fn softmax_blocks<F: Real>(
    bins: usize,
    units: usize,
    logits: &[F],
    x: &mut [F],
    mut lse: Option<&mut [F]>,
) {
    let n = logits.len() / units * units;
    for (b, (ob, pb)) in logits[..n]
        .chunks_exact(bins)
        .zip(x.chunks_exact_mut(bins))
        .enumerate()
    {
        let m = ob.iter().fold(F::neg_infinity(), |a, &v| a.max(v));
        for (pi, &oi) in pb.iter_mut().zip(ob) {
            *pi = oi - m;
        }
        if let Some(l) = lse.as_deref_mut() {
            l[b] = m;
        }
    }
    F::exp_slice(&mut x[..n]);
    for (b, pb) in x[..n].chunks_exact_mut(bins).enumerate() {
        let sum: F = pb.iter().copied().sum();
        let inv = F::one() / sum;
        for pi in pb.iter_mut() {
            *pi *= inv;
        }
        if let Some(l) = lse.as_deref_mut() {
            l[b] += sum.ln();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::softmax_blocks;

    /// Per-block softmax and log-sum-exp in f64, the direct way.
    fn reference(bins: usize, logits: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut x, mut lse) = (Vec::new(), Vec::new());
        for b in logits.chunks_exact(bins) {
            let m = b.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let s: f64 = b.iter().map(|v| (v - m).exp()).sum();
            x.extend(b.iter().map(|v| (v - m).exp() / s));
            lse.push(m + s.ln());
        }
        (x, lse)
    }

    #[test]
    fn blocks_match_the_direct_softmax_even_far_below_the_row_maximum() {
        let (bins, units) = (4, 12);
        // Row 0: ordinary logits; row 1: its last block 200 below the first (it would underflow
        // under a shift by the row's maximum).
        let mut logits: Vec<f64> = (0..units).map(|i| (i as f64 * 0.7).sin() * 3.0).collect();
        logits.extend((0..units).map(|i| if i < 8 { i as f64 } else { -200.0 + i as f64 }));
        let (mut x, mut lse) = (vec![0.0; 2 * units], vec![0.0; 6]);
        softmax_blocks(bins, units, &logits, &mut x, Some(&mut lse));
        let (rx, rl) = reference(bins, &logits);
        for (a, b) in x.iter().zip(&rx).chain(lse.iter().zip(&rl)) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        let (mut xf, mut lf) = (vec![0.0f32; 2 * units], vec![0.0f32; 6]);
        let l32: Vec<f32> = logits.iter().map(|&v| v as f32).collect();
        softmax_blocks(bins, units, &l32, &mut xf, Some(&mut lf));
        for (a, b) in xf.iter().zip(&rx) {
            assert!((*a as f64 - b).abs() < 1e-6, "{a} vs {b}");
        }
        for (a, b) in lf.iter().zip(&rl) {
            assert!((*a as f64 - b).abs() < 1e-4 * (1.0 + b.abs()), "{a} vs {b}");
        }
    }
}
