//! The optimal path of the collineation (Sections 3–5 of the paper, docs/MATH.md): the
//! rotation part, the decomposition of G0, the path G(t) itself, the speed limits, and
//! the printed equations kept as test oracles.

pub mod collineation;
pub mod decomposition;
pub mod paper;
pub mod request;
pub mod rotation;
pub mod speed;
