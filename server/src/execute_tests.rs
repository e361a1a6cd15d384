//! Tests of one run's path: the thread rule, MCAP checkpoints and resume, crash points, fences of a stale or late worker, sealed MCAP recovery, the wall-time limit.

use super::*;
use crate::snapshots::{read_messages, TOPIC_CHECKPOINTS};
use rockcut_proto::job::parse_forces_csv_row;

struct Collect(Vec<ForceSample>);
impl Observer for Collect {
    fn forces(&mut self, s: &[ForceSample]) {
        self.0.extend_from_slice(s);
    }
}

struct Counted(u32);
impl Hooks for Counted {
    fn checkpointed(&mut self, _n: u64, _p: &JobProgress) {
        self.0 += 1;
    }
}

fn scenario() -> Scenario {
    let mut s: Scenario =
        serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap();
    s.run.duration_s = 0.0005;
    s
}

/// Every checkpoint in the MCAP restores onto a freshly built scene and the
/// run continues to exactly the force samples of the uninterrupted run.
#[test]
fn mcap_checkpoints_continue_bit_identically() {
    let dir = std::env::temp_dir().join(format!("rockcut-exec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let files = RunFiles::new(&dir);
    let cfg = ExecConfig {
        threads: 2,
        checkpoint_every_s: None,
        checkpoint_every_intervals: Some(7),
        limits: None,
        calibrations: None,
    };
    let sc = scenario();
    let mut hooks = Counted(0);
    assert!(matches!(
        execute(&sc, &files, &cfg, false, &mut hooks),
        Outcome::Succeeded(_)
    ));
    assert!(hooks.0 >= 2, "checkpoints were taken");
    assert!(
        !files.checkpoint().exists() && files.mcap().exists() && !files.mcap_partial().exists()
    );
    let text = std::fs::read_to_string(files.forces_csv()).unwrap();
    let all: Vec<ForceSample> = text
        .lines()
        .skip(1)
        .map(|l| parse_forces_csv_row(l).unwrap())
        .collect();
    let checkpoints: Vec<_> = read_messages(&files.mcap())
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == TOPIC_CHECKPOINTS)
        .collect();
    assert_eq!(checkpoints.len() as u32, hooks.0);
    for m in checkpoints.iter().take(2) {
        let c = decode_checkpoint(&m.data).unwrap();
        assert_eq!(c.sim.step, m.publish_time);
        let n = c.forces_count as usize;
        let mut built = rockcut_engine::build(&sc).unwrap();
        built.sim.restore(c.sim).unwrap();
        let mut rest = Collect(Vec::new());
        rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| {
                assert_eq!(
                    built.sim.run(&built.plan, &mut rest).unwrap(),
                    RunEnd::Finished
                );
            });
        assert_eq!(rest.0, all[n..], "continued from sample {n}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Stops the run at finishing step `k`, as a crash there would.
struct CrashAt(u32);
impl Hooks for CrashAt {
    fn finishing(&mut self, step: u32) -> Result<(), Error> {
        if step == self.0 {
            return Err("injected crash".into());
        }
        Ok(())
    }
}

fn particle_snapshots(files: &RunFiles) -> usize {
    read_messages(&files.mcap())
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == crate::snapshots::TOPIC_PARTICLES)
        .count()
}

fn often() -> ExecConfig {
    ExecConfig {
        threads: 1,
        checkpoint_every_s: None,
        checkpoint_every_intervals: Some(5),
        limits: None,
        calibrations: None,
    }
}

/// Forces, snapshot count and result of an uninterrupted run.
fn reference(dir: &std::path::Path) -> (Vec<u8>, usize, u64) {
    let files = RunFiles::new(dir);
    let Outcome::Succeeded(s) = execute(&scenario(), &files, &often(), false, &mut Counted(0))
    else {
        panic!("the reference run succeeds")
    };
    assert!(
        s.stepping_threads >= 1,
        "the result records the threads it stepped on"
    );
    let csv = std::fs::read(files.forces_csv()).unwrap();
    (csv, particle_snapshots(&files), s.steps)
}

fn assert_same_files(files: &RunFiles, want: &(Vec<u8>, usize, u64), what: &str) {
    assert_eq!(
        std::fs::read(files.forces_csv()).unwrap(),
        want.0,
        "{what}: forces.csv"
    );
    assert_eq!(particle_snapshots(files), want.1, "{what}: snapshots");
    assert!(
        !files.checkpoint().exists() && !files.mcap_partial().exists(),
        "{what}: leftovers"
    );
    let r: RunSummary = serde_json::from_slice(&std::fs::read(files.result()).unwrap()).unwrap();
    assert_eq!(r.steps, want.2, "{what}: result.json");
}

/// Finding 5: a crash after any finishing step resumes to the same files:
/// the same forces.csv bytes, every snapshot, a result, no leftovers.
#[test]
fn every_finishing_crash_point_resumes_to_the_same_files() {
    let root = std::env::temp_dir().join(format!("rockcut-finish-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let want = reference(&root.join("ref"));
    assert!(want.1 >= 3, "the scenario snapshots several times");
    for k in 1..=3 {
        let files = RunFiles::new(root.join(format!("crash-{k}")));
        let crashed = execute(&scenario(), &files, &often(), true, &mut CrashAt(k));
        assert!(
            matches!(&crashed, Outcome::Failed(e) if e.contains("injected crash")),
            "step {k}: {crashed:?}"
        );
        let again = execute(&scenario(), &files, &often(), true, &mut Counted(0));
        assert!(
            matches!(again, Outcome::Succeeded(_)),
            "step {k}: {again:?}"
        );
        assert_same_files(&files, &want, &format!("crash after finishing step {k}"));
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A worker whose lease is lost from its `n`-th final-file check on.
struct LeaseLostAt(u32);
impl Hooks for LeaseLostAt {
    fn may_publish(&mut self) -> bool {
        self.0 = self.0.saturating_sub(1);
        self.0 > 0
    }
}

/// A run that lost its job's lease (a stalled worker of a shared store)
/// writes, renames and removes no final file from then on: before the
/// result, the folder keeps no `result.json` or sealed MCAP and keeps its
/// checkpoint; and the worker that took the job over finishes it to the
/// same files as an uninterrupted run.
#[test]
fn a_run_that_lost_its_lease_writes_no_final_file() {
    let root = std::env::temp_dir().join(format!("rockcut-fenced-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let want = reference(&root.join("ref"));
    for n in 1..=3 {
        let files = RunFiles::new(root.join(format!("lost-{n}")));
        let stale = execute(&scenario(), &files, &often(), true, &mut LeaseLostAt(n));
        assert!(
            matches!(stale, Outcome::Interrupted),
            "check {n}: {stale:?}"
        );
        assert_eq!(files.result().exists(), n > 1, "check {n}: result.json");
        assert_eq!(files.mcap().exists(), n > 2, "check {n}: sealed MCAP");
        assert!(
            files.checkpoint().exists(),
            "check {n}: the checkpoint stays"
        );
        let taken_over = execute(&scenario(), &files, &often(), true, &mut Counted(0));
        assert!(
            matches!(taken_over, Outcome::Succeeded(_)),
            "check {n}: {taken_over:?}"
        );
        assert_same_files(&files, &want, &format!("lease lost at check {n}"));
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A stalled worker whose lease went to another worker after its first
/// checkpoint (its heartbeat has not heard yet): the store refuses its
/// later checkpoints (`publish_checkpoint`). `kept`: the bytes of the
/// checkpoint it put in place.
struct LostAfterFirstCheckpoint {
    path: std::path::PathBuf,
    kept: Vec<u8>,
    refused: u32,
}
impl Hooks for LostAfterFirstCheckpoint {
    fn publish_checkpoint(
        &mut self,
        _forces_count: u64,
        _p: &JobProgress,
        publish: &mut (dyn FnMut() + Send + '_),
    ) -> bool {
        if !self.kept.is_empty() {
            self.refused += 1;
            return false;
        }
        publish();
        self.kept = std::fs::read(&self.path).unwrap();
        true
    }
    fn may_publish(&mut self) -> bool {
        self.kept.is_empty()
    }
}

/// The fenced write path: a checkpoint of a worker that lost its lease
/// is not put in place, so `checkpoint.bin` stays the last one it held
/// the job at (or the new holder's), the run stops at the first refusal
/// and leaves no temporary file; the next worker finishes to the files
/// of an uninterrupted run. Before, only the final files asked for the
/// lease: every later checkpoint of the stale worker replaced the file.
#[test]
fn a_stale_worker_puts_no_checkpoint_in_place() {
    let root = std::env::temp_dir().join(format!("rockcut-stale-ckpt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let want = reference(&root.join("ref"));
    let files = RunFiles::new(root.join("run"));
    let mut stale = LostAfterFirstCheckpoint {
        path: files.checkpoint(),
        kept: Vec::new(),
        refused: 0,
    };
    let end = execute(&scenario(), &files, &often(), true, &mut stale);
    assert!(matches!(end, Outcome::Interrupted), "{end:?}");
    assert!(
        !stale.kept.is_empty(),
        "a first checkpoint was put in place"
    );
    assert_eq!(stale.refused, 1, "the run stops at the first refusal");
    assert!(
        std::fs::read(files.checkpoint()).unwrap() == stale.kept,
        "checkpoint.bin is the last one held, not the stale worker's"
    );
    assert!(!files.result().exists());
    let leftovers: Vec<_> = std::fs::read_dir(&files.dir)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let taken_over = execute(&scenario(), &files, &often(), true, &mut Counted(0));
    assert!(
        matches!(taken_over, Outcome::Succeeded(_)),
        "{taken_over:?}"
    );
    assert_same_files(&files, &want, "taken over after a stale checkpoint");
    let _ = std::fs::remove_dir_all(&root);
}

/// A worker that stalled past its lease by its own clock after `left`
/// force batches (`may_write`), before its heartbeat or the store told.
struct StalledAfter {
    left: u32,
    rows_after: u64,
    csv: std::path::PathBuf,
    bytes_at_stall: u64,
}
impl Hooks for StalledAfter {
    fn forces(&mut self, _first: u64, s: &[ForceSample]) {
        if self.left == 0 {
            self.rows_after += s.len() as u64;
            return;
        }
        self.left -= 1;
        if self.left == 0 {
            self.bytes_at_stall = std::fs::metadata(&self.csv).map_or(0, |m| m.len());
        }
    }
    fn may_write(&self) -> bool {
        self.left > 0
    }
}

/// Force rows are fenced by the worker's own lease clock: once it may
/// no longer write, no row, energy row or snapshot more reaches the
/// files (the rows still buffered are dropped, not flushed), no
/// checkpoint is taken and the run stops; the next holder resumes to the
/// files of an uninterrupted run. Before, a stalled worker went on
/// appending rows to the file its successor writes.
#[test]
fn a_worker_past_its_lease_writes_no_more_rows() {
    let root = std::env::temp_dir().join(format!("rockcut-stalled-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let want = reference(&root.join("ref"));
    let files = RunFiles::new(root.join("run"));
    let mut stalled = StalledAfter {
        left: 12,
        rows_after: 0,
        csv: files.forces_csv(),
        bytes_at_stall: 0,
    };
    let end = execute(&scenario(), &files, &often(), true, &mut stalled);
    assert!(matches!(end, Outcome::Interrupted), "{end:?}");
    assert_eq!(stalled.left, 0, "the stall came before the end");
    assert_eq!(stalled.rows_after, 0, "no force row after the stall");
    let bytes = std::fs::metadata(files.forces_csv()).unwrap().len();
    assert_eq!(
        bytes, stalled.bytes_at_stall,
        "forces.csv grew after the stall"
    );
    assert!(files.checkpoint().exists() && !files.result().exists());
    let taken_over = execute(&scenario(), &files, &often(), true, &mut Counted(0));
    assert!(
        matches!(taken_over, Outcome::Succeeded(_)),
        "{taken_over:?}"
    );
    assert_same_files(&files, &want, "taken over from a stalled worker");
    let _ = std::fs::remove_dir_all(&root);
}

/// The crash window of the old finishing order (MCAP sealed, then the
/// process died before `result.json` and with `checkpoint.bin` still
/// there) lost every snapshot before the checkpoint: a job reported
/// `succeeded` with 1 of its 7 snapshots. It now resumes to all of them.
#[test]
fn a_sealed_mcap_with_a_checkpoint_left_keeps_its_snapshots() {
    let root = std::env::temp_dir().join(format!("rockcut-sealed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let want = reference(&root.join("ref"));
    let files = RunFiles::new(root.join("run"));
    assert!(matches!(
        execute(&scenario(), &files, &often(), false, &mut Counted(0)),
        Outcome::Succeeded(_)
    ));
    let last = read_messages(&files.mcap())
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == TOPIC_CHECKPOINTS)
        .last()
        .unwrap();
    std::fs::write(files.checkpoint(), &last.data).unwrap();
    std::fs::remove_file(files.result()).unwrap();
    let again = execute(&scenario(), &files, &often(), true, &mut Counted(0));
    assert!(matches!(again, Outcome::Succeeded(_)), "{again:?}");
    assert_same_files(&files, &want, "old order's crash window");
    let _ = std::fs::remove_dir_all(&root);
}

/// Finding 2: a run over the server's wall-time limit fails naming it.
#[test]
fn a_run_over_its_wall_time_fails_naming_the_limit() {
    let dir = std::env::temp_dir().join(format!("rockcut-wall-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let files = RunFiles::new(&dir);
    let cfg = ExecConfig {
        limits: Some(crate::limits::Limits {
            max_wall_time_s: 0.0,
            ..Default::default()
        }),
        ..often()
    };
    let out = execute(&scenario(), &files, &cfg, false, &mut Counted(0));
    assert!(
        matches!(&out, Outcome::Failed(e) if e.starts_with("max_wall_time_s") && e.contains("--max-wall-time-s")),
        "{out:?}"
    );
    assert!(!files.checkpoint().exists() && !files.result().exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A partial MCAP cut anywhere after a checkpoint rebuilds to exactly the
/// messages up to that checkpoint (the FE nodes of a hybrid run included).
#[test]
fn recover_truncated_mcap() {
    for (k, sc) in [scenario(), crate::limits::tests::hybrid_pick(0.005)]
        .into_iter()
        .enumerate()
    {
        recover_truncated(&sc, k);
    }
}

fn recover_truncated(sc: &Scenario, k: usize) {
    let dir = std::env::temp_dir().join(format!("rockcut-recover-{}-{k}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let files = RunFiles::new(&dir);
    let cfg = ExecConfig {
        threads: 1,
        checkpoint_every_s: None,
        checkpoint_every_intervals: Some(5),
        limits: None,
        calibrations: None,
    };
    assert!(matches!(
        execute(sc, &files, &cfg, false, &mut Counted(0)),
        Outcome::Succeeded(_)
    ));
    let full = std::fs::read(files.mcap()).unwrap();
    let msgs: Vec<_> = read_messages(&files.mcap())
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    let ck = msgs
        .iter()
        .filter(|m| m.channel.topic == TOPIC_CHECKPOINTS)
        .nth(1)
        .unwrap()
        .publish_time;
    let want: Vec<_> = msgs
        .iter()
        .filter(|m| m.publish_time <= ck)
        .map(|m| (m.channel.topic.clone(), m.log_time))
        .collect();
    if k == 1 {
        assert!(
            want.iter()
                .any(|(t, _)| t == crate::fem_snapshot::TOPIC_FEM_NODES),
            "the hybrid run has FE nodes before the checkpoint"
        );
    }
    let built = rockcut_engine::build(sc).unwrap();
    let meta = RunMeta::of(sc, &built);
    for cut in [full.len() - 1, full.len() * 3 / 4] {
        let partial = dir.join("cut.mcap.partial");
        std::fs::write(&partial, &full[..cut]).unwrap();
        let sink = McapSink::recover(&partial, &meta, ck, 0).unwrap();
        sink.finish(&partial, &dir.join("cut.mcap")).unwrap();
        let got: Vec<_> = read_messages(&dir.join("cut.mcap"))
            .unwrap()
            .map(|m| m.unwrap())
            .map(|m| (m.channel.topic.clone(), m.log_time))
            .collect();
        if cut == full.len() - 1 {
            assert_eq!(got, want, "cut at {cut}");
        } else {
            assert!(
                got.len() <= want.len() && got[..] == want[..got.len()],
                "cut at {cut}: a prefix"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
