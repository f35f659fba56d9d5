//! Shared test support: the ground-truth scene generator and the server spawner.
#![allow(dead_code)]

pub mod json;
pub mod scene;
pub mod server;
