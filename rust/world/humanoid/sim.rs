//! The physics world: robot multibody + scene + grasp rule + head tracking, stepped at the
//! control rate. Pure Rust; knows nothing of the network (data flow: world -> observation).
//!
//! Timing (the project's choice, spec "Goals and teaching trajectories"): control at
//! [`CONTROL_HZ`] = 10 Hz; each control step runs [`SUBSTEPS`] physics steps of 10 ms. A new joint
//! target vector is ramped linearly over the substeps of its control step (the motors see a
//! smooth reference, no 10 Hz jolts).
//!
//! Motors: every joint has a rapier position motor (acceleration-based stiffness and damping,
//! a torque limit from [`super::robot::JOINTS`]) and joint limits. Targets outside a joint's
//! limits are clamped to the limits (documented, not an error); NaN/inf targets or a wrong
//! number of targets are errors.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rapier3d::prelude::*;

use super::grasp;
use super::head::tracking_angles;
use super::robot::{
    self, forward_kinematics, palm_frame, HAND_HALF, HAND_OFFSET, HEAD_PAN, HEAD_TILT, JOINTS,
    LEFT_HAND, N_CMD, N_JOINTS, RIGHT_HAND,
};
use super::scene::*;
use crate::error::{check_finite, Error, Result};

/// Control rate, Hz.
pub const CONTROL_HZ: f64 = 10.0;
/// Physics substeps per control step (dt = 10 ms).
pub const SUBSTEPS: usize = 10;

/// Settings of the world.
#[derive(Debug, Clone)]
pub struct WorldConfig {
    /// Motor stiffness (acceleration-based, 1/s^2).
    pub stiffness: f64,
    /// Motor damping (acceleration-based, 1/s).
    pub damping: f64,
    /// Standard deviation of the head tracking noise, radians (0 = exact tracking).
    pub tracking_noise: f64,
    /// Seed of the tracking noise.
    pub noise_seed: u64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            stiffness: 20000.0,
            damping: 300.0,
            tracking_noise: 0.0,
            noise_seed: 0,
        }
    }
}

/// The goal of an episode (paper: g_alpha, g_beta).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// Place the object at normalised position g_alpha in [-1, 1] along the platform.
    Place(f64),
    /// Grasp, lift and swing up and down.
    Swing,
}

impl Goal {
    /// The 3-dim goal vector (g_alpha, one-hot place, one-hot swing).
    pub fn vector(&self) -> [f64; 3] {
        match *self {
            Goal::Place(a) => [a, 1.0, 0.0],
            Goal::Swing => [0.0, 0.0, 1.0],
        }
    }
}

/// One observation of the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The 14 commanded joints' measured angles (proprioception).
    pub joints: [f64; N_CMD],
    /// Head pan and tilt measured angles (exteroception).
    pub head: [f64; 2],
    /// Object centre, world frame, metres.
    pub object_position: [f64; 3],
    /// Object orientation quaternion (x, y, z, w).
    pub object_quaternion: [f64; 4],
    /// Object linear speed, m/s.
    pub object_speed: f64,
    /// Whether the grasp joint is held.
    pub grasped: bool,
}

/// The humanoid world.
pub struct HumanoidWorld {
    cfg: WorldConfig,
    pw: PhysicsWorld,
    links: [RigidBodyHandle; N_JOINTS],
    joints: [MultibodyJointHandle; N_JOINTS],
    hands: [ColliderHandle; 2],
    object: RigidBodyHandle,
    object_collider: ColliderHandle,
    grasp: Option<ImpulseJointHandle>,
    targets: [f64; N_JOINTS],
    goal: Goal,
    rng: ChaCha8Rng,
    steps: usize,
    grasp_events: Vec<(usize, bool)>,
    surfaces: [ColliderHandle; 2],
    diag: Diagnostics,
}

/// Physics sanity measurements, worst case over every substep since the reset.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Diagnostics {
    /// Deepest hand-object penetration, metres.
    pub max_hand_penetration: f64,
    /// Deepest object-table or object-platform penetration, metres.
    pub max_surface_penetration: f64,
}

fn v3(v: [f64; 3]) -> Vector {
    Vector::new(v[0] as f32, v[1] as f32, v[2] as f32)
}

fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn from_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(
            r.w as f64, r.x as f64, r.y as f64, r.z as f64,
        )),
    )
}

