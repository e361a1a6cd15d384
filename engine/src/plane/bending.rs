//! The parallel law's bending part in 2D (`rock.bond.law: "parallel"`): the
//! bond's cross-section is a rectangle of width 2 r_b and thickness t, so
//! A = 2 r_b t, I = (2 r_b)³ t / 12 and A / I = 3 / r_b². It carries the
//! moment M = k_bend θ_b about y with k_bend = kn I / A = kn r_b² / 3 (N·m/rad),
//! θ_b accumulated from (ω_j − ω_i) dt; +M acts on i, −M on j. There is no
//! twist in the plane. Failure on the section's extreme fibre:
//! σ A = F_n + |M| r_b A / I = F_n + 3 |M| / r_b > Rn (= σ_t A).
use serde::{Deserialize, Serialize};

/// Which law the plane's bonds follow.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PlaneBondLaw {
    /// The seed's normal and shear springs, no moment.
    #[default]
    ElasticBrittle,
    /// The parallel bond: also a bending moment about y.
    Parallel,
}

/// One bond's bending state: its half-width r_b (m) and rotation θ_b (rad).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BondBend {
    pub r_b: f64,
    pub theta: f64,
}

impl BondBend {
    /// k_bend = kn I / A = kn r_b² / 3, N·m/rad.
    #[inline(always)]
    pub fn stiffness(&self, kn: f64) -> f64 {
        kn * self.r_b * self.r_b / 3.0
    }

    /// σ A of the section's fibre in most tension for a normal force `f_n`
    /// and moment `m`: F_n + 3 |M| / r_b (A / I = 3 / r_b²).
    #[inline(always)]
    pub fn tension_load(&self, f_n: f64, m: f64) -> f64 {
        f_n + 3.0 * m.abs() / self.r_b
    }
}
