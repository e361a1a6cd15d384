//! The job queue and its workers. Jobs run on plain threads outside the tokio
//! runtime, each inside its own rayon pool (see `execute`). Which queued job
//! runs next is the fair-share order of [`crate::queue`].
//!
//! Durability: a job is in SQLite before `POST` answers, and so is a cancel
//! before it is acknowledged. At startup, jobs left `running` by a crash go back
//! to `queued` and resume from `checkpoint.bin`, unless a cancel is on record
//! (then `cancelled`) or they were under way at two crashes in a row with no
//! checkpoint between (then `failed`: the poison-job guard); a clean shutdown
//! checkpoints every running job first. A worker only starts a job that is
//! `queued` (checked under the job's lock), so none runs twice.
//!
//! A cancel accepted while the job finishes wins: the job is reported
//! `cancelled` (its result, if it reached the end, is kept).
use crate::execute::{execute, ExecConfig, Hooks, Outcome};
use crate::history::History;
use crate::metrics::{self, Phase};
use crate::queue::FairQueue;
use crate::snapshots::RunFiles;
use crate::store::{CheckpointRecord, Fence, Holder, IdempotencyKey, JobRow, Publish, Store};
use rockcut_proto::{
    CalibrationProgress, ForceSample, Job, JobLinks, JobPhase, JobProgress, JobState, Scenario,
};
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;
use tokio::sync::watch;

#[path = "ensemble_job.rs"]
mod ensemble_job;
#[path = "fan_out.rs"]
mod fan_out;
#[path = "job_runner.rs"]
mod job_runner;
use job_runner::{abort_if_crash_at_checkpoint, abort_if_crash_at_finish_step};
#[path = "lease.rs"]
mod lease;
pub use lease::SharedNode;

