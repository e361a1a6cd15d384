//! The 2D run path of [`crate::execute`] (`dimension: 2`): the plane scene is
//! built (a macro rock with its 2D calibration), then stepped through the same
//! [`Observer`] into the same files — `forces.csv` by the one row function,
//! the hooks' samples and progress (SSE, job state), `snapshots.mcap` with the
//! discs as the 3D point cloud (points in the plane y = 0, spin in `wy`;
//! thickness in the scene metadata) — and `result.json` as the same
//! [`RunSummary`]. `checkpoint.bin` holds a [`PlaneCheckpointFile`] (the
//! engine's `PlaneCheckpoint` and the files' counts), written when due and at
//! shutdown; a resumed attempt restores it on a fresh build, cuts
//! `forces.csv` and the MCAP back to its step and continues bit-identically.
use crate::execute::{ExecConfig, Hooks, Outcome};
use crate::snapshots::{
    point_cloud_message, write_atomic, Error, McapSink, RunFiles, RunMeta, FIELDS,
};
use rockcut_engine::plane::checkpoint::PlaneCheckpoint;
use rockcut_engine::plane::{PlaneScene, PlaneSimulation};
use rockcut_engine::{Observer, Progress, RunEnd};
use rockcut_proto::job::{forces_csv_row, FORCES_CSV_HEADER};
use rockcut_proto::{ForceSample, JobPhase, JobProgress, Scenario};
use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::time::Instant;

/// `checkpoint.bin` of a 2D run: the plane state and the files' counts at its step.
#[derive(Serialize, Deserialize)]
pub struct PlaneCheckpointFile {
    pub format: u32,
    pub sim: PlaneCheckpoint,
    /// Samples in, and byte length of, `forces.csv` at this step.
    pub forces_count: u64,
    pub forces_bytes: u64,
    pub snapshots: u64,
    pub wall_time_s: f64,
    pub mcap_sequence: u32,
}

/// Not a 3D format (`snapshots::CHECKPOINT_FORMAT`): neither reads the other.
/// 0x2D02: tools carry their wear state (`PlaneTool::wear`).
/// 0x2D03: bonds carry their law and bending state (`PlaneBonds::bend`).
pub const PLANE_CHECKPOINT_FORMAT: u32 = 0x2D03;

fn decode(bytes: &[u8]) -> Result<PlaneCheckpointFile, Error> {
    let c: PlaneCheckpointFile = postcard::from_bytes(bytes)?;
    if c.format != PLANE_CHECKPOINT_FORMAT {
        return Err(format!(
            "2D checkpoint format {} is not {PLANE_CHECKPOINT_FORMAT}",
            c.format
        )
        .into());
    }
    Ok(c)
}

/// The 2D checkpoint to resume from, if resuming and one can be read (an
/// unreadable one is logged and the run starts over).
fn saved(files: &RunFiles, resume: bool) -> Option<PlaneCheckpointFile> {
    if !resume || !files.checkpoint().exists() {
        return None;
    }
    match std::fs::read(files.checkpoint())
        .map_err(Error::from)
        .and_then(|b| decode(&b))
    {
        Ok(c) => Some(c),
        Err(e) => {
            tracing::warn!(
                "{}: unreadable 2D checkpoint ({e}); starting over",
                files.checkpoint().display()
            );
            None
        }
    }
}

fn at<T, E: std::fmt::Display>(path: &std::path::Path, r: Result<T, E>) -> Result<T, Error> {
    r.map_err(|e| format!("{}: {e}", path.display()).into())
}

/// The 3D point cloud's fields and the discs' thickness, m.
const PLANE_FIELDS: [&str; 15] = {
    let mut f = [""; 15];
    let mut k = 0;
    while k < FIELDS.len() {
        f[k] = FIELDS[k];
        k += 1;
    }
    f[14] = "thickness";
    f
};

