//! `GET /openapi.json` (OpenAPI 3.1) and the JSON Schema of `Scenario`
//! (`GET /v1/schema/scenario`). The schemas are derived from the proto types
//! (`schemars`, proto feature `schema`), so a field or scene kind added to the
//! proto shows up here with no edit; the paths of the OpenAPI document come
//! from the route table the router is built from ([`crate::routes`]). Both documents are built once and served as text.
use crate::routes::ROUTES;
use rockcut_proto::{
    ApiError, ForceHistory, ForceSample, Job, JobList, JobProgress, JobState, MeanForceHistory,
    MeanForceSample, RunSummary, Scenario, StreamEnd, ToolSummary, PROBLEM_JSON, SCENARIO_VERSION,
};
use schemars::generate::SchemaSettings;
use schemars::JsonSchema;
use serde_json::{json, Map, Value};
use std::sync::OnceLock;

const SCENARIO_DESCRIPTION: &str = "A rockcut scenario. Every quantity is SI; units are in the field names. Unknown fields are refused.";

/// Pin `version` to the one this build reads (the derive only knows it is a `u32`).
fn pin_version(scenario: &mut Value) {
    if let Some(o) = scenario.as_object_mut() {
        o.entry("description")
            .or_insert_with(|| SCENARIO_DESCRIPTION.into());
    }
    if let Some(v) = scenario
        .pointer_mut("/properties/version")
        .and_then(Value::as_object_mut)
    {
        v.insert("const".into(), SCENARIO_VERSION.into());
    }
}

/// The JSON Schema (2020-12) of `Scenario`, as a request body is read
/// (serde's deserialize view: fields with a default are optional).
pub fn scenario_schema() -> &'static Value {
    static SCHEMA: OnceLock<Value> = OnceLock::new();
    SCHEMA.get_or_init(|| {
        let mut v =
            serde_json::to_value(schemars::schema_for!(Scenario)).expect("a schema is JSON");
        pin_version(&mut v);
        v
    })
}

/// [`scenario_schema`] serialised, for `GET /v1/schema/scenario`.
pub fn scenario_schema_text() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| serde_json::to_string(scenario_schema()).expect("JSON"))
}

/// [`scenario_schema`] as `scenarios/schema.json` holds it (pretty, with a
/// final newline): `rockcut-server schema > scenarios/schema.json`.
pub fn scenario_schema_file() -> String {
    serde_json::to_string_pretty(scenario_schema()).expect("JSON") + "\n"
}

/// [`document`] serialised, for `GET /openapi.json`.
pub fn document_text() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| serde_json::to_string(&document()).expect("JSON"))
}

fn reference(name: &str) -> Value {
    json!({ "$ref": format!("#/components/schemas/{name}") })
}

fn error_response(desc: &str) -> Value {
    json!({ "description": desc, "content": { PROBLEM_JSON: { "schema": reference("ApiError") } } })
}

fn json_response(desc: &str, schema: &str) -> Value {
    json!({ "description": desc, "content": { "application/json": { "schema": reference(schema) } } })
}

/// From a new job to the operations on it (lets API clients and fuzzers follow).
fn job_links() -> Value {
    let mut links = Map::new();
    for op in [
        "getJob",
        "cancelJob",
        "getForces",
        "getResult",
        "getMcap",
        "getVtu",
        "getBreaksCsv",
        "getEnergyCsv",
        "getCuttersCsv",
    ] {
        let mut l = json!({ "operationId": op, "parameters": { "id": "$response.body#/id" } });
        if op == "getVtu" {
            l["parameters"]["file"] = json!("series.pvd");
        }
        links.insert(op.to_string(), l);
    }
    Value::Object(links)
}

fn id_param() -> Value {
    json!({ "name": "id", "in": "path", "required": true, "schema": { "type": "integer", "minimum": 1 } })
}

/// Add `T` and everything it references to `out` under its type name.
fn add<T: JsonSchema>(generator: &mut schemars::SchemaGenerator) {
    // A referenceable type comes back as a `$ref` and lands in the definitions.
    let r = generator.subschema_for::<T>();
    let name = T::schema_name();
    assert_eq!(
        r.get("$ref").and_then(Value::as_str),
        Some(format!("#/components/schemas/{name}").as_str()),
        "{name} is not referenceable"
    );
}

fn merge(out: &mut Map<String, Value>, defs: Map<String, Value>) {
    for (k, v) in defs {
        if let Some(old) = out.get(&k) {
            assert_eq!(old, &v, "two different schemas named {k}");
        }
        out.insert(k, v);
    }
}

