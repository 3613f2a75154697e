//! # phong_tools
//!
//! What the engine's tools, tests and benchmarks share, kept out of the
//! library crates: image comparison (FLIP through
//! `nv-flip`, lit-interior errors against the CPU reference) and the
//! process's resident memory. The corridor generator is `phong_corridor`.

pub mod compare;
pub mod memory;