/// The discs as the 3D point cloud's fields (x, y = 0, z, radius, speed,
/// damage, v, ω, material, id) and their thickness.
pub fn disc_cloud_json(sim: &PlaneSimulation) -> Vec<u8> {
    let d = &sim.discs;
    let n = d.len();
    let damage: Vec<f64> = match &sim.bonds {
        Some(b) => {
            let (deg, intact) = (b.degree(n), b.intact_on(n));
            (0..n)
                .map(|i| match deg[i] {
                    0 => 0.0,
                    k => 1.0 - intact[i] as f64 / k as f64,
                })
                .collect()
        }
        None => vec![0.0; n],
    };
    let mut data = Vec::with_capacity(n * 4 * PLANE_FIELDS.len());
    let thickness = d.thickness_m;
    for (i, &damage) in damage.iter().enumerate() {
        let (x, v) = (d.pos[i], d.vel[i]);
        for f in [
            x.x,
            0.0,
            x.y,
            d.radius[i],
            v.norm(),
            damage,
            v.x,
            0.0,
            v.y,
            0.0,
            d.omega[i],
            0.0,
            0.0,
            i as f64,
            thickness,
        ] {
            data.extend_from_slice(&(f as f32).to_le_bytes());
        }
    }
    point_cloud_message(sim.time_s, &PLANE_FIELDS, &data)
}

fn meta(scenario: &Scenario, built: &PlaneScene) -> RunMeta {
    let s = &built.sim.settings;
    let settings = serde_json::json!({
        "dimension": 2,
        "thickness_m": built.sim.discs.thickness_m,
        "dt_s": s.dt,
        "gravity_m_s2": [s.gravity.x, 0.0, s.gravity.y],
        "local_damping": s.local_damping,
        "skin_m": s.skin,
        "energy_interval_steps": s.energy_interval,
        "energy_error_limit": s.energy_error_limit,
        "max_speed_m_s": s.max_speed,
        "plan": built.plan,
    });
    RunMeta {
        scenario_json: serde_json::to_string(scenario).unwrap_or_default(),
        scene_info_json: serde_json::to_string(&built.info).unwrap_or_default(),
        settings_json: settings.to_string(),
        tool_meshes: Vec::new(),
        fem_tets: None,
    }
}

struct PlaneRecorder<'a> {
    files: &'a RunFiles,
    cfg: &'a ExecConfig,
    hooks: &'a mut (dyn Hooks + Send),
    csv: BufWriter<File>,
    mcap: McapSink,
    pending: Vec<ForceSample>,
    forces_count: u64,
    forces_bytes: u64,
    snapshots: u64,
    t0: Instant,
    /// Wall time of the attempts before this one, s.
    wall_base: f64,
    last_ckpt: Instant,
    intervals_since_ckpt: u64,
    progress: JobProgress,
    err: Option<Error>,
    cancelled: bool,
    over_wall_time: Option<f64>,
    shutdown: bool,
}

impl PlaneRecorder<'_> {
    fn try_io(&mut self, r: Result<(), Error>) {
        if let (Err(e), None) = (r, &self.err) {
            self.err = Some(e);
        }
    }

    fn flush_pending(&mut self, step: u64) {
        if self.pending.is_empty() {
            return;
        }
        let pending = std::mem::take(&mut self.pending);
        let r = at(&self.files.mcap_partial(), self.mcap.forces(step, &pending));
        self.try_io(r);
    }

    fn wall(&self) -> f64 {
        self.wall_base + self.t0.elapsed().as_secs_f64()
    }

    /// `forces.csv` and the MCAP synced, then `checkpoint.bin` replaced.
    fn checkpoint(&mut self, sim: &PlaneSimulation) -> Result<(), Error> {
        let csv = self.files.forces_csv();
        at(&csv, self.csv.flush())?;
        at(&csv, self.csv.get_ref().sync_data())?;
        at(&self.files.mcap_partial(), self.mcap.sync())?;
        let cf = PlaneCheckpointFile {
            format: PLANE_CHECKPOINT_FORMAT,
            sim: sim.checkpoint(),
            forces_count: self.forces_count,
            forces_bytes: self.forces_bytes,
            snapshots: self.snapshots,
            wall_time_s: self.wall(),
            mcap_sequence: self.mcap.sequence.wrapping_add(1),
        };
        let bytes = postcard::to_allocvec(&cf)?;
        let path = self.files.checkpoint();
        at(&path, write_atomic(&path, &bytes))?;
        self.last_ckpt = Instant::now();
        self.intervals_since_ckpt = 0;
        self.progress.wall_time_s = cf.wall_time_s;
        let p = self.progress.clone();
        self.hooks.checkpointed(self.forces_count, &p);
        Ok(())
    }

    fn checkpoint_due(&self) -> bool {
        self.cfg
            .checkpoint_every_s
            .is_some_and(|s| self.last_ckpt.elapsed().as_secs_f64() >= s)
            || self
                .cfg
                .checkpoint_every_intervals
                .is_some_and(|n| self.intervals_since_ckpt >= n.max(1))
    }
}

