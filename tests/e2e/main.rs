//! End-to-end tests: the real `rockcut-server` on a loopback port and the real
//! `rockcut` client binary. Run with `cargo test --workspace` (the client binary
//! must be built too). Needs python3 with `mcap` and Debian's `chromium`
//! (tests/setup.sh); without them those checks are skipped, unless
//! `ROCKCUT_E2E_STRICT=1`, which makes them fail.
mod dashboard;
mod ensembles;
mod harness;
mod http_safety;
mod lifecycle;
mod multinode;
mod safety;

use harness::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;

fn csv(s: &Server, id: u64) -> String {
    let r = s.get(&format!("/v1/jobs/{id}/forces?format=csv"));
    assert_eq!(r.status().as_u16(), 200);
    r.text().unwrap()
}

/// Submit → stream with a forced reconnect (no gap, no duplicate) → watch →
/// client forces/status/list/plot/download → MCAP in the Python reader → VTU →
/// `rockcut-server run` gives the same forces.csv byte for byte.
#[test]
fn submit_stream_reconnect_watch_download() {
    let _g = serial();
    let dir = scratch("lifecycle");
    let s = Server::start(
        &dir.join("data"),
        &[
            "--checkpoint-interval-s",
            "0.5",
            "--cors-origin",
            "https://app.foxglove.dev",
        ],
    );
    let file = write_json(&dir, "scenario.json", &scenario(0.002));
    let id = submit(&s, &file);
    let streamed = stream_with_a_reconnect(&s, id);
    let job = assert_the_client_sees_it_succeed(&s, id);
    let local = dir.join("local");
    assert_forces_csv_everywhere(&s, id, &file, &local, streamed.len());
    let result = assert_result_fields(&s, id, &local);
    let snapshots = job["progress"]["snapshots"].as_u64().unwrap();
    let particles = result["particles"].as_u64().unwrap();
    assert_plot(&s, id, &dir);
    let mcap = assert_vtk_download(&s, id, &dir, &local, snapshots, particles);
    assert_history_tables(&s, id, &dir, &result, snapshots);
    assert_mcap(&mcap, &local, &result, snapshots, particles, streamed.len());
}

/// `rockcut submit FILE` prints the new job's id.
fn submit(s: &Server, file: &Path) -> u64 {
    let out = s.client(&["submit", file.to_str().unwrap()]);
    assert!(out.status.success());
    stdout(&out)
        .trim()
        .parse()
        .expect("submit prints the job id")
}

/// The force stream read in two connections (the second with Last-Event-ID):
/// no gap, no duplicate, equal to the stored history; the samples streamed.
fn stream_with_a_reconnect(s: &Server, id: u64) -> Vec<Value> {
    // First connection: take two events, then drop it mid-job.
    let url = format!("{}/v1/jobs/{id}/forces/stream", s.url);
    let first = read_events(http().get(&url).send().unwrap(), 2);
    assert!(!first.is_empty(), "no event on the first connection");
    let last_id = first.last().unwrap().1.expect("forces events carry an id");
    assert_eq!(
        s.state(id),
        "running",
        "the reconnect must happen while the job runs (make the scenario longer)"
    );
    // Reconnect with Last-Event-ID and read to the end.
    let rest = read_events(
        http()
            .get(&url)
            .header("Last-Event-ID", last_id.to_string())
            .send()
            .unwrap(),
        usize::MAX,
    );
    let end = rest.last().expect("events after reconnecting");
    assert_eq!(end.0, "end", "the stream ends with an end event");
    let end: Value = serde_json::from_str(&end.2).unwrap();
    assert_eq!(end["state"], "succeeded");

    let mut streamed: Vec<Value> = Vec::new();
    for (ev, eid, data) in first.iter().chain(&rest).filter(|e| e.0 == "forces") {
        assert_eq!(ev, "forces");
        let b: Value = serde_json::from_str(data).unwrap();
        assert_eq!(
            b["first"].as_u64().unwrap(),
            streamed.len() as u64,
            "gap or duplicate at the reconnect"
        );
        streamed.extend(b["samples"].as_array().unwrap().iter().cloned());
        assert_eq!(
            eid.unwrap(),
            streamed.len() as u64 - 1,
            "event id = index of its last sample"
        );
    }
    let history = s.json(&format!("/v1/jobs/{id}/forces"));
    assert_eq!(
        history["samples"].as_array().unwrap(),
        &streamed,
        "stream = history"
    );
    assert_eq!(end["samples"].as_u64().unwrap(), streamed.len() as u64);
    streamed
}

