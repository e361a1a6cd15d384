//! The job queue and its workers. Jobs run on plain threads outside the tokio
//! runtime, each inside its own rayon pool (see `execute`). The queue is FIFO
//! within a priority; higher priorities run first.
//!
//! Durability: a job is in SQLite before `POST` answers. At startup, jobs left
//! `running` by a crash go back to `queued` and resume from `checkpoint.bin`; a
//! clean shutdown checkpoints every running job first. A worker only starts a job
//! that is `queued` (checked under the job's lock), so none runs twice.
use crate::execute::{execute, ExecConfig, Hooks, Outcome};
use crate::snapshots::RunFiles;
use crate::store::{JobRow, Store};
use rockcut_proto::job::parse_forces_csv_row;
use rockcut_proto::{ForceSample, Job, JobLinks, JobProgress, JobState, Scenario};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::io::BufRead;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, RwLock};
use std::time::Instant;
use tokio::sync::watch;

#[derive(Clone, Debug)]
pub struct JobsConfig {
    /// Jobs run at the same time.
    pub workers: usize,
    pub exec: ExecConfig,
}

#[derive(Debug, thiserror::Error)]
pub enum JobsError {
    #[error("no job {0}")]
    NotFound(u64),
    #[error("job {0} is {1} and can no longer be cancelled")]
    NotCancellable(u64, JobState),
    #[error("max_jobs_per_user: {user} already has {active} queued or running job(s), this server's limit is {limit} (--max-jobs-per-user); wait for one to end or cancel one")]
    TooManyJobs {
        user: String,
        active: u64,
        limit: u64,
    },
    #[error("store: {0}")]
    Store(#[from] rusqlite::Error),
}

/// The mutable status of one job, mirrored to SQLite at every state change and checkpoint.
#[derive(Clone, Debug)]
pub struct Status {
    pub state: JobState,
    pub progress: JobProgress,
    pub error: Option<String>,
    pub started_s: Option<f64>,
    pub finished_s: Option<f64>,
    pub resumes: u32,
    pub attempts: u32,
    pub resumed_from_step: Option<u64>,
    /// Steps per second over the last progress interval (0 when not running).
    pub steps_per_s: f64,
    last_rate_point: Option<(u64, Instant)>,
}

/// A job in memory: its status, its force history, and a change signal for streams.
pub struct LiveJob {
    pub id: u64,
    pub name: String,
    pub kind: String,
    pub priority: i32,
    pub created_s: f64,
    /// The submitting user (`None`: a job from before accounts, treated as `local`'s).
    pub owner: Option<String>,
    pub status: Mutex<Status>,
    pub cancel: AtomicBool,
    pub forces: RwLock<Vec<ForceSample>>,
    /// Bumped at every new sample batch and state change.
    pub changed: watch::Sender<u64>,
}

impl LiveJob {
    pub fn status(&self) -> Status {
        self.status
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Status> {
        self.status.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn forces(&self) -> std::sync::RwLockReadGuard<'_, Vec<ForceSample>> {
        self.forces.read().unwrap_or_else(|p| p.into_inner())
    }

    fn forces_mut(&self) -> std::sync::RwLockWriteGuard<'_, Vec<ForceSample>> {
        self.forces.write().unwrap_or_else(|p| p.into_inner())
    }

    fn bump(&self) {
        self.changed.send_modify(|v| *v = v.wrapping_add(1));
    }

