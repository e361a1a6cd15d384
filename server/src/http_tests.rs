//! The HTTP conventions through the router: problems (RFC 9457), the job
//! list's cursor, ETags, `Idempotency-Key`, and the route table.
use crate::api::{app, AppState};
use crate::auth::Auth;
use crate::jobs::{Jobs, JobsConfig};
use crate::limits::Limits;
use crate::routes::ROUTES;
use crate::store::Store;
use axum::body::Body;
use axum::http::{header, Method, Request, StatusCode};
use rockcut_proto::JobState;
use serde_json::Value;
use std::sync::Arc;
use tower::ServiceExt;

pub(crate) struct Server {
    router: axum::Router,
    rt: tokio::runtime::Runtime,
}

pub(crate) struct Answer {
    pub status: StatusCode,
    pub headers: axum::http::HeaderMap,
    pub body: Vec<u8>,
}

impl Answer {
    pub fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or(Value::Null)
    }
}

/// A server with auth off over a fresh store holding `finished` failed jobs
/// (nothing for the worker to run).
pub(crate) fn server(name: &str, finished: usize) -> (Server, Arc<Store>) {
    let dir = std::env::temp_dir().join(format!("rockcut-http-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("jobs")).unwrap();
    let store = Arc::new(Store::open(&dir.join("rockcut.sqlite")).unwrap());
    for k in 0..finished {
        let id = store
            .insert(&format!("j{k}"), "generic", 0, "{}", k as f64, "local")
            .unwrap();
        let result = format!("{{\"job\":{id}}}");
        let p = Default::default();
        let st = JobState::Succeeded;
        store
            .finish(id, st, None, Some(&result), &p, 0, 1.0)
            .unwrap();
    }
    let cfg = JobsConfig {
        workers: 1,
        exec: crate::execute::ExecConfig {
            threads: 1,
            checkpoint_every_s: None,
            checkpoint_every_intervals: None,
            limits: None,
            calibrations: None,
        },
        max_crashes: 2,
        retain_s: None,
    };
    let jobs = Jobs::start(store.clone(), dir, cfg).unwrap();
    let router = app(AppState::new(
        jobs,
        Arc::new(Auth::new(false, store.clone())),
        Limits::default(),
        &crate::net::HttpLimits::default(),
        crate::dashboard::CookiePolicy {
            max_age_s: 60,
            secure: false,
        },
    ));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    (Server { router, rt }, store)
}

impl Server {
    pub fn send(&self, method: Method, uri: &str, headers: &[(&str, &str)], body: &str) -> Answer {
        let mut req = Request::builder().method(method).uri(uri);
        for (k, v) in headers {
            req = req.header(*k, *v);
        }
        let req = req.body(Body::from(body.to_string())).unwrap();
        self.rt.block_on(async {
            let resp = self.router.clone().oneshot(req).await.unwrap();
            let (parts, body) = resp.into_parts();
            let body = axum::body::to_bytes(body, 16 << 20).await.unwrap().to_vec();
            Answer {
                status: parts.status,
                headers: parts.headers,
                body,
            }
        })
    }

    pub fn get(&self, uri: &str) -> Answer {
        self.send(Method::GET, uri, &[], "")
    }
}

fn tiny_cut() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/tiny-cut.json"
    ))
    .unwrap()
}

#[test]
fn a_refused_scenario_is_a_problem_naming_its_field() {
    let (s, _) = server("problem", 0);
    let mut v: Value = serde_json::from_str(&tiny_cut()).unwrap();
    v["run"]["typo_s"] = 1.into();
    let a = s.send(Method::POST, "/v1/jobs", &[], &v.to_string());
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(a.headers[header::CONTENT_TYPE], "application/problem+json");
    let p = a.json();
    assert_eq!(p["type"], "tag:rockcut,2026:problem:invalid_scenario");
    assert_eq!(p["title"], "Invalid scenario");
    assert_eq!(p["status"], 422);
    assert_eq!(p["instance"], "/v1/jobs");
    assert_eq!(p["code"], "invalid_scenario");
    assert_eq!(p["field"], "run.typo_s");
    assert!(
        p["detail"].as_str().unwrap().starts_with("run.typo_s"),
        "{p}"
    );
    // axum's own refusals (405) take the same shape.
    let a = s.send(Method::PUT, "/v1/jobs", &[], "");
    assert_eq!(a.status, StatusCode::METHOD_NOT_ALLOWED);
    assert_eq!(a.headers[header::CONTENT_TYPE], "application/problem+json");
    assert_eq!(a.json()["code"], "method_not_allowed");
    assert_eq!(a.json()["status"], 405);
}

