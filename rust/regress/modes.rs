//! The two modes on the window engine (spec/planning.md "Targets and masks"):
//! planning (observed rows carry the observation and the preferred goal, future rows the goal;
//! paper eq. 12) and goal inference (only the observed exteroception; eq. 13). Both track the
//! distal step with the spec's acceptance and stop rules.

use super::engine::{Budget, RegressConfig, StepResult};
use super::regressor::Regressor;
use super::smoothing::PlanSmoother;
use crate::error::{Error, Result};
use crate::pvrnn::softmax::Coding;
use crate::pvrnn::Network;

/// Which raw dims of a row play which role.
#[derive(Debug, Clone, PartialEq)]
pub struct Roles {
    /// Sensory dims (exteroception and proprioception), in the order observations give them.
    pub sensory: Vec<usize>,
    /// Goal dims, in the order goals give them.
    pub goal: Vec<usize>,
    /// The distal marker dim (never a target).
    pub marker: Option<usize>,
    /// Goal inference observes only these dims (a subset of `sensory`).
    pub inferred_from: Vec<usize>,
}

impl Roles {
    /// Experiment 1: bearing, distance | goal x, goal category | distal marker.
    pub fn experiment1() -> Self {
        Roles {
            sensory: vec![0, 1],
            goal: vec![2, 3],
            marker: Some(4),
            inferred_from: vec![0, 1],
        }
    }

    fn validate(&self, dims: usize) -> Result<()> {
        self.check_overlap("sensory_dims")?;
        let all: Vec<usize> = self
            .sensory
            .iter()
            .chain(&self.goal)
            .chain(self.marker.iter())
            .copied()
            .collect();
        check_dims("sensory, goal and marker dims", &all, dims, true)?;
        if self.sensory.is_empty() || self.inferred_from.is_empty() {
            return Err(Error::InvalidArgument(
                "sensory dims and the dims goal inference observes must not be empty".into(),
            ));
        }
        if let Some(&d) = self
            .inferred_from
            .iter()
            .find(|d| !self.sensory.contains(d))
        {
            return Err(Error::InvalidArgument(format!(
                "observed dim {d} (observed_dims) is not one of the sensory dims {:?}",
                self.sensory
            )));
        }
        Ok(())
    }

    /// A dim in two roles, named by both (the marker defaults to dim 4 on a 5-dim network);
    /// `sensory` is what the caller calls the sensory dims.
    pub fn check_overlap(&self, sensory: &str) -> Result<()> {
        let marker: Vec<usize> = self.marker.into_iter().collect();
        let roles = [
            (sensory, &self.sensory),
            ("goal_dims", &self.goal),
            ("marker_dim", &marker),
        ];
        for (i, (a, la)) in roles.iter().enumerate() {
            for (b, lb) in &roles[i + 1..] {
                if let Some(d) = la.iter().find(|d| lb.contains(d)) {
                    let hint = match *b == "marker_dim" {
                        true => " (a 5-dim network's marker_dim defaults to 4)",
                        false => "",
                    };
                    return Err(Error::InvalidArgument(format!(
                        "dim {d} is in both {a} {la:?} and {b} {lb:?}{hint}"
                    )));
                }
            }
        }
        Ok(())
    }
}

/// Checks a list of raw dims: each below `dims`, none twice, and (unless `may_be_empty`)
/// some; `name` names the list in the error.
pub fn check_dims(name: &str, list: &[usize], dims: usize, may_be_empty: bool) -> Result<()> {
    let bad = |m: String| Err(Error::InvalidArgument(m));
    if list.is_empty() && !may_be_empty {
        return bad(format!("{name} is empty"));
    }
    if let Some(d) = list.iter().find(|&&d| d >= dims) {
        return bad(format!(
            "{name}: dim {d} out of range (the network has {dims} dims)"
        ));
    }
    let mut sorted = list.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != list.len() {
        return bad(format!("{name}: a dim given twice in {list:?}"));
    }
    Ok(())
}

/// The distal-step estimate across calls (spec "Distal step and stopping").
#[derive(Debug, Clone, Default)]
pub struct DistalTracker {
    /// Accepted expected distal step (1-based global step), if any yet.
    pub estimate: Option<f64>,
}

