//! The record of one forward pass over `steps` x `batch` rows, kept for BPTT, and the backward
//! scratch buffers: preallocated once, reused every iteration (no allocation per step).
//!
//! Layout: every per-row quantity is time-major, row r = t * batch + b, and a row of a layer's
//! deterministic state holds d units. `d` and `h` have one extra leading slot: slot 0 is the
//! start state (zeros at t = 1, the saved state of a sliding window otherwise), slot t + 1 the
//! state after step t.

use std::ops::Range;

use rand::Rng;

use super::padded::PaddedWeights;
use super::params::Arch;
use super::real::Real;
use crate::error::{Error, Result};

/// One layer's forward record and backward scratch.
#[derive(Debug, Clone)]
pub struct LayerTape<F> {
    /// d and h, (steps + 1) x batch x d.
    pub d: Vec<F>,
    pub h: Vec<F>,
    /// W_zd z_t and W_top d^{l+1}_t (zero in the top layer), steps x batch x d each: kept apart
    /// so that eq. 3's input sums as ((W_dd d + W_zd z) + W_top d^{l+1}) + b_h, the authors' order.
    pub pre: Vec<F>,
    pub pre_top: Vec<F>,
    /// b_h repeated for each batch row (batch x d).
    pub bias_rows: Vec<F>,
    /// Posterior mean tanh(A_mu), sigma exp(A_sigma), the noise and z (steps x batch x z).
    pub mu_q: Vec<F>,
    pub sigma_q: Vec<F>,
    pub eps: Vec<F>,
    pub zs: Vec<F>,
    /// The prior's pre-activations [mu | log sigma] of each row (rows x 2z, eq. 4).
    pub prior_pre: Vec<F>,
    /// Prior mean, log-sigma and sigma at each step (eq. 4).
    pub mu_p: Vec<F>,
    pub s_p: Vec<F>,
    pub sigma_p: Vec<F>,
    /// KL[q || p] summed over this layer's z units, per row (eq. 11), unweighted.
    pub kl: Vec<F>,
    /// The KL's terms per unit before the row sums (steps x batch x z).
    pub kl_terms: Vec<F>,
    /// Backward: dF/dd of the state after each step (steps x batch x d).
    pub gd: Vec<F>,
    /// Backward: dF/du_t, u = W_dd d_{t-1} + W_zd z_t + W_top d^{l+1}_t + b_h (steps x batch x d).
    pub du: Vec<F>,
    /// Backward: dF/dd_{t-1} through the prior (steps x batch x d).
    pub gprev: Vec<F>,
    /// Backward: prior pre-activation grads and the KL's direct posterior grads (steps x batch x z).
    pub dpre_mu: Vec<F>,
    pub dpre_s: Vec<F>,
    pub dmu_q: Vec<F>,
    pub ds_q: Vec<F>,
    pub dz: Vec<F>,
    /// Scratch of one step's W_dd product (batch x d).
    pub tmp: Vec<F>,
    pub dh_next: Vec<F>,
}

/// The forward record of the whole network.
#[derive(Debug, Clone)]
pub struct Tape<F> {
    pub steps: usize,
    pub batch: usize,
    /// Whether row 0 is the sequence's first step (prior N(0, 1), KL weight w1).
    pub initial: bool,
    /// Whether the passes compute only what the objective's gradient reads: each row's
    /// [`Tape::out_spans`] entry of the output (the softmax forwards, the output error
    /// backwards) and no `lse` (the reconstruction error's value needs it, its gradient does
    /// not). A partial pass writes neither `logits` nor `lse`, and outside the spans `x` and
    /// `go` are stale; weight gradients need a full pass. The planning engine turns it on for
    /// every iteration but a call's scored last one.
    pub partial: bool,
    /// Per row, the output units the objective reads (default all): the planner's rows need
    /// only their masked blocks (and the TTM's marker block). Set by [`Tape::set_out_spans`].
    pub(crate) out_span: Vec<Range<usize>>,
    /// The runs of rows the partial passes' output products take, one product each: (rows,
    /// units), in order (see [`Tape::set_out_spans`]).
    pub(crate) out_groups: Vec<(Range<usize>, Range<usize>)>,
    pub layers: Vec<LayerTape<F>>,
    /// Output logits and softmax probabilities, steps x batch x units (eqs. 6-7).
    pub logits: Vec<F>,
    pub x: Vec<F>,
    /// log-sum-exp of each softmax block, steps x batch x dims.
    pub lse: Vec<F>,
    /// Backward: dF/dlogits.
    pub go: Vec<F>,
    /// Scratch of a partial pass's output for one run of rows, compact over its span: the
    /// logits and their softmax (rows x units at most each). Allocated by the
    /// first partial pass (training tapes, which make none, never hold them).
    pub out_tmp: Vec<F>,
    pub out_x: Vec<F>,
    /// Scratch of the noise's uniform draws ([`Real::fill_normals`]).
    pub noise_bits: Vec<u32>,
    /// Padded copies of the weights for the W_dd and output products
    /// ([`Tape::use_padded_weights`]; `None`: the passes use the weights they are given).
    pub padded: Option<PaddedWeights<F>>,
}

