//! The HTTP shell: wire types, handlers, errors, content negotiation, pictures and the
//! OpenAPI document. It translates requests into core calls and core errors into
//! problem+json; the geometry itself lives in [`crate::geometry`].

pub mod docs;
pub mod errors;
pub mod handlers;
pub mod negotiate;
pub mod render;
pub mod types;