/// `components.schemas`: the request body as serde reads it, the responses as
/// serde writes them (so a field that is always written is `required`).
fn components() -> Map<String, Value> {
    let settings = SchemaSettings::draft2020_12().with(|s| {
        s.definitions_path = "/components/schemas".into();
        s.meta_schema = None;
    });
    let mut out = Map::new();

    let mut input = settings.clone().for_deserialize().into_generator();
    add::<Scenario>(&mut input);
    let mut defs = input.take_definitions(true);
    if let Some(s) = defs.get_mut("Scenario") {
        pin_version(s);
    }
    merge(&mut out, defs);

    let mut output = settings.for_serialize().into_generator();
    add::<Job>(&mut output);
    add::<JobList>(&mut output);
    add::<JobState>(&mut output);
    add::<JobProgress>(&mut output);
    add::<ForceSample>(&mut output);
    add::<ForceHistory>(&mut output);
    add::<MeanForceSample>(&mut output);
    add::<MeanForceHistory>(&mut output);
    add::<StreamEnd>(&mut output);
    add::<RunSummary>(&mut output);
    add::<ToolSummary>(&mut output);
    add::<ApiError>(&mut output);
    merge(&mut out, output.take_definitions(true));
    out
}

/// 401 on every route that takes a token (another user's job answers the 404
/// of a job that does not exist), 429/503 where caps apply, and the bearer
/// scheme, which `/healthz` alone does without.
fn secure(doc: &mut Value) {
    let Some(paths) = doc.get_mut("paths").and_then(Value::as_object_mut) else {
        return;
    };
    for (path, item) in paths.iter_mut() {
        let Some(ops) = item.as_object_mut() else {
            continue;
        };
        for op in ops.values_mut() {
            if path == "/healthz" {
                op["security"] = json!([]);
                continue;
            }
            let takes_input = op["parameters"]
                .as_array()
                .is_some_and(|ps| ps.iter().any(|p| p["in"] == "query" || p["in"] == "header"));
            let r = &mut op["responses"];
            if takes_input && r.get("400").is_none() {
                r["400"] = error_response(
                    "A query parameter or header that cannot be read (wrong type or out of range)",
                );
            }
            r["401"] = error_response("No or an unknown API token (servers with auth on)");
            if path.starts_with("/v1/jobs/{id}") && r.get("404").is_none() {
                r["404"] = error_response("No such job, or it belongs to another user");
            }
            if path.ends_with("/forces/stream") {
                r["429"] = error_response(
                    "The user has --max-streams-per-user streams open, or the server --max-streams",
                );
            }
            if path == "/v1/jobs" || path.ends_with("/forces") {
                r["503"] = error_response(
                    "Busy: the request could not be parsed or read within 30 s (--max-parallel-reads)",
                );
            }
        }
    }
    doc["security"] = json!([{ "bearer": [] }]);
    doc["components"]["securitySchemes"] = json!({
        "bearer": { "type": "http", "scheme": "bearer",
            "description": "An API token from `rockcut-server token create`. Needed unless the server runs with `--auth off` (auth is on by default)." }
    });
}

pub fn document() -> Value {
    let mut doc = paths_document();
    secure(&mut doc);
    doc
}

/// The document: its paths from [`ROUTES`], each operation from [`operation`].
fn paths_document() -> Value {
    let mut paths = Map::new();
    for r in ROUTES {
        let mut op = operation(r.operation_id);
        op["operationId"] = r.operation_id.into();
        let item = paths.entry(r.path).or_insert_with(|| json!({}));
        item[r.method] = op;
    }
    json!({
        "openapi": "3.1.0",
        "info": { "title": "rockcut", "version": env!("CARGO_PKG_VERSION"),
                  "description": "Rock-cutting DEM simulations as jobs: submit scenarios, follow forces live, fetch results and snapshots. Errors are RFC 9457 problems (application/problem+json) with `code` and `field` extension members." },
        "paths": paths,
        "components": { "schemas": components() }
    })
}

fn etag_headers() -> Value {
    json!({ "ETag": { "description": "Send it back as If-None-Match to get 304 while it has not changed", "schema": { "type": "string" } } })
}

fn if_none_match() -> Value {
    json!({ "name": "If-None-Match", "in": "header", "description": "An ETag of an earlier answer: 304 while the body is the same", "schema": { "type": "string" } })
}

fn range_param() -> Value {
    json!({ "name": "Range", "in": "header", "description": "One `bytes=` range: 206 with Content-Range, 416 when outside the file", "schema": { "type": "string" } })
}

fn file_param() -> Value {
    json!({ "name": "file", "in": "path", "required": true, "schema": { "type": "string" }, "example": "series.pvd" })
}

