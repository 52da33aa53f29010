//! Physics worlds of the paper's robots and their scripted teachers (data generators).
pub mod humanoid;