impl Observer for PlaneRecorder<'_> {
    fn forces(&mut self, samples: &[ForceSample]) {
        let first = self.forces_count;
        let text: String = samples.iter().map(forces_csv_row).collect();
        let r = at(
            &self.files.forces_csv(),
            self.csv.write_all(text.as_bytes()),
        );
        self.try_io(r);
        self.forces_bytes += text.len() as u64;
        self.forces_count += samples.len() as u64;
        self.intervals_since_ckpt += 1;
        self.pending.extend_from_slice(samples);
        self.hooks.forces(first, samples);
    }

    fn progress(&mut self, p: &Progress) {
        let wall = self.wall();
        let rate = if p.step > 0 {
            wall / p.step as f64
        } else {
            f64::NAN
        };
        let progress = JobProgress {
            fraction: p.step as f64 / p.total_steps.max(1) as f64,
            step: p.step,
            total_steps: p.total_steps,
            simulated_time_s: p.time_s,
            wall_time_s: wall,
            eta_s: rate
                .is_finite()
                .then(|| rate * p.total_steps.saturating_sub(p.step) as f64),
            energy_error: p.energy_error,
            bonds_broken: p.bonds_broken,
            force_samples: self.forces_count,
            snapshots: self.snapshots,
        };
        self.hooks.progress(&progress);
        self.progress = progress;
    }

    fn plane_interval(&mut self, sim: &PlaneSimulation) {
        self.flush_pending(sim.step);
    }

    fn plane_snapshot(&mut self, sim: &PlaneSimulation) {
        self.flush_pending(sim.step);
        let data = disc_cloud_json(sim);
        let r = at(
            &self.files.mcap_partial(),
            self.mcap.particle_cloud(sim.time_s, sim.step, &data),
        );
        self.try_io(r);
        self.snapshots += 1;
    }

    fn plane_should_stop(&mut self, sim: &PlaneSimulation) -> bool {
        self.flush_pending(sim.step);
        self.cancelled = self.hooks.cancel_requested();
        if self.err.is_some() || self.cancelled {
            return true;
        }
        if let Some(max) = self.cfg.limits.as_ref().map(|l| l.max_wall_time_s) {
            if self.wall() > max {
                self.over_wall_time = Some(max);
                return true;
            }
        }
        self.shutdown = self.hooks.shutdown_requested();
        if self.shutdown || self.checkpoint_due() {
            let r = self.checkpoint(sim);
            self.try_io(r);
        }
        self.err.is_some() || self.shutdown
    }
}

/// Build and run a 2D scenario into `files` (see the module doc); with
/// `resume`, continue from `checkpoint.bin` when there is a readable one.
pub fn run(
    scenario: &Scenario,
    calibration: Option<&rockcut_engine::Calibration>,
    files: &RunFiles,
    cfg: &ExecConfig,
    resume: bool,
    hooks: &mut (dyn Hooks + Send),
    t0: Instant,
) -> Result<Outcome, Error> {
    hooks.phase(JobPhase::Building);
    let stop_build = || hooks.cancel_requested() || hooks.shutdown_requested();
    let mut built =
        match rockcut_engine::plane::build_calibrated(scenario, calibration, &stop_build) {
            Ok(b) => b,
            Err(rockcut_engine::EngineError::Cancelled) => {
                return Ok(if hooks.cancel_requested() {
                    Outcome::Cancelled(None)
                } else {
                    Outcome::Interrupted
                })
            }
            Err(e) => return Ok(Outcome::Failed(format!("cannot build the scene: {e}"))),
        };
    if let Some(limits) = &cfg.limits {
        if let Err(e) = limits.check_plane(&built) {
            return Ok(Outcome::Failed(e.message));
        }
    }
    let meta = meta(scenario, &built);
    let opened = open_outputs(saved(files, resume), &mut built, files, &meta)?;
    hooks.resumed_step(opened.resumed.map(|_| built.sim.step));
    hooks.started(built.plan.total_steps, opened.resumed);
    hooks.phase(JobPhase::Stepping);
    hooks.particles(built.sim.len());
    let PlaneScene { mut sim, plan, .. } = built;
    let mut rec = PlaneRecorder {
        files,
        cfg,
        hooks,
        csv: BufWriter::new(opened.csv),
        mcap: opened.mcap,
        pending: Vec::new(),
        forces_count: opened.forces_count,
        forces_bytes: opened.forces_bytes,
        snapshots: opened.snapshots,
        t0,
        wall_base: opened.wall_s,
        last_ckpt: Instant::now(),
        intervals_since_ckpt: 0,
        progress: JobProgress::default(),
        err: None,
        cancelled: false,
        over_wall_time: None,
        shutdown: false,
    };
    let end = sim.run(&plan, &mut rec);
    rec.flush_pending(sim.step);
    finish(rec, &sim, end, scenario)
}

