//! Teaching and observation datasets of Experiment 1 (paper Sec. 4.1; spec `world-2d.md`,
//! "Datasets"), as `(sequences, steps, 5)` arrays with dims
//! (bearing, distance, goal x, goal category, distal marker).
//!
//! Training sets (deterministic; they do not depend on the seed):
//! - `a` (Exp 1B/1C): 25 reaching rows, goal x = 0.2 + 0.025 i, via side alternating (even i
//!   left, odd i right), then counter-clockwise (row 25) and clockwise (row 26) cycling; 70 steps.
//! - `ar` (Exp 1D): `a` without the cycling rows.
//! - `lr` (Exp 1A): the 25 goals by their short paths (left for gx <= 0.5, right otherwise).
//! - `lr2`, `lr4`, `lr8`: every 2nd, 4th, 8th row of `lr`.
//!
//! Goal-inference observation sets (Exp 1C; "made like the training data, with untrained goals";
//! drawn from the seed):
//! - `gi_reach`: 2 x 40 steps, reaching a left goal (gx in [0.2, 0.45]) by the left and a right
//!   goal (gx in [0.55, 0.8]) by the right, goals off the training grid. Each is the first 40
//!   steps of a 70-step teaching trajectory (so a late arrival may be cut off).
//! - `gi_cycle`: 2 x 91 steps, clockwise then counter-clockwise cycling with every waypoint
//!   jittered uniformly by up to +-0.01 in x and y.
//! - `gi_composite`: 1 x 190 steps: one clockwise lap, a switch loop west of the left waypoint,
//!   one counter-clockwise lap, then reaching a left goal (gx in [0.2, 0.45]), with the goal dims labelling the leg active at each step.
//! - `gi_composite_long`: 1 x 240 steps: `gi_composite` with two counter-clockwise laps (the
//!   same first 134 steps; the ccw leg 116 steps instead of 64). The short leg's path first
//!   fits a ccw teaching segment 14 steps before it ends, about the network's recognition
//!   delay; the long one lasts a lap past that (docs/results-exp1.md, 1C; not in the paper).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::mobile2d::to_polar;
use super::mobile2d_teacher::{cycle_waypoint, drive, Category, Route, Side, Trajectory};
use crate::error::{Error, Result};

/// Dims per step: bearing, distance, goal x, goal category, distal marker.
pub const DIMS: usize = 5;
/// Steps of a teaching sequence.
pub const TEACH_STEPS: usize = 70;
/// Number of reaching goals on the goal line.
pub const N_GOALS: usize = 25;
/// Standard deviation (steps) of the distal marker's Gaussian.
pub const MARKER_SD: f64 = 0.5;
/// Waypoints of the clockwise -> counter-clockwise switch of `gi_composite`.
const COMPOSITE_SWITCH: [[f64; 2]; 2] = [[0.15, 0.6], [0.12, 0.42]];
/// Waypoint between the left and the bottom one on a later counter-clockwise lap of
/// `gi_composite_long`: the way down clear of the obstacle's corner.
const COMPOSITE_RELAP: [f64; 2] = [0.22, 0.43];
/// Names of every dataset [`dataset`] knows.
pub const DATASET_NAMES: [&str; 10] = [
    "a",
    "ar",
    "lr",
    "lr2",
    "lr4",
    "lr8",
    "gi_reach",
    "gi_cycle",
    "gi_composite",
    "gi_composite_long",
];

/// A dataset: `data` is row-major `(sequences, steps, DIMS)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Dataset {
    pub sequences: usize,
    pub steps: usize,
    pub data: Vec<f64>,
}

impl Dataset {
    /// The shape `(sequences, steps, DIMS)`.
    pub fn shape(&self) -> [usize; 3] {
        [self.sequences, self.steps, DIMS]
    }

    /// Row `t` of sequence `s`.
    pub fn row(&self, s: usize, t: usize) -> &[f64] {
        let start = (s * self.steps + t) * DIMS;
        &self.data[start..start + DIMS]
    }

    fn from_sequences(seqs: Vec<Vec<[f64; DIMS]>>) -> Self {
        let steps = seqs.first().map_or(0, |s| s.len());
        let data = seqs.iter().flatten().flatten().copied().collect();
        Dataset {
            sequences: seqs.len(),
            steps,
            data,
        }
    }
}

