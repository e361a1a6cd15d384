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
use rockcut_engine::packing::TARGET_FRACTION;
use rockcut_engine::BuiltScene;
use rockcut_proto::{RegionSpec, RockMaterial, Scenario, Scene};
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
    /// Largest particle-snapshot volume of one job (before compression), bytes.
    #[arg(long, env = "ROCKCUT_MAX_SNAPSHOT_BYTES", default_value_t = 50 << 30)]
    pub max_snapshot_bytes: u64,
    /// Most queued + running jobs of one user (429 above).
    #[arg(long, env = "ROCKCUT_MAX_JOBS_PER_USER", default_value_t = 16)]
    pub max_jobs_per_user: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_body_bytes: 8 << 20,
            max_particles: 5_000_000,
            max_steps: 1_000_000_000,
            max_simulated_time_s: 1000.0,
            max_snapshot_bytes: 50 << 30,
            max_jobs_per_user: 16,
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
    }
}

/// Estimated particles of the scene and the field whose radii set it.
pub fn estimated_particles(s: &Scenario) -> (f64, String) {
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
    };
    (n, "scene.rock.radius_min_m".into())
}

fn snapshot_bytes(particles: f64, snapshots: f64) -> f64 {
    snapshots * (particles * SNAPSHOT_BYTES_PER_PARTICLE + SNAPSHOT_OVERHEAD_BYTES)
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

    /// The checks possible on the scenario alone (cheap; at submission).
    pub fn check_scenario(&self, s: &Scenario) -> Result<(), Exceeded> {
        let (n, field) = estimated_particles(s);
        self.particles(n, &field, "would pack about")?;
        let Scene::Generic(_) = &s.scene else {
            return Ok(());
        };
        let run = &s.run;
        self.simulated_time(run.duration_s, "run.duration_s")?;
        let snaps = if run.snapshot_interval_s > 0.0 {
            (run.duration_s / run.snapshot_interval_s).ceil() + 2.0
        } else {
            2.0
        };
        self.snapshots(snapshot_bytes(n, snaps), "run.snapshot_interval_s")?;
        if let Some(dt) = run.time_step.fixed_s {
            self.steps(
                (run.duration_s / dt).ceil(),
                "run.duration_s",
                "with run.time_step.fixed_s needs",
            )?;
        }
        Ok(())
    }

    /// The exact checks on the built scene, before its first step.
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
        self.snapshots(snapshot_bytes(n, snaps), "run.snapshot_interval_s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> Scenario {
        serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap()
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
}
