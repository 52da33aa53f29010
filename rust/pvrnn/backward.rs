//! Hand-written BPTT of the free energy (spec/model.md "Gradients"): through the softmax output,
//! the leaky integrator (1/tau on every path, the top-down error to layer l+1 included), the
//! reparameterisation (dz/dsigma = eps), the tanh/exp parametrisations of A and of the prior, and
//! the KL's dependence on the prior through d_{t-1} (eqs. 3-7, 11).
//!
//! Layers are processed bottom first: the output's error gives layer 1's dF/dd, each layer's
//! recursion runs backwards in time, and its dF/du through W_top is the error of the layer above.

use super::elementwise::{kl_grads as kl_unit_grads, latent_grads, leaky_step_back};
use std::ops::Range;

use super::fused::Recursion;
use super::gemm::{Strided, KC};
use super::kernels::{atb_acc, col_sum_acc, xw_ld};
use super::objective::{kl_coeff, Objective};
use super::padded::{or_plain, PaddedLayer};
use super::params::Arch;
use super::real::Real;
use super::tape::{LayerTape, Tape};

/// Gradient of `obj` over the tape's last forward pass.
///
/// Writes dF/dA into `g_latent` (layout of [`Arch::latent_slots`]); when `g_w` is given, writes
/// dF/dweights into it (the planning engine skips them). `extra_gx`, when given, is an additional
/// dF/dx on the softmax probabilities (rows x units), e.g. the travel-time cost (eq. 14).
pub fn backward<F: Real>(
    arch: &Arch,
    w: &[F],
    tape: &mut Tape<F>,
    obj: &Objective<F>,
    g_latent: &mut [F],
    mut g_w: Option<&mut [F]>,
    extra_gx: Option<&[F]>,
) {
    if let Some(g) = g_w.as_deref_mut() {
        assert!(!tape.partial, "weight gradients need a full pass");
        g.fill(F::zero());
    }
    output_error(arch, tape, obj, extra_gx);
    let rows = tape.rows();
    let (batch, initial) = (tape.batch, tape.initial);
    {
        let n0 = arch.layers[0].d;
        output_to_d(arch, w, tape);
        let lt0 = &mut tape.layers[0];
        if let Some(g) = g_w.as_deref_mut() {
            atb_acc(
                rows,
                arch.units(),
                n0,
                &tape.go,
                &lt0.d[batch * n0..],
                &mut g[arch.w_out.clone()],
            );
            col_sum_acc(arch.units(), &tape.go, &mut g[arch.b_out.clone()]);
        }
    }
    for l in 0..arch.n_layers() {
        let (lower, upper) = tape.layers.split_at_mut(l + 1);
        let lt = &mut lower[l];
        kl_grads(arch, l, rows, batch, initial, obj.kl_scale, lt);
        if let Some(rw) = obj.row_weight {
            weigh_kl_rows(arch.layers[l].z, rw, lt);
        }
        let pl = tape.padded.as_ref().map(|p| &p.layers[l]);
        prior_error(arch, l, w, pl, rows, batch, lt, g_w.as_deref_mut());
        recursion_back(arch, l, w, pl, tape.steps, batch, lt);
        let above = upper.first_mut();
        layer_input_back(arch, l, w, pl, rows, batch, lt, above, g_w.as_deref_mut());
        let (rmu, rsig) = arch.latent_slots(rows, l);
        let (g_mu, g_sigma) = g_latent[rmu.start..rsig.end].split_at_mut(rmu.len());
        latent_grads(
            &lt.dz,
            &lt.dmu_q,
            &lt.ds_q,
            &lt.mu_q,
            &lt.sigma_q,
            &lt.eps,
            g_mu,
            g_sigma,
        );
    }
}

/// dF/dd of the bottom layer from the output error: go W_out (eq. 6), from zero. With
/// [`Tape::partial`] one product per run of rows ([`Tape::out_groups`]) over its
/// [`reduction`] only: the units outside it have zero error, and skipping multiply-adds of
/// zero leaves every sum as it was.
fn output_to_d<F: Real>(arch: &Arch, w: &[F], tape: &mut Tape<F>) {
    let (rows, units, n0) = (tape.rows(), arch.units(), arch.layers[0].d);
    let padded = tape.padded.as_ref().map(|p| &p.w_out);
    let (w_out, ldw) = or_plain(padded, &w[arch.w_out.clone()], n0);
    let full = [(0..rows, 0..units)];
    let groups = if tape.partial {
        &tape.out_groups[..]
    } else {
        &full[..]
    };
    for (rr, span) in groups {
        let k = reduction(span);
        let go = Strided {
            data: &tape.go[(rr.start * units + k.start).min(tape.go.len())..],
            rs: units,
            cs: 1,
        };
        F::gemm_ld(
            rr.len(),
            k.len(),
            n0,
            go,
            &w_out[(k.start * ldw).min(w_out.len())..],
            ldw,
            F::zero(),
            &mut tape.layers[0].gd[rr.start * n0..rr.end * n0],
        );
    }
}

