//! `GET /v1/jobs/{id}/forces/stream`: Server-Sent Events. Each `forces` event
//! carries a batch `{first, samples}` and has `id` = index of its last sample; a
//! client reconnecting with `Last-Event-ID: n` (or `?after=n`) gets samples from
//! n + 1 on, so nothing is missed or repeated. One `end` event closes the stream
//! once the job is final. A job with rolling cutters also sends `cutters`
//! events (data `{samples: [CutterSample]}`, no `id`) with the rows of its
//! `cutters.csv`, each after the `forces` event holding the samples of its time.
//!
//! Streams are counted ([`StreamCaps`]): per user and in total, a stream over
//! the cap is refused (429) before it opens; its permit goes when the client
//! disconnects or the stream ends.
use crate::ensemble::band::{MeanAt, MeanHistory};
use crate::history::History;
use crate::jobs::LiveJob;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream};
use rockcut_proto::{CutterSample, ForceBatch, MeanForceHistory, StreamEnd};
use std::collections::HashMap;
use std::convert::Infallible;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Largest batch per event.
const BATCH: usize = 500;

/// Open streams per user, bounded per user and in total.
pub struct StreamCaps {
    total: usize,
    per_user: usize,
    open: Mutex<HashMap<String, usize>>,
}

/// One open stream of a user; dropping it closes its slot.
pub struct StreamPermit {
    caps: Arc<StreamCaps>,
    user: String,
}

impl StreamCaps {
    pub fn new(total: usize, per_user: usize) -> Arc<StreamCaps> {
        Arc::new(StreamCaps {
            total,
            per_user,
            open: Mutex::new(HashMap::new()),
        })
    }

    /// A slot for one more stream of `user`, or why not (for a 429).
    pub fn open(self: &Arc<Self>, user: &str) -> Result<StreamPermit, String> {
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        let all: usize = open.values().sum();
        let mine = open.get(user).copied().unwrap_or(0);
        if mine >= self.per_user {
            return Err(format!(
                "max_streams_per_user: {user} has {mine} force stream(s) open, this server's limit is {} (--max-streams-per-user); close one",
                self.per_user
            ));
        }
        if all >= self.total {
            return Err(format!(
                "max_streams: {all} force streams are open, this server's limit is {} (--max-streams); retry later",
                self.total
            ));
        }
        *open.entry(user.to_string()).or_default() += 1;
        Ok(StreamPermit {
            caps: self.clone(),
            user: user.to_string(),
        })
    }

    /// Streams open now, all users together.
    #[cfg(test)]
    pub fn open_count(&self) -> usize {
        self.open.lock().unwrap().values().sum()
    }
}

impl Drop for StreamPermit {
    fn drop(&mut self) {
        let mut open = self.caps.open.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(n) = open.get_mut(&self.user) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.user);
            }
        }
    }
}

struct Cursor {
    _permit: StreamPermit,
    job: Arc<LiveJob>,
    history: Arc<History>,
    rx: tokio::sync::watch::Receiver<u64>,
    next: u64,
    /// The job's `cutters.csv`, followed behind the force samples.
    cutters: Option<CutterTail>,
    ended: bool,
}

/// Where a stream stands in `cutters.csv`: its rows go out as `cutters`
/// events (no `id`, so `Last-Event-ID` stays a force sample index) once the
/// force samples of their time have gone out, and a resumed stream skips the
/// rows at or before the last sample the client had.
pub struct CutterTail {
    path: std::path::PathBuf,
    /// Byte offset of the first row not yet sent (past the header at first).
    offset: u64,
    /// Rows up to this time may go (that of the last force sample sent), s.
    sent_upto_s: f64,
    /// Rows at or before this time were sent before a reconnect, s.
    skip_upto_s: f64,
}

impl CutterTail {
    /// Following `path` for a stream whose client has the force samples up to
    /// simulated time `seen_s` (−∞ for a new stream).
    pub fn new(path: std::path::PathBuf, seen_s: f64) -> CutterTail {
        CutterTail {
            path,
            offset: 0,
            sent_upto_s: seen_s,
            skip_upto_s: seen_s,
        }
    }

