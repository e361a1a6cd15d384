//! Tests of the job queue and lifecycle on the embedded store.

use super::*;

fn jobs(name: &str) -> (Arc<Jobs>, PathBuf) {
    let root = std::env::temp_dir().join(format!("rockcut-jobs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(root.join("jobs")).unwrap();
    let cfg = JobsConfig {
        workers: 1,
        exec: ExecConfig {
            threads: 1,
            checkpoint_every_s: None,
            checkpoint_every_intervals: None,
            limits: None,
            calibrations: None,
        },
        max_crashes: 2,
        retain_s: None,
    };
    let store = Arc::new(Store::in_memory().unwrap());
    (Jobs::start(store, root.clone(), cfg).unwrap(), root)
}

/// Finding 13: a cancel accepted while the job finishes wins, and is on
/// record in the store before it is acknowledged.
#[test]
fn a_job_cancelled_as_it_finishes_is_cancelled() {
    let (jobs, root) = jobs("cancel");
    // A "running" job the worker never sees (it is not in the queue).
    let id = jobs
        .store
        .insert("a", "generic", 0, "{}", 1.0, "ada")
        .unwrap();
    jobs.store.set_running(id, 2.0).unwrap();
    let job = jobs.live(id).unwrap().unwrap();
    job.lock().state = JobState::Running;
    jobs.cancel(id).unwrap();
    assert!(jobs.store.get(id).unwrap().unwrap().cancel_requested);
    jobs.finish(&job, JobState::Succeeded, None, Some("{}".into()))
        .unwrap();
    assert_eq!(job.status().state, JobState::Cancelled);
    assert_eq!(
        jobs.store.get(id).unwrap().unwrap().state,
        JobState::Cancelled
    );
    jobs.shutdown();
    let _ = std::fs::remove_dir_all(&root);
}

/// Finding 16: delete refuses an unfinished job unless asked to cancel it
/// first, removes the row and every file, and frees the user's disk use.
#[test]
fn delete_removes_the_row_and_the_files() {
    let (jobs, root) = jobs("delete");
    let id = jobs
        .store
        .insert("a", "generic", 0, "{}", 1.0, "ada")
        .unwrap();
    let dir = jobs.job_dir(id).dir;
    std::fs::create_dir_all(dir.join("sub")).unwrap();
    std::fs::write(dir.join("forces.csv"), vec![b'x'; 1000]).unwrap();
    std::fs::write(dir.join("sub").join("f"), vec![b'x'; 24]).unwrap();
    assert_eq!(jobs.disk_bytes_of("ada").unwrap(), 1024);
    assert_eq!(jobs.disk_bytes_of("bob").unwrap(), 0);
    assert!(matches!(
        jobs.delete(id, false),
        Err(JobsError::NotDeletable(_, JobState::Queued))
    ));
    jobs.delete(id, true).unwrap();
    assert!(jobs.store.get(id).unwrap().is_none() && !dir.exists());
    assert_eq!(jobs.disk_bytes_of("ada").unwrap(), 0);
    assert!(matches!(
        jobs.delete(id, false),
        Err(JobsError::NotFound(_))
    ));
    // Retention: a finished job past the limit goes, a newer one stays;
    // an orphaned folder (a delete cut short) goes too.
    let old = jobs
        .store
        .insert("o", "generic", 0, "{}", 1.0, "ada")
        .unwrap();
    let new = jobs
        .store
        .insert("n", "generic", 0, "{}", 1.0, "ada")
        .unwrap();
    let p = JobProgress::default();
    jobs.store
        .finish(old, JobState::Succeeded, None, None, &p, 0, now_s() - 100.0)
        .unwrap();
    jobs.store
        .finish(new, JobState::Succeeded, None, None, &p, 0, now_s())
        .unwrap();
    let orphan = root.join("jobs").join("999");
    std::fs::create_dir_all(&orphan).unwrap();
    assert_eq!(jobs.sweep(50.0).unwrap(), 1);
    assert!(jobs.store.get(old).unwrap().is_none());
    assert!(jobs.store.get(new).unwrap().is_some());
    assert!(!orphan.exists());
    jobs.shutdown();
    let _ = std::fs::remove_dir_all(&root);
}
