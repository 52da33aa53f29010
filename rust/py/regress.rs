//! Python classes of the error-regression engine: `Planner`, `GoalInferencer` and the result of
//! one call, `StepResult`.

use std::sync::{Arc, Mutex};

use numpy::PyArrayDyn;
use pyo3::prelude::*;
use pyo3::types::PyBool;

use super::convert::{
    array_f64, at_least, dim_list, exclusive, f64_array, int_arg, nonneg, nonneg_u64, opt_dim,
    opt_int_arg, opt_int_list_arg, opt_real_arg, opt_real_list_arg, positive, real_arg, shared,
};
use super::errors::{to_py, IntoPy};
use super::interrupt;
use super::network::PyNetwork;
use crate::error::Error;
use crate::pvrnn::adam::AdamConfig;
use crate::regress::modes::{classify, GoalInferencer, ModeStep, Planner, Roles};
use crate::regress::regressor::Poll;
use crate::regress::{Budget, RegressConfig, Regressor};

/// Where a call's Ctrl-C lands: the KeyboardInterrupt that ended it early, raised after it.
pub(super) type Interrupted = Arc<Mutex<Option<PyErr>>>;

/// Makes `engine`'s calls poll for Ctrl-C (about every 0.1 s, on the calling thread; see
/// [`interrupt::pending`]): one then ends after its current iteration, its error kept in the
/// returned slot ([`raise_if_set`]).
fn poll_signals(engine: &mut Regressor) -> Interrupted {
    let (poll, slot) = signal_poll();
    engine.set_poll(Some(poll));
    slot
}

/// A poll for Ctrl-C (see [`poll_signals`]) and the slot it keeps the error in.
pub(super) fn signal_poll() -> (Poll, Interrupted) {
    let slot: Interrupted = Arc::default();
    let set = slot.clone();
    let poll: Poll = Box::new(move || match interrupt::pending() {
        None => false,
        Some(e) => {
            *set.lock().expect("not poisoned") = Some(e);
            true
        }
    });
    (poll, slot)
}

