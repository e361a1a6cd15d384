//! What one job may ask of a shared server, decided before any work starts.
//!
//! At submission (`check_scenario`, no build): the particle count the packing
//! will create (it is a formula of the region volume and the radii), the
//! simulated time and step count of a generic scene (exact when the time step is
//! fixed), and the snapshot volume that follows from them; then the caller's
//! queued + running jobs. Named scenes set their own duration and every scene
//! may compute its own time step, so after the build and before the first step
//! (`check_built`) the exact particle count, steps, simulated time and snapshot
//! volume are checked again and a job over a limit fails at once, naming it.
//! The particle count only falls during a run, so the snapshot bound holds to
//! the end.
//!
//! Every size a scenario implies that the build allocates is bounded here
//! before the build: particles, finite elements (an upper bound of the graded
//! grid), tool triangles; the coupling links are at most the particles. What
//! the run writes (force samples, snapshots, their bytes: particle clouds,
//! force messages and `forces.csv`) is bounded at submission when the duration
//! is known and exactly after the build. Wall time is bounded while running
//! (`execute` stops a job over `max_wall_time_s`); a run whose lower-bound
//! estimate (steps × particles × [`MIN_WALL_S_PER_PARTICLE_STEP`]) is over it is
//! refused before it starts.
use rockcut_engine::packing::TARGET_FRACTION;
use rockcut_engine::BuiltScene;
use rockcut_proto::{RegionSpec, RockMaterial, Scenario, Scene, ToolShape};
use std::f64::consts::PI;

/// Per-job and per-user limits of `serve` (flags or `ROCKCUT_MAX_*`).
#[derive(clap::Args, Clone, Debug, PartialEq)]
pub struct Limits {
    /// Largest accepted request body, bytes (413 above).
    #[arg(long, env = "ROCKCUT_MAX_BODY_BYTES", default_value_t = 8 << 20)]
    pub max_body_bytes: usize,
    /// Most particles in one job's scene.
    #[arg(long, env = "ROCKCUT_MAX_PARTICLES", default_value_t = 5_000_000)]
    pub max_particles: u64,
    /// Most time steps in one job.
    #[arg(long, env = "ROCKCUT_MAX_STEPS", default_value_t = 1_000_000_000)]
    pub max_steps: u64,
    /// Longest simulated time of one job, s.
    #[arg(long, env = "ROCKCUT_MAX_SIMULATED_TIME_S", default_value_t = 1000.0)]
    pub max_simulated_time_s: f64,
    /// Largest output of one job before compression, bytes: particle snapshots,
    /// force messages and `forces.csv`.
    #[arg(long, env = "ROCKCUT_MAX_SNAPSHOT_BYTES", default_value_t = DEFAULT_MAX_SNAPSHOT_BYTES)]
    pub max_snapshot_bytes: u64,
    /// Most snapshots of one job.
    #[arg(long, env = "ROCKCUT_MAX_SNAPSHOTS", default_value_t = 10_000)]
    pub max_snapshots: u64,
    /// Most force samples of one job (one per tool and force interval).
    #[arg(long, env = "ROCKCUT_MAX_FORCE_SAMPLES", default_value_t = 5_000_000)]
    pub max_force_samples: u64,
    /// Most finite elements of a hybrid scene (an upper bound of its graded grid).
    #[arg(long, env = "ROCKCUT_MAX_FE_ELEMENTS", default_value_t = 5_000_000)]
    pub max_fe_elements: u64,
    /// Most triangles of all tool meshes of a scene.
    #[arg(long, env = "ROCKCUT_MAX_TOOL_TRIANGLES", default_value_t = 2_000_000)]
    pub max_tool_triangles: u64,
    /// Most work of a macro rock's calibration: particles × time steps of all
    /// its virtual lab tests, as `calibrate::estimate_cost` bounds it (a default
    /// rock needs ~1.2e9; at ~1e-7 s each on one core, 2e10 is ~30 min).
    #[arg(
        long,
        env = "ROCKCUT_MAX_CALIBRATION_PARTICLE_STEPS",
        default_value_t = 2e10
    )]
    pub max_calibration_particle_steps: f64,
    /// Longest wall time of one job over all its attempts, s (it fails above).
    #[arg(long, env = "ROCKCUT_MAX_WALL_TIME_S", default_value_t = 86_400.0)]
    pub max_wall_time_s: f64,
    /// Most queued + running jobs of one user (429 above).
    #[arg(long, env = "ROCKCUT_MAX_JOBS_PER_USER", default_value_t = 16)]
    pub max_jobs_per_user: u64,
    /// Most bytes on disk of every file of one user's jobs, with the new job's
    /// estimated output (429 above; `DELETE /v1/jobs/{id}` frees space).
    #[arg(long, env = "ROCKCUT_MAX_DISK_BYTES_PER_USER", default_value_t = 50 << 30)]
    pub max_disk_bytes_per_user: u64,
}

