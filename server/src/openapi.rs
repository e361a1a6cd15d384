//! `GET /openapi.json` (OpenAPI 3.1) and the JSON Schema of `Scenario`
//! (`GET /v1/schema/scenario`). Both are written here by hand: the proto types
//! carry no schema derive. A test checks the schema against serde's view of a
//! fully populated scenario, so a field added to `Scenario` and not to the schema fails it.
use serde_json::{json, Map, Value};

pub fn scenario_schema() -> Value {
    serde_json::from_str(include_str!("schemas/scenario.schema.json"))
        .expect("the scenario schema is JSON")
}

fn rewrite_refs(v: &mut Value) {
    match v {
        Value::Object(m) => {
            if let Some(Value::String(r)) = m.get_mut("$ref") {
                if let Some(name) = r.strip_prefix("#/$defs/") {
                    *r = format!("#/components/schemas/{name}");
                }
            }
            m.values_mut().for_each(rewrite_refs);
        }
        Value::Array(a) => a.iter_mut().for_each(rewrite_refs),
        _ => {}
    }
}

fn reference(name: &str) -> Value {
    json!({ "$ref": format!("#/components/schemas/{name}") })
}

fn v3() -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 })
}

fn error_response(desc: &str) -> Value {
    json!({ "description": desc, "content": { "application/json": { "schema": reference("ApiError") } } })
}

fn json_response(desc: &str, schema: &str) -> Value {
    json!({ "description": desc, "content": { "application/json": { "schema": reference(schema) } } })
}

fn id_param() -> Value {
    json!({ "name": "id", "in": "path", "required": true, "schema": { "type": "integer", "minimum": 1 } })
}

fn components() -> Map<String, Value> {
    let mut s = Map::new();
    let mut scenario = scenario_schema();
    let defs = scenario
        .as_object_mut()
        .and_then(|o| o.remove("$defs"))
        .unwrap_or(json!({}));
    if let Some(o) = scenario.as_object_mut() {
        o.remove("$schema");
        o.remove("$id");
    }
    rewrite_refs(&mut scenario);
    s.insert("Scenario".into(), scenario);
    if let Value::Object(defs) = defs {
        for (k, mut v) in defs {
            rewrite_refs(&mut v);
            s.insert(k, v);
        }
    }
    let state = json!({ "type": "string", "enum": ["queued", "running", "succeeded", "failed", "cancelled"] });
    s.insert("JobState".into(), state);
    s.insert("JobProgress".into(), json!({ "type": "object", "properties": {
        "fraction": { "type": "number", "minimum": 0, "maximum": 1 }, "step": { "type": "integer" },
        "total_steps": { "type": "integer" }, "simulated_time_s": { "type": "number" },
        "wall_time_s": { "type": "number" }, "eta_s": { "type": "number" }, "energy_error": { "type": "number" },
        "bonds_broken": { "type": "integer" }, "force_samples": { "type": "integer" }, "snapshots": { "type": "integer" } },
        "required": ["fraction", "step", "total_steps", "simulated_time_s", "wall_time_s", "energy_error", "bonds_broken", "force_samples", "snapshots"] }));
    let link = json!({ "type": "string" });
    s.insert("Job".into(), json!({ "type": "object", "properties": {
        "id": { "type": "integer" }, "name": { "type": "string" }, "kind": { "type": "string" },
        "state": reference("JobState"), "priority": { "type": "integer" },
        "created_unix_s": { "type": "number" }, "started_unix_s": { "type": "number" }, "finished_unix_s": { "type": "number" },
        "progress": reference("JobProgress"), "error": { "type": "string" }, "resumes": { "type": "integer" },
        "links": { "type": "object", "properties": { "self": link, "cancel": link, "forces": link, "forces_csv": link,
            "forces_stream": link, "result": link, "snapshots": link } } },
        "required": ["id", "name", "kind", "state", "priority", "created_unix_s", "progress", "links"] }));
    s.insert("JobList".into(), json!({ "type": "object", "properties": { "jobs": { "type": "array", "items": reference("Job") } }, "required": ["jobs"] }));
    s.insert("ForceSample".into(), json!({ "type": "object", "properties": {
        "time_s": { "type": "number" }, "tool": { "type": "string" }, "force_n": v3(), "torque_nm": v3() },
        "required": ["time_s", "tool", "force_n", "torque_nm"] }));
    s.insert("ForceHistory".into(), json!({ "type": "object", "description": "Also the data of an SSE `forces` event.",
        "properties": { "first": { "type": "integer", "description": "index of samples[0]" },
        "samples": { "type": "array", "items": reference("ForceSample") } }, "required": ["first", "samples"] }));
    s.insert("StreamEnd".into(), json!({ "type": "object", "description": "Data of the final SSE `end` event.",
        "properties": { "state": reference("JobState"), "samples": { "type": "integer" }, "error": { "type": "string" } },
        "required": ["state", "samples"] }));
    s.insert("ToolSummary".into(), json!({ "type": "object", "properties": {
        "name": { "type": "string" }, "mean_force_n": v3(), "peak_force_n": v3(), "mean_torque_nm": v3(),
        "wear_volume_m3": { "type": "number" } } }));
    s.insert("RunSummary".into(), json!({ "type": "object", "properties": {
        "scenario": { "type": "string" }, "steps": { "type": "integer" }, "simulated_time_s": { "type": "number" },
        "wall_time_s": { "type": "number" }, "time_step_s": { "type": "number" }, "particles": { "type": "integer" },
        "bonds_initial": { "type": "integer" }, "bonds_broken": { "type": "integer" },
        "bonds_broken_tension": { "type": "integer" }, "bonds_broken_shear": { "type": "integer" },
        "particles_removed": { "type": "integer" }, "energy_balance_error": { "type": "number" },
        "energy": { "type": "object", "additionalProperties": { "type": "number" } },
        "tools": { "type": "array", "items": reference("ToolSummary") } } }));
    s.insert(
        "ApiError".into(),
        json!({ "type": "object", "properties": { "error": { "type": "object", "properties": {
        "code": { "type": "string" }, "message": { "type": "string" },
        "field": { "type": "string", "description": "JSON path of the offending input" } },
        "required": ["code", "message"] } }, "required": ["error"] }),
    );
    s
}

