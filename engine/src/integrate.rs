//! Central-difference (leapfrog) update of translation and rotation, with
//! Cundall's local non-viscous damping.
//!
//! Each particle gathers its bond and contact slots (fixed order), adds the
//! external forces of this step, and moves: v(t+dt/2) = v(t−dt/2) + dt F/m,
//! x(t+dt) = x(t) + dt v(t+dt/2); the same for ω with J = 2/5 m r². Per-chunk
//! sums over fixed-size chunks keep reductions independent of the thread count.
use crate::bonds::Bonds;
use crate::contacts::Contacts;
use crate::particles::{Motion, Particles, Vec3};
use rayon::prelude::*;

pub const CHUNK: usize = 1024;

pub struct Integration<'a> {
    pub bonds: Option<&'a Bonds>,
    pub contacts: Option<&'a Contacts>,
    pub dt: f64,
    pub gravity: Vec3,
    pub local_damping: f64,
    pub domain: Option<(Vec3, Vec3)>,
    /// `Particles::force`/`torque` hold external loads this step (tools); else they are not read.
    pub external: bool,
    /// Also sum the kinetic energy at time t (from the two half-step velocities).
    pub measure_kinetic: bool,
    /// Per particle, the weight of its squared speed in `max_travel_v2`; None: 1.
    pub travel_scale2: Option<&'a [f64]>,
}

/// Sums of one integration pass. Energies in J.
#[derive(Clone, Copy, Debug, Default)]
pub struct IntegrateSums {
    pub max_v2: f64,
    /// The largest squared speed times the particle's travel weight, m²/s².
    pub max_travel_v2: f64,
    pub first_bad: Option<usize>,
    pub kinetic_j: f64,
    pub damping_j: f64,
    pub gravity_j: f64,
    pub boundary_j: f64,
    pub escaped: u32,
}

/// Damping force of Cundall's law: −α |F_k| sign(v_k) per component.
#[inline(always)]
fn local_damping(f: &Vec3, v: &Vec3, alpha: f64) -> Vec3 {
    Vec3::new(
        -alpha * f.x.abs() * v.x.signum() * (v.x != 0.0) as u8 as f64,
        -alpha * f.y.abs() * v.y.signum() * (v.y != 0.0) as u8 as f64,
        -alpha * f.z.abs() * v.z.signum() * (v.z != 0.0) as u8 as f64,
    )
}

pub fn integrate(
    p: &mut Particles,
    cfg: &Integration,
    sums: &mut Vec<IntegrateSums>,
) -> IntegrateSums {
    let n = p.len();
    sums.resize(n.div_ceil(CHUNK), IntegrateSums::default());
    let fixed = Fixed {
        ext_f: &p.force,
        ext_t: &p.torque,
        radius: &p.radius,
        mass: &p.mass,
        inv_mass: &p.inv_mass,
        inv_inertia: &p.inv_inertia,
        motion: &p.motion,
    };
    p.pos
        .par_chunks_mut(CHUNK)
        .zip(p.vel.par_chunks_mut(CHUNK))
        .zip(p.omega.par_chunks_mut(CHUNK))
        .zip(sums.par_iter_mut())
        .enumerate()
        .for_each(|(c, (((pos, vel), omega), out))| {
            let first = c * CHUNK;
            *out = match terms_in(cfg) {
                (false, false) => {
                    integrate_chunk::<false, false>(cfg, &fixed, first, pos, vel, omega)
                }
                (false, true) => {
                    integrate_chunk::<false, true>(cfg, &fixed, first, pos, vel, omega)
                }
                (true, false) => {
                    integrate_chunk::<true, false>(cfg, &fixed, first, pos, vel, omega)
                }
                (true, true) => integrate_chunk::<true, true>(cfg, &fixed, first, pos, vel, omega),
            };
        });
    let mut total = IntegrateSums::default();
    for s in sums.iter() {
        total.max_v2 = total.max_v2.max(s.max_v2);
        total.max_travel_v2 = total.max_travel_v2.max(s.max_travel_v2);
        if total.first_bad.is_none() {
            total.first_bad = s.first_bad;
        }
        total.kinetic_j += s.kinetic_j;
        total.damping_j += s.damping_j;
        total.gravity_j += s.gravity_j;
        total.boundary_j += s.boundary_j;
        total.escaped += s.escaped;
    }
    total
}

