//! Running one job: the worker loop that takes the next queued job, the run
//! with its hooks (checkpoints, force rows, progress, the crash switches of
//! `scripts/chaos.sh`) and the finish that stores the outcome once.

use super::*;

impl Jobs {
    pub(super) fn next(&self) -> Option<(u64, String)> {
        let mut q = self.queue.lock().unwrap();
        loop {
            if self.shutdown.load(Ordering::SeqCst) {
                return None;
            }
            if let Some(next) = q.pop() {
                return Some(next);
            }
            q = self.wake.wait(q).unwrap();
        }
    }

    pub(super) fn worker(&self) {
        while let Some((id, owner)) = self.next() {
            if let Err(e) = self.run_job(id) {
                tracing::error!("job {id}: {e}");
            }
            self.queue.lock().unwrap().done(&owner);
        }
    }

    pub(super) fn run_job(&self, id: u64) -> Result<(), JobsError> {
        let Some(job) = self.live(id)? else {
            return Ok(());
        };
        let Some(row) = self.store.get(id)? else {
            return Ok(());
        };
        self.run_loaded(job, row)
    }

    /// Run a job taken from the queue (local) or claimed (shared: the store
    /// has it `running` under this node's lease already).
    pub(super) fn run_loaded(&self, job: Arc<LiveJob>, row: JobRow) -> Result<(), JobsError> {
        let id = row.id;
        let scenario: Scenario = match serde_json::from_str(&row.scenario_json) {
            Ok(s) => s,
            Err(e) => {
                self.finish(
                    &job,
                    JobState::Failed,
                    Some(format!("stored scenario unreadable: {e}")),
                    None,
                )?;
                return Ok(());
            }
        };
        if row.cancel_requested {
            job.cancel.store(true, Ordering::SeqCst);
        }
        {
            let mut st = job.lock();
            if st.state != JobState::Queued {
                return Ok(());
            }
            st.state = JobState::Running;
            st.phase = None;
            st.calibration = None;
            st.started_s.get_or_insert(now_s());
            st.error = None;
            st.attempts += 1;
            if self.shared.is_none() {
                self.store
                    .set_running(id, st.started_s.unwrap_or_default())?;
            }
            if st.attempts == 1 {
                metrics::phase_took(Phase::Queued, now_s() - row.created_s);
            }
        }
        metrics::enter(id, Phase::Building);
        job.bump();
        tracing::info!("job {id} ({}) started", job.name);
        if !scenario.run.replicates.is_single() {
            if self.shared.is_some() {
                return self.fan_out_ensemble(&job, &scenario);
            }
            return self.run_ensemble_job(&job, &scenario);
        }
        let files = self.job_dir(id);
        let mut hooks = JobHooks {
            jobs: self,
            job: &job,
        };
        let outcome = execute(&scenario, &files, &self.cfg.exec, true, &mut hooks);
        metrics::leave(id);
        match outcome {
            Outcome::Succeeded(s) => self.finish(
                &job,
                JobState::Succeeded,
                None,
                Some(serde_json::to_string(&s).unwrap_or_default()),
            )?,
            Outcome::Cancelled(s) => self.finish(
                &job,
                JobState::Cancelled,
                None,
                s.map(|s| serde_json::to_string(&s).unwrap_or_default()),
            )?,
            Outcome::Failed(e) => self.finish(&job, JobState::Failed, Some(e), None)?,
            // Asked, not assumed: a run that stopped by its own lease clock
            // must not requeue a job another worker took meanwhile.
            Outcome::Interrupted
                if job.lease_lost.load(Ordering::SeqCst) || !job.still_holds_lease(&self.store) =>
            {
                tracing::warn!("job {id}: its lease went to another worker; stopped here");
            }
            Outcome::Interrupted => {
                let mut st = job.lock();
                st.state = JobState::Queued;
                st.phase = None;
                st.calibration = None;
                st.steps_per_s = 0.0;
                st.resumes += 1;
                self.store.set_queued(id)?;
                tracing::info!("job {id} checkpointed for shutdown");
            }
        }
        job.bump();
        Ok(())
    }

