//! Dataset generation (spec "Goals and teaching trajectories"; paper Sec. 4.2: 120 grasp-place
//! and 80 grasp-swing trajectories, object at a random workspace position, place goal uniform
//! along the platform) and the generator report (success counts and every failure, with why).
//!
//! Sequence length [`SEQ_LEN`] = 100 rows at the control rate of 10 Hz (10 s; Experiment 1 used
//! 70). Each row holds 20 raw dims:
//!
//! | dims  | content |
//! |-------|---------|
//! | 0-13  | measured joint angles, rad: hip yaw, hip pitch, left arm (shoulder pitch, roll, yaw, elbow, wrist yaw, wrist pitch), right arm (same) |
//! | 14-15 | measured head pan, tilt, rad (exteroception) |
//! | 16    | g_alpha: place position along the platform, normalised to [-1, 1]; 0 for swinging |
//! | 17-18 | g_beta: one-hot (place, swing) |
//! | 19    | distal marker: N(t; t*, sd 0.5) at integer t, t* = the first row the placed object rests on the platform; zeros for swinging |
//!
//! Scaling into the softmax range [-1.25, 1.25]: dims 0-15 are mapped affinely per dim,
//! `scaled = -1 + 2 (raw - lo) / (hi - lo)`, with `lo`/`hi` the dim's minimum/maximum over the
//! generated dataset widened by 5% of the range on each side (so the data fill [-0.91, 0.91] and
//! plans may go a little beyond). `lo`/`hi` are part of the dataset ([`Scaling`]) and are needed
//! to turn a predicted row back into joint targets. Dims 16-19 are already in range and are
//! kept raw (`lo = -1, hi = 1`, identity).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::scene::{goal_xy, on_platform, rest_z_platform, WORKSPACE_X, WORKSPACE_Y};
use super::sim::{Goal, HumanoidWorld, Observation, WorldConfig};
use super::teacher::{run_episode, Episode, SEQ_LEN};
use crate::error::{Error, Result};

/// Raw dims per row.
pub const N_DIMS: usize = 20;
/// Dims scaled per dim (joints and head); the rest are kept raw.
pub const N_SCALED: usize = 16;
/// Paper's counts.
pub const N_PLACE: usize = 120;
pub const N_SWING: usize = 80;
/// Success tolerance of a place: final object centre within this of the goal (xy), metres.
pub const PLACE_TOL: f64 = 0.02;
/// Speed below which the object counts as at rest, m/s.
pub const REST_SPEED: f64 = 0.01;

/// Per-dim affine scaling.
#[derive(Debug, Clone, PartialEq)]
pub struct Scaling {
    pub lo: [f64; N_DIMS],
    pub hi: [f64; N_DIMS],
}

impl Scaling {
    /// Raw -> scaled.
    pub fn scale(&self, raw: &[f64; N_DIMS]) -> [f64; N_DIMS] {
        std::array::from_fn(|k| -1.0 + 2.0 * (raw[k] - self.lo[k]) / (self.hi[k] - self.lo[k]))
    }
    /// Scaled -> raw.
    pub fn unscale(&self, s: &[f64; N_DIMS]) -> [f64; N_DIMS] {
        std::array::from_fn(|k| self.lo[k] + (s[k] + 1.0) * 0.5 * (self.hi[k] - self.lo[k]))
    }
}

/// Outcome of one generated trajectory.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub index: usize,
    pub goal: Goal,
    pub object_start: [f64; 2],
    pub success: bool,
    /// Place: final xy distance to the goal, metres (NaN for swings).
    pub place_error: f64,
    /// Empty on success, else why it failed.
    pub reason: String,
}

/// One trajectory: raw rows and the teacher's record.
#[derive(Debug, Clone)]
pub struct Trajectory {
    pub raw: Vec<[f64; N_DIMS]>,
    pub episode: Episode,
    pub outcome: Outcome,
    /// Row of the distal step (place only).
    pub distal_step: Option<usize>,
}

