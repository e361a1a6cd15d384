//! The stages of one step, each a function of the state it reads and writes (the
//! particle store and its interaction lists, never the whole `Simulation`), so a
//! stage can run on any part of the state it is handed. Each returns the energy
//! it moved as a [`StageEnergy`]; `Simulation::step` books them in one place.
use crate::bonds::Bonds;
use crate::contacts::Contacts;
use crate::coupling::{add_link_forces, FeTrial, Hybrid, Link};
use crate::energy::{StageEnergy, StageFlows, Stored};
use crate::fem::FemSums;
use crate::integrate::IntegrateSums;
use crate::neighbors::{verlet_pairs, CellGrid};
use crate::particles::{Particles, Vec3};
use crate::simulation::Damper;
use crate::tools::Tool;
use std::time::Instant;

/// Run `f`, adding its wall time to `acc` (s).
pub fn timed<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    *acc += t.elapsed().as_secs_f64();
    out
}

/// The Verlet lists' bookkeeping: the cell grid, how far anything moved since it
/// was built, and how often it was rebuilt.
#[derive(Clone, Debug, Default)]
pub struct NeighbourState {
    pub grid: CellGrid,
    /// Bound on how far any particle (tool surface) moved since the last rebuild, m.
    pub particle_travel: f64,
    pub tool_travel: f64,
    pub needs_rebuild: bool,
    pub rebuilds: u64,
    /// Per particle, the weight of its squared speed in `particle_travel`
    /// ([`crate::travel::travel_scales`]); empty: 1 for all.
    pub travel_scale2: Vec<f64>,
}

impl NeighbourState {
    /// Lists may be stale once any particle or tool surface may have moved half the skin.
    pub fn stale(&self, skin: f64) -> bool {
        self.needs_rebuild
            || 2.0 * self.particle_travel > skin
            || self.particle_travel + self.tool_travel > skin
    }
}

/// Stage 0, ring placement: a tool whose surface is a particle ring puts its
/// spheres at their exact rigid-motion positions and velocities.
pub fn place_ring_spheres(p: &mut Particles, tools: &[Tool]) {
    for t in tools {
        if let Some(ring) = &t.ring {
            ring.place(
                p,
                &t.position,
                &t.rotation,
                &t.velocity,
                &t.angular_velocity,
            );
        }
    }
}

/// Stage 1, neighbours: rebuild the cell grid, the Verlet list (minus
/// intact-bonded pairs) and each tool's candidates if they may be stale.
pub fn refresh_neighbours(
    nb: &mut NeighbourState,
    p: &Particles,
    bonds: Option<&Bonds>,
    contacts: Option<&mut Contacts>,
    tools: &mut [Tool],
    skin: f64,
) {
    if !nb.stale(skin) {
        return;
    }
    let reach = 2.0 * p.max_radius() + skin;
    nb.grid = CellGrid::build(p, reach);
    for t in tools.iter_mut() {
        t.rebuild(p, &nb.grid, skin);
    }
    nb.travel_scale2.clear();
    if let Some(c) = contacts {
        let pairs = verlet_pairs(p, &nb.grid, skin);
        c.rebuild(&pairs, bonds);
        nb.travel_scale2 = crate::travel::travel_scales(p, &nb.grid, &pairs, tools, skin);
    }
    nb.particle_travel = 0.0;
    nb.tool_travel = 0.0;
    nb.needs_rebuild = false;
    nb.rebuilds += 1;
}

