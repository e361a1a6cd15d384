//! The HTTP API: every route in [`app`], thin handlers, one [`AppError`] that
//! answers with the proto error shape `{ "error": { "code", "message", "field" } }`.
//!
//! Every route but `/healthz` passes [`authenticate`], which puts the
//! [`Caller`] in the request; handlers of one job check it may see that job
//! (403 otherwise), and the job list holds only the caller's jobs unless they
//! are an admin.
use crate::auth::{Auth, AuthError, Caller};
use crate::input::parse_scenario;
use crate::jobs::{Jobs, JobsConfig, JobsError, LiveJob};
use crate::limits::{Exceeded, Limits};
use crate::store::Store;
use crate::{dashboard, openapi, stream, ServeArgs};
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Extension, Path, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use rockcut_proto::job::forces_csv;
use rockcut_proto::{ApiError, FieldError, ForceHistory, JobList, JobState};
use serde::Deserialize;
use std::sync::Arc;

#[derive(Clone)]
pub struct AppState {
    pub jobs: Arc<Jobs>,
    pub auth: Arc<Auth>,
    pub limits: Arc<Limits>,
    pub downloads: Arc<crate::downloads::Downloads>,
}

/// Who calls: from the bearer token, or `local` with auth off. `/healthz` is open.
async fn authenticate(State(st): State<AppState>, mut req: Request, next: Next) -> Response {
    // A CORS preflight carries no credentials; its answer holds no data.
    if req.uri().path() == "/healthz" || req.method() == axum::http::Method::OPTIONS {
        return next.run(req).await;
    }
    let header = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .map(str::to_owned)
        .or_else(|| dashboard_token(&req));
    let auth = st.auth.clone();
    let caller = match auth.cached(header.as_deref()) {
        Ok(Some(c)) => Ok(c),
        Ok(None) => tokio::task::spawn_blocking(move || auth.caller(header.as_deref()))
            .await
            .unwrap_or_else(|e| Err(AuthError::Store(e.to_string()))),
        Err(e) => Err(e),
    };
    match caller {
        Ok(c) => {
            req.extensions_mut().insert(c);
            next.run(req).await
        }
        Err(AuthError::Missing) => AppError::Unauthorized(
            "this server needs an API token: send `Authorization: Bearer TOKEN` (rockcut-server token create; the client reads ROCKCUT_TOKEN)".into(),
        )
        .into_response(),
        Err(AuthError::Unknown) => {
            AppError::Unauthorized("unknown or revoked API token".into()).into_response()
        }
        Err(AuthError::Store(e)) => AppError::Internal(format!("token lookup: {e}")).into_response(),
    }
}

/// A browser cannot send a header when it opens a page, so the dashboard
/// (`GET /`, and only it) also takes its token from `?token=` or from the cookie
/// that page sets ([`dashboard::TOKEN_COOKIE`]); the page sends the token as a
/// header on every API call and removes it from the address bar.
fn dashboard_token(req: &Request) -> Option<String> {
    if req.method() != axum::http::Method::GET || req.uri().path() != "/" {
        return None;
    }
    let from_query = req.uri().query().and_then(|q| {
        form_urlencoded::parse(q.as_bytes())
            .find(|(k, _)| k == "token")
            .map(|(_, v)| v.into_owned())
    });
    let token = from_query.or_else(|| {
        req.headers()
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(';'))
            .find_map(|c| {
                let (k, v) = c.trim().split_once('=')?;
                (k == dashboard::TOKEN_COOKIE).then(|| v.to_string())
            })
    })?;
    Some(format!("Bearer {token}"))
}

/// Errors that axum itself produces (405, an undecodable path or query) come
/// as plain text: give them the API's error shape too.
async fn error_shape(resp: Response) -> Response {
    let status = resp.status();
    let is_json = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if !(status.is_client_error() || status.is_server_error()) || is_json {
        return resp;
    }
    let text = axum::body::to_bytes(resp.into_body(), 64 << 10)
        .await
        .map(|b| String::from_utf8_lossy(&b).trim().to_string())
        .unwrap_or_default();
    let code = match status {
        StatusCode::METHOD_NOT_ALLOWED => "method_not_allowed",
        StatusCode::NOT_FOUND => "not_found",
        StatusCode::PAYLOAD_TOO_LARGE => "payload_too_large",
        s if s.is_server_error() => "internal",
        _ => "bad_request",
    };
    let message = if text.is_empty() {
        status
            .canonical_reason()
            .unwrap_or("request refused")
            .to_lowercase()
    } else {
        text
    };
    (status, Json(ApiError::new(code, message, None))).into_response()
}