/// The generated dataset.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub trajectories: Vec<Trajectory>,
    pub scaling: Scaling,
    pub seed: u64,
}

/// Generator settings.
#[derive(Debug, Clone)]
pub struct GenConfig {
    pub seed: u64,
    pub n_place: usize,
    pub n_swing: usize,
    pub world: WorldConfig,
    /// Worker threads (the result does not depend on it).
    pub threads: usize,
}

impl Default for GenConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            n_place: N_PLACE,
            n_swing: N_SWING,
            world: WorldConfig::default(),
            threads: 2,
        }
    }
}

/// The generator report.
#[derive(Debug, Clone)]
pub struct Report {
    pub n_place: usize,
    pub place_ok: usize,
    pub n_swing: usize,
    pub swing_ok: usize,
    /// Failed trajectories (index, goal, start, reason).
    pub failures: Vec<Outcome>,
    /// RMS and max place error over all place trajectories, metres.
    pub place_rms: f64,
    pub place_max: f64,
}

impl Report {
    pub fn place_rate(&self) -> f64 {
        self.place_ok as f64 / self.n_place.max(1) as f64
    }
    pub fn swing_rate(&self) -> f64 {
        self.swing_ok as f64 / self.n_swing.max(1) as f64
    }
}

impl std::fmt::Display for Report {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "grasp-place: {}/{} succeeded ({:.1}%), final error rms {:.2} cm, max {:.2} cm",
            self.place_ok,
            self.n_place,
            100.0 * self.place_rate(),
            100.0 * self.place_rms,
            100.0 * self.place_max
        )?;
        writeln!(
            f,
            "grasp-swing: {}/{} kept the object grasped ({:.1}%)",
            self.swing_ok,
            self.n_swing,
            100.0 * self.swing_rate()
        )?;
        for o in &self.failures {
            writeln!(
                f,
                "  FAILED #{} {:?} start ({:.3}, {:.3}): {}",
                o.index, o.goal, o.object_start[0], o.object_start[1], o.reason
            )?;
        }
        Ok(())
    }
}

/// The episodes' parameters, drawn in order from the seed: n_place (start, goal) then n_swing.
pub fn draw_tasks(seed: u64, n_place: usize, n_swing: usize) -> Vec<([f64; 2], Goal)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tasks = Vec::with_capacity(n_place + n_swing);
    for k in 0..n_place + n_swing {
        let x = rng.random_range(WORKSPACE_X[0]..=WORKSPACE_X[1]);
        let y = rng.random_range(WORKSPACE_Y[0]..=WORKSPACE_Y[1]);
        let goal = if k < n_place {
            Goal::Place(rng.random_range(-1.0..=1.0))
        } else {
            Goal::Swing
        };
        tasks.push(([x, y], goal));
    }
    tasks
}

/// Judges an episode and builds its raw rows.
pub fn evaluate(index: usize, ep: Episode) -> Trajectory {
    let goal = ep.goal;
    let (place_error, distal, reason) = match goal {
        Goal::Place(a) => check_place(&ep, a),
        Goal::Swing => (f64::NAN, None, check_swing(&ep)),
    };
    let raw = teaching_rows(&ep.observations, goal.vector(), distal);
    let outcome = Outcome {
        index,
        goal,
        object_start: ep.object_start,
        success: reason.is_empty(),
        place_error,
        reason,
    };
    Trajectory {
        raw,
        episode: ep,
        outcome,
        distal_step: distal,
    }
}

