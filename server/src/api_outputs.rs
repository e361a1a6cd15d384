//! The handlers of a job's outputs: the force history (JSON, CSV, Parquet;
//! a replicate's or the ensemble mean), its live stream, the result, the MCAP
//! and VTU downloads and the history CSVs (breaks, energy, cutters).

use super::*;
#[derive(Deserialize)]
pub(super) struct ForcesQuery {
    format: Option<String>,
    /// Only samples at or after this simulated time, s.
    from: Option<f64>,
    /// Only the last `tail` samples (after `from`).
    tail: Option<usize>,
    /// An ensemble's replicate k (0-based) instead of the replicate-averaged history.
    replicate: Option<usize>,
}

/// The force history a request names: replicate `k` of an ensemble job
/// (`?replicate=k`), else the job's own (an ensemble's: the replicate mean,
/// written when it ends).
fn history_of(st: &AppState, job: &LiveJob, replicate: Option<usize>) -> ApiResult<Arc<History>> {
    let Some(k) = replicate else {
        return Ok(job.forces_shared());
    };
    st.jobs.replicate_forces(job, k).ok_or_else(|| {
        AppError::BadRequest(
            format!("job {} has no replicate {k} (yet): replicates are numbered from 0, see the job's `ensemble`", job.id),
            Some("replicate".into()),
        )
    })
}

pub(super) async fn forces(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    Query(q): Query<ForcesQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let format = TableFormat::of(q.format.as_deref(), &["json", "csv", "parquet"])?;
    if q.from.is_some_and(|t| t.is_nan()) {
        return Err(AppError::BadRequest(
            "from must be a time in seconds".into(),
            Some("from".into()),
        ));
    }
    let (from, tail, j, st2) = (q.from, q.tail, job.clone(), st.clone());
    let (history, first, end) = bounded(&st, "reading the force history", move || {
        let h: Arc<dyn ForceRows> = match (q.replicate, st2.jobs.mean_forces(&j)) {
            (None, Some(mean)) => Arc::new(MeanAt::now(mean)),
            _ => history_of(&st2, &j, q.replicate)?,
        };
        let end = h.count();
        let mut first = match from {
            Some(t) => h
                .first_at(t)
                .map_err(|e| AppError::Internal(e.to_string()))?,
            None => 0,
        }
        .min(end);
        if let Some(n) = tail {
            first = first.max(end.saturating_sub(n as u64));
        }
        Ok((h, first, end))
    })
    .await?;
    let kind = match format {
        TableFormat::Json => "application/json",
        TableFormat::Csv => "text/csv; charset=utf-8",
        TableFormat::Parquet => {
            let csv = history_csv_text(&st, history, first..end).await?;
            let bytes = parquet_of(&st, "forces", csv).await?;
            return crate::downloads::bytes_download(
                &st.downloads,
                bytes,
                parquet_file::CONTENT_TYPE,
                &headers,
            );
        }
    };
    let csv = format == TableFormat::Csv;
    let body = history_body(st.clone(), job.id, history, first..end, csv);
    Ok(([(header::CONTENT_TYPE, kind)], body).into_response())
}

/// The formats a table download is offered in (`?format=`).
#[derive(Clone, Copy, Debug, PartialEq)]
enum TableFormat {
    Json,
    Csv,
    Parquet,
}

impl TableFormat {
    /// The format `?format=` names (the first of `offered` when absent), or a
    /// 422 naming the field and the formats offered.
    fn of(asked: Option<&str>, offered: &[&str]) -> ApiResult<TableFormat> {
        let name = asked.unwrap_or(offered[0]);
        let format = match name {
            "json" => Some(TableFormat::Json),
            "csv" => Some(TableFormat::Csv),
            "parquet" => Some(TableFormat::Parquet),
            _ => None,
        };
        match format {
            Some(f) if offered.contains(&name) => Ok(f),
            _ => Err(AppError::Unprocessable(
                "invalid_format",
                format!(
                    "format: unknown format {name:?}; use {}",
                    offered.join(" or ")
                ),
                Some("format".into()),
            )),
        }
    }
}

/// Samples `range` of a force history as one CSV text (header included),
/// read on a blocking thread; the history is bounded by `max_force_samples`.
async fn history_csv_text(
    st: &AppState,
    history: Arc<dyn ForceRows>,
    range: std::ops::Range<u64>,
) -> ApiResult<String> {
    bounded(st, "reading the force history", move || {
        let mut out = history.csv_header().as_bytes().to_vec();
        let mut next = range.start;
        while next < range.end {
            let want = 4096.min((range.end - next) as usize);
            let n = history
                .encode(next, want, true, range.start, &mut out)
                .map_err(|e| AppError::Internal(e.to_string()))?;
            if n == 0 {
                return Err(AppError::Internal(format!(
                    "force history ends before sample {}",
                    range.end
                )));
            }
            next += n as u64;
        }
        String::from_utf8(out).map_err(|e| AppError::Internal(e.to_string()))
    })
    .await
}

