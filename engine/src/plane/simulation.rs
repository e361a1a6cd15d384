//! `PlaneSimulation`: the state of one 2D scene and its step, the same stages
//! in the same order as [`crate::Simulation::step`] — neighbours → bonds →
//! contacts → tools → integrate → monitors — timed into the same
//! [`StageTimers`], their energy booked once into the shared ledger.
use super::bonds::PlaneBonds;
use super::contacts::PlaneContacts;
use super::discs::Discs;
use super::grid::{verlet_pairs, CellGrid};
use super::tools::PlaneTool;
use super::Vec2;
use crate::energy::{EnergyLedger, StageEnergy, StageFlows, Stored};
use crate::error::EngineError;
use crate::integrate::IntegrateSums;
use crate::recorder::ForceRecorder;
use crate::simulation::StageTimers;
use crate::stages::timed;

/// Integration and monitoring parameters of a 2D scene, validated when built.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlaneSettings {
    /// Time step, s.
    pub dt: f64,
    /// Gravity (x, z), m/s².
    pub gravity: Vec2,
    pub local_damping: f64,
    /// Verlet skin, m.
    pub skin: f64,
    pub energy_interval: u64,
    pub energy_error_limit: f64,
    /// Any disc faster than this (m/s) stops the run as a runaway.
    pub max_speed: f64,
}

/// The Verlet lists' bookkeeping (as [`crate::stages::NeighbourState`]).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct PlaneNeighbours {
    /// How far any disc (tool outline) may have moved since the last rebuild, m.
    pub disc_travel: f64,
    pub tool_travel: f64,
    pub needs_rebuild: bool,
    pub rebuilds: u64,
}

#[derive(Clone, Debug)]
pub struct PlaneSimulation {
    pub discs: Discs,
    pub bonds: Option<PlaneBonds>,
    pub contacts: Option<PlaneContacts>,
    pub tools: Vec<PlaneTool>,
    pub settings: PlaneSettings,
    pub step: u64,
    pub time_s: f64,
    pub energy: EnergyLedger,
    pub recorder: ForceRecorder,
    pub timers: StageTimers,
    pub neighbours: PlaneNeighbours,
    /// Scene-specific scalars for the summary, unit in the key.
    pub scene_outputs: std::collections::BTreeMap<String, f64>,
}

impl PlaneSimulation {
    pub fn new(
        discs: Discs,
        bonds: Option<PlaneBonds>,
        contacts: Option<PlaneContacts>,
        tools: Vec<PlaneTool>,
        settings: PlaneSettings,
    ) -> PlaneSimulation {
        let n_tools = tools.len();
        PlaneSimulation {
            discs,
            bonds,
            contacts,
            tools,
            settings,
            step: 0,
            time_s: 0.0,
            energy: EnergyLedger::default(),
            recorder: ForceRecorder::new(n_tools),
            timers: StageTimers::default(),
            neighbours: PlaneNeighbours {
                needs_rebuild: true,
                ..Default::default()
            },
            scene_outputs: Default::default(),
        }
    }

    pub fn len(&self) -> usize {
        self.discs.len()
    }

    pub fn is_empty(&self) -> bool {
        self.discs.is_empty()
    }

    /// Advance one time step.
    pub fn step(&mut self) -> Result<(), EngineError> {
        let mut timers = std::mem::take(&mut self.timers);
        let result = self.run_stages(&mut timers);
        self.timers = timers;
        result
    }

    fn run_stages(&mut self, timers: &mut StageTimers) -> Result<(), EngineError> {
        let dt = self.settings.dt;
        let check = self.step.is_multiple_of(self.settings.energy_interval);
        // Shear increments use the velocity that moved the discs to x(t).
        let dt_slip = if self.step == 0 { 0.0 } else { dt };
        self.discs.force.fill(Vec2::zeros());
        self.discs.torque.fill(0.0);
        let mut e = StageEnergy::default();
        if self.contacts.is_some() || !self.tools.is_empty() {
            timed(&mut timers.neighbours_s, || self.refresh_neighbours());
        }
        if self.bonds.is_some() {
            e += timed(&mut timers.bonds_s, || self.bond_stage(dt_slip, check));
        }
        if let Some(c) = &mut self.contacts {
            let s = timed(&mut timers.contacts_s, || {
                c.compute(&mut self.discs, dt_slip)
            });
            e.flows.friction_j += s.friction_j;
            e.flows.damping_j += s.damping_j;
            e.stored.contact_strain_j += s.strain_j;
        }
        if !self.tools.is_empty() {
            e += timed(&mut timers.tools_s, || self.tool_stage(dt_slip));
        }
        let (g, a) = (self.settings.gravity, self.settings.local_damping);
        let sums = timed(&mut timers.integrate_s, || {
            super::integrate::integrate(&mut self.discs, dt, g, a, check)
        });
        timed(&mut timers.monitors_s, || self.monitors(&sums, e, check))
    }