/// A place episode: the final error from the goal position, the distal step (the first step
/// after the release with the object at rest on the platform) and why it failed ("" if it
/// did not).
fn check_place(ep: &Episode, a: f64) -> (f64, Option<usize>, String) {
    let obs = &ep.observations;
    let [gx, gy] = goal_xy(a);
    let last = obs[obs.len() - 1];
    let p = last.object_position;
    let place_error = ((p[0] - gx).powi(2) + (p[1] - gy).powi(2)).sqrt();
    let release = ep.grasp_events.iter().rev().find(|e| !e.1).map(|e| e.0);
    let distal = release.and_then(|r| {
        (r + 1..obs.len()).find(|&t| {
            let o = &obs[t];
            o.object_speed < REST_SPEED
                && on_platform(o.object_position[0], o.object_position[1])
                && (o.object_position[2] - rest_z_platform()).abs() < 0.005
        })
    });
    let reason = if !ep.grasp_events.iter().any(|e| e.1) {
        "never grasped".into()
    } else if release.is_none() {
        "never released".into()
    } else if !on_platform(p[0], p[1]) || (p[2] - rest_z_platform()).abs() > 0.005 {
        format!("not resting on the platform (final centre {p:.3?})")
    } else if last.object_speed >= REST_SPEED {
        format!("not at rest (speed {:.3} m/s)", last.object_speed)
    } else if place_error > PLACE_TOL {
        format!(
            "final error {:.2} cm > {:.1} cm",
            100.0 * place_error,
            100.0 * PLACE_TOL
        )
    } else if distal.is_none() {
        "no distal step (never came to rest)".into()
    } else {
        String::new()
    };
    (place_error, distal, reason)
}

/// A swing episode: why it failed ("" if it did not): the grasp must come and hold to the end.
fn check_swing(ep: &Episode) -> String {
    let obs = &ep.observations;
    match ep.grasp_events.iter().find(|e| e.1).map(|e| e.0) {
        None => "never grasped".into(),
        Some(g) => {
            if let Some(r) = ep.grasp_events.iter().find(|e| !e.1 && e.0 >= g) {
                format!("grasp lost at step {}", r.0)
            } else if !obs[g + 1..].iter().all(|o| o.grasped) {
                "grasp not held to the end".into()
            } else {
                String::new()
            }
        }
    }
}

/// The raw teaching rows: 14 joints, 2 head angles, the 3-dim goal and the distal marker (the
/// Gaussian density around the distal step, sd 0.5; 0 throughout without one).
fn teaching_rows(obs: &[Observation], gvec: [f64; 3], distal: Option<usize>) -> Vec<[f64; N_DIMS]> {
    obs.iter()
        .enumerate()
        .map(|(t, o)| {
            let mut row = [0.0; N_DIMS];
            row[..14].copy_from_slice(&o.joints);
            row[14] = o.head[0];
            row[15] = o.head[1];
            row[16..19].copy_from_slice(&gvec);
            row[19] = distal.map_or(0.0, |ts| {
                let d = t as f64 - ts as f64;
                (-0.5 * (d / 0.5).powi(2)).exp() / (0.5 * (2.0 * std::f64::consts::PI).sqrt())
            });
            row
        })
        .collect()
}

/// One teaching trajectory: the teacher's episode for the object at `xy` and `goal` in a fresh
/// world, evaluated (`index` is its index in a dataset).
pub fn teach(world: &WorldConfig, xy: [f64; 2], goal: Goal, index: usize) -> Result<Trajectory> {
    let mut w = HumanoidWorld::new(world.clone(), xy, goal)?;
    Ok(evaluate(index, run_episode(&mut w)?))
}

/// The most trajectories one dataset may hold (16 KB of raw rows each: 1 GiB in all).
pub const MAX_TRAJECTORIES: usize = 1 << 16;

/// Generates the dataset (deterministic from `cfg.seed`; independent of `cfg.threads`).
pub fn generate(cfg: &GenConfig) -> Result<Dataset> {
    generate_until(cfg, &mut || false)
}