/// `watch`, `status` and `list` see the job succeed; its status.
fn assert_the_client_sees_it_succeed(s: &Server, id: u64) -> Value {
    let out = s.client(&["watch", &id.to_string()]);
    assert!(out.status.success(), "watch of a succeeded job exits 0");
    let out = s.client(&["status", &id.to_string(), "--json"]);
    let job: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(job["state"], "succeeded");
    assert_eq!(job["progress"]["fraction"], 1.0);
    let out = s.client(&["list", "--state", "succeeded"]);
    assert!(stdout(&out)
        .lines()
        .any(|l| l.trim_start().starts_with(&id.to_string())));
    job
}

/// forces.csv from the API, the client (also `--follow`) and `rockcut-server run`
/// into `local`: byte-identical, a row per streamed sample.
fn assert_forces_csv_everywhere(s: &Server, id: u64, file: &Path, local: &Path, samples: usize) {
    // The CSV from the client and the API, then from a local run: byte-identical.
    let api_csv = csv(s, id);
    assert!(api_csv.starts_with("time_s,tool,fx_n,fy_n,fz_n,tx_nm,ty_nm,tz_nm\n"));
    assert_eq!(api_csv.lines().count(), samples + 1);
    let out = s.client(&["forces", &id.to_string(), "--csv"]);
    assert_eq!(stdout(&out), api_csv);
    let out = s.client(&["forces", &id.to_string(), "--csv", "--follow"]);
    assert_eq!(stdout(&out), api_csv, "followed CSV equals the stored CSV");
    run_locally(file, local, "2");
    assert_eq!(
        std::fs::read_to_string(local.join("forces.csv")).unwrap(),
        api_csv,
        "run vs API forces.csv"
    );
}

/// result.json has the documented fields, the client prints it, the local run agrees.
fn assert_result_fields(s: &Server, id: u64, local: &Path) -> Value {
    // Result: the documented fields.
    let result = s.json(&format!("/v1/jobs/{id}/result"));
    for k in [
        "scenario",
        "steps",
        "simulated_time_s",
        "wall_time_s",
        "particles",
        "bonds_initial",
        "bonds_broken",
        "particles_removed",
        "energy_balance_error",
        "tools",
    ] {
        assert!(result.get(k).is_some(), "result lacks {k}");
    }
    let tool = &result["tools"][0];
    for k in [
        "name",
        "mean_force_n",
        "peak_force_n",
        "mean_torque_nm",
        "wear_volume_m3",
    ] {
        assert!(tool.get(k).is_some(), "tool summary lacks {k}");
    }
    let out = s.client(&["result", &id.to_string()]);
    assert!(out.status.success());
    let printed: Value = serde_json::from_str(&stdout(&out)).unwrap();
    assert_eq!(printed, result, "rockcut result prints result.json");
    let local_result: Value =
        serde_json::from_slice(&std::fs::read(local.join("result.json")).unwrap()).unwrap();
    assert_eq!(local_result["tools"], result["tools"]);
    assert_eq!(local_result["steps"], result["steps"]);
    result
}

/// `rockcut plot` writes a PNG.
fn assert_plot(s: &Server, id: u64, dir: &Path) {
    // Plot and download.
    let png = dir.join("forces.png");
    assert!(s
        .client(&["plot", &id.to_string(), "-o", png.to_str().unwrap()])
        .status
        .success());
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}