    /// The rows that may go now (at most [`BATCH`]); moves past them. Reads
    /// the file: call on a blocking thread.
    fn take(&mut self) -> std::io::Result<Vec<CutterSample>> {
        use std::io::{Read, Seek};
        let mut f = match std::fs::File::open(&self.path) {
            Ok(f) => f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(e),
        };
        f.seek(std::io::SeekFrom::Start(self.offset))?;
        let mut text = String::new();
        f.take(1 << 20).read_to_string(&mut text)?;
        if self.offset == 0 {
            // The header line.
            let Some(end) = text.find('\n') else {
                return Ok(Vec::new());
            };
            self.offset = end as u64 + 1;
            text.drain(..=end);
        }
        let mut out = Vec::new();
        let mut used = 0;
        // Whole rows only (the writer may be mid-row). A row is one line:
        // rolling cutters are on the named scenes' own tools (`cutter`, `tbm`).
        for line in text.split_inclusive('\n').take_while(|l| l.ends_with('\n')) {
            let row = crate::exports::parse_cutters_csv(line)
                .map_err(std::io::Error::other)?
                .pop();
            let Some(row) = row else { break };
            if row.time_s > self.sent_upto_s || out.len() >= BATCH {
                break;
            }
            used += line.len();
            if row.time_s > self.skip_upto_s {
                out.push(row);
            }
        }
        self.offset += used as u64;
        Ok(out)
    }
}

/// The `cutters` events' data.
#[derive(serde::Serialize)]
struct CutterBatch {
    samples: Vec<CutterSample>,
}

/// The next `cutters` event of `c`, if rows are due.
async fn next_cutters_event(c: &mut Cursor) -> Option<Event> {
    let mut tail = c.cutters.take()?;
    let (tail, rows) = tokio::task::spawn_blocking(move || {
        let rows = tail.take();
        (tail, rows)
    })
    .await
    .ok()?;
    c.cutters = Some(tail);
    match rows {
        Ok(rows) if rows.is_empty() => None,
        Ok(samples) => Event::default()
            .event("cutters")
            .json_data(&CutterBatch { samples })
            .ok(),
        Err(e) => {
            tracing::error!("job {}: cutters.csv: {e}", c.job.id);
            c.cutters = None;
            None
        }
    }
}

/// The stream of `history` (the job's own or one of its replicates', which
/// ends with the job) from sample `next` on, with the rows of `cutters`
/// interleaved behind the samples of their time.
pub fn force_stream(
    job: Arc<LiveJob>,
    history: Arc<History>,
    next: u64,
    cutters: Option<CutterTail>,
    permit: StreamPermit,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let rx = job.changed.subscribe();
    let cursor = Cursor {
        _permit: permit,
        job,
        history,
        rx,
        next,
        cutters,
        ended: false,
    };
    let events = stream::unfold(cursor, |mut c| async move {
        if c.ended {
            return None;
        }
        loop {
            c.rx.mark_unchanged();
            if let Some(ev) = next_cutters_event(&mut c).await {
                return Some((Ok(ev), c));
            }
            // State first, then the samples: a final state implies all samples are in.
            let status = c.job.status();
            // Old samples come from the file: read them on a blocking thread.
            let (history, next) = (c.history.clone(), c.next);
            let read = tokio::task::spawn_blocking(move || history.read(next, BATCH)).await;
            let samples = match read {
                Ok(Ok(s)) => s,
                Ok(Err(_)) if c.job.is_remote() && !status.state.is_terminal() => {
                    // Rows another node is writing again after a resume: wait for them.
                    tokio::time::sleep(Duration::from_millis(300)).await;
                    continue;
                }
                Ok(Err(e)) => {
                    tracing::error!("job {}: force history: {e}", c.job.id);
                    c.ended = true;
                    return Some((
                        Ok(Event::default()
                            .event("error")
                            .data("force history unreadable")),
                        c,
                    ));
                }
                Err(_) => return None,
            };
            let batch = (!samples.is_empty()).then_some(ForceBatch {
                first: next,
                samples,
            });
            if let Some(b) = batch {
                let last = b.first + b.samples.len() as u64 - 1;
                c.next = last + 1;
                if let (Some(t), Some(s)) = (&mut c.cutters, b.samples.last()) {
                    t.sent_upto_s = s.time_s;
                }
                let ev = Event::default()
                    .event("forces")
                    .id(last.to_string())
                    .json_data(&b);
                return Some((
                    Ok(ev.unwrap_or_else(|_| Event::default().comment("encode error"))),
                    c,
                ));
            }
            if status.state.is_terminal() {
                // Every sample is out: so may every cutter row be, before `end`.
                if let Some(t) = &mut c.cutters {
                    t.sent_upto_s = f64::INFINITY;
                }
                if let Some(ev) = next_cutters_event(&mut c).await {
                    return Some((Ok(ev), c));
                }
                c.ended = true;
                let end = StreamEnd {
                    state: status.state,
                    samples: c.history.len(),
                    error: status.error,
                };
                let ev = Event::default()
                    .event("end")
                    .json_data(&end)
                    .unwrap_or_else(|_| Event::default().event("end"));
                return Some((Ok(ev), c));
            }
            // Wait for a change; the timeout guards against a missed wake-up.
            let _ = tokio::time::timeout(Duration::from_secs(2), c.rx.changed()).await;
        }
    });
    Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
}

