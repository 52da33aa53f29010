//! The head's tracking controller (spec "The robot"; paper Sec. 4.2: "The object position is
//! constantly tracked by controlling the pitch and yaw of the camera head to keep the target
//! object centred in the camera's field of view"). The head is not commanded by the network.
//!
//! The camera's optical centre lies on the pan and tilt axes (they intersect at the tilt
//! joint), so the angles that centre a point in the view have a closed form in the neck frame
//! (the torso frame moved to the tilt joint): pan = atan2(v_y, v_x), tilt = atan2(-v_z, |v_xy|)
//! (tilt > 0 looks down). Each physics substep the controller sets these as the head's motor
//! targets; the head's *measured* joint angles, which lag behind a moving object, are the
//! 2-dim exteroception. Optional Gaussian tracking noise (radians, drawn once per control
//! step) stands in for the vision system's imprecision.

use nalgebra::{Isometry3, Vector3};

use super::robot::{HEAD_TILT_OFFSET, JOINTS, NECK};

/// Pan and tilt angles that centre world point `target` in the camera, given the torso link's
/// world pose (the parent of the pan joint). Clamped to the head's joint limits.
pub fn tracking_angles(torso: &Isometry3<f64>, target: &Vector3<f64>) -> [f64; 2] {
    let local = torso.inverse_transform_point(&(*target).into()).coords
        - Vector3::new(0.0, 0.0, NECK + HEAD_TILT_OFFSET);
    let pan = local.y.atan2(local.x);
    let tilt = (-local.z).atan2((local.x * local.x + local.y * local.y).sqrt());
    let [plo, phi] = JOINTS[super::robot::HEAD_PAN].limits;
    let [tlo, thi] = JOINTS[super::robot::HEAD_TILT].limits;
    [pan.clamp(plo, phi), tilt.clamp(tlo, thi)]
}
