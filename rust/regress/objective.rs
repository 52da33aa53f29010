//! The plan objective (spec/planning.md "Objective"; paper eqs. 12-14):
//! F_plan = sum_t m_t rec_t + kappa * sum_t sum_l (c_{l,t} / z_l) KL_{l,t} + k * gamma,
//! summed over the batch's independent samples. Generic over the float so that its gradient
//! with respect to A is checked by finite differences in f64.

use super::distal::{add_ttm_grad, distal_probs, marker_values, ttm_gamma, DISTAL_TEMPERATURE};
use crate::pvrnn::softmax::Coding;
use crate::pvrnn::{backward, energy, Arch, Objective, Real, Tape};

/// The travel-time term k * gamma on the distal marker dimension.
#[derive(Debug, Clone, Copy)]
pub struct Ttm {
    pub k: f64,
    pub marker_dim: usize,
}

/// Everything a planning or inference pass is scored against.
#[derive(Debug, Clone, Copy)]
pub struct PlanObjective<'a, F> {
    /// Masked reconstruction (rec_scale 1) and the complexity with kl_scale = kappa.
    pub obj: Objective<'a, F>,
    pub ttm: Option<Ttm>,
}

/// Per-sample gamma of the tape's last forward pass (0 without TTM); `p` is scratch (steps).
pub fn gammas<F: Real>(
    coding: &Coding,
    tape: &Tape<F>,
    ttm: Option<Ttm>,
    p: &mut [f64],
    m: &mut [f64],
) -> Vec<f64> {
    (0..tape.batch)
        .map(|b| match ttm {
            Some(t) => {
                marker_values(coding, &tape.x, tape.steps, tape.batch, b, t.marker_dim, m);
                distal_probs(m, DISTAL_TEMPERATURE, p);
                ttm_gamma(p)
            }
            None => 0.0,
        })
        .collect()
}

/// F_plan of the tape's last forward pass, summed over samples.
pub fn plan_loss<F: Real>(
    arch: &Arch,
    coding: &Coding,
    tape: &Tape<F>,
    po: &PlanObjective<F>,
) -> f64 {
    let mut p = vec![0.0; tape.steps];
    let mut m = vec![0.0; tape.steps];
    let k = po.ttm.map_or(0.0, |t| t.k);
    energy(arch, tape, &po.obj).total
        + k * gammas(coding, tape, po.ttm, &mut p, &mut m)
            .iter()
            .sum::<f64>()
}

/// dF_plan/dA of the tape's last forward pass into `g_latent` (no weight gradients).
/// `gx`, `p`, `m` are scratch: rows x units, steps, steps.
#[allow(clippy::too_many_arguments)]
pub fn plan_grad<F: Real>(
    arch: &Arch,
    coding: &Coding,
    w: &[F],
    tape: &mut Tape<F>,
    po: &PlanObjective<F>,
    g_latent: &mut [F],
    gx: &mut [F],
    p: &mut [f64],
    m: &mut [f64],
) {
    let extra = match po.ttm {
        Some(t) => {
            gx.fill(F::zero());
            for b in 0..tape.batch {
                marker_values(coding, &tape.x, tape.steps, tape.batch, b, t.marker_dim, m);
                distal_probs(m, DISTAL_TEMPERATURE, p);
                add_ttm_grad(
                    coding,
                    p,
                    t.k,
                    DISTAL_TEMPERATURE,
                    tape.batch,
                    b,
                    t.marker_dim,
                    gx,
                );
            }
            Some(&gx[..])
        }
        None => None,
    };
    backward(arch, w, tape, &po.obj, g_latent, None, extra);
}
