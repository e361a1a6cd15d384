//! Disc cutters that turn on their own axles (issue 18, item 1).
//!
//! A roller is a part of a tool's mesh (a set of its triangles, axisymmetric
//! about an axle fixed in the tool frame) that spins about that axle relative to
//! the tool. The mesh itself is not turned: an axisymmetric surface is the same
//! surface at any spin angle. Only the surface velocity at a contact gains the
//! spin, so tangential contact forces see rolling, not sliding.
//!
//! - `Kinematic`: the spin is set every step to the local rolling speed,
//!   ω = −v_c·(a × d)/R (v_c the centre's velocity, a the axle, d the direction
//!   into the rock): the rim point facing the rock has no velocity along the cut.
//!   The spin is part of the prescribed motion, so its contact work is tool work.
//! - `Free`: I dω/dt = T_rock − T_bearing (the axial Euler equation of a body
//!   symmetric about its axle; the head's rotation is perpendicular to every
//!   TBM axle, so it adds no axial term). Leapfrog in ω like the particles.
//!   Tool work then counts the drive (the tool's prescribed motion) only; the
//!   spin's kinetic energy is stored energy and the bearing's work is friction:
//!   the rock's gain from the spin, −T_rock ω dt, is what the spin loses.
use crate::mesh::TriMesh;
use crate::particles::Vec3;
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

/// A triangle that belongs to no roller.
pub const NO_ROLLER: u32 = u32::MAX;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SpinMode {
    Free {
        /// Moment of inertia about the axle, kg·m².
        inertia_kg_m2: f64,
        /// Bearing friction torque, N·m (≥ 0).
        bearing_torque_nm: f64,
    },
    Kinematic,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Roller {
    /// Axle centre, axle direction (unit) and the direction into the rock (unit,
    /// ⊥ axle), tool frame.
    pub centre: Vec3,
    pub axle: Vec3,
    pub down: Vec3,
    /// Rim radius, m.
    pub radius_m: f64,
    pub mode: SpinMode,
    /// Spin about the axle relative to the tool, rad/s: ω(t + dt/2) after a step.
    pub spin_rad_s: f64,
    /// This step's load of the rock on the roller (global axes, N) and its
    /// moment about the axle, N·m.
    #[serde(skip)]
    pub force: Vec3,
    #[serde(skip)]
    pub axle_torque_nm: f64,
    /// Run sums of the load in the roller's frame [normal, rolling, side], N, and
    /// the spin; per-step peaks (largest magnitude, sign kept).
    pub total_local_n: Vec3,
    pub peak_local_n: Vec3,
    pub total_spin_rad_s: f64,
    pub steps: u64,
    /// The same sums over the current force interval (checkpointed with the
    /// rest, so a run resumed mid-interval samples what it would have).
    pub interval_local_n: Vec3,
    pub interval_spin_rad_s: f64,
    pub interval_steps: u64,
}

/// The rollers of one tool and the roller each triangle belongs to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rollers {
    /// Per triangle of the tool mesh: its roller, or [`NO_ROLLER`].
    pub part: Vec<u32>,
    pub rollers: Vec<Roller>,
}

/// Energy terms of the rollers' step, J.
#[derive(Clone, Copy, Debug, Default)]
pub struct SpinSums {
    /// Spin kinetic energy at t, from the two half-step spins (free rollers).
    pub kinetic_j: f64,
    /// Work of the bearing torques this step.
    pub bearing_j: f64,
}

impl Roller {
    pub fn new(centre: Vec3, axle: Vec3, down: Vec3, radius_m: f64, mode: SpinMode) -> Roller {
        Roller {
            centre,
            axle: axle.normalize(),
            down: down.normalize(),
            radius_m,
            mode,
            spin_rad_s: 0.0,
            force: Vec3::zeros(),
            axle_torque_nm: 0.0,
            total_local_n: Vec3::zeros(),
            peak_local_n: Vec3::zeros(),
            total_spin_rad_s: 0.0,
            steps: 0,
            interval_local_n: Vec3::zeros(),
            interval_spin_rad_s: 0.0,
            interval_steps: 0,
        }
    }

    pub fn is_free(&self) -> bool {
        matches!(self.mode, SpinMode::Free { .. })
    }

    /// The roller's frame in global axes: normal (out of the rock), rolling
    /// (against the centre's travel along the cut), side (the axle).
    pub fn frame(&self, rotation: &UnitQuaternion<f64>, centre_velocity: &Vec3) -> [Vec3; 3] {
        let (a, d) = (rotation * self.axle, rotation * self.down);
        let along = a.cross(&d);
        let travel = if centre_velocity.dot(&along) < 0.0 {
            -along
        } else {
            along
        };
        [-d, -travel, a]
    }
}