/// Goal x of the `i`-th training goal: 0.2 + 0.025 i, computed as numpy's
/// `linspace(0.2, 0.8, 25)` does (the authors' goal dims are bit-identical to it).
pub fn goal_x(i: usize) -> f64 {
    const LO: f64 = 0.2;
    const HI: f64 = 0.8;
    if i + 1 == N_GOALS {
        HI
    } else {
        i as f64 * ((HI - LO) / (N_GOALS - 1) as f64) + LO
    }
}

/// The distal marker at step `t` for arrival step `arrival`: the density N(t; arrival, 0.5).
pub fn marker(t: usize, arrival: Option<usize>) -> f64 {
    match arrival {
        Some(a) => {
            let z = (t as f64 - a as f64) / MARKER_SD;
            (-0.5 * z * z).exp() / (MARKER_SD * (2.0 * std::f64::consts::PI).sqrt())
        }
        None => 0.0,
    }
}

/// Drives `route` and fails if the teacher ever touched the obstacle or a wall (a bad route).
fn drive_clear(route: &Route, steps: usize) -> Result<Trajectory> {
    let traj = drive(route, steps)?;
    if traj.collided {
        return Err(Error::InvalidArgument(format!(
            "teacher route {route:?} touches the obstacle or a wall"
        )));
    }
    Ok(traj)
}

/// Encodes a driven trajectory as rows; `goal_x` is written on the rows whose leg is a reach.
pub fn encode(traj: &Trajectory, goal_x: f64) -> Vec<[f64; DIMS]> {
    traj.positions
        .iter()
        .zip(&traj.categories)
        .enumerate()
        .map(|(t, (&p, &cat))| {
            let [theta, delta] = to_polar(p);
            let gx = if cat == Category::Reach { goal_x } else { 0.0 };
            [theta, delta, gx, cat.value(), marker(t, traj.arrival)]
        })
        .collect()
}

/// One teaching reach: goal (gx, 0.9) via `side`, `steps` rows.
pub fn reach_sequence(gx: f64, side: Side, steps: usize) -> Result<Vec<[f64; DIMS]>> {
    let traj = drive_clear(&Route::reach(gx, side), steps)?;
    Ok(encode(&traj, gx))
}

/// One teaching cycle (one lap and the start of the next within 70 steps).
pub fn cycle_sequence(category: Category, steps: usize) -> Result<Vec<[f64; DIMS]>> {
    let laps = steps / 40 + 1;
    let traj = drive_clear(&Route::cycle(category, laps), steps)?;
    Ok(encode(&traj, 0.0))
}

/// The short-path side for goal x: left for gx <= 0.5, right otherwise.
pub fn short_side(gx: f64) -> Side {
    if gx <= 0.5 + 1e-9 {
        Side::Left
    } else {
        Side::Right
    }
}

/// The named dataset; `seed` drives the goal-inference sets only.
pub fn dataset(name: &str, seed: u64) -> Result<Dataset> {
    let seqs = match name {
        "a" => set_a(true)?,
        "ar" => set_a(false)?,
        "lr" => set_lr(1)?,
        "lr2" => set_lr(2)?,
        "lr4" => set_lr(4)?,
        "lr8" => set_lr(8)?,
        "gi_reach" => gi_reach(seed)?,
        "gi_cycle" => gi_cycle(seed)?,
        "gi_composite" => gi_composite(seed, 1, 190)?,
        "gi_composite_long" => gi_composite(seed, 2, 240)?,
        _ => {
            return Err(Error::InvalidArgument(format!(
                "unknown dataset {name:?}; known: {}",
                DATASET_NAMES.join(", ")
            )))
        }
    };
    Ok(Dataset::from_sequences(seqs))
}

fn set_a(with_cycles: bool) -> Result<Vec<Vec<[f64; DIMS]>>> {
    let mut seqs = Vec::with_capacity(N_GOALS + 2);
    for i in 0..N_GOALS {
        let side = if i % 2 == 0 { Side::Left } else { Side::Right };
        seqs.push(reach_sequence(goal_x(i), side, TEACH_STEPS)?);
    }
    if with_cycles {
        seqs.push(cycle_sequence(Category::CounterClockwise, TEACH_STEPS)?);
        seqs.push(cycle_sequence(Category::Clockwise, TEACH_STEPS)?);
    }
    Ok(seqs)
}

fn set_lr(every: usize) -> Result<Vec<Vec<[f64; DIMS]>>> {
    (0..N_GOALS)
        .step_by(every)
        .map(|i| reach_sequence(goal_x(i), short_side(goal_x(i)), TEACH_STEPS))
        .collect()
}

