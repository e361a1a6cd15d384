//! `rockcut load`: many watchers on one server while jobs run.
//!
//! Two phases over the same scenario, each: submit `--jobs` copies, wait until
//! all run, measure for `--duration-s`, cancel them. The first phase has no
//! other traffic (the baseline); in the second, `--pollers` clients each GET a
//! job's status every `--poll-interval-ms` and `--streamers` clients follow
//! force streams (from sample 0, reconnecting with `Last-Event-ID`). Throughput
//! is Σ particles × steps advanced / wall time over each window. Loopback
//! servers only; every loop ends at the deadline or after
//! `--max-requests-per-client`.
use crate::http::{Api, CliError, Result};
use rockcut_proto::{Job, RunSummary};
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug, Clone)]
pub struct LoadArgs {
    /// Scenario of the jobs (long enough to outlast both windows).
    pub scenario: PathBuf,
    /// Jobs running at once in each phase.
    #[arg(long, default_value_t = 2, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=64))]
    pub jobs: usize,
    /// Clients polling job status.
    #[arg(long, default_value_t = 50)]
    pub pollers: usize,
    /// Clients following force streams.
    #[arg(long, default_value_t = 20)]
    pub streamers: usize,
    /// Length of each measured window, s.
    #[arg(long, default_value_t = 60.0)]
    pub duration_s: f64,
    /// Pause between one poller's requests, ms.
    #[arg(long, default_value_t = 100)]
    pub poll_interval_ms: u64,
    /// Upper bound on requests (or stream connections) per client.
    #[arg(long, default_value_t = 100_000)]
    pub max_requests_per_client: u64,
    /// Skip the unloaded baseline phase.
    #[arg(long)]
    pub no_baseline: bool,
    /// Process id of the server (same machine): report its CPU use per window,
    /// in all and in its HTTP threads (tokio-*).
    #[arg(long)]
    pub server_pid: Option<u32>,
}

/// CPU seconds of a process so far: (all threads, tokio threads), from /proc.
fn cpu_s(pid: u32) -> Option<(f64, f64)> {
    // utime and stime are fields 14 and 15; the name in parentheses may hold spaces.
    fn ticks(stat: &str) -> Option<(String, f64)> {
        let (head, rest) = stat.rsplit_once(')')?;
        let name = head.split_once('(')?.1.to_string();
        let f: Vec<&str> = rest.split_whitespace().collect();
        let t = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
        Some((name, t))
    }
    const CLK_TCK: f64 = 100.0;
    let all = ticks(&std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?)?.1;
    let mut http = 0.0;
    for t in std::fs::read_dir(format!("/proc/{pid}/task"))
        .ok()?
        .flatten()
    {
        if let Some((name, n)) = std::fs::read_to_string(t.path().join("stat"))
            .ok()
            .and_then(|s| ticks(&s))
        {
            if name.starts_with("tokio-") {
                http += n;
            }
        }
    }
    Some((all / CLK_TCK, http / CLK_TCK))
}

fn other(e: impl std::fmt::Display) -> CliError {
    CliError::Other(e.to_string())
}

/// Only addresses on this machine are load-tested.
fn is_loopback(base: &str) -> bool {
    let rest = base
        .strip_prefix("http://")
        .or_else(|| base.strip_prefix("https://"))
        .unwrap_or(base);
    let host = rest.split('/').next().unwrap_or("");
    let host = if let Some(h) = host.strip_prefix('[') {
        h.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map_or(host, |(h, _)| h)
    };
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = ((p / 100.0) * sorted.len() as f64).ceil() as usize;
    sorted[k.clamp(1, sorted.len()) - 1]
}

struct Phase {
    particle_steps_per_s: f64,
    steps: Vec<u64>,
    window_s: f64,
    /// Server CPU cores in use over the window: (all, HTTP threads).
    server_cores: Option<(f64, f64)>,
}

fn submit_all(api: &Api, body: &[u8], n: usize) -> Result<Vec<u64>> {
    (0..n)
        .map(|_| {
            let j: Job = api.post_json("/v1/jobs", body.to_vec())?;
            Ok(j.id)
        })
        .collect()
}

