//! What one planning or inference call returns (spec/planning.md "One call", "Goal inference output").

/// What one call returns. Arrays are sample-major: (samples, W, ...).
#[derive(Debug, Clone)]
pub struct StepResult {
    /// Global index (0-based) of the window's first row, observed rows in it, and whether its
    /// first row is the episode's first step.
    pub window_start: usize,
    pub past: usize,
    pub initial: bool,
    pub samples: usize,
    pub window: usize,
    pub dims: usize,
    pub layers: usize,
    /// Optimisation iterations this call ran (fewer than configured when the time budget ran out).
    pub iterations: usize,
    /// Decoded output of every window row (samples, W, dims): future rows are the plan.
    pub plan: Vec<f64>,
    /// F_plan per sample, and its parts: evidence (past rows) and expected (future rows)
    /// reconstruction, and per-layer complexity (samples x layers), as they enter F_plan.
    pub free_energy: Vec<f64>,
    pub evidence_rec: Vec<f64>,
    pub evidence_kl: Vec<f64>,
    pub expected_rec: Vec<f64>,
    pub expected_kl: Vec<f64>,
    /// KL[q || N(0, 1)] per layer and row (samples, layers, W): the "Z information".
    pub z_info: Vec<f64>,
    /// Distal probability per row (samples, W); empty without a marker dim.
    pub distal_p: Vec<f64>,
    /// TTM gamma per sample (samples,): its expected arrival ramp, 0 with TTM off.
    pub gamma: Vec<f64>,
    /// The sample with the lowest F_plan that has not diverged, when there is one
    /// ([`StepResult::lowest_fe_sample`]).
    pub best: usize,
}

/// A sample's free energy as a sort key: a non-finite one (NaN of either sign, or inf: a
/// sample whose posterior diverged) ranks above every finite one.
pub(crate) fn fe_rank(fe: f64) -> f64 {
    if fe.is_finite() {
        fe
    } else {
        f64::INFINITY
    }
}

impl StepResult {
    /// The sample with the lowest free energy among those that have not diverged (a diverged
    /// one ranks as infinite; 0 for none). Each sample is looked at once.
    pub fn lowest_fe_sample(&self) -> usize {
        let rank: Vec<f64> = (0..self.samples)
            .map(|b| {
                if self.diverged(b) {
                    f64::INFINITY
                } else {
                    self.free_energy[b]
                }
            })
            .collect();
        (0..self.samples)
            .min_by(|&a, &b| rank[a].total_cmp(&rank[b]))
            .unwrap_or(0)
    }

    /// Whether sample `b` diverged: its free energy, a value of its plan or of its Z information
    /// is not finite.
    pub fn diverged(&self, b: usize) -> bool {
        let rows = self.window * self.dims;
        let zi = self.layers * self.window;
        !self.free_energy[b].is_finite()
            || self.plan[b * rows..(b + 1) * rows]
                .iter()
                .chain(&self.z_info[b * zi..(b + 1) * zi])
                .any(|v| !v.is_finite())
    }
}
