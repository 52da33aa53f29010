//! Checkpoints: the project's own format ([`native`]) and the import of the authors' LibPvrnn
//! checkpoints ([`libpvrnn`]); all writes are atomic ([`atomic`]).

pub mod atomic;
pub mod libpvrnn;
pub mod native;

pub use native::{load, save};
