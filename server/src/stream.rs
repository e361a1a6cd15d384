//! `GET /v1/jobs/{id}/forces/stream`: Server-Sent Events. Each `forces` event
//! carries a batch `{first, samples}` and has `id` = index of its last sample; a
//! client reconnecting with `Last-Event-ID: n` (or `?after=n`) gets samples from
//! n + 1 on, so nothing is missed or repeated. One `end` event closes the stream
//! once the job is final.
use crate::jobs::LiveJob;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures_util::stream::{self, Stream};
use rockcut_proto::{ForceBatch, StreamEnd};
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

/// Largest batch per event.
const BATCH: usize = 500;

struct Cursor {
    job: Arc<LiveJob>,
    rx: tokio::sync::watch::Receiver<u64>,
    next: u64,
    ended: bool,
}

/// The stream of a job from sample `next` on.
pub fn force_stream(
    job: Arc<LiveJob>,
    next: u64,
) -> Sse<impl Stream<Item = Result<Event, Infallible>>> {
    let rx = job.changed.subscribe();
    let cursor = Cursor {
        job,
        rx,
        next,
        ended: false,
    };
    let events = stream::unfold(cursor, |mut c| async move {
        if c.ended {
            return None;
        }
        loop {
            c.rx.mark_unchanged();
            // State first, then the samples: a final state implies all samples are in.
            let status = c.job.status();
            let batch = {
                let f = c.job.forces();
                let start = (c.next as usize).min(f.len());
                let end = (start + BATCH).min(f.len());
                (start < end).then(|| ForceBatch {
                    first: start as u64,
                    samples: f[start..end].to_vec(),
                })
            };
            if let Some(b) = batch {
                let last = b.first + b.samples.len() as u64 - 1;
                c.next = last + 1;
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
                c.ended = true;
                let end = StreamEnd {
                    state: status.state,
                    samples: c.job.forces().len() as u64,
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
