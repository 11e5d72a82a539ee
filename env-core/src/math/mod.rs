//! Numerical helpers with no physics in them: [`portable`] elementary functions (the same bits
//! on every machine, scalar or two SIMD lanes) and [`rng`] draws (standard normals with a fixed
//! number of stream words per draw).

pub mod portable;
pub mod rng;