/// Rotation taking +x onto the axis-aligned unit `axis`.
fn x_to_axis(axis: [f64; 3]) -> Rotation {
    let a = Vector3::new(axis[0], axis[1], axis[2]);
    let q = if (a - Vector3::x()).norm() < 1e-9 {
        UnitQuaternion::identity()
    } else if (a + Vector3::x()).norm() < 1e-9 {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    } else {
        UnitQuaternion::rotation_between(&Vector3::x(), &a).unwrap_or_else(UnitQuaternion::identity)
    };
    let c = q.quaternion();
    Rotation::from_xyzw(c.i as f32, c.j as f32, c.k as f32, c.w as f32)
}

const G_LINKS: Group = Group::GROUP_1;
const G_HANDS: Group = Group::GROUP_2;
const G_OBJECT: Group = Group::GROUP_3;
const G_SCENE: Group = Group::GROUP_4;

/// The posture the robot starts in: arms bent in front of the chest, hands apart above the
/// table, head level. The teacher starts from it too.
pub const HOME: [f64; N_JOINTS] = [
    0.0, 0.15, // hip yaw, pitch
    0.5, 0.35, 0.0, 1.2, 0.0, 0.0, // left arm
    0.5, 0.35, 0.0, 1.2, 0.0, 0.0, // right arm
    0.0, 0.5, // head (the tracking controller takes over)
];

/// The scene, one fixed body: the table, the floor and the platform. Returns the table's and
/// the platform's colliders (the surfaces an object rests on).
fn insert_scene(pw: &mut PhysicsWorld) -> [ColliderHandle; 2] {
    let scene_groups =
        InteractionGroups::new(G_SCENE, G_HANDS.union(G_OBJECT), InteractionTestMode::And);
    // table
    let table = pw.insert_body(RigidBodyBuilder::fixed());
    let table_collider = pw.insert_collider(
        slab(
            TABLE_X,
            TABLE_HALF_Y,
            TABLE_TOP - TABLE_THICK / 2.0,
            TABLE_THICK / 2.0,
        )
        .collision_groups(scene_groups),
        Some(table),
    );
    // floor
    pw.insert_collider(
        ColliderBuilder::cuboid(5.0, 5.0, 0.05)
            .translation(v3([0.0, 0.0, FLOOR_Z - 0.05]))
            .friction(SURFACE_FRICTION as f32)
            .collision_groups(scene_groups),
        Some(table),
    );
    // platform
    let platform_collider = pw.insert_collider(
        slab(
            PLATFORM_X,
            PLATFORM_HALF_Y,
            TABLE_TOP + PLATFORM_HEIGHT / 2.0,
            PLATFORM_HEIGHT / 2.0,
        )
        .collision_groups(scene_groups),
        Some(table),
    );

    [table_collider, platform_collider]
}

/// A box spanning `x` (from, to), centred on y = 0 with half-width `half_y`, centred at height
/// `z` with half-thickness `half_z`, with the scene's surface friction.
fn slab(x: [f64; 2], half_y: f64, z: f64, half_z: f64) -> ColliderBuilder {
    ColliderBuilder::cuboid(((x[1] - x[0]) / 2.0) as f32, half_y as f32, half_z as f32)
        .translation(v3([(x[0] + x[1]) / 2.0, 0.0, z]))
        .friction(SURFACE_FRICTION as f32)
}

/// Handles of the robot's parts in the physics world.
struct RobotParts {
    links: [RigidBodyHandle; N_JOINTS],
    joints: [MultibodyJointHandle; N_JOINTS],
    hands: [ColliderHandle; 2],
}

/// The robot: a fixed base, one dynamic body per joint's link at the home posture with its
/// collider, and the multibody's revolute joints (limits, position motors) set to that posture.
fn insert_robot(pw: &mut PhysicsWorld, cfg: &WorldConfig) -> Result<RobotParts> {
    let base = pw.insert_body(RigidBodyBuilder::fixed().translation(v3(robot::BASE)));
    let (links, hands) = insert_links(pw);
    let joints = insert_joints(pw, cfg, base, &links)?;
    set_home_posture(pw, &joints);
    Ok(RobotParts {
        links,
        joints,
        hands,
    })
}

