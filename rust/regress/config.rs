//! The settings of a regression engine (spec/planning.md; paper Sec. 3.3-3.4) and the per-call
//! budget overrides, with their checks.

use crate::error::{Error, Result};
use crate::pvrnn::adam::AdamConfig;

/// Settings of a regression engine.
#[derive(Debug, Clone, PartialEq)]
pub struct RegressConfig {
    /// Window length W (the training sequence length).
    pub window: usize,
    /// Observed rows the window holds before it slides (None: W / 2, the spec's online window;
    /// W: every row observed, the spec's offline whole-sequence regression,
    /// [`regress_sequence`](super::offline::regress_sequence)).
    pub past: Option<usize>,
    /// Optimisation iterations per call.
    pub iterations: usize,
    pub adam: AdamConfig,
    /// Complexity scale kappa; None = 1 / W (the reference's).
    pub kappa: Option<f64>,
    /// Independent samples optimised together.
    pub samples: usize,
    /// TTM weight k (0 = off).
    pub ttm: f64,
    /// The raw dim of the distal marker (None: no distal step, TTM unavailable).
    pub marker_dim: Option<usize>,
    /// Minimum peak distal probability for a distal-step estimate to be accepted.
    pub distal_threshold: f64,
    pub seed: u64,
    /// Wall-clock budget of one call, seconds (None: no limit): the iterations stop once it is
    /// spent (after at least one), so a real-time loop keeps its control period.
    pub time_budget: Option<f64>,
    /// Return the decoded window through [`Calibration`](crate::pvrnn::softmax::Calibration) (the inverse of the expectation
    /// decoding's bias towards the centre) instead of the plain expectation (the spec's, the
    /// default). Only the returned plan changes (and what is read off it: motor targets, goals,
    /// categories); the objective, the distal marker and TTM keep the expectation.
    pub calibrated_decode: bool,
    /// Weight of each raw dim's reconstruction error wherever that dim is a target (None: 1 for
    /// every dim, the spec's objective): a per-dim sensory precision, e.g. to make a few
    /// exteroceptive dims count as much as many proprioceptive ones. Length = the network's
    /// dims; each finite and >= 0.
    pub dim_weights: Option<Vec<f64>>,
    /// Samples re-initialised (A = 0 over the whole window, their start states kept) at the
    /// start of each call: the ones with the highest F_plan in the previous call, never its
    /// best. Warm-started samples can all stay in the basin of an explanation the observations
    /// have left (goal inference holding "reach" while a cycle is observed); fresh ones search
    /// the window anew. 0 (the default) = every sample warm-started, the spec's engine. Chosen
    /// over the whole batch by [`Regressor`](super::regressor::Regressor); a
    /// [`WindowEngine`](super::engine::WindowEngine) alone only restarts the samples it is
    /// given ([`WindowEngine::restart`](super::engine::WindowEngine::restart)).
    pub restarts: usize,
    /// Start an episode's A from a path of the network's prior (eq. 4: A_mu = atanh mu_p,
    /// A_sigma = log sigma_p along one prior sample per sample) instead of 0 (N(0, 1) on every
    /// row). Only the first call of an episode differs; false (the default) = the spec's zero.
    pub prior_init: bool,
    /// Threads the parts of a batch run on (1 = the calling thread only). A batch of more than
    /// [`PART_SAMPLES`](super::engine::PART_SAMPLES) samples runs as parts, each with its own noise stream; the parts depend
    /// only on the batch size, so every result is the same for any thread count.
    pub threads: usize,
}

/// Per-call overrides of the iteration count and time budget.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Budget {
    pub iterations: Option<usize>,
    pub time: Option<f64>,
}

impl Budget {
    pub(crate) fn validate(&self) -> Result<()> {
        if self.iterations == Some(0) {
            return Err(Error::InvalidArgument("iterations must be >= 1".into()));
        }
        check_time_budget(self.time)
    }
}

/// The longest time budget (about 31 years): beyond it a deadline overflows the clock.
pub const MAX_TIME_BUDGET: f64 = 1e9;

