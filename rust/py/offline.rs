//! Python's `regress_sequence`: the offline regression of a recorded sequence
//! ([`crate::regress::offline`]).

use pyo3::prelude::*;

use super::convert::{
    dim_list, f64_array, int_arg, nonneg_u64, opt_dim, opt_int_arg, opt_int_list_arg, opt_real_arg,
    opt_real_list_arg, positive, real_arg, shared,
};
use super::errors::{to_py, IntoPy};
use super::interrupt;
use super::network::PyNetwork;
use super::regress::{adam_lr, outcome, result_to_py, signal_poll, PyStepResult};
use crate::error::Error;
use crate::regress::modes::{check_dims, Roles};
use crate::regress::offline;
use crate::regress::RegressConfig;

/// Infers the posterior of a recorded `sequence` (steps, observed dims) in one window covering
/// it, every row observed in `observed_dims` (default: every dim) and no goal: the spec's
/// offline whole-sequence regression (the evidence free energy of eq. 13 over the sequence).
/// Returns one result whose window is the sequence (`past` = steps, so `expected_fe` is 0):
/// `plan` its reconstruction, `expected_goal` the goal read off each row, `goal_x` and
/// `category` at the last row (NaN and None without goal dims). `goal_dims` / `marker_dim`
/// default to Experiment 1's for a 5-dim network (else none: unlike the online modes, an
/// offline regression needs no goal). Releases the GIL; Ctrl-C ends it after the current iteration
/// with KeyboardInterrupt.
#[pyfunction]
#[pyo3(signature = (network, sequence, observed_dims = None, goal_dims = None, marker_dim = None, iterations = 500, lr = 0.04, samples = 1, seed = 0, kappa = None, distal_threshold = 0.5, time_budget = None, calibrated_decode = false, dim_weights = None, prior_init = false, threads = 1))]
#[allow(clippy::too_many_arguments)]
fn regress_sequence(
    py: Python<'_>,
    network: &Bound<'_, PyNetwork>,
    sequence: &Bound<'_, PyAny>,
    #[pyo3(from_py_with = opt_int_list_arg)] observed_dims: Option<Vec<i128>>,
    #[pyo3(from_py_with = opt_int_list_arg)] goal_dims: Option<Vec<i128>>,
    #[pyo3(from_py_with = opt_int_arg)] marker_dim: Option<i128>,
    #[pyo3(from_py_with = int_arg)] iterations: i128,
    #[pyo3(from_py_with = real_arg)] lr: f64,
    #[pyo3(from_py_with = int_arg)] samples: i128,
    #[pyo3(from_py_with = int_arg)] seed: i128,
    #[pyo3(from_py_with = opt_real_arg)] kappa: Option<f64>,
    #[pyo3(from_py_with = real_arg)] distal_threshold: f64,
    #[pyo3(from_py_with = opt_real_arg)] time_budget: Option<f64>,
    calibrated_decode: bool,
    #[pyo3(from_py_with = opt_real_list_arg)] dim_weights: Option<Vec<f64>>,
    prior_init: bool,
    #[pyo3(from_py_with = int_arg)] threads: i128,
) -> PyResult<PyStepResult> {
    let network = shared(network, "Network")?; // the busy message, not PyO3's
    let net = &network.inner;
    let dims = net.arch.dims;
    let observed = dim_list("observed_dims", observed_dims)?.unwrap_or_else(|| (0..dims).collect());
    check_dims("observed_dims", &observed, dims, false).py_err()?;
    let exp1 = dims == 5;
    let goal =
        dim_list("goal_dims", goal_dims)?.unwrap_or_else(|| if exp1 { vec![2, 3] } else { vec![] });
    check_dims("goal_dims", &goal, dims, true).py_err()?;
    let marker_dim = opt_dim("marker_dim", marker_dim)?;
    let marker = marker_dim.or(exp1.then_some(4));
    let (seq, shape) = f64_array(sequence, "sequence", Some(2))?;
    if shape[1] != observed.len() {
        let want = format!("(steps, {})", observed.len());
        return Err(to_py(Error::shape("sequence", want, &shape)));
    }
    net.coding
        .check_table("sequence", &seq, observed.len())
        .py_err()?;
    let rows: Vec<Vec<Option<f64>>> = seq
        .chunks_exact(observed.len())
        .map(|vals| {
            let mut row = vec![None; dims];
            observed
                .iter()
                .zip(vals)
                .for_each(|(&d, &v)| row[d] = Some(v));
            row
        })
        .collect();
    // window and past: regress_sequence sets them to the sequence's length
    let cfg = RegressConfig {
        iterations: positive("iterations", iterations)?,
        adam: adam_lr(lr),
        samples: positive("samples", samples)?,
        seed: nonneg_u64("seed", seed)?,
        kappa,
        marker_dim: marker,
        distal_threshold,
        time_budget,
        calibrated_decode,
        dim_weights,
        prior_init,
        threads: positive("threads", threads)?,
        ..RegressConfig::experiment1()
    };
    interrupt::check_stop()?;
    let (poll, slot) = signal_poll();
    let s = outcome(
        &slot,
        py.detach(|| offline::regress_sequence(net, cfg, &rows, Some(poll))),
    )?;
    let roles = Roles {
        sensory: observed.clone(),
        goal,
        marker,
        inferred_from: observed,
    };
    result_to_py(py, s, &roles)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(regress_sequence, m)?)
}
