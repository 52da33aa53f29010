//! Inverse kinematics for one hand: the project's own damped least squares (Levenberg-Marquardt)
//! on [`super::robot::forward_kinematics`] (spec "Goals and teaching trajectories": "rapier's
//! multibody inverse kinematics or the project's own damped least squares").
//!
//! The hip angles are fixed by the caller (the teacher chooses them); the solver moves the six
//! joints of one arm to put the palm centre at a target point with the palm normal and finger
//! direction near target directions. The residual is
//! `[w_pos (p - p*), w_normal (n - n*), w_finger (f - f*), w_rest (q - q_rest),
//! w_wrist (q_wrist_yaw - wrist_rest)]`; the fourth term is a weak pull toward a rest posture
//! that resolves the arm's redundancy smoothly, the last an optional pull of the wrist yaw that
//! picks one of two mirrored solutions where the solver would otherwise choose by chance.
//! Joint limits are enforced by clamping after each step. The result is used as motor targets
//! (the solver never touches the physics state).

use nalgebra::{SMatrix, SVector, Vector3};

use super::robot::{clamp_to_limits, forward_kinematics, palm_frame, N_JOINTS, WRIST_YAW};

/// What one hand should do.
#[derive(Debug, Clone, Copy)]
pub struct HandTarget {
    /// Palm centre, world frame.
    pub position: Vector3<f64>,
    /// Unit palm normal (from the palm into the object).
    pub normal: Vector3<f64>,
    /// Unit finger direction.
    pub fingers: Vector3<f64>,
}

/// Solver settings.
#[derive(Debug, Clone, Copy)]
pub struct IkParams {
    pub w_pos: f64,
    pub w_normal: f64,
    pub w_finger: f64,
    pub w_rest: f64,
    pub damping: f64,
    pub iterations: usize,
    /// Weight of the wrist-yaw pull (0: off).
    pub w_wrist: f64,
    /// The wrist yaw the pull draws toward, radians.
    pub wrist_rest: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            w_pos: 1.0,
            w_normal: 0.3,
            w_finger: 0.04,
            w_rest: 0.002,
            damping: 1e-4,
            iterations: 60,
            w_wrist: 0.0,
            wrist_rest: 0.0,
        }
    }
}

/// The outcome of a solve.
#[derive(Debug, Clone, Copy)]
pub struct IkResult {
    /// Palm position error after the solve, metres.
    pub position_error: f64,
    /// Angle between the palm normal and its target, radians.
    pub normal_error: f64,
}

const NR: usize = 13;

fn residual(
    q: &[f64; N_JOINTS],
    arm: usize,
    hand: usize,
    t: &HandTarget,
    rest: &[f64; 6],
    p: &IkParams,
) -> SVector<f64, NR> {
    let poses = forward_kinematics(q);
    let (c, n, f) = palm_frame(&poses[hand], hand);
    let mut r = SVector::<f64, NR>::zeros();
    let dp = (c - t.position) * p.w_pos;
    let dn = (n - t.normal) * p.w_normal;
    let df = (f - t.fingers) * p.w_finger;
    for k in 0..3 {
        r[k] = dp[k];
        r[3 + k] = dn[k];
        r[6 + k] = df[k];
    }
    // the rest term on the three shoulder joints only (the wrist stays free)
    for k in 0..3 {
        r[9 + k] = p.w_rest * (q[arm + k] - rest[k]);
    }
    r[12] = p.w_wrist * (q[arm + WRIST_YAW] - p.wrist_rest);
    r
}

/// Solves in place for the arm starting at joint `arm` (6 joints) carrying `hand`.
/// `q` holds all joint angles (hip and the other arm are kept); it is the warm start.
pub fn solve_arm(
    q: &mut [f64; N_JOINTS],
    arm: usize,
    hand: usize,
    target: &HandTarget,
    rest: &[f64; 6],
    params: &IkParams,
) -> IkResult {
    let h = 1e-6;
    for _ in 0..params.iterations {
        let r0 = residual(q, arm, hand, target, rest, params);
        let mut jac = SMatrix::<f64, NR, 6>::zeros();
        for k in 0..6 {
            let mut qp = *q;
            qp[arm + k] += h;
            let rk = residual(&qp, arm, hand, target, rest, params);
            jac.set_column(k, &((rk - r0) / h));
        }
        let jtj = jac.transpose() * jac + SMatrix::<f64, 6, 6>::identity() * params.damping;
        let g = jac.transpose() * r0;
        let Some(step) = jtj.lu().solve(&g) else {
            break;
        };
        let mut max_step: f64 = 0.0;
        for k in 0..6 {
            let s = step[k].clamp(-0.3, 0.3);
            q[arm + k] -= s;
            max_step = max_step.max(s.abs());
        }
        clamp_to_limits(&mut q[..]);
        if max_step < 1e-7 {
            break;
        }
    }
    let poses = forward_kinematics(q);
    let (c, n, _) = palm_frame(&poses[hand], hand);
    IkResult {
        position_error: (c - target.position).norm(),
        normal_error: n.dot(&target.normal).clamp(-1.0, 1.0).acos(),
    }
}