/// What a run writes to, fresh or cut back to a checkpoint, and the counts it
/// continues from (`resumed`: the checkpoint's sample count).
struct Opened {
    csv: File,
    mcap: McapSink,
    forces_count: u64,
    forces_bytes: u64,
    snapshots: u64,
    wall_s: f64,
    resumed: Option<u64>,
}

/// The files opened: restored from `saved` into `built` (forces.csv cut to
/// its length, the MCAP rebuilt up to its step), or fresh.
fn open_outputs(
    saved: Option<PlaneCheckpointFile>,
    built: &mut PlaneScene,
    files: &RunFiles,
    meta: &RunMeta,
) -> Result<Opened, Error> {
    let (csv, partial) = (files.forces_csv(), files.mcap_partial());
    if let Some(c) = saved {
        let step = c.sim.step;
        built.sim.restore(c.sim)?;
        let mut f = at(&csv, OpenOptions::new().write(true).open(&csv))?;
        at(&csv, f.set_len(c.forces_bytes))?;
        at(&csv, f.seek(SeekFrom::End(0)))?;
        let mcap = at(
            &partial,
            McapSink::recover(&partial, meta, step, c.mcap_sequence),
        )?;
        return Ok(Opened {
            csv: f,
            mcap,
            forces_count: c.forces_count,
            forces_bytes: c.forces_bytes,
            snapshots: c.snapshots,
            wall_s: c.wall_time_s,
            resumed: Some(c.forces_count),
        });
    }
    for p in [files.checkpoint(), files.result(), files.mcap()] {
        let _ = std::fs::remove_file(p);
    }
    let mut f = at(&csv, File::create(&csv))?;
    at(&csv, f.write_all(FORCES_CSV_HEADER.as_bytes()))?;
    let mcap = at(&partial, McapSink::create(&partial, meta))?;
    Ok(Opened {
        csv: f,
        mcap,
        forces_count: 0,
        forces_bytes: FORCES_CSV_HEADER.len() as u64,
        snapshots: 0,
        wall_s: 0.0,
        resumed: None,
    })
}

/// After the last step (or a stop): interrupted with its checkpoint kept and
/// the MCAP left open for the next attempt, or the MCAP sealed, `result.json`
/// written and the checkpoint removed.
fn finish(
    mut rec: PlaneRecorder,
    sim: &PlaneSimulation,
    end: Result<RunEnd, rockcut_engine::EngineError>,
    scenario: &Scenario,
) -> Result<Outcome, Error> {
    if let Some(e) = rec.err.take() {
        return Err(e);
    }
    let (files, csv) = (rec.files, rec.files.forces_csv());
    at(&csv, rec.csv.flush())?;
    at(&csv, rec.csv.get_ref().sync_data())?;
    let wall = rec.wall();
    let end = match (end, rec.over_wall_time) {
        (Ok(RunEnd::Stopped), Some(max)) => Err(format!(
            "max_wall_time_s: the job ran for {wall:.1} s of wall time, this server's limit is {max} s (--max-wall-time-s)"
        )),
        (Ok(e), _) => Ok(e),
        (Err(e), _) => Err(e.to_string()),
    };
    let (cancelled, shutdown) = (rec.cancelled, rec.shutdown);
    if matches!(end, Ok(RunEnd::Stopped)) && shutdown && !cancelled {
        // The checkpoint and the open MCAP are the next attempt's.
        return Ok(Outcome::Interrupted);
    }
    let PlaneRecorder { mcap, .. } = rec;
    // Sealed before result.json: a resume that finds the result finds the MCAP sealed.
    at(
        &files.mcap(),
        mcap.finish(&files.mcap_partial(), &files.mcap()),
    )?;
    let end = match end {
        Err(e) => return Ok(Outcome::Failed(e)),
        Ok(end) => end,
    };
    let summary = sim.summary(scenario.scene.kind(), wall);
    at(
        &files.result(),
        write_atomic(&files.result(), &serde_json::to_vec_pretty(&summary)?),
    )?;
    let _ = std::fs::remove_file(files.checkpoint());
    Ok(if end == RunEnd::Stopped && cancelled {
        Outcome::Cancelled(Some(summary))
    } else {
        Outcome::Succeeded(summary)
    })
}