impl DistalTracker {
    /// Updates from a call's best sample: accept when the peak probability reaches `threshold`.
    pub fn update(&mut self, r: &StepResult, threshold: f64) -> Option<f64> {
        if r.distal_p.is_empty() {
            return self.estimate;
        }
        let p = &r.distal_p[r.best * r.window..(r.best + 1) * r.window];
        let peak = p.iter().fold(0.0f64, |a, &b| a.max(b));
        if peak >= threshold {
            let e: f64 = p
                .iter()
                .enumerate()
                .map(|(t, &pt)| (r.window_start + t + 1) as f64 * pt)
                .sum();
            self.estimate = Some(e);
        }
        self.estimate
    }
}

/// One planning or inference call's outcome.
#[derive(Debug, Clone)]
pub struct ModeStep {
    pub result: StepResult,
    /// Observations so far (the current row's 1-based global step).
    pub current: usize,
    /// The accepted distal-step estimate (1-based global step).
    pub distal_step: Option<f64>,
    /// Whether the stop rule fires: the current step has reached the distal step.
    pub stop: bool,
    /// With plan smoothing on: the blended next rows (up to 5 x dims) of the best sample.
    pub smoothed: Option<Vec<f64>>,
}

pub(crate) fn finish(
    engine: &Regressor,
    tracker: &mut DistalTracker,
    threshold: f64,
    result: StepResult,
) -> ModeStep {
    let distal_step = tracker.update(&result, threshold);
    let current = engine.observed();
    ModeStep {
        stop: distal_step.is_some_and(|d| current as f64 >= d.round()),
        result,
        current,
        distal_step,
        smoothed: None,
    }
}

/// Online goal-directed planning (paper Sec. 3.3).
pub struct Planner {
    pub engine: Regressor,
    pub roles: Roles,
    pub tracker: DistalTracker,
    /// Plan smoothing (None: off, the default).
    pub smoother: Option<PlanSmoother>,
    /// Commitment to one sample ([`Planner::with_commitment`], on by default): None when off,
    /// else the sample chosen, numbered over the batch (None until the first call).
    pub commitment: Option<Option<usize>>,
}

impl Planner {
    pub fn new(net: &Network, mut cfg: RegressConfig, roles: Roles) -> Result<Self> {
        roles.validate(net.arch.dims)?;
        if cfg.restarts > 0 {
            // Restarts re-initialise the previous call's worst samples: a committed sample
            // could be among them. They serve goal inference.
            return Err(Error::InvalidArgument(format!(
                "restarts = {} is for goal inference; a planner takes 0",
                cfg.restarts
            )));
        }
        cfg.marker_dim = roles.marker;
        Ok(Planner {
            engine: Regressor::new(net, cfg)?,
            roles,
            tracker: DistalTracker::default(),
            smoother: None,
            commitment: Some(None),
        })
    }

    /// With `on` (the default), the planner commits to one sample: the lowest-F_plan sample of
    /// the first call (after [`Planner::reset`]). From the second call on it optimises that
    /// sample alone ([`Regressor::narrow_to`]; the others wait for the reset), so a committed
    /// B-sample planner costs B samples in its first call and one after, and its results hold
    /// the one sample. The choice is made on the first call however short it
    /// was (a small time budget or iteration override picks from a barely optimised batch).
    /// Off, each call returns its own lowest-F_plan sample, so
    /// consecutive plans in a closed loop may come from samples on different routes, and
    /// smoothing then blends them (1B with 8 samples: 3 of 10 reaches of one network ended
    /// against the obstacle; docs/results-exp1.md). With one sample both are the same. Set it
    /// before the first call (a planner already narrowed stays so until its reset).
    pub fn with_commitment(mut self, on: bool) -> Self {
        self.commitment = on.then_some(None);
        self
    }

    /// Turns plan smoothing ([`super::smoothing`]) on or off.
    pub fn with_smoothing(mut self, on: bool) -> Self {
        self.smoother = on.then(PlanSmoother::default);
        self
    }

