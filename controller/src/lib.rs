//! # srx-controller: the human-guided manipulation controller
//!
//! - [`law`]: the paper's region-based adaptive tracking law as a pure library
//!   (region functions (4), potentials (5)-(9), region errors (8), (10),
//!   reference and sliding vectors (11), control law (13), update law,
//!   Lyapunov function (15)). No I/O.

pub mod law;
