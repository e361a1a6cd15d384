//! The one table of the API's routes: [`crate::api::app`] builds the router
//! from it (each operation id names its handler) and [`crate::openapi`]
//! builds the document's paths from it (each operation id names its
//! description), so a route cannot be served without being documented.

/// One method on one path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RouteDoc {
    /// Lower case, as OpenAPI writes it: `get`, `post`, `delete`, `options`.
    pub method: &'static str,
    /// axum's syntax, which is OpenAPI's too: `/v1/jobs/{id}`.
    pub path: &'static str,
    pub operation_id: &'static str,
}

const fn r(method: &'static str, path: &'static str, operation_id: &'static str) -> RouteDoc {
    RouteDoc {
        method,
        path,
        operation_id,
    }
}

pub const ROUTES: &[RouteDoc] = &[
    r("get", "/", "dashboard"),
    r("get", "/jobs/{id}", "jobPage"),
    r("get", "/healthz", "healthz"),
    r("get", "/metrics", "metrics"),
    r("get", "/openapi.json", "openapi"),
    r("get", "/v1/schema/scenario", "scenarioSchema"),
    r("post", "/v1/jobs", "submitJob"),
    r("get", "/v1/jobs", "listJobs"),
    r("get", "/v1/jobs/{id}", "getJob"),
    r("delete", "/v1/jobs/{id}", "deleteJob"),
    r("post", "/v1/jobs/{id}/cancel", "cancelJob"),
    r("get", "/v1/jobs/{id}/forces", "getForces"),
    r("get", "/v1/jobs/{id}/forces/stream", "streamForces"),
    r(
        "get",
        "/v1/jobs/{id}/forces/decimated",
        "getForcesDecimated",
    ),
    r("get", "/v1/jobs/{id}/frames", "listFrames"),
    r("get", "/v1/jobs/{id}/frames/{k}", "getFrame"),
    r("get", "/v1/jobs/{id}/result", "getResult"),
    r("get", "/v1/jobs/{id}/breaks.csv", "getBreaksCsv"),
    r("get", "/v1/jobs/{id}/cutters.csv", "getCuttersCsv"),
    r("get", "/v1/jobs/{id}/energy.csv", "getEnergyCsv"),
    r("get", "/v1/jobs/{id}/snapshots.mcap", "getMcap"),
    r("options", "/v1/jobs/{id}/snapshots.mcap", "preflightMcap"),
    r("get", "/v1/jobs/{id}/snapshots/{file}", "getVtu"),
    r("options", "/v1/jobs/{id}/snapshots/{file}", "preflightVtu"),
];

/// The paths of [`ROUTES`], each once, in table order.
pub fn paths() -> Vec<&'static str> {
    let mut out: Vec<&str> = Vec::new();
    for r in ROUTES {
        if !out.contains(&r.path) {
            out.push(r.path);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn operation_ids_and_method_paths_are_unique() {
        for (i, a) in ROUTES.iter().enumerate() {
            for b in &ROUTES[i + 1..] {
                assert_ne!(a.operation_id, b.operation_id);
                assert!((a.method, a.path) != (b.method, b.path), "{a:?} twice");
            }
        }
        assert_eq!(paths().len(), 20);
    }
}
