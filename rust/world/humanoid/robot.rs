//! The robot: a fixed base, a 2-DOF hip, two 6-DOF arms and a 2-DOF head (spec "The robot";
//! paper Sec. 4.2: 2 hip joints + 6 per arm = 14 proprioceptive angles, head pan/tilt = exteroception).
//!
//! One table ([`JOINTS`]) describes the kinematic tree. It is used twice: to build the rapier
//! multibody (reduced coordinates, one revolute joint per entry, position motor + limits) and
//! for the project's own forward kinematics ([`forward_kinematics`]) used by the IK teacher.
//! Both use the same convention, so the two agree (a test checks this):
//!
//! `pose(child) = pose(parent) * Translation(anchor) * Rotation(axis, q)`;
//! each link body's origin sits on its joint.
//!
//! Frame: z up, the robot faces +x, its left is +y. At q = 0 the arms hang straight down and
//! the head looks along +x. Angles in radians. Sign conventions (same angle = mirrored pose
//! on the two arms): shoulder pitch > 0 raises the arm forward, shoulder roll > 0 abducts
//! (outward), elbow > 0 flexes, hip pitch > 0 leans forward, head tilt > 0 looks down.

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// Number of commanded joints (network proprioception): 2 hip + 6 left arm + 6 right arm.
pub const N_CMD: usize = 14;
/// All joints of the multibody: the 14 commanded ones, then head pan (14) and head tilt (15).
pub const N_JOINTS: usize = 16;
/// Index of the head pan joint.
pub const HEAD_PAN: usize = 14;
/// Index of the head tilt joint.
pub const HEAD_TILT: usize = 15;
/// First joint of the left arm (6 joints: shoulder pitch, roll, yaw, elbow, wrist yaw, wrist pitch).
pub const LEFT_ARM: usize = 2;
/// First joint of the right arm.
pub const RIGHT_ARM: usize = 8;
/// The wrist yaw's place among an arm's six joints (`LEFT_ARM + WRIST_YAW` is the left one).
pub const WRIST_YAW: usize = 4;

/// World position of the fixed base (the hip joints' centre), metres.
pub const BASE: [f64; 3] = [-0.10, 0.0, 0.02];
/// Torso length from the hip to the shoulder line.
pub const TORSO_LEN: f64 = 0.40;
/// Half the shoulder width (shoulder joints at y = +-this).
pub const SHOULDER_HALF_WIDTH: f64 = 0.17;
/// Upper arm length (spec: about 0.28 m).
pub const UPPER_ARM: f64 = 0.28;
/// Forearm length, elbow to wrist (spec: about 0.26 m).
pub const FOREARM: f64 = 0.26;
/// Hand paddle half extents in the hand frame: x (width), y (thickness), z (length).
pub const HAND_HALF: [f64; 3] = [0.04, 0.0125, 0.06];
/// Hand paddle centre below the wrist pitch joint (along the hand's -z).
pub const HAND_OFFSET: f64 = 0.07;
/// Neck (head pan joint) height above the hip, on the torso axis.
pub const NECK: f64 = 0.48;
/// Head tilt joint above the pan joint; the camera's optical centre sits on this point.
pub const HEAD_TILT_OFFSET: f64 = 0.06;

/// One revolute joint of the tree.
#[derive(Debug, Clone, Copy)]
pub struct JointDef {
    /// Name, for reports.
    pub name: &'static str,
    /// Parent joint index (its child link), or `None` for the fixed base.
    pub parent: Option<usize>,
    /// Joint position in the parent link's frame.
    pub anchor: [f64; 3],
    /// Rotation axis in the parent link's frame (unit).
    pub axis: [f64; 3],
    /// Lower and upper limit, radians.
    pub limits: [f64; 2],
    /// Motor force (torque) limit, N m.
    pub max_torque: f64,
}

const fn j(
    name: &'static str,
    parent: Option<usize>,
    anchor: [f64; 3],
    axis: [f64; 3],
    limits: [f64; 2],
    max_torque: f64,
) -> JointDef {
    JointDef {
        name,
        parent,
        anchor,
        axis,
        limits,
        max_torque,
    }
}