/// `rockcut download` with `--vtk`: a particle file per snapshot with every field,
/// the legacy K.vtu the same, the series read back by VTK; the MCAP's path.
fn assert_vtk_download(
    s: &Server,
    id: u64,
    dir: &Path,
    local: &Path,
    snapshots: u64,
    particles: u64,
) -> PathBuf {
    let mcap = dir.join("job.mcap");
    let vtk = dir.join("vtk");
    let out = s.client(&[
        "download",
        &id.to_string(),
        "-o",
        mcap.to_str().unwrap(),
        "--vtk",
        vtk.to_str().unwrap(),
    ]);
    assert!(out.status.success());
    assert!(snapshots >= 2);
    let particle_files = std::fs::read_dir(&vtk)
        .unwrap()
        .filter(|e| {
            let name = e.as_ref().unwrap().file_name();
            let name = name.to_string_lossy();
            name.starts_with("particles_") && name.ends_with(".vtu")
        })
        .count();
    assert_eq!(particle_files as u64, snapshots);
    let vtu = std::fs::read_to_string(vtk.join("particles_0000.vtu")).unwrap();
    assert!(vtu.contains(&format!(
        "NumberOfPoints=\"{particles}\" NumberOfCells=\"{particles}\""
    )));
    for name in [
        "radius",
        "velocity",
        "spin",
        "damage",
        "material",
        "connectivity",
        "offsets",
        "types",
    ] {
        assert!(
            vtu.contains(&format!("Name=\"{name}\"")),
            "vtu lacks {name}"
        );
    }
    // The legacy K.vtu is the same particle file.
    let legacy = s
        .get(&format!("/v1/jobs/{id}/snapshots/0.vtu"))
        .text()
        .unwrap();
    assert_eq!(legacy, vtu);
    if python_vtk() {
        check_series(&vtk, snapshots, particles);
        check_series(local, snapshots, particles);
    }
    mcap
}