/// The output units a run's backward product sums over, given the units it computes: those,
/// or when they cross a boundary of the GEMM's reduction chunks ([`KC`]: a long product is
/// summed chunk by chunk) from the start of their first chunk, so the chunks start where the
/// full product's do. Within a chunk, the leading units the full product sums are zero terms:
/// in a product of two rows or more every element is one FMA chain from +0, and
/// fma(0, w, +0) = +0 for finite w, so skipping them leaves each chain as it was. (A product
/// of one row splits k into two chains by parity, which a start at an odd unit would swap;
/// the full pass then has one row too, and the sum of the chains commutes.)
fn reduction(span: &Range<usize>) -> Range<usize> {
    if span.is_empty() || span.start / KC == (span.end - 1) / KC {
        span.clone()
    } else {
        span.start - span.start % KC..span.end
    }
}

/// dF/dlogits: rec_scale * m / units * (x - y) per block, plus the softmax Jacobian of `extra_gx`
/// (with [`Tape::partial`], the blocks of each row's span only, and zeros over the rest of
/// its run's [`reduction`]).
fn output_error<F: Real>(
    arch: &Arch,
    tape: &mut Tape<F>,
    obj: &Objective<F>,
    extra_gx: Option<&[F]>,
) {
    let (rows, units, bins, dims) = (tape.rows(), arch.units(), arch.bins, arch.dims);
    let scale = obj.rec_scale / F::c(units as f64);
    // the runs of rows, as output_to_d takes them
    let full = [(0..rows, 0..units)];
    let groups = if tape.partial {
        &tape.out_groups[..]
    } else {
        &full[..]
    };
    for (rr, group_units) in groups {
        let k = reduction(group_units);
        for r in rr.clone() {
            let span = if tape.partial {
                tape.out_span[r].clone()
            } else {
                0..units
            };
            let row = &mut tape.go[r * units..(r + 1) * units];
            if span.is_empty() {
                row[k.clone()].fill(F::zero());
                continue;
            }
            row[k.start..span.start].fill(F::zero());
            row[span.end..k.end.max(span.end)].fill(F::zero());
            for blk in span.start / bins..span.end / bins {
                let base = r * units + blk * bins;
                let m = obj.mask[r * dims + blk] * scale;
                let x = &tape.x[base..base + bins];
                let go = &mut tape.go[base..base + bins];
                for j in 0..bins {
                    go[j] = m * (x[j] - obj.targets[base + j]);
                }
                if let Some(gx) = extra_gx {
                    let g = &gx[base..base + bins];
                    let dot: F = x.iter().zip(g).map(|(&a, &b)| a * b).sum();
                    for j in 0..bins {
                        go[j] += x[j] * (g[j] - dot);
                    }
                }
            }
        }
    }
}

/// Derivatives of the weighted KL of each row (eq. 11) with respect to the posterior
/// (mu_q, log sigma_q) and the prior's pre-activations (zero on an initial window's first row).
fn kl_grads<F: Real>(
    arch: &Arch,
    l: usize,
    rows: usize,
    batch: usize,
    initial: bool,
    kl_scale: F,
    lt: &mut LayerTape<F>,
) {
    // The coefficient differs only on an initial window's first rows (w1, prior N(0, 1)).
    let z = arch.layers[l].z;
    let first = if initial { batch.min(rows) } else { 0 };
    for (j, fixed) in [(0..first * z, true), (first * z..rows * z, false)] {
        if j.is_empty() {
            continue;
        }
        let c = kl_scale * F::c(kl_coeff(arch, l, j.start / z, batch, initial));
        kl_unit_grads(
            c,
            fixed,
            &lt.mu_q[j.clone()],
            &lt.sigma_q[j.clone()],
            &lt.mu_p[j.clone()],
            &lt.sigma_p[j.clone()],
            &mut lt.dmu_q[j.clone()],
            &mut lt.ds_q[j.clone()],
            &mut lt.dpre_mu[j.clone()],
            &mut lt.dpre_s[j],
        );
    }
}

/// Scales each row's KL derivatives by its row weight (the rows after a sequence's end get 0).
fn weigh_kl_rows<F: Real>(z: usize, row_weight: &[F], lt: &mut LayerTape<F>) {
    for (r, &rw) in row_weight.iter().enumerate() {
        if rw == F::one() {
            continue;
        }
        let j = r * z..(r + 1) * z;
        for g in [
            &mut lt.dmu_q[j.clone()],
            &mut lt.ds_q[j.clone()],
            &mut lt.dpre_mu[j.clone()],
            &mut lt.dpre_s[j.clone()],
        ] {
            // a row left out gets exactly 0 (not 0 x its value, NaN for an infinite one)
            match rw == F::zero() {
                true => g.fill(F::zero()),
                false => g.iter_mut().for_each(|v| *v *= rw),
            }
        }
    }
}

