//! The scripted teacher (spec "Goals and teaching trajectories"): inverse kinematics for both
//! hands, phases approach -> grasp -> lift -> carry/place or swing, run in the physics world,
//! so the data are what the simulated robot really did.
//!
//! The teacher plans a path for the *hand pair*: a centre point `c` (between the palms) and a
//! half gap `w` (palm centre to `c`, along y); the left palm sits at `c + (0, w, 0)` facing -y,
//! the right at `c - (0, w, 0)` facing +y, fingers forward and slightly down. The rotation
//! about the palm normal (which tilts a held object) is only weakly constrained while carrying;
//! while putting the object down the finger direction is pulled strongly back to the one it had
//! at the grasp, so the object lands upright as it was picked up. `c` is [`GRASP_DZ`] above the
//! object's centre. Between keyframes
//! the path follows a minimum-jerk profile; every control step the hip angles follow from `c`
//! (a fixed heuristic: lean toward and turn to the hands), then each arm is solved by
//! [`super::ik::solve_arm`] (warm-started from the previous step) and the 14 angles are sent as
//! motor targets. From and back to the home posture the targets blend in joint space.
//!
//! While the object is held, `c` is the object's desired centre and the teacher closes a slow
//! loop on the measured object position (an integral correction, bounded to 5 cm), which
//! removes the arm's sag and the grasp offset.
//!
//! Timing, in control steps of 0.1 s ([`SEQ_LEN`] = 100 rows, 10 s):
//! - 0-2 hold home; 3-17 approach above the object (hands open); 18-25 descend;
//!   26-31 close (the grasp forms on firm contact); 32-39 lift by 12 cm;
//! - place: 40-59 carry above the goal; 60-67 lower onto the platform; 68-72 open the hands
//!   (this releases the object); 73-80 raise the hands; 81-92 back to home; hold;
//! - swing: 40-51 carry to the swing point [`SWING_XY`] (the workspace's centre line, 9 cm
//!   above the table rest height), 52-99 swing up and down about it, 10 cm peak to peak, period 12 steps
//!   (4 cycles; the amplitude ramps in over the first half period). Every swing happens at the
//!   same place, wherever the object started, so the swinging phases of the teaching
//!   trajectories agree with each other (the spec's swing metric compares a run with the
//!   closest teaching swing: swinging about the lift point left each teaching swing 0.021
//!   NRMSD from its closest neighbour, above the paper's 0.015; about one point 0.0025, and
//!   0.0013 with the arms in one IK branch, below).
//!
//! One IK branch: with the palm normals along the hand pair's axis, each arm has two mirrored
//! IK solutions (shoulder roll and wrist yaw of opposite signs), which meet near wrist yaw 0
//! (at the grasp). Left to the solver, the branch an arm took in the approach and again in the
//! lift depended on where the object was (the arm on the object's side took the + branch for
//! objects more than 7-9 cm off the centre line, with a ragged boundary), so the teaching set
//! was a discontinuous function of the object's position (nearby starts up to 1.5 rad apart
//! before the lift and 2.1 rad in it), which the network could not follow. A weak pull
//! ([`WRIST_PULL`]) draws both wrists' yaw toward [`WRIST_YAW_CARRY`] throughout, ramped in with
//! the approach, so every arm approaches, lifts, carries and swings in the same branch.

use nalgebra::Vector3;

use super::ik::{solve_arm, HandTarget, IkParams};
use super::robot::{
    clamp_to_limits, forward_kinematics, palm_frame, BASE, LEFT_ARM, LEFT_HAND, N_CMD, N_JOINTS,
    RIGHT_ARM, RIGHT_HAND,
};
use super::scene::{goal_xy, rest_z_platform, OBJ_HALF_HEIGHT, OBJ_RADIUS, TABLE_TOP};
use super::sim::{Goal, HumanoidWorld, Observation, HOME};
use crate::error::Result;

/// The wrist yaw both arms carry with (the same angle is the mirrored pose), radians.
pub const WRIST_YAW_CARRY: f64 = -0.85;
/// Weight of the wrist-yaw pull (palm position error is weighted 1 per metre).
pub const WRIST_PULL: f64 = 0.02;
/// The last step of the approach (the hands open, 8 cm above the object).
pub const APPROACH_END: usize = 17;
/// The last step of the lift.
pub const LIFT_END: usize = 39;

