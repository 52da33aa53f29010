//! The 2D mobile agent world of Experiment 1 (paper Sec. 4.1; spec `world-2d.md`), as a rapier2d
//! physics world.
//!
//! - Workspace: the square [0, 1] x [0, 1], bounded by four fixed wall colliders.
//! - Obstacle: a fixed cuboid collider centred at (0.5, 0.5) of size 0.3 x 0.05.
//! - Agent: a kinematic position-based rigid body carrying a small ball collider. Heading 0 is +y
//!   ("north"); a heading `h` moves by `(sin h, cos h) * v`.
//! - Exteroception: bearing and distance to the reference point (0, 0.5) ([`to_polar`]).
//!
//! **Contact rule** (ours; the reference used a point agent with a hand-written push-back): every
//! commanded displacement is handed to rapier's [`KinematicCharacterController::move_shape`], in
//! sub-moves no longer than the agent radius, which shape-casts the agent's ball along it against
//! the fixed colliders (obstacle and walls). When the cast hits something, the agent stops where
//! the ball touches the surface (less the controller's small `offset` gap), does not slide, and
//! its speed becomes 0; the step is flagged as a collision. Each sub-move's end is also checked
//! with rapier's overlap query (parry's f32 ball-cuboid cast was seen to miss a grazing corner
//! hit); an overlap stops the agent at the previous sub-move's end, also as a collision. When
//! nothing is hit the displacement is applied exactly (in f64, so that the teacher reproduces the
//! authors' data to rounding). The physics world, not a hand-written box test, decides contact.

use rapier2d::control::{CharacterLength, KinematicCharacterController};
use rapier2d::prelude::*;

use crate::error::{Error, Result};

/// Side of the square workspace; positions lie in [0, WORKSPACE]^2.
pub const WORKSPACE: f64 = 1.0;
/// Centre of the obstacle box.
pub const OBSTACLE_CENTER: [f64; 2] = [0.5, 0.5];
/// Half extents of the obstacle box (size 0.3 x 0.05).
pub const OBSTACLE_HALF: [f64; 2] = [0.15, 0.025];
/// The exteroception reference point (0, 0.5).
pub const REFERENCE: [f64; 2] = [0.0, 0.5];
/// The agent's start position (0.5, 0.1), heading north.
pub const START: [f64; 2] = [0.5, 0.1];
/// Radius of the agent's ball collider: small against the obstacle and the teacher's clearances
/// (the teaching paths keep at least 0.07 from the obstacle).
pub const AGENT_RADIUS: f64 = 0.005;
/// Gap the character controller keeps between the ball and any surface.
const CONTACT_OFFSET: f32 = 1.0e-4;
/// Longest sub-move resolved by one shape-cast: the agent radius, far below the obstacle's
/// thickness, so that no move can pass through it between two overlap checks.
pub const MAX_SUB_MOVE: f64 = AGENT_RADIUS;
/// Thickness of the wall colliders placed just outside the workspace.
const WALL_THICKNESS: f32 = 0.1;

/// Bearing and distance `(theta, delta)` of `p` relative to the reference point (0, 0.5):
/// `theta = atan2(y - 0.5, x)`, `delta = |p - (0, 0.5)|` (spec: Exteroception).
pub fn to_polar(p: [f64; 2]) -> [f64; 2] {
    let dx = p[0] - REFERENCE[0];
    let dy = p[1] - REFERENCE[1];
    [dy.atan2(dx), dx.hypot(dy)]
}

/// Inverse of [`to_polar`]: `x = delta cos theta`, `y = 0.5 + delta sin theta`.
pub fn from_polar(obs: [f64; 2]) -> [f64; 2] {
    let [theta, delta] = obs;
    [
        REFERENCE[0] + delta * theta.cos(),
        REFERENCE[1] + delta * theta.sin(),
    ]
}