/// A goal x uniform in `[lo, hi]` that is at least 0.004 from every training goal.
fn untrained_goal(rng: &mut ChaCha8Rng, lo: f64, hi: f64) -> f64 {
    loop {
        let gx: f64 = rng.random_range(lo..=hi);
        let nearest = ((gx - 0.2) / 0.025)
            .round()
            .clamp(0.0, (N_GOALS - 1) as f64);
        if (gx - goal_x(nearest as usize)).abs() >= 0.004 {
            return gx;
        }
    }
}

fn gi_reach(seed: u64) -> Result<Vec<Vec<[f64; DIMS]>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let left = untrained_goal(&mut rng, 0.2, 0.45);
    let right = untrained_goal(&mut rng, 0.55, 0.8);
    let mut seqs = Vec::new();
    for (gx, side) in [(left, Side::Left), (right, Side::Right)] {
        let mut seq = reach_sequence(gx, side, TEACH_STEPS)?;
        seq.truncate(40);
        seqs.push(seq);
    }
    Ok(seqs)
}

/// Jitters a waypoint uniformly by up to +-0.01 per coordinate.
fn jitter(rng: &mut ChaCha8Rng, p: [f64; 2]) -> [f64; 2] {
    let dx: f64 = rng.random_range(-0.01..=0.01);
    let dy: f64 = rng.random_range(-0.01..=0.01);
    [p[0] + dx, p[1] + dy]
}

fn gi_cycle(seed: u64) -> Result<Vec<Vec<[f64; DIMS]>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut seqs = Vec::new();
    for cat in [Category::Clockwise, Category::CounterClockwise] {
        let mut route = Route::default();
        route.push(super::mobile2d_teacher::BRANCH, cat);
        for k in 0..12 {
            let p = jitter(&mut rng, cycle_waypoint(cat, k));
            route.push(p, cat);
        }
        seqs.push(encode(&drive_clear(&route, 91)?, 0.0));
    }
    Ok(seqs)
}

/// One clockwise lap, the switch loop, `ccw_laps` counter-clockwise laps and a left reach,
/// driven for `steps` steps.
fn gi_composite(seed: u64, ccw_laps: usize, steps: usize) -> Result<Vec<Vec<[f64; DIMS]>>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gx = untrained_goal(&mut rng, 0.2, 0.45);
    let mut route = Route::default();
    route.push(super::mobile2d_teacher::BRANCH, Category::Clockwise);
    // One clockwise lap: left, top, right, bottom, back to the left.
    route.push_laps(Category::Clockwise, 1, 0);
    route.push(cycle_waypoint(Category::Clockwise, 0), Category::Clockwise);
    // Switch: a small loop west of the left waypoint (turning left, away from the obstacle),
    // then counter-clockwise laps: bottom, right, top, left.
    for p in COMPOSITE_SWITCH {
        route.push(p, Category::CounterClockwise);
    }
    for lap in 0..ccw_laps {
        if lap > 0 {
            route.push(COMPOSITE_RELAP, Category::CounterClockwise);
        }
        for k in [3usize, 2, 1, 0] {
            route.push(
                cycle_waypoint(Category::Clockwise, k),
                Category::CounterClockwise,
            );
        }
    }
    route.finish([gx, super::mobile2d_teacher::GOAL_Y], Category::Reach);
    Ok(vec![encode(&drive_clear(&route, steps)?, gx)])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn marker_values_match_the_spec() {
        assert!((marker(39, Some(39)) - 0.79788).abs() < 1e-5);
        assert!((marker(40, Some(39)) - 0.10798).abs() < 1e-5);
        assert!(marker(45, Some(39)) < 1e-10);
        assert_eq!(marker(39, None), 0.0);
    }

    #[test]
    fn shapes_of_every_set() {
        let expect = [
            ("a", 27, 70),
            ("ar", 25, 70),
            ("lr", 25, 70),
            ("lr2", 13, 70),
            ("lr4", 7, 70),
            ("lr8", 4, 70),
            ("gi_reach", 2, 40),
            ("gi_cycle", 2, 91),
            ("gi_composite", 1, 190),
            ("gi_composite_long", 1, 240),
        ];
        for (name, n, t) in expect {
            let d = dataset(name, 0).unwrap();
            assert_eq!(d.shape(), [n, t, DIMS], "{name}");
            assert_eq!(d.data.len(), n * t * DIMS);
        }
    }

    #[test]
    fn unknown_name_is_an_error() {
        let err = dataset("b", 0).unwrap_err();
        assert!(err.to_string().contains("unknown dataset"));
    }
}