impl Rollers {
    /// Roller `k` of the tool with origin `position`, orientation `rotation`,
    /// velocity `velocity` and angular velocity `angular_velocity`: the
    /// centre in global axes and its velocity.
    fn centre_motion(
        r: &Roller,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
        velocity: &Vec3,
        angular_velocity: &Vec3,
    ) -> (Vec3, Vec3) {
        let arm = rotation * r.centre;
        (position + arm, velocity + angular_velocity.cross(&arm))
    }

    /// The spin of rolling without slip: ω = −v_c·(a × d)/R.
    fn rolling_spin(
        r: &Roller,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
        velocity: &Vec3,
        angular_velocity: &Vec3,
    ) -> f64 {
        let (_, vc) = Self::centre_motion(r, position, rotation, velocity, angular_velocity);
        let along = (rotation * r.axle).cross(&(rotation * r.down));
        -vc.dot(&along) / r.radius_m
    }

    /// Every roller, free ones too, spinning as it would roll (a free disc
    /// starts rolling instead of being spun up by the rock).
    pub fn start_rolling(
        &mut self,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
        velocity: &Vec3,
        angular_velocity: &Vec3,
    ) {
        for k in 0..self.rollers.len() {
            let r = &self.rollers[k];
            let w = Self::rolling_spin(r, position, rotation, velocity, angular_velocity);
            self.rollers[k].spin_rad_s = w;
        }
    }

    /// Start of a tool step: kinematic rollers take the spin of the current
    /// motion; every roller's step load is cleared.
    pub fn begin_step(
        &mut self,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
        velocity: &Vec3,
        angular_velocity: &Vec3,
    ) {
        for k in 0..self.rollers.len() {
            let r = &self.rollers[k];
            let kinematic = r.mode == SpinMode::Kinematic;
            let w = Self::rolling_spin(r, position, rotation, velocity, angular_velocity);
            let r = &mut self.rollers[k];
            r.force = Vec3::zeros();
            r.axle_torque_nm = 0.0;
            if kinematic {
                r.spin_rad_s = w;
            }
        }
    }

    /// The spin part of the surface velocity at the global point `at` on
    /// triangle `t` with contact normal `n`, and whether it is drive (kinematic)
    /// or free spin. Only its part in the contact's tangent plane: the mesh does
    /// not turn, so the overlap changes with the tool's own motion alone (on a
    /// round rim the spin is tangent anyway; on a facet it is not quite).
    pub fn surface_velocity(
        &self,
        t: usize,
        at: &Vec3,
        n: &Vec3,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
    ) -> Option<(Vec3, bool)> {
        let k = *self.part.get(t)?;
        let r = self.rollers.get(k as usize)?;
        let arm = at - (position + rotation * r.centre);
        let w = (rotation * r.axle) * r.spin_rad_s;
        let v = w.cross(&arm);
        Some((v - n * n.dot(&v), r.is_free()))
    }

    /// Book the rock's force `f_on_tool` at the global point `at` on triangle t
    /// (contact normal `n`). The axle torque is that of its tangential part,
    /// the part that does work against the (tangential) spin velocity.
    pub fn add_load(
        &mut self,
        t: usize,
        at: &Vec3,
        n: &Vec3,
        f_on_tool: &Vec3,
        position: &Vec3,
        rotation: &UnitQuaternion<f64>,
    ) {
        let Some(&k) = self.part.get(t) else { return };
        let Some(r) = self.rollers.get_mut(k as usize) else {
            return;
        };
        let arm = at - (position + rotation * r.centre);
        r.force += f_on_tool;
        let tangential = f_on_tool - n * n.dot(f_on_tool);
        r.axle_torque_nm += arm.cross(&tangential).dot(&(rotation * r.axle));
    }