#[derive(Clone, Debug)]
pub struct JobsConfig {
    /// Jobs run at the same time.
    pub workers: usize,
    pub exec: ExecConfig,
    /// A job under way at this many crashes in a row (no checkpoint between) is failed.
    pub max_crashes: u32,
    /// Finished jobs older than this are deleted by a periodic sweep, s.
    pub retain_s: Option<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum JobsError {
    #[error("no job {0}")]
    NotFound(u64),
    #[error("job {0} is {1} and can no longer be cancelled")]
    NotCancellable(u64, JobState),
    #[error("job {0} is {1}; cancel it first (or delete with ?cancel=true)")]
    NotDeletable(u64, JobState),
    #[error("cannot delete the files of job {0}: {1}")]
    Files(u64, String),
    #[error("max_jobs_per_user: {user} already has {active} queued or running job(s), this server's limit is {limit} (--max-jobs-per-user); wait for one to end or cancel one")]
    TooManyJobs {
        user: String,
        active: u64,
        limit: u64,
    },
    #[error("max_disk_bytes_per_user: {user}'s jobs take {used} bytes on disk and this job may write about {need} more, above this server's limit of {limit} bytes (--max-disk-bytes-per-user); delete finished jobs (rockcut delete ID)")]
    DiskQuota {
        user: String,
        used: u64,
        need: u64,
        limit: u64,
    },
    #[error("Idempotency-Key {0:?} was used for another request (it made job {1}); use a new key for a new request")]
    KeyReused(String, u64),
    #[error("store: {0}")]
    Store(#[from] crate::store::Error),
}

/// What a user may still queue: jobs and disk.
#[derive(Clone, Debug)]
pub struct Admission {
    /// Most queued + running jobs of the user.
    pub max_active: u64,
    /// Most bytes of all the user's job files, the new job's estimate included.
    pub max_disk_bytes: u64,
    /// The new job's estimated output, bytes.
    pub job_bytes: u64,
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
    /// What a running job is doing (None when not running).
    pub phase: Option<JobPhase>,
    /// The calibration's progress while `phase` is calibrating.
    pub calibration: Option<CalibrationProgress>,
    /// Steps per second over the last progress interval (0 when not running).
    pub steps_per_s: f64,
    last_rate_point: Option<(u64, Instant)>,
}

/// A job in memory: its status, its force history (on disk, with a bounded
/// tail in memory: see `history`), and a change signal for streams.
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
    /// Another worker holds the job's lease now (a shared store): stop, touch nothing.
    lease_lost: AtomicBool,
    /// Run by another node: status and force history follow the store and the files.
    remote: AtomicBool,
    /// This node's claim of the job while it runs it (a shared store): its
    /// finish and final files are written only while the claim holds.
    fence: Mutex<Option<Fence>>,
    /// This node's own clock of that claim's lease.
    clock: lease::LeaseClock,
    pub forces: Arc<History>,
    /// Bumped at every new sample batch and state change.
    pub changed: watch::Sender<u64>,
    /// An ensemble's replicates done / running and target interval (see `ensemble_job`).
    pub ensemble: Mutex<Option<rockcut_proto::EnsembleStatus>>,
    /// An ensemble's replicate force histories, opened on first use.
    replicate_forces: Mutex<HashMap<usize, Arc<History>>>,
}

impl LiveJob {
    /// This node's claim of the job, while it runs it on a shared store.
    fn fence(&self) -> Option<Fence> {
        self.fence.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Whether this node may still write the job's final files: on a shared
    /// store, only while the store says its claim holds (asked, not
    /// assumed: the heartbeat may not have heard of a takeover yet).
    fn still_holds_lease(&self, store: &Store) -> bool {
        let Some(fence) = self.fence() else {
            return true;
        };
        let held = store.holds(&fence).unwrap_or_else(|e| {
            tracing::error!("job {}: asking for its lease: {e}", self.id);
            false
        });
        if !held {
            self.lease_lost.store(true, Ordering::SeqCst);
        }
        held
    }

    /// Run `publish` (a file put in place) while this node's claim holds
    /// the job, checked in the same store transaction (the fenced write
    /// path); with no claim (an embedded store), just run it. Whether it ran.
    fn publish_held(
        &self,
        store: &Store,
        checkpoint: Option<&CheckpointRecord<'_>>,
        publish: &mut Publish<'_>,
    ) -> bool {
        let Some(fence) = self.fence() else {
            publish();
            return true;
        };
        let held = store
            .publish_held(&Holder::Job(fence), checkpoint, publish)
            .unwrap_or_else(|e| {
                tracing::error!("job {}: asking for its lease: {e}", self.id);
                false
            });
        if !held {
            self.lease_lost.store(true, Ordering::SeqCst);
        }
        held
    }

    /// Run by another node of a shared store (its files may lag the store).
    pub fn is_remote(&self) -> bool {
        self.remote.load(Ordering::SeqCst)
    }

    pub fn status(&self) -> Status {
        self.status
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Status> {
        self.status.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The force history (reads may go to the file: call off the async threads).
    pub fn forces(&self) -> &History {
        &self.forces
    }

    /// The job's own force history, shared (a stream or download holds it).
    pub fn forces_shared(&self) -> Arc<History> {
        self.forces.clone()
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
            phase: s.phase,
            calibration: s.calibration,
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
            ensemble: self
                .ensemble
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .clone(),
            links: JobLinks::for_id(self.id),
        }
    }
}

/// Longest a `DELETE ?cancel=true` waits for a running job to stop, s.
pub const DELETE_WAIT_S: f64 = 10.0;

/// Bytes of every file under `dir` (0 when it does not exist).
fn dir_bytes(dir: &std::path::Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .flatten()
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => dir_bytes(&e.path()),
            _ => e.metadata().map_or(0, |m| m.len()),
        })
        .sum()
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
    queue: Mutex<FairQueue>,
    wake: Condvar,
    live: Mutex<HashMap<u64, Arc<LiveJob>>>,
    shutdown: AtomicBool,
    workers: Mutex<Vec<std::thread::JoinHandle<()>>>,
    /// Held from counting a user's active jobs to inserting the new one.
    admission: Mutex<()>,
    pub steps_total: AtomicU64,
    /// This node's name and lease when the store is shared with other nodes.
    shared: Option<SharedNode>,
    /// Jobs this process runs now (a shared store's other jobs are followed).
    running_here: Mutex<std::collections::HashSet<u64>>,
    /// Replicates of fanned-out ensembles this process runs now, by (job, k).
    running_replicates: Mutex<HashMap<(u64, u32), Arc<fan_out::ReplicateClaim>>>,
}

impl Jobs {
    /// Open the queue on `root` (the data directory), requeue what a crash left
    /// running, and start the workers.
    pub fn start(
        store: Arc<Store>,
        root: PathBuf,
        cfg: JobsConfig,
    ) -> Result<Arc<Jobs>, JobsError> {
        if store.is_shared() {
            let node = SharedNode::named(&SharedNode::default_name());
            return Jobs::start_shared(store, root, cfg, node);
        }
        let (resumed, poisoned) = store.recover_after_stop(cfg.max_crashes, now_s())?;
        if resumed > 0 {
            tracing::info!("{resumed} job(s) were running at the last stop; they resume from their checkpoints");
        }
        if poisoned > 0 {
            tracing::warn!(
                "{poisoned} job(s) were running at {} stops in a row: failed, not run again",
                cfg.max_crashes
            );
        }
        let jobs = Arc::new(Jobs::new(store, root, cfg, None));
        {
            let mut q = jobs.queue.lock().unwrap();
            for (id, prio, owner) in jobs.store.queued()? {
                q.push(id, prio, &owner);
            }
        }
        for k in 0..jobs.cfg.workers.max(1) {
            jobs.spawn(format!("rockcut-worker-{k}"), |j| j.worker());
        }
        jobs.spawn_sweeper();
        Ok(jobs)
    }