fn preflight_op(op: &str) -> Value {
    let params = match op {
        "preflightVtu" => json!([id_param(), file_param()]),
        _ => json!([id_param()]),
    };
    json!({ "summary": "CORS preflight of a download (origins allowed by --cors-origin)", "security": [],
        "parameters": params,
        "responses": { "204": { "description": "Access-Control-Allow-* headers for an allowed origin; none otherwise" } } })
}

/// The description of one operation of [`ROUTES`].
fn operation(op: &str) -> Value {
    match op {
        "submitJob" => submit_op(),
        "listJobs" => list_op(),
        "getJob" | "deleteJob" | "cancelJob" => job_op(op),
        "getForces" | "streamForces" => forces_op(op),
        "getResult" | "getMcap" | "getVtu" => download_op(op),
        "getBreaksCsv" | "getEnergyCsv" | "getCuttersCsv" => history_op(op),
        "preflightMcap" | "preflightVtu" => preflight_op(op),
        "jobPage" | "getForcesDecimated" | "listFrames" | "getFrame" => dashboard_op(op),
        _ => service_op(op),
    }
}

fn submit_op() -> Value {
    json!({ "summary": "Submit a scenario",
        "parameters": [{ "name": "priority", "in": "query", "description": "Above 0 for admins only (403); the queue runs the job of the user with the fewest running jobs first, then by priority, then FIFO",
                "schema": { "type": "integer", "default": 0, "minimum": crate::queue::MIN_PRIORITY, "maximum": crate::queue::MAX_PRIORITY } },
            { "name": "Idempotency-Key", "in": "header", "description": "Retry-safe submission: the same key and request again answer 200 with the job the first one made; the same key with another request is refused (422 idempotency_key_reused). Kept with the job, per user; 1 to 255 characters.",
                "schema": { "type": "string", "maxLength": crate::idempotency::MAX_KEY_BYTES } }],
        "requestBody": { "required": true, "content": { "application/json": { "schema": reference("Scenario") } } },
        "responses": { "201": { "description": "The queued job",
                "content": { "application/json": { "schema": reference("Job") } },
                "links": job_links() },
            "200": { "description": "The job an earlier request with this Idempotency-Key made (nothing new queued)",
                "content": { "application/json": { "schema": reference("Job") } } },
            "413": error_response("Body above --max-body-bytes"),
            "422": error_response("Invalid scenario (code invalid_scenario), over a per-job limit (code limit_exceeded, the message names it), or an Idempotency-Key used for another request (idempotency_key_reused); `field` names the JSON path or header"),
            "403": error_response("A priority above 0 asked by a user who is not an admin"),
            "429": error_response("The user has --max-jobs-per-user queued or running jobs (too_many_jobs), or their jobs' files and this job's estimated output pass --max-disk-bytes-per-user (disk_quota_exceeded)") } })
}

fn list_op() -> Value {
    json!({ "summary": "List jobs, newest first, a page at a time",
        "parameters": [{ "name": "state", "in": "query", "schema": reference("JobState") },
            { "name": "limit", "in": "query", "description": "Jobs per page", "schema": { "type": "integer", "default": 100, "minimum": 1, "maximum": 10000 } },
            { "name": "cursor", "in": "query", "description": "Opaque: from the `next` link of the previous page", "schema": { "type": "string" } }],
        "responses": { "200": { "description": "One page of jobs; `next` (and a `Link: <…>; rel=\"next\"` header) when there are more",
                "headers": { "Link": { "schema": { "type": "string" } } },
                "content": { "application/json": { "schema": reference("JobList") } } },
            "400": error_response("Unknown state, a limit of 0 or a cursor this list did not make") } })
}

fn job_op(op: &str) -> Value {
    let id = id_param();
    match op {
        "getJob" => json!({ "summary": "One job", "parameters": [id],
            "responses": { "200": json_response("The job", "Job"), "404": error_response("No such job") } }),
        "deleteJob" => json!({ "summary": "Delete a finished job and all its files",
            "parameters": [id, { "name": "cancel", "in": "query", "description": "Cancel a queued or running job first (waits up to 10 s for it to stop)",
                "schema": { "type": "boolean", "default": false } }],
            "responses": { "204": { "description": "Deleted" }, "404": error_response("No such job"),
                "409": error_response("The job is queued or running (not_deletable) and cancel is not set") } }),
        _ => json!({ "summary": "Cancel a queued or running job", "parameters": [id],
            "responses": { "200": json_response("The job (a running job stops at its next force sample)", "Job"),
                "404": error_response("No such job"), "409": error_response("Already finished") } }),
    }
}

