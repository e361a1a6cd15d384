//! The two file downloads of a job: `snapshots.mcap` and the VTK files of
//! `snapshots/{file}` (`K.vtu`, `series.pvd`, `particles_NNNN.vtu`,
//! `fem_NNNN.vtu`, `tools_NNNN.vtp`). Both answer a single `Range: bytes=…`
//! with 206 (so that Foxglove and ParaView-web can open them from a URL), and
//! send CORS headers to the origins allowed by `--cors-origin`. VTK files are
//! built off the async threads, at most [`VTK_AT_ONCE`] at a time.
use crate::api::{ApiResult, AppError};
use crate::jobs::LiveJob;
use crate::snapshots::RunFiles;
use crate::vtk;
use axum::body::Body;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use std::io::SeekFrom;
use tokio::io::{AsyncReadExt, AsyncSeekExt};
use tokio::sync::Semaphore;

/// VTK files built at the same time (each reads the MCAP and holds a snapshot).
pub const VTK_AT_ONCE: usize = 2;

#[derive(clap::Args, Clone, Debug, Default)]
pub struct DownloadArgs {
    /// A browser origin (scheme://host[:port], or `*`) that may fetch the MCAP
    /// and VTK downloads (CORS), e.g. https://app.foxglove.dev. Repeatable.
    #[arg(
        long = "cors-origin",
        env = "ROCKCUT_CORS_ORIGINS",
        value_delimiter = ','
    )]
    pub cors_origins: Vec<String>,
}

/// The download settings and the VTK builders' slots.
pub struct Downloads {
    origins: Vec<String>,
    vtk_slots: Semaphore,
}

impl Default for Downloads {
    fn default() -> Self {
        Downloads::new(&DownloadArgs::default())
    }
}

impl Downloads {
    pub fn new(args: &DownloadArgs) -> Downloads {
        Downloads {
            origins: args.cors_origins.clone(),
            vtk_slots: Semaphore::new(VTK_AT_ONCE),
        }
    }

    /// Add the CORS headers if the request's origin is allowed.
    fn cors(&self, req: &HeaderMap, resp: &mut Response) {
        let Some(origin) = req.get(header::ORIGIN).and_then(|o| o.to_str().ok()) else {
            return;
        };
        let allowed = self.origins.iter().any(|o| o == "*" || o == origin);
        let h = resp.headers_mut();
        h.append(header::VARY, HeaderValue::from_static("Origin"));
        if !allowed {
            return;
        }
        if let Ok(v) = HeaderValue::from_str(origin) {
            h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, v);
        }
        h.insert(
            header::ACCESS_CONTROL_EXPOSE_HEADERS,
            HeaderValue::from_static("Content-Length, Content-Range, Accept-Ranges, ETag"),
        );
    }

    /// The answer to a CORS preflight of a download.
    pub fn preflight(&self, req: &HeaderMap) -> Response {
        let mut resp = StatusCode::NO_CONTENT.into_response();
        self.cors(req, &mut resp);
        if resp
            .headers()
            .contains_key(header::ACCESS_CONTROL_ALLOW_ORIGIN)
        {
            let h = resp.headers_mut();
            h.insert(
                header::ACCESS_CONTROL_ALLOW_METHODS,
                HeaderValue::from_static("GET, HEAD, OPTIONS"),
            );
            h.insert(
                header::ACCESS_CONTROL_ALLOW_HEADERS,
                HeaderValue::from_static("Authorization, Range, If-None-Match"),
            );
            h.insert(
                header::ACCESS_CONTROL_MAX_AGE,
                HeaderValue::from_static("600"),
            );
        }
        resp
    }
}

/// The part of a `len`-byte body a request asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Span {
    Whole,
    /// First and last byte, inclusive.
    Part(u64, u64),
    Unsatisfiable,
}

/// A single `bytes=` range; anything else (several ranges, other units) gets
/// the whole body, as RFC 9110 allows.
fn span(req: &HeaderMap, len: u64) -> Span {
    let Some(spec) = req
        .get(header::RANGE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().strip_prefix("bytes="))
    else {
        return Span::Whole;
    };
    if spec.contains(',') {
        return Span::Whole;
    }
    let Some((a, b)) = spec.split_once('-') else {
        return Span::Whole;
    };
    let (a, b) = (a.trim(), b.trim());
    let parsed = match (a.parse::<u64>(), b.parse::<u64>()) {
        (Ok(first), Ok(last)) if first <= last => Some((first, last.min(len.saturating_sub(1)))),
        (Ok(first), Err(_)) if b.is_empty() => Some((first, len.saturating_sub(1))),
        (Err(_), Ok(suffix)) if a.is_empty() && suffix > 0 => {
            Some((len.saturating_sub(suffix), len.saturating_sub(1)))
        }
        _ => return Span::Whole,
    };
    match parsed {
        Some((first, last)) if first < len && first <= last => Span::Part(first, last),
        _ => Span::Unsatisfiable,
    }
}

