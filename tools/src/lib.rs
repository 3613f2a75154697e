//! # phong_tools
//!
//! What the engine's tools, tests and benchmarks share, kept out of the
//! library crates: image comparison (FLIP through
//! `nv-flip`, lit-interior errors against the CPU reference) and the
//! process's resident memory, and a host's own overlay pass for the examples
//! and tests. The corridor generator is `phong_corridor`.

#![deny(missing_docs)]

pub mod compare;
pub mod memory;
pub mod overlay;