pub fn app(state: AppState) -> Router {
    let limit = state.limits.max_body_bytes;
    Router::new()
        .route("/", get(dashboard::page))
        .route("/healthz", get(healthz))
        .route("/metrics", get(metrics))
        .route("/openapi.json", get(openapi_json))
        .route("/v1/schema/scenario", get(scenario_schema))
        .route("/v1/jobs", post(submit).get(list))
        .route("/v1/jobs/{id}", get(job))
        .route("/v1/jobs/{id}/cancel", post(cancel))
        .route("/v1/jobs/{id}/forces", get(forces))
        .route("/v1/jobs/{id}/forces/stream", get(forces_stream))
        .route("/v1/jobs/{id}/result", get(result))
        .route("/v1/jobs/{id}/snapshots.mcap", get(mcap).options(preflight))
        .route(
            "/v1/jobs/{id}/snapshots/{file}",
            get(vtu).options(preflight),
        )
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            authenticate,
        ))
        .layer(axum::middleware::map_response(error_shape))
        .with_state(state)
}

/// Every failure of a handler. Internal errors are logged; the client gets a generic message.
#[derive(Debug)]
pub enum AppError {
    NotFound(String),
    Invalid(FieldError),
    /// No or an unknown token (401).
    Unauthorized(String),
    /// Someone else's job (403).
    Forbidden(String),
    /// Over a per-job limit (422, naming the limit and the field).
    Limit(Exceeded),
    /// Over a per-user limit (429).
    TooMany(String),
    BadRequest(String, Option<String>),
    Conflict(&'static str, String),
    TooLarge(String),
    Internal(String),
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let (status, body) = match self {
            AppError::NotFound(m) => (StatusCode::NOT_FOUND, ApiError::new("not_found", m, None)),
            AppError::Invalid(e) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                ApiError::new(
                    "invalid_scenario",
                    format!("{}: {}", e.field, e.reason),
                    Some(e.field),
                ),
            ),
            AppError::Unauthorized(m) => {
                let mut r = (
                    StatusCode::UNAUTHORIZED,
                    Json(ApiError::new("unauthorized", m, None)),
                )
                    .into_response();
                r.headers_mut()
                    .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
                return r;
            }
            AppError::Forbidden(m) => (StatusCode::FORBIDDEN, ApiError::new("forbidden", m, None)),
            AppError::Limit(e) => (
                StatusCode::UNPROCESSABLE_ENTITY,
                ApiError::new("limit_exceeded", e.message, Some(e.field)),
            ),
            AppError::TooMany(m) => (
                StatusCode::TOO_MANY_REQUESTS,
                ApiError::new("too_many_jobs", m, None),
            ),
            AppError::BadRequest(m, field) => (
                StatusCode::BAD_REQUEST,
                ApiError::new("bad_request", m, field),
            ),
            AppError::Conflict(code, m) => (StatusCode::CONFLICT, ApiError::new(code, m, None)),
            AppError::TooLarge(m) => (
                StatusCode::PAYLOAD_TOO_LARGE,
                ApiError::new("payload_too_large", m, None),
            ),
            AppError::Internal(m) => {
                tracing::error!("internal error: {m}");
                (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    ApiError::new("internal", "internal server error", None),
                )
            }
        };
        (status, Json(body)).into_response()
    }
}

impl From<JobsError> for AppError {
    fn from(e: JobsError) -> Self {
        match e {
            JobsError::NotFound(id) => AppError::NotFound(format!("no job {id}")),
            e @ JobsError::NotCancellable(..) => {
                AppError::Conflict("not_cancellable", e.to_string())
            }
            e @ JobsError::TooManyJobs { .. } => AppError::TooMany(e.to_string()),
            e => AppError::Internal(e.to_string()),
        }
    }
}

pub(crate) type ApiResult<T> = Result<T, AppError>;

async fn not_found() -> AppError {
    AppError::NotFound("no such route".into())
}

fn job_id(s: &str) -> ApiResult<u64> {
    s.parse()
        .map_err(|_| AppError::NotFound(format!("no job {s:?}")))
}

/// Run store work off the async threads.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| AppError::Internal(e.to_string()))?
}

async fn healthz() -> Json<serde_json::Value> {
    Json(serde_json::json!({ "status": "ok", "version": env!("CARGO_PKG_VERSION") }))
}

/// A document built once and kept as text.
fn static_json(text: &'static str) -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("application/json"),
        )],
        text,
    )
        .into_response()
}

async fn openapi_json() -> Response {
    static_json(openapi::document_text())
}

async fn scenario_schema() -> Response {
    static_json(openapi::scenario_schema_text())
}

