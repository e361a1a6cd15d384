//! The embedded SQLite store `DIR/rockcut.sqlite`: jobs (scenario, state,
//! progress, result) and the force index (sample count and byte offset of
//! `forces.csv` at every checkpoint). WAL journal: a committed change survives a
//! crash of the process.
use rockcut_proto::{JobProgress, JobState};
use rusqlite::{params, Connection, OptionalExtension};
use std::path::Path;
use std::sync::Mutex;

pub type Result<T> = std::result::Result<T, rusqlite::Error>;

/// One row of `jobs`.
#[derive(Clone, Debug)]
pub struct JobRow {
    pub id: u64,
    pub name: String,
    pub kind: String,
    pub state: JobState,
    pub priority: i32,
    pub scenario_json: String,
    pub created_s: f64,
    pub started_s: Option<f64>,
    pub finished_s: Option<f64>,
    pub error: Option<String>,
    pub progress: JobProgress,
    pub result_json: Option<String>,
    /// Samples of the force history known safe on disk (at the last checkpoint, or all when final).
    pub forces_count: u64,
    pub resumes: u32,
}

pub struct Store {
    conn: Mutex<Connection>,
}

const SCHEMA: &str = "
PRAGMA journal_mode = WAL;
PRAGMA synchronous = NORMAL;
CREATE TABLE IF NOT EXISTS jobs (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    name TEXT NOT NULL,
    kind TEXT NOT NULL,
    state TEXT NOT NULL,
    priority INTEGER NOT NULL,
    scenario TEXT NOT NULL,
    created_s REAL NOT NULL,
    started_s REAL,
    finished_s REAL,
    error TEXT,
    progress TEXT,
    result TEXT,
    forces_count INTEGER NOT NULL DEFAULT 0,
    resumes INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX IF NOT EXISTS jobs_state ON jobs(state);
CREATE TABLE IF NOT EXISTS force_index (
    job_id INTEGER NOT NULL REFERENCES jobs(id),
    samples INTEGER NOT NULL,
    time_s REAL NOT NULL,
    csv_bytes INTEGER NOT NULL,
    PRIMARY KEY (job_id, samples)
);
";

const COLUMNS: &str = "id, name, kind, state, priority, scenario, created_s, started_s, finished_s, error, progress, result, forces_count, resumes";

fn row_of(r: &rusqlite::Row) -> Result<JobRow> {
    let state: String = r.get(3)?;
    let progress: Option<String> = r.get(10)?;
    Ok(JobRow {
        id: r.get::<_, i64>(0)? as u64,
        name: r.get(1)?,
        kind: r.get(2)?,
        state: JobState::parse(&state).unwrap_or(JobState::Failed),
        priority: r.get(4)?,
        scenario_json: r.get(5)?,
        created_s: r.get(6)?,
        started_s: r.get(7)?,
        finished_s: r.get(8)?,
        error: r.get(9)?,
        progress: progress
            .and_then(|p| serde_json::from_str(&p).ok())
            .unwrap_or_default(),
        result_json: r.get(11)?,
        forces_count: r.get::<_, i64>(12)? as u64,
        resumes: r.get::<_, i64>(13)? as u32,
    })
}

impl Store {
    pub fn open(path: &Path) -> Result<Store> {
        let conn = Connection::open(path)?;
        conn.busy_timeout(std::time::Duration::from_secs(10))?;
        conn.execute_batch(SCHEMA)?;
        Ok(Store {
            conn: Mutex::new(conn),
        })
    }

    #[cfg(test)]
    pub fn in_memory() -> Result<Store> {
        let conn = Connection::open_in_memory()?;
        conn.execute_batch(SCHEMA)?;
        Ok(Store {
            conn: Mutex::new(conn),
        })
    }

    fn with<T>(&self, f: impl FnOnce(&Connection) -> Result<T>) -> Result<T> {
        let conn = self.conn.lock().unwrap_or_else(|p| p.into_inner());
        f(&conn)
    }

    pub fn insert(
        &self,
        name: &str,
        kind: &str,
        priority: i32,
        scenario_json: &str,
        created_s: f64,
    ) -> Result<u64> {
        self.with(|c| {
            c.execute(
                "INSERT INTO jobs (name, kind, state, priority, scenario, created_s) VALUES (?1, ?2, 'queued', ?3, ?4, ?5)",
                params![name, kind, priority, scenario_json, created_s],
            )?;
            Ok(c.last_insert_rowid() as u64)
        })
    }

    pub fn get(&self, id: u64) -> Result<Option<JobRow>> {
        self.with(|c| {
            c.query_row(
                &format!("SELECT {COLUMNS} FROM jobs WHERE id = ?1"),
                [id as i64],
                row_of,
            )
            .optional()
        })
    }

    /// Jobs newest first, optionally of one state.
    pub fn list(&self, state: Option<JobState>, limit: u32) -> Result<Vec<JobRow>> {
        self.with(|c| {
            let mut stmt = c.prepare(&format!(
                "SELECT {COLUMNS} FROM jobs WHERE (?1 IS NULL OR state = ?1) ORDER BY id DESC LIMIT ?2"
            ))?;
            let rows = stmt.query_map(params![state.map(|s| s.as_str()), limit], row_of)?;
            rows.collect()
        })
    }

    /// Queued jobs in run order: priority (high first), then submission.
    pub fn queued(&self) -> Result<Vec<(u64, i32)>> {
        self.with(|c| {
            let mut stmt = c.prepare(
                "SELECT id, priority FROM jobs WHERE state = 'queued' ORDER BY priority DESC, id",
            )?;
            let rows = stmt.query_map([], |r| Ok((r.get::<_, i64>(0)? as u64, r.get(1)?)))?;
            rows.collect()
        })
    }

    /// At startup: jobs that were running when the process died go back to the
    /// queue (they resume from their checkpoint). Returns how many.
    pub fn requeue_running(&self) -> Result<usize> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET state = 'queued', resumes = resumes + 1 WHERE state = 'running'",
                [],
            )
        })
    }

    pub fn set_running(&self, id: u64, started_s: f64) -> Result<()> {
        self.with(|c| {
            c.execute("UPDATE jobs SET state = 'running', started_s = COALESCE(started_s, ?2) WHERE id = ?1", params![id as i64, started_s])?;
            Ok(())
        })
    }

    /// Back to the queue after a clean shutdown (a checkpoint is on disk).
    pub fn set_queued(&self, id: u64) -> Result<()> {
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET state = 'queued', resumes = resumes + 1 WHERE id = ?1",
                [id as i64],
            )?;
            Ok(())
        })
    }

    /// A checkpoint is on disk: record where the run and its force log stand.
    pub fn checkpointed(
        &self,
        id: u64,
        p: &JobProgress,
        forces_count: u64,
        time_s: f64,
        csv_bytes: u64,
    ) -> Result<()> {
        let progress = serde_json::to_string(p).unwrap_or_default();
        self.with(|c| {
            let tx = c.unchecked_transaction()?;
            tx.execute(
                "UPDATE jobs SET progress = ?2, forces_count = ?3 WHERE id = ?1",
                params![id as i64, progress, forces_count as i64],
            )?;
            tx.execute(
                "INSERT OR REPLACE INTO force_index (job_id, samples, time_s, csv_bytes) VALUES (?1, ?2, ?3, ?4)",
                params![id as i64, forces_count as i64, time_s, csv_bytes as i64],
            )?;
            tx.commit()
        })
    }

    /// A (re)started run begins at `forces_count` samples: forget later index entries.
    pub fn restart_at(&self, id: u64, forces_count: u64) -> Result<()> {
        self.with(|c| {
            c.execute(
                "DELETE FROM force_index WHERE job_id = ?1 AND samples > ?2",
                params![id as i64, forces_count as i64],
            )?;
            c.execute(
                "UPDATE jobs SET forces_count = ?2 WHERE id = ?1",
                params![id as i64, forces_count as i64],
            )?;
            Ok(())
        })
    }

    /// A final state, with the result summary when there is one.
    #[allow(clippy::too_many_arguments)]
    pub fn finish(
        &self,
        id: u64,
        state: JobState,
        error: Option<&str>,
        result_json: Option<&str>,
        p: &JobProgress,
        forces_count: u64,
        finished_s: f64,
    ) -> Result<()> {
        let progress = serde_json::to_string(p).unwrap_or_default();
        self.with(|c| {
            c.execute(
                "UPDATE jobs SET state = ?2, error = ?3, result = ?4, progress = ?5, forces_count = ?6, finished_s = ?7 WHERE id = ?1",
                params![id as i64, state.as_str(), error, result_json, progress, forces_count as i64, finished_s],
            )?;
            Ok(())
        })
    }

    pub fn counts_by_state(&self) -> Result<Vec<(JobState, u64)>> {
        self.with(|c| {
            let mut stmt = c.prepare("SELECT state, COUNT(*) FROM jobs GROUP BY state")?;
            let rows = stmt.query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, i64>(1)?)))?;
            let mut out: Vec<(JobState, u64)> = JobState::ALL.iter().map(|s| (*s, 0)).collect();
            for row in rows {
                let (s, n) = row?;
                if let Some(e) = out.iter_mut().find(|e| e.0.as_str() == s) {
                    e.1 = n as u64;
                }
            }
            Ok(out)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lifecycle() {
        let s = Store::in_memory().unwrap();
        let a = s.insert("a", "generic", 0, "{}", 1.0).unwrap();
        let b = s.insert("b", "generic", 5, "{}", 2.0).unwrap();
        let c = s.insert("c", "generic", 0, "{}", 3.0).unwrap();
        assert_eq!(s.queued().unwrap(), vec![(b, 5), (a, 0), (c, 0)]);
        s.set_running(a, 10.0).unwrap();
        s.checkpointed(
            a,
            &JobProgress {
                step: 7,
                ..Default::default()
            },
            4,
            0.1,
            99,
        )
        .unwrap();
        assert_eq!(s.requeue_running().unwrap(), 1);
        let row = s.get(a).unwrap().unwrap();
        assert_eq!(
            (row.state, row.resumes, row.forces_count, row.progress.step),
            (JobState::Queued, 1, 4, 7)
        );
        s.finish(
            b,
            JobState::Succeeded,
            None,
            Some("{\"steps\":1}"),
            &JobProgress::default(),
            9,
            11.0,
        )
        .unwrap();
        let counts = s.counts_by_state().unwrap();
        assert!(
            counts.contains(&(JobState::Succeeded, 1)) && counts.contains(&(JobState::Queued, 2))
        );
        assert_eq!(s.list(Some(JobState::Succeeded), 10).unwrap()[0].id, b);
        assert_eq!(s.list(None, 10).unwrap().len(), 3);
        assert!(s.get(999).unwrap().is_none());
    }
}