/// The replicate-averaged history of an ensemble job, as it is now (see
/// `Jobs::mean_forces`); called on blocking threads.
pub type MeanSource = Arc<dyn Fn() -> MeanHistory + Send + Sync>;

/// Where the client of an ensemble's mean stream stands.
pub enum MeanStart {
    /// Nothing yet.
    Beginning,
    /// Samples `0..=n` as they are now (a numeric `Last-Event-ID` / `after`:
    /// those samples are not sent again unless a replicate reaches them later).
    After(u64),
    /// The per-replicate sample counts of a previous event's id: exact.
    Counts(Vec<u64>),
}

/// The id of a mean stream's event: `r` and the sample count of each
/// replicate the client's samples are the mean of, joined by `.` (`r40.38.0`).
pub fn counts_id(counts: &[u64]) -> String {
    let parts: Vec<String> = counts.iter().map(u64::to_string).collect();
    format!("r{}", parts.join("."))
}

/// The counts of a [`counts_id`], `None` if `id` is not one.
pub fn parse_counts_id(id: &str) -> Option<Vec<u64>> {
    let rest = id.strip_prefix('r')?;
    if rest.is_empty() {
        return Some(Vec::new());
    }
    rest.split('.').map(|p| p.parse().ok()).collect()
}

/// The samples of the mean that differ between a client that has the mean at
/// replicate lengths `sent` and the mean at `now` (a sample changes when a
/// replicate reaches it, or leaves the ensemble), within the mean's `len`;
/// sorted and merged.
fn changed_ranges(sent: &[u64], now: &[u64]) -> Vec<std::ops::Range<u64>> {
    let len = MeanHistory::len_at(now);
    let at = |v: &[u64], k: usize| v.get(k).copied().unwrap_or(0);
    let mut ranges: Vec<std::ops::Range<u64>> = (0..sent.len().max(now.len()))
        .filter_map(|k| {
            let (a, b) = (at(sent, k), at(now, k));
            let r = a.min(b)..a.max(b).min(len);
            (r.start < r.end).then_some(r)
        })
        .collect();
    ranges.sort_by_key(|r| r.start);
    let mut merged: Vec<std::ops::Range<u64>> = Vec::new();
    for r in ranges {
        match merged.last_mut() {
            Some(m) if r.start <= m.end => m.end = m.end.max(r.end),
            _ => merged.push(r),
        }
    }
    merged
}

struct MeanCursor {
    _permit: StreamPermit,
    job: Arc<LiveJob>,
    source: MeanSource,
    rx: tokio::sync::watch::Receiver<u64>,
    start: Option<MeanStart>,
    /// The replicate lengths of the mean the client has.
    sent: Vec<u64>,
    /// The mean being sent and the samples of it still to send.
    target: Option<Arc<MeanAt>>,
    pending: std::collections::VecDeque<std::ops::Range<u64>>,
    ended: bool,
}

impl MeanCursor {
    /// The next event: a batch of what changed, the end, or `None` to wait.
    async fn next_event(&mut self) -> Option<Event> {
        if let Some(target) = self.target.clone() {
            return Some(self.send_pending(target).await);
        }
        let status = self.job.status();
        let source = self.source.clone();
        let Ok(now) = tokio::task::spawn_blocking(move || MeanAt::now(source())).await else {
            self.ended = true;
            return Some(
                Event::default()
                    .event("error")
                    .data("force history unreadable"),
            );
        };
        match self.start.take() {
            Some(MeanStart::Beginning) | None => {}
            Some(MeanStart::Counts(c)) => self.sent = c,
            Some(MeanStart::After(n)) => {
                self.sent = now.lengths.iter().map(|&l| l.min(n + 1)).collect();
            }
        }
        let ranges = changed_ranges(&self.sent, &now.lengths);
        if !ranges.is_empty() {
            self.pending = ranges.into();
            let target = Arc::new(now);
            self.target = Some(target.clone());
            return Some(self.send_pending(target).await);
        }
        self.sent = now.lengths.clone();
        if !status.state.is_terminal() {
            return None;
        }
        self.ended = true;
        let end = StreamEnd {
            state: status.state,
            samples: now.len(),
            error: status.error,
        };
        Some(
            Event::default()
                .event("end")
                .json_data(&end)
                .unwrap_or_else(|_| Event::default().event("end")),
        )
    }