/// A CSV table as a Parquet file ([`parquet_file`]), made on a blocking thread.
async fn parquet_of(st: &AppState, table: &'static str, csv: String) -> ApiResult<Vec<u8>> {
    bounded(st, "writing a Parquet file", move || {
        parquet_file::from_csv(table, &csv).map_err(AppError::Internal)
    })
    .await
}

/// Samples `range` of a job's history as CSV or as a [`ForceHistory`] JSON
/// document, read from its file in chunks on blocking threads (each chunk
/// one `--max-parallel-reads` slot), so a long history is never whole in memory.
fn history_body(
    st: AppState,
    job_id: u64,
    history: Arc<dyn ForceRows>,
    range: std::ops::Range<u64>,
    csv: bool,
) -> Body {
    const CHUNK: usize = 4096;
    struct Cursor {
        st: AppState,
        job_id: u64,
        history: Arc<dyn ForceRows>,
        range: std::ops::Range<u64>,
        next: u64,
        csv: bool,
        started: bool,
        done: bool,
    }
    let cursor = Cursor {
        st,
        job_id,
        history,
        next: range.start,
        range,
        csv,
        started: false,
        done: false,
    };
    let chunks = futures_util::stream::unfold(cursor, |mut c| async move {
        if c.done {
            return None;
        }
        let mut out = Vec::new();
        if !c.started {
            c.started = true;
            match c.csv {
                true => out.extend_from_slice(c.history.csv_header().as_bytes()),
                false => out.extend(format!("{{\"first\":{},\"samples\":[", c.range.start).bytes()),
            }
        }
        if c.next < c.range.end {
            let (history, next, csv, start) = (c.history.clone(), c.next, c.csv, c.range.start);
            let want = CHUNK.min((c.range.end - next) as usize);
            let rows = bounded(&c.st, "reading the force history", move || {
                let mut out = out;
                let n = history
                    .encode(next, want, csv, start, &mut out)
                    .map_err(|e| AppError::Internal(e.to_string()))?;
                Ok((n, out))
            })
            .await;
            match rows {
                Ok((n, o)) if n > 0 => {
                    out = o;
                    c.next += n as u64;
                }
                Ok(_) | Err(_) => {
                    tracing::error!(
                        "job {}: force history ends before sample {}",
                        c.job_id,
                        c.range.end
                    );
                    c.done = true;
                    return Some((Err(std::io::Error::other("force history unreadable")), c));
                }
            }
        }
        if c.next >= c.range.end {
            if !c.csv {
                out.extend_from_slice(b"]}");
            }
            c.done = true;
        }
        Some((Ok(Bytes::from(out)), c))
    });
    Body::from_stream(chunks)
}

#[derive(Deserialize)]
pub(super) struct StreamQuery {
    /// Resume after this sample index (like `Last-Event-ID`).
    after: Option<u64>,
    /// An ensemble's replicate k (0-based) instead of the job's own history.
    replicate: Option<usize>,
}

pub(super) async fn forces_stream(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    Query(q): Query<StreamQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let mean = q.replicate.is_none() && job.ensemble.lock().is_ok_and(|e| e.is_some());
    let start = stream_start(&headers, q.after, mean)?;
    let permit = st
        .streams
        .open(&caller.user)
        .map_err(AppError::TooManyStreams)?;
    if mean {
        let (jobs, j) = (st.jobs.clone(), job.clone());
        let source: stream::MeanSource = Arc::new(move || {
            jobs.mean_forces(&j)
                .unwrap_or_else(|| MeanHistory::new(Vec::new()))
        });
        return Ok(stream::mean_force_stream(job, source, start, permit).into_response());
    }
    let history = history_of(&st, &job, q.replicate)?;
    let next = match start {
        stream::MeanStart::After(n) => n + 1,
        _ => 0,
    };
    // The job's own cutter loads (a replicate's stream has only its forces).
    let cutters = match q.replicate {
        None => {
            let h = history.clone();
            let seen_s = blocking(move || {
                Ok(match next.checked_sub(1) {
                    Some(last) => h
                        .read(last, 1)
                        .ok()
                        .and_then(|s| s.first().map(|s| s.time_s)),
                    None => None,
                })
            })
            .await?;
            let path = st.jobs.job_dir(job.id).cutters_csv();
            Some(stream::CutterTail::new(
                path,
                seen_s.unwrap_or(f64::NEG_INFINITY),
            ))
        }
        Some(_) => None,
    };
    Ok(stream::force_stream(job, history, next, cutters, permit).into_response())
}

