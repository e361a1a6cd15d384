//! The HTTP API: every route in [`app`], thin handlers, one [`AppError`] that
//! answers with the proto error shape, an RFC 9457 problem
//! (`application/problem+json` with `code` and `field` extension members).
//!
//! Every route but `/healthz` passes [`authenticate`], which puts the
//! [`Caller`] in the request; handlers of one job check it may see that job
//! (404 otherwise, as for a job that does not exist, so ids tell nothing), and
//! the job list and `/metrics` hold only the caller's jobs unless they are an
//! admin. Parsing a scenario and reading a force history run on blocking
//! threads, a bounded number at a time, never on the two async threads.
use crate::auth::{Auth, AuthError, AuthMode, Caller, Credential};
use crate::dashboard::CookiePolicy;
use crate::ensemble::band::{MeanAt, MeanHistory};
use crate::history::{ForceRows, History};
use crate::input::parse_scenario;
use crate::jobs::{Admission, Jobs, JobsConfig, JobsError, LiveJob};
use crate::limits::{Exceeded, Limits};
use crate::net::HttpLimits;
use crate::routes::{RouteDoc, ROUTES};
use crate::snapshots::RunFiles;
use crate::store::Store;
use crate::stream::StreamCaps;
use crate::{dashboard, openapi, parquet_file, queue, stream, ServeArgs};
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, Extension, Path, Query, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, options, post, MethodRouter};
use axum::{Json, Router};
use rockcut_proto::{ApiError, FieldError, JobList, JobState, PROBLEM_JSON};
use serde::Deserialize;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::Semaphore;

#[path = "api_outputs.rs"]
mod outputs;
use outputs::{breaks_csv, cutters_csv, energy_csv, forces, forces_stream, mcap, result, vtu};
#[path = "api_serve.rs"]
mod serve;
pub use serve::serve;

#[derive(Clone)]
pub struct AppState {
    pub jobs: Arc<Jobs>,
    pub auth: Arc<Auth>,
    pub limits: Arc<Limits>,
    /// Open force streams, per user and in total.
    pub streams: Arc<StreamCaps>,
    /// Scenario parses and history reads under way (`--max-parallel-reads`).
    pub reads: Arc<Semaphore>,
    pub cookie: CookiePolicy,
    /// Range and CORS policy of the MCAP and VTK downloads (`--cors-origin`).
    pub downloads: Arc<crate::downloads::Downloads>,
}

impl AppState {
    pub fn new(
        jobs: Arc<Jobs>,
        auth: Arc<Auth>,
        limits: Limits,
        http: &HttpLimits,
        cookie: CookiePolicy,
    ) -> AppState {
        AppState {
            jobs,
            auth,
            limits: Arc::new(limits),
            streams: StreamCaps::new(
                http.max_streams as usize,
                http.max_streams_per_user as usize,
            ),
            reads: Arc::new(Semaphore::new(http.max_parallel_reads as usize)),
            cookie,
            downloads: Default::default(),
        }
    }
}

/// How long a parse or history read may wait for its turn and then run
/// before the request is answered 503 (the work itself, bounded by the body
/// limit, still holds its slot until it ends, so at most
/// `--max-parallel-reads` run at once whatever the clients do).
const READ_BUDGET: Duration = Duration::from_secs(30);