/// Ranges and CORS of the downloads, breaks.csv, the Parquet forces, energy.csv,
/// and 404 past the last snapshot.
fn assert_history_tables(s: &Server, id: u64, dir: &Path, result: &Value, snapshots: u64) {
    check_range_and_cors(s, id);
    let breaks = s.get(&format!("/v1/jobs/{id}/breaks.csv")).text().unwrap();
    assert!(breaks.starts_with("time_s,x_m,y_m,z_m,mode,particle_i,particle_j,released_j\n"));
    assert_eq!(
        breaks.lines().count() - 1,
        result["bonds_broken"].as_u64().unwrap() as usize,
        "breaks.csv: a row per broken bond"
    );
    // `rockcut forces ID --parquet FILE` saves the server's Parquet file.
    let pq = dir.join("forces.parquet");
    let out = s.client(&["forces", &id.to_string(), "--parquet", pq.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let served = s.get(&format!("/v1/jobs/{id}/forces?format=parquet"));
    assert_eq!(
        served.headers()["content-type"],
        "application/vnd.apache.parquet"
    );
    assert_eq!(
        std::fs::read(&pq).unwrap(),
        served.bytes().unwrap().to_vec()
    );
    let energy = s.get(&format!("/v1/jobs/{id}/energy.csv")).text().unwrap();
    assert!(energy.starts_with("time_s,step,kinetic_j,"), "{energy}");
    assert!(energy.lines().count() > 1);
    assert_eq!(
        s.get(&format!("/v1/jobs/{id}/snapshots/{snapshots}.vtu"))
            .status()
            .as_u16(),
        404
    );
}

/// The job's MCAP in the Python reader (where it is installed): snapshots, forces,
/// fields, metadata, tool topics and attachments, breaks, energy, checkpoints; the
/// local run's the same.
fn assert_mcap(
    mcap: &Path,
    local: &Path,
    result: &Value,
    snapshots: u64,
    particles: u64,
    samples: usize,
) {
    if python_mcap() {
        let r = check_mcap(mcap);
        assert_eq!(r["snapshots"].as_u64().unwrap(), snapshots);
        assert_eq!(r["forces"].as_u64().unwrap(), samples as u64);
        assert_eq!(r["first_snapshot"]["points"].as_u64().unwrap(), particles);
        assert_eq!(
            r["first_snapshot"]["fields"],
            json!([
                "x", "y", "z", "radius", "speed", "damage", "vx", "vy", "vz", "wx", "wy", "wz",
                "material", "id"
            ])
        );
        assert!(r["snapshot_steps_increasing"].as_bool().unwrap());
        assert_eq!(
            r["metadata_keys"],
            json!(["rockcut_version", "scenario", "scene_info", "settings"])
        );
        assert_eq!(r["dt_s"], result["time_step_s"]);
        assert_eq!(r["attachments"], json!(["tools/pick.stl"]));
        assert!(r["topics"]["/tools/pick/pose"].as_u64().unwrap() == snapshots);
        assert_eq!(r["topics"]["/tools/scene"].as_u64(), Some(snapshots));
        assert!(r["schemas"]
            .as_array()
            .unwrap()
            .contains(&json!("foxglove.SceneUpdate")));
        assert!(r["scene_triangles"]["pick"].as_u64().unwrap() > 0);
        assert_eq!(
            r["scene_triangles"], r["stl_triangles"],
            "the scene draws every triangle of the tool"
        );
        assert_eq!(
            r["topics"]["/breaks"].as_u64().unwrap_or(0),
            result["bonds_broken"].as_u64().unwrap(),
            "one /breaks message per broken bond"
        );
        assert!(r["topics"]["/energy"].as_u64().unwrap() > 0);
        assert!(
            !r["checkpoints"].as_array().unwrap().is_empty(),
            "the job's MCAP holds checkpoints"
        );
        let local_r = check_mcap(&local.join("snapshots.mcap"));
        assert_eq!(local_r["forces"], r["forces"]);
        assert_eq!(local_r["snapshots"], r["snapshots"]);
    }
}

/// The series in `dir` read back by VTK's readers: every snapshot's particles
/// (all of them, every field) and tool surfaces, in time order.
fn check_series(dir: &std::path::Path, snapshots: u64, particles: u64) {
    let r = check_vtk(dir);
    let files = r["files"].as_array().unwrap();
    let part = |k: u64| files.iter().filter(move |f| f["part"] == k);
    assert_eq!(part(0).count() as u64, snapshots, "{r}");
    for f in part(0) {
        assert_eq!(f["points"], particles, "{f}");
        assert_eq!(f["cells"], particles, "{f}");
        assert_eq!(f["cell_types"], json!([1]), "vertex cells: {f}");
        assert_eq!(
            f["point_data"],
            json!(["damage", "material", "radius", "spin", "velocity"])
        );
        assert_eq!(f["components"]["spin"], 3);
        assert!(f["finite"].as_bool().unwrap());
        assert!(f["max_radius"].as_f64().unwrap() > 0.0);
    }
    assert_eq!(part(1).count(), 0, "a pure-DEM run has no FE mesh");
    assert_eq!(part(2).count() as u64, snapshots);
    for f in part(2) {
        assert!(f["cells"].as_u64().unwrap() > 0, "{f}");
        assert_eq!(f["cell_types"], json!([5]), "triangles: {f}");
        assert_eq!(f["cell_data"], json!(["tool", "wear_depth_m"]));
    }
    let times: Vec<f64> = part(0).map(|f| f["time_s"].as_f64().unwrap()).collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "{times:?}");
}

/// The MCAP and a VTK file answer a byte range with 206, and CORS headers
/// go to the allowed origin only.
fn check_range_and_cors(s: &Server, id: u64) {
    let mcap_url = format!("{}/v1/jobs/{id}/snapshots.mcap", s.url);
    let whole = http().get(&mcap_url).send().unwrap();
    assert_eq!(whole.headers()["accept-ranges"], "bytes");
    let tag = whole.headers()["etag"].to_str().unwrap().to_string();
    let len = whole.bytes().unwrap().len();
    for url in [
        &mcap_url,
        &format!("{}/v1/jobs/{id}/snapshots/series.pvd", s.url),
    ] {
        let tag = http().get(url).send().unwrap().headers()["etag"].clone();
        let same = http().get(url).header("If-None-Match", tag).send().unwrap();
        assert_eq!(same.status().as_u16(), 304, "{url}");
    }
    assert!(tag.starts_with('"'), "{tag}");
    let part = http()
        .get(&mcap_url)
        .header("Range", "bytes=0-7")
        .header("Origin", "https://app.foxglove.dev")
        .send()
        .unwrap();
    assert_eq!(part.status().as_u16(), 206);
    assert_eq!(part.headers()["content-range"], format!("bytes 0-7/{len}"));
    assert_eq!(
        part.headers()["access-control-allow-origin"],
        "https://app.foxglove.dev"
    );
    assert_eq!(&part.bytes().unwrap()[..], b"\x89MCAP0\r\n");
    let tail = http()
        .get(&mcap_url)
        .header("Range", "bytes=-8")
        .send()
        .unwrap();
    assert_eq!(tail.status().as_u16(), 206);
    assert_eq!(
        &tail.bytes().unwrap()[..],
        b"\x89MCAP0\r\n",
        "MCAP ends with its magic"
    );
    let beyond = http()
        .get(&mcap_url)
        .header("Range", format!("bytes={len}-"))
        .send()
        .unwrap();
    assert_eq!(beyond.status().as_u16(), 416);
    let vtu_url = format!("{}/v1/jobs/{id}/snapshots/series.pvd", s.url);
    let pvd = http()
        .get(&vtu_url)
        .header("Range", "bytes=0-4")
        .send()
        .unwrap();
    assert_eq!(pvd.status().as_u16(), 206);
    assert_eq!(&pvd.bytes().unwrap()[..], b"<?xml");
    let other = http()
        .get(&mcap_url)
        .header("Origin", "https://elsewhere.example")
        .send()
        .unwrap();
    assert!(other.headers().get("access-control-allow-origin").is_none());
    let preflight = http()
        .request(reqwest::Method::OPTIONS, &mcap_url)
        .header("Origin", "https://app.foxglove.dev")
        .header("Access-Control-Request-Method", "GET")
        .header("Access-Control-Request-Headers", "range")
        .send()
        .unwrap();
    assert_eq!(preflight.status().as_u16(), 204);
    assert_eq!(
        preflight.headers()["access-control-allow-origin"],
        "https://app.foxglove.dev"
    );
}

/// Kill the server mid-job; after a restart the job resumes from its checkpoint and
/// ends with the same forces.csv, byte for byte, as an uninterrupted run.
#[test]
fn restart_mid_job_resumes_identically() {
    let _g = serial();
    let dir = scratch("restart");
    let data = dir.join("data");
    let file = write_json(&dir, "scenario.json", &scenario(0.003));
    let mut s = Server::start(&data, &["--checkpoint-interval-s", "0.3"]);
    let id = s.submit(&scenario(0.003));
    let ckpt = data
        .join("jobs")
        .join(id.to_string())
        .join("checkpoint.bin");
    s.wait_for(id, 120, |j| {
        j["progress"]["fraction"].as_f64().unwrap() > 0.3 && ckpt.exists()
    });
    let before = s.json(&format!("/v1/jobs/{id}"));
    assert_eq!(before["state"], "running");
    s.kill();
    drop(s);

    let s = Server::start(&data, &["--checkpoint-interval-s", "0.3"]);
    let job = s.wait_final(id, 180);
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["resumes"], 1, "resumed once");
    assert_eq!(
        job["attempts"], 2,
        "started once before the crash and once after: never twice at the same time"
    );
    let from = job["resumed_from_step"]
        .as_u64()
        .expect("the second attempt started from a checkpoint, not from step 0");
    assert!(from > 0 && from < job["progress"]["total_steps"].as_u64().unwrap());
    assert_eq!(s.json("/v1/jobs")["jobs"].as_array().unwrap().len(), 1);
    assert!(
        !ckpt.exists(),
        "the checkpoint is removed when the job ends"
    );
    let api_csv = csv(&s, id);

    let local = dir.join("local");
    let st = Command::new(server_bin())
        .args(["run", file.to_str().unwrap(), "--quiet", "--out"])
        .arg(&local)
        .status()
        .unwrap();
    assert!(st.success());
    let want = std::fs::read_to_string(local.join("forces.csv")).unwrap();
    assert_eq!(
        api_csv, want,
        "forces.csv after a crash and resume differs from an uninterrupted run"
    );
    let stored =
        std::fs::read_to_string(data.join("jobs").join(id.to_string()).join("forces.csv")).unwrap();
    assert_eq!(stored, want);
    let result = s.json(&format!("/v1/jobs/{id}/result"));
    let local_result: Value =
        serde_json::from_slice(&std::fs::read(local.join("result.json")).unwrap()).unwrap();
    for k in [
        "steps",
        "bonds_broken",
        "tools",
        "energy_balance_error",
        "particles_removed",
    ] {
        assert_eq!(result[k], local_result[k], "result field {k}");
    }
    if python_mcap() {
        let mcap = dir.join("resumed.mcap");
        assert!(s
            .client(&["download", &id.to_string(), "-o", mcap.to_str().unwrap()])
            .status
            .success());
        let r = check_mcap(&mcap);
        let l = check_mcap(&local.join("snapshots.mcap"));
        assert_eq!(
            r["forces"], l["forces"],
            "no force message lost or duplicated in the rebuilt MCAP"
        );
        assert_eq!(
            r["snapshots"], l["snapshots"],
            "no snapshot lost or duplicated in the rebuilt MCAP"
        );
        assert!(r["snapshot_steps_increasing"].as_bool().unwrap());
    }
}