    fn new(store: Arc<Store>, root: PathBuf, cfg: JobsConfig, shared: Option<SharedNode>) -> Jobs {
        Jobs {
            store,
            root,
            queue: Mutex::new(FairQueue::default()),
            wake: Condvar::new(),
            live: Mutex::new(HashMap::new()),
            shutdown: AtomicBool::new(false),
            workers: Mutex::new(Vec::new()),
            admission: Mutex::new(()),
            steps_total: AtomicU64::new(0),
            shared,
            running_here: Mutex::new(Default::default()),
            running_replicates: Mutex::new(HashMap::new()),
            cfg,
        }
    }

    /// A thread of this queue, joined at shutdown.
    fn spawn(self: &Arc<Self>, name: String, body: impl FnOnce(&Jobs) + Send + 'static) {
        let j = self.clone();
        let h = std::thread::Builder::new()
            .name(name)
            .spawn(move || body(&j))
            .expect("spawn a thread of the job queue");
        self.workers.lock().unwrap().push(h);
    }

    fn spawn_sweeper(self: &Arc<Self>) {
        if let Some(retain_s) = self.cfg.retain_s {
            self.spawn("rockcut-retention".into(), move |j| j.sweeper(retain_s));
        }
    }

    pub fn job_dir(&self, id: u64) -> RunFiles {
        RunFiles::new(self.root.join("jobs").join(id.to_string()))
    }