/// 4 GiB.
pub const DEFAULT_MAX_SNAPSHOT_BYTES: u64 = 4 << 30;

/// A lower bound of the wall time of one particle-step on any machine this
/// server runs on (measured ~1e-7 s on one core of the reference machine; 1e-9
/// leaves room for 100 fast cores), s.
pub const MIN_WALL_S_PER_PARTICLE_STEP: f64 = 1e-9;

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_body_bytes: 8 << 20,
            max_particles: 5_000_000,
            max_steps: 1_000_000_000,
            max_simulated_time_s: 1000.0,
            max_snapshot_bytes: DEFAULT_MAX_SNAPSHOT_BYTES,
            max_snapshots: 10_000,
            max_force_samples: 5_000_000,
            max_fe_elements: 5_000_000,
            max_tool_triangles: 2_000_000,
            max_calibration_particle_steps: 2e10,
            max_wall_time_s: 86_400.0,
            max_jobs_per_user: 16,
            max_disk_bytes_per_user: 50 << 30,
        }
    }
}

/// A limit a job is over: which one, the value asked for, the field to blame.
#[derive(Clone, Debug, PartialEq)]
pub struct Exceeded {
    /// The limit's name, as its flag without dashes (`max_particles`).
    pub limit: &'static str,
    /// The scenario field that sets the value (JSON path).
    pub field: String,
    pub message: String,
}

impl std::fmt::Display for Exceeded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// Bytes of one particle in a snapshot message (nine float32 as base64) and of
/// the message around the points.
const SNAPSHOT_BYTES_PER_PARTICLE: f64 = 36.0 * 4.0 / 3.0;
const SNAPSHOT_OVERHEAD_BYTES: f64 = 1024.0;
/// Bytes of one force sample: its `forces.csv` row and its MCAP message (seven
/// full-precision numbers each, the JSON with its keys).
const FORCE_SAMPLE_BYTES: f64 = 180.0 + 260.0;

/// The particle count `packing::pack` will draw for this region and radii.
fn packed(volume_m3: f64, r_min: f64, r_max: f64) -> f64 {
    let mean_vol = PI / 3.0 * (r_min + r_max) * (r_min * r_min + r_max * r_max);
    (TARGET_FRACTION * volume_m3 / mean_vol).floor().max(1.0)
}

fn region_volume(r: &RegionSpec) -> f64 {
    match r {
        RegionSpec::Box { min_m, max_m } => (0..3).map(|k| max_m[k] - min_m[k]).product(),
        RegionSpec::Cylinder {
            radius_m, length_m, ..
        } => PI * radius_m * radius_m * length_m,
        // 2D only: counted by `estimated_discs`.
        RegionSpec::Annulus {
            inner_radius_m,
            outer_radius_m,
            ..
        } => PI * (outer_radius_m.powi(2) - inner_radius_m.powi(2)),
    }
}

/// Estimated particles of the scene and the field whose radii set it.
pub fn estimated_particles(s: &Scenario) -> (f64, String) {
    if let Some(n) = estimated_discs(s) {
        return (n, "scene.rock.radius_min_m".into());
    }
    let mat = |m: &RockMaterial, v: f64| packed(v, m.radius_min_m, m.radius_max_m);
    let cyl = |r: f64, l: f64| PI * r * r * l;
    let n = match &s.scene {
        Scene::Generic(g) => packed(
            region_volume(&g.rock.region),
            g.rock.radius_min_m,
            g.rock.radius_max_m,
        ),
        Scene::LinearCutting(c) => mat(&c.rock, c.block_m.iter().product()),
        Scene::PickCutting(c) => mat(&c.rock, c.block_m.iter().product()),
        Scene::Tbm(t) => mat(&t.rock, cyl(t.rock_radius_m, t.rock_length_m)),
        Scene::Ucs(u) => mat(&u.rock, cyl(u.specimen_radius_m, u.specimen_height_m)),
        Scene::Brazilian(b) => mat(&b.rock, cyl(b.disc_radius_m, b.thickness_m)),
        // Packed as the whole disc, then halved.
        Scene::Scb(b) => mat(&b.rock, cyl(b.radius_m, b.thickness_m)),
    };
    (n, "scene.rock.radius_min_m".into())
}