/// One dynamic body per joint's link, posed by the forward kinematics of [`HOME`], with its
/// collider ([`link_collider`]). Returns the bodies and the two hands' colliders.
fn insert_links(pw: &mut PhysicsWorld) -> ([RigidBodyHandle; N_JOINTS], [ColliderHandle; 2]) {
    let home = forward_kinematics(&HOME);
    let link_groups = InteractionGroups::new(G_LINKS, Group::NONE, InteractionTestMode::And);
    let hand_groups =
        InteractionGroups::new(G_HANDS, G_OBJECT.union(G_SCENE), InteractionTestMode::And);
    let mut links = [RigidBodyHandle::invalid(); N_JOINTS];
    let mut hands = [ColliderHandle::invalid(); 2];
    for i in 0..N_JOINTS {
        let body = pw.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(to_pose(&home[i]))
                .can_sleep(false)
                .additional_mass_properties(MassProperties::from_ball(50.0 / 0.0042, 0.01)),
        );
        links[i] = body;
        if let Some(c) = link_collider(JOINTS[i].name, link_groups, hand_groups) {
            let h = pw.insert_collider(c, Some(body));
            if i == LEFT_HAND {
                hands[0] = h;
            } else if i == RIGHT_HAND {
                hands[1] = h;
            }
        }
    }
    (links, hands)
}

/// The multibody's revolute joints from [`JOINTS`]: each with its limits, a position motor at
/// its home angle (`cfg`'s stiffness and damping) and its torque limit; no contacts between
/// jointed links.
fn insert_joints(
    pw: &mut PhysicsWorld,
    cfg: &WorldConfig,
    base: RigidBodyHandle,
    links: &[RigidBodyHandle; N_JOINTS],
) -> Result<[MultibodyJointHandle; N_JOINTS]> {
    let mut joints = [MultibodyJointHandle::invalid(); N_JOINTS];
    for (i, d) in JOINTS.iter().enumerate() {
        let parent = d.parent.map_or(base, |p| links[p]);
        let ra = x_to_axis(d.axis);
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(Pose::from_parts(v3(d.anchor), ra))
            .local_frame2(Pose::from_parts(Vector::ZERO, ra))
            .limits(JointAxis::AngX, [d.limits[0] as f32, d.limits[1] as f32])
            .motor_position(
                JointAxis::AngX,
                HOME[i] as f32,
                cfg.stiffness as f32,
                cfg.damping as f32,
            )
            .motor_max_force(JointAxis::AngX, d.max_torque as f32)
            .contacts_enabled(false);
        joints[i] = pw
            .insert_multibody_joint(parent, links[i], joint)
            .ok_or_else(|| Error::InvalidArgument(format!("multibody joint {}", d.name)))?;
    }
    Ok(joints)
}

/// Puts the multibody's generalized coordinates at the home posture and its links' bodies
/// where they follow from it.
fn set_home_posture(pw: &mut PhysicsWorld, joints: &[MultibodyJointHandle; N_JOINTS]) {
    for i in 0..N_JOINTS {
        if let Some((mb, id)) = pw.multibody_joints.get_mut(joints[i]) {
            if let Some(link) = mb.link_mut(id) {
                link.joint.apply_displacement(&[HOME[i] as f32]);
            }
        }
    }
    if let Some((mb, _)) = pw.multibody_joints.get_mut(joints[0]) {
        mb.forward_kinematics(&pw.bodies, true);
        mb.update_rigid_bodies(&mut pw.bodies, true);
    }
}

/// The collider of the link of joint `name`, if it has one: capsules for the upper arms and
/// forearms, a box for each hand (the grasping surfaces), the torso's box, the head's ball.
fn link_collider(
    name: &str,
    link_groups: InteractionGroups,
    hand_groups: InteractionGroups,
) -> Option<ColliderBuilder> {
    // an arm segment: a capsule hanging from its joint
    let segment = |half: f64, radius: f32| {
        ColliderBuilder::capsule_z(half as f32, radius)
            .translation(v3([0.0, 0.0, -half]))
            .density(700.0)
            .collision_groups(link_groups)
    };
    if name.ends_with("shoulder_yaw") {
        Some(segment(UPPER_ARM_HALF, 0.04))
    } else if name.ends_with("elbow") {
        Some(segment(FOREARM_HALF, 0.035))
    } else if name.ends_with("wrist_pitch") {
        Some(
            ColliderBuilder::cuboid(
                HAND_HALF[0] as f32,
                HAND_HALF[1] as f32,
                HAND_HALF[2] as f32,
            )
            .translation(v3([0.0, 0.0, -HAND_OFFSET]))
            .mass(0.4)
            .friction(HAND_FRICTION as f32)
            .collision_groups(hand_groups),
        )
    } else if name == "hip_pitch" {
        Some(
            ColliderBuilder::cuboid(0.08, 0.14, (robot::TORSO_LEN / 2.0) as f32)
                .translation(v3([0.0, 0.0, robot::TORSO_LEN / 2.0]))
                .mass(12.0)
                .collision_groups(link_groups),
        )
    } else if name == "head_tilt" {
        Some(
            ColliderBuilder::ball(0.09)
                .mass(1.5)
                .collision_groups(link_groups),
        )
    } else {
        None
    }
}