    /// Neighbours: rebuild the grid, the contact pairs (minus intact bonds) and
    /// the tools' candidates once anything may have moved half the skin.
    fn refresh_neighbours(&mut self) {
        let nb = &mut self.neighbours;
        let skin = self.settings.skin;
        let stale = nb.needs_rebuild
            || 2.0 * nb.disc_travel > skin
            || nb.disc_travel + nb.tool_travel > skin;
        if !stale {
            return;
        }
        if let Some(c) = &mut self.contacts {
            let d = &self.discs;
            let grid = CellGrid::build(&d.pos, 2.0 * d.max_radius() + skin);
            let mut pairs = verlet_pairs(&d.pos, &d.radius, &grid, skin);
            if let Some(b) = &self.bonds {
                let mut bonded: Vec<(u32, u32)> = b
                    .params
                    .iter()
                    .zip(&b.intact)
                    .filter(|(_, &ok)| ok)
                    .map(|(p, _)| (p.i.min(p.j), p.i.max(p.j)))
                    .collect();
                bonded.sort_unstable();
                pairs.retain(|p| bonded.binary_search(p).is_err());
            }
            c.rebuild(pairs);
        }
        for t in &mut self.tools {
            t.rebuild(&self.discs, skin);
        }
        nb.disc_travel = 0.0;
        nb.tool_travel = 0.0;
        nb.needs_rebuild = false;
        nb.rebuilds += 1;
    }

    /// Bonds: forces, breaks; a broken pair that overlaps hands its strain to
    /// the contact law (not a loss), and joins the contact list.
    fn bond_stage(&mut self, dt_slip: f64, check: bool) -> StageEnergy {
        let Some(b) = &mut self.bonds else {
            return StageEnergy::default();
        };
        let s = b.compute(&mut self.discs, self.time_s, dt_slip, check);
        let mut e = StageEnergy {
            flows: StageFlows {
                break_released_j: s.released_j,
                ..Default::default()
            },
            stored: Stored {
                bond_strain_j: s.strain_j,
                ..Default::default()
            },
        };
        if let Some(c) = &mut self.contacts {
            let d = &self.discs;
            for &(i, j) in &s.broken_pairs {
                let (i, j) = (i as usize, j as usize);
                let overlap = d.radius[i] + d.radius[j] - (d.pos[j] - d.pos[i]).norm();
                if overlap > 0.0 {
                    e.flows.break_released_j -= c.stored_energy(overlap);
                }
            }
            let sorted: Vec<(u32, u32)> = s
                .broken_pairs
                .iter()
                .map(|&(i, j)| (i.min(j), i.max(j)))
                .collect();
            c.add_pairs(&sorted);
        }
        e
    }

    fn tool_stage(&mut self, dt_slip: f64) -> StageEnergy {
        let mut e = StageEnergy::default();
        for t in &mut self.tools {
            let s = t.compute(&mut self.discs, dt_slip);
            e.flows.tool_work_j += s.work_j;
            e.flows.friction_j += s.friction_j;
            e.flows.damping_j += s.damping_j;
            e.stored.contact_strain_j += s.strain_j;
        }
        e
    }

    /// Let every wearing tool's outline recede by the wear booked so far; the
    /// contact strain the receding outline lets go of is booked as worn (as in 3D).
    pub fn apply_wear(&mut self) {
        for t in &mut self.tools {
            if t.wear.is_some() {
                let worn_j = t.apply_wear(&self.discs);
                self.energy.book(&StageFlows {
                    worn_j,
                    ..Default::default()
                });
            }
        }
    }

    /// Monitors: non-finite and runaway velocities stop the run; tools advance;
    /// the step's energy is booked and, at check steps, the balance closed.
    fn monitors(
        &mut self,
        sums: &IntegrateSums,
        mut e: StageEnergy,
        check: bool,
    ) -> Result<(), EngineError> {
        let dt = self.settings.dt;
        e.flows.damping_j += sums.damping_j;
        e.flows.gravity_work_j += sums.gravity_j;
        e.flows.boundary_work_j += sums.boundary_j;
        e.stored.kinetic_j += sums.kinetic_j;
        if let Some(i) = sums.first_bad {
            return Err(self.unstable(i, "non-finite velocity (NaN or infinity)".into()));
        }
        let max_speed = sums.max_v2.sqrt();
        if max_speed > self.settings.max_speed {
            return Err(self.unstable(
                self.fastest_disc(),
                format!(
                    "speed {max_speed:.4e} m/s exceeds the runaway limit {:.4e} m/s",
                    self.settings.max_speed
                ),
            ));
        }
        self.neighbours.disc_travel += max_speed * dt;
        let motion = self
            .tools
            .iter()
            .map(|t| t.max_step_motion(dt))
            .fold(0.0, f64::max);
        self.neighbours.tool_travel += motion;
        for t in &mut self.tools {
            t.advance(dt);
        }
        let loads: Vec<_> = self.tools.iter().map(|t| (t.force, t.torque)).collect();
        self.recorder.accumulate_loads(&loads);
        self.energy.book(&e.flows);
        if check {
            let error = self.energy.check(&e.stored, &e.flows).error;
            if error > self.settings.energy_error_limit {
                return Err(self.unstable(
                    self.fastest_disc(),
                    format!(
                        "energy balance error {error:.3e} exceeds the limit {:.3e} (runaway energy; fastest disc named)",
                        self.settings.energy_error_limit
                    ),
                ));
            }
        }
        self.time_s += dt;
        self.step += 1;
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

    fn fastest_disc(&self) -> usize {
        let mut best = (0, -1.0);
        for (i, v) in self.discs.vel.iter().enumerate() {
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
}