    /// Appends `observation` (the sensory dims) and plans toward `goal` (the goal dims).
    pub fn step(&mut self, observation: &[f64], goal: &[f64]) -> Result<ModeStep> {
        self.step_with(observation, goal, Budget::default())
    }

    /// [`Planner::step`] with this call's iteration count and time budget overridden.
    pub fn step_with(
        &mut self,
        observation: &[f64],
        goal: &[f64],
        budget: Budget,
    ) -> Result<ModeStep> {
        let dims = self.engine.dims();
        let coding = self.engine.coding();
        check_values(coding, "observation", observation, self.roles.sensory.len())?;
        check_values(coding, "goal", goal, self.roles.goal.len())?;
        let mut obs = vec![None; dims];
        let mut g = vec![None; dims];
        for (&d, &v) in self.roles.sensory.iter().zip(observation) {
            obs[d] = Some(v);
        }
        for (&d, &v) in self.roles.goal.iter().zip(goal) {
            g[d] = Some(v);
        }
        let result = self.engine.step_with(&obs, &g, budget)?;
        if let Some(chosen @ None) = self.commitment.as_mut() {
            *chosen = Some(result.best);
            self.engine.narrow_to(result.best);
        }
        let threshold = self.engine.cfg().distal_threshold;
        let mut s = finish(&self.engine, &mut self.tracker, threshold, result);
        if let Some(sm) = self.smoother.as_mut() {
            let r = &s.result;
            let (w, d, b) = (r.window, r.dims, r.best);
            let best = r.plan[b * w * d..(b + 1) * w * d].to_vec();
            s.smoothed = Some(sm.push(r.window_start, w, d, best, r.window_start + r.past));
        }
        Ok(s)
    }

    pub fn reset(&mut self) {
        self.engine.reset();
        self.tracker = DistalTracker::default();
        if let Some(sm) = self.smoother.as_mut() {
            sm.reset();
        }
        if let Some(chosen) = self.commitment.as_mut() {
            *chosen = None;
        }
    }
}

/// Goal inference from observed sensory dims only (paper Sec. 3.4).
pub struct GoalInferencer {
    pub engine: Regressor,
    pub roles: Roles,
    pub tracker: DistalTracker,
}

impl GoalInferencer {
    pub fn new(net: &Network, mut cfg: RegressConfig, roles: Roles) -> Result<Self> {
        roles.validate(net.arch.dims)?;
        cfg.marker_dim = roles.marker;
        if cfg.ttm > 0.0 {
            return Err(Error::InvalidArgument(
                "goal inference takes no travel-time cost (ttm must be 0)".into(),
            ));
        }
        Ok(GoalInferencer {
            engine: Regressor::new(net, cfg)?,
            roles,
            tracker: DistalTracker::default(),
        })
    }

    /// Appends `observation` (the `inferred_from` dims) and infers the goal.
    pub fn step(&mut self, observation: &[f64]) -> Result<ModeStep> {
        self.step_with(observation, Budget::default())
    }

    /// [`GoalInferencer::step`] with this call's iteration count and time budget overridden.
    pub fn step_with(&mut self, observation: &[f64], budget: Budget) -> Result<ModeStep> {
        let n = self.roles.inferred_from.len();
        check_values(self.engine.coding(), "observation", observation, n)?;
        let dims = self.engine.dims();
        let mut obs = vec![None; dims];
        for (&d, &v) in self.roles.inferred_from.iter().zip(observation) {
            obs[d] = Some(v);
        }
        let result = self.engine.step_with(&obs, &vec![None; dims], budget)?;
        let threshold = self.engine.cfg().distal_threshold;
        Ok(finish(&self.engine, &mut self.tracker, threshold, result))
    }

    /// Checks a whole sequence of observations (rows of the `inferred_from` dims) before any
    /// step runs, naming a bad entry as `name[row, col]`.
    pub fn check_sequence(&self, name: &str, rows: &[f64]) -> Result<()> {
        let n = self.roles.inferred_from.len();
        self.engine.coding().check_table(name, rows, n)
    }

    pub fn reset(&mut self) {
        self.engine.reset();
        self.tracker = DistalTracker::default();
    }
}