/// Stage 2, bond forces: every bond into its slot; breaks are recorded in bond
/// order and their pairs join the contact list. `measure`: sum the bond strain.
pub fn bond_forces(
    b: &mut Bonds,
    contacts: Option<&mut Contacts>,
    p: &Particles,
    time_s: f64,
    dt_slip: f64,
    measure: bool,
) -> StageEnergy {
    let (breaks, strain) = b.compute(p, dt_slip, measure);
    let mut out = StageEnergy {
        stored: Stored {
            bond_strain_j: strain,
            ..Default::default()
        },
        ..Default::default()
    };
    if breaks == 0 {
        return out;
    }
    let first = b.events.len();
    let pairs = b.collect_breaks(p, time_s, dt_slip);
    out.flows.break_released_j = b.events[first..].iter().map(|e| e.released_j).sum::<f64>();
    if let Some(c) = contacts {
        // A bond that breaks while its spheres overlap hands them to the contact
        // law, which starts with strain of its own: not a loss.
        for &(i, j) in &pairs {
            let (i, j) = (i as usize, j as usize);
            let reach = p.radius[i] + p.radius[j];
            let overlap = reach - (p.pos[j] - p.pos[i]).norm();
            if overlap > 0.0 {
                let r_eff = p.radius[i] * p.radius[j] / reach;
                let law = c.law_between(p, i, j);
                out.flows.break_released_j -= law.stored_energy(overlap, r_eff, &Vec3::zeros());
            }
        }
        c.add_pairs(&pairs);
    }
    out
}

/// Stage 3, contact forces: every listed pair evaluates its law into its slot.
pub fn contact_forces(c: &mut Contacts, p: &Particles, dt_slip: f64) -> StageEnergy {
    let s = c.compute(p, dt_slip);
    StageEnergy {
        flows: StageFlows {
            friction_j: s.friction_j,
            damping_j: s.damping_j,
            ..Default::default()
        },
        stored: Stored {
            contact_strain_j: s.strain_j,
            ..Default::default()
        },
    }
}

/// Zero the particles' external loads before the stages that add to them.
pub fn clear_external_loads(p: &mut Particles) {
    p.force.fill(Vec3::zeros());
    p.torque.fill(Vec3::zeros());
}

/// Stage 4, boundary dampers: each holds its particle with
/// F = −c_n (v·n) n − c_t (v − (v·n) n) (external load); the power they take is damping.
pub fn boundary_dampers(p: &mut Particles, dampers: &[Damper], dt: f64) -> StageEnergy {
    let mut out = StageEnergy::default();
    for d in dampers {
        let i = d.particle as usize;
        let v = p.vel[i];
        let vn = d.normal * d.normal.dot(&v);
        let f = -vn * d.c_normal - (v - vn) * d.c_tangential;
        p.force[i] += f;
        out.flows.damping_j -= f.dot(&v) * dt;
    }
    out
}

/// The tie's penalty forces on its linked particles this step (hybrid).
#[derive(Clone, Copy)]
pub struct TieForces<'a> {
    pub links: &'a [Link],
    pub link_force: &'a [Vec3],
}

/// Stage 1b (hybrid), before the DEM stages: the tie reads the state at t
/// (penalty: forces at x(t), u(t); Lagrange on measured steps: v(t − dt/2)). Returns the
/// particles' share for [`coupling_forces`] and the FE trial step for
/// [`fe_trial`], borrowed apart so the two can run side by side; `kick_s`:
/// the FE step if this step starts one ([`Hybrid::fe_kick`]).
pub fn coupling_prepare<'a>(
    h: &'a mut Hybrid,
    p: &Particles,
    kick_s: Option<f64>,
    measure: bool,
) -> (TieForces<'a>, FeTrial<'a>) {
    let (links, link_force, trial) = h.prepare_split(p, kick_s, measure);
    (TieForces { links, link_force }, trial)
}

/// Stage 5, coupling forces (hybrid): the penalty forces onto the particles.
pub fn coupling_forces(tie: TieForces<'_>, p: &mut Particles) {
    add_link_forces(tie.links, tie.link_force, p);
}

/// Stage 5b (hybrid), beside stages 1–7 at a kick: the FE internal forces at
/// u(t) (the strain energy if `measure`), kicking the nodes over the FE step;
/// at every step the nodes' trial move to u(t + dt).
pub fn fe_trial(trial: FeTrial<'_>, dt: f64, measure: bool) -> FemSums {
    trial.run(dt, measure)
}

/// What the tool stage produced besides energy: ring spheres worn out this step.
#[derive(Debug, Default)]
pub struct ToolStage {
    pub energy: StageEnergy,
    pub worn_out: Vec<u32>,
}

