//! The table downloads of a real (tiny) job through the router: forces and
//! breaks as Parquet equal to their CSV value for value, and a rolling
//! cutter's loads in `cutters.csv`, the MCAP's `/cutters` and the SSE stream.
use crate::http_tests::{server, Answer, Server};
use crate::parquet_file::tests::assert_same_table;
use axum::http::{header, Method, StatusCode};
use rockcut_proto::{CutterSample, ForceBatch};
use serde_json::Value;

fn scenario(name: &str) -> String {
    let path = format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(path).unwrap()
}

/// Submit `body` and wait for the job to succeed; its id.
fn run_job(s: &Server, body: &str) -> u64 {
    let a = s.send(Method::POST, "/v1/jobs", &[], body);
    assert_eq!(a.status, StatusCode::CREATED, "{:?}", a.json());
    let id = a.json()["id"].as_u64().unwrap();
    let t0 = std::time::Instant::now();
    loop {
        let job = s.get(&format!("/v1/jobs/{id}")).json();
        match job["state"].as_str() {
            Some("succeeded") => return id,
            Some("failed" | "cancelled") => panic!("job {id}: {job}"),
            _ => {}
        }
        assert!(t0.elapsed().as_secs() < 300, "job {id} never ended");
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

fn text(a: &Answer) -> String {
    assert_eq!(
        a.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    String::from_utf8(a.body.clone()).unwrap()
}

fn assert_parquet(a: &Answer) {
    assert_eq!(
        a.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&a.body)
    );
    assert_eq!(
        a.headers[header::CONTENT_TYPE],
        crate::parquet_file::CONTENT_TYPE
    );
    assert_eq!(&a.body[..4], b"PAR1");
}

/// ETag → 304, and a Range → 206 with the file's bytes.
fn assert_etag_and_range(s: &Server, uri: &str, whole: &[u8]) {
    let tag = s.get(uri).headers[header::ETAG]
        .to_str()
        .unwrap()
        .to_string();
    let again = s.send(Method::GET, uri, &[("if-none-match", &tag)], "");
    assert_eq!(again.status, StatusCode::NOT_MODIFIED, "{uri}");
    let part = s.send(Method::GET, uri, &[("range", "bytes=4-11")], "");
    assert_eq!(part.status, StatusCode::PARTIAL_CONTENT, "{uri}");
    assert_eq!(part.body, whole[4..12]);
}

fn assert_format_refused(s: &Server, uri: &str) {
    let a = s.get(uri);
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY, "{uri}");
    assert_eq!(
        a.headers[header::CONTENT_TYPE],
        rockcut_proto::PROBLEM_JSON,
        "{uri}"
    );
    assert_eq!(a.json()["field"], "format", "{uri}");
    assert_eq!(a.json()["code"], "invalid_format", "{uri}");
}

#[test]
fn forces_and_breaks_as_parquet_hold_the_csv_values() {
    let (s, _) = server("parquet", 0);
    let id = run_job(&s, &scenario("tiny-cut.json"));
    let base = format!("/v1/jobs/{id}");
    let forces = text(&s.get(&format!("{base}/forces?format=csv")));
    let pq = s.get(&format!("{base}/forces?format=parquet"));
    assert_parquet(&pq);
    assert!(forces.lines().count() > 10, "{forces}");
    assert_same_table(&forces, pq.body.clone());
    assert_etag_and_range(&s, &format!("{base}/forces?format=parquet"), &pq.body);
    // `from`/`tail` choose the same rows in both.
    let tail = text(&s.get(&format!("{base}/forces?format=csv&tail=3")));
    let tail_pq = s.get(&format!("{base}/forces?format=parquet&tail=3"));
    assert_same_table(&tail, tail_pq.body);

    let breaks = text(&s.get(&format!("{base}/breaks.csv")));
    assert!(breaks.lines().count() > 1, "the cut breaks bonds");
    let pq = s.get(&format!("{base}/breaks.csv?format=parquet"));
    assert_parquet(&pq);
    assert_same_table(&breaks, pq.body.clone());
    assert_etag_and_range(&s, &format!("{base}/breaks.csv?format=parquet"), &pq.body);

    assert_format_refused(&s, &format!("{base}/forces?format=xlsx"));
    assert_format_refused(&s, &format!("{base}/breaks.csv?format=json"));
    // A scene without rolling cutters has no cutters.csv.
    assert_eq!(
        s.get(&format!("{base}/cutters.csv")).status,
        StatusCode::CONFLICT
    );
}

/// The SSE events of a finished job's stream: (event, id, data).
fn events(body: &str) -> Vec<(String, Option<String>, String)> {
    body.split("\n\n")
        .filter_map(|block| {
            let (mut event, mut id, mut data) = (None, None, String::new());
            for line in block.lines() {
                if let Some(v) = line.strip_prefix("event:") {
                    event = Some(v.trim().to_string());
                } else if let Some(v) = line.strip_prefix("id:") {
                    id = Some(v.trim().to_string());
                } else if let Some(v) = line.strip_prefix("data:") {
                    data.push_str(v.trim_start());
                }
            }
            event.map(|e| (e, id, data))
        })
        .collect()
}

/// The cutter samples of a stream, checking each came after the `forces`
/// event holding its time.
fn streamed_cutters(body: &str) -> (Vec<CutterSample>, Vec<(u64, f64)>) {
    let (mut cutters, mut forces_ids) = (Vec::new(), Vec::new());
    let mut forces_upto = f64::NEG_INFINITY;
    for (event, id, data) in events(body) {
        match event.as_str() {
            "forces" => {
                let b: ForceBatch = serde_json::from_str(&data).unwrap();
                forces_upto = b.samples.last().unwrap().time_s;
                forces_ids.push((id.unwrap().parse().unwrap(), forces_upto));
            }
            "cutters" => {
                assert!(id.is_none(), "cutters events leave Last-Event-ID alone");
                let v: Value = serde_json::from_str(&data).unwrap();
                let batch: Vec<CutterSample> =
                    serde_json::from_value(v["samples"].clone()).unwrap();
                for c in &batch {
                    assert!(c.time_s <= forces_upto, "cutters before their forces");
                }
                cutters.extend(batch);
            }
            _ => {}
        }
    }
    (cutters, forces_ids)
}

#[test]
fn rolling_cutter_loads_reach_csv_mcap_and_stream() {
    let (s, _) = server("cutters", 0);
    let id = run_job(&s, &scenario("tiny-rolling-cut.json"));
    let base = format!("/v1/jobs/{id}");
    let csv = text(&s.get(&format!("{base}/cutters.csv")));
    assert!(csv.starts_with(crate::exports::CUTTERS_CSV_HEADER));
    let rows = crate::exports::parse_cutters_csv(
        csv.strip_prefix(crate::exports::CUTTERS_CSV_HEADER)
            .unwrap(),
    )
    .unwrap();
    let forces = text(&s.get(&format!("{base}/forces?format=csv")));
    let force_times: Vec<f64> = forces
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect();
    let row_times: Vec<f64> = rows.iter().map(|r| r.time_s).collect();
    assert_eq!(row_times, force_times, "one cutter row per force interval");
    assert!(rows.iter().all(|r| r.tool == "cutter" && r.cutter == 0));
    let result = s.get(&format!("{base}/result")).json();
    let mean_spin = result["scene_outputs"]["cutter_cutter0_mean_spin_rad_s"]
        .as_f64()
        .unwrap();
    assert!(mean_spin.abs() > 0.0 && rows[1].spin_rad_s.signum() == mean_spin.signum());

    // The MCAP's `/cutters`: a message per interval holding the same values.
    let mcap = s.get(&format!("{base}/snapshots.mcap"));
    let path = std::env::temp_dir().join(format!("rockcut-cutters-{}.mcap", std::process::id()));
    std::fs::write(&path, &mcap.body).unwrap();
    let messages: Vec<Value> = crate::snapshots::read_messages(&path)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == crate::exports::TOPIC_CUTTERS)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    let _ = std::fs::remove_file(&path);
    assert_eq!(messages.len(), rows.len());
    for (m, r) in messages.iter().zip(&rows) {
        assert_eq!(m["time_s"].as_f64(), Some(r.time_s));
        let c: CutterSample =
            serde_json::from_value(json_with_time(&m["cutters"][0], r.time_s)).unwrap();
        assert_eq!(&c, r);
    }

    // The stream: the forces events as before, the cutter rows as `cutters` events.
    let body = text(&s.get(&format!("{base}/forces/stream")));
    let (streamed, ids) = streamed_cutters(&body);
    assert_eq!(streamed, rows);
    assert_eq!(ids.last().unwrap().0 as usize, force_times.len() - 1);
    // Resumed after a mid-run sample (one tool: sample k is interval k): the
    // rows after that sample's time only.
    let last = force_times.len() / 2;
    let t = force_times[last];
    let resumed = s.send(
        Method::GET,
        &format!("{base}/forces/stream"),
        &[("last-event-id", &last.to_string())],
        "",
    );
    let (again, _) = streamed_cutters(&text(&resumed));
    let want: Vec<CutterSample> = rows.iter().filter(|r| r.time_s > t).cloned().collect();
    assert!(!want.is_empty() && want.len() < rows.len());
    assert_eq!(again, want);
}

/// A `/cutters` entry with the message's time added (the CutterSample shape).
fn json_with_time(entry: &Value, time_s: f64) -> Value {
    let mut v = entry.clone();
    v["time_s"] = time_s.into();
    v
}