/// Status and length headers for `span` of a `len`-byte body.
fn framed(span: Span, len: u64, content_type: &str, body: Body) -> Response {
    let mut resp = match span {
        Span::Whole => (StatusCode::OK, body).into_response(),
        Span::Part(first, last) => {
            let mut r = (StatusCode::PARTIAL_CONTENT, body).into_response();
            let range = format!("bytes {first}-{last}/{len}");
            r.headers_mut().insert(
                header::CONTENT_RANGE,
                HeaderValue::from_str(&range).expect("ascii"),
            );
            r
        }
        Span::Unsatisfiable => {
            let mut r = StatusCode::RANGE_NOT_SATISFIABLE.into_response();
            let range = format!("bytes */{len}");
            r.headers_mut().insert(
                header::CONTENT_RANGE,
                HeaderValue::from_str(&range).expect("ascii"),
            );
            return r;
        }
    };
    let n = match span {
        Span::Part(first, last) => last - first + 1,
        _ => len,
    };
    let h = resp.headers_mut();
    h.insert(header::ACCEPT_RANGES, HeaderValue::from_static("bytes"));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(n));
    if let Ok(v) = HeaderValue::from_str(content_type) {
        h.insert(header::CONTENT_TYPE, v);
    }
    resp
}

/// `GET /v1/jobs/{id}/snapshots.mcap` (whole or a range of it).
pub async fn mcap(
    dl: &Downloads,
    job: &LiveJob,
    files: RunFiles,
    req: &HeaderMap,
) -> ApiResult<Response> {
    let mut file = match tokio::fs::File::open(files.mcap()).await {
        Ok(f) => f,
        Err(_) => {
            return Err(AppError::Conflict(
                "not_ready",
                format!(
                    "job {} is {}; its MCAP file is written when it ends",
                    job.id,
                    job.status().state
                ),
            ))
        }
    };
    let internal = |e: std::io::Error| AppError::Internal(e.to_string());
    let meta = file.metadata().await.map_err(internal)?;
    let (len, tag) = (meta.len(), crate::etag::of_file(&meta));
    if crate::etag::matches(req, &tag) {
        let mut resp = crate::etag::not_modified(&tag);
        dl.cors(req, &mut resp);
        return Ok(resp);
    }
    let span = span(req, len);
    let body = match span {
        Span::Part(first, last) => {
            file.seek(SeekFrom::Start(first)).await.map_err(internal)?;
            Body::from_stream(tokio_util::io::ReaderStream::new(
                file.take(last - first + 1),
            ))
        }
        _ => Body::from_stream(tokio_util::io::ReaderStream::new(file)),
    };
    let mut resp = framed(span, len, "application/octet-stream", body);
    resp.headers_mut().insert(
        header::CONTENT_DISPOSITION,
        HeaderValue::from_str(&format!("attachment; filename=\"job-{}.mcap\"", job.id))
            .expect("ascii"),
    );
    crate::etag::set(&mut resp, &tag);
    dl.cors(req, &mut resp);
    Ok(resp)
}

/// `GET /v1/jobs/{id}/breaks.csv`, `/energy.csv` and `/cutters.csv`
/// ([`crate::exports`]): `breaks.csv` is written when the job ends, the others
/// as it runs.
pub async fn history_csv(
    dl: &Downloads,
    job: &LiveJob,
    path: std::path::PathBuf,
    req: &HeaderMap,
) -> ApiResult<Response> {
    let bytes = read_history_csv(job, &path).await?;
    bytes_download(dl, bytes, "text/csv; charset=utf-8", req)
}

/// The bytes of one of a job's history CSVs, or 409 while it has none.
pub async fn read_history_csv(job: &LiveJob, path: &std::path::Path) -> ApiResult<Vec<u8>> {
    let name = path
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    tokio::fs::read(path).await.map_err(|_| {
        AppError::Conflict(
            "not_ready",
            format!(
                "job {} is {} and has no {name} yet",
                job.id,
                job.status().state
            ),
        )
    })
}

/// A download made in memory: `ETag` / `If-None-Match`, a single `Range`, CORS.
pub fn bytes_download(
    dl: &Downloads,
    bytes: Vec<u8>,
    content_type: &str,
    req: &HeaderMap,
) -> ApiResult<Response> {
    let tag = crate::etag::of_bytes(&bytes);
    if crate::etag::matches(req, &tag) {
        let mut resp = crate::etag::not_modified(&tag);
        dl.cors(req, &mut resp);
        return Ok(resp);
    }
    let len = bytes.len() as u64;
    let span = span(req, len);
    let bytes = axum::body::Bytes::from(bytes);
    let body = match span {
        Span::Part(first, last) => Body::from(bytes.slice(first as usize..=last as usize)),
        _ => Body::from(bytes),
    };
    let mut resp = framed(span, len, content_type, body);
    crate::etag::set(&mut resp, &tag);
    dl.cors(req, &mut resp);
    Ok(resp)
}