/// Rows per teaching trajectory (row 0 = the initial state, then one row per control step).
pub const SEQ_LEN: usize = 100;
/// Squeeze: the commanded half gap while grasping is the radius minus this (the motors press).
pub const SQUEEZE: f64 = 0.006;
/// Opening beyond the radius when approaching and after releasing.
pub const OPEN: f64 = 0.06;
/// The palms grasp this far above the object's centre (keeps the paddles clear of the table).
pub const GRASP_DZ: f64 = 0.0;
/// Lift height of the object above its rest height.
pub const LIFT: f64 = 0.12;
/// Swing amplitude (peak to peak) and period in control steps.
pub const SWING_PP: f64 = 0.10;
pub const SWING_PERIOD: usize = 12;
/// The object's centre (x, y) while swinging (at [`SWING_LIFT`] above its rest height).
pub const SWING_XY: [f64; 2] = [0.30, 0.0];
/// The object's centre this far above its rest height in the middle of the swing: 3 cm below
/// [`LIFT`] (swinging about the lift height ran the shoulders into their limits at the top of
/// the swing and lost 3 of 480 grasps, all of objects that started at the workspace's far edge;
/// none was lost 3 cm lower).
pub const SWING_LIFT: f64 = 0.09;
/// The last row of the carry to [`SWING_XY`]; the swing starts on the next.
pub const SWING_CARRY_END: usize = 51;

/// Weight of the finger-direction pull while putting the object down.
pub const PLACE_FINGER_WEIGHT: f64 = 0.5;
/// Control steps over which that pull ramps in.
pub const FINGER_RAMP: usize = 5;

/// Minimum-jerk interpolation factor for s in [0, 1].
pub fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// A hand-pair keyframe.
#[derive(Debug, Clone, Copy)]
struct Key {
    t: usize,
    c: Vector3<f64>,
    w: f64,
}

/// Piecewise min-jerk path through keyframes (held before the first and after the last).
fn path(keys: &[Key], t: usize) -> (Vector3<f64>, f64) {
    if t <= keys[0].t {
        return (keys[0].c, keys[0].w);
    }
    for k in keys.windows(2) {
        if t <= k[1].t {
            let s = min_jerk((t - k[0].t) as f64 / (k[1].t - k[0].t) as f64);
            return (
                k[0].c + (k[1].c - k[0].c) * s,
                k[0].w + (k[1].w - k[0].w) * s,
            );
        }
    }
    let last = keys[keys.len() - 1];
    (last.c, last.w)
}

/// The hip angles for hands centred at `c` (a fixed heuristic).
pub fn hip_for(c: &Vector3<f64>) -> [f64; 2] {
    let yaw = 0.6 * c.y.atan2(c.x - BASE[0]);
    let pitch = 0.15 + 1.0 * (c.x - 0.2) + 0.6 * (0.15 - c.z);
    [yaw.clamp(-0.5, 0.5), pitch.clamp(0.0, 0.65)]
}

/// Solves both arms for the hand pair (c, w); `q` is the warm start and the output.
/// Returns the larger palm position error.
/// `fingers`: (left, right) finger directions and their weight (`None`: the default,
/// forward and slightly down, weakly weighted). `wrist`: the wrist-yaw pull (target, weight)
/// for both arms ([`IkParams::wrist_rest`], [`IkParams::w_wrist`]).
pub fn solve_pair(
    q: &mut [f64; N_JOINTS],
    c: &Vector3<f64>,
    w: f64,
    fingers: Option<([Vector3<f64>; 2], f64)>,
    wrist: (f64, f64),
) -> f64 {
    let hip = hip_for(c);
    q[0] = hip[0];
    q[1] = hip[1];
    let mut params = IkParams::default();
    (params.wrist_rest, params.w_wrist) = wrist;
    let (fl, fr) = match fingers {
        Some((f, weight)) => {
            params.w_finger = weight;
            (f[0], f[1])
        }
        None => {
            let f = default_fingers();
            (f, f)
        }
    };
    let rest = [
        HOME[LEFT_ARM],
        HOME[LEFT_ARM + 1],
        HOME[LEFT_ARM + 2],
        0.0,
        0.0,
        0.0,
    ];
    let left = HandTarget {
        position: c + Vector3::new(0.0, w, 0.0),
        normal: Vector3::new(0.0, -1.0, 0.0),
        fingers: fl,
    };
    let right = HandTarget {
        position: c - Vector3::new(0.0, w, 0.0),
        normal: Vector3::new(0.0, 1.0, 0.0),
        fingers: fr,
    };
    let el = solve_arm(q, LEFT_ARM, LEFT_HAND, &left, &rest, &params);
    let er = solve_arm(q, RIGHT_ARM, RIGHT_HAND, &right, &rest, &params);
    clamp_to_limits(&mut q[..]);
    el.position_error.max(er.position_error)
}