/// The prior's error on d_{t-1} (added to dF/dd of the previous step) and on W_mu, W_sigma.
#[allow(clippy::too_many_arguments)]
fn prior_error<F: Real>(
    arch: &Arch,
    l: usize,
    w: &[F],
    pl: Option<&PaddedLayer<F>>,
    rows: usize,
    batch: usize,
    lt: &mut LayerTape<F>,
    g_w: Option<&mut [F]>,
) {
    let (la, s) = (&arch.layers[l], &arch.slots[l]);
    let (w_mu, ld) = or_plain(pl.map(|p| &p.w_mu), &w[s.w_mu.clone()], la.d);
    xw_ld(
        rows,
        la.z,
        la.d,
        &lt.dpre_mu,
        w_mu,
        ld,
        F::zero(),
        &mut lt.gprev,
    );
    let (w_sigma, ld) = or_plain(pl.map(|p| &p.w_sigma), &w[s.w_sigma.clone()], la.d);
    xw_ld(
        rows,
        la.z,
        la.d,
        &lt.dpre_s,
        w_sigma,
        ld,
        F::one(),
        &mut lt.gprev,
    );
    // Row r's prior reads slot r of d, the state after row r - 1 (gd index r - 1); slot 0 is
    // the frozen start state.
    let n = batch * la.d;
    for (g, &p) in lt.gd[..(rows - batch) * la.d]
        .iter_mut()
        .zip(&lt.gprev[n..])
    {
        *g += p;
    }
    if let Some(g) = g_w {
        atb_acc(rows, la.z, la.d, &lt.dpre_mu, &lt.d, &mut g[s.w_mu.clone()]);
        col_sum_acc(la.z, &lt.dpre_mu, &mut g[s.b_mu.clone()]);
        atb_acc(
            rows,
            la.z,
            la.d,
            &lt.dpre_s,
            &lt.d,
            &mut g[s.w_sigma.clone()],
        );
        col_sum_acc(la.z, &lt.dpre_s, &mut g[s.b_sigma.clone()]);
    }
}

/// Backwards in time through h_t = (1 - 1/tau) h_{t-1} + (1/tau) u_t, d_t = tanh(h_t) (eq. 3):
/// writes du_t = dF/du_t for every row. With `pl`, the W_dd products read its padded copy.
fn recursion_back<F: Real>(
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
    let inv = F::c(1.0 / la.tau);
    let keep = F::one() - inv;
    let (w_dd, ldw) = or_plain(pl.map(|p| &p.w_dd), &w[s.w_dd.clone()], la.d);
    lt.dh_next.fill(F::zero());
    if batch == 1 {
        let r = Recursion {
            n: la.d,
            w: w_dd,
            ldw,
            steps,
            keep,
            inv,
        };
        let inputs = (&lt.gd[..], &lt.d[..]);
        if F::fused_recursion_back(&r, inputs, &mut lt.dh_next, &mut lt.du) {
            return;
        }
    }
    for t in (0..steps).rev() {
        if t + 1 < steps {
            let next = &lt.du[(t + 1) * n..(t + 2) * n];
            xw_ld(batch, la.d, la.d, next, w_dd, ldw, F::zero(), &mut lt.tmp);
        } else {
            lt.tmp.fill(F::zero());
        }
        let d = &lt.d[(t + 1) * n..(t + 2) * n];
        let gd = &lt.gd[t * n..(t + 1) * n];
        let du = &mut lt.du[t * n..(t + 1) * n];
        leaky_step_back(keep, inv, gd, &lt.tmp[..n], d, &mut lt.dh_next[..n], du);
    }
}

/// From du: the weight gradients of W_dd, W_zd, W_top, b_h, dF/dz, and the top-down error of the
/// layer above (its dF/dd, through W_top: the 1/tau is already in du).
#[allow(clippy::too_many_arguments)]
fn layer_input_back<F: Real>(
    arch: &Arch,
    l: usize,
    w: &[F],
    pl: Option<&PaddedLayer<F>>,
    rows: usize,
    batch: usize,
    lt: &mut LayerTape<F>,
    above: Option<&mut LayerTape<F>>,
    g_w: Option<&mut [F]>,
) {
    let (la, s) = (&arch.layers[l], &arch.slots[l]);
    let (w_zd, ld) = or_plain(pl.map(|p| &p.w_zd), &w[s.w_zd.clone()], la.z);
    xw_ld(rows, la.d, la.z, &lt.du, w_zd, ld, F::zero(), &mut lt.dz);
    if let Some(g) = g_w {
        atb_acc(rows, la.d, la.d, &lt.du, &lt.d, &mut g[s.w_dd.clone()]);
        col_sum_acc(la.d, &lt.du, &mut g[s.b_h.clone()]);
        atb_acc(rows, la.d, la.z, &lt.du, &lt.zs, &mut g[s.w_zd.clone()]);
        if let Some(up) = above.as_deref() {
            let da = &up.d[batch * la.d_above..];
            atb_acc(rows, la.d, la.d_above, &lt.du, da, &mut g[s.w_top.clone()]);
        }
    }
    if let Some(up) = above {
        let (w_top, ld) = or_plain(pl.map(|p| &p.w_top), &w[s.w_top.clone()], la.d_above);
        xw_ld(
            rows,
            la.d,
            la.d_above,
            &lt.du,
            w_top,
            ld,
            F::zero(),
            &mut up.gd,
        );
    }
}
