//! The PV-RNN (paper Sec. 3.1-3.2): parameters, forward pass, free energy, BPTT, Adam, training.

pub mod adam;
pub mod backward;
pub mod elementwise;
pub mod forward;
pub mod fused;
pub mod gemm;
pub mod kernels;
pub mod noise;
pub mod objective;
pub mod padded;
pub mod params;
pub mod real;
pub mod softmax;
pub mod tape;

pub use backward::backward;
pub use forward::{forward_posterior, forward_prior};
pub use objective::{energy, Energy, Objective};
pub use params::Arch;
pub use real::Real;
pub use tape::Tape;
pub mod data;
pub mod fastmath;
pub mod generate;
pub mod network;
pub mod train;

pub use network::Network;