fn wait_running(api: &Api, ids: &[u64]) -> Result<()> {
    let t = Instant::now();
    loop {
        let mut all = true;
        for id in ids {
            let j: Job = api.json(&format!("/v1/jobs/{id}"))?;
            if j.state.is_terminal() {
                return Err(other(format!(
                    "job {id} ended ({}) before the window: use a longer scenario",
                    j.state
                )));
            }
            all &= j.state == rockcut_proto::JobState::Running && j.progress.step > 0;
        }
        if all {
            return Ok(());
        }
        if t.elapsed() > Duration::from_secs(600) {
            return Err(other("jobs did not start within 600 s"));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn steps_of(api: &Api, ids: &[u64]) -> Result<Vec<u64>> {
    ids.iter()
        .map(|id| Ok(api.json::<Job>(&format!("/v1/jobs/{id}"))?.progress.step))
        .collect()
}

/// Cancel, wait for the end, and read the particle counts from the results.
fn finish(api: &Api, ids: &[u64]) -> Result<Vec<u64>> {
    for id in ids {
        let j: Job = api.json(&format!("/v1/jobs/{id}"))?;
        if j.state.is_terminal() {
            return Err(other(format!(
                "job {id} ended during the window ({}{}): use a scenario that runs longer",
                j.state,
                j.error.map(|e| format!(": {e}")).unwrap_or_default()
            )));
        }
        let _: Job = api.post_json(&format!("/v1/jobs/{id}/cancel"), Vec::new())?;
    }
    let mut particles = Vec::new();
    for id in ids {
        let t = Instant::now();
        loop {
            let j: Job = api.json(&format!("/v1/jobs/{id}"))?;
            if j.state.is_terminal() {
                break;
            }
            if t.elapsed() > Duration::from_secs(120) {
                return Err(other(format!("job {id} did not stop")));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let r: RunSummary = api.json(&format!("/v1/jobs/{id}/result"))?;
        particles.push(r.particles as u64);
    }
    Ok(particles)
}

#[derive(Default)]
struct Tally {
    latencies_ms: Mutex<Vec<f64>>,
    errors: AtomicU64,
    error_samples: Mutex<Vec<String>>,
    stream_events: AtomicU64,
    stream_samples: AtomicU64,
    stream_connections: AtomicU64,
}

impl Tally {
    fn error(&self, what: String) {
        self.errors.fetch_add(1, Ordering::Relaxed);
        let mut s = self.error_samples.lock().unwrap_or_else(|p| p.into_inner());
        if s.len() < 10 {
            s.push(what);
        }
    }
}

/// What every traffic task needs: one HTTP client (one connection pool) for all.
struct Traffic {
    client: reqwest::Client,
    base: String,
    tally: Arc<Tally>,
    stop: Arc<AtomicBool>,
}

/// One status watcher: GET a job every `poll_interval_ms` until `until`.
/// Starts `offset` late so that the watchers do not all fire at once.
async fn poller(
    t: Arc<Traffic>,
    ids: Arc<Vec<u64>>,
    k: usize,
    args: LoadArgs,
    offset: Duration,
    until: Instant,
) {
    tokio::time::sleep(offset).await;
    let mut lat = Vec::new();
    let mut n = 0;
    while Instant::now() < until && n < args.max_requests_per_client {
        let id = ids[(k + n as usize) % ids.len()];
        let t0 = Instant::now();
        match t
            .client
            .get(format!("{}/v1/jobs/{id}", t.base))
            .timeout(Duration::from_secs(10))
            .send()
            .await
        {
            Ok(r) if r.status().is_success() => match r.bytes().await {
                Ok(_) => lat.push(t0.elapsed().as_secs_f64() * 1e3),
                Err(e) => t.tally.error(format!("status body: {e}")),
            },
            Ok(r) => t.tally.error(format!("status: HTTP {}", r.status())),
            Err(e) => t.tally.error(format!("status: {e}")),
        }
        n += 1;
        tokio::time::sleep(Duration::from_millis(args.poll_interval_ms)).await;
    }
    t.tally
        .latencies_ms
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .extend(lat);
}

/// What a stream's parser made of one complete SSE event.
enum Event {
    Continue,
    End,
}

fn on_event(event: &str, data: &str, next: &mut u64, tally: &Tally) -> Event {
    if event == "forces" {
        match serde_json::from_str::<rockcut_proto::ForceBatch>(data) {
            Ok(b) if b.first == *next => {
                *next += b.samples.len() as u64;
                tally.stream_events.fetch_add(1, Ordering::Relaxed);
                tally
                    .stream_samples
                    .fetch_add(b.samples.len() as u64, Ordering::Relaxed);
            }
            Ok(b) => {
                tally.error(format!("stream: batch at {} after {next}", b.first));
                *next = b.first + b.samples.len() as u64;
            }
            Err(e) => tally.error(format!("stream event: {e}")),
        }
        Event::Continue
    } else if event == "end" {
        Event::End
    } else {
        Event::Continue
    }
}

/// Follow one job's stream until `stop`, checking that batches are contiguous.
async fn streamer(t: Arc<Traffic>, id: u64, args: LoadArgs) {
    let mut next = 0u64;
    let mut connections = 0;
    while !t.stop.load(Ordering::Relaxed) && connections < args.max_requests_per_client {
        connections += 1;
        t.tally.stream_connections.fetch_add(1, Ordering::Relaxed);
        let mut req = t
            .client
            .get(format!("{}/v1/jobs/{id}/forces/stream", t.base));
        if next > 0 {
            req = req.header("Last-Event-ID", (next - 1).to_string());
        }
        let sent = tokio::time::timeout(Duration::from_secs(10), req.send()).await;
        let mut resp = match sent {
            Err(_) => {
                t.tally.error("stream: no answer within 10 s".into());
                continue;
            }
            Ok(Ok(r)) if r.status().is_success() => r,
            Ok(Ok(r)) => {
                t.tally.error(format!("stream: HTTP {}", r.status()));
                tokio::time::sleep(Duration::from_millis(500)).await;
                continue;
            }
            Ok(Err(e)) => {
                t.tally.error(format!("stream: {e}"));
                tokio::time::sleep(Duration::from_millis(500)).await;
                continue;
            }
        };
        let (mut buf, mut event, mut data) = (Vec::<u8>::new(), String::new(), String::new());
        loop {
            // Wake at least once a second to see `stop` on a quiet stream.
            let chunk = match tokio::time::timeout(Duration::from_secs(1), resp.chunk()).await {
                Err(_) if t.stop.load(Ordering::Relaxed) => return,
                Err(_) => continue,
                Ok(Ok(Some(c))) => c,
                Ok(Ok(None)) | Ok(Err(_)) => break,
            };
            buf.extend_from_slice(&chunk);
            while let Some(nl) = buf.iter().position(|&b| b == b'\n') {
                let line: Vec<u8> = buf.drain(..=nl).collect();
                let line = String::from_utf8_lossy(&line[..nl]);
                let line = line.trim_end_matches('\r');
                if line.is_empty() {
                    if let Event::End = on_event(&event, &data, &mut next, &t.tally) {
                        return;
                    }
                    event.clear();
                    data.clear();
                    if t.stop.load(Ordering::Relaxed) {
                        return;
                    }
                } else if let Some(v) = line.strip_prefix("event:") {
                    event = v.trim().to_string();
                } else if let Some(v) = line.strip_prefix("data:") {
                    data.push_str(v.trim_start());
                }
            }
        }
        if !t.stop.load(Ordering::Relaxed) {
            t.tally
                .error("stream: connection closed before the job ended".into());
        }
    }
}

/// Start the watchers on one thread of their own: a single-threaded async
/// runtime, so that 70 clients cost the machine one thread, not 140 (a blocking
/// reqwest client keeps a runtime thread of its own), and disturb the
/// simulation threads they share the cores with as little as a load generator can.
fn start_traffic(
    api: &Api,
    ids: &[u64],
    args: &LoadArgs,
    until: Instant,
    tally: Arc<Tally>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<()>> {
    let client = reqwest::Client::builder()
        .default_headers(auth_headers(api))
        .connect_timeout(Duration::from_secs(10))
        .build()
        .map_err(other)?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(other)?;
    let traffic = Arc::new(Traffic {
        client,
        base: api.base.clone(),
        tally,
        stop,
    });
    let ids = Arc::new(ids.to_vec());
    let args = args.clone();
    Ok(std::thread::spawn(move || {
        rt.block_on(async move {
            let mut tasks = Vec::new();
            let spread = Duration::from_millis(args.poll_interval_ms);
            for k in 0..args.pollers {
                let offset = spread * k as u32 / args.pollers.max(1) as u32;
                tasks.push(tokio::spawn(poller(
                    traffic.clone(),
                    ids.clone(),
                    k,
                    args.clone(),
                    offset,
                    until,
                )));
            }
            for k in 0..args.streamers {
                tasks.push(tokio::spawn(streamer(
                    traffic.clone(),
                    ids[k % ids.len()],
                    args.clone(),
                )));
            }
            for t in tasks {
                let _ = t.await;
            }
        })
    }))
}

fn auth_headers(api: &Api) -> reqwest::header::HeaderMap {
    let mut h = reqwest::header::HeaderMap::new();
    if let Some(t) = &api.token {
        if let Ok(v) = reqwest::header::HeaderValue::from_str(&format!("Bearer {t}")) {
            h.insert(reqwest::header::AUTHORIZATION, v);
        }
    }
    h
}

fn phase(api: &Api, body: &[u8], args: &LoadArgs, loaded: bool) -> Result<(Phase, Arc<Tally>)> {
    let ids = submit_all(api, body, args.jobs)?;
    wait_running(api, &ids)?;
    let tally = Arc::new(Tally::default());
    let stop = Arc::new(AtomicBool::new(false));
    let window = Duration::from_secs_f64(args.duration_s);
    let mut traffic = None;
    if loaded {
        let until = Instant::now() + window;
        traffic = Some(start_traffic(
            api,
            &ids,
            args,
            until,
            tally.clone(),
            stop.clone(),
        )?);
        // Let the streamers catch up with the history before measuring.
        std::thread::sleep(Duration::from_millis(500));
    }
    let c0 = args.server_pid.and_then(cpu_s);
    let s0 = steps_of(api, &ids)?;
    let t0 = Instant::now();
    std::thread::sleep(window);
    let s1 = steps_of(api, &ids)?;
    let window_s = t0.elapsed().as_secs_f64();
    let c1 = args.server_pid.and_then(cpu_s);
    let server_cores = c0
        .zip(c1)
        .map(|(a, b)| ((b.0 - a.0) / window_s, (b.1 - a.1) / window_s));
    stop.store(true, Ordering::Relaxed);
    let particles = finish(api, &ids)?;
    if let Some(h) = traffic {
        let _ = h.join();
    }
    let steps: Vec<u64> = s1.iter().zip(&s0).map(|(a, b)| a - b).collect();
    let ps: f64 = steps
        .iter()
        .zip(&particles)
        .map(|(s, p)| (*s as f64) * (*p as f64))
        .sum();
    Ok((
        Phase {
            particle_steps_per_s: ps / window_s,
            steps,
            window_s,
            server_cores,
        },
        tally,
    ))
}

pub fn run(api: &Api, args: &LoadArgs) -> Result<()> {
    if !is_loopback(&api.base) {
        return Err(other(format!(
            "load tests run against loopback addresses of this machine only (127.0.0.0/8, ::1, localhost), not {}",
            api.base
        )));
    }
    let body = std::fs::read(&args.scenario)
        .map_err(|e| other(format!("{}: {e}", args.scenario.display())))?;
    let baseline = if args.no_baseline {
        None
    } else {
        eprintln!(
            "unloaded window: {} job(s), {} s",
            args.jobs, args.duration_s
        );
        Some(phase(api, &body, args, false)?.0)
    };
    eprintln!(
        "loaded window: {} job(s), {} pollers every {} ms, {} streamers, {} s",
        args.jobs, args.pollers, args.poll_interval_ms, args.streamers, args.duration_s
    );
    let (loaded, tally) = phase(api, &body, args, true)?;
    let mut lat = tally
        .latencies_ms
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .clone();
    lat.sort_by(f64::total_cmp);
    let report = json!({
        "status": {
            "requests": lat.len(),
            "p50_ms": percentile(&lat, 50.0),
            "p99_ms": percentile(&lat, 99.0),
            "max_ms": lat.last().copied().unwrap_or(f64::NAN),
            "requests_per_s": lat.len() as f64 / loaded.window_s,
        },
        "streams": {
            "clients": args.streamers,
            "connections": tally.stream_connections.load(Ordering::Relaxed),
            "events": tally.stream_events.load(Ordering::Relaxed),
            "samples": tally.stream_samples.load(Ordering::Relaxed),
        },
        "errors": tally.errors.load(Ordering::Relaxed),
        "error_samples": *tally.error_samples.lock().unwrap_or_else(|p| p.into_inner()),
        "throughput": {
            "unloaded_particle_steps_per_s": baseline.as_ref().map(|b| b.particle_steps_per_s),
            "loaded_particle_steps_per_s": loaded.particle_steps_per_s,
            "loaded_over_unloaded": baseline.as_ref().map(|b| loaded.particle_steps_per_s / b.particle_steps_per_s),
            "unloaded_steps": baseline.as_ref().map(|b| b.steps.clone()),
            "loaded_steps": loaded.steps,
        },
        "window_s": loaded.window_s,
        "server_cores": {
            "unloaded_all": baseline.as_ref().and_then(|b| b.server_cores.map(|c| c.0)),
            "unloaded_http": baseline.as_ref().and_then(|b| b.server_cores.map(|c| c.1)),
            "loaded_all": loaded.server_cores.map(|c| c.0),
            "loaded_http": loaded.server_cores.map(|c| c.1),
        },
    });
    println!("{}", serde_json::to_string_pretty(&report).map_err(other)?);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_loopback_targets() {
        for ok in [
            "http://127.0.0.1:8080",
            "http://127.3.2.1",
            "http://localhost:1/",
            "http://[::1]:80",
        ] {
            assert!(is_loopback(ok), "{ok}");
        }
        for bad in [
            "http://10.0.0.1:8080",
            "http://192.168.1.1",
            "http://example.org",
            "http://[2001:db8::1]:80",
        ] {
            assert!(!is_loopback(bad), "{bad}");
        }
    }

    #[test]
    fn percentiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(percentile(&v, 50.0), 50.0);
        assert_eq!(percentile(&v, 99.0), 99.0);
        assert_eq!(percentile(&v, 100.0), 100.0);
        assert!(percentile(&[], 50.0).is_nan());
    }
}