/// Length, finiteness and the softmax range of a call's values, in the caller's order (the
/// index an error names is the caller's, not the network's dim order).
fn check_values(coding: &Coding, name: &str, v: &[f64], n: usize) -> Result<()> {
    if v.len() != n {
        return Err(Error::shape(name, n, v.len()));
    }
    coding.check_raw(name, v)
}

/// The categories of Experiment 1's goal dim: +1 reach, 0 clockwise, -1 counter-clockwise.
pub const CATEGORIES: [(&str, f64); 3] = [("reach", 1.0), ("cw", 0.0), ("ccw", -1.0)];

/// Nearest category of a decoded category value and the soft assignment to the three centres
/// (p_c proportional to exp(-(g - c)^2 / 0.33), the reference's display temperature).
pub fn classify(g: f64) -> (&'static str, [f64; 3]) {
    let e: Vec<f64> = CATEGORIES
        .iter()
        .map(|(_, c)| (-(g - c) * (g - c) / 0.33).exp())
        .collect();
    let s: f64 = e.iter().sum();
    let p = [e[0] / s, e[1] / s, e[2] / s];
    let best = (0..3)
        .min_by(|&a, &b| {
            (g - CATEGORIES[a].1)
                .abs()
                .total_cmp(&(g - CATEGORIES[b].1).abs())
        })
        .unwrap();
    (CATEGORIES[best].0, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dim_lists_are_checked() {
        assert!(
            check_dims("d", &[0, 4], 5, false).is_ok() && check_dims("d", &[], 5, true).is_ok()
        );
        let msg = |r: Result<()>| r.unwrap_err().to_string();
        assert!(msg(check_dims("d", &[], 5, false)).contains("d is empty"));
        assert!(msg(check_dims("d", &[5], 5, false)).contains("dim 5 out of range"));
        assert!(msg(check_dims("d", &[1, 1], 5, false)).contains("twice"));
    }

    use crate::config::NetworkConfig;

    fn net() -> Network {
        Network::new(NetworkConfig::two_layers([6, 4], [2, 2], 0.01), 0).unwrap()
    }

    #[test]
    fn a_planner_refuses_restarts() {
        let net = net();
        let cfg = RegressConfig {
            samples: 4,
            restarts: 1,
            ..RegressConfig::experiment1()
        };
        let err = Planner::new(&net, cfg.clone(), Roles::experiment1())
            .err()
            .unwrap();
        assert!(err.to_string().contains("restarts = 1"), "{err}");
        let ok = RegressConfig { restarts: 0, ..cfg };
        assert!(Planner::new(&net, ok, Roles::experiment1()).is_ok());
    }

    #[test]
    fn a_committed_planner_narrows_to_its_first_calls_best() {
        let net = net();
        let cfg = RegressConfig {
            window: 8,
            samples: 5,
            iterations: 3,
            ..RegressConfig::experiment1()
        };
        let (obs, goal) = ([-0.6, 0.6], [0.4, 1.0]);
        let mut chosen = Vec::new();
        for seed in 0..4 {
            let cfg = RegressConfig {
                seed,
                ..cfg.clone()
            };
            let mut kept = Planner::new(&net, cfg.clone(), Roles::experiment1()).unwrap();
            let mut free = Planner::new(&net, cfg, Roles::experiment1())
                .unwrap()
                .with_commitment(false);
            let (a, b) = (
                kept.step(&obs, &goal).unwrap(),
                free.step(&obs, &goal).unwrap(),
            );
            assert_eq!(
                (a.result.plan, a.result.best),
                (b.result.plan, b.result.best)
            );
            // The one sample kept is the batch's best, as the batch left it.
            assert_eq!(kept.commitment, Some(Some(b.result.best)));
            assert!(kept.engine.narrowed() && !free.engine.narrowed());
            assert_eq!(
                kept.engine.latent_of(0),
                free.engine.latent_of(b.result.best)
            );
            chosen.push(b.result.best);
        }
        assert!(
            chosen.iter().any(|&b| b != 0),
            "every best was sample 0: {chosen:?}"
        );
    }
}