/// The disc count `plane::packing` draws for a 2D scene's x–z rectangle (None in 3D).
fn estimated_discs(s: &Scenario) -> Option<f64> {
    use rockcut_engine::plane::{packing::disc_count, Vec2};
    if s.scene.dimension() != 2 {
        return None;
    }
    let (lo, hi, r_min, r_max) = match &s.scene {
        Scene::Generic(g) => match &g.rock.region {
            RegionSpec::Box { min_m, max_m } => {
                (*min_m, *max_m, g.rock.radius_min_m, g.rock.radius_max_m)
            }
            RegionSpec::Annulus { .. } => {
                let region = rockcut_engine::plane::packing::PlaneRegion::of(&g.rock.region)?;
                let (r_min, r_max) = (g.rock.radius_min_m, g.rock.radius_max_m);
                return Some(region.disc_count(r_min, r_max).floor().max(1.0));
            }
            RegionSpec::Cylinder { .. } => return None,
        },
        Scene::LinearCutting(c) => (
            [0.0; 3],
            c.block_m,
            c.rock.radius_min_m,
            c.rock.radius_max_m,
        ),
        Scene::PickCutting(c) => (
            [0.0; 3],
            c.block_m,
            c.rock.radius_min_m,
            c.rock.radius_max_m,
        ),
        // The face section (rockcut_engine::plane::cutting::tbm).
        Scene::Tbm(t) => (
            [-t.rock_radius_m, 0.0, -t.rock_length_m],
            [t.rock_radius_m, 0.0, 0.0],
            t.rock.radius_min_m,
            t.rock.radius_max_m,
        ),
        _ => return None,
    };
    let (lo, hi) = (Vec2::new(lo[0], lo[2]), Vec2::new(hi[0], hi[2]));
    Some(disc_count(lo, hi, r_min, r_max).floor().max(1.0))
}

fn snapshot_bytes(particles: f64, snapshots: f64) -> f64 {
    snapshots * (particles * SNAPSHOT_BYTES_PER_PARTICLE + SNAPSHOT_OVERHEAD_BYTES)
}

/// An upper bound of the finite elements of a hybrid scene: the graded grid has
/// at most ⌈side / element size⌉ + 3 cells per axis (one more per DEM-zone face
/// inside the block), six tetrahedra per cell.
pub fn estimated_fe_elements(s: &Scenario) -> Option<(f64, String)> {
    let (h, block) = match &s.scene {
        Scene::LinearCutting(c) => (c.hybrid.as_ref()?, c.block_m),
        Scene::PickCutting(c) => (c.hybrid.as_ref()?, c.block_m),
        _ => return None,
    };
    let cells: f64 = block
        .iter()
        .map(|l| (l / h.element_size_m).ceil() + 3.0)
        .product();
    Some((6.0 * cells, "scene.hybrid.element_size_m".into()))
}

/// Triangles of a parametric tool surface with `segments` around it (side,
/// caps, flanks: at most eight per segment), or of an STL (50 bytes per
/// triangle in the binary form, more in ASCII).
fn shape_triangles(shape: &ToolShape) -> f64 {
    match shape {
        ToolShape::Box { .. } => 12.0,
        ToolShape::Plane { .. } => 2.0,
        ToolShape::Cylinder { segments, .. }
        | ToolShape::Cone { segments, .. }
        | ToolShape::DiscCutter { segments, .. } => 8.0 * *segments as f64,
        ToolShape::Stl { data_base64, .. } => (data_base64.len() as f64 * 0.75 / 50.0).ceil(),
    }
}