    pub fn to_job(&self) -> Job {
        let s = self.status();
        Job {
            id: self.id,
            name: self.name.clone(),
            kind: self.kind.clone(),
            state: s.state,
            priority: self.priority,
            created_unix_s: self.created_s,
            started_unix_s: s.started_s,
            finished_unix_s: s.finished_s,
            progress: s.progress,
            error: s.error,
            resumes: s.resumes,
            attempts: s.attempts,
            resumed_from_step: s.resumed_from_step,
            owner: self.owner.clone(),
            links: JobLinks::for_id(self.id),
        }
    }
}

pub fn now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

pub struct Jobs {
    pub store: Arc<Store>,
    root: PathBuf,
    cfg: JobsConfig,
    queue: Mutex<BinaryHeap<(i32, Reverse<u64>)>>,
    wake: Condvar,
    live: Mutex<HashMap<u64, Arc<LiveJob>>>,
    shutdown: AtomicBool,
    workers: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// Held from counting a user's active jobs to inserting the new one.
    admission: Mutex<()>,
    pub steps_total: AtomicU64,
}

impl Jobs {
    /// Open the queue on `root` (the data directory), requeue what a crash left
    /// running, and start the workers.
    pub fn start(
        store: Arc<Store>,
        root: PathBuf,
        cfg: JobsConfig,
    ) -> Result<Arc<Jobs>, JobsError> {
        let resumed = store.requeue_running()?;
        if resumed > 0 {
            tracing::info!("{resumed} job(s) were running at the last stop; they resume from their checkpoints");
        }
        let jobs = Arc::new(Jobs {
            store,
            root,
            queue: Mutex::new(BinaryHeap::new()),
            wake: Condvar::new(),
            live: Mutex::new(HashMap::new()),
            shutdown: AtomicBool::new(false),
            workers: Mutex::new(Vec::new()),
            admission: Mutex::new(()),
            steps_total: AtomicU64::new(0),
            cfg,
        });
        {
            let mut q = jobs.queue.lock().unwrap();
            for (id, prio) in jobs.store.queued()? {
                q.push((prio, Reverse(id)));
            }
        }
        for k in 0..jobs.cfg.workers.max(1) {
            let j = jobs.clone();
            let h = std::thread::Builder::new()
                .name(format!("rockcut-worker-{k}"))
                .spawn(move || j.worker())
                .expect("spawn worker thread");
            jobs.workers.lock().unwrap().push(h);
        }
        Ok(jobs)
    }

    pub fn job_dir(&self, id: u64) -> RunFiles {
        RunFiles::new(self.root.join("jobs").join(id.to_string()))
    }

    /// Queue a job of `owner`, unless they already have `max_active` queued or running.
    pub fn submit(
        &self,
        scenario: &Scenario,
        priority: i32,
        owner: &str,
        max_active: u64,
    ) -> Result<Job, JobsError> {
        let json = serde_json::to_string(scenario).expect("a scenario serialises");
        let id = {
            let _admit = self.admission.lock().unwrap_or_else(|p| p.into_inner());
            let active = self.store.active_jobs_of(owner)?;
            if active >= max_active {
                return Err(JobsError::TooManyJobs {
                    user: owner.to_string(),
                    active,
                    limit: max_active,
                });
            }
            self.store.insert(
                &scenario.name,
                scenario.scene.kind(),
                priority,
                &json,
                now_s(),
                owner,
            )?
        };
        self.queue.lock().unwrap().push((priority, Reverse(id)));
        self.wake.notify_one();
        Ok(self.live(id)?.ok_or(JobsError::NotFound(id))?.to_job())
    }

    /// The job if it is in memory already (no store access).
    pub fn cached(&self, id: u64) -> Option<Arc<LiveJob>> {
        self.live.lock().unwrap().get(&id).cloned()
    }

    /// The job in memory, loaded from the store on first use.
    pub fn live(&self, id: u64) -> Result<Option<Arc<LiveJob>>, JobsError> {
        if let Some(j) = self.live.lock().unwrap().get(&id) {
            return Ok(Some(j.clone()));
        }
        let Some(row) = self.store.get(id)? else {
            return Ok(None);
        };
        let limit = if row.state.is_terminal() {
            u64::MAX
        } else {
            row.forces_count
        };
        let forces = self.load_forces(row.id, limit);
        let mut map = self.live.lock().unwrap();
        Ok(Some(
            map.entry(id)
                .or_insert_with(|| Arc::new(live_of(row, forces)))
                .clone(),
        ))
    }