#[test]
fn the_job_list_pages_with_a_cursor_and_misses_nothing() {
    let (s, _) = server("pages", 5);
    let mut seen = Vec::new();
    let mut uri = "/v1/jobs?limit=2".to_string();
    let mut pages = 0;
    loop {
        let a = s.get(&uri);
        assert_eq!(a.status, StatusCode::OK, "{uri}");
        let page = a.json();
        let ids: Vec<u64> = page["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_u64().unwrap())
            .collect();
        assert!(ids.len() <= 2);
        seen.extend(ids);
        pages += 1;
        match page["next"].as_str() {
            Some(next) => {
                let link = a.headers[header::LINK].to_str().unwrap();
                assert_eq!(link, format!("<{next}>; rel=\"next\""));
                uri = next.to_string();
            }
            None => {
                assert!(!a.headers.contains_key(header::LINK));
                break;
            }
        }
    }
    assert_eq!(seen, vec![5, 4, 3, 2, 1], "newest first, each once");
    assert_eq!(pages, 3);
    let a = s.get("/v1/jobs?cursor=abc");
    assert_eq!(
        (a.status, a.json()["field"].clone()),
        (StatusCode::BAD_REQUEST, "cursor".into())
    );
    let a = s.get("/v1/jobs?limit=0");
    assert_eq!(a.json()["field"], "limit");
}

#[test]
fn a_result_has_an_etag_and_answers_304_while_it_is_the_same() {
    let (s, _) = server("etag", 2);
    let a = s.get("/v1/jobs/2/result");
    assert_eq!(a.status, StatusCode::OK);
    let tag = a.headers[header::ETAG].to_str().unwrap().to_string();
    assert_ne!(s.get("/v1/jobs/1/result").headers[header::ETAG], tag);
    let again = s.send(
        Method::GET,
        "/v1/jobs/2/result",
        &[("if-none-match", &tag)],
        "",
    );
    assert_eq!(again.status, StatusCode::NOT_MODIFIED);
    assert!(again.body.is_empty());
    assert_eq!(again.headers[header::ETAG], tag.as_str());
    let other = s.send(
        Method::GET,
        "/v1/jobs/2/result",
        &[("if-none-match", "\"old\"")],
        "",
    );
    assert_eq!(other.status, StatusCode::OK);
}

#[test]
fn an_idempotency_key_gives_the_same_job_and_refuses_another_request() {
    let (s, store) = server("idem", 0);
    let body = tiny_cut();
    let key = [("idempotency-key", "retry-me-1")];
    let first = s.send(Method::POST, "/v1/jobs", &key, &body);
    assert_eq!(first.status, StatusCode::CREATED, "{:?}", first.json());
    let again = s.send(Method::POST, "/v1/jobs", &key, &body);
    assert_eq!(again.status, StatusCode::OK);
    assert_eq!(again.json()["id"], first.json()["id"]);
    let mut other: Value = serde_json::from_str(&body).unwrap();
    other["name"] = "another".into();
    let refused = s.send(Method::POST, "/v1/jobs", &key, &other.to_string());
    assert_eq!(refused.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert_eq!(refused.json()["code"], "idempotency_key_reused");
    assert_eq!(refused.json()["field"], "Idempotency-Key");
    assert_eq!(store.list(None, None, 10).unwrap().len(), 1, "one job made");
    let id = first.json()["id"].as_u64().unwrap();
    s.send(Method::POST, &format!("/v1/jobs/{id}/cancel"), &[], "");
}

/// Every route of the table is served (not the fallback's `no such route`)
/// and documented under its operation id; the document has no other path.
#[test]
fn every_route_is_served_and_in_openapi() {
    let (s, _) = server("routes", 1);
    let doc = crate::openapi::document();
    for r in ROUTES {
        let uri = r.path.replace("{id}", "1").replace("{file}", "series.pvd");
        let method = Method::from_bytes(r.method.to_uppercase().as_bytes()).unwrap();
        let a = if r.operation_id == "streamForces" || r.operation_id == "deleteJob" {
            None // streams until the job ends / deletes the fixture's job; built from the table like the rest
        } else {
            Some(s.send(method, &uri, &[("origin", "https://x.example")], ""))
        };
        if let Some(a) = a {
            assert!(
                !(a.status == StatusCode::NOT_FOUND && a.json()["detail"] == "no such route"),
                "{} {uri} is not routed",
                r.method
            );
            assert_ne!(
                a.status,
                StatusCode::METHOD_NOT_ALLOWED,
                "{} {uri}",
                r.method
            );
        }
        let op = &doc["paths"][r.path][r.method];
        assert_eq!(op["operationId"], r.operation_id, "{} {}", r.method, r.path);
        for name in r
            .path
            .split('{')
            .skip(1)
            .filter_map(|p| p.split('}').next())
        {
            let declared = op["parameters"]
                .as_array()
                .is_some_and(|ps| ps.iter().any(|p| p["in"] == "path" && p["name"] == name));
            assert!(
                declared,
                "{} {}: path parameter {name} undeclared",
                r.method, r.path
            );
        }
        assert!(op["responses"].as_object().is_some_and(|m| !m.is_empty()));
    }
    let documented: usize = doc["paths"]
        .as_object()
        .unwrap()
        .values()
        .map(|item| item.as_object().unwrap().len())
        .sum();
    assert_eq!(documented, ROUTES.len());
    let a = s.get("/v1/nothing");
    assert_eq!(a.json()["detail"], "no such route");
}

fn histogram_count(text: &str, labels: &str) -> u64 {
    let key = format!("rockcut_http_request_duration_seconds_count{{{labels}}} ");
    text.lines()
        .find_map(|l| l.strip_prefix(&key))
        .map_or(0, |n| n.parse().unwrap())
}

/// The latency histogram is labelled by the matched route, not the URL, and
/// counts the requests.
#[test]
fn metrics_count_requests_by_matched_route() {
    let (s, _) = server("metrics", 2);
    let labels = "method=\"GET\",route=\"/v1/jobs/{id}\"";
    let before = histogram_count(&String::from_utf8(s.get("/metrics").body).unwrap(), labels);
    s.get("/v1/jobs/1");
    s.get("/v1/jobs/2");
    s.get("/v1/jobs/999");
    let text = String::from_utf8(s.get("/metrics").body).unwrap();
    // At least: other tests of this process share the registry.
    assert!(histogram_count(&text, labels) >= before + 3, "{text}");
    assert!(
        !text.contains("route=\"/v1/jobs/1\""),
        "raw URLs are no labels"
    );
    assert!(text.contains("# TYPE rockcut_http_request_duration_seconds histogram"));
    assert!(text.contains(&format!(
        "rockcut_http_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}}"
    )));
    s.get("/no/such/thing");
    let text = String::from_utf8(s.get("/metrics").body).unwrap();
    assert!(histogram_count(&text, "method=\"GET\",route=\"unmatched\"") >= 1);
}

/// The committed Grafana dashboard asks only for metrics the server exports.
#[test]
fn the_grafana_dashboard_uses_exported_metrics() {
    let (s, _) = server("grafana", 0);
    let text = String::from_utf8(s.get("/metrics").body).unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../deploy/grafana/rockcut-dashboard.json"
    );
    let dash: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut names = Vec::new();
    for panel in dash["panels"].as_array().unwrap() {
        for t in panel["targets"].as_array().unwrap() {
            let expr = t["expr"].as_str().unwrap();
            for part in expr.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_')) {
                if part.starts_with("rockcut_") {
                    names.push(part.to_string());
                }
            }
        }
    }
    assert!(names.len() >= 7, "{names:?}");
    for name in names {
        let base = ["_bucket", "_sum", "_count"]
            .iter()
            .find_map(|s| name.strip_suffix(s))
            .unwrap_or(&name);
        assert!(
            text.contains(&format!("# TYPE {base} ")),
            "the dashboard uses {name}, /metrics has no {base}"
        );
    }
}