    /// Up to [`BATCH`] samples of the first pending range; the last batch of
    /// the target carries its id (the client then has the target's mean).
    async fn send_pending(&mut self, target: Arc<MeanAt>) -> Event {
        let r = self.pending.pop_front().unwrap_or(0..0);
        let count = ((r.end - r.start) as usize).min(BATCH);
        if r.start + (count as u64) < r.end {
            self.pending.push_front(r.start + count as u64..r.end);
        }
        let t = target.clone();
        let read =
            tokio::task::spawn_blocking(move || t.history.read_at(&t.lengths, r.start, count))
                .await;
        let samples = match read {
            Ok(Ok(s)) => s,
            _ => {
                tracing::error!("job {}: ensemble force history unreadable", self.job.id);
                self.ended = true;
                return Event::default()
                    .event("error")
                    .data("force history unreadable");
            }
        };
        let batch = MeanForceHistory {
            first: r.start,
            samples,
        };
        let mut ev = Event::default().event("forces");
        if self.pending.is_empty() {
            self.sent = target.lengths.clone();
            self.target = None;
            ev = ev.id(counts_id(&self.sent));
        }
        ev.json_data(&batch)
            .unwrap_or_else(|_| Event::default().comment("encode error"))
    }
}

/// The stream of an ensemble job's replicate-averaged history. A `forces`
/// event is a batch of mean samples (`MeanForceHistory`); a sample is sent
/// again whenever another replicate reaches it (its `n` grows), so a client
/// keeps the newest value of each index. Ids are [`counts_id`]s: a reconnect
/// with one gets exactly what changed since. The `end` event's `samples` is
/// the final mean's length (a client drops any sample past it: replicates run
/// beyond an adaptive stop leave the mean when it ends).
pub fn mean_force_stream(
    job: Arc<LiveJob>,
    source: MeanSource,
    start: MeanStart,
    permit: StreamPermit,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let rx = job.changed.subscribe();
    let cursor = MeanCursor {
        _permit: permit,
        job,
        source,
        rx,
        start: Some(start),
        sent: Vec::new(),
        target: None,
        pending: Default::default(),
        ended: false,
    };
    let events = stream::unfold(cursor, |mut c| async move {
        if c.ended {
            return None;
        }
        loop {
            c.rx.mark_unchanged();
            if let Some(ev) = c.next_event().await {
                return Some((Ok(ev), c));
            }
            // Wait for a change; the timeout guards against a missed wake-up.
            let _ = tokio::time::timeout(Duration::from_secs(2), c.rx.changed()).await;
        }
    });
    Sse::new(events).keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What a mean stream sends: where a replicate grew (its samples' `n`
    /// rose), new samples, and a replicate leaving the ensemble (its samples'
    /// `n` fell) — within the mean's length, merged.
    #[test]
    fn a_mean_stream_sends_the_samples_whose_mean_changed() {
        assert_eq!(changed_ranges(&[], &[5, 3]), vec![0..5]);
        assert_eq!(changed_ranges(&[5, 3], &[5, 3]), vec![]);
        assert_eq!(changed_ranges(&[5, 3], &[8, 4]), vec![3..4, 5..8]);
        assert_eq!(changed_ranges(&[5, 3, 0], &[5, 5, 2]), vec![0..2, 3..5]);
        // Replicate 2 (7 samples) abandoned: samples 0..6 lose it; sample 6 is gone.
        assert_eq!(changed_ranges(&[6, 6, 7], &[6, 6]), vec![0..6]);
        for counts in [vec![], vec![0], vec![40, 38, 0]] {
            assert_eq!(parse_counts_id(&counts_id(&counts)), Some(counts.clone()));
        }
        assert_eq!(parse_counts_id("12"), None);
        assert_eq!(parse_counts_id("r1.x"), None);
    }

    #[test]
    fn caps_count_per_user_and_in_total_and_free_on_drop() {
        let caps = StreamCaps::new(3, 2);
        let a1 = caps.open("ada").unwrap();
        let _a2 = caps.open("ada").unwrap();
        let e = caps.open("ada").err().unwrap();
        assert!(e.starts_with("max_streams_per_user"), "{e}");
        let _b1 = caps.open("bob").unwrap();
        let e = caps.open("cy").err().unwrap();
        assert!(e.starts_with("max_streams:"), "{e}");
        drop(a1);
        assert_eq!(caps.open_count(), 2);
        let _c1 = caps.open("cy").unwrap();
        assert_eq!(caps.open_count(), 3);
    }
}