/// The hand-pair centre and half gap of a posture (FK).
pub fn pair_of(q: &[f64; N_JOINTS]) -> (Vector3<f64>, f64) {
    let p = forward_kinematics(q);
    let (l, _, _) = palm_frame(&p[LEFT_HAND], LEFT_HAND);
    let (r, _, _) = palm_frame(&p[RIGHT_HAND], RIGHT_HAND);
    ((l + r) / 2.0, (l - r).norm() / 2.0)
}

/// What the teacher recorded for one episode.
#[derive(Debug, Clone)]
pub struct Episode {
    pub object_start: [f64; 2],
    pub goal: Goal,
    /// One observation per row ([`SEQ_LEN`] rows; row 0 before the first step).
    pub observations: Vec<Observation>,
    /// The 14 motor targets sent at each step (`SEQ_LEN - 1` rows).
    pub targets: Vec<[f64; N_CMD]>,
    /// (step, grasped?) grasp/release events.
    pub grasp_events: Vec<(usize, bool)>,
    /// Largest IK palm error over the episode, metres.
    pub max_ik_error: f64,
    /// Physics sanity measurements of the episode.
    pub diagnostics: super::sim::Diagnostics,
    /// IK palm error per step (0 on the joint-space blend back home), metres.
    pub ik_errors: Vec<f64>,
}

/// Runs the teacher for one episode in a fresh world.
pub fn run_episode(world: &mut HumanoidWorld) -> Result<Episode> {
    let obs0 = world.observe();
    let goal = world.goal();
    let start = [obs0.object_position[0], obs0.object_position[1]];
    let (keys, back_home_from) = key_frames(start, goal);
    let mut state = TeacherState::new();
    let mut observations = vec![obs0];
    let mut targets = Vec::with_capacity(SEQ_LEN - 1);
    let mut ik_errors = Vec::with_capacity(SEQ_LEN - 1);
    for t in 1..SEQ_LEN {
        let (c, w) = match goal {
            Goal::Swing if t > SWING_CARRY_END => (swing_point(t), OBJ_RADIUS - SQUEEZE),
            _ => path(&keys, t),
        };
        let c = state.corrected(c, &world.observe(), &keys, goal, t);
        let (cmd, e) = match back_home_from {
            Some(t0) if t > t0 => (state.home_blend(t - t0), 0.0),
            _ => state.solve(c, w, goal, t),
        };
        ik_errors.push(e);
        let tgt: [f64; N_CMD] = std::array::from_fn(|i| cmd[i]);
        world.step(&tgt)?;
        targets.push(tgt);
        observations.push(world.observe());
    }
    Ok(Episode {
        object_start: start,
        goal,
        observations,
        targets,
        grasp_events: world.grasp_events().to_vec(),
        max_ik_error: ik_errors.iter().fold(0.0, |m: f64, &e| m.max(e)),
        ik_errors,
        diagnostics: world.diagnostics(),
    })
}

/// What the teacher carries from step to step.
struct TeacherState {
    /// The IK's current joint angles (warm start of the next solve).
    q: [f64; N_JOINTS],
    /// Correction of the palm target for where the grasped object really is.
    bias: Vector3<f64>,
    /// The last IK solution (start of the blend back home).
    last_ik: [f64; N_JOINTS],
    /// The fingers' directions at the grasp (step 32), kept while placing.
    grasp_fingers: Option<[Vector3<f64>; 2]>,
}