/// The object: a dynamic cylinder lying on the table at `xy`, with continuous collision
/// detection. Returns its body and collider.
fn insert_object(pw: &mut PhysicsWorld, xy: [f64; 2]) -> (RigidBodyHandle, ColliderHandle) {
    let object = pw.insert_body(
        RigidBodyBuilder::dynamic()
            .translation(v3([xy[0], xy[1], rest_z_table()]))
            .ccd_enabled(true),
    );
    let object_collider = pw.insert_collider(
        ColliderBuilder::cylinder(OBJ_HALF_HEIGHT as f32, OBJ_RADIUS as f32)
            .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0))
            .mass(OBJ_MASS as f32)
            .friction(OBJ_FRICTION as f32)
            .collision_groups(InteractionGroups::new(
                G_OBJECT,
                G_HANDS.union(G_SCENE),
                InteractionTestMode::And,
            )),
        Some(object),
    );

    (object, object_collider)
}

impl HumanoidWorld {
    /// A world with the object's centre at `object_xy` (must lie in the workspace) and `goal`.
    pub fn new(cfg: WorldConfig, object_xy: [f64; 2], goal: Goal) -> Result<Self> {
        validate_reset(object_xy, goal)?;
        let mut pw = PhysicsWorld::new();
        pw.gravity = Vector::new(0.0, 0.0, -9.81);
        pw.integration_parameters.dt = (1.0 / (CONTROL_HZ * SUBSTEPS as f64)) as f32;
        // insertion order fixes the handles and so the solver's order: scene, robot, object
        let surfaces = insert_scene(&mut pw);
        let RobotParts {
            links,
            joints,
            hands,
        } = insert_robot(&mut pw, &cfg)?;
        let (object, object_collider) = insert_object(&mut pw, object_xy);

        let rng = ChaCha8Rng::seed_from_u64(cfg.noise_seed);
        let mut w = Self {
            cfg,
            pw,
            links,
            joints,
            hands,
            object,
            object_collider,
            grasp: None,
            targets: HOME,
            goal,
            rng,
            steps: 0,
            grasp_events: Vec::new(),
            surfaces,
            diag: Diagnostics::default(),
        };
        let head = w.desired_head(0.0, 0.0);
        w.targets[HEAD_PAN] = head[0];
        w.targets[HEAD_TILT] = head[1];
        Ok(w)
    }

    /// The episode's goal.
    pub fn goal(&self) -> Goal {
        self.goal
    }

    /// Control steps taken since the reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// (control step, grasped?) at every grasp / release event.
    pub fn grasp_events(&self) -> &[(usize, bool)] {
        &self.grasp_events
    }

    /// The current joint targets (16: the 14 commanded ones, then the head's).
    pub fn targets(&self) -> &[f64; N_JOINTS] {
        &self.targets
    }

    fn joint_angle(&self, i: usize) -> f64 {
        self.pw
            .multibody_joints
            .get(self.joints[i])
            .and_then(|(mb, id)| mb.link(id))
            .map_or(f64::NAN, |l| l.joint.coords()[3] as f64)
    }

    /// Measured angles of all 16 joints.
    pub fn joint_angles(&self) -> [f64; N_JOINTS] {
        std::array::from_fn(|i| self.joint_angle(i))
    }

    /// World pose of link `i` (as simulated).
    pub fn link_pose(&self, i: usize) -> Isometry3<f64> {
        from_pose(self.pw.bodies[self.links[i]].position())
    }