    /// Queue a job of `owner`, unless they already have `max_active` queued or
    /// running or their files and this job's output would pass their disk quota.
    /// Under an idempotency key, the same key and request again give the job
    /// the first one made (and `false`: nothing queued); the same key with
    /// another request is refused.
    pub fn submit_once(
        &self,
        scenario: &Scenario,
        priority: i32,
        owner: &str,
        admit: &Admission,
        key: Option<&IdempotencyKey>,
    ) -> Result<(Job, bool), JobsError> {
        let json = serde_json::to_string(scenario).expect("a scenario serialises");
        let id = {
            let _admit = self.admission.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(k) = key {
                if let Some((id, sha)) = self.store.job_of_key(owner, &k.key)? {
                    if sha != k.request_sha256 {
                        return Err(JobsError::KeyReused(k.key.clone(), id));
                    }
                    let job = self.live(id)?.ok_or(JobsError::NotFound(id))?;
                    return Ok((job.to_job(), false));
                }
            }
            let active = self.store.active_jobs_of(owner)?;
            if active >= admit.max_active {
                return Err(JobsError::TooManyJobs {
                    user: owner.to_string(),
                    active,
                    limit: admit.max_active,
                });
            }
            let used = self.disk_bytes_of(owner)?;
            if used.saturating_add(admit.job_bytes) > admit.max_disk_bytes {
                return Err(JobsError::DiskQuota {
                    user: owner.to_string(),
                    used,
                    need: admit.job_bytes,
                    limit: admit.max_disk_bytes,
                });
            }
            self.store.insert_keyed(
                &scenario.name,
                scenario.scene.kind(),
                priority,
                &json,
                now_s(),
                owner,
                key,
            )?
        };
        if self.shared.is_none() {
            self.queue.lock().unwrap().push(id, priority, owner);
            self.wake.notify_one();
        }
        Ok((
            self.live(id)?.ok_or(JobsError::NotFound(id))?.to_job(),
            true,
        ))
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
        // Only counted and indexed: the samples stay in the file.
        let forces = History::open(self.job_dir(row.id).forces_csv(), limit);
        let mut map = self.live.lock().unwrap();
        Ok(Some(
            map.entry(id)
                .or_insert_with(|| Arc::new(live_of(row, forces)))
                .clone(),
        ))
    }

    /// Jobs newest first, with ids below `before` when given (the list's
    /// cursor); only `owner`'s when given.
    pub fn list_page(
        &self,
        state: Option<JobState>,
        owner: Option<&str>,
        before: Option<u64>,
        limit: u32,
    ) -> Result<Vec<Job>, JobsError> {
        let rows = self.store.list_page(state, owner, before, limit)?;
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
        if self.shared.is_some() {
            return self.cancel_shared(&job);
        }
        {
            let mut st = job.lock();
            match st.state {
                JobState::Queued => {
                    self.store.request_cancel(id)?;
                    self.queue.lock().unwrap().remove(id);
                    st.state = JobState::Cancelled;
                    st.finished_s = Some(now_s());
                    let n = job.forces().len();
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
                JobState::Running => {
                    // On record first: a crash from here on still ends it cancelled.
                    self.store.request_cancel(id)?;
                    job.cancel.store(true, Ordering::SeqCst);
                }
                JobState::Cancelled => {}
                s => return Err(JobsError::NotCancellable(id, s)),
            }
        }
        job.bump();
        Ok(job.to_job())
    }

    /// Delete a job in a final state: its row first (it is gone from the API at
    /// once), then its files and its memory. A queued or running job is refused
    /// unless `cancel_first`: then it is cancelled and, when running, waited for
    /// (up to [`DELETE_WAIT_S`]) until it has stopped.
    pub fn delete(&self, id: u64, cancel_first: bool) -> Result<(), JobsError> {
        let job = self.live(id)?.ok_or(JobsError::NotFound(id))?;
        let state = job.status().state;
        if !state.is_terminal() {
            if !cancel_first {
                return Err(JobsError::NotDeletable(id, state));
            }
            self.cancel(id)?;
            let t0 = Instant::now();
            while !job.status().state.is_terminal() {
                if t0.elapsed().as_secs_f64() > DELETE_WAIT_S {
                    return Err(JobsError::NotDeletable(id, job.status().state));
                }
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
        }
        self.store.delete(id)?;
        self.live.lock().unwrap().remove(&id);
        let dir = self.job_dir(id).dir;
        match std::fs::remove_dir_all(&dir) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                Err(JobsError::Files(id, format!("{}: {e}", dir.display())))
            }
            _ => Ok(()),
        }
    }