/// Euclidean distance from `p` to the obstacle box (0 inside it). An independent geometric
/// check for tests and callers; the world itself decides contact through rapier.
pub fn distance_to_obstacle(p: [f64; 2]) -> f64 {
    let dx = ((p[0] - OBSTACLE_CENTER[0]).abs() - OBSTACLE_HALF[0]).max(0.0);
    let dy = ((p[1] - OBSTACLE_CENTER[1]).abs() - OBSTACLE_HALF[1]).max(0.0);
    dx.hypot(dy)
}

/// Fails unless `p` is finite and lies in the workspace [0, 1]^2.
pub fn check_in_workspace(name: &str, p: [f64; 2]) -> Result<()> {
    crate::error::check_finite(name, &p)?;
    for (index, &value) in p.iter().enumerate() {
        if !(0.0..=WORKSPACE).contains(&value) {
            return Err(Error::OutOfRange {
                name: name.to_string(),
                value,
                index,
                min: 0.0,
                max: WORKSPACE,
            });
        }
    }
    Ok(())
}

/// A speed per step for [`Mobile2D::step_heading`] or the teacher's controller: finite, from 0
/// up to the workspace's diagonal (no longer move fits in it).
pub fn check_speed(speed: f64) -> Result<()> {
    crate::error::check_finite("speed", &[speed])?;
    let max = WORKSPACE * std::f64::consts::SQRT_2;
    if !(0.0..=max).contains(&speed) {
        return Err(Error::OutOfRange {
            name: "speed".into(),
            value: speed,
            index: 0,
            min: 0.0,
            max,
        });
    }
    Ok(())
}

/// Kinematic state of the agent: position, heading (radians, 0 = +y, not wrapped) and the speed
/// of the last step (distance per step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentState {
    pub position: [f64; 2],
    pub heading: f64,
    pub speed: f64,
}

/// The rapier world with the agent, the obstacle and the walls, plus the agent's exact state.
pub struct Mobile2D {
    physics: PhysicsWorld,
    agent: RigidBodyHandle,
    agent_shape: SharedShape,
    mover: KinematicCharacterController,
    state: AgentState,
    collided: bool,
    history: Vec<[f64; 2]>,
}

impl Default for Mobile2D {
    fn default() -> Self {
        Self::new()
    }
}

impl Mobile2D {
    /// A world with the agent at the start (0.5, 0.1), heading north, at rest.
    pub fn new() -> Self {
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::ZERO;
        insert_fixed_box(&mut physics, OBSTACLE_CENTER, OBSTACLE_HALF);
        for (center, half) in wall_boxes() {
            insert_fixed_box(&mut physics, center, half);
        }
        let agent_shape = SharedShape::ball(AGENT_RADIUS as f32);
        let body = RigidBodyBuilder::kinematic_position_based().translation(to_vec(START));
        let collider = ColliderBuilder::new(agent_shape.clone());
        let (agent, _) = physics.insert(body, collider);
        // Registers the colliders with the broad phase so that scene queries see them.
        physics.step();
        let mover = KinematicCharacterController {
            up: Vector::Y,
            offset: CharacterLength::Absolute(CONTACT_OFFSET),
            slide: false,
            autostep: None,
            snap_to_ground: None,
            ..KinematicCharacterController::default()
        };
        let state = AgentState {
            position: START,
            heading: 0.0,
            speed: 0.0,
        };
        Self {
            physics,
            agent,
            agent_shape,
            mover,
            state,
            collided: false,
            history: vec![START],
        }
    }

    /// Puts the agent at `position` with `heading`, at rest, and clears the history.
    /// Fails when the position is not finite, lies outside the workspace, or the ball would
    /// overlap the obstacle or a wall.
    pub fn reset(&mut self, position: [f64; 2], heading: f64) -> Result<()> {
        check_in_workspace("position", position)?;
        crate::error::check_finite("heading", &[heading])?;
        if self.overlaps_at(position) {
            return Err(Error::InvalidArgument(format!(
                "position {position:?} puts the agent (radius {AGENT_RADIUS}) into the obstacle \
                 (0.35 < x < 0.65, 0.475 < y < 0.525) or a wall"
            )));
        }
        self.state = AgentState {
            position,
            heading,
            speed: 0.0,
        };
        self.collided = false;
        self.history.clear();
        self.history.push(position);
        self.sync_body(true);
        Ok(())
    }