    /// The force history on disk: all of it for a finished job, up to the last
    /// checkpoint for one that will resume.
    fn load_forces(&self, id: u64, limit: u64) -> Vec<ForceSample> {
        let Ok(f) = std::fs::File::open(self.job_dir(id).forces_csv()) else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for line in std::io::BufReader::new(f).lines().skip(1) {
            if out.len() as u64 >= limit {
                break;
            }
            match line
                .map_err(|e| e.to_string())
                .and_then(|l| parse_forces_csv_row(&l))
            {
                Ok(s) => out.push(s),
                Err(_) => break,
            }
        }
        out
    }

    /// Jobs newest first; only `owner`'s when given.
    pub fn list(
        &self,
        state: Option<JobState>,
        owner: Option<&str>,
        limit: u32,
    ) -> Result<Vec<Job>, JobsError> {
        let rows = self.store.list(state, owner, limit)?;
        let map = self.live.lock().unwrap();
        Ok(rows
            .into_iter()
            .filter_map(|r| match map.get(&r.id) {
                Some(j) => Some(j.to_job()).filter(|j| state.is_none_or(|s| s == j.state)),
                None => Some(job_of_row(&r)),
            })
            .collect())
    }

    pub fn cancel(&self, id: u64) -> Result<Job, JobsError> {
        let job = self.live(id)?.ok_or(JobsError::NotFound(id))?;
        {
            let mut st = job.lock();
            match st.state {
                JobState::Queued => {
                    st.state = JobState::Cancelled;
                    st.finished_s = Some(now_s());
                    let n = job.forces().len() as u64;
                    self.store.finish(
                        id,
                        JobState::Cancelled,
                        None,
                        None,
                        &st.progress,
                        n,
                        now_s(),
                    )?;
                }
                JobState::Running => job.cancel.store(true, Ordering::SeqCst),
                JobState::Cancelled => {}
                s => return Err(JobsError::NotCancellable(id, s)),
            }
        }
        job.bump();
        Ok(job.to_job())
    }

    /// Queue length: jobs waiting for a worker.
    pub fn queue_len(&self) -> usize {
        self.store.queued().map_or(0, |q| q.len())
    }

    /// Sum of the step rates of the running jobs.
    pub fn steps_per_s(&self) -> f64 {
        let map = self.live.lock().unwrap();
        map.values()
            .map(|j| j.status())
            .filter(|s| s.state == JobState::Running)
            .map(|s| s.steps_per_s)
            .sum()
    }

    /// Stop taking jobs, checkpoint the running ones and wait for the workers.
    pub fn shutdown(&self) {
        self.shutdown.store(true, Ordering::SeqCst);
        self.wake.notify_all();
        let handles: Vec<_> = self.workers.lock().unwrap().drain(..).collect();
        for h in handles {
            let _ = h.join();
        }
    }

    fn next(&self) -> Option<u64> {
        let mut q = self.queue.lock().unwrap();
        loop {
            if self.shutdown.load(Ordering::SeqCst) {
                return None;
            }
            if let Some((_, Reverse(id))) = q.pop() {
                return Some(id);
            }
            q = self.wake.wait(q).unwrap();
        }
    }

    fn worker(&self) {
        while let Some(id) = self.next() {
            if let Err(e) = self.run_job(id) {
                tracing::error!("job {id}: {e}");
            }
        }
    }

    fn run_job(&self, id: u64) -> Result<(), JobsError> {
        let Some(job) = self.live(id)? else {
            return Ok(());
        };
        let Some(row) = self.store.get(id)? else {
            return Ok(());
        };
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
        {
            let mut st = job.lock();
            if st.state != JobState::Queued {
                return Ok(());
            }
            st.state = JobState::Running;
            st.started_s.get_or_insert(now_s());
            st.error = None;
            st.attempts += 1;
            self.store
                .set_running(id, st.started_s.unwrap_or_default())?;
        }
        job.bump();
        tracing::info!("job {id} ({}) started", job.name);
        let files = self.job_dir(id);
        let mut hooks = JobHooks {
            jobs: self,
            job: &job,
        };
        let outcome = execute(&scenario, &files, &self.cfg.exec, true, &mut hooks);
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
            Outcome::Interrupted => {
                let mut st = job.lock();
                st.state = JobState::Queued;
                st.steps_per_s = 0.0;
                st.resumes += 1;
                self.store.set_queued(id)?;
                tracing::info!("job {id} checkpointed for shutdown");
            }
        }
        job.bump();
        Ok(())
    }