/// An upper bound of the tool triangles of the scene and the field that sets it.
pub fn estimated_tool_triangles(s: &Scenario) -> (f64, String) {
    let disc = |segments: u32| 8.0 * segments as f64;
    match &s.scene {
        Scene::Generic(g) => (
            g.tools.iter().map(|t| shape_triangles(&t.shape)).sum(),
            "scene.tools".into(),
        ),
        Scene::LinearCutting(c) => (disc(c.cutter.segments), "scene.cutter.segments".into()),
        Scene::Tbm(t) => (
            t.cutter_positions_m.len() as f64 * disc(t.cutter.segments) + 1024.0,
            "scene.cutter_positions_m".into(),
        ),
        _ => (1024.0, "scene".into()),
    }
}

impl Limits {
    fn particles(&self, n: f64, field: &str, how: &str) -> Result<(), Exceeded> {
        if n > self.max_particles as f64 {
            return Err(Exceeded {
                limit: "max_particles",
                field: field.into(),
                message: format!(
                    "max_particles: the scene {how} {n:.0} particles, above this server's limit of {} (--max-particles); use a smaller region or larger radii",
                    self.max_particles
                ),
            });
        }
        Ok(())
    }

    fn steps(&self, n: f64, field: &str, how: &str) -> Result<(), Exceeded> {
        if n > self.max_steps as f64 {
            return Err(Exceeded {
                limit: "max_steps",
                field: field.into(),
                message: format!(
                    "max_steps: the run {how} {n:.0} time steps, above this server's limit of {} (--max-steps); shorten run.duration_s",
                    self.max_steps
                ),
            });
        }
        Ok(())
    }

    fn simulated_time(&self, t: f64, field: &str) -> Result<(), Exceeded> {
        if t > self.max_simulated_time_s {
            return Err(Exceeded {
                limit: "max_simulated_time_s",
                field: field.into(),
                message: format!(
                    "max_simulated_time_s: the run simulates {t} s, above this server's limit of {} s (--max-simulated-time-s)",
                    self.max_simulated_time_s
                ),
            });
        }
        Ok(())
    }

    fn snapshots(&self, bytes: f64, field: &str) -> Result<(), Exceeded> {
        if bytes > self.max_snapshot_bytes as f64 {
            return Err(Exceeded {
                limit: "max_snapshot_bytes",
                field: field.into(),
                message: format!(
                    "max_snapshot_bytes: the snapshots would take about {bytes:.0} bytes, above this server's limit of {} bytes (--max-snapshot-bytes); raise run.snapshot_interval_s or use fewer particles",
                    self.max_snapshot_bytes
                ),
            });
        }
        Ok(())
    }

    fn count(
        limit: &'static str,
        max: u64,
        n: f64,
        field: &str,
        what: &str,
        hint: &str,
    ) -> Result<(), Exceeded> {
        if n > max as f64 {
            return Err(Exceeded {
                limit,
                field: field.into(),
                message: format!(
                    "{limit}: the scene would make {n:.0} {what}, above this server's limit of {max} (--{}); {hint}",
                    limit.replace('_', "-")
                ),
            });
        }
        Ok(())
    }

    /// Force samples, snapshots and output bytes of a run of `steps` steps.
    fn outputs(&self, particles: f64, tools: f64, runs: RunCounts) -> Result<(), Exceeded> {
        let samples = tools.max(1.0) * runs.force_intervals;
        Self::count(
            "max_force_samples",
            self.max_force_samples,
            samples,
            "run.force_interval_s",
            "force samples",
            "raise run.force_interval_s",
        )?;
        Self::count(
            "max_snapshots",
            self.max_snapshots,
            runs.snapshots,
            "run.snapshot_interval_s",
            "snapshots",
            "raise run.snapshot_interval_s",
        )?;
        self.snapshots(
            snapshot_bytes(particles, runs.snapshots) + samples * FORCE_SAMPLE_BYTES,
            "run.snapshot_interval_s",
        )
    }

    fn wall_time(&self, particle_steps: f64, field: &str) -> Result<(), Exceeded> {
        let t = particle_steps * MIN_WALL_S_PER_PARTICLE_STEP;
        if t > self.max_wall_time_s {
            return Err(Exceeded {
                limit: "max_wall_time_s",
                field: field.into(),
                message: format!(
                    "max_wall_time_s: the run needs {particle_steps:.3e} particle-steps, at least {t:.0} s of wall time, above this server's limit of {} s (--max-wall-time-s)",
                    self.max_wall_time_s
                ),
            });
        }
        Ok(())
    }