#[derive(Deserialize)]
struct SubmitQuery {
    #[serde(default)]
    priority: i32,
}

async fn submit(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    q: Result<Query<SubmitQuery>, axum::extract::rejection::QueryRejection>,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text(), Some("priority".into())))?;
    let body = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            AppError::TooLarge(format!(
                "max_body_bytes: the request body exceeds this server's limit of {} bytes (--max-body-bytes)",
                st.limits.max_body_bytes
            ))
        } else {
            AppError::BadRequest(e.body_text(), None)
        }
    })?;
    let scenario = parse_scenario(&body).map_err(AppError::Invalid)?;
    st.limits
        .check_scenario(&scenario)
        .map_err(AppError::Limit)?;
    let jobs = st.jobs.clone();
    let max_active = st.limits.max_jobs_per_user;
    let job =
        blocking(move || Ok(jobs.submit(&scenario, q.priority, &caller.user, max_active)?)).await?;
    let mut resp = (StatusCode::CREATED, Json(&job)).into_response();
    if let Ok(v) = HeaderValue::from_str(&job.links.self_) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}

#[derive(Deserialize)]
struct ListQuery {
    state: Option<String>,
    limit: Option<u32>,
}

async fn list(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Query(q): Query<ListQuery>,
) -> ApiResult<Json<JobList>> {
    let state = match q.state.as_deref() {
        None | Some("") => None,
        Some(s) => Some(JobState::parse(s).ok_or_else(|| {
            AppError::BadRequest(
                format!("unknown state {s:?}; use queued, running, succeeded, failed or cancelled"),
                Some("state".into()),
            )
        })?),
    };
    let jobs = st.jobs.clone();
    let limit = q.limit.unwrap_or(100).min(10_000);
    let owner = (!caller.admin).then_some(caller.user);
    Ok(Json(JobList {
        jobs: blocking(move || Ok(jobs.list(state, owner.as_deref(), limit)?)).await?,
    }))
}

async fn job(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    Ok(Json(job.to_job()).into_response())
}

async fn cancel(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let jobs = st.jobs.clone();
    Ok(Json(blocking(move || Ok(jobs.cancel(job.id)?)).await?).into_response())
}

/// The job, if the caller may see it: in memory when it is (no store access,
/// so status polls stay cheap), else loaded once from the store.
async fn live(st: &AppState, id: &str, caller: &Caller) -> ApiResult<Arc<LiveJob>> {
    let id = job_id(id)?;
    let job = match st.jobs.cached(id) {
        Some(j) => j,
        None => {
            let jobs = st.jobs.clone();
            blocking(move || {
                jobs.live(id)?
                    .ok_or_else(|| AppError::NotFound(format!("no job {id}")))
            })
            .await?
        }
    };
    if !caller.may_access(job.owner.as_deref()) {
        return Err(AppError::Forbidden(format!(
            "job {id} belongs to another user"
        )));
    }
    Ok(job)
}

#[derive(Deserialize)]
struct ForcesQuery {
    format: Option<String>,
    /// Only samples at or after this simulated time, s.
    from: Option<f64>,
    /// Only the last `tail` samples (after `from`).
    tail: Option<usize>,
}

async fn forces(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    Query(q): Query<ForcesQuery>,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let csv = match q.format.as_deref() {
        None | Some("json") => false,
        Some("csv") => true,
        Some(f) => {
            return Err(AppError::BadRequest(
                format!("unknown format {f:?}; use json or csv"),
                Some("format".into()),
            ))
        }
    };
    let all = job.forces();
    let mut first = match q.from {
        Some(t) => all.partition_point(|s| s.time_s < t),
        None => 0,
    };
    if let Some(n) = q.tail {
        first = first.max(all.len().saturating_sub(n));
    }
    let slice = &all[first..];
    if csv {
        let body = forces_csv(slice);
        Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], body).into_response())
    } else {
        Ok(Json(ForceHistory {
            first: first as u64,
            samples: slice.to_vec(),
        })
        .into_response())
    }
}

#[derive(Deserialize)]
struct StreamQuery {
    /// Resume after this sample index (like `Last-Event-ID`).
    after: Option<u64>,
}

async fn forces_stream(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    Query(q): Query<StreamQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let last = match headers.get("last-event-id") {
        Some(v) => Some(
            v.to_str()
                .ok()
                .and_then(|s| s.trim().parse::<u64>().ok())
                .ok_or_else(|| {
                    AppError::BadRequest(
                        "Last-Event-ID must be a sample index".into(),
                        Some("Last-Event-ID".into()),
                    )
                })?,
        ),
        None => q.after,
    };
    Ok(stream::force_stream(job, last.map_or(0, |n| n + 1)).into_response())
}

