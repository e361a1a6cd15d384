//! The particle store: structure of arrays, one entry per rigid sphere.
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

pub type Vec3 = Vector3<f64>;

/// How a particle moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Motion {
    /// Newton–Euler under the forces acting on it.
    Free,
    /// Moves with its current (prescribed) velocity and spin, whatever the forces;
    /// zero velocity means fixed.
    Prescribed,
    /// Taken out of the simulation (left the domain, or absorbed by a tool).
    Removed,
}

/// Structure of arrays. Prescribed and removed particles carry `inv_mass = 0` and
/// `inv_inertia = 0`, so the integrator needs no branch to hold them.
#[derive(Clone, Debug, Default)]
pub struct Particles {
    pub pos: Vec<Vec3>,
    /// Translational velocity at the last half step, m/s.
    pub vel: Vec<Vec3>,
    /// Angular velocity at the last half step, rad/s.
    pub omega: Vec<Vec3>,
    pub force: Vec<Vec3>,
    pub torque: Vec<Vec3>,
    pub radius: Vec<f64>,
    pub mass: Vec<f64>,
    pub inv_mass: Vec<f64>,
    pub inv_inertia: Vec<f64>,
    pub material: Vec<u16>,
    pub motion: Vec<Motion>,
}

impl Particles {
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Add a free sphere at rest. Mass from the density, inertia 2/5 m r².
    pub fn push(&mut self, pos: Vec3, radius: f64, material: u16, density_kg_m3: f64) {
        let mass = density_kg_m3 * 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3);
        self.pos.push(pos);
        self.vel.push(Vec3::zeros());
        self.omega.push(Vec3::zeros());
        self.force.push(Vec3::zeros());
        self.torque.push(Vec3::zeros());
        self.radius.push(radius);
        self.mass.push(mass);
        self.inv_mass.push(1.0 / mass);
        self.inv_inertia.push(1.0 / (0.4 * mass * radius * radius));
        self.material.push(material);
        self.motion.push(Motion::Free);
    }

    /// Hold particle `i` at the given velocity and spin (zero: fixed).
    pub fn prescribe(&mut self, i: usize, vel: Vec3, omega: Vec3) {
        self.motion[i] = Motion::Prescribed;
        self.vel[i] = vel;
        self.omega[i] = omega;
        self.inv_mass[i] = 0.0;
        self.inv_inertia[i] = 0.0;
    }

    /// Take particle `i` out: it stops moving and no longer interacts.
    pub fn remove(&mut self, i: usize) {
        self.prescribe(i, Vec3::zeros(), Vec3::zeros());
        self.motion[i] = Motion::Removed;
    }

    pub fn is_active(&self, i: usize) -> bool {
        self.motion[i] != Motion::Removed
    }

    pub fn max_radius(&self) -> f64 {
        self.radius.iter().cloned().fold(0.0, f64::max)
    }

    pub fn moment_of_inertia(&self, i: usize) -> f64 {
        0.4 * self.mass[i] * self.radius[i] * self.radius[i]
    }
}