/// The kinematic tree, in generalized-coordinate order. The right arm mirrors the left
/// (axes mirrored as pseudo-vectors: (x, y, z) -> (-x, y, -z)).
pub const JOINTS: [JointDef; N_JOINTS] = [
    j(
        "hip_yaw",
        None,
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [-0.6, 0.6],
        300.0,
    ),
    j(
        "hip_pitch",
        Some(0),
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [-0.2, 0.7],
        300.0,
    ),
    // left arm
    j(
        "l_shoulder_pitch",
        Some(1),
        [0.0, SHOULDER_HALF_WIDTH, TORSO_LEN],
        [0.0, -1.0, 0.0],
        [-0.8, 2.8],
        150.0,
    ),
    j(
        "l_shoulder_roll",
        Some(2),
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [-1.0, 1.5],
        150.0,
    ),
    j(
        "l_shoulder_yaw",
        Some(3),
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [-1.8, 1.8],
        100.0,
    ),
    j(
        "l_elbow",
        Some(4),
        [0.0, 0.0, -UPPER_ARM],
        [0.0, -1.0, 0.0],
        [0.0, 2.5],
        100.0,
    ),
    j(
        "l_wrist_yaw",
        Some(5),
        [0.0, 0.0, -FOREARM],
        [0.0, 0.0, 1.0],
        [-2.0, 2.0],
        50.0,
    ),
    j(
        "l_wrist_pitch",
        Some(6),
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [-1.3, 1.3],
        50.0,
    ),
    // right arm
    j(
        "r_shoulder_pitch",
        Some(1),
        [0.0, -SHOULDER_HALF_WIDTH, TORSO_LEN],
        [0.0, -1.0, 0.0],
        [-0.8, 2.8],
        150.0,
    ),
    j(
        "r_shoulder_roll",
        Some(8),
        [0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [-1.0, 1.5],
        150.0,
    ),
    j(
        "r_shoulder_yaw",
        Some(9),
        [0.0, 0.0, 0.0],
        [0.0, 0.0, -1.0],
        [-1.8, 1.8],
        100.0,
    ),
    j(
        "r_elbow",
        Some(10),
        [0.0, 0.0, -UPPER_ARM],
        [0.0, -1.0, 0.0],
        [0.0, 2.5],
        100.0,
    ),
    j(
        "r_wrist_yaw",
        Some(11),
        [0.0, 0.0, -FOREARM],
        [0.0, 0.0, -1.0],
        [-2.0, 2.0],
        50.0,
    ),
    j(
        "r_wrist_pitch",
        Some(12),
        [0.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [-1.3, 1.3],
        50.0,
    ),
    // head (not commanded by the network: the tracking controller drives it)
    j(
        "head_pan",
        Some(1),
        [0.0, 0.0, NECK],
        [0.0, 0.0, 1.0],
        [-1.4, 1.4],
        20.0,
    ),
    j(
        "head_tilt",
        Some(14),
        [0.0, 0.0, HEAD_TILT_OFFSET],
        [0.0, 1.0, 0.0],
        [-0.7, 1.4],
        20.0,
    ),
];

/// Index of the left hand link (the left wrist pitch joint's child).
pub const LEFT_HAND: usize = LEFT_ARM + 5;
/// Index of the right hand link.
pub const RIGHT_HAND: usize = RIGHT_ARM + 5;

/// Pose of the fixed base.
pub fn base_pose() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(BASE[0], BASE[1], BASE[2]),
        UnitQuaternion::identity(),
    )
}

/// `Translation(anchor) * Rotation(axis, q)` of joint `i`.
pub fn joint_transform(i: usize, q: f64) -> Isometry3<f64> {
    let d = &JOINTS[i];
    let axis = Unit::new_normalize(Vector3::new(d.axis[0], d.axis[1], d.axis[2]));
    Isometry3::from_parts(
        Translation3::new(d.anchor[0], d.anchor[1], d.anchor[2]),
        UnitQuaternion::from_axis_angle(&axis, q),
    )
}

/// World poses of all 16 links (each link = child body of its joint) at joint angles `q`.
pub fn forward_kinematics(q: &[f64; N_JOINTS]) -> [Isometry3<f64>; N_JOINTS] {
    let mut out = [Isometry3::identity(); N_JOINTS];
    for i in 0..N_JOINTS {
        let parent = match JOINTS[i].parent {
            Some(p) => out[p],
            None => base_pose(),
        };
        out[i] = parent * joint_transform(i, q[i]);
    }
    out
}

/// Sign of the hand's palm normal along its local y: the left palm faces -y (toward the
/// body's midline at q = 0), the right palm +y.
pub fn palm_sign(hand: usize) -> f64 {
    if hand == LEFT_HAND {
        -1.0
    } else {
        1.0
    }
}

/// World position of the palm centre (the inner face's centre) and the palm's outward normal
/// (pointing from the hand into whatever it grasps), and the finger direction.
pub fn palm_frame(
    hand_pose: &Isometry3<f64>,
    hand: usize,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let s = palm_sign(hand);
    let local_centre = Vector3::new(0.0, s * HAND_HALF[1], -HAND_OFFSET);
    let centre = hand_pose.transform_point(&local_centre.into()).coords;
    let normal = hand_pose.rotation * Vector3::new(0.0, s, 0.0);
    let fingers = hand_pose.rotation * Vector3::new(0.0, 0.0, -1.0);
    (centre, normal, fingers)
}

/// Clamps each joint angle into its limits.
pub fn clamp_to_limits(q: &mut [f64]) {
    for (i, v) in q.iter_mut().enumerate() {
        let [lo, hi] = JOINTS[i].limits;
        *v = v.clamp(lo, hi);
    }
}
