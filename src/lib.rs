//! servopath: optimal image-space trajectories for visual servoing, after Mezouar &
//! Chaumette, *Model-free optimal trajectories in the image space* (IROS 2001).
//!
//! [`geometry`] is the functional core (plain Rust on nalgebra); the HTTP shell lives in
//! `api` and `server`.

pub mod geometry;
