//! The error-regression engine: online planning and goal inference (paper Sec. 3.3-3.4,
//! eqs. 12-14; spec/planning.md). One window engine ([`engine`]) over a trained network's A, two
//! thin modes on it ([`modes`]).

pub mod distal;
pub mod engine;
pub mod modes;
pub mod objective;
pub mod smoothing;
pub mod window;

pub use engine::{Budget, RegressConfig, Regressor, StepResult};