/// Who calls: from the bearer token (looked up in the store at every request,
/// so a revoked token is refused at once), or `local` with auth off. `/healthz` is open.
async fn authenticate(State(st): State<AppState>, mut req: Request, next: Next) -> Response {
    // A CORS preflight carries no credentials; its answer holds no data.
    if req.uri().path() == "/healthz" || req.method() == axum::http::Method::OPTIONS {
        return next.run(req).await;
    }
    let from_header = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .map(|h| Credential::Header(h.to_owned()));
    // The page's own credential counts only when no header is sent.
    let from_page = match from_header {
        None => dashboard_credential(&req),
        Some(_) => None,
    };
    let credential = from_header
        .or_else(|| from_page.clone())
        .unwrap_or(Credential::None);
    let auth = st.auth.clone();
    let caller = if auth.enabled {
        tokio::task::spawn_blocking(move || auth.caller_of(&credential))
            .await
            .unwrap_or_else(|e| Err(AuthError::Store(e.to_string())))
    } else {
        Ok(Caller::local())
    };
    match caller {
        Ok(c) => {
            req.extensions_mut().insert(c);
            if let Some(p) = from_page {
                req.extensions_mut().insert(p);
            }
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
/// pages (`GET /`, `/jobs/{id}`, `/assets/…`, and only they) also takes its token from `?token=` or a session
/// from its cookie ([`dashboard::SESSION_COOKIE`]); the page sends the token
/// as a header on every API call and removes it from the address bar.
fn dashboard_credential(req: &Request) -> Option<Credential> {
    if req.method() != axum::http::Method::GET || !dashboard::is_page(req.uri().path()) {
        return None;
    }
    let from_query = req.uri().query().and_then(|q| {
        form_urlencoded::parse(q.as_bytes())
            .find(|(k, _)| k == "token")
            .map(|(_, v)| Credential::Header(format!("Bearer {v}")))
    });
    from_query.or_else(|| {
        req.headers()
            .get_all(header::COOKIE)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .flat_map(|v| v.split(';'))
            .find_map(|c| {
                let (k, v) = c.trim().split_once('=')?;
                (k == dashboard::SESSION_COOKIE).then(|| Credential::Session(v.to_string()))
            })
    })
}

/// Every error answer leaves as a problem naming the request path
/// (`instance`); errors that axum itself produces (405, an undecodable path
/// or query) come as plain text and get the same shape.
async fn problem_shape(req: Request, next: Next) -> Response {
    let path = req.uri().path().to_string();
    let resp = next.run(req).await;
    let status = resp.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return resp;
    }
    let is_problem = resp
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes() == PROBLEM_JSON.as_bytes());
    let (parts, body) = resp.into_parts();
    let bytes = axum::body::to_bytes(body, 64 << 10)
        .await
        .unwrap_or_default();
    let problem = match serde_json::from_slice::<ApiError>(&bytes) {
        Ok(p) if is_problem => p,
        _ => problem_of_plain(status, &String::from_utf8_lossy(&bytes)),
    };
    let mut out = problem_response(problem.with_instance(path));
    for (k, v) in parts.headers.iter() {
        if k != header::CONTENT_TYPE && k != header::CONTENT_LENGTH {
            out.headers_mut().insert(k.clone(), v.clone());
        }
    }
    out
}

fn problem_of_plain(status: StatusCode, text: &str) -> ApiError {
    let code = match status {
        StatusCode::METHOD_NOT_ALLOWED => "method_not_allowed",
        StatusCode::NOT_FOUND => "not_found",
        StatusCode::PAYLOAD_TOO_LARGE => "payload_too_large",
        s if s.is_server_error() => "internal",
        _ => "bad_request",
    };
    let text = text.trim();
    let detail = if text.is_empty() {
        status
            .canonical_reason()
            .unwrap_or("request refused")
            .to_lowercase()
    } else {
        text.to_string()
    };
    ApiError::new(status.as_u16(), code, detail, None)
}

/// `problem` as `application/problem+json` with its status.
pub(crate) fn problem_response(problem: ApiError) -> Response {
    let status = StatusCode::from_u16(problem.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    let body = serde_json::to_vec(&problem).unwrap_or_default();
    (
        status,
        [(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON))],
        body,
    )
        .into_response()
}

pub fn app(state: AppState) -> Router {
    let limit = state.limits.max_body_bytes;
    routes()
        .merge(dashboard::assets_routes())
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(limit))
        .layer(axum::middleware::from_fn_with_state(
            state.clone(),
            authenticate,
        ))
        .layer(axum::middleware::from_fn(problem_shape))
        .layer(axum::middleware::from_fn(crate::metrics::time_requests))
        .with_state(state)
}

/// The router of [`ROUTES`]: each path with the handlers of its methods.
fn routes() -> Router<AppState> {
    crate::routes::paths()
        .into_iter()
        .fold(Router::new(), |router, path| {
            let methods = ROUTES
                .iter()
                .filter(|r| r.path == path)
                .fold(MethodRouter::new(), |m, r| m.merge(handler(r)));
            router.route(path, methods)
        })
}