/// Which of (local damping, gravity) the step must compute. A term that is
/// zero in the scene is left out of the compiled loop: adding +0 changes no
/// bit of a force that is not −0, and a force summed from a gather (which
/// starts at +0) never is; with neither bonds nor contacts both terms stay in.
fn terms_in(cfg: &Integration) -> (bool, bool) {
    let gathered = cfg.bonds.is_some() || cfg.contacts.is_some();
    (
        cfg.local_damping > 0.0 || !gathered,
        cfg.gravity != Vec3::zeros() || !gathered,
    )
}

/// The particle arrays integration reads but does not change.
struct Fixed<'a> {
    ext_f: &'a [Vec3],
    ext_t: &'a [Vec3],
    radius: &'a [f64],
    mass: &'a [f64],
    inv_mass: &'a [f64],
    inv_inertia: &'a [f64],
    motion: &'a [Motion],
}

/// Move the particles `first..first + pos.len()`; returns their sums. A
/// function of its own, the arrays it writes its arguments: the compiler then
/// knows those writes leave every array it reads alone (their addresses stay in
/// registers), and the arrays cut to the chunk's length drop the bounds checks.
/// Where the CPU has AVX2 the same code runs compiled for it ([`chunk_avx2`]).
#[inline(never)]
fn integrate_chunk<const DAMPED: bool, const WEIGHED: bool>(
    cfg: &Integration,
    fixed: &Fixed,
    first: usize,
    pos: &mut [Vec3],
    vel: &mut [Vec3],
    omega: &mut [Vec3],
) -> IntegrateSums {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { chunk_avx2::<DAMPED, WEIGHED>(cfg, fixed, first, pos, vel, omega) };
    }
    chunk::<DAMPED, WEIGHED>(cfg, fixed, first, pos, vel, omega)
}

/// [`chunk`] compiled for AVX2 (three-operand instructions, no register
/// copies); the same IEEE operations in the same order, so the same bits.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn chunk_avx2<const DAMPED: bool, const WEIGHED: bool>(
    cfg: &Integration,
    fixed: &Fixed,
    first: usize,
    pos: &mut [Vec3],
    vel: &mut [Vec3],
    omega: &mut [Vec3],
) -> IntegrateSums {
    chunk::<DAMPED, WEIGHED>(cfg, fixed, first, pos, vel, omega)
}