impl TeacherState {
    fn new() -> Self {
        Self {
            q: HOME,
            bias: Vector3::zeros(),
            last_ik: HOME,
            grasp_fingers: None,
        }
    }

    /// The palm target `c` corrected for the grasped object's offset: while carrying, half the
    /// previous step's error is added to the bias (at most 5 cm); while swinging it is frozen
    /// (a lagging loop would amplify the swing); up to step 31 (before the grasp) it is reset;
    /// after it, with nothing grasped, it is kept but not applied.
    fn corrected(
        &mut self,
        c: Vector3<f64>,
        obs: &Observation,
        keys: &[Key],
        goal: Goal,
        t: usize,
    ) -> Vector3<f64> {
        let swinging = matches!(goal, Goal::Swing) && t > SWING_CARRY_END;
        if obs.grasped && t > 31 && !swinging {
            let p = Vector3::from(obs.object_position) + Vector3::new(0.0, 0.0, GRASP_DZ);
            let desired_prev = path_or_swing(keys, goal, t - 1);
            self.bias += (desired_prev - p) * 0.5;
            let n = self.bias.norm();
            if n > 0.05 {
                self.bias *= 0.05 / n;
            }
            c + self.bias
        } else if swinging {
            c + self.bias
        } else {
            if t <= 31 {
                self.bias = Vector3::zeros();
            }
            c
        }
    }

    /// The joint-space blend from the last IK solution back home, `s` steps into it (12 steps,
    /// minimum jerk).
    fn home_blend(&self, s: usize) -> [f64; N_JOINTS] {
        let s = min_jerk(s as f64 / 12.0);
        std::array::from_fn(|i| self.last_ik[i] + (HOME[i] - self.last_ik[i]) * s)
    }

    /// The IK command for palm centre `c` and grip width `w` at step `t`, with its palm error.
    /// Rows 0-2 hold home and the approach is blended in from it.
    fn solve(&mut self, c: Vector3<f64>, w: f64, goal: Goal, t: usize) -> ([f64; N_JOINTS], f64) {
        if t == 32 {
            self.grasp_fingers = Some(finger_dirs(&self.q));
        }
        let fingers = match (goal, self.grasp_fingers) {
            (Goal::Place(_), Some(f)) if t > 59 => Some(place_fingers(f, t)),
            _ => None,
        };
        let e = solve_pair(&mut self.q, &c, w, fingers, wrist_pull(t));
        self.last_ik = self.q;
        let q = self.q;
        if t <= APPROACH_END {
            // rows 0-2 hold home: s = 0 up to t = 2 (`t - 2` in usize wrapped at t = 1 and sent
            // the full approach posture for one step: a jerk in every trajectory of the session
            // 1-5 datasets)
            let s = approach_blend(t);
            (std::array::from_fn(|i| HOME[i] + (q[i] - HOME[i]) * s), e)
        } else {
            (q, e)
        }
    }
}

/// A key frame: palm centre `c` and grip width `w` at step `t`.
fn key(t: usize, c: Vector3<f64>, w: f64) -> Key {
    Key { t, c, w }
}

/// The palm centre's and grip width's key frames ([`path`]): approach, grasp, lift, then the
/// goal's carry (place: above the goal, down, release, up; swing: to the swing's centre).
/// Returns them with the step after which a place blends back home in joint space.
fn key_frames(start: [f64; 2], goal: Goal) -> (Vec<Key>, Option<usize>) {
    let zg = TABLE_TOP + OBJ_HALF_HEIGHT + GRASP_DZ;
    let r = OBJ_RADIUS;
    let o = Vector3::new(start[0], start[1], zg);
    let pre = o + Vector3::new(0.0, 0.0, 0.08);
    let lifted = o + Vector3::new(0.0, 0.0, LIFT);
    let mut keys = vec![
        key(APPROACH_END, pre, r + OPEN),
        key(25, o, r + OPEN),
        key(31, o, r - SQUEEZE),
        key(LIFT_END, lifted, r - SQUEEZE),
    ];
    let mut back_home_from = None;
    match goal {
        Goal::Place(a) => {
            let [gx, gy] = goal_xy(a);
            let zp = rest_z_platform() + GRASP_DZ;
            let above = Vector3::new(gx, gy, zp + 0.10);
            let down = Vector3::new(gx, gy, zp + 0.003);
            keys.push(key(59, above, r - SQUEEZE));
            keys.push(key(67, down, r - SQUEEZE));
            keys.push(key(72, down, r + OPEN));
            keys.push(key(80, down + Vector3::new(0.0, 0.0, 0.10), r + OPEN));
            back_home_from = Some(80);
        }
        Goal::Swing => keys.push(key(SWING_CARRY_END, swing_centre(), r - SQUEEZE)),
    }
    (keys, back_home_from)
}

