//! Running one scenario into a directory: `forces.csv`, `snapshots.mcap`,
//! `result.json`, and `checkpoint.bin` while it runs. The one code path of both
//! `rockcut-server run` and the server's jobs, so their outputs agree byte for byte.
//!
//! Finishing order (every crash point resumes to the same files): the force log
//! and the partial MCAP are synced; the maps and `result.json` are written (1);
//! the MCAP is sealed and renamed to `snapshots.mcap` (2); `checkpoint.bin` is
//! removed (3); the caller then records the final state. On resume,
//! `result.json` means the run reached its end: a partial MCAP still there is
//! sealed (all its messages kept) and the checkpoint removed; no `result.json`
//! means the run resumes from its checkpoint.
//!
//! Phases before the first step: a macro rock is calibrated (or its stored
//! calibration read: see `calibration`), then the scene is built; the hooks
//! hear each phase, and cancel and shutdown are asked throughout.
use crate::calibration::{obtain, obtain_plane, CalibrationStore};
use crate::snapshots::{
    decode_checkpoint, encode_checkpoint, rename_into_place, write_atomic, write_temp,
    CheckpointFile, Error, McapSink, RunFiles, RunMeta, CHECKPOINT_FORMAT,
};
use rockcut_engine::{Observer, Progress, RunEnd, Simulation};
use rockcut_proto::job::{forces_csv_row, FORCES_CSV_HEADER};
use rockcut_proto::{
    CalibrationProgress, CutterSample, ForceSample, JobPhase, JobProgress, RunSummary, Scenario,
};
use std::cell::RefCell;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::time::Instant;

/// How a run is executed.
#[derive(Clone, Debug)]
pub struct ExecConfig {
    /// The most threads this run's rayon pool uses while stepping: it steps on
    /// one instead while checks on its own steps find that faster
    /// (`thread_probe`).
    pub threads: usize,
    /// Checkpoint when this much wall time passed since the last one, s.
    pub checkpoint_every_s: Option<f64>,
    /// Checkpoint every this many force intervals.
    pub checkpoint_every_intervals: Option<u64>,
    /// A shared server's limits, checked on the built scene before its first step.
    pub limits: Option<crate::limits::Limits>,
    /// Where calibrations are stored and reused (None: calibrate every time).
    pub calibrations: Option<CalibrationStore>,
}