#[cfg(test)]
mod tests {
    use crate::execute::{execute, ExecConfig, Hooks, Outcome};
    use crate::snapshots::{read_snapshot, RunFiles};
    use rockcut_proto::{ForceSample, Scenario};

    fn scenario() -> Scenario {
        let mut s: Scenario =
            serde_json::from_str(include_str!("../../scenarios/linear-cutting-2d.json")).unwrap();
        if let rockcut_proto::Scene::LinearCutting(c) = &mut s.scene {
            c.cutting_length_m = 0.01;
        }
        s.run.snapshot_interval_s = 0.0;
        s
    }

    #[derive(Default)]
    struct Heard(u64);
    impl Hooks for Heard {
        fn forces(&mut self, _first: u64, samples: &[ForceSample]) {
            self.0 += samples.len() as u64;
        }
    }

    /// Asks for a shutdown once `at` checkpoints are on disk.
    struct ShutdownAfter {
        checkpoints: u32,
        at: u32,
    }
    impl Hooks for ShutdownAfter {
        fn checkpointed(&mut self, _n: u64, _p: &rockcut_proto::JobProgress) {
            self.checkpoints += 1;
        }
        fn shutdown_requested(&self) -> bool {
            self.checkpoints >= self.at
        }
    }

    fn config(threads: usize, every: Option<u64>) -> ExecConfig {
        ExecConfig {
            threads,
            checkpoint_every_s: None,
            checkpoint_every_intervals: every,
            limits: None,
            calibrations: None,
        }
    }

    /// A 2D run stopped for shutdown after its 3rd checkpoint and resumed (on
    /// another thread count) ends with the uninterrupted run's forces.csv
    /// bytes and result (all but the wall time), no checkpoint left.
    #[test]
    fn an_interrupted_2d_run_resumes_bit_identically() {
        let root = std::env::temp_dir().join(format!("rockcut-plane-ckpt-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let plain = RunFiles::new(root.join("plain"));
        let Outcome::Succeeded(want) = execute(
            &scenario(),
            &plain,
            &config(1, None),
            false,
            &mut Heard::default(),
        ) else {
            panic!("the uninterrupted run succeeds")
        };
        let files = RunFiles::new(root.join("resumed"));
        let mut stop = ShutdownAfter {
            checkpoints: 0,
            at: 3,
        };
        let first = execute(&scenario(), &files, &config(2, Some(20)), true, &mut stop);
        assert!(matches!(first, Outcome::Interrupted), "{first:?}");
        assert!(files.checkpoint().exists() && !files.result().exists());
        let mut resumed_at = None;
        struct Resumed<'a>(&'a mut Option<u64>);
        impl Hooks for Resumed<'_> {
            fn resumed_step(&mut self, step: Option<u64>) {
                *self.0 = step;
            }
        }
        let again = execute(
            &scenario(),
            &files,
            &config(1, Some(20)),
            true,
            &mut Resumed(&mut resumed_at),
        );
        let Outcome::Succeeded(got) = again else {
            panic!("the resumed run succeeds: {again:?}")
        };
        assert!(
            resumed_at.is_some_and(|s| s > 0 && s < want.steps),
            "{resumed_at:?}"
        );
        assert_eq!(
            std::fs::read(files.forces_csv()).unwrap(),
            std::fs::read(plain.forces_csv()).unwrap(),
            "forces.csv"
        );
        let same = |mut s: rockcut_proto::RunSummary| {
            s.wall_time_s = 0.0;
            s
        };
        assert_eq!(same(got), same(want));
        assert!(!files.checkpoint().exists() && files.mcap().exists());
        let last = read_snapshot(&files.mcap(), 1).unwrap().unwrap();
        let plain_last = read_snapshot(&plain.mcap(), 1).unwrap().unwrap();
        assert_eq!(last.pos, plain_last.pos, "the last snapshot");
        let _ = std::fs::remove_dir_all(&root);
    }