/// Stage 6, tool forces: each tool's contacts in fixed order, into the
/// particles' external load and the tool's resultant; a ring tool's resultant
/// is the sum of its spheres' contact forces, and it lists its worn-out spheres.
pub fn tool_forces(
    p: &mut Particles,
    tools: &mut [Tool],
    contacts: Option<&Contacts>,
    dt_slip: f64,
) -> ToolStage {
    let mut out = ToolStage::default();
    for tool in tools {
        let s = tool.compute(p, dt_slip);
        out.energy.flows.tool_work_j += s.work_j;
        out.energy.flows.friction_j += s.friction_j;
        out.energy.flows.damping_j += s.damping_j;
        out.energy.stored.contact_strain_j += s.strain_j;
        // A free roller's spin: its kinetic energy is stored, its bearing's work friction.
        out.energy.stored.kinetic_j += s.spin_kinetic_j;
        out.energy.flows.friction_j += s.bearing_j;
        if let (Some(ring), Some(c)) = (&mut tool.ring, contacts) {
            // The spheres' work on the rock is booked as boundary work by the
            // integrator (they are prescribed particles).
            let loads = ring.loads_and_wear(p, c, &tool.position, dt_slip);
            tool.force = loads.force;
            tool.torque = loads.torque;
            ring.removed += loads.worn_out.len();
            out.worn_out.extend(loads.worn_out);
        }
    }
    out
}

/// Stage 8 (hybrid), after the DEM stages and [`fe_trial`] (`fe`: its sums):
/// a Lagrange tie corrects both sides' velocities at t + dt/2.
pub struct FeStage {
    pub energy: StageEnergy,
    /// How far the correction may have moved a particle, m.
    pub coupling_travel_m: f64,
    /// FE kinetic, FE strain and coupling strain energy, J (at measured steps).
    pub fem_kinetic_j: f64,
    pub fem_strain_j: f64,
    pub coupling_strain_j: f64,
    /// An FE node whose velocity is not finite.
    pub first_bad: Option<usize>,
}

pub fn fe_step(h: &mut Hybrid, p: &mut Particles, dt: f64, fe: FemSums, measure: bool) -> FeStage {
    let s = h.finish_step(p, dt, fe, measure);
    FeStage {
        energy: StageEnergy {
            flows: StageFlows {
                damping_j: s.fem.damping_j,
                boundary_work_j: s.fem.boundary_work_j,
                ..Default::default()
            },
            stored: Stored {
                fem_j: s.fem.kinetic_j
                    + s.fem.strain_j
                    + s.coupling_strain_j
                    + s.kinetic_correction_j,
                ..Default::default()
            },
        },
        coupling_travel_m: s.max_dv * dt,
        fem_kinetic_j: s.fem.kinetic_j,
        fem_strain_j: s.fem.strain_j,
        coupling_strain_j: s.coupling_strain_j,
        first_bad: s.fem.first_bad,
    }
}

/// The energy of the integration stage: the kinetic energy measured at t and
/// the work of local damping, gravity and prescribed (boundary) particles.
pub fn integration_energy(s: &IntegrateSums) -> StageEnergy {
    StageEnergy {
        flows: StageFlows {
            damping_j: s.damping_j,
            gravity_work_j: s.gravity_j,
            boundary_work_j: s.boundary_j,
            ..Default::default()
        },
        stored: Stored {
            kinetic_j: s.kinetic_j,
            ..Default::default()
        },
    }
}

/// Tool dashpot dissipation corrected to the mid-step velocity, once the particles moved.
pub fn tool_dashpot_corrections(p: &Particles, tools: &[Tool], dt: f64) -> StageEnergy {
    let mut out = StageEnergy::default();
    for tool in tools {
        out.flows.damping_j += tool.dashpot_correction(p, dt);
    }
    out
}

/// Advance the tools' prescribed motion by dt; returns the largest distance any
/// tool surface point moved, m.
pub fn advance_tools(tools: &mut [Tool], dt: f64) -> f64 {
    let motion = tools
        .iter()
        .map(|t| t.max_step_motion(dt))
        .fold(0.0, f64::max);
    for tool in tools {
        tool.advance(dt);
    }
    motion
}