/// Where a stream starts: `Last-Event-ID` (or `?after=`) is a sample index,
/// or for an ensemble's mean stream also one of its event ids.
fn stream_start(
    headers: &HeaderMap,
    after: Option<u64>,
    mean: bool,
) -> ApiResult<stream::MeanStart> {
    let (field, last) = match headers.get("last-event-id") {
        Some(v) => {
            let text = v.to_str().unwrap_or("").trim();
            if let Some(counts) = stream::parse_counts_id(text).filter(|_| mean) {
                return Ok(stream::MeanStart::Counts(counts));
            }
            let n = text.parse::<u64>().map_err(|_| {
                AppError::BadRequest(
                    "Last-Event-ID must be a sample index (or, on an ensemble's mean stream, an event id it sent)".into(),
                    Some("Last-Event-ID".into()),
                )
            })?;
            ("Last-Event-ID", Some(n))
        }
        None => ("after", after),
    };
    match last {
        None => Ok(stream::MeanStart::Beginning),
        Some(n) if n < u64::MAX => Ok(stream::MeanStart::After(n)),
        Some(n) => Err(AppError::BadRequest(
            format!(
                "{field}: {n} is no sample index (the largest is {})",
                u64::MAX - 1
            ),
            Some(field.into()),
        )),
    }
}

pub(super) async fn result(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let id = live(&st, &id, &caller).await?.id;
    let jobs = st.jobs.clone();
    let row = blocking(move || {
        jobs.store
            .get(id)
            .map_err(|e| AppError::Internal(e.to_string()))
    })
    .await?;
    let row = row.ok_or_else(|| AppError::NotFound(format!("no job {id}")))?;
    match row.result_json {
        Some(r) => {
            let tag = crate::etag::of_bytes(r.as_bytes());
            if crate::etag::matches(&headers, &tag) {
                return Ok(crate::etag::not_modified(&tag));
            }
            let mut resp = ([(header::CONTENT_TYPE, "application/json")], r).into_response();
            crate::etag::set(&mut resp, &tag);
            Ok(resp)
        }
        None => Err(AppError::Conflict(
            "not_ready",
            format!("job {id} is {} and has no result", row.state),
        )),
    }
}

pub(super) async fn mcap(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    crate::downloads::mcap(&st.downloads, &job, st.jobs.job_dir(job.id), &headers).await
}

pub(super) async fn vtu(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, file)): Path<(String, String)>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let files = st.jobs.job_dir(job.id);
    crate::downloads::vtk_file(&st.downloads, &job, files, file, &headers).await
}

#[derive(Deserialize)]
pub(super) struct TableQuery {
    format: Option<String>,
}

/// `breaks.csv`, or with `?format=parquet` the same table as Parquet.
pub(super) async fn breaks_csv(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    Query(q): Query<TableQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let format = TableFormat::of(q.format.as_deref(), &["csv", "parquet"])?;
    let job = live(&st, &id, &caller).await?;
    let path = st.jobs.job_dir(job.id).breaks_csv();
    if format == TableFormat::Csv {
        return crate::downloads::history_csv(&st.downloads, &job, path, &headers).await;
    }
    let csv = crate::downloads::read_history_csv(&job, &path).await?;
    let csv = String::from_utf8(csv).map_err(|e| AppError::Internal(e.to_string()))?;
    let bytes = parquet_of(&st, "breaks", csv).await?;
    crate::downloads::bytes_download(&st.downloads, bytes, parquet_file::CONTENT_TYPE, &headers)
}

pub(super) async fn energy_csv(
    st: State<AppState>,
    caller: Extension<Caller>,
    id: Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    history_csv(st, caller, id, headers, RunFiles::energy_csv).await
}

pub(super) async fn cutters_csv(
    st: State<AppState>,
    caller: Extension<Caller>,
    id: Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    history_csv(st, caller, id, headers, RunFiles::cutters_csv).await
}

/// One of a job's history CSVs (`breaks.csv`, `energy.csv`, `cutters.csv`), by the file it is.
async fn history_csv(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
    file: fn(&RunFiles) -> std::path::PathBuf,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let path = file(&st.jobs.job_dir(job.id));
    crate::downloads::history_csv(&st.downloads, &job, path, &headers).await
}
