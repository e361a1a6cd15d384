//! `Simulation`: the state of one scene and its step pipeline.
//!
//! `step()` runs named stages in a fixed order — neighbours → bonds → contacts →
//! tools → integrate → monitors — each timed. A scene holds only what it needs:
//! no bonds, no contacts, no tools means none of those stages run or allocate.
use crate::bonds::Bonds;
use crate::contacts::Contacts;
use crate::energy::EnergyLedger;
use crate::error::EngineError;
use crate::integrate::{integrate, IntegrateSums, Integration};
use crate::neighbors::{verlet_pairs, CellGrid};
use crate::particles::{Motion, Particles, Vec3};
use crate::recorder::ForceRecorder;
use crate::tools::Tool;
use std::time::Instant;

/// Integration and monitoring parameters, validated once when the scene is built.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Time step, s.
    pub dt: f64,
    /// Gravitational acceleration, m/s².
    pub gravity: Vec3,
    /// Cundall's local damping coefficient α (0 = off).
    pub local_damping: f64,
    /// Verlet skin, m: lists are rebuilt when particles may have moved half of it.
    pub skin: f64,
    /// Energy balance and stability check every this many steps.
    pub energy_interval: u64,
    /// Relative energy imbalance that stops the run.
    pub energy_error_limit: f64,
    /// Any particle faster than this (m/s) stops the run as a runaway.
    pub max_speed: f64,
    /// Particles whose centre leaves this box are removed.
    pub domain: Option<(Vec3, Vec3)>,
}

/// A dashpot that holds a boundary particle: F = −c_n (v·n) n − c_t (v − (v·n) n).
/// With c = ρ c_p A (normal) and ρ c_s A (tangential) it absorbs waves (Lysmer–Kuhlemeyer).
#[derive(Clone, Debug, PartialEq)]
pub struct Damper {
    pub particle: u32,
    /// Outward normal of the boundary.
    pub normal: Vec3,
    /// N·s/m.
    pub c_normal: f64,
    pub c_tangential: f64,
}

/// Energy booked by one particle removal, J: its kinetic energy, and the strain
/// energy its contacts and bonds held.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Removal {
    pub kinetic_j: f64,
    pub held_j: f64,
}

/// Wall time spent in each stage, s.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimers {
    pub neighbours_s: f64,
    pub bonds_s: f64,
    pub contacts_s: f64,
    pub tools_s: f64,
    pub integrate_s: f64,
    pub monitors_s: f64,
    /// Coupling forces and the FE step (hybrid scenes only).
    pub fem_s: f64,
}

#[derive(Clone, Debug)]
pub struct Simulation {
    pub particles: Particles,
    pub bonds: Option<Bonds>,
    pub contacts: Option<Contacts>,
    pub tools: Vec<Tool>,
    pub settings: Settings,
    pub step: u64,
    pub time_s: f64,
    pub energy: EnergyLedger,
    pub recorder: ForceRecorder,
    pub timers: StageTimers,
    pub rebuilds: u64,
    pub removed: usize,
    /// Volume of the particles removed by absorbing tools, m³.
    pub removed_volume_m3: f64,
    /// Viscous boundary dashpots (absorbing sides); empty when the scene has none.
    pub dampers: Vec<Damper>,
    /// Scene-specific scalars for the summary, unit in the key.
    pub scene_outputs: std::collections::BTreeMap<String, f64>,
    /// A virtual laboratory test's measurement, sampled by the run loop.
    pub probe: Option<crate::scenes::lab::LabProbe>,
    /// The FE subdomain and its coupling (hybrid scenes); None builds and runs none of it.
    pub hybrid: Option<Box<crate::coupling::Hybrid>>,
    /// Bound on how far any particle (tool surface) moved since the last rebuild, m.
    pub(crate) particle_travel: f64,
    pub(crate) tool_travel: f64,
    pub needs_rebuild: bool,
    grid: CellGrid,
    chunk_sums: Vec<IntegrateSums>,
}

