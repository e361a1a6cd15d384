//! Critical time step of the central-difference scheme.
//!
//! For particle i with translational stiffness sum K_t and rotational stiffness
//! sum K_r (springs to neighbours that may move against it), Gershgorin's bound
//! gives ω_i² ≤ 2 K_t / m_i + K_r / J_i; the scheme is stable for dt < 2 / ω_max.
//! Bonds enter with their kn and kt (and, for a law with moments, the larger of
//! its bending and twisting stiffness). Dynamic contacts (not known in advance) are
//! assumed at `ASSUMED_CONTACTS` neighbours of the particle's own size, or at its
//! bond count if larger; tools add one contact of their own stiffness. Hertz
//! contacts enter with their secant stiffness at an overlap of 1 % of R*. Viscous
//! contact damping shrinks the step by √(1 + ζ²) − ζ.
//!
//! The decision is made once per build ([`choose_time_step`]): each contributor
//! reports its bound into [`StepBounds`] while the scene is assembled (the
//! particles' bonds, contacts and tools in [`critical_step`]; the finite
//! elements and their coupling in `coupling::Hybrid::critical_step`), then dt
//! and the run plan follow from the bounds and `run.time_step`.
use crate::bonds::Bonds;
use crate::contact_law::ContactLaw;
use crate::error::EngineError;
use crate::particles::{Motion, Particles};
use crate::run::RunPlan;
use rockcut_proto::RunSpec;

/// Neighbours assumed for contacts that do not exist yet (a dense packing has ~6).
pub const ASSUMED_CONTACTS: f64 = 6.0;

/// The critical step and the particle that sets it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CriticalStep {
    pub dt_s: f64,
    pub particle: usize,
}

pub fn critical_step(
    p: &Particles,
    bonds: Option<&Bonds>,
    contact: Option<&ContactLaw>,
    tool_laws: &[ContactLaw],
) -> CriticalStep {
    let mut best = CriticalStep {
        dt_s: f64::INFINITY,
        particle: 0,
    };
    let damping_factor = contact
        .into_iter()
        .chain(tool_laws)
        .map(|l| l.damping_step_factor())
        .fold(1.0, f64::min);
    for i in 0..p.len() {
        if p.motion[i] != Motion::Free {
            continue;
        }
        let ri = p.radius[i];
        let (mut kt_sum, mut kr_sum) = (0.0, 0.0);
        let mut nbonds = 0.0;
        if let Some(b) = bonds {
            for &e in b.adjacency.row(i) {
                let bp = &b.params[(e >> 1) as usize];
                let other = if e & 1 == 0 { bp.j } else { bp.i } as usize;
                kt_sum += bp.kn.max(bp.kt);
                kr_sum += bp.kt * ri * (ri + p.radius[other]);
                // A moment-carrying bond couples the two rotations directly (2k, Gershgorin).
                kr_sum += 2.0 * b.moment_stiffness((e >> 1) as usize, p);
                nbonds += 1.0;
            }
        }
        if let Some(law) = contact {
            let k = law.stiffness_bound(0.5 * ri);
            let z = ASSUMED_CONTACTS.max(nbonds);
            kt_sum = kt_sum.max(z * k);
            kr_sum = kr_sum.max(z * k * law.shear_ratio.min(1.0) * 2.0 * ri * ri);
        }
        for law in tool_laws {
            let k = law.stiffness_bound(0.5 * ri);
            kt_sum += k;
            kr_sum += k * ri * ri;
        }
        let w2 = 2.0 * kt_sum * p.inv_mass[i] + kr_sum * p.inv_inertia[i];
        if w2 > 0.0 {
            let dt = 2.0 / w2.sqrt() * damping_factor;
            if dt < best.dt_s {
                best = CriticalStep {
                    dt_s: dt,
                    particle: i,
                };
            }
        }
    }
    best
}

/// Every contributor's bound on the time step of one scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepBounds {
    /// The particles' bonds, contacts and tools.
    pub dem: CriticalStep,
    /// The finite elements and their coupling to the particles (a hybrid
    /// scene), s; it includes the particles' own bound.
    pub coupled_s: Option<f64>,
}

impl StepBounds {
    /// The bound of the whole scene, s.
    pub fn critical_s(&self) -> f64 {
        self.coupled_s.unwrap_or(self.dem.dt_s)
    }
}

/// The time step of a scene and the run plan that follows from it.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeStep {
    pub dt_s: f64,
    pub critical_s: f64,
    pub plan: RunPlan,
}

