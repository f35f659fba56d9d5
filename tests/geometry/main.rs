//! The geometry core on ground truth: the path, the feature pipeline, estimation under
//! noise, in-view planning, sensitivity, golden vectors and properties. One binary, so the
//! crate and its dependencies are linked once.

#[path = "../support/mod.rs"]
mod support;

mod features;
mod five_point;
mod golden;
mod in_view;
mod lines;
mod noise;
mod path;
mod props;
mod robust;
mod sensitivity;