async fn result(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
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
        Some(r) => Ok(([(header::CONTENT_TYPE, "application/json")], r).into_response()),
        None => Err(AppError::Conflict(
            "not_ready",
            format!("job {id} is {} and has no result", row.state),
        )),
    }
}

async fn mcap(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    crate::downloads::mcap(&st.downloads, &job, st.jobs.job_dir(job.id), &headers).await
}

async fn vtu(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path((id, file)): Path<(String, String)>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let job = live(&st, &id, &caller).await?;
    let files = st.jobs.job_dir(job.id);
    crate::downloads::vtk_file(&st.downloads, &job, files, file, &headers).await
}

async fn preflight(State(st): State<AppState>, headers: HeaderMap) -> Response {
    st.downloads.preflight(&headers)
}

async fn metrics(State(st): State<AppState>) -> ApiResult<Response> {
    let jobs = st.jobs.clone();
    let text = blocking(move || {
        use std::fmt::Write;
        let counts = jobs.store.counts_by_state().map_err(|e| AppError::Internal(e.to_string()))?;
        let mut s = String::new();
        let _ = writeln!(s, "# HELP rockcut_jobs Jobs by state.\n# TYPE rockcut_jobs gauge");
        for (state, n) in counts {
            let _ = writeln!(s, "rockcut_jobs{{state=\"{state}\"}} {n}");
        }
        let _ = writeln!(s, "# HELP rockcut_queue_length Jobs waiting for a worker.\n# TYPE rockcut_queue_length gauge");
        let _ = writeln!(s, "rockcut_queue_length {}", jobs.queue_len());
        let _ = writeln!(s, "# HELP rockcut_steps_per_second Time steps per second of all running jobs.\n# TYPE rockcut_steps_per_second gauge");
        let _ = writeln!(s, "rockcut_steps_per_second {}", jobs.steps_per_s());
        let _ = writeln!(s, "# HELP rockcut_steps_total Time steps computed since the server started.\n# TYPE rockcut_steps_total counter");
        let _ = writeln!(s, "rockcut_steps_total {}", jobs.steps_total.load(std::sync::atomic::Ordering::Relaxed));
        Ok(s)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text).into_response())
}

/// Serve until SIGINT or SIGTERM, then checkpoint the running jobs and stop.
pub fn serve(args: ServeArgs) -> Result<(), String> {
    std::fs::create_dir_all(args.data.join("jobs"))
        .map_err(|e| format!("{}: {e}", args.data.display()))?;
    let store =
        Store::open(&args.data.join("rockcut.sqlite")).map_err(|e| format!("store: {e}"))?;
    let cores = crate::default_threads();
    let workers = args.jobs.max(1);
    let cfg = JobsConfig {
        workers,
        exec: crate::execute::ExecConfig {
            threads: args.threads_per_job.unwrap_or((cores / workers).max(1)),
            checkpoint_every_s: Some(args.checkpoint_interval_s).filter(|s| *s > 0.0),
            checkpoint_every_intervals: args.checkpoint_every_samples,
            limits: Some(args.limits.clone()),
        },
    };
    let auth_on = crate::auth::auth_enabled(args.auth, &args.bind);
    tracing::info!(
        "auth {} (bind {}); limits: {:?}",
        if auth_on {
            "on: every route but /healthz needs a bearer token"
        } else {
            "off: every request acts as the admin `local`"
        },
        args.bind,
        args.limits
    );
    tracing::info!(
        "{workers} concurrent job(s), {} thread(s) each, data in {}",
        cfg.exec.threads,
        args.data.display()
    );
    let store = Arc::new(store);
    let jobs = Jobs::start(store.clone(), args.data.clone(), cfg).map_err(|e| e.to_string())?;
    let state = AppState {
        jobs: jobs.clone(),
        auth: Arc::new(Auth::new(auth_on, store)),
        limits: Arc::new(args.limits.clone()),
        downloads: Arc::new(crate::downloads::Downloads::new(&args.downloads)),
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let served: Result<(), String> = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(args.bind)
            .await
            .map_err(|e| format!("bind {}: {e}", args.bind))?;
        let addr = listener.local_addr().map_err(|e| e.to_string())?;
        println!("rockcut-server listening on http://{addr}");
        use std::io::Write;
        let _ = std::io::stdout().flush();
        tokio::select! {
            r = axum::serve(listener, app(state)) => r.map_err(|e| e.to_string()),
            _ = shutdown_signal() => Ok(()),
        }
    });
    rt.shutdown_timeout(std::time::Duration::from_secs(1));
    tracing::info!("shutting down: checkpointing running jobs");
    jobs.shutdown();
    served
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}
