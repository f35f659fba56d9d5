//! servopath: optimal image-space trajectories for visual servoing, after Mezouar &
//! Chaumette, *Model-free optimal trajectories in the image space* (IROS 2001).
//!
//! [`geometry`] is the functional core (plain Rust on nalgebra, no I/O); [`api`] is the
//! HTTP shell that translates requests into core calls; [`server`] holds the layers,
//! limits and shutdown; [`config`] the command line.

pub mod api;
pub mod config;
pub mod geometry;
pub mod server;