    /// The agent's state (position, heading, speed).
    pub fn state(&self) -> AgentState {
        self.state
    }

    /// The agent's position.
    pub fn position(&self) -> [f64; 2] {
        self.state.position
    }

    /// Bearing and distance to the reference point: the agent's exteroception.
    pub fn observe(&self) -> [f64; 2] {
        to_polar(self.state.position)
    }

    /// Whether the last step was blocked by the obstacle or a wall.
    pub fn collided(&self) -> bool {
        self.collided
    }

    /// Positions since the last reset (the first entry is the reset position).
    pub fn history(&self) -> &[[f64; 2]] {
        &self.history
    }

    /// The agent body's translation as rapier holds it (f32).
    pub fn body_position(&self) -> [f64; 2] {
        let t = self.physics.bodies[self.agent].translation();
        [t.x as f64, t.y as f64]
    }

    /// Moves with an absolute `heading` and `speed` (distance this step). The heading is kept
    /// only when the speed is positive (spec: heading updates only while moving).
    pub fn step_heading(&mut self, heading: f64, speed: f64) -> Result<()> {
        crate::error::check_finite("heading", &[heading])?;
        check_speed(speed)?;
        self.apply_motion(heading, speed);
        Ok(())
    }

    /// Plan-following mode: moves straight toward `target` by `min(distance, max_step)` (the
    /// reference moved 0.025 per step toward the decoded next plan position, controller off).
    /// The target may lie outside the workspace (a poorly trained network's plan can point
    /// past a wall): only its direction and distance count, and the walls stop the agent.
    pub fn step_toward(&mut self, target: [f64; 2], max_step: f64) -> Result<()> {
        crate::error::check_finite("target", &target)?;
        crate::error::check_finite("max_step", &[max_step])?;
        if max_step < 0.0 {
            return Err(Error::OutOfRange {
                name: "max_step".into(),
                value: max_step,
                index: 0,
                min: 0.0,
                max: f64::INFINITY,
            });
        }
        let [x, y] = self.state.position;
        let (dx, dy) = (target[0] - x, target[1] - y);
        let dist = dx.hypot(dy);
        // a move longer than the workspace's diagonal ends at a wall anyway
        let speed = dist.min(max_step).min(WORKSPACE * std::f64::consts::SQRT_2);
        let heading = if dist > 0.0 {
            dx.atan2(dy)
        } else {
            self.state.heading
        };
        self.step_heading(heading, speed)
    }

    /// Resolves `delta` through the physics world (see the module doc's contact rule), updates
    /// the state, the rapier body and the history.
    fn apply_displacement(&mut self, delta: [f64; 2]) {
        let length = delta[0].hypot(delta[1]);
        let [x, y] = self.state.position;
        match self.resolve(delta) {
            None => {
                self.state.position = [x + delta[0], y + delta[1]];
                self.state.speed = length;
                self.collided = false;
            }
            Some(stop) => {
                self.state.position = stop;
                self.state.speed = 0.0;
                self.collided = true;
            }
        }
        self.history.push(self.state.position);
        self.sync_body(false);
    }