/// The most values one tape may hold: 2^30 (4 GiB in f32). A window or batch beyond it is
/// refused with an error rather than left to abort the process when the allocation fails.
pub const MAX_TAPE_VALUES: f64 = (1u64 << 30) as f64;

/// The values a tape of `steps` x `batch` rows holds ([`Tape::new`]'s buffers), in f64 so
/// that no size overflows.
fn tape_values(arch: &Arch, steps: usize, batch: usize) -> f64 {
    let (steps, batch) = (steps as f64, batch as f64);
    let rows = steps * batch;
    let per_layer: f64 = arch
        .layers
        .iter()
        .map(|la| {
            let (d, z) = (la.d as f64, la.z as f64);
            2.0 * (steps + 1.0) * batch * d + rows * (5.0 * d + 15.0 * z + 1.0) + 3.0 * batch * d
        })
        .sum();
    per_layer + rows * (5.0 * arch.units() as f64 + arch.dims as f64)
}

impl<F: Real> Tape<F> {
    /// [`Tape::new`], refusing a tape of more than [`MAX_TAPE_VALUES`] values (`what` names
    /// the caller's rows in the error, e.g. "window 70 x 16 samples").
    pub fn try_new(arch: &Arch, steps: usize, batch: usize, what: &str) -> Result<Self> {
        Self::check_size(arch, steps, batch, what)?;
        Ok(Self::new(arch, steps, batch))
    }

    /// The check of [`Tape::try_new`] alone.
    pub fn check_size(arch: &Arch, steps: usize, batch: usize, what: &str) -> Result<()> {
        Self::check_size_with(arch, steps, batch, 0.0, what)
    }

    /// [`Tape::check_size`] for a tape and `extra` more values beside it (e.g. per-part
    /// copies of the weights).
    pub fn check_size_with(
        arch: &Arch,
        steps: usize,
        batch: usize,
        extra: f64,
        what: &str,
    ) -> Result<()> {
        let values = tape_values(arch, steps, batch) + extra;
        if values > MAX_TAPE_VALUES {
            return Err(Error::InvalidArgument(format!(
                "{what} needs {:.3e} values of working memory ({:.1} GiB); the limit is {:.0} GiB",
                values,
                values * std::mem::size_of::<F>() as f64 / (1u64 << 30) as f64,
                MAX_TAPE_VALUES * std::mem::size_of::<F>() as f64 / (1u64 << 30) as f64,
            )));
        }
        Ok(())
    }