fn forces_op(op: &str) -> Value {
    let id = id_param();
    match op {
        "getForces" => json!({ "summary": "Force history so far",
            "parameters": [id,
                { "name": "format", "in": "query", "description": "json, csv, or parquet (the CSV's table as a Parquet file: one row group, plain encoding, uncompressed; tool as UTF8, n as INT64, every other column DOUBLE, the same names and values; with ETag and Range like the other downloads). Anything else is 422 naming `format`.",
                    "schema": { "type": "string", "enum": ["json", "csv", "parquet"], "default": "json" } },
                range_param(), if_none_match(),
                { "name": "from", "in": "query", "description": "only samples at or after this simulated time, s", "schema": { "type": "number" } },
                { "name": "tail", "in": "query", "description": "only the last N samples", "schema": { "type": "integer" } },
                { "name": "replicate", "in": "query", "description": "An ensemble job's replicate k (0-based; 400 naming `replicate` when there is none); without it an ensemble's replicate-averaged history", "schema": { "type": "integer", "minimum": 0 } }],
            "description": "An ensemble job's default history is the replicate mean (MeanForceHistory; CSV with the columns n and the 95 % half-widths fx_ci95_n … tz_ci95_nm), over the replicates that have reached each sample while it runs; `from` goes by the longest replicate's times.",
            "responses": { "200": { "description": "Samples", "content": {
                "application/json": { "schema": { "oneOf": [reference("ForceHistory"), reference("MeanForceHistory")] } },
                "text/csv": { "schema": { "type": "string", "description": "time_s,tool,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm (an ensemble's mean adds n,fx_ci95_n,fy_ci95_n,fz_ci95_n,tx_ci95_nm,ty_ci95_nm,tz_ci95_nm)" } },
                crate::parquet_file::CONTENT_TYPE: { "schema": { "type": "string", "format": "binary" } } } },
                "206": { "description": "The range asked for (format=parquet)" },
                "304": { "description": "Not modified (format=parquet)", "headers": etag_headers() },
                "404": error_response("No such job"),
                "422": error_response("An unknown format (code invalid_format, field format)") } }),
        _ => json!({ "summary": "Force samples as Server-Sent Events",
            "description": "Events `forces` (data ForceHistory, id = index of its last sample) and one final `end` (data StreamEnd). Reconnect with Last-Event-ID (or ?after=N) to continue with no gap and no duplicate. An ensemble job's default stream is its replicate mean (data MeanForceHistory): a batch may revise samples sent before (another replicate reached them; keep the newest value of each index), its id is `r` and the replicates' sample counts joined by `.` (a reconnect with it gets exactly what changed), and the client drops samples past the `end` event's `samples`.",
            "parameters": [id,
                { "name": "Last-Event-ID", "in": "header", "schema": { "type": "string" }, "description": "A sample index, or an ensemble mean stream's event id" },
                { "name": "after", "in": "query", "schema": { "type": "integer" } },
                { "name": "replicate", "in": "query", "description": "An ensemble job's replicate k (0-based; 400 naming `replicate` when there is none); without it an ensemble's replicate-averaged history", "schema": { "type": "integer", "minimum": 0 } }],
            "responses": { "200": { "description": "text/event-stream", "content": { "text/event-stream": { "schema": { "type": "string" } } } },
                "404": error_response("No such job") } }),
    }
}

fn download_op(op: &str) -> Value {
    let id = id_param();
    let not_modified = json!({ "description": "Not modified (If-None-Match named the current ETag)", "headers": etag_headers() });
    match op {
        "getResult" => json!({ "summary": "Result summary", "parameters": [id, if_none_match()],
            "responses": { "200": { "description": "Summary", "headers": etag_headers(),
                    "content": { "application/json": { "schema": reference("RunSummary") } } },
                "304": not_modified, "404": error_response("No such job"), "409": error_response("Not finished") } }),
        "getMcap" => {
            json!({ "summary": "MCAP file of the job (particles, tool poses, forces, checkpoints, metadata)",
            "parameters": [id, range_param(), if_none_match()],
            "responses": { "200": { "description": "MCAP", "headers": etag_headers(), "content": { "application/octet-stream": {} } },
                "206": { "description": "The range asked for" }, "304": not_modified,
                "404": error_response("No such job"), "409": error_response("Not finished"),
                "416": error_response("Range outside the file") } })
        }
        _ => {
            json!({ "summary": "A VTK file of the job: K.vtu (snapshot K), series.pvd, particles_NNNN.vtu, fem_NNNN.vtu or tools_NNNN.vtp",
            "parameters": [id, file_param(), range_param(), if_none_match()],
            "responses": { "200": { "description": "VTK XML", "headers": etag_headers(), "content": { "application/xml": {} } },
                "206": { "description": "The range asked for" }, "304": not_modified,
                "404": error_response("No such snapshot file"), "416": error_response("Range outside the file") } })
        }
    }
}