/// Raises the KeyboardInterrupt (or other signal handler's error) that ended the last call.
pub(super) fn raise_if_set(slot: &Interrupted) -> PyResult<()> {
    match slot.lock().expect("not poisoned").take() {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

/// A call's outcome with the interrupt its poll took first: a Ctrl-C taken during the call is
/// raised even when the call then failed (a diverged regression), and never left in the slot
/// to be raised by a later call.
pub(super) fn outcome<T>(slot: &Interrupted, r: crate::error::Result<T>) -> PyResult<T> {
    raise_if_set(slot)?;
    r.py_err()
}

/// One planning or inference call's outcome (arrays are numpy; those of sample `best` unless
/// plural: `plans`, `free_energies`).
#[pyclass(name = "StepResult", module = "tglean_rs._core", get_all)]
pub struct PyStepResult {
    /// Decoded window of sample `best` (W, dims); rows from `past` on are the plan.
    plan: Py<PyArrayDyn<f64>>,
    /// Every sample's decoded window (samples, W, dims). A committed planner (`commit=True`)
    /// optimises only its chosen sample after the first call: then one sample.
    plans: Py<PyArrayDyn<f64>>,
    /// Index of the sample whose plan is returned: the lowest free energy (a committed
    /// planner's first call chooses its sample so; later calls hold only that one, index 0).
    best: usize,
    /// F_plan of sample `best` (eq. 12: evidence + expected FE; with TTM + k gamma, eq. 14).
    free_energy: f64,
    /// F_plan of every sample (samples,).
    free_energies: Py<PyArrayDyn<f64>>,
    /// Evidence FE of sample `best`: the past (observed) rows' reconstruction + complexity.
    evidence_fe: f64,
    /// Expected FE of sample `best`: the future rows' goal reconstruction + complexity.
    expected_fe: f64,
    /// The reconstruction part of `evidence_fe`.
    evidence_rec: f64,
    /// The reconstruction part of `expected_fe`.
    expected_rec: f64,
    /// The per-layer complexity part of `evidence_fe` (layers,).
    evidence_kl: Py<PyArrayDyn<f64>>,
    /// The per-layer complexity part of `expected_fe` (layers,).
    expected_kl: Py<PyArrayDyn<f64>>,
    /// KL[q || N(0, 1)] per layer and window row (layers, W).
    z_info: Py<PyArrayDyn<f64>>,
    /// Distal probability per window row (W,), None without a marker dim.
    distal_p: Option<Py<PyArrayDyn<f64>>>,
    /// The accepted distal-step estimate (1-based global step), or None.
    distal_step: Option<f64>,
    /// Whether the stop rule fires: the current step has reached the distal step.
    stop: bool,
    /// TTM gamma of sample `best` (0 with TTM off).
    gamma: f64,
    /// Expected goal per window row (W, goal dims).
    expected_goal: Py<PyArrayDyn<f64>>,
    /// The expected goal x at the current row (Experiment 1's goal layout).
    goal_x: f64,
    /// The expected category at the current row: "reach", "cw" or "ccw".
    category: Option<String>,
    /// The soft assignment of the expected category value to `category` (0-1).
    category_confidence: f64,
    /// The soft assignment to (reach, cw, ccw).
    category_probs: Option<Py<PyArrayDyn<f64>>>,
    /// The sensory prediction of the next step (the motor target; from the smoothed rows when
    /// plan smoothing is on), or None at the window's end.
    next_sensory: Option<Py<PyArrayDyn<f64>>>,
    /// With plan smoothing on: the blended next rows (up to 5, dims), else None.
    smoothed: Option<Py<PyArrayDyn<f64>>>,
    /// Optimisation iterations this call ran (fewer than asked when the time budget ran out).
    iterations: usize,
    /// Global index (0-based) of the window's first row.
    window_start: usize,
    /// Observed rows at the front of the window.
    past: usize,
    /// Observations so far: the current row's 1-based global step.
    current: usize,
}

#[pymethods]
impl PyStepResult {
    fn __repr__(&self) -> String {
        let category = self
            .category
            .as_deref()
            .map_or("None".into(), |c| format!("'{c}'"));
        let distal = self
            .distal_step
            .map_or("None".into(), |d| format!("{d:.2}"));
        format!(
            "StepResult(current={}, category={category}, goal_x={:.4}, distal_step={distal}, free_energy={:.4e})",
            self.current, self.goal_x, self.free_energy
        )
    }
}

pub(super) fn result_to_py(py: Python<'_>, s: ModeStep, roles: &Roles) -> PyResult<PyStepResult> {
    let r = &s.result;
    let (w, dims, nl, b) = (r.window, r.dims, r.layers, r.best);
    let plan: Vec<f64> = r.plan[b * w * dims..(b + 1) * w * dims].to_vec();
    let row = |t: usize, d: usize| plan[t * dims + d];
    let cur = r.past.saturating_sub(1);
    let expected_goal: Vec<f64> = (0..w)
        .flat_map(|t| roles.goal.iter().map(move |&d| (t, d)))
        .map(|(t, d)| row(t, d))
        .collect();
    let (goal_x, category, conf, probs) =
        goal_reading(py, &plan[cur * dims..(cur + 1) * dims], roles)?;
    let next_sensory = next_sensory(py, &s, &plan, roles)?;
    let smoothed = match &s.smoothed {
        Some(sm) => Some(array_f64(py, sm.clone(), &[sm.len() / dims, dims])?.unbind()),
        None => None,
    };
    let ekl = r.evidence_kl[b * nl..(b + 1) * nl].to_vec();
    let xkl = r.expected_kl[b * nl..(b + 1) * nl].to_vec();
    Ok(PyStepResult {
        plans: array_f64(py, r.plan.clone(), &[r.samples, w, dims])?.unbind(),
        plan: array_f64(py, plan.clone(), &[w, dims])?.unbind(),
        best: b,
        free_energy: r.free_energy[b],
        free_energies: array_f64(py, r.free_energy.clone(), &[r.samples])?.unbind(),
        evidence_fe: r.evidence_rec[b] + ekl.iter().sum::<f64>(),
        expected_fe: r.expected_rec[b] + xkl.iter().sum::<f64>(),
        evidence_rec: r.evidence_rec[b],
        expected_rec: r.expected_rec[b],
        evidence_kl: array_f64(py, ekl, &[nl])?.unbind(),
        expected_kl: array_f64(py, xkl, &[nl])?.unbind(),
        z_info: array_f64(
            py,
            r.z_info[b * nl * w..(b + 1) * nl * w].to_vec(),
            &[nl, w],
        )?
        .unbind(),
        distal_p: if r.distal_p.is_empty() {
            None
        } else {
            Some(array_f64(py, r.distal_p[b * w..(b + 1) * w].to_vec(), &[w])?.unbind())
        },
        distal_step: s.distal_step,
        stop: s.stop,
        gamma: r.gamma[b],
        expected_goal: array_f64(py, expected_goal, &[w, roles.goal.len()])?.unbind(),
        goal_x,
        category,
        category_confidence: conf,
        category_probs: probs,
        next_sensory,
        smoothed,
        iterations: r.iterations,
        window_start: r.window_start,
        past: r.past,
        current: s.current,
    })
}

/// Goal x, category, its confidence, and the three soft assignments.
type GoalReading = (f64, Option<String>, f64, Option<Py<PyArrayDyn<f64>>>);

/// The expected goal at the current row `cur_row` (decoded dims): goal x, and with a category
/// dim the nearest category, its confidence and the three soft assignments.
fn goal_reading(py: Python<'_>, cur_row: &[f64], roles: &Roles) -> PyResult<GoalReading> {
    Ok(match roles.goal.as_slice() {
        [gx, gc] => {
            let (name, p) = classify(cur_row[*gc]);
            let i = crate::regress::modes::CATEGORIES
                .iter()
                .position(|c| c.0 == name)
                .unwrap_or(0);
            (
                cur_row[*gx],
                Some(name.to_string()),
                p[i],
                Some(array_f64(py, p.to_vec(), &[3])?.unbind()),
            )
        }
        [gx, ..] => (cur_row[*gx], None, f64::NAN, None),
        [] => (f64::NAN, None, f64::NAN, None),
    })
}

/// The sensory dims of the next row: the smoothed plan's first row with smoothing on (None
/// when the smoothed rows hold less than one row), else the best plan's first future row (None
/// when the window has no future row).
fn next_sensory(
    py: Python<'_>,
    s: &ModeStep,
    plan: &[f64],
    roles: &Roles,
) -> PyResult<Option<Py<PyArrayDyn<f64>>>> {
    let (w, dims, past) = (s.result.window, s.result.dims, s.result.past);
    let next_row: Option<&[f64]> = match &s.smoothed {
        Some(sm) if sm.len() >= dims => Some(&sm[..dims]),
        Some(_) => None,
        None => (past < w).then(|| &plan[past * dims..(past + 1) * dims]),
    };
    next_row
        .map(|nr| {
            let v = roles.sensory.iter().map(|&d| nr[d]).collect();
            Ok(array_f64(py, v, &[roles.sensory.len()])?.unbind())
        })
        .transpose()
}

/// Adam's settings with the learning rate `lr` (eps 1e-4: the reference's).
pub(super) fn adam_lr(lr: f64) -> AdamConfig {
    AdamConfig {
        lr,
        ..AdamConfig::default()
    }
}

/// The dims' roles; `sensory_arg` names the caller's argument for the sensory dims in the
/// error for a network without Experiment 1's layout.
fn roles_for(
    net: &PyNetwork,
    sensory_arg: &str,
    sensory: Option<Vec<usize>>,
    goal: Option<Vec<usize>>,
    marker: Option<usize>,
    observed: Option<Vec<usize>>,
) -> PyResult<Roles> {
    let dims = net.inner.arch.dims;
    let base = match dims {
        5 => Roles::experiment1(),
        _ if sensory.is_none() || goal.is_none() => {
            return Err(to_py(Error::InvalidArgument(format!(
                "a {dims}-dim network needs {sensory_arg} and goal_dims (the defaults are Experiment 1's 5-dim layout)"
            ))))
        }
        _ => Roles { sensory: vec![], goal: vec![], marker: None, inferred_from: vec![] },
    };
    let sensory = sensory.unwrap_or(base.sensory);
    let inferred_from = observed.unwrap_or_else(|| sensory.clone());
    let roles = Roles {
        sensory,
        goal: goal.unwrap_or(base.goal),
        marker: marker.or(base.marker),
        inferred_from,
    };
    roles.check_overlap(sensory_arg).py_err()?;
    Ok(roles)
}

/// Online goal-directed planning (paper Sec. 3.3) over a trained network. `prior_init`: start
/// an episode's posterior on a path of the network's prior instead of N(0, 1) (A = 0).
/// `threads`: how many threads the parts of a batch of more than 16 samples run on (the results
/// do not depend on it). `commit` (default True): with several samples, execute throughout the
/// sample that was best at the first call after construction or `reset`, and optimise only it
/// from the second call (so B samples cost B only in the first call; False: every call
/// optimises all and returns its own best). `ttm` > 0 (eq. 14) is for plan generation, as in
/// Experiment 1D: executed in the closed loop, its plans fire the stop rule early (the distal
/// marker moves ahead of the arrival), so run such episodes with `run_episode(..., stop=False)`.
/// A planner holds a copy of the network's weights taken when it is built (train further, then
/// build a new one), and only the window's observed rows (it can run without end).
#[pyclass(name = "Planner", module = "tglean_rs._core")]
pub struct PyPlanner {
    inner: Planner,
    interrupted: Interrupted,
}

#[pymethods]
impl PyPlanner {
    #[new]
    #[pyo3(signature = (network, window = 70, iterations = 500, lr = 0.04, samples = 1, ttm = 0.0, seed = 0, kappa = None, distal_threshold = 0.5, sensory_dims = None, goal_dims = None, marker_dim = None, smooth = false, time_budget = None, calibrated_decode = false, dim_weights = None, prior_init = false, threads = 1, commit = true))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        network: &Bound<'_, PyNetwork>,
        #[pyo3(from_py_with = int_arg)] window: i128,
        #[pyo3(from_py_with = int_arg)] iterations: i128,
        #[pyo3(from_py_with = real_arg)] lr: f64,
        #[pyo3(from_py_with = int_arg)] samples: i128,
        #[pyo3(from_py_with = real_arg)] ttm: f64,
        #[pyo3(from_py_with = int_arg)] seed: i128,
        #[pyo3(from_py_with = opt_real_arg)] kappa: Option<f64>,
        #[pyo3(from_py_with = real_arg)] distal_threshold: f64,
        #[pyo3(from_py_with = opt_int_list_arg)] sensory_dims: Option<Vec<i128>>,
        #[pyo3(from_py_with = opt_int_list_arg)] goal_dims: Option<Vec<i128>>,
        #[pyo3(from_py_with = opt_int_arg)] marker_dim: Option<i128>,
        smooth: bool,
        #[pyo3(from_py_with = opt_real_arg)] time_budget: Option<f64>,
        calibrated_decode: bool,
        #[pyo3(from_py_with = opt_real_list_arg)] dim_weights: Option<Vec<f64>>,
        prior_init: bool,
        #[pyo3(from_py_with = int_arg)] threads: i128,
        commit: bool,
    ) -> PyResult<Self> {
        let network = shared(network, "Network")?; // the busy message, not PyO3's
        let window = at_least("window", window, 2)?;
        let iterations = positive("iterations", iterations)?;
        let samples = positive("samples", samples)?;
        let seed = nonneg_u64("seed", seed)?;
        let threads = positive("threads", threads)?;
        let sensory_dims = dim_list("sensory_dims", sensory_dims)?;
        let goal_dims = dim_list("goal_dims", goal_dims)?;
        let marker_dim = opt_dim("marker_dim", marker_dim)?;
        let roles = roles_for(
            &network,
            "sensory_dims",
            sensory_dims,
            goal_dims,
            marker_dim,
            None,
        )?;
        // the rest (no restarts, the marker from the roles) as the engine's defaults
        let cfg = RegressConfig {
            window,
            iterations,
            adam: adam_lr(lr),
            samples,
            ttm,
            seed,
            kappa,
            distal_threshold,
            time_budget,
            calibrated_decode,
            dim_weights,
            prior_init,
            threads,
            ..RegressConfig::experiment1()
        };
        let mut inner = Planner::new(&network.inner, cfg, roles)
            .py_err()?
            .with_smoothing(smooth)
            .with_commitment(commit);
        let interrupted = poll_signals(&mut inner.engine);
        Ok(Self { inner, interrupted })
    }

    /// Appends `observation` (the sensory dims) and plans toward `goal` (the goal dims, e.g.
    /// (goal x, category) in Experiment 1). `iterations` / `time_budget` (seconds) override the
    /// planner's for this call. Releases the GIL while it optimises; Ctrl-C (on the main thread;
    /// elsewhere `_core._request_stop`) ends the call after its current iteration (within about
    /// 0.1 s) with KeyboardInterrupt.
    /// The planner has then taken the observation and kept the partly optimised window (a
    /// committed planner its choice among the samples so far): `reset()` to start over.
    /// A sample whose posterior diverges (a step size or TTM weight too large) starts the next
    /// call from A = 0; when every sample diverges the call raises NonFiniteError.
    #[pyo3(signature = (observation, goal, iterations = None, time_budget = None))]
    fn step(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        observation: &Bound<'_, PyAny>,
        goal: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = opt_int_arg)] iterations: Option<i128>,
        #[pyo3(from_py_with = opt_real_arg)] time_budget: Option<f64>,
    ) -> PyResult<PyStepResult> {
        let mut guard = exclusive(slf, "Planner")?;
        let this = &mut *guard;
        let iterations = iterations.map(|v| positive("iterations", v)).transpose()?;
        interrupt::check_stop()?; // before the observation is taken
        let (obs, _) = f64_array(observation, "observation", Some(1))?;
        let (g, _) = f64_array(goal, "goal", Some(1))?;
        let budget = Budget {
            iterations,
            time: time_budget,
        };
        let inner = &mut this.inner;
        let s = outcome(
            &this.interrupted,
            py.detach(|| inner.step_with(&obs, &g, budget)),
        )?;
        result_to_py(py, s, &this.inner.roles)
    }

    /// Starts a new episode (empty window, A = 0, the seed's noise, every sample again).
    fn reset(slf: &Bound<'_, Self>) -> PyResult<()> {
        exclusive(slf, "Planner")?.inner.reset();
        Ok(())
    }

    /// The raw dims an observation gives, in its order.
    #[getter]
    fn sensory_dims(slf: &Bound<'_, Self>) -> PyResult<Vec<usize>> {
        Ok(shared(slf, "Planner")?.inner.roles.sensory.clone())
    }
    /// The raw dims a goal gives, in its order.
    #[getter]
    fn goal_dims(slf: &Bound<'_, Self>) -> PyResult<Vec<usize>> {
        Ok(shared(slf, "Planner")?.inner.roles.goal.clone())
    }
    /// Window length W.
    #[getter]
    fn window(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(shared(slf, "Planner")?.inner.engine.cfg().window)
    }
    /// Whether results carry the smoothed plan (`smoothed`).
    #[getter]
    fn smooth(slf: &Bound<'_, Self>) -> PyResult<bool> {
        Ok(shared(slf, "Planner")?.inner.smoother.is_some())
    }
    /// Whether the planner commits to the first call's best sample (`commit=True`).
    #[getter]
    fn commit(slf: &Bound<'_, Self>) -> PyResult<bool> {
        Ok(shared(slf, "Planner")?.inner.commitment.is_some())
    }
    /// Whether plans and goals are decoded through the inverse of the expectation's bias.
    #[getter]
    fn calibrated_decode(slf: &Bound<'_, Self>) -> PyResult<bool> {
        let this = shared(slf, "Planner")?;
        Ok(this.inner.engine.cfg().calibrated_decode)
    }

    /// The per-dim reconstruction weights (None: all 1).
    #[getter]
    fn dim_weights(slf: &Bound<'_, Self>) -> PyResult<Option<Vec<f64>>> {
        let this = shared(slf, "Planner")?;
        Ok(this.inner.engine.cfg().dim_weights.clone())
    }
    /// Observations taken in this episode.
    #[getter]
    fn observed(slf: &Bound<'_, Self>) -> PyResult<usize> {
        Ok(shared(slf, "Planner")?.inner.engine.observed())
    }
}

