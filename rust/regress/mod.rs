//! The error-regression engine: online planning and goal inference (paper Sec. 3.3-3.4,
//! eqs. 12-14; spec/planning.md). One window engine ([`engine`]) over a trained network's A, run
//! for a batch of any size as parts ([`regressor`]), two thin modes on it ([`modes`]) and the
//! offline regression of a recorded sequence ([`offline`]).

pub mod config;
pub mod distal;
pub mod engine;
pub mod modes;
pub mod objective;
pub mod offline;
pub mod regressor;
pub mod result;
pub mod smoothing;
pub mod window;

pub use engine::{Budget, RegressConfig, StepResult, WindowEngine, PART_SAMPLES};
pub use regressor::Regressor;
