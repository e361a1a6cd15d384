//! rockcut-engine: bonded discrete element method for rock cutting.
//!
//! Architecture invariant: this crate does no I/O, no async and no HTTP. It takes
//! a built scene, steps it, and reports through [`observer::Observer`].
pub mod geometry;
pub mod mesh;
pub mod packing;