    /// End of a tool step: free rollers advance their spin by dt (bearing
    /// torque opposing it, sticking at rest while the rock's torque is below
    /// it); every roller adds its load to the run sums.
    pub fn end_step(
        &mut self,
        rotation: &UnitQuaternion<f64>,
        velocity: &Vec3,
        angular_velocity: &Vec3,
        dt: f64,
    ) -> SpinSums {
        let mut sums = SpinSums::default();
        for r in &mut self.rollers {
            if let SpinMode::Free {
                inertia_kg_m2: i,
                bearing_torque_nm: tb,
            } = r.mode
            {
                let w0 = r.spin_rad_s;
                let trial = w0 + dt * r.axle_torque_nm / i;
                let stop = dt * tb / i;
                let w1 = if trial.abs() <= stop {
                    0.0
                } else {
                    trial - stop * trial.signum()
                };
                // Bearing work with the spin's own trapezoid: exact for ½ I ω².
                sums.bearing_j += i * (trial - w1) * 0.5 * (w0 + w1);
                sums.kinetic_j += 0.25 * i * (w0 * w0 + w1 * w1);
                r.spin_rad_s = w1;
            }
            let vc = velocity + angular_velocity.cross(&(rotation * r.centre));
            let frame = r.frame(rotation, &vc);
            let local = Vec3::new(
                frame[0].dot(&r.force),
                frame[1].dot(&r.force),
                frame[2].dot(&r.force),
            );
            r.total_local_n += local;
            for c in 0..3 {
                if local[c].abs() > r.peak_local_n[c].abs() {
                    r.peak_local_n[c] = local[c];
                }
            }
            r.total_spin_rad_s += r.spin_rad_s;
            r.steps += 1;
            r.interval_local_n += local;
            r.interval_spin_rad_s += r.spin_rad_s;
            r.interval_steps += 1;
        }
        sums
    }

    /// Per roller its mean load in its frame [normal, rolling, side], N, and
    /// mean spin, rad/s, over the interval since the last call; resets them.
    pub fn take_interval(&mut self) -> Vec<([f64; 3], f64)> {
        self.rollers
            .iter_mut()
            .map(|r| {
                let n = r.interval_steps.max(1) as f64;
                let load = r.interval_local_n / n;
                let spin = r.interval_spin_rad_s / n;
                r.interval_local_n = Vec3::zeros();
                r.interval_spin_rad_s = 0.0;
                r.interval_steps = 0;
                ([load.x, load.y, load.z], spin)
            })
            .collect()
    }

    /// Spin kinetic energy now (between steps, from the last spin), J.
    pub fn kinetic_energy_j(&self) -> f64 {
        self.rollers
            .iter()
            .map(|r| match r.mode {
                SpinMode::Free { inertia_kg_m2, .. } => 0.5 * inertia_kg_m2 * r.spin_rad_s.powi(2),
                SpinMode::Kinematic => 0.0,
            })
            .sum()
    }

    /// Scalars for the run summary: per roller its mean and peak load in its
    /// frame and its mean and final spin, keys `{prefix}{k}_…`.
    pub fn outputs(&self, prefix: &str) -> Vec<(String, f64)> {
        let mut out = Vec::new();
        let axes = ["normal", "rolling", "side"];
        for (k, r) in self.rollers.iter().enumerate() {
            let n = r.steps.max(1) as f64;
            for (c, axis) in axes.iter().enumerate() {
                out.push((format!("{prefix}{k}_mean_{axis}_n"), r.total_local_n[c] / n));
                out.push((format!("{prefix}{k}_peak_{axis}_n"), r.peak_local_n[c]));
            }
            out.push((
                format!("{prefix}{k}_mean_spin_rad_s"),
                r.total_spin_rad_s / n,
            ));
            out.push((format!("{prefix}{k}_final_spin_rad_s"), r.spin_rad_s));
        }
        out
    }
}

/// Moment of inertia of a closed mesh of uniform density about the axis through
/// `centre` along the unit `axis`, kg·m² (the tetrahedra from `centre` to each
/// triangle: ∫x xᵀ dV = V/20 (Σ vᵢvᵢᵀ + (Σ vᵢ)(Σ vᵢ)ᵀ) for a tetrahedron with one
/// vertex at the origin).
pub fn axial_inertia(mesh: &TriMesh, centre: &Vec3, axis: &Vec3, density: f64) -> f64 {
    let a = axis.normalize();
    let mut total = 0.0;
    for tri in &mesh.triangles {
        let v = tri.map(|q| mesh.vertices[q as usize] - centre);
        let vol = v[0].dot(&v[1].cross(&v[2])) / 6.0;
        let s = v[0] + v[1] + v[2];
        // ∫|x|² − (x·a)² over the tetrahedron.
        let trace = v.iter().map(|x| x.norm_squared()).sum::<f64>() + s.norm_squared();
        let along = v.iter().map(|x| x.dot(&a).powi(2)).sum::<f64>() + s.dot(&a).powi(2);
        total += vol / 20.0 * (trace - along);
    }
    density * total
}