/// The body of [`integrate_chunk`], inlined into each instruction set's copy.
#[inline(always)]
fn chunk<const DAMPED: bool, const WEIGHED: bool>(
    cfg: &Integration,
    fixed: &Fixed,
    first: usize,
    pos: &mut [Vec3],
    vel: &mut [Vec3],
    omega: &mut [Vec3],
) -> IntegrateSums {
    let dt = cfg.dt;
    let n = pos.len();
    let range = first..first + n;
    let (vel, omega) = (&mut vel[..n], &mut omega[..n]);
    let (radius, mass) = (&fixed.radius[range.clone()], &fixed.mass[range.clone()]);
    let (inv_mass, inv_inertia) = (
        &fixed.inv_mass[range.clone()],
        &fixed.inv_inertia[range.clone()],
    );
    let travel_scale2 = cfg.travel_scale2.map(|s| &s[range.clone()]);
    let motion = &fixed.motion[range];
    let bond_rows = cfg.bonds.map(|b| b.adjacency.rows(&b.slots, first, n));
    // Looked up once here, not per particle.
    let bond_moments = cfg.bonds.filter(|b| b.has_moments());
    // Once bonds are gathered, f and t are never −0 (a sum that starts at +0
    // is not), so adding an empty contact row's +0 changes no bit: a chunk
    // with no contact at all (an intact bonded block) skips the contact rows.
    let contact_rows = cfg
        .contacts
        .map(|c| c.rows(first, n))
        .filter(|rows| cfg.bonds.is_none() || !rows.is_empty());
    let mut sums = IntegrateSums::default();
    let s = &mut sums;
    for k in 0..n {
        let i = first + k;
        if motion[k] == Motion::Removed {
            continue;
        }
        let r = radius[k];
        let (mut f, mut t) = if cfg.external {
            (fixed.ext_f[i], fixed.ext_t[i])
        } else {
            (Vec3::zeros(), Vec3::zeros())
        };
        if let Some(rows) = &bond_rows {
            let (bf, bt) = rows.gather(k, r);
            f += bf;
            t += match bond_moments {
                Some(b) => b.with_moments(bt, i),
                None => bt,
            };
        }
        if let Some(rows) = &contact_rows {
            let (cf, ct) = rows.gather(k, r);
            f += cf;
            t += ct;
        }
        let (v0, w0) = (vel[k], omega[k]);
        if motion[k] == Motion::Prescribed {
            // The boundary does work on the rest through the reaction −F.
            s.boundary_j -= (f.dot(&v0) + t.dot(&w0)) * dt;
            pos[k] += v0 * dt;
            // Its path counts in the lists' travel bound (not in the runaway check).
            note_travel(s, v0.norm_squared(), travel_scale2.map(|w| w[k]));
            continue;
        }
        let m = mass[k];
        if WEIGHED {
            f += cfg.gravity * m;
        }
        let (mut fd, mut td) = (Vec3::zeros(), Vec3::zeros());
        if DAMPED && cfg.local_damping > 0.0 {
            fd = local_damping(&f, &v0, cfg.local_damping);
            td = local_damping(&t, &w0, cfg.local_damping);
        }
        let (v1, w1) = if DAMPED {
            (
                v0 + (f + fd) * (inv_mass[k] * dt),
                w0 + (t + td) * (inv_inertia[k] * dt),
            )
        } else {
            (v0 + f * (inv_mass[k] * dt), w0 + t * (inv_inertia[k] * dt))
        };
        if DAMPED || WEIGHED {
            let vm = (v0 + v1) * 0.5;
            let wm = (w0 + w1) * 0.5;
            s.damping_j -= (fd.dot(&vm) + td.dot(&wm)) * dt;
            s.gravity_j += m * cfg.gravity.dot(&vm) * dt;
        }
        if cfg.measure_kinetic {
            // ½ m v(t−dt/2)·v(t+dt/2): the kinetic term that central
            // differences conserve exactly for linear springs.
            s.kinetic_j += 0.5 * m * v0.dot(&v1) + 0.5 / inv_inertia[k] * w0.dot(&w1);
        }
        vel[k] = v1;
        omega[k] = w1;
        pos[k] += v1 * dt;
        let v2 = v1.norm_squared();
        // x · 0 is ±0 for a finite x, NaN otherwise: one test for both.
        if !(v2 + w1.norm_squared() * r * r + pos[k].x * 0.0).is_finite() {
            s.first_bad.get_or_insert(i);
        }
        if v2 > s.max_v2 {
            s.max_v2 = v2;
        }
        note_travel(s, v2, travel_scale2.map(|w| w[k]));
        if let Some((lo, hi)) = cfg.domain {
            s.escaped += outside(&pos[k], &lo, &hi) as u32;
        }
    }
    sums
}

/// Raise the chunk's largest weighted squared speed (weight None: 1), m²/s².
#[inline(always)]
fn note_travel(s: &mut IntegrateSums, v2: f64, weight: Option<f64>) {
    let v2_travel = weight.map_or(v2, |w| v2 * w);
    if v2_travel > s.max_travel_v2 {
        s.max_travel_v2 = v2_travel;
    }
}

/// Whether `x` lies outside the box [lo, hi]. `|`, not `||`: all six
/// compares are made (packed), with no branch between them.
#[inline(always)]
fn outside(x: &Vec3, lo: &Vec3, hi: &Vec3) -> bool {
    (x.x < lo.x) | (x.y < lo.y) | (x.z < lo.z) | (x.x > hi.x) | (x.y > hi.y) | (x.z > hi.z)
}
