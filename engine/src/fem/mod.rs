//! Explicit finite elements: meshes (`mesh`, `gmsh`), the linear tetrahedron
//! (`element`) and the lumped-mass central-difference model (`model`). Only a
//! hybrid scene builds any of it.
pub mod cholesky;
pub mod element;
pub mod gmsh;
pub mod mesh;
pub mod model;

pub use element::{Elastic, Tet};
pub use mesh::{BoundaryFace, PointLocator, TetMesh};
pub use model::{FemModel, FemSums};
