//! The HTTP shell: state, routes, extractors, the three endpoints, errors, content
//! negotiation, encoding, streamed answers, pictures and the OpenAPI document. It
//! translates requests into core calls and core errors into problem+json; the geometry
//! itself lives in [`crate::geometry`].

pub mod admission;
pub mod answer;
pub mod cost;
pub mod docs;
pub mod encode;
pub mod endpoints;
pub mod errors;
pub mod extract;
pub mod negotiate;
pub mod picture;
pub mod routes;
pub mod state;
pub mod stream;
pub mod wire;