/// What the driver of a run hears and says. All optional.
pub trait Hooks {
    /// Samples `first ..` were appended to the force history.
    fn forces(&mut self, _first: u64, _samples: &[ForceSample]) {}
    fn progress(&mut self, _p: &JobProgress) {}
    /// The run enters `phase` (calibrating, building, stepping).
    fn phase(&mut self, _phase: JobPhase) {}
    /// A virtual lab test of the calibration ended.
    fn calibrating(&mut self, _p: &CalibrationProgress) {}
    /// The run is built; `resumed_from` is the checkpoint's sample count when resumed.
    fn started(&mut self, _total_steps: u64, _resumed_from: Option<u64>) {}
    /// The built scene has `n` particles (for the particle-steps/s metric).
    fn particles(&mut self, _n: usize) {}
    /// The step this attempt starts from: a checkpoint's, or `None` for step 0.
    fn resumed_step(&mut self, _step: Option<u64>) {}
    /// A checkpoint is on disk holding this many samples.
    fn checkpointed(&mut self, _forces_count: u64, _p: &JobProgress) {}
    fn cancel_requested(&self) -> bool {
        false
    }
    fn shutdown_requested(&self) -> bool {
        false
    }
    /// Finishing step `step` (1–3, see the module doc) is done. An error stops
    /// the run there, as a crash would (tests inject crashes through this).
    fn finishing(&mut self, _step: u32) -> Result<(), Error> {
        Ok(())
    }
    /// A checkpoint is in the MCAP but not yet in `checkpoint.bin` (a crash
    /// point the chaos script injects).
    fn checkpoint_half_written(&mut self) {}
    /// Whether the run may still write, rename or remove its final files: a
    /// worker of a shared store asks the store whether it still holds the
    /// job's lease. `false` stops the run as [`Outcome::Interrupted`],
    /// writing nothing more (the job is another worker's now).
    fn may_publish(&mut self) -> bool {
        true
    }
    /// Put a file the run wrote aside in place (`publish`: its rename, or a
    /// removal): on a shared store only while this node still holds the job,
    /// checked in the store transaction that runs `publish`, so a lease lost
    /// between the check and the rename cannot let a stale worker's file in.
    /// `false`: not held, `publish` not run; the run stops as
    /// [`Outcome::Interrupted`].
    fn publish(&mut self, publish: &mut (dyn FnMut() + Send + '_)) -> bool {
        publish();
        true
    }
    /// Whether this node's claim surely still holds by its own clock
    /// (renewed less than 3/4 of a lease ago): a worker that stalled past
    /// that (its heartbeat too) writes no more history rows and stops with no
    /// further checkpoint; the next holder resumes from the last one.
    fn may_write(&self) -> bool {
        true
    }
    /// [`Hooks::publish`] of a checkpoint of `forces_count` samples, recorded
    /// in the store in the same transaction (instead of [`Hooks::checkpointed`]).
    fn publish_checkpoint(
        &mut self,
        forces_count: u64,
        p: &JobProgress,
        publish: &mut (dyn FnMut() + Send + '_),
    ) -> bool {
        publish();
        self.checkpointed(forces_count, p);
        true
    }
}

/// Write `bytes` into `path` through [`Hooks::publish`]: whether it was
/// published (a refused one leaves no file behind).
fn publish_file(
    hooks: &mut (dyn Hooks + Send),
    path: &std::path::Path,
    bytes: &[u8],
) -> Result<bool, Error> {
    let tmp = at(path, write_temp(path, bytes))?;
    let mut renamed = Ok(());
    if !hooks.publish(&mut || renamed = rename_into_place(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Ok(false);
    }
    at(path, renamed)?;
    Ok(true)
}

#[derive(Debug)]
pub enum Outcome {
    Succeeded(RunSummary),
    /// Cancelled while running (the summary so far) or while building (None).
    Cancelled(Option<RunSummary>),
    /// Stopped for shutdown with a checkpoint on disk; run it again with `resume`.
    Interrupted,
    Failed(String),
}

/// An I/O failure with the file it happened to: "PATH: cause".
fn at<T, E: std::fmt::Display>(path: &std::path::Path, r: Result<T, E>) -> Result<T, Error> {
    r.map_err(|e| format!("{}: {e}", path.display()).into())
}

#[derive(Clone, Copy, PartialEq)]
enum Stop {
    Cancel,
    Shutdown,
    /// Over the server's `max_wall_time_s` (the job's wall time over all its attempts).
    WallTime(f64),
}

struct Recorder<'a> {
    files: &'a RunFiles,
    cfg: &'a ExecConfig,
    hooks: &'a mut (dyn Hooks + Send),
    csv: BufWriter<File>,
    /// `energy.csv`, a row per force interval.
    energy: BufWriter<File>,
    /// `cutters.csv`, a row per rolling cutter and force interval (scenes
    /// with rolling cutters only); flushed every interval, for the SSE stream.
    cutters: Option<BufWriter<File>>,
    /// This interval's cutter loads, for `/cutters` at [`Observer::interval`].
    pending_cutters: Vec<CutterSample>,
    /// Break events already on `/breaks`.
    breaks_sent: usize,
    forces_count: u64,
    forces_bytes: u64,
    pending: Vec<ForceSample>,
    mcap: McapSink,
    snapshots: u64,
    wall_base: f64,
    t0: Instant,
    step0: u64,
    last_ckpt: Instant,
    intervals_since_ckpt: u64,
    progress: JobProgress,
    err: Option<Error>,
    stop: Option<Stop>,
    /// [`Hooks::may_write`] said no once: nothing more is written.
    fenced_out: bool,
}

impl Recorder<'_> {
    /// Whether the run may no longer write (see [`Hooks::may_write`]); once
    /// not, never again.
    fn fenced_out(&mut self) -> bool {
        if !self.fenced_out && !self.hooks.may_write() {
            self.fenced_out = true;
        }
        self.fenced_out
    }

    fn wall(&self) -> f64 {
        self.wall_base + self.t0.elapsed().as_secs_f64()
    }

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
        let r = self.mcap.forces(step, &pending);
        let r = at(&self.files.mcap_partial(), r);
        self.try_io(r);
    }