    /// World pose of the object.
    pub fn object_pose(&self) -> Isometry3<f64> {
        from_pose(self.pw.bodies[self.object].position())
    }

    fn desired_head(&mut self, noise_pan: f64, noise_tilt: f64) -> [f64; 2] {
        let torso = self.link_pose(1);
        let obj = self.object_pose().translation.vector;
        let [p, t] = tracking_angles(&torso, &obj);
        [p + noise_pan, t + noise_tilt]
    }

    /// The current observation.
    pub fn observe(&self) -> Observation {
        let q = self.joint_angles();
        let body = &self.pw.bodies[self.object];
        let t = body.translation();
        let r = body.rotation();
        Observation {
            joints: std::array::from_fn(|i| q[i]),
            head: [q[HEAD_PAN], q[HEAD_TILT]],
            object_position: [t.x as f64, t.y as f64, t.z as f64],
            object_quaternion: [r.x as f64, r.y as f64, r.z as f64, r.w as f64],
            object_speed: body.linvel().length() as f64,
            grasped: self.grasp.is_some(),
        }
    }

    /// Normal force (newtons) of the hand-object contact in the last substep, if touching.
    pub fn hand_contact_force(&self, hand: usize) -> Option<f64> {
        let pair = self
            .pw
            .contact_pair(self.hands[hand], self.object_collider)?;
        if !pair.has_any_active_contact() {
            return None;
        }
        Some(pair.total_impulse_magnitude() as f64 / self.pw.integration_parameters.dt as f64)
    }

    /// Palm gap of the commanded posture (FK of the targets), metres.
    fn commanded_gap(&self) -> f64 {
        let poses = forward_kinematics(&self.targets);
        let (l, _, _) = palm_frame(&poses[LEFT_HAND], LEFT_HAND);
        let (r, _, _) = palm_frame(&poses[RIGHT_HAND], RIGHT_HAND);
        (l - r).norm()
    }

    fn set_motor(&mut self, i: usize, target: f64) {
        let (k, d) = (self.cfg.stiffness as f32, self.cfg.damping as f32);
        if let Some((mb, id)) = self.pw.multibody_joints.get_mut(self.joints[i]) {
            if let Some(link) = mb.link_mut(id) {
                link.joint
                    .data
                    .set_motor_position(JointAxis::AngX, target as f32, k, d);
            }
        }
    }

    /// One control step: ramps the 14 joint targets from the previous ones over the substeps,
    /// runs the head tracking and the grasp rule after each physics substep.
    pub fn step(&mut self, targets: &[f64]) -> Result<()> {
        if targets.len() != N_CMD {
            return Err(Error::shape("joint targets", [N_CMD], [targets.len()]));
        }
        check_finite("joint targets", targets)?;
        let prev = self.targets;
        let mut next = [0.0; N_CMD];
        for i in 0..N_CMD {
            let [lo, hi] = JOINTS[i].limits;
            next[i] = targets[i].clamp(lo, hi);
        }
        let (np, nt) = if self.cfg.tracking_noise > 0.0 {
            let n = Normal::new(0.0, self.cfg.tracking_noise)
                .map_err(|e| Error::Config(format!("tracking noise: {e}")))?;
            (n.sample(&mut self.rng), n.sample(&mut self.rng))
        } else {
            (0.0, 0.0)
        };
        for s in 0..SUBSTEPS {
            let a = (s + 1) as f64 / SUBSTEPS as f64;
            for i in 0..N_CMD {
                let t = prev[i] + (next[i] - prev[i]) * a;
                self.targets[i] = t;
                self.set_motor(i, t);
            }
            let head = self.desired_head(np, nt);
            self.targets[HEAD_PAN] = head[0];
            self.targets[HEAD_TILT] = head[1];
            self.set_motor(HEAD_PAN, head[0]);
            self.set_motor(HEAD_TILT, head[1]);
            self.pw.step();
            self.update_grasp();
            self.update_diagnostics();
        }
        self.steps += 1;
        Ok(())
    }

    /// Worst-case penetrations since the reset.
    pub fn diagnostics(&self) -> Diagnostics {
        self.diag
    }