    /// The sizes the build allocates: particles, finite elements, tool triangles.
    fn check_build_sizes(&self, s: &Scenario) -> Result<f64, Exceeded> {
        let (n, field) = estimated_particles(s);
        self.particles(n, &field, "would pack about")?;
        if let Some((e, field)) = estimated_fe_elements(s) {
            Self::count(
                "max_fe_elements",
                self.max_fe_elements,
                e,
                &field,
                "finite elements (at most)",
                "use a larger scene.hybrid.element_size_m",
            )?;
        }
        let (t, field) = estimated_tool_triangles(s);
        Self::count(
            "max_tool_triangles",
            self.max_tool_triangles,
            t,
            &field,
            "tool triangles (at most)",
            "use fewer tools or segments, or a coarser mesh",
        )?;
        Ok(n)
    }

    /// The work of the calibration a macro rock needs (an upper bound, from
    /// formulas: nothing is packed or run).
    fn calibration(&self, s: &Scenario) -> Result<(), Exceeded> {
        let Some(input) = rockcut_engine::calibration_input(s) else {
            return Ok(());
        };
        let cost = rockcut_engine::calibrate::estimate_cost(&input).particle_steps;
        let max = self.max_calibration_particle_steps;
        if cost > max {
            let limit = "max_calibration_particle_steps";
            return Err(Exceeded {
                limit,
                field: "scene.rock.model".into(),
                message: format!(
                    "{limit}: calibrating this rock may take {cost:.3e} particle-steps of virtual lab tests, above this server's limit of {max:.3e} (--max-calibration-particle-steps); give micro-parameters (\"from\": \"micro\") or targets of smaller strains (ucs_pa / young_modulus_pa)"
                ),
            });
        }
        Ok(())
    }

    /// The checks possible on the scenario alone (cheap; at submission). An
    /// ensemble counts whole: its outputs and wall time are those of `max`
    /// replicates (errors then name `run.replicates`).
    pub fn check_scenario(&self, s: &Scenario) -> Result<(), Exceeded> {
        self.check_one_run(s, 1.0)?;
        let r = s.run.replicates.max();
        if r > 1 {
            self.check_one_run(s, r as f64).map_err(|e| Exceeded {
                field: "run.replicates".into(),
                message: format!("the ensemble of up to {r} replicates: {}", e.message),
                ..e
            })?;
        }
        Ok(())
    }

    /// The submission checks of `replicates` runs of `s` together.
    fn check_one_run(&self, s: &Scenario, replicates: f64) -> Result<(), Exceeded> {
        let n = self.check_build_sizes(s)?;
        self.calibration(s)?;
        let Scene::Generic(g) = &s.scene else {
            return Ok(());
        };
        let run = &s.run;
        self.simulated_time(run.duration_s, "run.duration_s")?;
        let every = |i: f64| {
            if i > 0.0 {
                (run.duration_s / i).ceil() + 2.0
            } else {
                2.0
            }
        };
        let counts = RunCounts {
            force_intervals: replicates * (run.duration_s / run.force_interval_s).ceil(),
            snapshots: replicates * every(run.snapshot_interval_s),
        };
        self.outputs(n, g.tools.len() as f64, counts)?;
        if let Some(dt) = run.time_step.fixed_s {
            let steps = (run.duration_s / dt).ceil();
            self.steps(steps, "run.duration_s", "with run.time_step.fixed_s needs")?;
            self.wall_time(replicates * steps * n, "run.duration_s")?;
        }
        Ok(())
    }

    /// The job's bytes on disk as far as they can be told now (for the disk quota).
    pub fn estimated_output_bytes(&self, s: &Scenario) -> u64 {
        let Scene::Generic(g) = &s.scene else {
            return 0;
        };
        let (n, _) = estimated_particles(s);
        let run = &s.run;
        let snaps = if run.snapshot_interval_s > 0.0 {
            (run.duration_s / run.snapshot_interval_s).ceil() + 2.0
        } else {
            2.0
        };
        let samples =
            (g.tools.len() as f64).max(1.0) * (run.duration_s / run.force_interval_s).ceil();
        let replicates = s.run.replicates.max() as f64;
        (replicates * (snapshot_bytes(n, snaps) + samples * FORCE_SAMPLE_BYTES))
            .min(u64::MAX as f64) as u64
    }