fn history_op(op: &str) -> Value {
    let (summary, columns) = match op {
        "getBreaksCsv" => (
            "Every bond break of the job (written when it ends): time, position, mode (tension, shear, removed), the two particles, released strain energy; ?format=parquet: the same table as Parquet (mode UTF8, particle_i/j INT64, the rest DOUBLE)",
            crate::exports::BREAKS_CSV_HEADER,
        ),
        "getCuttersCsv" => (
            "Rolling cutters' loads at every force interval so far: per tool and cutter (0-based) the interval means of the normal (out of the rock), rolling (against the travel) and side (along the axle) force in the cutter's frame, N, and of its spin about the axle, rad/s. Only scenes with rolling cutters have it (409 otherwise)",
            crate::exports::CUTTERS_CSV_HEADER,
        ),
        _ => (
            "The energy terms at every force interval so far (J), as of each interval's last energy check",
            crate::exports::ENERGY_CSV_HEADER,
        ),
    };
    let mut params = vec![id_param(), range_param(), if_none_match()];
    let mut content =
        json!({ "text/csv": { "schema": { "type": "string", "description": columns.trim() } } });
    let mut doc = json!({ "summary": summary,
        "responses": { "200": { "description": "CSV", "headers": etag_headers() },
            "206": { "description": "The range asked for" },
            "304": { "description": "Not modified", "headers": etag_headers() },
            "404": error_response("No such job"), "409": error_response("Not written yet (breaks.csv: the job has not ended; cutters.csv: the scene has no rolling cutters)") } });
    if op == "getBreaksCsv" {
        params.push(json!({ "name": "format", "in": "query", "description": "csv or parquet; anything else is 422 naming `format`",
            "schema": { "type": "string", "enum": ["csv", "parquet"], "default": "csv" } }));
        content[crate::parquet_file::CONTENT_TYPE] =
            json!({ "schema": { "type": "string", "format": "binary" } });
        doc["responses"]["422"] =
            error_response("An unknown format (code invalid_format, field format)");
    }
    doc["parameters"] = Value::Array(params);
    doc["responses"]["200"]["content"] = content;
    doc
}

/// The job page and the routes its plots and 3D view read.
fn dashboard_op(op: &str) -> Value {
    let id = id_param();
    match op {
        "jobPage" => {
            json!({ "summary": "The dashboard page of one job (HTML; takes ?token= or the session cookie too)", "parameters": [id],
            "responses": { "200": { "description": "HTML", "content": { "text/html": {} } }, "404": error_response("Not a job id") } })
        }
        "getForcesDecimated" => {
            json!({ "summary": "The force history cut down for a plot: per tool and bucket of samples, those holding a component's minimum or maximum",
            "parameters": [id, { "name": "max_points", "in": "query", "description": "Samples per tool at most",
                "schema": { "type": "integer", "default": 4000, "minimum": 6, "maximum": crate::dashboard::MAX_DECIMATED_POINTS } }],
            "responses": { "200": { "description": "{ total, samples } (an ensemble's: mean samples with their band, MeanForceSample)", "content": { "application/json": {} } },
                "400": error_response("max_points out of range"), "404": error_response("No such job") } })
        }
        "listFrames" => {
            json!({ "summary": "The snapshots readable so far (index, simulated time s, VTK file names)", "parameters": [id],
            "responses": { "200": { "description": "{ frames: [...] }", "content": { "application/json": {} } }, "404": error_response("No such job") } })
        }
        _ => {
            json!({ "summary": "One snapshot as flat arrays for the 3D view (positions m, radius m, damage, speed m/s, displacement m) and the tool surfaces",
            "parameters": [id, { "name": "k", "in": "path", "required": true, "schema": { "type": "integer", "minimum": 0 } },
                { "name": "fields", "in": "query", "description": "Comma-separated: radius, damage, speed, displacement", "schema": { "type": "string" } }],
            "responses": { "200": { "description": "The snapshot", "content": { "application/json": {} } },
                "400": error_response("An unknown field, or a snapshot above the particle cap (use the MCAP or VTK downloads)"),
                "404": error_response("No such job or snapshot") } })
        }
    }
}