/// `GET /v1/jobs/{id}/snapshots/{file}`: `K.vtu` (the particles of snapshot
/// K) or a file of the ParaView series.
pub async fn vtk_file(
    dl: &Downloads,
    job: &LiveJob,
    files: RunFiles,
    name: String,
    req: &HeaderMap,
) -> ApiResult<Response> {
    let legacy: Option<u64> = name.strip_suffix(".vtu").and_then(|k| k.parse().ok());
    let known = legacy.is_some()
        || name == "series.pvd"
        || ["particles_", "fem_", "tools_"]
            .iter()
            .any(|p| name.starts_with(p));
    if !known {
        return Err(AppError::NotFound(format!(
            "no snapshot file {name:?}; ask for K.vtu, series.pvd, particles_NNNN.vtu, fem_NNNN.vtu or tools_NNNN.vtp"
        )));
    }
    let _slot = dl
        .vtk_slots
        .acquire()
        .await
        .map_err(|e| AppError::Internal(e.to_string()))?;
    let id = job.id;
    let wanted = name.clone();
    let text = tokio::task::spawn_blocking(move || {
        let Some(path) = files.mcap_for_reading() else {
            return Ok(None);
        };
        match legacy {
            Some(k) => {
                crate::snapshots::read_snapshot(&path, k).map(|p| p.map(|p| vtk::to_vtu(&p)))
            }
            None => vtk::series_file(&path, &wanted),
        }
        .map_err(|e| AppError::Internal(e.to_string()))
    })
    .await
    .map_err(|e| AppError::Internal(e.to_string()))??;
    let text =
        text.ok_or_else(|| AppError::NotFound(format!("job {id} has no snapshot file {name}")))?;
    let tag = crate::etag::of_bytes(text.as_bytes());
    if crate::etag::matches(req, &tag) {
        let mut resp = crate::etag::not_modified(&tag);
        dl.cors(req, &mut resp);
        return Ok(resp);
    }
    let bytes = axum::body::Bytes::from(text);
    let len = bytes.len() as u64;
    let span = span(req, len);
    let body = match span {
        Span::Part(first, last) => Body::from(bytes.slice(first as usize..=last as usize)),
        _ => Body::from(bytes),
    };
    let mut resp = framed(span, len, "application/xml", body);
    crate::etag::set(&mut resp, &tag);
    dl.cors(req, &mut resp);
    Ok(resp)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(v: &str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::RANGE, HeaderValue::from_str(v).unwrap());
        h
    }

    #[test]
    fn ranges_of_a_hundred_bytes() {
        assert_eq!(span(&HeaderMap::new(), 100), Span::Whole);
        assert_eq!(span(&range("bytes=0-9"), 100), Span::Part(0, 9));
        assert_eq!(span(&range("bytes=90-"), 100), Span::Part(90, 99));
        assert_eq!(span(&range("bytes=-10"), 100), Span::Part(90, 99));
        assert_eq!(span(&range("bytes=50-500"), 100), Span::Part(50, 99));
        assert_eq!(span(&range("bytes=100-"), 100), Span::Unsatisfiable);
        assert_eq!(span(&range("bytes=0-1,5-6"), 100), Span::Whole);
        assert_eq!(span(&range("items=0-1"), 100), Span::Whole);
        assert_eq!(span(&range("bytes=9-3"), 100), Span::Whole);
    }

    #[test]
    fn cors_only_for_allowed_origins() {
        let dl = Downloads::new(&DownloadArgs {
            cors_origins: vec!["https://app.foxglove.dev".into()],
        });
        let origin = |o: &str| {
            let mut h = HeaderMap::new();
            h.insert(header::ORIGIN, HeaderValue::from_str(o).unwrap());
            h
        };
        let allowed = dl.preflight(&origin("https://app.foxglove.dev"));
        assert_eq!(
            allowed.headers()[header::ACCESS_CONTROL_ALLOW_ORIGIN],
            "https://app.foxglove.dev"
        );
        assert!(allowed.headers()[header::ACCESS_CONTROL_ALLOW_HEADERS]
            .to_str()
            .unwrap()
            .contains("Range"));
        let other = dl.preflight(&origin("https://evil.example"));
        assert!(!other
            .headers()
            .contains_key(header::ACCESS_CONTROL_ALLOW_ORIGIN));
    }
}
