//! The scripted teacher of Experiment 1 (paper Sec. 4.1, Fig. 7 and 9; spec `world-2d.md`,
//! "Teaching trajectories"): routes of waypoints, driven through the physics world by the
//! controller of [`super::mobile2d_controller`].
//!
//! - Reaching: from the start, through the branch point (0.5, 0.2), a via point left (0.25, 0.5)
//!   or right (0.75, 0.5), to the goal (gx, 0.9) with slow-to-stop; then the agent stays.
//! - Cycling: through the branch point, then around the obstacle through four waypoints. The
//!   waypoints were read off the authors' cycling rows (the controller driven through them
//!   reproduces those rows to rounding): clockwise left (0.25, 0.5), top (0.5, 0.62),
//!   right (0.75, 0.51), bottom (0.5, 0.40), repeated; counter-clockwise is its mirror in x.
//!
//! Arrival at a waypoint (fitted to the authors' data, which it reproduces for every row): after
//! a step, the waypoint counts as reached when it lies within half the step just taken, or (our
//! fallback, for longer sequences) when the agent has passed its closest approach to it. On the
//! final leg the agent slows to a stop (speed / 1.4 per step) once within two steps of the goal.

use super::mobile2d::Mobile2D;
use super::mobile2d_controller::{Controller, CRUISE};
use crate::error::{Error, Result};

/// The branch point every route passes first.
pub const BRANCH: [f64; 2] = [0.5, 0.2];
/// The via point left of the obstacle.
pub const VIA_LEFT: [f64; 2] = [0.25, 0.5];
/// The via point right of the obstacle.
pub const VIA_RIGHT: [f64; 2] = [0.75, 0.5];
/// The y coordinate of the goal line.
pub const GOAL_Y: f64 = 0.9;
/// Clockwise cycling waypoints, starting on the left.
pub const CW_WAYPOINTS: [[f64; 2]; 4] = [[0.25, 0.5], [0.5, 0.62], [0.75, 0.51], [0.5, 0.40]];

/// Which side of the obstacle a route passes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

impl Side {
    /// The via point on this side.
    pub fn via(self) -> [f64; 2] {
        match self {
            Side::Left => VIA_LEFT,
            Side::Right => VIA_RIGHT,
        }
    }
}

/// The goal category of a sequence (goal dim 4 of the data).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Category {
    /// Reach a goal on the goal line (+1).
    Reach,
    /// Cycle clockwise around the obstacle (0).
    Clockwise,
    /// Cycle counter-clockwise around the obstacle (-1).
    CounterClockwise,
}

impl Category {
    /// The value of the category dim: +1 reach, 0 clockwise, -1 counter-clockwise.
    pub fn value(self) -> f64 {
        match self {
            Category::Reach => 1.0,
            Category::Clockwise => 0.0,
            Category::CounterClockwise => -1.0,
        }
    }
}

/// One waypoint of a route.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leg {
    pub target: [f64; 2],
    /// The final leg: slow to a stop at the target, then stay.
    pub last: bool,
    /// The goal category this leg belongs to (labels composite sequences step by step).
    pub category: Category,
}

/// A list of legs driven in order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Route {
    pub legs: Vec<Leg>,
}

impl Route {
    /// Reaching (gx, 0.9) through the via point on `side`.
    pub fn reach(goal_x: f64, side: Side) -> Self {
        let mut r = Route::default();
        r.push(BRANCH, Category::Reach);
        r.push(side.via(), Category::Reach);
        r.finish([goal_x, GOAL_Y], Category::Reach);
        r
    }

    /// Cycling `laps` times around the obstacle after the branch point, clockwise (left side
    /// first) or counter-clockwise (right side first).
    pub fn cycle(category: Category, laps: usize) -> Self {
        let mut r = Route::default();
        r.push(BRANCH, category);
        r.push_laps(category, laps, 0);
        r
    }

    /// Appends a waypoint.
    pub fn push(&mut self, target: [f64; 2], category: Category) {
        self.legs.push(Leg {
            target,
            last: false,
            category,
        });
    }

    /// Appends the final (stopping) waypoint.
    pub fn finish(&mut self, target: [f64; 2], category: Category) {
        self.legs.push(Leg {
            target,
            last: true,
            category,
        });
    }

    /// Appends `laps` laps of cycling waypoints, starting at waypoint index `start`
    /// (0 = the via point on the cycle's first side). `Reach` is treated as clockwise.
    pub fn push_laps(&mut self, category: Category, laps: usize, start: usize) {
        for k in 0..laps * 4 {
            self.push(cycle_waypoint(category, start + k), category);
        }
    }
}

/// The `k`-th cycling waypoint (mod 4) of the direction of `category`.
pub fn cycle_waypoint(category: Category, k: usize) -> [f64; 2] {
    let [x, y] = CW_WAYPOINTS[k % 4];
    match category {
        Category::CounterClockwise => [1.0 - x, y],
        _ => [x, y],
    }
}