/// [`generate`] that ends early with [`Error::Interrupted`] once `stop` (called on the calling
/// thread about every 50 ms) returns true; the workers finish the trajectory they are on.
pub fn generate_until(cfg: &GenConfig, stop: &mut dyn FnMut() -> bool) -> Result<Dataset> {
    if cfg.threads == 0 {
        return Err(Error::Config("threads must be >= 1".into()));
    }
    let n = cfg.n_place.saturating_add(cfg.n_swing);
    if n > MAX_TRAJECTORIES {
        return Err(Error::Config(format!(
            "n_place + n_swing = {n}: a dataset holds at most {MAX_TRAJECTORIES} trajectories"
        )));
    }
    let tasks = draw_tasks(cfg.seed, cfg.n_place, cfg.n_swing);
    let mut slots: Vec<Option<Result<Trajectory>>> = (0..n).map(|_| None).collect();
    let next = AtomicUsize::new(0);
    let halt = AtomicBool::new(false);
    let results = std::sync::Mutex::new(&mut slots);
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..cfg.threads.min(n.max(1)))
            .map(|_| {
                s.spawn(|| loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n || halt.load(Ordering::Relaxed) {
                        break;
                    }
                    let (xy, goal) = tasks[i];
                    let r = teach(&cfg.world, xy, goal, i);
                    if let Ok(mut g) = results.lock() {
                        g[i] = Some(r);
                    }
                })
            })
            .collect();
        // until every worker has ended, normally or not (the scope then re-raises a panic)
        while !workers.iter().all(|w| w.is_finished()) {
            std::thread::sleep(std::time::Duration::from_millis(50));
            if !halt.load(Ordering::Relaxed) && stop() {
                halt.store(true, Ordering::Relaxed);
            }
        }
    });
    if halt.load(Ordering::Relaxed) {
        return Err(Error::Interrupted);
    }
    let mut trajectories = Vec::with_capacity(n);
    for s in slots {
        trajectories.push(s.ok_or_else(|| Error::InvalidArgument("worker failed".into()))??);
    }
    let scaling = fit_scaling(&trajectories);
    Ok(Dataset {
        trajectories,
        scaling,
        seed: cfg.seed,
    })
}

/// Per-dim scaling from the data (see the module docs).
pub fn fit_scaling(trajs: &[Trajectory]) -> Scaling {
    let mut lo = [-1.0; N_DIMS];
    let mut hi = [1.0; N_DIMS];
    for k in 0..N_SCALED {
        let mut mn = f64::INFINITY;
        let mut mx = f64::NEG_INFINITY;
        for t in trajs {
            for r in &t.raw {
                mn = mn.min(r[k]);
                mx = mx.max(r[k]);
            }
        }
        let span = (mx - mn).max(1e-3);
        lo[k] = mn - 0.05 * span;
        hi[k] = mx + 0.05 * span;
    }
    Scaling { lo, hi }
}

impl Dataset {
    /// The generator report.
    pub fn report(&self) -> Report {
        let mut r = Report {
            n_place: 0,
            place_ok: 0,
            n_swing: 0,
            swing_ok: 0,
            failures: Vec::new(),
            place_rms: 0.0,
            place_max: 0.0,
        };
        let mut sq = 0.0;
        for t in &self.trajectories {
            let o = &t.outcome;
            match o.goal {
                Goal::Place(_) => {
                    r.n_place += 1;
                    r.place_ok += o.success as usize;
                    sq += o.place_error * o.place_error;
                    r.place_max = r.place_max.max(o.place_error);
                }
                Goal::Swing => {
                    r.n_swing += 1;
                    r.swing_ok += o.success as usize;
                }
            }
            if !o.success {
                r.failures.push(o.clone());
            }
        }
        r.place_rms = (sq / r.n_place.max(1) as f64).sqrt();
        r
    }

    /// All trajectories scaled, `[n][SEQ_LEN][N_DIMS]` flattened row-major.
    pub fn scaled_flat(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.trajectories.len() * SEQ_LEN * N_DIMS);
        for t in &self.trajectories {
            for row in &t.raw {
                out.extend_from_slice(&self.scaling.scale(row));
            }
        }
        out
    }

    /// All trajectories raw, flattened like [`Self::scaled_flat`].
    pub fn raw_flat(&self) -> Vec<f64> {
        self.trajectories
            .iter()
            .flat_map(|t| t.raw.iter().flat_map(|r| r.iter().copied()))
            .collect()
    }
}
