//! tglean_rs: T-GLean (goal-directed planning and goal inference by active inference) on the
//! PV-RNN variational recurrent network, with physics worlds for the paper's two robots.
//!
//! The core is pure Rust and knows nothing of Python. Data flows one way:
//! world -> observation -> engine (`regress`) -> plan -> world.
//!
//! - [`pvrnn`]: the network (paper Sec. 3.1-3.2, eqs. 3-11): forward pass, BPTT, Adam, training.
//! - [`checkpoint`]: the project's own checkpoint format and the authors' (LibPvrnn) import.
//! - [`regress`]: the error-regression engine (Sec. 3.3-3.4, eqs. 12-14).
//! - [`world`]: rapier physics worlds and their teachers.
//! - `py` (feature `python`): the PyO3 binding layer, the only place that knows Python.

pub mod checkpoint;
pub mod config;
pub mod error;
pub mod pvrnn;
pub mod regress;
pub mod world;

#[cfg(feature = "python")]
mod py;

pub use error::{Error, Result};

/// The package version, recorded in every checkpoint and results file.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit this build was made from (12 hex digits; "unknown" outside a git checkout),
/// recorded beside [`VERSION`]: the version alone does not change between commits.
pub const BUILD: &str = env!("TGLEAN_BUILD");
