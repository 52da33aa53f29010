//! The scene (spec "The scene"; paper Sec. 4.2): a table, the 36 cm x 31 cm workspace in front
//! of the robot where the object starts, a 42 cm wide goal platform fixed at the workspace's
//! far edge, and the object: a dynamic cylinder about 7 cm across and 12 cm tall.
//!
//! Frame as in [`super::robot`]: z up, the robot faces +x. The table top is the plane z = 0.
//! The workspace is the region of the object's centre: 36 cm across (y) and 31 cm deep (x).
//! The place goal is a point on the platform's centre line; its y ("along the platform's
//! width") is the goal g_alpha (normalised by [`GOAL_Y_MAX`] into [-1, 1]).

/// Table top height (the plane z = 0).
pub const TABLE_TOP: f64 = 0.0;
/// Table extent in x (near edge, far edge) and half width in y.
pub const TABLE_X: [f64; 2] = [0.0, 0.85];
pub const TABLE_HALF_Y: f64 = 0.60;
/// Table slab thickness.
pub const TABLE_THICK: f64 = 0.04;
/// The floor, 75 cm below the table top: an object pushed off the table comes to rest there
/// (its error stays finite) instead of falling for ever.
pub const FLOOR_Z: f64 = TABLE_TOP - 0.75;

/// Workspace (object centre) x range: 31 cm deep.
pub const WORKSPACE_X: [f64; 2] = [0.14, 0.45];
/// Workspace (object centre) y range: 36 cm across.
pub const WORKSPACE_Y: [f64; 2] = [-0.18, 0.18];

/// Goal platform: x range (10 cm deep), half width in y (42 cm wide), height above the table.
pub const PLATFORM_X: [f64; 2] = [0.49, 0.59];
pub const PLATFORM_HALF_Y: f64 = 0.21;
pub const PLATFORM_HEIGHT: f64 = 0.03;
/// Place goals lie on the platform's centre line x = this.
pub const GOAL_X: f64 = 0.54;
/// Place goals y in [-GOAL_Y_MAX, GOAL_Y_MAX]: the object (radius 3.5 cm) stays fully on
/// the 42 cm platform.
pub const GOAL_Y_MAX: f64 = 0.17;

/// The object: radius, half height, mass (kg), friction coefficient.
pub const OBJ_RADIUS: f64 = 0.035;
pub const OBJ_HALF_HEIGHT: f64 = 0.06;
pub const OBJ_MASS: f64 = 0.3;
pub const OBJ_FRICTION: f64 = 0.8;
/// Friction of the table and platform, and of the hands (rubber pads).
pub const SURFACE_FRICTION: f64 = 0.6;
pub const HAND_FRICTION: f64 = 1.2;

/// The object's resting centre height on the table.
pub fn rest_z_table() -> f64 {
    TABLE_TOP + OBJ_HALF_HEIGHT
}

/// The object's resting centre height on the platform.
pub fn rest_z_platform() -> f64 {
    TABLE_TOP + PLATFORM_HEIGHT + OBJ_HALF_HEIGHT
}

/// Whether (x, y) is a valid object start (inside the workspace).
pub fn in_workspace(x: f64, y: f64) -> bool {
    (WORKSPACE_X[0]..=WORKSPACE_X[1]).contains(&x) && (WORKSPACE_Y[0]..=WORKSPACE_Y[1]).contains(&y)
}

/// Whether the point (x, y) lies on the platform's top.
pub fn on_platform(x: f64, y: f64) -> bool {
    (PLATFORM_X[0]..=PLATFORM_X[1]).contains(&x) && y.abs() <= PLATFORM_HALF_Y
}

/// The goal's world (x, y) from the normalised goal g_alpha in [-1, 1].
pub fn goal_xy(g_alpha: f64) -> [f64; 2] {
    [GOAL_X, g_alpha * GOAL_Y_MAX]
}
