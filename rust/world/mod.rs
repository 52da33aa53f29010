//! Physics worlds of the paper's robots and their scripted teachers (data generators).

pub mod humanoid;
pub mod mobile2d;
pub mod mobile2d_controller;
pub mod mobile2d_dataset;
pub mod mobile2d_teacher;