/// A driven route: positions at steps 0..steps, the category of the leg active at each step, and
/// the arrival step (the first row of the stationary tail) when the final leg was reached.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    pub positions: Vec<[f64; 2]>,
    pub categories: Vec<Category>,
    pub arrival: Option<usize>,
    /// Whether any step was blocked by the obstacle or a wall.
    pub collided: bool,
}

/// Drives `route` from the start for `steps` rows (the first row is the start position) through
/// a fresh world. Once every leg is done the agent stays (rows repeat the last position).
pub fn drive(route: &Route, steps: usize) -> Result<Trajectory> {
    let mut world = Mobile2D::new();
    drive_in(&mut world, route, steps)
}

/// As [`drive`], from the current state of `world` (which should be at rest).
pub fn drive_in(world: &mut Mobile2D, route: &Route, steps: usize) -> Result<Trajectory> {
    if steps == 0 {
        return Err(Error::InvalidArgument("steps must be at least 1".into()));
    }
    if route.legs.is_empty() {
        return Err(Error::InvalidArgument("route has no legs".into()));
    }
    for leg in &route.legs {
        super::mobile2d::check_in_workspace("waypoint", leg.target)?;
    }
    let mut controller = Controller::new();
    let mut leg_index = 0;
    let mut previous_dist = f64::INFINITY;
    let mut out = Trajectory {
        positions: vec![world.position()],
        categories: vec![route.legs[0].category],
        arrival: None,
        collided: false,
    };
    while out.positions.len() < steps {
        let Some(leg) = route.legs.get(leg_index) else {
            out.positions.push(world.position());
            out.categories
                .push(route.legs[route.legs.len() - 1].category);
            continue;
        };
        step_leg(world, &mut controller, leg);
        out.collided |= world.collided();
        out.positions.push(world.position());
        out.categories.push(leg.category);
        let dist = distance(world.position(), leg.target);
        if arrived(world, leg.target) || passed(dist, previous_dist) {
            previous_dist = f64::INFINITY;
            leg_index += 1;
            if leg.last {
                out.arrival = Some(out.positions.len() - 1);
                leg_index = route.legs.len();
            }
        } else {
            previous_dist = dist;
        }
    }
    Ok(out)
}

/// One controller step toward the leg's target.
fn step_leg(world: &mut Mobile2D, controller: &mut Controller, leg: &Leg) {
    let s = world.state();
    let remaining = distance(s.position, leg.target);
    let slow = leg.last && remaining < 2.0 * s.speed;
    let requested = if leg.last { 2.0 * CRUISE } else { CRUISE };
    let cmd = controller.command(s.position, s.heading, s.speed, leg.target, requested, slow);
    world.apply_motion(cmd.heading, cmd.speed);
}

/// The arrival rule: the target lies within half the step just taken.
fn arrived(world: &Mobile2D, target: [f64; 2]) -> bool {
    let s = world.state();
    distance(s.position, target) < 0.5 * s.speed
}

/// The fallback arrival rule: the agent passed its closest approach to the target near it (the
/// distance grew again after being below two cruise steps), so that a missed waypoint is not
/// orbited forever. It never fires on the authors' training rows before their last step.
fn passed(dist: f64, previous: f64) -> bool {
    previous < 2.0 * CRUISE && dist > previous
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reach_accelerates_north_then_arrives_and_stays() {
        let t = drive(&Route::reach(0.2, Side::Left), 70).unwrap();
        let ys: Vec<f64> = t.positions[..4].iter().map(|p| p[1]).collect();
        assert_eq!(ys, vec![0.1, 0.11, 0.13, 0.155]);
        let arrival = t.arrival.expect("arrives");
        assert!((38..=41).contains(&arrival), "arrival {arrival}");
        let last = t.positions[arrival];
        assert!(t.positions[arrival..].iter().all(|p| *p == last));
        assert!(distance(last, [0.2, 0.9]) < 0.01);
        assert!(!t.collided);
    }

    #[test]
    fn cycles_go_round_in_their_direction() {
        for (cat, sign) in [
            (Category::Clockwise, -1.0),
            (Category::CounterClockwise, 1.0),
        ] {
            let t = drive(&Route::cycle(cat, 2), 70).unwrap();
            // Accumulated angle about the obstacle centre over steps 21..70.
            let angle = |p: [f64; 2]| (p[1] - 0.5).atan2(p[0] - 0.5);
            let mut total = 0.0;
            for w in t.positions[21..].windows(2) {
                total += super::super::mobile2d_controller::wrap_angle(angle(w[1]) - angle(w[0]));
            }
            assert!(
                sign * total > 1.9 * std::f64::consts::PI,
                "{cat:?}: {total}"
            );
            assert!(t.arrival.is_none());
        }
    }
}