pub fn document() -> Value {
    let id = id_param();
    json!({
        "openapi": "3.1.0",
        "info": { "title": "rockcut", "version": env!("CARGO_PKG_VERSION"),
                  "description": "Rock-cutting DEM simulations as jobs: submit scenarios, follow forces live, fetch results and snapshots." },
        "paths": {
            "/v1/jobs": {
                "post": { "summary": "Submit a scenario", "operationId": "submitJob",
                    "parameters": [{ "name": "priority", "in": "query", "schema": { "type": "integer", "default": 0 } }],
                    "requestBody": { "required": true, "content": { "application/json": { "schema": reference("Scenario") } } },
                    "responses": { "201": json_response("The queued job", "Job"),
                        "413": error_response("Body too large"), "422": error_response("Invalid scenario; `field` names the JSON path") } },
                "get": { "summary": "List jobs, newest first", "operationId": "listJobs",
                    "parameters": [{ "name": "state", "in": "query", "schema": reference("JobState") },
                                   { "name": "limit", "in": "query", "schema": { "type": "integer", "default": 100 } }],
                    "responses": { "200": json_response("Jobs", "JobList"), "400": error_response("Unknown state") } }
            },
            "/v1/jobs/{id}": { "get": { "summary": "One job", "operationId": "getJob", "parameters": [id],
                "responses": { "200": json_response("The job", "Job"), "404": error_response("No such job") } } },
            "/v1/jobs/{id}/cancel": { "post": { "summary": "Cancel a queued or running job", "operationId": "cancelJob", "parameters": [id],
                "responses": { "200": json_response("The job (a running job stops at its next force sample)", "Job"),
                    "404": error_response("No such job"), "409": error_response("Already finished") } } },
            "/v1/jobs/{id}/forces": { "get": { "summary": "Force history so far", "operationId": "getForces",
                "parameters": [id,
                    { "name": "format", "in": "query", "schema": { "type": "string", "enum": ["json", "csv"], "default": "json" } },
                    { "name": "from", "in": "query", "description": "only samples at or after this simulated time, s", "schema": { "type": "number" } },
                    { "name": "tail", "in": "query", "description": "only the last N samples", "schema": { "type": "integer" } }],
                "responses": { "200": { "description": "Samples", "content": {
                    "application/json": { "schema": reference("ForceHistory") },
                    "text/csv": { "schema": { "type": "string", "description": "time_s,tool,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm" } } } },
                    "404": error_response("No such job") } } },
            "/v1/jobs/{id}/forces/stream": { "get": { "summary": "Force samples as Server-Sent Events", "operationId": "streamForces",
                "description": "Events `forces` (data ForceHistory, id = index of its last sample) and one final `end` (data StreamEnd). Reconnect with Last-Event-ID (or ?after=N) to continue with no gap and no duplicate.",
                "parameters": [id,
                    { "name": "Last-Event-ID", "in": "header", "schema": { "type": "integer" } },
                    { "name": "after", "in": "query", "schema": { "type": "integer" } }],
                "responses": { "200": { "description": "text/event-stream", "content": { "text/event-stream": { "schema": { "type": "string" } } } },
                    "404": error_response("No such job") } } },
            "/v1/jobs/{id}/result": { "get": { "summary": "Result summary", "operationId": "getResult", "parameters": [id],
                "responses": { "200": json_response("Summary", "RunSummary"), "404": error_response("No such job"),
                    "409": error_response("Not finished") } } },
            "/v1/jobs/{id}/snapshots.mcap": { "get": { "summary": "MCAP file of the job (particles, tool poses, forces, checkpoints, metadata)",
                "operationId": "getMcap", "parameters": [id],
                "responses": { "200": { "description": "MCAP", "content": { "application/octet-stream": {} } },
                    "404": error_response("No such job"), "409": error_response("Not finished") } } },
            "/v1/jobs/{id}/snapshots/{k}.vtu": { "get": { "summary": "Snapshot k as VTK XML UnstructuredGrid", "operationId": "getVtu",
                "parameters": [id, { "name": "k", "in": "path", "required": true, "schema": { "type": "integer", "minimum": 0 } }],
                "responses": { "200": { "description": "VTU", "content": { "application/xml": {} } }, "404": error_response("No such snapshot") } } },
            "/v1/schema/scenario": { "get": { "summary": "JSON Schema of Scenario", "operationId": "scenarioSchema",
                "responses": { "200": { "description": "JSON Schema 2020-12", "content": { "application/json": {} } } } } },
            "/openapi.json": { "get": { "summary": "This document", "responses": { "200": { "description": "OpenAPI 3.1" } } } },
            "/healthz": { "get": { "summary": "Liveness", "responses": { "200": { "description": "ok" } } } },
            "/metrics": { "get": { "summary": "Prometheus metrics", "responses": { "200": { "description": "text/plain exposition format" } } } },
            "/": { "get": { "summary": "Dashboard", "responses": { "200": { "description": "HTML" } } } }
        },
        "components": { "schemas": components() }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rockcut_proto::*;

    /// Resolve a schema node: follow `$ref`, pick the `oneOf` branch whose const
    /// tag matches the value (or that is an object).
    fn resolve<'a>(root: &'a Value, node: &'a Value, value: &Value) -> &'a Value {
        if let Some(r) = node.get("$ref").and_then(|r| r.as_str()) {
            let name = r.trim_start_matches("#/$defs/");
            return resolve(root, &root["$defs"][name], value);
        }
        if let Some(branches) = node.get("oneOf").and_then(|b| b.as_array()) {
            for b in branches {
                let b = resolve(root, b, value);
                let tags_match = b
                    .get("properties")
                    .and_then(|p| p.as_object())
                    .is_some_and(|p| {
                        p.iter()
                            .all(|(k, s)| s.get("const").is_none_or(|c| value.get(k) == Some(c)))
                    });
                if b.get("type") == Some(&json!("object")) && value.is_object() && tags_match {
                    return b;
                }
                if value.is_null() && b.get("type") == Some(&json!("null")) {
                    return b;
                }
                if value.is_number() && b.get("type") == Some(&json!("number")) {
                    return b;
                }
            }
            panic!("no oneOf branch fits {value}");
        }
        node
    }

    fn check(root: &Value, node: &Value, value: &Value, path: &str) {
        let node = resolve(root, node, value);
        match value {
            Value::Object(m) => {
                assert_eq!(
                    node["additionalProperties"],
                    json!(false),
                    "{path}: schema must refuse unknown fields"
                );
                for (k, v) in m {
                    let sub = node["properties"]
                        .get(k)
                        .unwrap_or_else(|| panic!("schema lacks {path}.{k}"));
                    check(root, sub, v, &format!("{path}.{k}"));
                }
            }
            Value::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    check(root, &node["items"], v, &format!("{path}[{i}]"));
                }
            }
            _ => {}
        }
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

    #[test]
    fn schema_covers_every_field() {
        let root = scenario_schema();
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
            ToolShape::Stl {
                data_base64: "AA==".into(),
                scale: 1.0,
            },
        ];
        for shape in shapes {
            let v = serde_json::to_value(full_scenario(shape)).unwrap();
            check(&root, &root, &v, "");
        }
        for f in ["version", "scene", "run"] {
            assert!(root["required"].as_array().unwrap().contains(&json!(f)));
        }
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
    }
}