/// Goal inference from observed sensory dims only (paper Sec. 3.4). `restarts` samples (the
/// previous step's worst by free energy, never its best) start each step afresh from A = 0.
/// `threads` as for `Planner`; like it, it holds a copy of the weights taken when it is built.
#[pyclass(name = "GoalInferencer", module = "tglean_rs._core")]
pub struct PyGoalInferencer {
    inner: GoalInferencer,
    interrupted: Interrupted,
}

#[pymethods]
impl PyGoalInferencer {
    #[new]
    #[pyo3(signature = (network, window = 70, iterations = 500, lr = 0.04, samples = 1, seed = 0, kappa = None, distal_threshold = 0.5, observed_dims = None, goal_dims = None, marker_dim = None, time_budget = None, calibrated_decode = false, dim_weights = None, restarts = 0, threads = 1))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        network: &Bound<'_, PyNetwork>,
        #[pyo3(from_py_with = int_arg)] window: i128,
        #[pyo3(from_py_with = int_arg)] iterations: i128,
        #[pyo3(from_py_with = real_arg)] lr: f64,
        #[pyo3(from_py_with = int_arg)] samples: i128,
        #[pyo3(from_py_with = int_arg)] seed: i128,
        #[pyo3(from_py_with = opt_real_arg)] kappa: Option<f64>,
        #[pyo3(from_py_with = real_arg)] distal_threshold: f64,
        #[pyo3(from_py_with = opt_int_list_arg)] observed_dims: Option<Vec<i128>>,
        #[pyo3(from_py_with = opt_int_list_arg)] goal_dims: Option<Vec<i128>>,
        #[pyo3(from_py_with = opt_int_arg)] marker_dim: Option<i128>,
        #[pyo3(from_py_with = opt_real_arg)] time_budget: Option<f64>,
        calibrated_decode: bool,
        #[pyo3(from_py_with = opt_real_list_arg)] dim_weights: Option<Vec<f64>>,
        #[pyo3(from_py_with = int_arg)] restarts: i128,
        #[pyo3(from_py_with = int_arg)] threads: i128,
    ) -> PyResult<Self> {
        let network = shared(network, "Network")?; // the busy message, not PyO3's
        let window = at_least("window", window, 2)?;
        let iterations = positive("iterations", iterations)?;
        let samples = positive("samples", samples)?;
        let seed = nonneg_u64("seed", seed)?;
        let restarts = nonneg("restarts", restarts)?;
        let threads = positive("threads", threads)?;
        let observed_dims = dim_list("observed_dims", observed_dims)?;
        let goal_dims = dim_list("goal_dims", goal_dims)?;
        let marker_dim = opt_dim("marker_dim", marker_dim)?;
        let roles = roles_for(
            &network,
            "observed_dims",
            observed_dims.clone(),
            goal_dims,
            marker_dim,
            observed_dims,
        )?;
        // the rest (no TTM, A = 0 at the start, the marker from the roles) as the defaults
        let cfg = RegressConfig {
            window,
            iterations,
            adam: adam_lr(lr),
            samples,
            seed,
            kappa,
            distal_threshold,
            time_budget,
            calibrated_decode,
            dim_weights,
            restarts,
            threads,
            ..RegressConfig::experiment1()
        };
        let mut inner = GoalInferencer::new(&network.inner, cfg, roles).py_err()?;
        let interrupted = poll_signals(&mut inner.engine);
        Ok(Self { inner, interrupted })
    }

    /// Appends `observation` (the observed dims) and infers the goal; `iterations` /
    /// `time_budget` (seconds) override the inferencer's for this call. Ctrl-C ends the call
    /// after its current iteration with KeyboardInterrupt. Diverging samples as in
    /// `Planner.step` (NonFiniteError when every sample diverges).
    #[pyo3(signature = (observation, iterations = None, time_budget = None))]
    fn step(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        observation: &Bound<'_, PyAny>,
        #[pyo3(from_py_with = opt_int_arg)] iterations: Option<i128>,
        #[pyo3(from_py_with = opt_real_arg)] time_budget: Option<f64>,
    ) -> PyResult<PyStepResult> {
        let mut guard = exclusive(slf, "GoalInferencer")?;
        let this = &mut *guard;
        let iterations = iterations.map(|v| positive("iterations", v)).transpose()?;
        interrupt::check_stop()?; // before the observation is taken
        let (obs, _) = f64_array(observation, "observation", Some(1))?;
        let budget = Budget {
            iterations,
            time: time_budget,
        };
        let inner = &mut this.inner;
        let s = outcome(
            &this.interrupted,
            py.detach(|| inner.step_with(&obs, budget)),
        )?;
        result_to_py(py, s, &this.inner.roles)
    }

    /// Runs over a recorded trajectory (steps, observed dims) from a fresh episode; returns the
    /// per-step results. `callback(result)`, if given, runs after each step (progress);
    /// returning False (the bool) ends the run there (the results so far are returned). Ctrl-C ends it within
    /// about 0.1 s (KeyboardInterrupt).
    #[pyo3(signature = (observations, callback = None))]
    fn run(
        slf: &Bound<'_, Self>,
        py: Python<'_>,
        observations: &Bound<'_, PyAny>,
        callback: Option<Py<PyAny>>,
    ) -> PyResult<Vec<Py<PyStepResult>>> {
        let mut guard = exclusive(slf, "GoalInferencer")?;
        let this = &mut *guard;
        let (obs, shape) = f64_array(observations, "observations", Some(2))?;
        let n = this.inner.roles.inferred_from.len();
        if shape[1] != n {
            return Err(to_py(Error::shape(
                "observations",
                format!("(steps, {n})"),
                &shape,
            )));
        }
        // every row before any step runs, named by [row, col]
        this.inner.check_sequence("observations", &obs).py_err()?;
        this.inner.reset();
        let mut out = Vec::with_capacity(shape[0]);
        for row in obs.chunks_exact(n) {
            if let Some(e) = interrupt::pending() {
                return Err(e); // Ctrl-C, or a stop request on a worker thread
            }
            let inner = &mut this.inner;
            let s = outcome(&this.interrupted, py.detach(|| inner.step(row)))?;
            let r = Py::new(py, result_to_py(py, s, &this.inner.roles)?)?;
            out.push(r.clone_ref(py));
            if let Some(cb) = &callback {
                // False itself stops (None, 0 and the rest go on)
                if cb.call1(py, (r,))?.bind(py).is(PyBool::new(py, false)) {
                    break;
                }
            }
        }
        Ok(out)
    }

    /// Starts a new episode (empty window, A = 0, the seed's noise).
    fn reset(slf: &Bound<'_, Self>) -> PyResult<()> {
        exclusive(slf, "GoalInferencer")?.inner.reset();
        Ok(())
    }

    /// The raw dims an observation gives, in its order.
    #[getter]
    fn observed_dims(slf: &Bound<'_, Self>) -> PyResult<Vec<usize>> {
        Ok(shared(slf, "GoalInferencer")?
            .inner
            .roles
            .inferred_from
            .clone())
    }
    /// Whether plans and goals are decoded through the inverse of the expectation's bias.
    #[getter]
    fn calibrated_decode(slf: &Bound<'_, Self>) -> PyResult<bool> {
        let this = shared(slf, "GoalInferencer")?;
        Ok(this.inner.engine.cfg().calibrated_decode)
    }

    /// The per-dim reconstruction weights (None: all 1).
    #[getter]
    fn dim_weights(slf: &Bound<'_, Self>) -> PyResult<Option<Vec<f64>>> {
        let this = shared(slf, "GoalInferencer")?;
        Ok(this.inner.engine.cfg().dim_weights.clone())
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyStepResult>()?;
    m.add_class::<PyPlanner>()?;
    m.add_class::<PyGoalInferencer>()?;
    Ok(())
}