fn check_time_budget(t: Option<f64>) -> Result<()> {
    match t {
        Some(t) if !(t > 0.0 && t <= MAX_TIME_BUDGET) => Err(Error::InvalidArgument(format!(
            "time_budget = {t:?} must be a positive number of seconds, at most {MAX_TIME_BUDGET:e}"
        ))),
        _ => Ok(()),
    }
}

impl RegressConfig {
    /// Experiment 1's planning settings: W 70, 500 iterations, lr 0.04, Adam eps 1e-4.
    pub fn experiment1() -> Self {
        RegressConfig {
            window: 70,
            past: None,
            iterations: 500,
            adam: AdamConfig {
                lr: 0.04,
                ..AdamConfig::default()
            },
            kappa: None,
            samples: 1,
            ttm: 0.0,
            marker_dim: Some(4),
            distal_threshold: 0.5,
            seed: 0,
            time_budget: None,
            calibrated_decode: false,
            dim_weights: None,
            restarts: 0,
            prior_init: false,
            threads: 1,
        }
    }

    /// The most observed rows the window holds before it slides (`past`, W / 2 by default).
    pub fn max_past(&self) -> usize {
        self.past.unwrap_or(self.window / 2)
    }

    pub(crate) fn validate(&self, dims: usize) -> Result<()> {
        self.validate_sizes()?;
        self.validate_objective(dims)?;
        if !(0.0..=1.0).contains(&self.distal_threshold) {
            return Err(Error::InvalidArgument(format!(
                "distal_threshold = {} must be a probability in [0, 1]",
                self.distal_threshold
            )));
        }
        if self.threads == 0 {
            return Err(Error::InvalidArgument("threads must be >= 1".into()));
        }
        check_time_budget(self.time_budget)
    }

    /// The window, past, iterations, samples and restarts.
    fn validate_sizes(&self) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidArgument(m));
        if self.window < 2 {
            return bad(format!("window = {} must be >= 2", self.window));
        }
        if let Some(p) = self.past {
            if p == 0 || p > self.window {
                return bad(format!(
                    "past = {p} must be between 1 and the window ({})",
                    self.window
                ));
            }
        }
        if self.iterations == 0 {
            return bad("iterations must be >= 1".into());
        }
        if self.samples == 0 {
            return bad("samples must be >= 1".into());
        }
        if self.restarts >= self.samples {
            return bad(format!(
                "restarts = {} must be below samples = {} (the best sample is kept)",
                self.restarts, self.samples
            ));
        }
        Ok(())
    }

    /// The step size and the objective's settings: kappa, TTM, the marker dim, the dim weights.
    fn validate_objective(&self, dims: usize) -> Result<()> {
        let bad = |m: String| Err(Error::InvalidArgument(m));
        if !(self.adam.lr > 0.0 && self.adam.lr.is_finite()) {
            return bad(format!("lr = {} must be > 0", self.adam.lr));
        }
        // the engine weighs its terms in f32: a weight past f32's range would be inf there
        let fits = |v: f64| v >= 0.0 && (v as f32).is_finite();
        if let Some(k) = self.kappa {
            if !fits(k) {
                let k = crate::error::show(k);
                return bad(format!(
                    "kappa = {k} must be >= 0 and finite in f32 (< 3.4e38)"
                ));
            }
        }
        if !(self.ttm >= 0.0 && self.ttm.is_finite()) {
            return bad(format!("ttm = {} must be finite and >= 0", self.ttm));
        }
        if self.ttm > 0.0 && self.marker_dim.is_none() {
            return bad("ttm needs a distal marker dim".into());
        }
        if let Some(m) = self.marker_dim {
            if m >= dims {
                return bad(format!("marker_dim = {m} but the network has {dims} dims"));
            }
        }
        if let Some(w) = &self.dim_weights {
            if w.len() != dims {
                return bad(format!(
                    "dim_weights has {} values but the network has {dims} dims",
                    w.len()
                ));
            }
            if let Some((k, v)) = w.iter().enumerate().find(|(_, v)| !fits(**v)) {
                let v = crate::error::show(*v);
                return bad(format!(
                    "dim_weights[{k}] = {v} must be >= 0 and finite in f32 (< 3.4e38)"
                ));
            }
        }
        Ok(())
    }
}