    /// Moves the ball along `delta` in sub-moves of at most [`MAX_SUB_MOVE`], each through the
    /// character controller's shape-cast, and checks each sub-move's end with rapier's overlap
    /// query (parry's f32 ball-cuboid cast can miss a grazing corner hit). Returns `None` when the
    /// whole move is free, else where the agent stops.
    fn resolve(&self, delta: [f64; 2]) -> Option<[f64; 2]> {
        let length = delta[0].hypot(delta[1]);
        let n = (length / MAX_SUB_MOVE).ceil().max(1.0) as usize;
        let sub = [delta[0] / n as f64, delta[1] / n as f64];
        let filter = QueryFilter::default().exclude_rigid_body(self.agent);
        let queries = self.physics.query_pipeline_with_filter(filter);
        let mut pos = self.state.position;
        for _ in 0..n {
            let mut hit = false;
            let pose = Pose::from_translation(to_vec(pos));
            let moved = self.mover.move_shape(
                1.0,
                &queries,
                &*self.agent_shape,
                &pose,
                to_vec(sub),
                |_| hit = true,
            );
            if hit {
                let t = moved.translation;
                return Some([pos[0] + t.x as f64, pos[1] + t.y as f64]);
            }
            let next = [pos[0] + sub[0], pos[1] + sub[1]];
            if overlaps(&queries, &*self.agent_shape, next) {
                return Some(pos);
            }
            pos = next;
        }
        None
    }

    /// Whether the agent's ball cannot be at `position`: it would overlap the obstacle or a
    /// wall, as the physics world sees it, or its centre lies outside the workspace (past the
    /// walls, where no collider reaches; [`Mobile2D::reset`] refuses such positions too).
    pub fn overlaps_at(&self, position: [f64; 2]) -> bool {
        if check_in_workspace("position", position).is_err() {
            return true;
        }
        let filter = QueryFilter::default().exclude_rigid_body(self.agent);
        let queries = self.physics.query_pipeline_with_filter(filter);
        overlaps(&queries, &*self.agent_shape, position)
    }

    /// Moves the rapier body to the agent's position: teleport on reset, otherwise the next
    /// kinematic target followed by one physics step.
    fn sync_body(&mut self, teleport: bool) {
        let p = to_vec(self.state.position);
        let body = &mut self.physics.bodies[self.agent];
        if teleport {
            body.set_translation(p, true);
        } else {
            body.set_next_kinematic_translation(p);
        }
        self.physics.step();
    }

    /// Moves the agent by one controller command (heading, speed); used by the teacher.
    pub(crate) fn apply_motion(&mut self, heading: f64, speed: f64) {
        if speed > 0.0 {
            self.state.heading = heading;
        }
        let h = self.state.heading;
        self.apply_displacement([h.sin() * speed, h.cos() * speed]);
    }
}

/// The four walls as boxes lying just outside the workspace.
fn wall_boxes() -> [([f64; 2], [f64; 2]); 4] {
    let t = WALL_THICKNESS as f64;
    let long = WORKSPACE / 2.0 + t;
    let mid = WORKSPACE / 2.0;
    [
        ([-t / 2.0, mid], [t / 2.0, long]),
        ([WORKSPACE + t / 2.0, mid], [t / 2.0, long]),
        ([mid, -t / 2.0], [long, t / 2.0]),
        ([mid, WORKSPACE + t / 2.0], [long, t / 2.0]),
    ]
}

fn insert_fixed_box(physics: &mut PhysicsWorld, center: [f64; 2], half: [f64; 2]) {
    let body = RigidBodyBuilder::fixed().translation(to_vec(center));
    let collider = ColliderBuilder::cuboid(half[0] as f32, half[1] as f32);
    physics.insert(body, collider);
}

fn overlaps(queries: &QueryPipeline<'_>, shape: &dyn Shape, position: [f64; 2]) -> bool {
    queries
        .intersect_shape(Pose::from_translation(to_vec(position)), shape)
        .next()
        .is_some()
}