fn path_or_swing(keys: &[Key], goal: Goal, t: usize) -> Vector3<f64> {
    match goal {
        Goal::Swing if t > SWING_CARRY_END => swing_point(t),
        _ => path(keys, t).0,
    }
}

/// The hand-pair centre the swing is about: [`SWING_XY`], [`SWING_LIFT`] above the rest height.
fn swing_centre() -> Vector3<f64> {
    Vector3::new(
        SWING_XY[0],
        SWING_XY[1],
        TABLE_TOP + OBJ_HALF_HEIGHT + GRASP_DZ + SWING_LIFT,
    )
}

/// The swing path (t > [`SWING_CARRY_END`]): up and down about [`swing_centre`], `SWING_PP`
/// peak to peak, the amplitude ramping in over the first half period.
fn swing_point(t: usize) -> Vector3<f64> {
    let s = (t - SWING_CARRY_END) as f64;
    let ph = 2.0 * std::f64::consts::PI * s / SWING_PERIOD as f64;
    let ramp = (s / (SWING_PERIOD as f64 / 2.0)).min(1.0);
    swing_centre() + Vector3::new(0.0, 0.0, 0.5 * SWING_PP * ramp * ph.sin())
}

/// The finger direction the IK asks for when nothing else is set: forward and slightly down.
fn default_fingers() -> Vector3<f64> {
    Vector3::new(1.0, 0.0, -0.15).normalize()
}

/// The approach's home-to-target blend at step `t`: 0 up to step 2, min-jerk to 1 at
/// [`APPROACH_END`].
fn approach_blend(t: usize) -> f64 {
    min_jerk(t.saturating_sub(2) as f64 / (APPROACH_END - 2) as f64)
}

/// The wrist-yaw pull at step `t` as (target, weight): toward [`WRIST_YAW_CARRY`] for the
/// whole IK-driven episode, the target ramping in from 0 (home's yaw) with
/// [`approach_blend`], so no joint jumps.
fn wrist_pull(t: usize) -> (f64, f64) {
    (WRIST_YAW_CARRY * approach_blend(t), WRIST_PULL)
}

/// Putting down (t > 59): the finger directions pulled back to the grasp's, `weight`
/// [`PLACE_FINGER_WEIGHT`], ramped in from the default direction and weight over
/// [`FINGER_RAMP`] steps (min-jerk), so the wrists turn over several steps instead of jumping
/// (a switch in one step turned a wrist by up to 0.7 rad in 0.1 s).
fn place_fingers(grasp: [Vector3<f64>; 2], t: usize) -> ([Vector3<f64>; 2], f64) {
    let s = min_jerk(t.saturating_sub(59) as f64 / FINGER_RAMP as f64);
    let d = default_fingers();
    let w0 = IkParams::default().w_finger;
    let f = grasp.map(|g| (d * (1.0 - s) + g * s).normalize());
    (f, w0 + (PLACE_FINGER_WEIGHT - w0) * s)
}

/// The two hands' finger directions of a posture (FK).
fn finger_dirs(q: &[f64; N_JOINTS]) -> [Vector3<f64>; 2] {
    let p = forward_kinematics(q);
    [
        palm_frame(&p[LEFT_HAND], LEFT_HAND).2,
        palm_frame(&p[RIGHT_HAND], RIGHT_HAND).2,
    ]
}
