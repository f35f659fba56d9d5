//! servopath: optimal image-space trajectories for visual servoing, after Mezouar &
//! Chaumette, *Model-free optimal trajectories in the image space* (IROS 2001).
//!
//! [`geometry`] is the functional core (plain Rust on nalgebra, no I/O); [`api`] is the
//! HTTP shell that translates requests into core calls; [`server`] composes the layers
//! and serves, with graceful shutdown; [`config`] is the command line and its defaults.

pub mod api;
pub mod config;
pub mod geometry;
pub mod server;
