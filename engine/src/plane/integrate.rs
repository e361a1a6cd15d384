//! Central differences for the discs (translation in x–z, spin about y) with
//! Cundall's local damping, as [`crate::integrate`] does for spheres:
//! v(t+dt/2) = v(t−dt/2) + dt F/m, x(t+dt) = x(t) + dt v(t+dt/2), in
//! fixed chunks of discs in parallel.
use super::discs::Discs;
use super::Vec2;
use crate::integrate::IntegrateSums;
use crate::particles::Motion;
use rayon::prelude::*;

/// Damping force of Cundall's law for one component: −α |F| sign(v).
#[inline(always)]
fn local_damping(f: f64, v: f64, alpha: f64) -> f64 {
    if v == 0.0 {
        0.0
    } else {
        -alpha * f.abs() * v.signum()
    }
}

/// Discs per parallel chunk: fixed, so the chunk sums (and their order) do
/// not depend on the thread count.
pub const CHUNK: usize = 1024;

/// Move every disc with the loads gathered this step, chunk by chunk in
/// parallel; the chunks' sums are added in chunk order (deterministic for any
/// thread count). `measure`: kinetic energy at t as ½ m v(t−dt/2)·v(t+dt/2),
/// which central differences conserve.
pub fn integrate(
    d: &mut Discs,
    dt: f64,
    gravity: Vec2,
    alpha: f64,
    measure: bool,
) -> IntegrateSums {
    let step = DiscStep {
        force: &d.force,
        torque: &d.torque,
        mass: &d.mass,
        inv_mass: &d.inv_mass,
        inv_inertia: &d.inv_inertia,
        radius: &d.radius,
        motion: &d.motion,
        dt,
        gravity,
        alpha,
        measure,
    };
    let sums: Vec<IntegrateSums> = d
        .pos
        .par_chunks_mut(CHUNK)
        .zip(d.vel.par_chunks_mut(CHUNK))
        .zip(d.omega.par_chunks_mut(CHUNK))
        .enumerate()
        .map(|(c, ((pos, vel), omega))| step.chunk(c * CHUNK, pos, vel, omega))
        .collect();
    let mut total = IntegrateSums::default();
    for s in &sums {
        total.max_v2 = total.max_v2.max(s.max_v2);
        if total.first_bad.is_none() {
            total.first_bad = s.first_bad;
        }
        total.kinetic_j += s.kinetic_j;
        total.damping_j += s.damping_j;
        total.gravity_j += s.gravity_j;
        total.boundary_j += s.boundary_j;
    }
    total
}

/// What one integration pass reads: the loads, the discs' constants, the step.
struct DiscStep<'a> {
    force: &'a [Vec2],
    torque: &'a [f64],
    mass: &'a [f64],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    radius: &'a [f64],
    motion: &'a [Motion],
    dt: f64,
    gravity: Vec2,
    alpha: f64,
    measure: bool,
}

impl DiscStep<'_> {
    /// Move the discs `base..base + pos.len()` (in order), returning their sums.
    fn chunk(
        &self,
        base: usize,
        pos: &mut [Vec2],
        vel: &mut [Vec2],
        omega: &mut [f64],
    ) -> IntegrateSums {
        let (dt, gravity, alpha) = (self.dt, self.gravity, self.alpha);
        let mut s = IntegrateSums::default();
        for k in 0..pos.len() {
            let i = base + k;
            match self.motion[i] {
                Motion::Removed => continue,
                Motion::Prescribed => {
                    // The boundary does work on the rest through the reaction −F.
                    s.boundary_j -= (self.force[i].dot(&vel[k]) + self.torque[i] * omega[k]) * dt;
                    pos[k] += vel[k] * dt;
                    continue;
                }
                Motion::Free => {}
            }
            let m = self.mass[i];
            let f = self.force[i] + gravity * m;
            let t = self.torque[i];
            let (v0, w0) = (vel[k], omega[k]);
            let fd = Vec2::new(
                local_damping(f.x, v0.x, alpha),
                local_damping(f.y, v0.y, alpha),
            );
            let td = local_damping(t, w0, alpha);
            let v1 = v0 + (f + fd) * (self.inv_mass[i] * dt);
            let w1 = w0 + (t + td) * (self.inv_inertia[i] * dt);
            let (vm, wm) = ((v0 + v1) * 0.5, 0.5 * (w0 + w1));
            s.damping_j -= (fd.dot(&vm) + td * wm) * dt;
            s.gravity_j += m * gravity.dot(&vm) * dt;
            if self.measure {
                s.kinetic_j += 0.5 * m * v0.dot(&v1) + 0.5 / self.inv_inertia[i] * w0 * w1;
            }
            vel[k] = v1;
            omega[k] = w1;
            pos[k] += v1 * dt;
            let v2 = v1.norm_squared();
            let r = self.radius[i];
            if !(v2 + w1 * w1 * r * r).is_finite() || !pos[k].x.is_finite() {
                s.first_bad.get_or_insert(i);
            }
            s.max_v2 = s.max_v2.max(v2);
        }
        s
    }
}