fn to_vec(p: [f64; 2]) -> Vector {
    Vector::new(p[0] as f32, p[1] as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polar_round_trip_and_start_value() {
        let obs = to_polar(START);
        assert!((obs[0] - (-0.6747)).abs() < 1e-4, "{obs:?}");
        assert!((obs[1] - 0.6403).abs() < 1e-4, "{obs:?}");
        let back = from_polar(obs);
        assert!((back[0] - START[0]).abs() < 1e-12 && (back[1] - START[1]).abs() < 1e-12);
    }

    #[test]
    fn outside_the_workspace_counts_as_overlapping() {
        let w = Mobile2D::new();
        for p in [[-0.5, 0.5], [0.5, 1.2], [1.5, 1.5], [0.5, -0.01]] {
            assert!(w.overlaps_at(p), "{p:?}");
        }
        assert!(!w.overlaps_at([0.5, 0.2]) && w.overlaps_at([0.5, 0.5]));
        assert!(w.overlaps_at([0.0, 0.5]), "the wall");
    }

    #[test]
    fn free_move_is_exact() {
        let mut w = Mobile2D::new();
        w.step_heading(0.0, 0.025).unwrap();
        assert_eq!(w.position(), [0.5, 0.125]);
        assert!(!w.collided());
        assert_eq!(w.state().speed, 0.025);
    }

    #[test]
    fn blocked_move_stops_at_the_obstacle_surface() {
        let mut w = Mobile2D::new();
        w.reset([0.5, 0.45], 0.0).unwrap();
        w.step_heading(0.0, 0.1).unwrap();
        assert!(w.collided());
        assert_eq!(w.state().speed, 0.0);
        let y = w.position()[1];
        let surface = 0.475 - AGENT_RADIUS;
        assert!(y <= surface + 1e-6 && y > surface - 1e-3, "y = {y}");
        // Moving away again is free.
        w.step_heading(std::f64::consts::PI, 0.02).unwrap();
        assert!(!w.collided());
        assert!(w.position()[1] < y - 0.019);
    }

    #[test]
    fn grazing_corner_move_is_still_blocked() {
        // A single shape-cast over this move misses the corner at (0.65, 0.475) in f32.
        let mut w = Mobile2D::new();
        w.reset([0.7042541732611441, 0.47038008918015894], 0.0)
            .unwrap();
        w.step_toward([0.6396660335135591, 0.4762873297645561], 0.2)
            .unwrap();
        assert!(w.collided());
        assert!(distance_to_obstacle(w.position()) >= AGENT_RADIUS - 1e-5);
    }

    #[test]
    fn walls_keep_the_agent_inside() {
        let mut w = Mobile2D::new();
        w.step_heading(std::f64::consts::PI, 0.5).unwrap();
        assert!(w.collided());
        assert!(w.position()[1] >= AGENT_RADIUS - 1e-6);
    }

    #[test]
    fn a_target_past_a_wall_moves_the_agent_to_the_wall() {
        let mut w = Mobile2D::new();
        w.reset([0.05, 0.2], 0.0).unwrap();
        for _ in 0..10 {
            w.step_toward([-0.5, 0.2], 0.025).unwrap();
        }
        let [x, y] = w.position();
        // at the wall, the contact offset away, and no further
        assert!(
            (x - AGENT_RADIUS).abs() < 2e-4 && (y - 0.2).abs() < 1e-9,
            "({x}, {y})"
        );
        assert!(w.collided());
    }

    #[test]
    fn bad_input_is_an_error() {
        let mut w = Mobile2D::new();
        assert!(w.step_heading(f64::NAN, 0.01).is_err());
        assert!(w.step_heading(0.0, -0.01).is_err());
        assert!(w.step_toward([f64::NAN, 0.5], 0.025).is_err());
        assert!(w.step_toward([0.5, 0.5], f64::INFINITY).is_err());
        assert!(
            w.step_toward([3.0, 3.0], 5.0).is_ok(),
            "a long step ends at the walls"
        );
        // the longest move inside the workspace is made in one step (below the obstacle: 1.009)
        w.reset([0.01, 0.01], 0.0).unwrap();
        w.step_toward([0.99, 0.25], 5.0).unwrap();
        let [x, y] = w.position();
        assert!(
            (x - 0.99).abs() < 1e-6 && (y - 0.25).abs() < 1e-6,
            "({x}, {y})"
        );
        assert!(w.reset([0.5, 0.5], 0.0).is_err());
        assert!(w.reset([-0.1, 0.5], 0.0).is_err());
        assert!(w.reset([0.5, f64::INFINITY], 0.0).is_err());
    }
}