    /// Allocates a tape for `steps` x `batch` rows.
    pub fn new(arch: &Arch, steps: usize, batch: usize) -> Self {
        let rows = steps * batch;
        let z = |n: usize| vec![F::zero(); n];
        let layers = arch
            .layers
            .iter()
            .map(|la| LayerTape {
                d: z((steps + 1) * batch * la.d),
                h: z((steps + 1) * batch * la.d),
                pre: z(rows * la.d),
                pre_top: z(rows * la.d),
                bias_rows: z(batch * la.d),
                mu_q: z(rows * la.z),
                sigma_q: z(rows * la.z),
                eps: z(rows * la.z),
                zs: z(rows * la.z),
                prior_pre: z(rows * 2 * la.z),
                mu_p: z(rows * la.z),
                s_p: z(rows * la.z),
                sigma_p: z(rows * la.z),
                kl: z(rows),
                kl_terms: z(rows * la.z),
                gd: z(rows * la.d),
                du: z(rows * la.d),
                gprev: z(rows * la.d),
                dpre_mu: z(rows * la.z),
                dpre_s: z(rows * la.z),
                dmu_q: z(rows * la.z),
                ds_q: z(rows * la.z),
                dz: z(rows * la.z),
                tmp: z(batch * la.d),
                dh_next: z(batch * la.d),
            })
            .collect();
        Tape {
            steps,
            batch,
            initial: true,
            partial: false,
            out_span: vec![0..arch.units(); rows],
            out_groups: vec![(0..rows, 0..arch.units())],
            layers,
            logits: z(rows * arch.units()),
            x: z(rows * arch.units()),
            lse: z(rows * arch.dims),
            go: z(rows * arch.units()),
            out_tmp: Vec::new(),
            out_x: Vec::new(),
            noise_bits: Vec::new(),
            padded: None,
        }
    }

    /// Makes the passes over this tape run their products on padded copies of the weights
    /// `w` and their transpose `wt` ([`PaddedWeights`]), which must then be the weights every
    /// pass over it is given (engines, whose weights are frozen; training refreshes them with
    /// [`PaddedWeights::refresh`]). The same results, with fewer loads.
    pub fn use_padded_weights(&mut self, arch: &Arch, w: &[F], wt: &[F]) {
        self.padded = Some(PaddedWeights::new(arch, w, wt));
    }

    /// Rows (steps x batch).
    pub fn rows(&self) -> usize {
        self.steps * self.batch
    }

    /// Draws fresh N(0, 1) noise times `scale` for every unit, step and batch row, layer by
    /// layer ([`Real::fill_normals`]).
    pub fn fill_noise<R: Rng + ?Sized>(&mut self, rng: &mut R, scale: f64) {
        for lt in &mut self.layers {
            F::fill_normals(rng, scale, &mut lt.eps, &mut self.noise_bits);
        }
    }

    /// Sets every row's [`Tape::out_spans`] entry from a (rows x dims) mask: from the row's
    /// first to its last block with a nonzero mask or index `also` (empty when there is none);
    /// and the runs of [`Tape::out_groups`]: consecutive rows of equal spans, no run of one row
    /// unless the tape has one row (a run that would have one row takes a neighbour in, with
    /// the union of their spans: a product of one row rounds differently from one of many,
    /// whose elements are each one FMA chain; see `gemm.rs`).
    pub fn set_out_spans(&mut self, arch: &Arch, mask: &[F], also: Option<usize>) {
        let (dims, bins) = (arch.dims, arch.bins);
        for (r, span) in self.out_span.iter_mut().enumerate() {
            let needed = |k: usize| mask[r * dims + k] != F::zero() || also == Some(k);
            *span = match (
                (0..dims).find(|&k| needed(k)),
                (0..dims).rfind(|&k| needed(k)),
            ) {
                (Some(a), Some(b)) => a * bins..(b + 1) * bins,
                _ => 0..0,
            };
        }
        // a run of one row takes the next row in, whatever its span; a last run of one row
        // joins the run before
        let groups = &mut self.out_groups;
        groups.clear();
        for (r, span) in self.out_span.iter().enumerate() {
            match groups.last_mut() {
                Some((rows, s)) if *s == *span || rows.len() == 1 => {
                    rows.end = r + 1;
                    *s = union(s, span);
                }
                _ => groups.push((r..r + 1, span.clone())),
            }
        }
        if groups.len() > 1 && groups[groups.len() - 1].0.len() == 1 {
            let (rows, span) = groups.pop().expect("two runs");
            let (prev_rows, prev_span) = groups.last_mut().expect("two runs");
            prev_rows.end = rows.end;
            *prev_span = union(prev_span, &span);
        }
    }

    /// The output units each row's objective reads ([`Tape::set_out_spans`]).
    pub fn out_spans(&self) -> &[Range<usize>] {
        &self.out_span
    }

