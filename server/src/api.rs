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

#[derive(Deserialize)]
struct ForcesQuery {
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

async fn forces(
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
struct StreamQuery {
    /// Resume after this sample index (like `Last-Event-ID`).
    after: Option<u64>,
    /// An ensemble's replicate k (0-based) instead of the job's own history.
    replicate: Option<usize>,
}

async fn forces_stream(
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

async fn result(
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

#[derive(Deserialize)]
struct TableQuery {
    format: Option<String>,
}

/// `breaks.csv`, or with `?format=parquet` the same table as Parquet.
async fn breaks_csv(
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

async fn energy_csv(
    st: State<AppState>,
    caller: Extension<Caller>,
    id: Path<String>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    history_csv(st, caller, id, headers, RunFiles::energy_csv).await
}

async fn cutters_csv(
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

/// Serve until SIGINT or SIGTERM, then checkpoint the running jobs and stop.
pub fn serve(args: ServeArgs) -> Result<(), String> {
    std::fs::create_dir_all(args.data.join("jobs"))
        .map_err(|e| format!("{}: {e}", args.data.display()))?;
    // Nodes of a shared store share the data directory: no lock of one server.
    let shared = args.store.as_deref().is_some_and(|u| !u.trim().is_empty());
    let mut data_lock = match shared {
        true => None,
        false => Some(crate::datalock::DataLock::acquire(
            &args.data,
            &args.bind.to_string(),
        )?),
    };
    let store = Store::open_for(&args.data, args.store.as_deref())?;
    let cores = crate::default_threads();
    let workers = if store.is_shared() {
        args.jobs
    } else {
        args.jobs.max(1)
    };
    let cfg = JobsConfig {
        workers,
        exec: crate::execute::ExecConfig {
            threads: args
                .threads_per_job
                .unwrap_or((cores / workers.max(1)).max(1)),
            checkpoint_every_s: Some(args.checkpoint_interval_s).filter(|s| *s > 0.0),
            checkpoint_every_intervals: args.checkpoint_every_samples,
            limits: Some(args.limits.clone()),
            calibrations: Some(crate::calibration::CalibrationStore::in_data_dir(
                &args.data,
            )),
        },
        max_crashes: args.max_job_crashes,
        retain_s: args.retain_days.filter(|d| *d > 0.0).map(|d| d * 86_400.0),
    };
    let auth_on = args.auth == AuthMode::On;
    tracing::info!(
        "auth {} (bind {}); limits: {:?}; {:?}",
        if auth_on {
            "on: every route but /healthz needs a bearer token"
        } else {
            "off: every request acts as the admin `local`"
        },
        args.bind,
        args.limits,
        args.http
    );
    tracing::info!(
        "{workers} concurrent job(s), {} thread(s) each, data in {}",
        cfg.exec.threads,
        args.data.display()
    );
    let store = Arc::new(store);
    let jobs = if store.is_shared() {
        Jobs::start_shared(
            store.clone(),
            args.data.clone(),
            cfg,
            args.node.shared_node(),
        )
    } else {
        Jobs::start(store.clone(), args.data.clone(), cfg)
    }
    .map_err(|e| e.to_string())?;
    // Token lookups get a connection of their own: a worker's write never delays them.
    let auth_store = Store::open_for(&args.data, args.store.as_deref())?;
    let cookie = CookiePolicy {
        max_age_s: args.session_max_age_s,
        secure: args.behind_tls,
    };
    let mut state = AppState::new(
        jobs.clone(),
        Arc::new(Auth::new(auth_on, Arc::new(auth_store))),
        args.limits.clone(),
        &args.http,
        cookie,
    );
    state.downloads = Arc::new(crate::downloads::Downloads::new(&args.downloads));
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
        if let Some(lock) = data_lock.as_mut() {
            lock.note_bind(&addr.to_string())?;
        }
        println!("rockcut-server listening on http://{addr}");
        use std::io::Write;
        let _ = std::io::stdout().flush();
        tokio::select! {
            _ = crate::net::serve(listener, app(state), args.http.clone()) => Ok(()),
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
