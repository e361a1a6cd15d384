//! The 2D mode (`dimension: 2`): bonded discs in the x–z plane, one rotation
//! each (about y), behind the same stage names, [`crate::Observer`],
//! [`rockcut_proto::RunSummary`] and force samples as the 3D mode.
//!
//! A different particle set and kernel, not a flag inside the 3D loops. What
//! is dimension-free is shared: the contact law ([`crate::contact_law`], called
//! with in-plane vectors), the bond shear strength
//! ([`crate::bond_laws::strength`]), the energy ledger and stage flows
//! ([`crate::energy`]), the run plan and time-step decision
//! ([`crate::run::RunPlan`], [`crate::timestep::choose_time_step`]) and the
//! force recorder ([`crate::recorder`]).
//!
//! Discs have thickness t (default 1 m): mass ρ π r² t, J = ½ m r²; a bond of
//! radius r_b = λ min(r_i, r_j) has the cross-section A = 2 r_b t; contacts
//! have kn = E t (the 3D deformability kn = E A / L with A = 2 r̄ t, L = 2 r̄).
//! Vectors are stored as (x, z); a 3D vector of the plane has y = 0.
pub mod bending;
pub mod bonds;
pub mod build;
pub mod calibrate;
pub mod checkpoint;
pub mod contacts;
pub mod cutting;
pub mod discs;
pub mod grid;
pub mod integrate;
pub mod lab;
pub mod packing;
pub mod pair_loads;
pub mod run;
pub mod simulation;
pub mod tools;
pub mod wear;

pub use build::{build, build_calibrated, build_with_packing, BuildPhases, PlaneScene};
pub use simulation::PlaneSimulation;

use nalgebra::Vector2;

/// A vector of the x–z plane: `x` is x, `y` is z.
pub type Vec2 = Vector2<f64>;

/// The 3D vector (x, 0, z) of an in-plane vector.
#[inline(always)]
pub fn lift(v: Vec2) -> crate::particles::Vec3 {
    crate::particles::Vec3::new(v.x, 0.0, v.y)
}

/// The in-plane part (x, z) of a 3D vector.
#[inline(always)]
pub fn flatten(v: &crate::particles::Vec3) -> Vec2 {
    Vec2::new(v.x, v.z)
}

/// ω ŷ × r for an in-plane r: (ω r_z, −ω r_x) in (x, z).
#[inline(always)]
pub fn spin_cross(omega: f64, r: Vec2) -> Vec2 {
    Vec2::new(omega * r.y, -omega * r.x)
}

/// The y component of r × F for in-plane r and F: r_z F_x − r_x F_z.
#[inline(always)]
pub fn moment_y(r: Vec2, f: Vec2) -> f64 {
    r.y * f.x - r.x * f.y
}