    /// The limits one replicate of an ensemble of up to `replicates` runs
    /// under: the job's wall time shared equally, so the whole ensemble keeps
    /// to `max_wall_time_s`.
    pub fn per_replicate(&self, replicates: u32) -> Limits {
        Limits {
            max_wall_time_s: self.max_wall_time_s / replicates.max(1) as f64,
            ..self.clone()
        }
    }

    /// The exact checks on the built scene, before its first step.
    /// [`Self::check_built`] for a 2D scene (no tool triangles: polylines).
    pub fn check_plane(&self, b: &rockcut_engine::plane::PlaneScene) -> Result<(), Exceeded> {
        let n = b.info.particles as f64;
        self.particles(n, "scene.rock.radius_min_m", "holds")?;
        let steps = b.plan.total_steps as f64;
        self.simulated_time(steps * b.info.time_step_s, "run.duration_s")?;
        let how = format!("at its time step of {:.4e} s needs", b.info.time_step_s);
        self.steps(steps, "run.duration_s", &how)?;
        let counts = RunCounts {
            force_intervals: (steps / b.plan.force_every.max(1) as f64).ceil(),
            snapshots: match b.plan.snapshot_every {
                0 => 2.0,
                k => (steps / k as f64).ceil() + 2.0,
            },
        };
        self.outputs(n, b.sim.tools.len() as f64, counts)?;
        self.wall_time(steps * n, "run.duration_s")
    }

    pub fn check_built(&self, b: &BuiltScene) -> Result<(), Exceeded> {
        let n = b.info.particles as f64;
        self.particles(n, "scene.rock.radius_min_m", "holds")?;
        let steps = b.plan.total_steps as f64;
        self.simulated_time(steps * b.info.time_step_s, "run.duration_s")?;
        self.steps(
            steps,
            "run.duration_s",
            &format!("at its time step of {:.4e} s needs", b.info.time_step_s),
        )?;
        let snaps = match b.plan.snapshot_every {
            0 => 2.0,
            k => (steps / k as f64).ceil() + 2.0,
        };
        let counts = RunCounts {
            force_intervals: (steps / b.plan.force_every.max(1) as f64).ceil(),
            snapshots: snaps,
        };
        self.outputs(n, b.sim.tools.len() as f64, counts)?;
        self.wall_time(steps * n, "run.duration_s")
    }
}

/// What a run writes, counted: force intervals and snapshots.
#[derive(Clone, Copy)]
struct RunCounts {
    force_intervals: f64,
    snapshots: f64,
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn tiny() -> Scenario {
        serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap()
    }

