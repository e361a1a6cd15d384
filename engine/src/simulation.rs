//! `Simulation`: the state of one scene and its step pipeline.
//!
//! `step()` runs named stages in a fixed order — neighbours → bonds → contacts →
//! tools → integrate → monitors — each timed. A scene holds only what it needs:
//! no bonds, no contacts, no tools means none of those stages run or allocate.
use crate::bonds::Bonds;
use crate::contacts::Contacts;
use crate::coupling::Hybrid;
use crate::energy::{EnergyLedger, StageEnergy, StageFlows};
use crate::error::EngineError;
use crate::integrate::{integrate, IntegrateSums, Integration};
use crate::particles::{Particles, Vec3};
use crate::recorder::ForceRecorder;
pub use crate::removal::Removal;
use crate::removal::{self, Store};
use crate::stages::{self, timed, NeighbourState};
use crate::tools::Tool;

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

/// Wall time spent in each stage, s.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageTimers {
    pub neighbours_s: f64,
    pub bonds_s: f64,
    pub contacts_s: f64,
    pub tools_s: f64,
    pub integrate_s: f64,
    pub monitors_s: f64,
    /// The FE forces and move, run beside the DEM stages (hybrid scenes only).
    pub fem_s: f64,
    /// The tie's serial parts: its preparation before the DEM stages and the
    /// Lagrange correction after them (hybrid scenes only).
    pub coupling_s: f64,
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
    pub removed: usize,
    /// Volume of the particles removed by absorbing tools, m³.
    pub removed_volume_m3: f64,
    /// Viscous boundary dashpots (absorbing sides); empty when the scene has none.
    pub dampers: Vec<Damper>,
    /// Scene-specific scalars for the summary, unit in the key.
    pub scene_outputs: std::collections::BTreeMap<String, f64>,
    /// A virtual laboratory test's measurement, sampled by the run loop.
    pub probe: Option<crate::probe::LabProbe>,
    /// The FE subdomain and its coupling (hybrid scenes); None builds and runs none of it.
    pub hybrid: Option<Box<Hybrid>>,
    /// The Verlet lists' grid, travel since their build and rebuild count.
    pub neighbours: NeighbourState,
    chunk_sums: Vec<IntegrateSums>,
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
            removed: 0,
            removed_volume_m3: 0.0,
            dampers: Vec::new(),
            scene_outputs: Default::default(),
            probe: None,
            hybrid: None,
            neighbours: NeighbourState {
                needs_rebuild: true,
                ..Default::default()
            },
            chunk_sums: Vec::new(),
        }
    }

    /// Advance one time step: the stages in their fixed order, each timed, their
    /// energy booked once in [`Self::monitors`].
    pub fn step(&mut self) -> Result<(), EngineError> {
        let mut timers = std::mem::take(&mut self.timers);
        let result = self.run_stages(&mut timers);
        self.timers = timers;
        result
    }

    fn run_stages(&mut self, timers: &mut StageTimers) -> Result<(), EngineError> {
        let (dt, check) = (
            self.settings.dt,
            self.step.is_multiple_of(self.settings.energy_interval),
        );
        // Shear increments use the velocity that moved the particles to x(t); at
        // the very first step nothing has moved yet, so there is no increment.
        let dt_slip = if self.step == 0 { 0.0 } else { dt };
        stages::place_ring_spheres(&mut self.particles, &self.tools);
        let external = self.has_external_loads();
        let (e, sums, fe) = match self.hybrid.take() {
            Some(mut h) => {
                let (e, sums, fe) = self.coupled_stages(&mut h, timers, dt_slip, external, check);
                self.hybrid = Some(h);
                (e, sums, Some(fe))
            }
            None => {
                let (e, sums) = self.dem_stages(timers, dt_slip, external, check, None);
                (e, sums, None)
            }
        };
        timed(&mut timers.monitors_s, || {
            self.monitors(&sums, fe, e, check)
        })
    }

    /// A hybrid step's stages. The tie reads the state at t first; at a kick
    /// the FE forces at u(t) and the FE trial move then run beside the DEM
    /// stages (disjoint state, so the result does not depend on the threads),
    /// between kicks the nodes' drift runs after them; the tie corrects both
    /// sides once the particles have moved.
    fn coupled_stages(
        &mut self,
        h: &mut Hybrid,
        timers: &mut StageTimers,
        dt_slip: f64,
        external: bool,
        check: bool,
    ) -> (StageEnergy, IntegrateSums, stages::FeStage) {
        let dt = self.settings.dt;
        let kick = h.fe_kick(self.step, dt);
        let (tie, trial) = timed(&mut timers.coupling_s, || {
            stages::coupling_prepare(h, &self.particles, kick, check)
        });
        let mut fe_s = 0.0;
        let ((e, sums), fe) = match kick {
            Some(_) => rayon::join(
                || self.dem_stages(timers, dt_slip, external, check, Some(tie)),
                || timed(&mut fe_s, || stages::fe_trial(trial, dt, check)),
            ),
            None => {
                let dem = self.dem_stages(timers, dt_slip, external, check, Some(tie));
                (dem, timed(&mut fe_s, || stages::fe_trial(trial, dt, check)))
            }
        };
        timers.fem_s += fe_s;
        let fe = timed(&mut timers.coupling_s, || {
            stages::fe_step(h, &mut self.particles, dt, fe, check)
        });
        (e, sums, fe)
    }

    /// The DEM stages of a step, neighbours to integration; `tie`: a hybrid's
    /// penalty forces on its linked particles (from `stages::coupling_prepare`).
    fn dem_stages(
        &mut self,
        timers: &mut StageTimers,
        dt_slip: f64,
        external: bool,
        check: bool,
        tie: Option<stages::TieForces<'_>>,
    ) -> (StageEnergy, IntegrateSums) {
        let dt = self.settings.dt;
        let mut e = StageEnergy::default();
        if self.contacts.is_some() || !self.tools.is_empty() {
            timed(&mut timers.neighbours_s, || self.refresh_neighbours());
        }
        if let Some(b) = &mut self.bonds {
            let (c, p) = (self.contacts.as_mut(), &self.particles);
            e += timed(&mut timers.bonds_s, || {
                stages::bond_forces(b, c, p, self.time_s, dt_slip, check)
            });
        }
        if let Some(c) = &mut self.contacts {
            e += timed(&mut timers.contacts_s, || {
                stages::contact_forces(c, &self.particles, dt_slip)
            });
        }
        if external {
            stages::clear_external_loads(&mut self.particles);
            e += stages::boundary_dampers(&mut self.particles, &self.dampers, dt);
        }
        if let Some(tie) = tie {
            stages::coupling_forces(tie, &mut self.particles);
        }
        if !self.tools.is_empty() {
            e += timed(&mut timers.tools_s, || self.tools_and_removals(dt_slip));
        }
        let sums = timed(&mut timers.integrate_s, || self.integrate(external, check));
        (e, sums)
    }

    /// Rebuild the Verlet list and the tool candidates if they may be stale.
    fn refresh_neighbours(&mut self) {
        stages::refresh_neighbours(
            &mut self.neighbours,
            &self.particles,
            self.bonds.as_ref(),
            self.contacts.as_mut(),
            &mut self.tools,
            self.settings.skin,
        );
    }

    /// Tools, dampers and the FE tie put loads into `Particles::force`/`torque`.
    fn has_external_loads(&self) -> bool {
        !self.tools.is_empty() || !self.dampers.is_empty() || self.hybrid.is_some()
    }

    /// The particle store and its interaction lists, for a removal.
    fn store(&mut self) -> Store<'_> {
        Store {
            particles: &mut self.particles,
            bonds: self.bonds.as_mut(),
            contacts: self.contacts.as_mut(),
            tools: &mut self.tools,
            removed: &mut self.removed,
            removed_volume_m3: &mut self.removed_volume_m3,
            time_s: self.time_s,
        }
    }

    /// Tool forces, then the removal rules that follow from them (worn-out ring
    /// spheres, bond-free particles touching an absorbing tool, particles
    /// crushed inside a tool).
    fn tools_and_removals(&mut self, dt_slip: f64) -> StageEnergy {
        let contacts = self.contacts.as_ref();
        let t = stages::tool_forces(&mut self.particles, &mut self.tools, contacts, dt_slip);
        let mut e = t.energy;
        e += removal::remove_worn_out(&mut self.store(), &t.worn_out);
        e += removal::remove_absorbed(&mut self.store());
        e += removal::remove_crushed(&mut self.store());
        e
    }

    fn integrate(&mut self, external: bool, measure_kinetic: bool) -> IntegrateSums {
        // No contact to gather (a bonded block at rest): skip the empty rows.
        // Adding their +0 changes no bit of a force a bond gather started.
        let contacts = self.contacts.as_ref();
        let contacts = contacts.filter(|c| !c.slots.is_empty() || self.bonds.is_none());
        let cfg = Integration {
            bonds: self.bonds.as_ref(),
            contacts,
            dt: self.settings.dt,
            gravity: self.settings.gravity,
            local_damping: self.settings.local_damping,
            domain: self.settings.domain,
            external,
            measure_kinetic,
            travel_scale2: Some(&self.neighbours.travel_scale2[..])
                .filter(|w| w.len() == self.particles.len()),
        };
        integrate(&mut self.particles, &cfg, &mut self.chunk_sums)
    }

    /// Stage 9, monitors: non-finite and runaway velocities stop the run; tools
    /// advance; escaped particles are removed; the step's energy is booked and,
    /// at check steps, the balance closed.
    fn monitors(
        &mut self,
        sums: &IntegrateSums,
        fe: Option<stages::FeStage>,
        mut e: StageEnergy,
        check: bool,
    ) -> Result<(), EngineError> {
        let dt = self.settings.dt;
        let mut coupling_travel = 0.0;
        if let Some(fe) = &fe {
            e += fe.energy;
            coupling_travel = fe.coupling_travel_m;
            if let Some(a) = fe.first_bad {
                return Err(self.unstable(0, format!("non-finite velocity at FE node {a}")));
            }
        }
        e += stages::integration_energy(sums);
        e += stages::tool_dashpot_corrections(&self.particles, &self.tools, dt);
        self.check_velocities(sums)?;
        self.neighbours.particle_travel += sums.max_travel_v2.sqrt() * dt + coupling_travel;
        self.neighbours.tool_travel += stages::advance_tools(&mut self.tools, dt);
        if sums.escaped > 0 {
            // Removed after this step's measurement: its kinetic energy too was counted.
            let domain = self.settings.domain;
            e += removal::remove_escaped(&mut self.store(), domain);
        }
        self.recorder.accumulate(&self.tools);
        self.energy.book(&e.flows);
        if check {
            self.close_books(&e, fe.as_ref())?;
        }
        self.time_s += dt;
        self.step += 1;
        Ok(())
    }

    /// NaN/∞ and runaway speed stop the run naming the particle.
    fn check_velocities(&self, sums: &IntegrateSums) -> Result<(), EngineError> {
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
        Ok(())
    }

    /// Close the energy balance at a check step; an imbalance above the limit stops the run.
    fn close_books(
        &mut self,
        e: &StageEnergy,
        fe: Option<&stages::FeStage>,
    ) -> Result<(), EngineError> {
        if let Some(fe) = fe {
            self.energy.fem_kinetic_j = fe.fem_kinetic_j;
            self.energy.fem_strain_j = fe.fem_strain_j;
            self.energy.coupling_strain_j = fe.coupling_strain_j;
        }
        let error = self.energy.check(&e.stored, &e.flows).error;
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

    /// Let every wearing tool's surface recede by the wear booked so far. The
    /// contact strain the receding surface lets go of is booked as worn.
    pub fn apply_wear(&mut self) {
        for t in &mut self.tools {
            if t.wear.is_none() {
                continue;
            }
            let before = t.stored_energy(&self.particles);
            if let Some(w) = &mut t.wear {
                // The candidate lists hold what was within the skin of the
                // old surface: the recession counts as tool travel.
                self.neighbours.tool_travel += w.recede(&mut t.mesh);
            }
            t.mesh_changed();
            let worn_j = before - t.stored_energy(&self.particles);
            self.energy.book(&StageFlows {
                worn_j,
                ..Default::default()
            });
        }
    }

    /// Take particle i out of the simulation (see [`removal::remove_particle`]),
    /// booking its energy. Returns what was booked.
    pub fn remove_particle(&mut self, i: usize) -> Removal {
        let r = removal::remove_particle(&mut self.store(), i);
        self.energy.book(&r.flows);
        r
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