    pub(super) fn finish(
        &self,
        job: &LiveJob,
        state: JobState,
        error: Option<String>,
        result: Option<String>,
    ) -> Result<(), JobsError> {
        let mut st = job.lock();
        // `cancel` sets the flag under this lock while the job is running, so a
        // cancel either sees the final state (409) or is seen here.
        let state = if state == JobState::Succeeded && job.cancel.load(Ordering::SeqCst) {
            JobState::Cancelled
        } else {
            state
        };
        let n = job.forces().len();
        if let Some(s) = result
            .as_deref()
            .and_then(|r| serde_json::from_str::<rockcut_proto::RunSummary>(r).ok())
        {
            st.progress.wall_time_s = s.wall_time_s;
            st.progress.step = s.steps;
            st.progress.simulated_time_s = s.simulated_time_s;
            st.progress.energy_error = s.energy_balance_error;
            st.progress.bonds_broken = s.bonds_broken;
        }
        st.progress.force_samples = n;
        st.progress.eta_s = None;
        if state == JobState::Succeeded {
            st.progress.fraction = 1.0;
        }
        st.state = state;
        st.phase = None;
        st.calibration = None;
        st.error = error;
        st.steps_per_s = 0.0;
        st.finished_s = Some(now_s());
        let fence = job.fence();
        let recorded = match &fence {
            Some(f) => self.store.finish_held(
                f,
                state,
                st.error.as_deref(),
                result.as_deref(),
                &st.progress,
                n,
                now_s(),
            )?,
            None => {
                self.store.finish(
                    job.id,
                    state,
                    st.error.as_deref(),
                    result.as_deref(),
                    &st.progress,
                    n,
                    now_s(),
                )?;
                true
            }
        };
        if !recorded {
            // The status in memory follows the store again (`lease::follow`).
            job.lease_lost.store(true, Ordering::SeqCst);
            tracing::warn!(
                "job {}: its lease went to another worker before it finished here; its {state} is not recorded",
                job.id
            );
            return Ok(());
        }
        tracing::info!(
            "job {} {state}{}",
            job.id,
            st.error
                .as_deref()
                .map(|e| format!(": {e}"))
                .unwrap_or_default()
        );
        Ok(())
    }
}

struct JobHooks<'a> {
    jobs: &'a Jobs,
    job: &'a LiveJob,
}

impl JobHooks<'_> {
    /// The force index entry of a checkpoint of `forces_count` samples:
    /// the last sample's time, s, and the bytes of `forces.csv`.
    fn checkpoint_position(&self, forces_count: u64) -> (f64, u64) {
        let time = match forces_count.checked_sub(1) {
            Some(last) => self
                .job
                .forces()
                .read(last, 1)
                .ok()
                .and_then(|s| s.first().map(|s| s.time_s))
                .unwrap_or(0.0),
            None => 0.0,
        };
        let bytes =
            std::fs::metadata(self.jobs.job_dir(self.job.id).forces_csv()).map_or(0, |m| m.len());
        (time, bytes)
    }
}