    fn checkpoint(&mut self, sim: &Simulation) -> Result<(), Error> {
        let csv = self.files.forces_csv();
        at(&csv, self.csv.flush())?;
        at(&csv, self.csv.get_ref().sync_data())?;
        let energy = self.files.energy_csv();
        at(&energy, self.energy.flush())?;
        if let Some(c) = &mut self.cutters {
            at(&self.files.cutters_csv(), c.flush())?;
        }
        let cf = CheckpointFile {
            format: CHECKPOINT_FORMAT,
            sim: sim.checkpoint(),
            forces_count: self.forces_count,
            forces_bytes: self.forces_bytes,
            snapshots: self.snapshots,
            wall_time_s: self.wall(),
            mcap_sequence: self.mcap.sequence.wrapping_add(1),
        };
        let bytes = encode_checkpoint(&cf)?;
        let mcap = self.files.mcap_partial();
        at(&mcap, self.mcap.checkpoint(sim.time_s, sim.step, &bytes))?;
        at(&mcap, self.mcap.sync())?;
        self.hooks.checkpoint_half_written();
        let path = self.files.checkpoint();
        let tmp = at(&path, write_temp(&path, &bytes))?;
        self.last_ckpt = Instant::now();
        self.intervals_since_ckpt = 0;
        self.progress.wall_time_s = cf.wall_time_s;
        let p = self.progress.clone();
        let mut renamed = Ok(());
        let rename = &mut || renamed = rename_into_place(&tmp, &path);
        if !self.hooks.publish_checkpoint(self.forces_count, &p, rename) {
            // Another worker holds the job now: its checkpoint stays; stop here.
            let _ = std::fs::remove_file(&tmp);
            self.stop = Some(Stop::Shutdown);
            return Ok(());
        }
        at(&path, renamed)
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

impl Observer for Recorder<'_> {
    fn forces(&mut self, samples: &[ForceSample]) {
        if self.fenced_out() {
            return;
        }
        let first = self.forces_count;
        let mut text = String::new();
        for s in samples {
            text.push_str(&forces_csv_row(s));
        }
        let r = at(
            &self.files.forces_csv(),
            self.csv.write_all(text.as_bytes()),
        );
        self.try_io(r);
        self.forces_bytes += text.len() as u64;
        self.forces_count += samples.len() as u64;
        self.intervals_since_ckpt += 1;
        self.pending.extend_from_slice(samples);
        self.progress.force_samples = self.forces_count;
        self.hooks.forces(first, samples);
    }

    fn cutters(&mut self, samples: &[CutterSample]) {
        if self.fenced_out() {
            return;
        }
        if let Some(c) = &mut self.cutters {
            let text: String = samples
                .iter()
                .map(crate::exports::cutters_csv_row)
                .collect();
            let path = self.files.cutters_csv();
            let r = at(&path, c.write_all(text.as_bytes()).and_then(|()| c.flush()));
            self.try_io(r);
        }
        // The MCAP message goes with the interval's other histories (its step).
        self.pending_cutters = samples.to_vec();
    }

    fn progress(&mut self, p: &Progress) {
        let wall = self.wall();
        let done = p.step.saturating_sub(self.step0);
        let rate = if done > 0 {
            self.t0.elapsed().as_secs_f64() / done as f64
        } else {
            f64::NAN
        };
        self.progress = JobProgress {
            fraction: if p.total_steps > 0 {
                p.step as f64 / p.total_steps as f64
            } else {
                0.0
            },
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
        let snapshot = self.progress.clone();
        self.hooks.progress(&snapshot);
    }

    fn interval(&mut self, sim: &Simulation) {
        if self.fenced_out() {
            return;
        }
        let row = crate::exports::energy_csv_row(sim);
        let r = at(
            &self.files.energy_csv(),
            self.energy.write_all(row.as_bytes()),
        );
        self.try_io(r);
        self.flush_pending(sim.step);
        let r = at(
            &self.files.mcap_partial(),
            self.mcap.histories(sim, self.breaks_sent),
        );
        self.try_io(r);
        let cutters = std::mem::take(&mut self.pending_cutters);
        let r = at(
            &self.files.mcap_partial(),
            self.mcap.cutters(sim.step, &cutters),
        );
        self.try_io(r);
        self.breaks_sent = sim.bonds.as_ref().map_or(0, |b| b.events.len());
    }

    fn snapshot(&mut self, sim: &Simulation) {
        if self.fenced_out() {
            return;
        }
        self.flush_pending(sim.step);
        let r = at(&self.files.mcap_partial(), self.mcap.snapshot(sim));
        self.try_io(r);
        self.snapshots += 1;
        self.progress.snapshots = self.snapshots;
    }

    fn should_stop(&mut self, sim: &Simulation) -> bool {
        if self.fenced_out() {
            self.stop = Some(Stop::Shutdown);
            return true;
        }
        self.flush_pending(sim.step);
        if self.err.is_some() {
            return true;
        }
        if self.hooks.cancel_requested() {
            self.stop = Some(Stop::Cancel);
            return true;
        }
        if let Some(max) = self.cfg.limits.as_ref().map(|l| l.max_wall_time_s) {
            if self.wall() > max {
                self.stop = Some(Stop::WallTime(max));
                return true;
            }
        }
        let shutdown = self.hooks.shutdown_requested();
        if shutdown || self.checkpoint_due() {
            let r = self.checkpoint(sim);
            self.try_io(r);
            if shutdown || self.stop == Some(Stop::Shutdown) {
                self.stop = Some(Stop::Shutdown);
                return true;
            }
        }
        self.err.is_some()
    }
}

/// Run `scenario` into `files.dir`. With `resume`, continue from `checkpoint.bin`
/// when there is one (a finished run found on disk is reported, not run again).
pub fn execute(
    scenario: &Scenario,
    files: &RunFiles,
    cfg: &ExecConfig,
    resume: bool,
    hooks: &mut (dyn Hooks + Send),
) -> Outcome {
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.threads.max(1))
        .build()
    {
        Ok(p) => p,
        Err(e) => return Outcome::Failed(format!("cannot start the worker pool: {e}")),
    };
    pool.install(|| match run_in_pool(scenario, files, cfg, resume, hooks) {
        Ok(o) => o,
        Err(e) => Outcome::Failed(format!("cannot write the run's output: {e}")),
    })
}

/// A build abandoned for a cancel (nothing to report) or a shutdown (nothing to
/// checkpoint: the next attempt starts over).
fn stopped_while_building(hooks: &dyn Hooks) -> Outcome {
    if hooks.cancel_requested() {
        Outcome::Cancelled(None)
    } else {
        Outcome::Interrupted
    }
}

/// The calibration phase: the scenario's macro rock calibrated, or its stored
/// calibration read (None: its rock has micro-parameters). Err: the outcome
/// of a calibration that failed or was stopped.
pub(crate) fn calibration_phase(
    scenario: &Scenario,
    cfg: &ExecConfig,
    hooks: &mut (dyn Hooks + Send),
) -> Result<Option<rockcut_engine::Calibration>, Box<Outcome>> {
    let Some(input) = rockcut_engine::calibration_input(scenario) else {
        return Ok(None);
    };
    hooks.phase(JobPhase::Calibrating);
    let plane = scenario.scene.dimension() == 2;
    let max = match plane {
        true => 2 * rockcut_engine::plane::calibrate::MAX_ITERATIONS as u32,
        false => rockcut_engine::calibrate::estimate_cost(&input).lab_runs as u32,
    };
    let t0 = Instant::now();
    let mut p = CalibrationProgress {
        max_lab_tests: max,
        ..Default::default()
    };
    hooks.calibrating(&p);
    // The cancel check and the progress callback take turns, never nested.
    let hooks = RefCell::new(hooks);
    let stop = || {
        let h = hooks.borrow();
        h.cancel_requested() || h.shutdown_requested()
    };
    let by = if plane { obtain_plane } else { obtain };
    let obtained = by(cfg.calibrations.as_ref(), &input, &stop, &mut |_| {
        p.lab_tests += 1;
        p.wall_time_s = t0.elapsed().as_secs_f64();
        hooks.borrow_mut().calibrating(&p);
    });
    let hooks = hooks.into_inner();
    match obtained {
        Ok(o) => Ok(Some(o.calibration)),
        Err(rockcut_engine::EngineError::Cancelled) => {
            Err(Box::new(stopped_while_building(&*hooks)))
        }
        Err(e) => Err(Box::new(Outcome::Failed(format!(
            "cannot calibrate the rock: {e}"
        )))),
    }
}

fn run_in_pool(
    scenario: &Scenario,
    files: &RunFiles,
    cfg: &ExecConfig,
    resume: bool,
    hooks: &mut (dyn Hooks + Send),
) -> Result<Outcome, Error> {
    at(&files.dir, std::fs::create_dir_all(&files.dir))?;
    if resume {
        if let Some(s) = resume_finished(scenario, files)? {
            return Ok(Outcome::Succeeded(s));
        }
    }
    let t0 = Instant::now();
    let calibration = match calibration_phase(scenario, cfg, hooks) {
        Ok(c) => c,
        Err(outcome) => return Ok(*outcome),
    };
    if scenario.scene.dimension() == 2 {
        let c = calibration.as_ref();
        return crate::plane_run::run(scenario, c, files, cfg, resume, hooks, t0);
    }
    let mut built = match build_phase(scenario, calibration.as_ref(), cfg, hooks) {
        Ok(b) => b,
        Err(outcome) => return Ok(*outcome),
    };
    let meta = RunMeta::of(scenario, &built);
    let saved = saved_checkpoint(files, resume);
    let opened = open_outputs(saved, &mut built, files, &meta)?;
    let (csv, mcap, forces_count, forces_bytes, snapshots, wall_base, resumed) = opened;
    hooks.resumed_step(resumed.map(|_| built.sim.step));
    hooks.started(built.plan.total_steps, resumed);
    hooks.phase(JobPhase::Stepping);
    hooks.particles(built.sim.particles.len());
    let kind = scenario.scene.kind();
    let mut sim = built.sim;
    let energy_csv = files.energy_csv();
    let energy = at(
        &energy_csv,
        crate::exports::open_energy_csv(&energy_csv, resumed.map(|_| sim.time_s)),
    )?;
    let cutters = match sim.tools.iter().any(|t| t.rollers.is_some()) {
        true => Some(at(
            &files.cutters_csv(),
            crate::exports::open_cutters_csv(&files.cutters_csv(), resumed.map(|_| sim.time_s)),
        )?),
        false => None,
    };
    let mut rec = Recorder {
        files,
        cfg,
        hooks,
        csv: BufWriter::new(csv),
        energy,
        cutters,
        pending_cutters: Vec::new(),
        breaks_sent: sim.bonds.as_ref().map_or(0, |b| b.events.len()),
        forces_count,
        forces_bytes,
        pending: Vec::new(),
        mcap,
        snapshots,
        wall_base,
        t0,
        step0: sim.step,
        last_ckpt: Instant::now(),
        intervals_since_ckpt: 0,
        progress: JobProgress {
            step: sim.step,
            total_steps: built.plan.total_steps,
            fraction: sim.step as f64 / built.plan.total_steps.max(1) as f64,
            simulated_time_s: sim.time_s,
            wall_time_s: wall_base,
            force_samples: forces_count,
            snapshots,
            ..Default::default()
        },
        err: None,
        stop: None,
        fenced_out: false,
    };
    let (end, used) =
        crate::thread_probe::run_adaptive(cfg.threads, &mut sim, &built.plan, &mut rec);
    tracing::info!(
        "stepped {} step(s) on 1 thread and {} on {} (checked as it ran)",
        used.steps_on_one,
        used.steps_on_requested,
        used.requested
    );
    let threads = used.mostly();
    rec.flush_pending(sim.step);
    finish_run(rec, &sim, (end, threads), scenario, kind)
}

/// The scene built and checked against this server's limits, or the outcome
/// that ends the run (cancelled, stopped, or a scene that cannot be built).
fn build_phase(
    scenario: &Scenario,
    calibration: Option<&rockcut_engine::Calibration>,
    cfg: &ExecConfig,
    hooks: &mut (dyn Hooks + Send),
) -> Result<rockcut_engine::BuiltScene, Box<Outcome>> {
    hooks.phase(JobPhase::Building);
    let stop_build = || hooks.cancel_requested() || hooks.shutdown_requested();
    let built = match rockcut_engine::build_cancellable(scenario, calibration, &stop_build) {
        Ok(b) => b,
        Err(rockcut_engine::EngineError::Cancelled) => {
            return Err(Box::new(stopped_while_building(&*hooks)))
        }
        Err(e) => {
            return Err(Box::new(Outcome::Failed(format!(
                "cannot build the scene: {e}"
            ))))
        }
    };
    if let Some(limits) = &cfg.limits {
        if let Err(e) = limits.check_built(&built) {
            return Err(Box::new(Outcome::Failed(e.message)));
        }
    }
    Ok(built)
}

/// The checkpoint to resume from, if resuming and one can be read (an
/// unreadable one is logged and the run starts over).
fn saved_checkpoint(files: &RunFiles, resume: bool) -> Option<CheckpointFile> {
    if !resume || !files.checkpoint().exists() {
        return None;
    }
    match std::fs::read(files.checkpoint())
        .map_err(Error::from)
        .and_then(|b| decode_checkpoint(&b))
    {
        Ok(c) => Some(c),
        Err(e) => {
            tracing::warn!(
                "{}: unreadable checkpoint ({e}); starting over",
                files.checkpoint().display()
            );
            None
        }
    }
}

/// `forces.csv` and the MCAP open for appending: cut back to the checkpoint
/// (restored into `built`) when resuming, fresh otherwise. Also the counts
/// the recorder continues from: forces samples and bytes, snapshots, wall
/// time so far, and the resumed sample count (None for a fresh run).
type Opened = (File, McapSink, u64, u64, u64, f64, Option<u64>);

fn open_outputs(
    saved: Option<CheckpointFile>,
    built: &mut rockcut_engine::BuiltScene,
    files: &RunFiles,
    meta: &RunMeta,
) -> Result<Opened, Error> {
    Ok(match saved {
        Some(c) => {
            let (count, bytes, snaps, wall) =
                (c.forces_count, c.forces_bytes, c.snapshots, c.wall_time_s);
            let step = c.sim.step;
            built.sim.restore(c.sim)?;
            if !files.mcap_partial().exists() && files.mcap().exists() {
                // Stopped after the MCAP was sealed and before finishing wrote
                // its result (an older build's order): it still holds everything.
                at(
                    &files.mcap(),
                    std::fs::rename(files.mcap(), files.mcap_partial()),
                )?;
            }
            let csv = files.forces_csv();
            let mut f = at(&csv, OpenOptions::new().write(true).open(&csv))?;
            at(&csv, f.set_len(bytes))?;
            at(&csv, f.seek(SeekFrom::End(0)))?;
            let mcap = at(
                &files.mcap_partial(),
                McapSink::recover(&files.mcap_partial(), meta, step, c.mcap_sequence),
            )?;
            (f, mcap, count, bytes, snaps, wall, Some(count))
        }
        None => {
            for p in [files.checkpoint(), files.result(), files.mcap()] {
                let _ = std::fs::remove_file(p);
            }
            let csv = files.forces_csv();
            let mut f = at(&csv, File::create(&csv))?;
            at(&csv, f.write_all(FORCES_CSV_HEADER.as_bytes()))?;
            let mcap = at(
                &files.mcap_partial(),
                McapSink::create(&files.mcap_partial(), meta),
            )?;
            (f, mcap, 0, FORCES_CSV_HEADER.len() as u64, 0, 0.0, None)
        }
    })
}

/// After the last step: the histories flushed and synced, then the final
/// files (maps, breaks, result, the sealed MCAP) written and the checkpoint
/// removed, each step only while this node still holds the job.
/// `run`: how the stepping ended, and on how many threads it ran.
fn finish_run(
    mut rec: Recorder,
    sim: &Simulation,
    run: (Result<RunEnd, rockcut_engine::EngineError>, usize),
    scenario: &Scenario,
    kind: &str,
) -> Result<Outcome, Error> {
    let (end, threads) = run;
    let files = rec.files;
    if let Some(e) = rec.err.take() {
        return Err(e);
    }
    if rec.fenced_out {
        // The rows buffered since the last flush go nowhere (not even at drop).
        let Recorder {
            csv,
            energy,
            cutters,
            ..
        } = rec;
        drop((csv.into_parts(), energy.into_parts()));
        drop(cutters.map(BufWriter::into_parts));
        return Ok(Outcome::Interrupted);
    }
    if end.is_ok() && rec.stop == Some(Stop::Shutdown) {
        return Ok(Outcome::Interrupted);
    }
    let csv = files.forces_csv();
    at(&csv, rec.csv.flush())?;
    at(&csv, rec.csv.get_ref().sync_data())?;
    at(&files.energy_csv(), rec.energy.flush())?;
    if let Some(c) = &mut rec.cutters {
        at(&files.cutters_csv(), c.flush())?;
    }
    let wall = rec.wall();
    let Recorder { mut mcap, .. } = rec;
    let stop = rec.stop;
    let end = match (end, stop) {
        (Ok(RunEnd::Stopped), Some(Stop::WallTime(max))) => Err(format!(
            "max_wall_time_s: the job ran for {wall:.1} s of wall time, this server's limit is {max} s (--max-wall-time-s)"
        )),
        (Ok(e), _) => Ok(e),
        (Err(e), _) => Err(e.to_string()),
    };
    // A worker that lost its job's lease meanwhile writes no final file
    // (another worker runs the job into the same folder): asked before each
    // finishing step that renames or removes one.
    if !rec.hooks.may_publish() {
        return Ok(Outcome::Interrupted);
    }
    let end = match end {
        Err(e) => {
            // A failed run has no result: its MCAP is kept for inspection.
            at(
                &files.mcap(),
                mcap.finish(&files.mcap_partial(), &files.mcap()),
            )?;
            let _ = std::fs::remove_file(files.checkpoint());
            return Ok(Outcome::Failed(e));
        }
        Ok(end) => end,
    };
    at(&files.mcap_partial(), mcap.sync())?;
    let mut summary = sim.summary(kind, wall);
    summary.stepping_threads = threads;
    at(&files.dir, crate::maps::write(sim, scenario, &files.dir))?;
    let breaks = files.breaks_csv();
    at(
        &breaks,
        write_atomic(&breaks, crate::exports::breaks_csv(sim).as_bytes()),
    )?;
    // `result.json` on disk means the run is done (a resume reports it):
    // only the holder of the job puts it there.
    let json = serde_json::to_vec_pretty(&summary)?;
    if !publish_file(rec.hooks, &files.result(), &json)? {
        return Ok(Outcome::Interrupted);
    }
    rec.hooks.finishing(1)?;
    if !rec.hooks.may_publish() {
        return Ok(Outcome::Interrupted);
    }
    at(
        &files.mcap(),
        mcap.finish(&files.mcap_partial(), &files.mcap()),
    )?;
    rec.hooks.finishing(2)?;
    if !rec.hooks.may_publish() {
        return Ok(Outcome::Interrupted);
    }
    let mut removed = Ok(());
    if !rec
        .hooks
        .publish(&mut || removed = remove_if_there(&files.checkpoint()))
    {
        return Ok(Outcome::Interrupted);
    }
    at(&files.checkpoint(), removed)?;
    rec.hooks.finishing(3)?;
    Ok(if end == RunEnd::Stopped && stop == Some(Stop::Cancel) {
        Outcome::Cancelled(Some(summary))
    } else {
        Outcome::Succeeded(summary)
    })
}

fn remove_if_there(path: &std::path::Path) -> std::io::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        r => r,
    }
}

/// A run that reached its end before the process stopped (`result.json` is
/// written first when finishing): complete what finishing left undone and
/// report it. `None`: the run has not reached its end.
fn resume_finished(scenario: &Scenario, files: &RunFiles) -> Result<Option<RunSummary>, Error> {
    let Ok(bytes) = std::fs::read(files.result()) else {
        return Ok(None);
    };
    let Ok(summary) = serde_json::from_slice::<RunSummary>(&bytes) else {
        return Ok(None);
    };
    if !files.mcap().exists() {
        if !files.mcap_partial().exists() {
            return Ok(None);
        }
        // Stopped between steps 1 and 2: seal the partial file with all it holds.
        let built = rockcut_engine::build(scenario).map_err(|e| e.to_string())?;
        let meta = RunMeta::of(scenario, &built);
        let partial = files.mcap_partial();
        let sink = at(&partial, McapSink::recover(&partial, &meta, u64::MAX, 0))?;
        at(&files.mcap(), sink.finish(&partial, &files.mcap()))?;
    }
    at(&files.checkpoint(), remove_if_there(&files.checkpoint()))?;
    Ok(Some(summary))
}

#[cfg(test)]
#[path = "execute_tests.rs"]
mod tests;