    /// The runs of rows of the partial passes' output products, with the units each computes
    /// (a superset of its rows' spans; [`Tape::set_out_spans`]).
    pub fn out_groups(&self) -> &[(Range<usize>, Range<usize>)] {
        &self.out_groups
    }

    /// Sets every layer's start state (slot 0 of d and h) to zero.
    pub fn clear_start(&mut self, arch: &Arch) {
        for (lt, la) in self.layers.iter_mut().zip(&arch.layers) {
            let n = self.batch * la.d;
            lt.d[..n].fill(F::zero());
            lt.h[..n].fill(F::zero());
        }
    }
}

/// The smallest range holding both (an empty one holds nothing).
fn union(a: &Range<usize>, b: &Range<usize>) -> Range<usize> {
    match (a.is_empty(), b.is_empty()) {
        (true, _) => b.clone(),
        (_, true) => a.clone(),
        _ => a.start.min(b.start)..a.end.max(b.end),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::NetworkConfig;

    #[test]
    fn output_runs_have_two_rows_or_more() {
        let arch = Arch::new(&NetworkConfig::experiment1());
        let (dims, units) = (arch.dims, arch.units());
        // rows 0: all dims; 1-4: dims 2-3; 5: none; 6-7: dims 2-3; 8: dim 0
        let dims_of = |r: usize| -> Vec<usize> {
            match r {
                0 => (0..dims).collect(),
                5 => vec![],
                8 => vec![0],
                _ => vec![2, 3],
            }
        };
        let mask: Vec<f32> = (0..9 * dims)
            .map(|i| f32::from(u8::from(dims_of(i / dims).contains(&(i % dims)))))
            .collect();
        let mut t = Tape::<f32>::new(&arch, 9, 1);
        t.set_out_spans(&arch, &mask, None);
        assert_eq!(t.out_spans()[0], 0..units);
        assert_eq!(t.out_spans()[5], 0..0);
        // spans 0 | 1-4 | 5 | 6-7 | 8: rows 0 and 5 take the next row in, row 8 joins the run
        // before, with the union of the spans
        let want = [(0..2, 0..units), (2..5, 20..40), (5..9, 0..40)];
        assert_eq!(t.out_groups(), &want[..]);
        let mut one = Tape::<f32>::new(&arch, 1, 1);
        one.set_out_spans(&arch, &mask[dims..2 * dims], None);
        assert_eq!(one.out_groups(), &[(0..1, 20..40)][..]);
    }

    #[test]
    fn the_size_estimate_counts_every_buffer() {
        let arch = Arch::new(&NetworkConfig::two_layers([6, 4], [2, 3], 0.01));
        let t = Tape::<f32>::new(&arch, 5, 3);
        // and the partial passes' scratch, allocated by the first of them
        assert!(t.out_tmp.is_empty() && t.out_x.is_empty());
        let mut held =
            t.logits.len() + t.x.len() + t.lse.len() + t.go.len() + 2 * t.rows() * arch.units();
        for lt in &t.layers {
            held += [
                &lt.d,
                &lt.h,
                &lt.pre,
                &lt.pre_top,
                &lt.bias_rows,
                &lt.mu_q,
                &lt.sigma_q,
                &lt.eps,
                &lt.zs,
                &lt.prior_pre,
                &lt.mu_p,
                &lt.s_p,
                &lt.sigma_p,
                &lt.kl,
                &lt.kl_terms,
                &lt.gd,
                &lt.du,
                &lt.gprev,
                &lt.dpre_mu,
                &lt.dpre_s,
                &lt.dmu_q,
                &lt.ds_q,
                &lt.dz,
                &lt.tmp,
                &lt.dh_next,
            ]
            .iter()
            .map(|v| v.len())
            .sum::<usize>();
        }
        assert_eq!(tape_values(&arch, 5, 3), held as f64);
        let err = Tape::<f32>::try_new(&arch, 1 << 28, 16, "window 268435456 x 16 samples");
        assert!(err
            .err()
            .unwrap()
            .to_string()
            .contains("window 268435456 x 16 samples needs"));
    }
}