impl Hooks for JobHooks<'_> {
    fn resumed_step(&mut self, step: Option<u64>) {
        self.job.lock().resumed_from_step = step;
        if let Err(e) = self.jobs.store.set_resumed_from(self.job.id, step) {
            tracing::error!("job {}: {e}", self.job.id);
        }
    }

    fn particles(&mut self, n: usize) {
        metrics::particles(self.job.id, n);
    }

    fn started(&mut self, total_steps: u64, resumed_from: Option<u64>) {
        metrics::enter(self.job.id, Phase::Running);
        let keep = resumed_from.unwrap_or(0);
        // The file holds exactly the checkpoint's samples now (or none).
        self.job.forces().reset_to(keep);
        if let Err(e) = self.jobs.store.restart_at(self.job.id, keep) {
            tracing::error!("job {}: {e}", self.job.id);
        }
        let mut st = self.job.lock();
        st.progress.total_steps = total_steps;
        st.progress.force_samples = keep;
        if resumed_from.is_some() {
            tracing::info!(
                "job {} resumed from its checkpoint at sample {keep}",
                self.job.id
            );
        }
    }

    fn forces(&mut self, first: u64, samples: &[ForceSample]) {
        self.job.forces().append(first, samples);
        self.job.bump();
    }

    fn phase(&mut self, phase: JobPhase) {
        {
            let mut st = self.job.lock();
            st.phase = Some(phase);
            if phase != JobPhase::Calibrating {
                st.calibration = None;
            }
        }
        self.job.bump();
    }

    fn calibrating(&mut self, p: &CalibrationProgress) {
        self.job.lock().calibration = Some(p.clone());
        self.job.bump();
    }

    fn progress(&mut self, p: &JobProgress) {
        let mut st = self.job.lock();
        let now = Instant::now();
        if let Some((step, at)) = st.last_rate_point {
            let dt = now.duration_since(at).as_secs_f64();
            if dt > 0.0 && p.step > step {
                st.steps_per_s = (p.step - step) as f64 / dt;
                self.jobs
                    .steps_total
                    .fetch_add(p.step - step, Ordering::Relaxed);
            }
        }
        st.last_rate_point = Some((p.step, now));
        st.progress = p.clone();
    }

    fn checkpointed(&mut self, forces_count: u64, p: &JobProgress) {
        let (time, bytes) = self.checkpoint_position(forces_count);
        if let Err(e) = self
            .jobs
            .store
            .checkpointed(self.job.id, p, forces_count, time, bytes)
        {
            tracing::error!("job {}: {e}", self.job.id);
        }
    }

    fn publish(&mut self, publish: &mut Publish<'_>) -> bool {
        self.job.publish_held(&self.jobs.store, None, publish)
    }

    fn publish_checkpoint(
        &mut self,
        forces_count: u64,
        p: &JobProgress,
        publish: &mut Publish<'_>,
    ) -> bool {
        if self.job.fence().is_none() {
            publish();
            self.checkpointed(forces_count, p);
            return true;
        }
        let (time_s, csv_bytes) = self.checkpoint_position(forces_count);
        let ck = CheckpointRecord {
            progress: p,
            forces_count,
            time_s,
            csv_bytes,
        };
        self.job.publish_held(&self.jobs.store, Some(&ck), publish)
    }

    fn cancel_requested(&self) -> bool {
        self.job.cancel.load(Ordering::SeqCst)
    }

    fn shutdown_requested(&self) -> bool {
        self.jobs.shutdown.load(Ordering::SeqCst) || self.job.lease_lost.load(Ordering::SeqCst)
    }

    /// `ROCKCUT_CRASH_AT_FINISH_STEP=K` aborts the process after finishing step
    /// K (a crash injected for the e2e tests and `scripts/chaos.sh`).
    fn checkpoint_half_written(&mut self) {
        abort_if_crash_at_checkpoint(self.job.id);
    }

    fn may_publish(&mut self) -> bool {
        self.job.still_holds_lease(&self.jobs.store)
    }

    fn may_write(&self) -> bool {
        self.job.fence().is_none() || self.job.clock.fresh(self.jobs.lease_s())
    }

    fn finishing(&mut self, step: u32) -> Result<(), crate::snapshots::Error> {
        if step == 1 {
            metrics::enter(self.job.id, Phase::Finishing);
        }
        abort_if_crash_at_finish_step(self.job.id, step);
        Ok(())
    }
}

/// The crash injected by `ROCKCUT_CRASH_AT_CHECKPOINT`, for a job's or a
/// replicate's hooks.
pub(super) fn abort_if_crash_at_checkpoint(job: u64) {
    if crash_at_checkpoint() {
        tracing::warn!("job {job}: ROCKCUT_CRASH_AT_CHECKPOINT: aborting");
        std::process::abort();
    }
}

/// The crash injected by `ROCKCUT_CRASH_AT_FINISH_STEP`, for a job's or a
/// replicate's hooks.
pub(super) fn abort_if_crash_at_finish_step(job: u64, step: u32) {
    if crash_at_finish_step() == Some(step) {
        tracing::warn!("job {job}: ROCKCUT_CRASH_AT_FINISH_STEP={step}: aborting");
        std::process::abort();
    }
}

/// `ROCKCUT_CRASH_AT_CHECKPOINT=K`: abort at the K-th checkpoint this process
/// takes, between its MCAP message and `checkpoint.bin` (for `scripts/chaos.sh`).
fn crash_at_checkpoint() -> bool {
    static AT: std::sync::OnceLock<Option<u64>> = std::sync::OnceLock::new();
    static TAKEN: AtomicU64 = AtomicU64::new(0);
    let at = *AT.get_or_init(|| {
        std::env::var("ROCKCUT_CRASH_AT_CHECKPOINT")
            .ok()
            .and_then(|v| v.parse().ok())
    });
    at.is_some_and(|k| TAKEN.fetch_add(1, Ordering::SeqCst) + 1 == k)
}

fn crash_at_finish_step() -> Option<u32> {
    static AT: std::sync::OnceLock<Option<u32>> = std::sync::OnceLock::new();
    *AT.get_or_init(|| {
        std::env::var("ROCKCUT_CRASH_AT_FINISH_STEP")
            .ok()
            .and_then(|v| v.parse().ok())
    })
}