    /// scenarios/pick-2d.json and tbm-2d.json, shortened, through `execute`
    /// (what `rockcut-server run` calls): they cut, and result.json states the
    /// thickness the forces are per (1 m: per metre of cut width or track).
    #[test]
    fn execute_runs_the_2d_pick_and_tbm_section() {
        let mut pick: Scenario =
            serde_json::from_str(include_str!("../../scenarios/pick-2d.json")).unwrap();
        if let rockcut_proto::Scene::PickCutting(c) = &mut pick.scene {
            c.cutting_length_m = 0.004;
        }
        let mut tbm: Scenario =
            serde_json::from_str(include_str!("../../scenarios/tbm-2d.json")).unwrap();
        if let rockcut_proto::Scene::Tbm(t) = &mut tbm.scene {
            t.indentation_speed_m_s = Some(5.0);
        }
        for s in [&mut pick, &mut tbm] {
            s.run.snapshot_interval_s = 0.0;
        }
        let root =
            std::env::temp_dir().join(format!("rockcut-plane-scenes-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        for (name, s, tools) in [("pick", pick, 1), ("tbm", tbm, 10)] {
            let files = RunFiles::new(root.join(name));
            let Outcome::Succeeded(summary) =
                execute(&s, &files, &config(2, None), false, &mut Heard::default())
            else {
                panic!("the 2D {name} run did not succeed");
            };
            assert!(summary.bonds_broken > 0, "{name} cuts");
            assert_eq!(summary.tools.len(), tools);
            for t in &summary.tools {
                assert!(t.mean_force_n[2] > 0.0, "{name}: {} pushed back", t.name);
            }
            let stored: rockcut_proto::RunSummary =
                serde_json::from_slice(&std::fs::read(files.result()).unwrap()).unwrap();
            assert_eq!(stored.scene_outputs["thickness_m"], 1.0);
            let csv = std::fs::read_to_string(files.forces_csv()).unwrap();
            assert!(csv.lines().count() > 10, "{name}: forces.csv");
        }
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn the_estimate_of_a_2d_scene_is_the_disc_count_it_builds() {
        let s = scenario();
        let built = rockcut_engine::plane::build(&s, &rockcut_engine::never).unwrap();
        let (n, _) = crate::limits::estimated_particles(&s);
        assert_eq!(n as usize, built.info.particles);
    }

    #[test]
    fn execute_runs_a_2d_scenario_into_the_files_of_a_3d_run() {
        let dir = std::env::temp_dir().join(format!("rockcut-plane-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let files = RunFiles::new(&dir);
        let cfg = ExecConfig {
            threads: 2,
            checkpoint_every_s: None,
            checkpoint_every_intervals: None,
            limits: None,
            calibrations: None,
        };
        let mut heard = Heard::default();
        let Outcome::Succeeded(summary) = execute(&scenario(), &files, &cfg, false, &mut heard)
        else {
            panic!("the 2D run did not succeed");
        };
        let csv = std::fs::read_to_string(files.forces_csv()).unwrap();
        assert_eq!(
            csv.lines().count() as u64,
            heard.0 + 1,
            "header + one row per sample"
        );
        assert!(summary.tools[0].mean_force_n[2] > 0.0);
        let first = read_snapshot(&files.mcap(), 0).unwrap().unwrap();
        let last = read_snapshot(&files.mcap(), 1).unwrap().unwrap();
        assert_eq!(first.pos.len(), summary.particles);
        assert_eq!(
            first.thickness,
            vec![1.0; summary.particles],
            "disc thickness"
        );
        let vtu = crate::vtk::to_vtu(&first);
        assert!(
            vtu.contains("Name=\"thickness\""),
            "the VTU has the thickness"
        );
        assert!(
            last.pos.iter().all(|p| p[1] == 0.0),
            "points lie in the plane y = 0"
        );
        assert!(last.vel.iter().any(|v| v[0] != 0.0));
        let stored: rockcut_proto::RunSummary =
            serde_json::from_slice(&std::fs::read(files.result()).unwrap()).unwrap();
        assert_eq!(stored.bonds_broken, summary.bonds_broken);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