/// The handler of one route of the table (a route with none is a bug the
/// router's own test finds at once).
fn handler(r: &RouteDoc) -> MethodRouter<AppState> {
    match r.operation_id {
        "dashboard" => get(dashboard::index),
        "jobPage" => get(dashboard::job_page),
        "getForcesDecimated" => get(dashboard::decimated_forces),
        "listFrames" => get(dashboard::list_frames),
        "getFrame" => get(dashboard::frame),
        "healthz" => get(healthz),
        "metrics" => get(metrics),
        "openapi" => get(openapi_json),
        "scenarioSchema" => get(scenario_schema),
        "submitJob" => post(submit),
        "listJobs" => get(list),
        "getJob" => get(job),
        "deleteJob" => delete(delete_job),
        "cancelJob" => post(cancel),
        "getForces" => get(forces),
        "streamForces" => get(forces_stream),
        "getResult" => get(result),
        "getMcap" => get(mcap),
        "getVtu" => get(vtu),
        "getBreaksCsv" => get(breaks_csv),
        "getEnergyCsv" => get(energy_csv),
        "getCuttersCsv" => get(cutters_csv),
        "preflightMcap" | "preflightVtu" => options(preflight),
        other => panic!("route {} {} names no handler ({other})", r.method, r.path),
    }
}