/// Cancel a running and a queued job; the queue is FIFO within a priority, higher first.
#[test]
fn cancel_and_priority() {
    let _g = serial();
    let dir = scratch("cancel");
    let s = Server::start(&dir.join("data"), &["--jobs", "1"]);
    let long = s.submit(&scenario(0.05));
    s.wait_for(long, 60, |j| j["state"] == "running");
    let low = s.submit(&scenario(0.0003));
    let queued = s.submit(&scenario(0.0003));
    let r = s.post(&format!("/v1/jobs/{}/cancel?priority=9", 0), "");
    assert_eq!(r.status().as_u16(), 404);
    let high = {
        let r = s.post("/v1/jobs?priority=5", scenario(0.0003).to_string());
        assert_eq!(r.status().as_u16(), 201);
        r.json::<Value>().unwrap()["id"].as_u64().unwrap()
    };
    assert!(s.client(&["cancel", &queued.to_string()]).status.success());
    assert_eq!(
        s.state(queued),
        "cancelled",
        "a queued job is cancelled at once"
    );
    assert!(s.client(&["cancel", &long.to_string()]).status.success());
    let j = s.wait_final(long, 60);
    assert_eq!(j["state"], "cancelled");
    let out = s.client(&["watch", &long.to_string()]);
    assert_eq!(
        out.status.code(),
        Some(4),
        "watch of a cancelled job exits 4"
    );
    // A finished job cannot be cancelled.
    let jl = s.wait_final(low, 60);
    let jh = s.wait_final(high, 60);
    assert_eq!(
        (jl["state"].as_str(), jh["state"].as_str()),
        (Some("succeeded"), Some("succeeded"))
    );
    let out = s.client(&["watch", &high.to_string()]);
    assert!(out.status.success(), "watch of a succeeded job exits 0");
    // `list` pages with the server's cursor: 4 jobs as 3 + 1, each once.
    let page = |args: &[&str]| {
        let out = s.client(args);
        assert!(out.status.success(), "{args:?}");
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        let ids: Vec<u64> = v["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j["id"].as_u64().unwrap())
            .collect();
        (ids, String::from_utf8_lossy(&out.stderr).to_string())
    };
    let (first, more) = page(&["list", "--limit", "3", "--json"]);
    let cursor = more
        .split("--cursor ")
        .nth(1)
        .map(str::trim)
        .expect("the next cursor on stderr");
    let (rest, none) = page(&["list", "--limit", "3", "--cursor", cursor, "--json"]);
    assert!(!none.contains("--cursor"), "{none}");
    let mut all = [first, rest].concat();
    assert_eq!(all.len(), 4);
    all.sort_unstable();
    let mut want = vec![long, low, queued, high];
    want.sort_unstable();
    assert_eq!(all, want);
    assert!(
        jh["started_unix_s"].as_f64() < jl["started_unix_s"].as_f64(),
        "priority 5 runs before priority 0"
    );
    assert_eq!(
        s.post(&format!("/v1/jobs/{low}/cancel"), "")
            .status()
            .as_u16(),
        409
    );
    assert_eq!(
        s.json(&format!("/v1/jobs/{queued}"))["started_unix_s"],
        Value::Null,
        "the cancelled job never ran"
    );
    let list = s.json("/v1/jobs?state=cancelled");
    let ids: Vec<u64> = list["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, vec![queued, long]);
    let metrics = s.get("/metrics").text().unwrap();
    assert!(
        metrics.contains("rockcut_jobs{state=\"cancelled\"} 2"),
        "{metrics}"
    );
    assert!(
        metrics.contains("rockcut_jobs{state=\"succeeded\"} 2"),
        "{metrics}"
    );
    assert!(metrics.contains("rockcut_queue_length 0"));
    assert!(metrics.contains("rockcut_steps_per_second"));
}

/// Bad input: 422 naming the field, 413 for a large body, 400/404 elsewhere, clear client errors.
#[test]
fn invalid_input_is_refused_with_its_field() {
    let _g = serial();
    let dir = scratch("invalid");
    let s = Server::start(&dir.join("data"), &["--max-body-bytes", "20000"]);
    let base = scenario(0.001);
    let mut cases: Vec<(Value, &str)> = Vec::new();
    let mut v = base.clone();
    v["scene"]["rock"]["radius_min_m"] = json!(-0.001);
    cases.push((v, "scene.rock.radius_min_m"));
    let mut v = base.clone();
    v["run"]["duration_s"] = json!("ten");
    cases.push((v, "run.duration_s"));
    let mut v = base.clone();
    v["run"].as_object_mut().unwrap().remove("force_interval_s");
    cases.push((v, "run.force_interval_s"));
    let mut v = base.clone();
    v["scene"]["tools"][0]["contact"]["restitution"] = json!(2.0);
    cases.push((v, "scene.tools[0].contact.restitution"));
    let mut v = base.clone();
    v["version"] = json!(2);
    cases.push((v, "version"));
    let mut v = base.clone();
    v["run"]["typo_s"] = json!(1);
    cases.push((v, "run.typo_s"));
    for (v, field) in &cases {
        let r = s.post("/v1/jobs", v.to_string());
        assert_eq!(r.status().as_u16(), 422, "{field}");
        let kind = r.headers()["content-type"].clone();
        assert_eq!(kind, "application/problem+json", "{field}");
        let e: Value = r.json().unwrap();
        assert_eq!(e["status"], 422);
        assert_eq!(e["type"], "tag:rockcut,2026:problem:invalid_scenario");
        assert_eq!(e["instance"], "/v1/jobs");
        assert_eq!(e["code"], "invalid_scenario");
        assert_eq!(e["field"], *field, "{e}");
        assert!(!e["detail"].as_str().unwrap().is_empty());
    }
    let r = s.post("/v1/jobs", "{ this is not json");
    assert_eq!(r.status().as_u16(), 422);
    let big = json!({ "version": 1, "name": "x".repeat(30_000) });
    let r = s.post("/v1/jobs", big.to_string());
    assert_eq!(r.status().as_u16(), 413);
    assert_eq!(r.json::<Value>().unwrap()["code"], "payload_too_large");
    assert_eq!(s.get("/v1/jobs/12345").status().as_u16(), 404);
    assert_eq!(s.get("/v1/jobs/abc").status().as_u16(), 404);
    assert_eq!(s.get("/v1/jobs?state=done").status().as_u16(), 400);
    assert_eq!(
        s.get("/v1/nothing").json::<Value>().unwrap()["code"],
        "not_found"
    );
    assert_eq!(s.json("/v1/jobs")["jobs"], json!([]), "nothing was queued");

    // The client says what is wrong and exits non-zero.
    let bad = write_json(&dir, "bad.json", &cases[0].0);
    let out = s.client(&["submit", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("scene.rock.radius_min_m"));
    let out = s.client(&["submit", dir.join("missing.json").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let out = s.client(&["status", "999"]);
    assert_eq!(out.status.code(), Some(5), "no such job: exit 5");
    assert!(String::from_utf8_lossy(&out.stderr).contains("not_found"));
    let out = client_with("http://127.0.0.1:9", &["list"]);
    assert_eq!(out.status.code(), Some(3), "unreachable server");
    let out = s.client(&["bogus-command"]);
    assert_eq!(out.status.code(), Some(2));
}

/// /healthz, /openapi.json, the scenario schema, and `rockcut schema`.
#[test]
fn health_openapi_schema() {
    let _g = serial();
    let dir = scratch("openapi");
    let s = Server::start(&dir.join("data"), &[]);
    assert_eq!(s.json("/healthz")["status"], "ok");
    let doc = s.json("/openapi.json");
    assert_eq!(doc["openapi"], "3.1.0");
    for p in [
        "/v1/jobs",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/cancel",
        "/v1/jobs/{id}/forces",
        "/v1/jobs/{id}/forces/stream",
        "/v1/jobs/{id}/result",
        "/v1/jobs/{id}/snapshots.mcap",
        "/v1/jobs/{id}/snapshots/{file}",
        "/v1/jobs/{id}/breaks.csv",
        "/v1/jobs/{id}/energy.csv",
        "/v1/jobs/{id}/cutters.csv",
    ] {
        assert!(doc["paths"].get(p).is_some(), "openapi lacks {p}");
    }
    assert!(doc["components"]["schemas"]["Scenario"].is_object());
    let schema = s.json("/v1/schema/scenario");
    assert_eq!(schema["title"], "Scenario");
    let out = s.client(&["schema"]);
    assert!(out.status.success());
    let printed: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(printed, schema);
    let page = s.get("/jobs/1").text().unwrap();
    assert!(page.contains("id=\"point-count\"") && page.contains("/assets/job.js"));
    assert!(
        !page.contains("http://") && !page.contains("https://"),
        "the dashboard fetches nothing from the internet"
    );
}

/// The Python package, pip-installed from client/python, against a real server:
/// submit, follow, wait, forces and particles as DataFrames, result, errors.
#[test]
fn python_client_against_a_real_server() {
    if !have(
        "python3 with pandas, numpy, pyarrow, mcap and pip",
        Command::new("python3").args(["-c", "import pandas, numpy, pyarrow, mcap.reader, pip"]),
    ) {
        return;
    }
    let _g = serial();
    let dir = scratch("python-client");
    let site = dir.join("site");
    let st = Command::new("python3")
        .args(["-m", "pip", "install", "--quiet", "--no-deps", "--target"])
        .arg(&site)
        .arg(repo().join("client/python"))
        .status()
        .unwrap();
    assert!(st.success(), "pip install ./client/python");
    let s = Server::start(&dir.join("data"), &[]);
    let file = write_json(&dir, "scenario.json", &scenario(0.002));
    let out = Command::new("python3")
        .arg(repo().join("tests/python_client.py"))
        .arg(&s.url)
        .arg(&file)
        .env("PYTHONPATH", &site)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python client: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let id = r["id"].as_u64().unwrap();
    assert_eq!(r["state"], "succeeded");
    assert!(r["fractions_increasing"].as_bool().unwrap());
    assert_eq!(
        r["force_rows"].as_u64().unwrap() as usize,
        csv(&s, id).lines().count() - 1
    );
    assert_eq!(
        r["force_columns"],
        json!(["time_s", "tool", "fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"])
    );
    let result = s.json(&format!("/v1/jobs/{id}/result"));
    assert_eq!(r["result_particles"], result["particles"]);
    assert_eq!(r["particle_rows"], result["particles"]);
    assert_eq!(r["particle_columns"][3], "radius");
    assert!(r["min_radius"].as_f64().unwrap() > 0.0);
    assert_eq!(r["missing_job_status"], 404);
    assert_eq!(
        r["missing_job_code"], "not_found",
        "read from the problem+json"
    );
    assert_eq!(r["listed_ids"], json!([id]));
    assert_eq!(r["parquet_forces_same"], true, "forces: Parquet = CSV");
    assert_eq!(r["parquet_breaks_same"], true, "breaks: Parquet = CSV");
    assert_eq!(r["break_rows"], result["bonds_broken"]);
    assert_eq!(r["parquet_dtypes"]["particle_i"], "int64");
    assert_eq!(r["parquet_dtypes"]["time_s"], "float64");
}
