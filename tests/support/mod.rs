//! Shared test support: the ground-truth scene generator, the server spawner and the
//! HTTP helpers.
#![allow(dead_code)]

pub mod http;
pub mod json;
pub mod scene;
pub mod server;
