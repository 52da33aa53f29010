//! Bimanual grasping (spec "The scene": "a grasp may be held by a joint created when both hands
//! touch it and squeeze, released on placing: a standard simulation simplification").
//!
//! The rule used here, stated once:
//! - **Grasp.** When no grasp is held, the commanded posture squeezes (the commanded palm gap is
//!   below the object's diameter) and, after a physics substep, *both* hand paddles are in
//!   active contact with the cylinder and each contact pushed with at least
//!   [`GRASP_MIN_FORCE`] newtons (a firm two-handed squeeze, not a brush), a fixed impulse joint
//!   is created between the **left** hand's body and the cylinder at their current relative pose
//!   (no snapping). Contacts between the left hand and the object are then handled by the joint;
//!   the right hand keeps touching through ordinary contacts.
//! - **Release.** When a grasp is held and the *commanded* posture (forward kinematics of the
//!   current joint targets) opens the hands, i.e. the distance between the two palm centres
//!   exceeds the object's diameter by more than a margin, the joint is removed: the margin is
//!   [`RELEASE_MARGIN_SUPPORTED`] when the object's bottom is within [`SUPPORT_DIST`] of the
//!   surface below it (it is being put down: loosening the hands lets go, so the held hand does
//!   not drag the object sideways), [`RELEASE_MARGIN`] in the air. Placing is therefore "lower the
//!   object, then open the hands"; opening wide in the air drops it.
//!
//! Otherwise the object moves only by contact and gravity.

/// Minimum normal force per hand for a firm grasp, newtons.
pub const GRASP_MIN_FORCE: f64 = 2.0;
/// Commanded palm gap beyond the object's diameter that releases the grasp in the air, metres.
/// Wide enough that the few-cm posture errors of a planned (not scripted) lift and carry do not
/// drop the object (2 cm did: held objects fell 5-7 steps into the lift in 2A runs); opening the
/// hands that far is unambiguous.
pub const RELEASE_MARGIN: f64 = 0.05;
/// The same margin when the object is supported, metres.
pub const RELEASE_MARGIN_SUPPORTED: f64 = 0.004;
/// Object bottom height above the surface below it that counts as supported, metres.
pub const SUPPORT_DIST: f64 = 0.01;

/// Whether a grasp forms: both hands' contact forces (newtons; `None` = no active contact) are
/// firm and the commanded palm gap squeezes (is below the object's diameter `2 radius`). The
/// squeeze condition and the release margin give the rule a hysteresis (no chatter).
pub fn is_firm(
    left_force: Option<f64>,
    right_force: Option<f64>,
    commanded_gap: f64,
    radius: f64,
) -> bool {
    commanded_gap < 2.0 * radius
        && matches!((left_force, right_force), (Some(l), Some(r)) if l >= GRASP_MIN_FORCE && r >= GRASP_MIN_FORCE)
}

/// Whether the commanded palm gap (metres) opens the hands enough to release an object of
/// radius `radius`; `supported` = the object rests (nearly) on a surface.
pub fn opens(commanded_gap: f64, radius: f64, supported: bool) -> bool {
    let margin = if supported {
        RELEASE_MARGIN_SUPPORTED
    } else {
        RELEASE_MARGIN
    };
    commanded_gap > 2.0 * radius + margin
}