    fn finish(
        &self,
        job: &LiveJob,
        state: JobState,
        error: Option<String>,
        result: Option<String>,
    ) -> Result<(), JobsError> {
        let mut st = job.lock();
        let n = job.forces().len() as u64;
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
        st.error = error;
        st.steps_per_s = 0.0;
        st.finished_s = Some(now_s());
        self.store.finish(
            job.id,
            state,
            st.error.as_deref(),
            result.as_deref(),
            &st.progress,
            n,
            now_s(),
        )?;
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

impl Hooks for JobHooks<'_> {
    fn resumed_step(&mut self, step: Option<u64>) {
        self.job.lock().resumed_from_step = step;
        if let Err(e) = self.jobs.store.set_resumed_from(self.job.id, step) {
            tracing::error!("job {}: {e}", self.job.id);
        }
    }

    fn started(&mut self, total_steps: u64, resumed_from: Option<u64>) {
        let keep = resumed_from.unwrap_or(0);
        if (self.job.forces().len() as u64) < keep {
            // The checkpoint is newer than the store's record of it: read the log back.
            *self.job.forces_mut() = self.jobs.load_forces(self.job.id, keep);
        }
        self.job.forces_mut().truncate(keep as usize);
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
        {
            let mut f = self.job.forces_mut();
            debug_assert_eq!(f.len() as u64, first);
            f.extend_from_slice(samples);
        }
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
        let time = self
            .job
            .forces()
            .get(forces_count.saturating_sub(1) as usize)
            .map_or(0.0, |s| s.time_s);
        let bytes =
            std::fs::metadata(self.jobs.job_dir(self.job.id).forces_csv()).map_or(0, |m| m.len());
        if let Err(e) = self
            .jobs
            .store
            .checkpointed(self.job.id, p, forces_count, time, bytes)
        {
            tracing::error!("job {}: {e}", self.job.id);
        }
    }

    fn cancel_requested(&self) -> bool {
        self.job.cancel.load(Ordering::SeqCst)
    }

    fn shutdown_requested(&self) -> bool {
        self.jobs.shutdown.load(Ordering::SeqCst)
    }
}

fn live_of(row: JobRow, forces: Vec<ForceSample>) -> LiveJob {
    let (changed, _) = watch::channel(0);
    LiveJob {
        id: row.id,
        name: row.name,
        kind: row.kind,
        priority: row.priority,
        created_s: row.created_s,
        owner: row.owner,
        status: Mutex::new(Status {
            state: row.state,
            progress: row.progress,
            error: row.error,
            started_s: row.started_s,
            finished_s: row.finished_s,
            resumes: row.resumes,
            attempts: row.attempts,
            resumed_from_step: row.resumed_from_step,
            steps_per_s: 0.0,
            last_rate_point: None,
        }),
        cancel: AtomicBool::new(false),
        forces: RwLock::new(forces),
        changed,
    }
}

fn job_of_row(r: &JobRow) -> Job {
    Job {
        id: r.id,
        name: r.name.clone(),
        kind: r.kind.clone(),
        state: r.state,
        priority: r.priority,
        created_unix_s: r.created_s,
        started_unix_s: r.started_s,
        finished_unix_s: r.finished_s,
        progress: r.progress.clone(),
        error: r.error.clone(),
        resumes: r.resumes,
        attempts: r.attempts,
        resumed_from_step: r.resumed_from_step,
        owner: r.owner.clone(),
        links: JobLinks::for_id(r.id),
    }
}