/// The routes about the service rather than a job.
fn service_op(op: &str) -> Value {
    let ok = |summary: &str, desc: &str, kind: &str| json!({ "summary": summary, "responses": { "200": { "description": desc, "content": { kind: {} } } } });
    match op {
        "scenarioSchema" => ok(
            "JSON Schema of Scenario",
            "JSON Schema 2020-12",
            "application/json",
        ),
        "openapi" => ok("This document", "OpenAPI 3.1", "application/json"),
        "healthz" => ok("Liveness", "ok", "application/json"),
        "metrics" => ok(
            "Prometheus metrics",
            "Prometheus text exposition format 0.0.4",
            "text/plain",
        ),
        "dashboard" => ok("Dashboard", "HTML", "text/html"),
        other => panic!("operation {other} has no description"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_committed_schema_is_the_generated_one() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/schema.json");
        let committed = std::fs::read_to_string(path).unwrap();
        assert!(
            committed == scenario_schema_file(),
            "scenarios/schema.json is stale: rockcut-server schema > scenarios/schema.json"
        );
        // The served text is the same document.
        let served: Value = serde_json::from_str(scenario_schema_text()).unwrap();
        assert_eq!(served, serde_json::from_str::<Value>(&committed).unwrap());
    }

    #[test]
    fn a_schema_key_is_accepted_and_only_that_one() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/tiny-cut.json");
        let mut v: Value = serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap();
        v["$schema"] = "./schema.json".into();
        let bytes = serde_json::to_vec(&v).unwrap();
        let with = crate::input::parse_scenario(&bytes).unwrap();
        v.as_object_mut().unwrap().remove("$schema");
        let without = crate::input::parse_scenario(&serde_json::to_vec(&v).unwrap()).unwrap();
        assert_eq!(with, without);
        assert!(scenario_schema()["properties"]["$schema"].is_object());
        v["$schemas"] = "./schema.json".into();
        let e = crate::input::parse_scenario(&serde_json::to_vec(&v).unwrap()).unwrap_err();
        assert!(e.to_string().contains("$schemas"), "{e}");
    }

    use super::*;
    use rockcut_proto::*;
    use std::path::PathBuf;

    fn examples() -> Vec<(String, Value)> {
        let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let mut out: Vec<(String, Value)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            // The schema itself lives beside the examples.
            .filter(|p| !p.ends_with("schema.json"))
            .map(|p| {
                let text = std::fs::read_to_string(&p).unwrap();
                (
                    p.display().to_string(),
                    serde_json::from_str(&text).unwrap(),
                )
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    fn validator(schema: &Value) -> jsonschema::Validator {
        jsonschema::draft202012::new(schema).expect("the schema compiles")
    }

    fn errors(v: &jsonschema::Validator, value: &Value) -> Vec<String> {
        v.iter_errors(value)
            .map(|e| format!("{}: {e}", e.instance_path()))
            .collect()
    }

    /// The served schema and the `Scenario` component of the OpenAPI document.
    fn validators() -> Vec<(&'static str, jsonschema::Validator)> {
        let doc = document();
        let via_openapi = json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$ref": "#/components/schemas/Scenario",
            "components": doc["components"],
        });
        vec![
            ("served schema", validator(scenario_schema())),
            ("openapi component", validator(&via_openapi)),
        ]
    }

    /// Valid per schema exactly when serde reads it (validate.rs range checks aside).
    fn assert_valid(v: &(&str, jsonschema::Validator), name: &str, value: &Value) {
        serde_json::from_value::<Scenario>(value.clone())
            .unwrap_or_else(|e| panic!("{name}: serde refuses it: {e}"));
        let errs = errors(&v.1, value);
        assert!(errs.is_empty(), "{name} against the {}: {errs:#?}", v.0);
    }

    fn assert_invalid(v: &(&str, jsonschema::Validator), name: &str, value: &Value) {
        assert!(
            serde_json::from_value::<Scenario>(value.clone()).is_err(),
            "{name}: serde reads it"
        );
        assert!(!v.1.is_valid(value), "{name}: the {} accepts it", v.0);
    }

    fn full_scenario(shape: ToolShape) -> Scenario {
        let mut s: Scenario =
            serde_json::from_str(include_str!("../../scenarios/small-cut.json")).unwrap();
        let Scene::Generic(g) = &mut s.scene else {
            panic!("the example is a generic scene")
        };
        g.domain = Some(BoxSpec {
            min_m: [-1.0; 3],
            max_m: [1.0; 3],
        });
        g.rock.region = RegionSpec::Cylinder {
            base_m: [0.0; 3],
            axis: [0.0, 0.0, 1.0],
            radius_m: 0.01,
            length_m: 0.02,
        };
        g.tools[0].shape = shape;
        s.run.time_step.fixed_s = Some(1e-8);
        s
    }

    /// A lab-test scenario (no example file has one) on the rock of `base`.
    fn lab_scenarios(base: &Value) -> Vec<Value> {
        let rock = base["scene"]["rock"].clone();
        let mut macro_rock = rock.clone();
        macro_rock["model"] = json!({ "from": "macro", "young_modulus_pa": 69e9, "poisson_ratio": 0.26,
            "ucs_pa": 200e6, "tensile_strength_pa": 9e6, "match_strength": "tensile", "friction": 0.5 });
        let ucs = json!({ "kind": "ucs", "rock": rock, "specimen_radius_m": 0.01, "specimen_height_m": 0.04,
            "strain_rate_per_s": 0.1, "max_strain": 0.01, "damping": { "local": 0.1 } });
        let brazilian = json!({ "kind": "brazilian", "rock": macro_rock, "disc_radius_m": 0.01,
            "thickness_m": 0.01, "platen_speed_m_s": 0.01, "max_displacement_m": 1e-4 });
        [ucs, brazilian]
            .into_iter()
            .map(|scene| {
                let mut s = base.clone();
                s["scene"] = scene;
                s
            })
            .collect()
    }

    #[test]
    fn schema_covers_every_field() {
        let root = scenario_schema();
        assert_eq!(root["title"], "Scenario");
        for f in ["version", "scene", "run"] {
            assert!(root["required"].as_array().unwrap().contains(&json!(f)));
        }
        let kinds: Vec<&str> = root["$defs"]["Scene"]["oneOf"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| b["properties"]["kind"]["const"].as_str().unwrap())
            .collect();
        assert_eq!(
            kinds,
            [
                "generic",
                "linear_cutting",
                "tbm",
                "pick_cutting",
                "ucs",
                "brazilian",
                "scb"
            ]
        );

        let examples = examples();
        let found: Vec<&str> = examples
            .iter()
            .map(|(_, v)| v["scene"]["kind"].as_str().unwrap())
            .collect();
        for k in ["generic", "linear_cutting", "pick_cutting", "tbm"] {
            assert!(found.contains(&k), "no example of {k} in scenarios/");
        }
        let tbm = &examples
            .iter()
            .find(|(_, v)| v["scene"]["kind"] == "tbm")
            .unwrap()
            .1;
        let shapes = [
            ToolShape::Box {
                half_extents_m: [1.0; 3],
            },
            ToolShape::Cylinder {
                radius_m: 1.0,
                length_m: 1.0,
                segments: 8,
            },
            ToolShape::DiscCutter {
                radius_m: 1.0,
                tip_width_m: 0.1,
                flank_half_angle_rad: 0.2,
                hub_radius_m: 0.5,
                segments: 8,
            },
            ToolShape::Cone {
                half_angle_rad: 0.5,
                height_m: 1.0,
                segments: 8,
            },
            ToolShape::Plane {
                normal: [0.0, 0.0, 1.0],
                half_extent_m: 1.0,
            },
            ToolShape::Stl {
                data_base64: "AA==".into(),
                scale: 1.0,
            },
        ];

        for v in validators() {
            for (name, value) in &examples {
                assert_valid(&v, name, value);
                // Written back by serde, every defaulted field spelled out.
                let full = serde_json::to_value(
                    serde_json::from_value::<Scenario>(value.clone()).unwrap(),
                )
                .unwrap();
                assert_valid(&v, &format!("{name} (round trip)"), &full);
            }
            for shape in shapes.clone() {
                let value = serde_json::to_value(full_scenario(shape)).unwrap();
                assert_valid(&v, "full generic scenario", &value);
            }
            for value in lab_scenarios(tbm) {
                let kind = value["scene"]["kind"].as_str().unwrap().to_string();
                assert_valid(&v, &kind, &value);
            }
        }
    }

    #[test]
    fn schema_refuses_unknown_fields_and_kinds() {
        for v in validators() {
            for (name, value) in examples() {
                let mut bad = value.clone();
                bad["colour"] = json!("red");
                assert_invalid(&v, &format!("{name} + top-level field"), &bad);

                let mut bad = value.clone();
                bad["scene"]["speed_km_h"] = json!(3.0);
                assert_invalid(&v, &format!("{name} + scene field"), &bad);

                let mut bad = value.clone();
                bad["scene"]["rock"]["colour"] = json!("grey");
                assert_invalid(&v, &format!("{name} + rock field"), &bad);

                let mut bad = value.clone();
                bad["run"]["time_step"] = json!({ "safety_factr": 0.5 });
                assert_invalid(&v, &format!("{name} + misspelt run field"), &bad);

                let mut bad = value.clone();
                bad["scene"]["kind"] = json!("drilling");
                assert_invalid(&v, &format!("{name} with an unknown kind"), &bad);

                let mut bad = value.clone();
                bad["scene"].as_object_mut().unwrap().remove("kind");
                assert_invalid(&v, &format!("{name} without a kind"), &bad);

                let other = if value["scene"]["kind"] == "tbm" {
                    "linear_cutting"
                } else {
                    "tbm"
                };
                let mut bad = value.clone();
                bad["scene"]["kind"] = json!(other);
                assert_invalid(&v, &format!("{name} as kind {other}"), &bad);

                let mut bad = value.clone();
                bad.as_object_mut().unwrap().remove("run");
                assert_invalid(&v, &format!("{name} without run"), &bad);
            }
        }
    }

    #[test]
    fn served_text_is_the_schema() {
        let parsed: Value = serde_json::from_str(scenario_schema_text()).unwrap();
        assert_eq!(&parsed, scenario_schema());
        let doc: Value = serde_json::from_str(document_text()).unwrap();
        assert_eq!(doc, document());
        assert_eq!(
            scenario_schema()["properties"]["version"]["const"],
            json!(SCENARIO_VERSION)
        );
    }

    /// What the server writes fits the response components.
    #[test]
    fn responses_fit_their_components() {
        let doc = document();
        let fits = |name: &str, value: Value| {
            let schema = json!({ "$ref": format!("#/components/schemas/{name}"), "components": doc["components"] });
            let v = validator(&schema);
            let errs = errors(&v, &value);
            assert!(errs.is_empty(), "{name}: {errs:#?}");
        };
        let job = Job {
            id: 7,
            name: "cut".into(),
            kind: "tbm".into(),
            state: JobState::Running,
            phase: Some(rockcut_proto::JobPhase::Calibrating),
            calibration: Some(rockcut_proto::CalibrationProgress {
                lab_tests: 2,
                max_lab_tests: 13,
                wall_time_s: 4.5,
            }),
            priority: -1,
            created_unix_s: 1.5e9,
            started_unix_s: Some(1.5e9),
            finished_unix_s: None,
            progress: JobProgress {
                eta_s: Some(3.0),
                ..Default::default()
            },
            error: None,
            resumes: 0,
            attempts: 1,
            resumed_from_step: Some(10),
            owner: Some("ada".into()),
            ensemble: None,
            links: JobLinks::for_id(7),
        };
        fits("Job", serde_json::to_value(&job).unwrap());
        fits(
            "JobList",
            serde_json::to_value(JobList {
                jobs: vec![job.clone()],
                next: Some("/v1/jobs?cursor=7&limit=1".into()),
            })
            .unwrap(),
        );
        let mut summary = RunSummary {
            tools: vec![ToolSummary {
                natural: Some(NaturalLoads::default()),
                ..Default::default()
            }],
            lab_test: Some(LabTestResult::default()),
            ..Default::default()
        };
        summary.scene_outputs.insert("time_scaling".into(), 2.0);
        fits("RunSummary", serde_json::to_value(summary).unwrap());
        let err = ApiError::new(404, "not_found", "no job 3", Some("id".into()))
            .with_instance("/v1/jobs/3");
        fits("ApiError", serde_json::to_value(err).unwrap());
        fits(
            "ApiError",
            serde_json::to_value(ApiError::new(400, "x", "y", None)).unwrap(),
        );
        let end = StreamEnd {
            state: JobState::Failed,
            samples: 3,
            error: Some("boom".into()),
        };
        fits("StreamEnd", serde_json::to_value(end).unwrap());
    }

    #[test]
    fn openapi_refs_resolve() {
        let doc = document();
        let text = doc.to_string();
        for part in text.split("\"$ref\":\"").skip(1) {
            let r = part.split('"').next().unwrap();
            let name = r
                .strip_prefix("#/components/schemas/")
                .unwrap_or_else(|| panic!("foreign ref {r}"));
            assert!(
                doc["components"]["schemas"].get(name).is_some(),
                "dangling ref {r}"
            );
        }
        assert!(doc["paths"]["/v1/jobs/{id}/forces/stream"]["get"].is_object());
        for name in [
            "Scenario",
            "Scene",
            "Job",
            "JobList",
            "JobState",
            "ForceHistory",
            "ForceSample",
            "MeanForceHistory",
            "MeanForceSample",
            "StreamEnd",
            "RunSummary",
            "ApiError",
        ] {
            assert!(
                doc["components"]["schemas"].get(name).is_some(),
                "no component {name}"
            );
        }
    }
}