    fn update_diagnostics(&mut self) {
        let obj = &self.pw.colliders[self.object_collider];
        for h in self.hands {
            let p = penetration(&self.pw.colliders[h], obj);
            self.diag.max_hand_penetration = self.diag.max_hand_penetration.max(p);
        }
        for c in self.surfaces {
            let p = penetration(&self.pw.colliders[c], obj);
            self.diag.max_surface_penetration = self.diag.max_surface_penetration.max(p);
        }
    }

    fn update_grasp(&mut self) {
        match self.grasp {
            None => {
                if grasp::is_firm(
                    self.hand_contact_force(0),
                    self.hand_contact_force(1),
                    self.commanded_gap(),
                    OBJ_RADIUS,
                ) {
                    let hand = *self.pw.bodies[self.links[LEFT_HAND]].position();
                    let obj = *self.pw.bodies[self.object].position();
                    let rel = hand.inverse() * obj;
                    let joint = FixedJointBuilder::new()
                        .local_frame1(rel)
                        .local_frame2(Pose::IDENTITY)
                        .contacts_enabled(false);
                    let h = self
                        .pw
                        .insert_impulse_joint(self.links[LEFT_HAND], self.object, joint);
                    self.grasp = Some(h);
                    self.grasp_events.push((self.steps, true));
                }
            }
            Some(h) => {
                if grasp::opens(self.commanded_gap(), OBJ_RADIUS, self.object_supported()) {
                    self.pw.remove_impulse_joint(h);
                    self.grasp = None;
                    self.grasp_events.push((self.steps, false));
                }
            }
        }
    }

    /// Whether the object's bottom is within [`grasp::SUPPORT_DIST`] of the surface below it
    /// (platform top over the platform, else the table top).
    pub fn object_supported(&self) -> bool {
        let t = self.pw.bodies[self.object].translation();
        let (x, y, z) = (t.x as f64, t.y as f64, t.z as f64);
        let surface = if on_platform(x, y) {
            TABLE_TOP + PLATFORM_HEIGHT
        } else {
            TABLE_TOP
        };
        z - OBJ_HALF_HEIGHT - surface < grasp::SUPPORT_DIST
    }

    /// Gap between the two simulated palm centres, metres.
    pub fn palm_gap(&self) -> f64 {
        let (l, _, _) = palm_frame(&self.link_pose(LEFT_HAND), LEFT_HAND);
        let (r, _, _) = palm_frame(&self.link_pose(RIGHT_HAND), RIGHT_HAND);
        (l - r).norm()
    }

    /// Signed distance from the object's collider to a hand paddle (negative = penetration),
    /// metres; `max_dist` bounds the search.
    pub fn hand_object_distance(&self, hand: usize) -> f64 {
        let a = &self.pw.colliders[self.hands[hand]];
        let b = &self.pw.colliders[self.object_collider];
        let pen = penetration(a, b);
        if pen > 0.0 {
            return -pen;
        }
        rapier3d::parry::query::distance(a.position(), a.shape(), b.position(), b.shape())
            .map_or(f64::NAN, |d| d.distance as f64)
    }
}

/// Penetration depth of two colliders (0 if separated).
fn penetration(a: &Collider, b: &Collider) -> f64 {
    match rapier3d::parry::query::contact(a.position(), a.shape(), b.position(), b.shape(), 0.0) {
        Ok(Some(c)) if c.dist < 0.0 => -c.dist as f64,
        _ => 0.0,
    }
}

const UPPER_ARM_HALF: f64 = robot::UPPER_ARM / 2.0;
const FOREARM_HALF: f64 = robot::FOREARM / 2.0;

/// Validates a reset: the object's centre inside the workspace, the goal finite and in range.
pub fn validate_reset(object_xy: [f64; 2], goal: Goal) -> Result<()> {
    check_finite("object_xy", &object_xy)?;
    for (k, (v, r)) in object_xy.iter().zip([WORKSPACE_X, WORKSPACE_Y]).enumerate() {
        if !(r[0]..=r[1]).contains(v) {
            return Err(Error::OutOfRange {
                name: "object_xy (workspace)".into(),
                value: *v,
                index: k,
                min: r[0],
                max: r[1],
            });
        }
    }
    if let Goal::Place(a) = goal {
        check_finite("goal", &[a])?;
        if !(-1.0..=1.0).contains(&a) {
            return Err(Error::OutOfRange {
                name: "goal (g_alpha)".into(),
                value: a,
                index: 0,
                min: -1.0,
                max: 1.0,
            });
        }
    }
    Ok(())
}
