//! A tool surface made of spheres that wear away: the seed paper's
//! particle-discretised cutter ring. The ring's spheres are prescribed particles
//! that follow the tool's rigid motion exactly; they meet the rock through the
//! cutter's contact law (`contacts::SurfaceLaw`). Each sphere accumulates Archard wear
//! dV = A · K · F_n · v_slip · dt / H from its contacts, and is removed once its
//! worn volume reaches `limit_fraction` of its own volume. The tool's load is the
//! sum of the contact forces on its spheres.
use crate::contacts::Contacts;
use crate::particles::{Particles, Vec3};
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParticleRing {
    /// Particle indices of the ring's spheres.
    pub members: Vec<u32>,
    /// Their centres in the tool frame, m.
    pub local: Vec<Vec3>,
    /// Worn volume of each sphere, m³.
    pub worn_m3: Vec<f64>,
    pub wear_constant: f64,
    pub hardness_pa: f64,
    pub acceleration: f64,
    /// A sphere is removed when its worn volume reaches this fraction of its volume.
    pub limit_fraction: f64,
    /// Spheres removed by wear so far.
    pub removed: usize,
}

/// This step's load on the ring's tool and the spheres worn out.
pub struct RingLoads {
    pub force: Vec3,
    pub torque: Vec3,
    pub worn_out: Vec<u32>,
}

impl ParticleRing {
    /// Put every active sphere where the tool's rigid motion carries it, with the
    /// rigid-body velocity and spin.
    pub fn place(
        &self,
        p: &mut Particles,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
        velocity: &Vec3,
        angular_velocity: &Vec3,
    ) {
        for (k, &i) in self.members.iter().enumerate() {
            let i = i as usize;
            if !p.is_active(i) {
                continue;
            }
            let arm = rotation * self.local[k];
            p.pos[i] = position + arm;
            p.vel[i] = velocity + angular_velocity.cross(&arm);
            p.omega[i] = *angular_velocity;
        }
    }

    /// Sum the contact forces on the spheres (the rock's load on the tool, moment
    /// about `origin`), book each sphere's Archard wear, list those worn out.
    pub fn loads_and_wear(
        &mut self,
        p: &Particles,
        contacts: &Contacts,
        origin: &Vec3,
        dt: f64,
    ) -> RingLoads {
        let mut out = RingLoads {
            force: Vec3::zeros(),
            torque: Vec3::zeros(),
            worn_out: Vec::new(),
        };
        for (k, &i) in self.members.iter().enumerate() {
            let i = i as usize;
            if !p.is_active(i) {
                continue;
            }
            contacts.for_each_touching(i, |j, f_on_i| {
                let d = p.pos[j] - p.pos[i];
                let n = d / d.norm();
                let at = p.pos[i] + n * p.radius[i];
                out.force += f_on_i;
                out.torque += (at - origin).cross(&f_on_i);
                let vrel = p.vel[j]
                    - p.vel[i]
                    - (p.omega[i] * p.radius[i] + p.omega[j] * p.radius[j]).cross(&n);
                let slip = (vrel - n * n.dot(&vrel)).norm();
                let normal_force = (-f_on_i.dot(&n)).max(0.0);
                self.worn_m3[k] +=
                    self.acceleration * self.wear_constant * normal_force * slip * dt
                        / self.hardness_pa;
            });
            let volume = 4.0 / 3.0 * std::f64::consts::PI * p.radius[i].powi(3);
            if self.worn_m3[k] >= self.limit_fraction * volume {
                out.worn_out.push(i as u32);
            }
        }
        out
    }

    pub fn worn_volume_m3(&self) -> f64 {
        self.worn_m3.iter().sum()
    }
}