fn secs(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

impl Simulation {
    pub fn new(
        particles: Particles,
        bonds: Option<Bonds>,
        contacts: Option<Contacts>,
        tools: Vec<Tool>,
        settings: Settings,
    ) -> Simulation {
        let n_tools = tools.len();
        Simulation {
            particles,
            bonds,
            contacts,
            tools,
            settings,
            step: 0,
            time_s: 0.0,
            energy: EnergyLedger::default(),
            recorder: ForceRecorder::new(n_tools),
            timers: StageTimers::default(),
            rebuilds: 0,
            removed: 0,
            removed_volume_m3: 0.0,
            dampers: Vec::new(),
            scene_outputs: Default::default(),
            probe: None,
            hybrid: None,
            particle_travel: 0.0,
            tool_travel: 0.0,
            needs_rebuild: true,
            grid: CellGrid::default(),
            chunk_sums: Vec::new(),
        }
    }

    fn needs_neighbours(&self) -> bool {
        self.contacts.is_some() || !self.tools.is_empty()
    }

    /// Rebuild the Verlet list and the tool candidates.
    fn rebuild_neighbours(&mut self) {
        let skin = self.settings.skin;
        let reach = 2.0 * self.particles.max_radius() + skin;
        self.grid = CellGrid::build(&self.particles, reach);
        if let Some(c) = &mut self.contacts {
            let pairs = verlet_pairs(&self.particles, &self.grid, skin);
            c.rebuild(&pairs, self.bonds.as_ref());
        }
        for t in &mut self.tools {
            t.rebuild(&self.particles, &self.grid, skin);
        }
        self.particle_travel = 0.0;
        self.tool_travel = 0.0;
        self.needs_rebuild = false;
        self.rebuilds += 1;
    }

    /// Advance one time step.
    pub fn step(&mut self) -> Result<(), EngineError> {
        let dt = self.settings.dt;
        let check = self.step % self.settings.energy_interval == 0;
        let flows_before = self.energy.flows();
        for t in &self.tools {
            if let Some(ring) = &t.ring {
                ring.place(
                    &mut self.particles,
                    &t.position,
                    &t.rotation,
                    &t.velocity,
                    &t.angular_velocity,
                );
            }
        }

        if self.needs_neighbours() {
            let t = Instant::now();
            let skin = self.settings.skin;
            if self.needs_rebuild
                || 2.0 * self.particle_travel > skin
                || self.particle_travel + self.tool_travel > skin
            {
                self.rebuild_neighbours();
            }
            self.timers.neighbours_s += secs(t);
        }

        // Shear increments use the velocity that moved the particles to x(t); at
        // the very first step nothing has moved yet, so there is no increment.
        let dt_slip = if self.step == 0 { 0.0 } else { dt };
        let mut bond_strain = 0.0;
        if let Some(b) = &mut self.bonds {
            let t = Instant::now();
            let (breaks, strain) = b.compute(&self.particles, dt_slip, check);
            bond_strain = strain;
            if breaks > 0 {
                let first = b.events.len();
                let pairs = b.collect_breaks(&self.particles, self.time_s, dt_slip);
                self.energy.break_released_j +=
                    b.events[first..].iter().map(|e| e.released_j).sum::<f64>();
                if let Some(c) = &mut self.contacts {
                    // A bond that breaks while its spheres overlap hands them to the
                    // contact law, which starts with strain of its own: not a loss.
                    for &(i, j) in &pairs {
                        let p = &self.particles;
                        let (i, j) = (i as usize, j as usize);
                        let reach = p.radius[i] + p.radius[j];
                        let overlap = reach - (p.pos[j] - p.pos[i]).norm();
                        if overlap > 0.0 {
                            let r_eff = p.radius[i] * p.radius[j] / reach;
                            self.energy.break_released_j -=
                                c.law.stored_energy(overlap, r_eff, &Vec3::zeros());
                        }
                    }
                    c.add_pairs(&pairs);
                }
            }
            self.timers.bonds_s += secs(t);
        }

        let mut contact_strain = 0.0;
        if let Some(c) = &mut self.contacts {
            let t = Instant::now();
            let s = c.compute(&self.particles, dt_slip);
            contact_strain = s.strain_j;
            self.energy.friction_j += s.friction_j;
            self.energy.damping_j += s.damping_j;
            self.timers.contacts_s += secs(t);
        }

        let external = !self.tools.is_empty() || !self.dampers.is_empty() || self.hybrid.is_some();
        if external {
            self.particles.force.fill(Vec3::zeros());
            self.particles.torque.fill(Vec3::zeros());
            for d in &self.dampers {
                let i = d.particle as usize;
                let v = self.particles.vel[i];
                let vn = d.normal * d.normal.dot(&v);
                let f = -vn * d.c_normal - (v - vn) * d.c_tangential;
                self.particles.force[i] += f;
                self.energy.damping_j -= f.dot(&v) * dt;
            }
        }
        if let Some(h) = &mut self.hybrid {
            let t = Instant::now();
            h.apply_constraint_forces(&mut self.particles, check);
            self.timers.fem_s += secs(t);
        }
        if !self.tools.is_empty() {
            let t = Instant::now();
            let mut worn_out = Vec::new();
            for tool in &mut self.tools {
                let s = tool.compute(&mut self.particles, dt_slip);
                self.energy.tool_work_j += s.work_j;
                self.energy.friction_j += s.friction_j;
                self.energy.damping_j += s.damping_j;
                contact_strain += s.strain_j;
                if let (Some(ring), Some(c)) = (&mut tool.ring, &self.contacts) {
                    // The spheres' work on the rock is booked as boundary work by
                    // the integrator (they are prescribed particles).
                    let loads = ring.loads_and_wear(&self.particles, c, &tool.position, dt_slip);
                    tool.force = loads.force;
                    tool.torque = loads.torque;
                    ring.removed += loads.worn_out.len();
                    worn_out.extend(loads.worn_out);
                }
            }
            for i in worn_out {
                contact_strain -= self.remove_particle(i as usize).held_j;
            }
            // The strain a removed particle held is booked as removed; take it out
            // of this step's measurement so that it is not counted twice.
            contact_strain -= self.remove_absorbed();
            self.timers.tools_s += secs(t);
        }

        let t = Instant::now();
        let sums = integrate(
            &mut self.particles,
            &Integration {
                bonds: self.bonds.as_ref(),
                contacts: self.contacts.as_ref(),
                dt,
                gravity: self.settings.gravity,
                local_damping: self.settings.local_damping,
                domain: self.settings.domain,
                external,
                measure_kinetic: check,
            },
            &mut self.chunk_sums,
        );
        self.timers.integrate_s += secs(t);

        // The FE side moves from u(t) with the forces at t; a Lagrange coupling
        // then corrects both sides' velocities at t + dt/2.
        let mut fem_stored = 0.0;
        let mut coupling_travel = 0.0;
        if let Some(h) = &mut self.hybrid {
            let t = Instant::now();
            let s = h.step_fem(&mut self.particles, dt, check);
            self.energy.damping_j += s.fem.damping_j;
            self.energy.boundary_work_j += s.fem.boundary_work_j;
            fem_stored =
                s.fem.kinetic_j + s.fem.strain_j + s.coupling_strain_j + s.kinetic_correction_j;
            coupling_travel = s.max_dv * dt;
            if check {
                self.energy.fem_kinetic_j = s.fem.kinetic_j;
                self.energy.fem_strain_j = s.fem.strain_j;
                self.energy.coupling_strain_j = s.coupling_strain_j;
            }
            self.timers.fem_s += secs(t);
            if let Some(a) = s.fem.first_bad {
                return Err(self.unstable(0, format!("non-finite velocity at FE node {a}")));
            }
        }

        let t = Instant::now();
        self.energy.damping_j += sums.damping_j;
        for tool in &self.tools {
            self.energy.damping_j += tool.dashpot_correction(&self.particles, dt);
        }
        self.energy.gravity_work_j += sums.gravity_j;
        self.energy.boundary_work_j += sums.boundary_j;
        if let Some(i) = sums.first_bad {
            return Err(self.unstable(i, "non-finite velocity (NaN or infinity)".into()));
        }
        let max_speed = sums.max_v2.sqrt();
        if max_speed > self.settings.max_speed {
            let i = self.fastest_particle();
            return Err(self.unstable(
                i,
                format!(
                    "speed {max_speed:.4e} m/s exceeds the runaway limit {:.4e} m/s",
                    self.settings.max_speed
                ),
            ));
        }
        self.particle_travel += max_speed * dt + coupling_travel;
        let tool_motion = self
            .tools
            .iter()
            .map(|t| t.max_step_motion(dt))
            .fold(0.0, f64::max);
        self.tool_travel += tool_motion;
        for tool in &mut self.tools {
            tool.advance(dt);
        }
        if sums.escaped > 0 {
            // Removed after this step's measurement: its kinetic energy too was counted.
            contact_strain -= self.remove_escaped();
        }
        self.recorder.accumulate(&self.tools);
        if check {
            let report = self.energy.check(
                sums.kinetic_j,
                bond_strain,
                contact_strain,
                fem_stored,
                flows_before,
            );
            let error = report.error;
            if error > self.settings.energy_error_limit {
                let i = self.fastest_particle();
                return Err(self.unstable(
                    i,
                    format!(
                        "energy balance error {error:.3e} exceeds the limit {:.3e} (runaway energy; fastest particle named)",
                        self.settings.energy_error_limit
                    ),
                ));
            }
        }
        self.time_s += dt;
        self.step += 1;
        self.timers.monitors_s += secs(t);
        Ok(())
    }

    fn unstable(&self, particle: usize, cause: String) -> EngineError {
        EngineError::Unstable {
            step: self.step,
            time_s: self.time_s,
            particle,
            cause,
        }
    }

    fn fastest_particle(&self) -> usize {
        let mut best = (0, -1.0);
        for (i, v) in self.particles.vel.iter().enumerate() {
            let s = v.norm_squared();
            if !(s <= best.1) {
                best = (i, s);
                if s.is_nan() {
                    break;
                }
            }
        }
        best.0
    }

    /// The seed's TBM rule: a particle touching an absorbing tool with no intact bond is removed.
    /// Returns the contact strain energy the removed particles held, J.
    fn remove_absorbed(&mut self) -> f64 {
        let mut doomed = Vec::new();
        for t in &self.tools {
            for &i in &t.touching {
                let i = i as usize;
                let free = self.bonds.as_ref().is_none_or(|b| b.intact_on(i) == 0);
                if free && self.particles.motion[i] == Motion::Free {
                    doomed.push(i);
                }
            }
        }
        doomed.sort_unstable();
        doomed.dedup();
        let mut held = 0.0;
        for i in doomed {
            self.removed_volume_m3 +=
                4.0 / 3.0 * std::f64::consts::PI * self.particles.radius[i].powi(3);
            held += self.remove_particle(i).held_j;
        }
        held
    }

    /// Let every wearing tool's surface recede by the wear booked so far. The
    /// contact strain the receding surface lets go of is booked as worn.
    pub fn apply_wear(&mut self) {
        for t in &mut self.tools {
            if t.wear.is_none() {
                continue;
            }
            let before = t.stored_energy(&self.particles);
            if let Some(w) = &mut t.wear {
                w.recede(&mut t.mesh);
            }
            t.mesh_changed();
            self.energy.worn_j += before - t.stored_energy(&self.particles);
        }
    }

    /// Remove free particles whose centre left the domain (their kinetic energy is booked).
    /// Returns the energy booked for them (kinetic and held), J.
    fn remove_escaped(&mut self) -> f64 {
        let Some((lo, hi)) = self.settings.domain else {
            return 0.0;
        };
        let mut held = 0.0;
        for i in 0..self.particles.len() {
            let x = self.particles.pos[i];
            let inside = (0..3).all(|k| x[k] >= lo[k] && x[k] <= hi[k]);
            if inside || self.particles.motion[i] != Motion::Free {
                continue;
            }
            let booked = self.remove_particle(i);
            held += booked.kinetic_j + booked.held_j;
        }
        held
    }

    /// Take particle i out of the simulation: its bonds break, its kinetic energy
    /// and the strain energy of its contacts are booked as removed, what its bonds
    /// held as released. Returns what was booked, so that a step that measured
    /// it already can leave it out.
    pub fn remove_particle(&mut self, i: usize) -> Removal {
        let p = &mut self.particles;
        // Prescribed particles (boundaries, tool spheres) carry no kinetic energy in the books.
        let kinetic_j = if p.motion[i] == Motion::Free {
            0.5 * p.mass[i] * p.vel[i].norm_squared()
                + 0.5 * p.moment_of_inertia(i) * p.omega[i].norm_squared()
        } else {
            0.0
        };
        self.energy.removed_j += kinetic_j;
        let mut held = 0.0;
        if let Some(c) = &mut self.contacts {
            held += c.release_particle(i, p);
        }
        for t in &mut self.tools {
            held += t.release_particle(i as u32);
        }
        self.energy.removed_j += held;
        if let Some(b) = &mut self.bonds {
            let row: Vec<u32> = b.adjacency.row(i).to_vec();
            for e in row {
                let before = b.events.len();
                b.force_break((e >> 1) as usize, p, self.time_s);
                let released = b.events[before..].iter().map(|e| e.released_j).sum::<f64>();
                self.energy.break_released_j += released;
                held += released;
            }
        }
        p.remove(i);
        self.removed += 1;
        Removal {
            kinetic_j,
            held_j: held,
        }
    }

    /// Number of particles (all, removed included).
    pub fn len(&self) -> usize {
        self.particles.len()
    }

    pub fn is_empty(&self) -> bool {
        self.particles.is_empty()
    }
}

/// The FE side of a hybrid scene, for snapshots: reference positions, displacements
/// (m) and connectivity.
pub struct FemNodes<'a> {
    pub reference_m: &'a [Vec3],
    pub displacement_m: &'a [Vec3],
    pub tets: &'a [[u32; 4]],
}

impl Simulation {
    /// FE nodes and displacements of a hybrid scene; None for pure DEM.
    pub fn fem_nodes(&self) -> Option<FemNodes<'_>> {
        self.hybrid.as_ref().map(|h| FemNodes {
            reference_m: &h.fem.mesh.nodes,
            displacement_m: &h.fem.u,
            tets: &h.fem.mesh.tets,
        })
    }
}