/// Every failure of a handler. Internal errors are logged; the client gets a generic message.
#[derive(Debug)]
pub enum AppError {
    NotFound(String),
    Invalid(FieldError),
    /// No or an unknown token (401).
    Unauthorized(String),
    /// Allowed to others, not to this caller (403): e.g. above-normal priority.
    Forbidden(String),
    /// Over a per-job limit (422, naming the limit and the field).
    Limit(Exceeded),
    /// Over a per-user limit (429).
    TooMany(String),
    /// Over the per-user disk quota (429).
    Quota(String),
    /// Too many open streams (429 `too_many_streams`).
    TooManyStreams(String),
    /// The server could not take this request in time (503).
    Busy(String),
    BadRequest(String, Option<String>),
    Conflict(&'static str, String),
    /// A request that is well-formed but cannot be honoured (422): code, detail, field.
    Unprocessable(&'static str, String, Option<String>),
    TooLarge(String),
    Internal(String),
}

impl AppError {
    /// Status, code, detail and field of the problem this error answers.
    fn parts(self) -> (StatusCode, &'static str, String, Option<String>) {
        use StatusCode as S;
        match self {
            AppError::NotFound(m) => (S::NOT_FOUND, "not_found", m, None),
            AppError::Forbidden(m) => (S::FORBIDDEN, "forbidden", m, None),
            AppError::Invalid(e) => (
                S::UNPROCESSABLE_ENTITY,
                "invalid_scenario",
                format!("{}: {}", e.field, e.reason),
                Some(e.field),
            ),
            AppError::Unauthorized(m) => (S::UNAUTHORIZED, "unauthorized", m, None),
            AppError::Limit(e) => (
                S::UNPROCESSABLE_ENTITY,
                "limit_exceeded",
                e.message,
                Some(e.field),
            ),
            AppError::TooMany(m) => (S::TOO_MANY_REQUESTS, "too_many_jobs", m, None),
            AppError::Quota(m) => (S::TOO_MANY_REQUESTS, "disk_quota_exceeded", m, None),
            AppError::TooManyStreams(m) => (S::TOO_MANY_REQUESTS, "too_many_streams", m, None),
            AppError::Busy(m) => (S::SERVICE_UNAVAILABLE, "busy", m, None),
            AppError::BadRequest(m, field) => (S::BAD_REQUEST, "bad_request", m, field),
            AppError::Conflict(code, m) => (S::CONFLICT, code, m, None),
            AppError::Unprocessable(code, m, field) => (S::UNPROCESSABLE_ENTITY, code, m, field),
            AppError::TooLarge(m) => (S::PAYLOAD_TOO_LARGE, "payload_too_large", m, None),
            AppError::Internal(m) => {
                tracing::error!("internal error: {m}");
                (
                    S::INTERNAL_SERVER_ERROR,
                    "internal",
                    "internal server error".into(),
                    None,
                )
            }
        }
    }
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let unauthorized = matches!(self, AppError::Unauthorized(_));
        let (status, code, detail, field) = self.parts();
        let mut r = problem_response(ApiError::new(status.as_u16(), code, detail, field));
        if unauthorized {
            r.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        r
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
            e @ JobsError::DiskQuota { .. } => AppError::Quota(e.to_string()),
            e @ JobsError::NotDeletable(..) => AppError::Conflict("not_deletable", e.to_string()),
            e @ JobsError::KeyReused(..) => AppError::Unprocessable(
                "idempotency_key_reused",
                e.to_string(),
                Some("Idempotency-Key".into()),
            ),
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

/// Run CPU-heavy work of a request (parsing, encoding a history) on a
/// blocking thread, at most `--max-parallel-reads` at once, answering 503
/// when it cannot be done within [`READ_BUDGET`].
pub(crate) async fn bounded<T: Send + 'static>(
    st: &AppState,
    what: &str,
    f: impl FnOnce() -> ApiResult<T> + Send + 'static,
) -> ApiResult<T> {
    let busy = || {
        AppError::Busy(format!(
            "{what}: the server is busy with other requests (--max-parallel-reads); retry later"
        ))
    };
    let work = async {
        let permit = st.reads.clone().acquire_owned().await.map_err(|_| busy())?;
        tokio::task::spawn_blocking(move || {
            let out = f();
            drop(permit);
            out
        })
        .await
        .map_err(|e| AppError::Internal(e.to_string()))?
    };
    tokio::time::timeout(READ_BUDGET, work)
        .await
        .map_err(|_| busy())?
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
    /// In [`queue::MIN_PRIORITY`]…[`queue::MAX_PRIORITY`]; above normal for admins only.
    priority: Option<i64>,
}

async fn submit(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    q: Result<Query<SubmitQuery>, axum::extract::rejection::QueryRejection>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Response> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text(), Some("priority".into())))?;
    let priority = match queue::check_priority(q.priority.unwrap_or(0), caller.admin) {
        Ok(p) => p,
        Err(e @ queue::PriorityError::OutOfRange(_)) => {
            return Err(AppError::BadRequest(e.to_string(), Some("priority".into())))
        }
        Err(e @ queue::PriorityError::AdminOnly(_)) => {
            return Err(AppError::Forbidden(e.to_string()))
        }
    };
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
    let key = crate::idempotency::key_of(&headers, priority, &body)
        .map_err(|m| AppError::BadRequest(m, Some("Idempotency-Key".into())))?;
    let limits = st.limits.clone();
    let scenario = bounded(&st, "parsing the scenario", move || {
        let scenario = parse_scenario(&body).map_err(AppError::Invalid)?;
        limits.check_scenario(&scenario).map_err(AppError::Limit)?;
        Ok(scenario)
    })
    .await?;
    let jobs = st.jobs.clone();
    let admission = Admission {
        max_active: st.limits.max_jobs_per_user,
        max_disk_bytes: st.limits.max_disk_bytes_per_user,
        job_bytes: st.limits.estimated_output_bytes(&scenario),
    };
    let (job, created) = blocking(move || {
        Ok(jobs.submit_once(&scenario, priority, &caller.user, &admission, key.as_ref())?)
    })
    .await?;
    let status = match created {
        true => StatusCode::CREATED,
        false => StatusCode::OK,
    };
    let mut resp = (status, Json(&job)).into_response();
    if let Ok(v) = HeaderValue::from_str(&job.links.self_) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}

#[derive(Deserialize)]
struct ListQuery {
    state: Option<String>,
    limit: Option<u32>,
    /// Where the previous page ended (its `next` link carries it).
    cursor: Option<String>,
}

/// Most jobs in one page of the list.
const MAX_LIST_LIMIT: u32 = 10_000;

async fn list(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    q: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text(), None))?;
    let state = match q.state.as_deref() {
        None | Some("") => None,
        Some(s) => Some(JobState::parse(s).ok_or_else(|| {
            AppError::BadRequest(
                format!("unknown state {s:?}; use queued, running, succeeded, failed or cancelled"),
                Some("state".into()),
            )
        })?),
    };
    let limit = match q.limit.unwrap_or(100) {
        0 => {
            return Err(AppError::BadRequest(
                format!("limit must be 1 to {MAX_LIST_LIMIT}"),
                Some("limit".into()),
            ))
        }
        n => n.min(MAX_LIST_LIMIT),
    };
    let before = crate::paging::parse_cursor(q.cursor.as_deref())
        .map_err(|m| AppError::BadRequest(m, Some("cursor".into())))?;
    let jobs = st.jobs.clone();
    let owner = (!caller.admin).then_some(caller.user);
    let mut page = blocking(move || {
        Ok(jobs.list_page(state, owner.as_deref(), before, limit.saturating_add(1))?)
    })
    .await?;
    let next = (page.len() > limit as usize).then(|| {
        page.truncate(limit as usize);
        crate::paging::next_link(q.state.as_deref(), limit, page.last().map_or(0, |j| j.id))
    });
    let mut resp = Json(JobList {
        jobs: page,
        next: next.clone(),
    })
    .into_response();
    if let Some(v) = next.and_then(|n| HeaderValue::from_str(&format!("<{n}>; rel=\"next\"")).ok())
    {
        resp.headers_mut().insert(header::LINK, v);
    }
    Ok(resp)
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

