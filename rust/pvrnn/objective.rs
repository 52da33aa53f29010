//! The free energy of a forward pass (paper eqs. 8, 11, 12; spec/model.md "Loss").
//!
//! F = rec_scale * sum_rows rec_row + kl_scale * sum_rows sum_l (c_{l,row} / z_l) KL_{l,row}, with
//! rec_row = (1 / units) sum_dims m_dim sum_bins y log(y / x) and c = w1 on an initial window's
//! first row, w otherwise. Training: rec_scale = kl_scale = 1 / N. Planning: rec_scale = 1,
//! kl_scale = kappa (spec/planning.md).

use super::params::Arch;
use super::real::Real;
use super::tape::Tape;

/// What a forward pass is scored against.
#[derive(Debug, Clone, Copy)]
pub struct Objective<'a, F> {
    /// Softmax targets, rows x units.
    pub targets: &'a [F],
    /// Per raw dim weight (1 observed, 0 free), rows x dims.
    pub mask: &'a [F],
    /// sum_bins y log y of each (row, dim) block (rows x dims), see [`neg_entropy`].
    pub ylogy: &'a [F],
    /// Per row weight of the complexity term (0 on the rows after a sequence's end, see
    /// [`super::data::Dataset::with_lengths`]); `None`: 1 on every row.
    pub row_weight: Option<&'a [F]>,
    pub rec_scale: F,
    pub kl_scale: F,
}

/// The free energy of a pass, split per row and layer (unscaled).
#[derive(Debug, Clone, Default)]
pub struct Energy {
    /// Masked reconstruction per row (already / units).
    pub rec: Vec<f64>,
    /// Meta-prior-weighted KL per layer and row: (c_{l,row} / z_l) KL_{l,row}.
    pub kl_weighted: Vec<Vec<f64>>,
    /// The objective's total with its scales.
    pub total: f64,
}

/// Meta-prior coefficient c_{l,row} / z_l (w1 on the first row of an initial window).
#[inline]
pub fn kl_coeff(arch: &Arch, l: usize, row: usize, batch: usize, initial: bool) -> f64 {
    let la = &arch.layers[l];
    let c = if initial && row < batch {
        arch.w1
    } else {
        la.w
    };
    c / la.z as f64
}

/// `weight * value`, exactly 0 for weight 0 (a row left out, whatever its value, inf too).
#[inline]
pub fn weighted(weight: f64, value: f64) -> f64 {
    if weight == 0.0 {
        0.0
    } else {
        weight * value
    }
}

/// Masked reconstruction KL[y || x] of each row, divided by the softmax units.
pub fn rec_rows<F: Real>(arch: &Arch, tape: &Tape<F>, obj: &Objective<F>, out: &mut [f64]) {
    let (units, bins) = (arch.units(), arch.bins);
    for (r, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for k in 0..arch.dims {
            let m = obj.mask[r * arch.dims + k].f64();
            if m == 0.0 {
                continue;
            }
            let lse = tape.lse[r * arch.dims + k];
            let base = r * units + k * bins;
            let mut cross = F::zero();
            for j in base..base + bins {
                cross += obj.targets[j] * (tape.logits[j] - lse);
            }
            acc += m * (obj.ylogy[r * arch.dims + k] - cross).f64();
        }
        *o = acc / units as f64;
    }
}

/// sum_bins y log y per block of `bins` targets (the constant part of KL[y || x]).
pub fn neg_entropy<F: Real>(bins: usize, targets: &[F]) -> Vec<F> {
    targets
        .chunks_exact(bins)
        .map(|b| {
            b.iter()
                .filter(|y| **y > F::zero())
                .map(|&y| y * y.ln())
                .sum()
        })
        .collect()
}

/// Scores a completed forward pass.
pub fn energy<F: Real>(arch: &Arch, tape: &Tape<F>, obj: &Objective<F>) -> Energy {
    let rows = tape.rows();
    let mut rec = vec![0.0; rows];
    rec_rows(arch, tape, obj, &mut rec);
    let kl_weighted: Vec<Vec<f64>> = (0..arch.n_layers())
        .map(|l| {
            tape.layers[l]
                .kl
                .iter()
                .enumerate()
                .map(|(r, k)| {
                    let c = kl_coeff(arch, l, r, tape.batch, tape.initial);
                    weighted(obj.row_weight.map_or(1.0, |w| w[r].f64()), c * k.f64())
                })
                .collect()
        })
        .collect();
    let total = obj.rec_scale.f64() * rec.iter().sum::<f64>()
        + obj.kl_scale.f64() * kl_weighted.iter().flatten().sum::<f64>();
    Energy {
        rec,
        kl_weighted,
        total,
    }
}