/// The one time-step decision: `run.time_step.fixed_s` (refused above a bound
/// unless forced) or the safety factor × the smallest bound; then the plan.
pub fn choose_time_step(b: &StepBounds, run: &RunSpec) -> Result<TimeStep, EngineError> {
    let ts = &run.time_step;
    let over = |dt: f64, bound: f64| dt > bound && !ts.force;
    let dt = match ts.fixed_s {
        Some(dt) if over(dt, b.dem.dt_s) => {
            return Err(EngineError::invalid(
                "run.time_step.fixed_s",
                format!(
                    "{dt:.4e} s exceeds the critical step {:.4e} s (set by particle {}); use a smaller step or set run.time_step.force = true",
                    b.dem.dt_s, b.dem.particle
                ),
            ))
        }
        Some(dt) if over(dt, b.critical_s()) => {
            return Err(EngineError::invalid(
                "run.time_step.fixed_s",
                format!(
                    "{dt:.4e} s exceeds the hybrid critical step {:.4e} s; use a smaller step or set run.time_step.force = true",
                    b.critical_s()
                ),
            ))
        }
        Some(dt) => dt,
        None if b.critical_s().is_finite() => ts.safety_factor * b.critical_s(),
        None => {
            return Err(EngineError::invalid(
                "run.time_step",
                "no interaction sets a critical step; give fixed_s",
            ))
        }
    };
    Ok(TimeStep {
        dt_s: dt,
        critical_s: b.critical_s(),
        plan: RunPlan::new(run, dt),
    })
}

/// Fraction of the FE mesh's critical step that a hybrid's automatic FE step
/// uses. Stability alone would allow nearly 1; the limit is accuracy at the
/// overlap, whose nodes are kicked once per FE step but tied to particles
/// that move every particle step: the energy balance is no longer exact
/// there, its error growing as the square of the FE step (`tests/coupling.rs`,
/// a pulse of 20 elements: 5e-4–8e-4 of its energy at about 0.5 of the
/// critical step, 2e-3 at 0.75, 3.6e-3 at 0.93–1.0, while the pulse is past the
/// overlap; ~1e-7 once it has come back).
pub const FE_STEP_FRACTION: f64 = 0.5;

/// Particle steps per FE step of a hybrid (multi-rate): `asked` (refused
/// beyond the mesh's critical step), or the largest n with
/// n dt ≤ [`FE_STEP_FRACTION`] × the mesh's critical step.
pub fn fe_substeps(asked: Option<u32>, dt: f64, fe_critical_s: f64) -> Result<u32, EngineError> {
    match asked {
        Some(n) if f64::from(n) * dt > fe_critical_s => Err(EngineError::invalid(
            "scene.hybrid.fe_substeps",
            format!(
                "{n} × the time step {dt:.4e} s exceeds the FE mesh's critical step {fe_critical_s:.4e} s (at most {})",
                (fe_critical_s / dt).floor().max(1.0)
            ),
        )),
        Some(n) => Ok(n),
        None => {
            let n = (FE_STEP_FRACTION * fe_critical_s / dt).floor();
            // Below 1 (or NaN): the FE steps with the particles.
            Ok(if n >= 1.0 { n.min(1000.0) as u32 } else { 1 })
        }
    }
}

/// The energy check interval of a multi-rate hybrid: `interval` rounded up to
/// a multiple of the FE step, so that every check is at a kick, where the
/// FE's kinetic energy ½ m v(t − Δt/2)·v(t + Δt/2) closes the balance.
pub fn check_interval(interval: u64, fe_substeps: u32) -> u64 {
    let n = u64::from(fe_substeps.max(1));
    interval.max(1).div_ceil(n) * n
}

#[cfg(test)]
mod fe_step_tests {
    use super::*;

    #[test]
    fn the_automatic_fe_step_is_half_the_mesh_bound() {
        assert_eq!(fe_substeps(None, 1.0, 6.31).unwrap(), 3);
        assert_eq!(fe_substeps(None, 1.0, 10.0).unwrap(), 5);
        // A mesh whose own step is shorter: the FE steps with the particles.
        assert_eq!(fe_substeps(None, 1.0, 0.7).unwrap(), 1);
        assert_eq!(check_interval(100, 3), 102);
        assert_eq!(check_interval(100, 5), 100);
        assert_eq!(check_interval(100, 1), 100);
        assert_eq!(fe_substeps(None, 1.0, f64::NAN).unwrap(), 1);
    }

    #[test]
    fn an_asked_fe_step_beyond_the_mesh_bound_is_refused_naming_the_field() {
        assert_eq!(fe_substeps(Some(6), 1.0, 6.31).unwrap(), 6);
        match fe_substeps(Some(7), 1.0, 6.31).unwrap_err() {
            EngineError::Invalid { field, reason } => {
                assert_eq!(field, "scene.hybrid.fe_substeps");
                assert!(
                    reason.contains("exceeds the FE mesh's critical step"),
                    "{reason}"
                );
            }
            e => panic!("{e:?}"),
        }
    }
}