#[derive(Deserialize)]
struct DeleteQuery {
    /// Cancel a queued or running job first (else such a job is refused, 409).
    #[serde(default)]
    cancel: bool,
}

/// Delete a finished job: its row, its files. 204.
async fn delete_job(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
    Path(id): Path<String>,
    q: Result<Query<DeleteQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q.map_err(|e| AppError::BadRequest(e.body_text(), Some("cancel".into())))?;
    let job = live(&st, &id, &caller).await?;
    let jobs = st.jobs.clone();
    blocking(move || Ok(jobs.delete(job.id, q.cancel)?)).await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// The job, if the caller may see it: in memory when it is (no store access,
/// so status polls stay cheap), else loaded once from the store — after the
/// owner check, so a refused request loads nothing. Another user's job answers
/// the same 404 as a job that does not exist.
pub(crate) async fn live(st: &AppState, id: &str, caller: &Caller) -> ApiResult<Arc<LiveJob>> {
    let id = job_id(id)?;
    let not_found = move || AppError::NotFound(format!("no job {id}"));
    let job = match st.jobs.cached(id) {
        Some(j) => j,
        None => {
            let jobs = st.jobs.clone();
            let caller = caller.clone();
            blocking(move || {
                let row = jobs
                    .store
                    .get(id)
                    .map_err(|e| AppError::Internal(e.to_string()))?;
                match row {
                    Some(r) if caller.may_access(r.owner.as_deref()) => {}
                    _ => return Err(not_found()),
                }
                jobs.live(id)?.ok_or_else(not_found)
            })
            .await?
        }
    };
    if !caller.may_access(job.owner.as_deref()) {
        return Err(not_found());
    }
    Ok(job)
}

async fn preflight(State(st): State<AppState>, headers: HeaderMap) -> Response {
    st.downloads.preflight(&headers)
}

/// Prometheus text. An admin sees every job count; any other caller only the
/// counts of their own jobs (the queue length and step rates are the server's).
async fn metrics(
    State(st): State<AppState>,
    Extension(caller): Extension<Caller>,
) -> ApiResult<Response> {
    let jobs = st.jobs.clone();
    let text = blocking(move || {
        use std::fmt::Write;
        let counts = if caller.admin {
            jobs.store.counts_by_state()
        } else {
            jobs.store.counts_by_state_of(&caller.user)
        };
        let counts = counts.map_err(|e| AppError::Internal(e.to_string()))?;
        let mut s = String::new();
        let scope = if caller.admin { "all users" } else { "the caller's" };
        let _ = writeln!(s, "# HELP rockcut_jobs Jobs by state ({scope}).\n# TYPE rockcut_jobs gauge");
        for (state, n) in counts {
            let _ = writeln!(s, "rockcut_jobs{{state=\"{state}\"}} {n}");
        }
        let _ = writeln!(s, "# HELP rockcut_queue_length Jobs waiting for a worker.\n# TYPE rockcut_queue_length gauge");
        let _ = writeln!(s, "rockcut_queue_length {}", jobs.queue_len());
        let _ = writeln!(s, "# HELP rockcut_steps_per_second Time steps per second of all running jobs.\n# TYPE rockcut_steps_per_second gauge");
        let _ = writeln!(s, "rockcut_steps_per_second {}", jobs.steps_per_s());
        let _ = writeln!(s, "# HELP rockcut_steps_total Time steps computed since the server started.\n# TYPE rockcut_steps_total counter");
        let _ = writeln!(s, "rockcut_steps_total {}", jobs.steps_total.load(std::sync::atomic::Ordering::Relaxed));
        let owner = (!caller.admin).then_some(caller.user.as_str());
        s.push_str(&crate::metrics::render(&jobs.running_rates(owner)));
        Ok(s)
    })
    .await?;
    Ok(([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text).into_response())
}
