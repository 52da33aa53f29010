//! Experiment 2's world (paper Sec. 4.2; spec `world-humanoid.md`): a simulated humanoid upper
//! body in rapier3d standing in for the paper's Torobo robot, its scene, the bimanual grasp
//! rule, the head's tracking controller, a scripted IK teacher and the dataset generator.
//!
//! - [`robot`]: the kinematic tree (2-DOF hip, two 6-DOF arms, 2-DOF head) and its FK.
//! - [`scene`]: table, workspace, goal platform, cylinder.
//! - [`sim`]: the physics world ([`HumanoidWorld`]): multibody with position motors, stepping.
//! - [`grasp`]: the grasp/release rule (fixed joint on a firm two-handed contact).
//! - [`head`]: the tracking controller (head angles = exteroception).
//! - [`ik`]: damped-least-squares IK for one hand.
//! - [`teacher`]: the scripted teacher (approach -> grasp -> lift -> carry/place or swing).
//! - [`dataset`]: 120 place + 80 swing trajectories, 20 raw dims, scaled; generator report.

pub mod dataset;
pub mod grasp;
pub mod head;
pub mod ik;
pub mod robot;
pub mod scene;
pub mod sim;
pub mod teacher;

pub use sim::{Diagnostics, Goal, HumanoidWorld, Observation, WorldConfig, CONTROL_HZ, SUBSTEPS};
