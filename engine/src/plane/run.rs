//! Running a 2D simulation to its end through the same [`Observer`] (its
//! `plane_*` hooks), [`RunPlan`] and [`RunSummary`] as a 3D run.
use super::simulation::PlaneSimulation;
use crate::error::EngineError;
use crate::observer::{Observer, Progress};
use crate::particles::Vec3;
use crate::run::{RunEnd, RunPlan, StopClock, STOP_CHECK_WALL_S};
use rockcut_proto::{ForceSample, RunSummary, ToolSummary};

impl PlaneSimulation {
    /// Step until `plan.total_steps`, or until the observer asks to stop (asked
    /// after every force sample and at least every [`STOP_CHECK_WALL_S`] of wall time).
    pub fn run(&mut self, plan: &RunPlan, obs: &mut dyn Observer) -> Result<RunEnd, EngineError> {
        if self.step == 0 {
            obs.plane_snapshot(self);
        }
        let mut clock = StopClock::new(STOP_CHECK_WALL_S);
        while self.step < plan.total_steps {
            self.step()?;
            let last = self.step == plan.total_steps;
            if self.step.is_multiple_of(plan.wear_every) || last {
                self.apply_wear();
            }
            let sampled = self.report(plan, obs, last);
            if !last && (sampled || clock.due(self.step)) && obs.plane_should_stop(self) {
                return Ok(RunEnd::Stopped);
            }
        }
        Ok(RunEnd::Finished)
    }

    /// Force samples, snapshots, progress. Returns whether a force sample was sent.
    fn report(&mut self, plan: &RunPlan, obs: &mut dyn Observer, last: bool) -> bool {
        let sampled = self.step.is_multiple_of(plan.force_every) || last;
        if sampled {
            let samples = self.force_samples();
            obs.forces(&samples);
            obs.plane_interval(self);
        }
        if (plan.snapshot_every > 0 && self.step.is_multiple_of(plan.snapshot_every)) || last {
            obs.plane_snapshot(self);
        }
        if self.step.is_multiple_of(self.settings.energy_interval) || last {
            obs.progress(&Progress {
                step: self.step,
                total_steps: plan.total_steps,
                time_s: self.time_s,
                energy_error: self.energy.last.error,
                bonds_broken: self.bonds_broken(),
            });
        }
        sampled
    }

    fn force_samples(&mut self) -> Vec<ForceSample> {
        let loads = self.recorder.take_interval();
        self.tools
            .iter()
            .zip(loads)
            .map(|(t, (f, m))| ForceSample {
                time_s: self.time_s,
                tool: t.name.clone(),
                force_n: [f.x, f.y, f.z],
                torque_nm: [m.x, m.y, m.z],
            })
            .collect()
    }

    pub fn bonds_broken(&self) -> usize {
        self.bonds.as_ref().map_or(0, |b| b.broken())
    }

    /// The result summary of the run so far (volumes are disc volumes π r² t).
    pub fn summary(&self, kind: &str, wall_time_s: f64) -> RunSummary {
        let (tension, shear) = self.bonds.as_ref().map_or((0, 0), |b| {
            let t = b
                .events
                .iter()
                .filter(|e| e.mode == crate::bonds::BreakMode::Tension)
                .count();
            (t, b.events.len() - t)
        });
        let arr = |v: Vec3| [v.x, v.y, v.z];
        let mut scene_outputs = self.scene_outputs.clone();
        scene_outputs.insert("thickness_m".into(), self.discs.thickness_m);
        RunSummary {
            scenario: kind.into(),
            steps: self.step,
            simulated_time_s: self.time_s,
            wall_time_s,
            time_step_s: self.settings.dt,
            particles: self.discs.len(),
            bonds_initial: self.bonds.as_ref().map_or(0, |b| b.len()),
            bonds_broken: self.bonds_broken(),
            bonds_broken_tension: tension,
            bonds_broken_shear: shear,
            particles_removed: 0,
            energy_balance_error: self.energy.last.error,
            energy: self.energy.last.clone(),
            tools: self
                .tools
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    let (f, m) = self.recorder.mean(k);
                    ToolSummary {
                        name: t.name.clone(),
                        mean_force_n: arr(f),
                        peak_force_n: arr(self.recorder.tools[k].peak_force),
                        mean_torque_nm: arr(m),
                        wear_volume_m3: t.wear.as_ref().map_or(0.0, |w| w.total_volume_m3()),
                        natural: None,
                    }
                })
                .collect(),
            particles_freed: self.particles_freed(),
            damaged_volume_m3: self.damaged_volume_m3(),
            scene_outputs,
            lab_test: None,
            // Known only to the caller that chose the threads.
            stepping_threads: 0,
        }
    }

    /// Volume of the discs that lost at least one bond, m³.
    pub fn damaged_volume_m3(&self) -> f64 {
        self.bonds.as_ref().map_or(0.0, |b| {
            let n = self.discs.len();
            let (degree, intact) = (b.degree(n), b.intact_on(n));
            (0..n)
                .filter(|&i| intact[i] < degree[i])
                .map(|i| self.discs.volume(i))
                .sum()
        })
    }

    /// Discs that had bonds and lost all of them.
    pub fn particles_freed(&self) -> usize {
        self.bonds.as_ref().map_or(0, |b| {
            let n = self.discs.len();
            let (degree, intact) = (b.degree(n), b.intact_on(n));
            (0..n).filter(|&i| degree[i] > 0 && intact[i] == 0).count()
        })
    }
}
