//! The HTTP shell: state, routes, extractors, handlers, errors, content negotiation,
//! streamed answers, pictures and the OpenAPI document. It translates requests into core
//! calls and core errors into problem+json; the geometry itself lives in
//! [`crate::geometry`].

pub mod admission;
pub mod cbor;
pub mod cost;
pub mod docs;
pub mod errors;
pub mod extract;
pub mod handlers;
pub mod negotiate;
pub mod render;
pub mod routes;
pub mod state;
pub mod stream;
pub mod types;
