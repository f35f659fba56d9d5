//! The three planning endpoints, each in its folder: its wire types, their mapping to
//! and from the core's request and plan, its pictures and tables, and its handler.

pub mod collineation_path;
pub mod feature_trajectories;
pub mod validate;
