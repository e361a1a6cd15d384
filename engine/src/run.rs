//! Running a simulation to its end, reporting through an [`Observer`].
use crate::error::EngineError;
use crate::observer::{Observer, Progress};
use crate::particles::Vec3;
use crate::simulation::Simulation;
use rockcut_proto::{ForceSample, NaturalLoads, RunSpec, RunSummary, ToolSummary};
use std::time::Instant;

/// Step counts derived from a [`RunSpec`] and the time step (counts, not times,
/// so a resumed run samples at exactly the same steps). Output (`force_every`,
/// `snapshot_every`) only feeds the observer; every action that changes the
/// state has its own count, so output settings never change the physics.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RunPlan {
    pub total_steps: u64,
    pub force_every: u64,
    /// 0: a snapshot only at the start and the end.
    pub snapshot_every: u64,
    /// Worn tool surfaces recede every this many steps.
    #[serde(default = "one")]
    pub wear_every: u64,
    /// A lab probe samples (and tests its stop criterion) every this many steps.
    #[serde(default = "one")]
    pub probe_every: u64,
}

fn one() -> u64 {
    1
}

impl RunPlan {
    pub fn new(run: &RunSpec, dt: f64) -> RunPlan {
        let steps = |t: f64| ((t / dt).round() as u64).max(1);
        RunPlan {
            total_steps: ((run.duration_s / dt).ceil() as u64).max(1),
            force_every: steps(run.force_interval_s),
            snapshot_every: if run.snapshot_interval_s > 0.0 {
                steps(run.snapshot_interval_s)
            } else {
                0
            },
            wear_every: steps(run.wear_interval()),
            probe_every: steps(run.lab_sample_interval()),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunEnd {
    Finished,
    /// The observer asked to stop; the state is consistent and can be checkpointed.
    Stopped,
}

/// Longest wall time between two [`Observer::should_stop`] calls, s (half the
/// 0.5 s the server promises, so a slow step does not break the promise).
pub const STOP_CHECK_WALL_S: f64 = 0.25;
/// Steps between two looks at the clock (an `Instant::now` is ~25 ns; a step ≥ 1 µs).
const CLOCK_EVERY_STEPS: u64 = 16;

/// When to ask the observer whether to stop: on wall time, whatever the output settings.
pub struct StopClock {
    last: Instant,
    wall_s: f64,
}

impl StopClock {
    pub fn new(wall_s: f64) -> StopClock {
        StopClock {
            last: Instant::now(),
            wall_s,
        }
    }

    /// True (and restart the clock) once `wall_s` passed; looks at the clock every few steps.
    pub fn due(&mut self, step: u64) -> bool {
        if !step.is_multiple_of(CLOCK_EVERY_STEPS)
            || self.last.elapsed().as_secs_f64() < self.wall_s
        {
            return false;
        }
        self.last = Instant::now();
        true
    }
}

impl Simulation {
    /// Step until `plan.total_steps`, or until the observer asks to stop (asked
    /// after every force sample and at least every [`STOP_CHECK_WALL_S`] of wall time).
    pub fn run(&mut self, plan: &RunPlan, obs: &mut dyn Observer) -> Result<RunEnd, EngineError> {
        let mut clock = StopClock::new(STOP_CHECK_WALL_S);
        Ok(self
            .run_for(plan, obs, u64::MAX, &mut clock)?
            .unwrap_or(RunEnd::Finished))
    }

    /// [`Self::run`] for at most `max_steps` steps: None if it stopped for the
    /// count alone (the run goes on with the next call, exactly as if it had
    /// not paused), else how the run ended. Lets a caller change what the run
    /// steps on (its thread pool) between stretches. `clock` spans the
    /// stretches, so short ones still ask the observer on time.
    pub fn run_for(
        &mut self,
        plan: &RunPlan,
        obs: &mut dyn Observer,
        max_steps: u64,
        clock: &mut StopClock,
    ) -> Result<Option<RunEnd>, EngineError> {
        if self.step == 0 {
            obs.snapshot(self);
        }
        let stop_at = self.step.saturating_add(max_steps).min(plan.total_steps);
        while self.step < stop_at {
            self.step()?;
            let last = self.step == plan.total_steps;
            let probe_done = self.scheduled_actions(plan, last);
            let sampled = self.report(plan, obs, last || probe_done);
            if probe_done {
                return Ok(Some(RunEnd::Finished));
            }
            if !last && (sampled || clock.due(self.step)) && obs.should_stop(self) {
                return Ok(Some(RunEnd::Stopped));
            }
        }
        Ok((self.step >= plan.total_steps).then_some(RunEnd::Finished))
    }

    /// The state-changing actions on their own intervals: wear recession and the
    /// lab probe. Returns whether the probe finished (the test is over).
    fn scheduled_actions(&mut self, plan: &RunPlan, last: bool) -> bool {
        if self.step.is_multiple_of(plan.wear_every) || last {
            self.apply_wear();
        }
        let mut probe_done = false;
        if self.step.is_multiple_of(plan.probe_every) || last {
            if let Some(mut probe) = self.probe.take() {
                probe.sample(&self.particles, &self.tools, self.bonds_broken());
                probe_done = probe.finished();
                self.probe = Some(probe);
            }
        }
        probe_done
    }

    /// Output to the observer: force samples, snapshots, progress. Returns whether
    /// a force sample was sent.
    fn report(&mut self, plan: &RunPlan, obs: &mut dyn Observer, last: bool) -> bool {
        let sampled = self.step.is_multiple_of(plan.force_every) || last;
        if sampled {
            let samples = self.force_samples();
            obs.forces(&samples);
            let cutters = self.cutter_samples();
            if !cutters.is_empty() {
                obs.cutters(&cutters);
            }
            obs.interval(self);
        }
        if (plan.snapshot_every > 0 && self.step.is_multiple_of(plan.snapshot_every)) || last {
            obs.snapshot(self);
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

    /// Each rolling cutter's mean load and spin over the interval just ended
    /// (resets the interval sums).
    fn cutter_samples(&mut self) -> Vec<rockcut_proto::CutterSample> {
        let time_s = self.time_s;
        let mut out = Vec::new();
        for t in &mut self.tools {
            let Some(r) = &mut t.rollers else { continue };
            for (k, ([normal_n, rolling_n, side_n], spin_rad_s)) in
                r.take_interval().into_iter().enumerate()
            {
                out.push(rockcut_proto::CutterSample {
                    time_s,
                    tool: t.name.clone(),
                    cutter: k as u32,
                    normal_n,
                    rolling_n,
                    side_n,
                    spin_rad_s,
                });
            }
        }
        out
    }

    pub fn bonds_broken(&self) -> usize {
        self.bonds.as_ref().map_or(0, |b| b.broken())
    }

    /// The result summary of the run so far.
    pub fn summary(&self, kind: &str, wall_time_s: f64) -> RunSummary {
        let (tension, shear) = self.bonds.as_ref().map_or((0, 0), |b| {
            let t = b
                .events
                .iter()
                .filter(|e| e.mode == crate::bonds::BreakMode::Tension)
                .count();
            (t, b.events.len() - t)
        });
        RunSummary {
            scenario: kind.into(),
            steps: self.step,
            simulated_time_s: self.time_s,
            wall_time_s,
            time_step_s: self.settings.dt,
            particles: self.particles.len(),
            bonds_initial: self.bonds.as_ref().map_or(0, |b| b.initial()),
            bonds_broken: self.bonds_broken(),
            bonds_broken_tension: tension,
            bonds_broken_shear: shear,
            particles_removed: self.removed,
            energy_balance_error: self.energy.last.error,
            energy: self.energy.last.clone(),
            tools: self
                .tools
                .iter()
                .enumerate()
                .map(|(k, t)| {
                    let (f, m) = self.recorder.mean(k);
                    let p = self.recorder.tools[k].peak_force;
                    let arr = |v: Vec3| [v.x, v.y, v.z];
                    ToolSummary {
                        name: t.name.clone(),
                        mean_force_n: arr(f),
                        peak_force_n: arr(p),
                        mean_torque_nm: arr(m),
                        wear_volume_m3: match (&t.wear, &t.ring) {
                            (Some(w), _) => w.total_volume_m3(),
                            (None, Some(r)) => r.worn_volume_m3(),
                            (None, None) => 0.0,
                        },
                        natural: t.frame.as_ref().map(|fr| NaturalLoads {
                            axes: fr.axes.clone(),
                            basis: fr.basis.map(arr),
                            mean_force_n: arr(fr.resolve(&f)),
                            peak_force_n: arr(self.recorder.tools[k].peak_natural),
                            mean_torque_nm: arr(fr.resolve(&m)),
                        }),
                    }
                })
                .collect(),
            particles_freed: self.particles_freed(),
            damaged_volume_m3: self.damaged_volume_m3(),
            scene_outputs: {
                let mut o = self.scene_outputs.clone();
                if self.removed_volume_m3 > 0.0 {
                    o.insert("removed_volume_m3".into(), self.removed_volume_m3);
                }
                for t in &self.tools {
                    if let Some(r) = &t.ring {
                        o.insert("ring_spheres_worn_out".into(), r.removed as f64);
                    }
                    if let Some(r) = &t.rollers {
                        o.extend(r.outputs(&format!("{}_cutter", t.name)));
                    }
                }
                o
            },
            lab_test: self.probe.as_ref().map(|p| p.result()),
            // Known only to the caller that chose the threads.
            stepping_threads: 0,
        }
    }

    /// Volume of the particles that lost at least one bond, m³.
    pub fn damaged_volume_m3(&self) -> f64 {
        self.bonds.as_ref().map_or(0.0, |b| {
            let damage = b.damage(self.particles.len());
            (0..self.particles.len())
                .filter(|&i| damage[i] > 0.0)
                .map(|i| 4.0 / 3.0 * std::f64::consts::PI * self.particles.radius[i].powi(3))
                .sum()
        })
    }

    /// Particles that had bonds and lost all of them.
    pub fn particles_freed(&self) -> usize {
        self.bonds.as_ref().map_or(0, |b| {
            (0..self.particles.len())
                .filter(|&i| b.adjacency.degree(i) > 0 && b.intact_on(i) == 0)
                .count()
        })
    }
}

/// Wall-clock helper for drivers that time a whole run.
pub fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let out = f();
    (out, t.elapsed().as_secs_f64())
}