    /// Bytes on disk of every file of `owner`'s jobs.
    pub fn disk_bytes_of(&self, owner: &str) -> Result<u64, JobsError> {
        let ids = self.store.job_ids_of(owner)?;
        Ok(ids.iter().map(|&id| dir_bytes(&self.job_dir(id).dir)).sum())
    }

    /// Delete the jobs that finished more than `retain_s` ago, and the folders
    /// of jobs the store no longer has (a delete cut short by a crash).
    pub fn sweep(&self, retain_s: f64) -> Result<usize, JobsError> {
        let old = self.store.finished_before(now_s() - retain_s)?;
        for &id in &old {
            self.delete(id, false)?;
        }
        let Ok(entries) = std::fs::read_dir(self.root.join("jobs")) else {
            return Ok(old.len());
        };
        for e in entries.flatten() {
            let Some(id) = e.file_name().to_str().and_then(|n| n.parse::<u64>().ok()) else {
                continue;
            };
            if self.store.get(id)?.is_none() {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
        Ok(old.len())
    }

    fn sweeper(&self, retain_s: f64) {
        let every = (retain_s / 10.0).clamp(1.0, 3600.0);
        let mut last: Option<Instant> = None;
        while !self.shutdown.load(Ordering::SeqCst) {
            if last.is_none_or(|t| t.elapsed().as_secs_f64() >= every) {
                match self.sweep(retain_s) {
                    Ok(0) => {}
                    Ok(n) => tracing::info!("retention: deleted {n} finished job(s)"),
                    Err(e) => tracing::error!("retention sweep: {e}"),
                }
                last = Some(Instant::now());
            }
            std::thread::sleep(std::time::Duration::from_millis(200));
        }
    }

    /// Queue length: jobs waiting for a worker.
    pub fn queue_len(&self) -> usize {
        if self.shared.is_some() {
            return self.store.queued().map_or(0, |q| q.len());
        }
        self.queue.lock().unwrap().len()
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

    /// (id, time steps per second) of the running jobs, of `owner` only when given.
    pub fn running_rates(&self, owner: Option<&str>) -> Vec<(u64, f64)> {
        let map = self.live.lock().unwrap();
        let mut out: Vec<(u64, f64)> = map
            .values()
            .filter(|j| owner.is_none_or(|o| j.owner.as_deref().unwrap_or("local") == o))
            .map(|j| (j.id, j.status()))
            .filter(|(_, s)| s.state == JobState::Running)
            .map(|(id, s)| (id, s.steps_per_s))
            .collect();
        out.sort_by_key(|(id, _)| *id);
        out
    }

    /// How long a claim of this node's holds after its grant, s (a shared store).
    fn lease_s(&self) -> f64 {
        self.shared.as_ref().map_or(f64::INFINITY, |n| n.lease_s)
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
}

fn live_of(row: JobRow, forces: History) -> LiveJob {
    let (changed, _) = watch::channel(0);
    let ensemble = ensemble_job::stored_status(&row);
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
            phase: None,
            calibration: None,
            steps_per_s: 0.0,
            last_rate_point: None,
        }),
        cancel: AtomicBool::new(false),
        lease_lost: AtomicBool::new(false),
        remote: AtomicBool::new(false),
        fence: Mutex::new(None),
        clock: lease::LeaseClock::default(),
        forces: Arc::new(forces),
        changed,
        ensemble: Mutex::new(ensemble),
        replicate_forces: Mutex::new(HashMap::new()),
    }
}

fn job_of_row(r: &JobRow) -> Job {
    Job {
        id: r.id,
        name: r.name.clone(),
        kind: r.kind.clone(),
        state: r.state,
        phase: None,
        calibration: None,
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
        ensemble: ensemble_job::stored_status(r),
        links: JobLinks::for_id(r.id),
    }
}

#[cfg(test)]
#[path = "jobs_tests.rs"]
mod tests;