    /// An ensemble counts whole: a scenario whose force samples fit once is
    /// refused as 8 replicates, naming `run.replicates`; its disk estimate is 8×.
    #[test]
    fn an_ensemble_counts_all_its_replicates() {
        let s = tiny();
        let samples = (s.run.duration_s / s.run.force_interval_s).ceil() as u64;
        let l = Limits {
            max_force_samples: 4 * samples,
            ..Default::default()
        };
        l.check_scenario(&s).unwrap();
        let mut ens = s.clone();
        ens.run.replicates = rockcut_proto::Replicates::Count(8);
        let e = l.check_scenario(&ens).unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_force_samples", "run.replicates")
        );
        assert!(e.message.contains("8 replicates"), "{e}");
        ens.run.replicates = rockcut_proto::Replicates::Count(4);
        l.check_scenario(&ens).unwrap();
        assert_eq!(
            l.estimated_output_bytes(&ens),
            4 * l.estimated_output_bytes(&s)
        );
        assert_eq!(l.per_replicate(4).max_wall_time_s, l.max_wall_time_s / 4.0);
    }

    /// The estimate is the packing's own count, so the check is exact.
    #[test]
    fn estimate_matches_the_built_scene() {
        let s = tiny();
        let built = rockcut_engine::build(&s).unwrap();
        let (n, _) = estimated_particles(&s);
        assert_eq!(n as usize, built.info.particles);
        let exact = Limits {
            max_particles: built.info.particles as u64,
            ..Default::default()
        };
        exact.check_scenario(&s).unwrap();
        exact.check_built(&built).unwrap();
        let below = Limits {
            max_particles: built.info.particles as u64 - 1,
            ..Default::default()
        };
        let e = below.check_scenario(&s).unwrap_err();
        assert_eq!(e.limit, "max_particles");
        assert!(e.message.contains(&built.info.particles.to_string()), "{e}");
        assert!(below.check_built(&built).is_err());
    }

    #[test]
    fn each_limit_names_itself() {
        let s = tiny();
        let built = rockcut_engine::build(&s).unwrap();
        let steps = built.plan.total_steps;
        let l = Limits {
            max_steps: steps - 1,
            ..Default::default()
        };
        l.check_scenario(&s).unwrap();
        let e = l.check_built(&built).unwrap_err();
        assert_eq!((e.limit, e.field.as_str()), ("max_steps", "run.duration_s"));
        assert!(e.message.contains(&steps.to_string()), "{e}");

        let mut fixed = s.clone();
        fixed.run.time_step.fixed_s = Some(1e-9);
        Limits::default().check_scenario(&fixed).unwrap();
        let l = Limits {
            max_steps: 1000,
            ..Default::default()
        };
        let e = l.check_scenario(&fixed).unwrap_err();
        assert_eq!(e.limit, "max_steps");

        let l = Limits {
            max_simulated_time_s: 1e-4,
            ..Default::default()
        };
        assert_eq!(
            l.check_scenario(&s).unwrap_err().limit,
            "max_simulated_time_s"
        );
        let l = Limits {
            max_snapshot_bytes: 10_000,
            ..Default::default()
        };
        let e = l.check_scenario(&s).unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_snapshot_bytes", "run.snapshot_interval_s")
        );
        assert!(l.check_built(&built).is_err());
    }

    /// A macro rock's calibration is bounded at submission (pick-small's rock:
    /// ~1e9 particle-steps by the estimate), a micro rock has none to bound.
    #[test]
    fn a_calibration_over_its_limit_is_refused_naming_the_rock_model() {
        let s: Scenario =
            serde_json::from_str(include_str!("../../scenarios/pick-small.json")).unwrap();
        Limits::default().check_scenario(&s).unwrap();
        let l = Limits {
            max_calibration_particle_steps: 1e8,
            ..Default::default()
        };
        let e = l.check_scenario(&s).unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_calibration_particle_steps", "scene.rock.model")
        );
        assert!(
            e.message.contains("--max-calibration-particle-steps"),
            "{e}"
        );
        // The tiny cut's rock has micro-parameters: nothing to calibrate.
        l.check_scenario(&tiny()).unwrap();
    }

    #[test]
    fn named_scenes_are_estimated_before_building() {
        let s: Scenario = serde_json::from_str(include_str!("../../scenarios/tbm.json")).unwrap();
        let (n, _) = estimated_particles(&s);
        assert!(n > 1000.0, "{n}");
        let l = Limits {
            max_particles: 1000,
            ..Default::default()
        };
        assert_eq!(l.check_scenario(&s).unwrap_err().limit, "max_particles");
    }

    /// A small hybrid DEM/FEM pick (micro rock: no calibration), a snapshot
    /// every 1e-4 s (also the execute tests' hybrid run).
    pub(crate) fn hybrid_pick(element_size_m: f64) -> Scenario {
        serde_json::from_value(serde_json::json!({
            "version": 1, "name": "tiny hybrid pick", "seed": 3,
            "scene": {
                "kind": "pick_cutting",
                "rock": {"density_kg_m3": 2630.0, "radius_min_m": 0.002, "radius_max_m": 0.003,
                    "model": {"from": "micro",
                        "bond": {"modulus_pa": 1e11, "shear_stiffness_ratio": 0.3,
                                 "tensile_strength_pa": 4e7, "shear_strength_pa": 8e7,
                                 "radius_factor": 1.0, "gap_tolerance": 0.1},
                        "contact": {"model": "linear", "young_modulus_pa": 1e11, "poisson_ratio": 0.25,
                                    "friction": 0.5, "restitution": 0.5, "shear_stiffness_ratio": 0.3}}},
                "block_m": [0.08, 0.05, 0.04],
                "tip_angle_rad": 1.396, "attack_angle_rad": 0.785, "tip_length_m": 0.03,
                "depth_of_cut_m": 0.008, "speed_m_s": 5.0, "cutting_length_m": 0.001,
                "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.8, "restitution": 0.5},
                "model": "hybrid",
                "hybrid": {"dem_half_width_m": 0.017, "dem_depth_m": 0.015, "overlap_m": 0.005,
                           "element_size_m": element_size_m}
            },
            "run": {"duration_s": 1.0, "force_interval_s": 2e-5, "snapshot_interval_s": 1e-4}
        }))
        .unwrap()
    }

    /// Finding 1: `element_size_m: 1e-7` made the mesh builder allocate ~6e16
    /// bytes and abort the process. It is refused by validation (field named),
    /// and the element bound refuses a too-fine mesh validation lets through;
    /// the bound is an upper bound of what the builder makes.
    #[test]
    fn a_too_fine_mesh_is_refused_before_building() {
        let e = hybrid_pick(1e-7).validate().unwrap_err();
        assert_eq!(e.field, "scene.hybrid.element_size_m", "{e:?}");
        assert!(e.reason.contains("radius_min_m"), "{e:?}");
        let e = Limits::default()
            .check_scenario(&hybrid_pick(1e-7))
            .unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_fe_elements", "scene.hybrid.element_size_m")
        );
        let ok = hybrid_pick(0.005);
        ok.validate().unwrap();
        let built = rockcut_engine::build(&ok).unwrap();
        let tets = built.sim.hybrid.as_ref().unwrap().fem.mesh.tets.len() as f64;
        let (bound, _) = estimated_fe_elements(&ok).unwrap();
        assert!(
            tets > 0.0 && tets <= bound,
            "{tets} elements, bound {bound}"
        );
        let tight = Limits {
            max_fe_elements: (bound - 1.0) as u64,
            ..Default::default()
        };
        assert_eq!(
            tight.check_scenario(&ok).unwrap_err().limit,
            "max_fe_elements"
        );
    }

    /// Force samples, snapshots, tool triangles and wall time implied by a
    /// small scenario are refused at submission, naming the field.
    #[test]
    fn outputs_triangles_and_wall_time_are_bounded() {
        let mut s = tiny();
        s.run.force_interval_s = 1e-12;
        s.validate().unwrap();
        let e = Limits::default().check_scenario(&s).unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_force_samples", "run.force_interval_s")
        );

        let mut s = tiny();
        s.run.snapshot_interval_s = 1e-9;
        let e = Limits::default().check_scenario(&s).unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_snapshots", "run.snapshot_interval_s")
        );

        let mut s = tiny();
        let Scene::Generic(g) = &mut s.scene else {
            panic!("tiny-cut is generic")
        };
        let tool = g.tools[0].clone();
        g.tools = (0..64)
            .map(|k| {
                let mut t = tool.clone();
                t.name = format!("t{k}");
                t.shape = ToolShape::Cylinder {
                    radius_m: 0.001,
                    length_m: 0.001,
                    segments: 4096,
                };
                t
            })
            .collect();
        s.validate().unwrap();
        let e = Limits::default().check_scenario(&s).unwrap_err();
        assert_eq!(
            (e.limit, e.field.as_str()),
            ("max_tool_triangles", "scene.tools")
        );

        let mut s = tiny();
        s.run.time_step.fixed_s = Some(1e-8);
        let l = Limits {
            max_wall_time_s: 1e-3,
            ..Default::default()
        };
        let e = l.check_scenario(&s).unwrap_err();
        assert_eq!(e.limit, "max_wall_time_s", "{e}");
        let built = rockcut_engine::build(&tiny()).unwrap();
        let l = Limits {
            max_wall_time_s: 1e-9,
            ..Default::default()
        };
        assert_eq!(l.check_built(&built).unwrap_err().limit, "max_wall_time_s");
    }

    /// Finding 16: forces.csv and the force messages count in the output bound.
    #[test]
    fn force_output_counts_in_the_byte_limit() {
        let s = tiny();
        let mut dense = tiny();
        dense.run.force_interval_s /= 100.0;
        let (a, b) = (
            Limits::default().estimated_output_bytes(&s),
            Limits::default().estimated_output_bytes(&dense),
        );
        assert!(b > a, "{a} {b}");
        assert!(Limits::default().max_snapshot_bytes <= 4 << 30);
    }
}
