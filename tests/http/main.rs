//! The HTTP layer: the three endpoints in process (`tower::oneshot`) and over loopback,
//! the contract, negotiation, CBOR, pictures, streaming, operations and mutated requests.
//! The resource tests, which measure the process, are a binary of their own (`tests/resources`).

#[path = "../support/mod.rs"]
mod support;

mod cbor;
mod contract;
mod endpoints;
mod in_view;
mod lines;
mod operations;
mod render;
mod robustness;
mod streaming;
