//! rockcut-server: the HTTP service, the local runner and the benchmark.
//!
//! Map: `api` (routes, handlers, errors) · `stream` (SSE) · `jobs` (queue,
//! workers, cancel) · `store` (SQLite) · `execute` (one run into a directory) ·
//! `snapshots` (MCAP, checkpoint encoding) · `vtk` · `input` (scenario parsing) ·
//! `local_run` · `dashboard` · `openapi` · `bench` · `auth` (tokens, callers) ·
//! `limits` (what one job may ask) · `queue` (fair share, priorities) ·
//! `datalock` (one server per data directory) · `net` (listener: connection caps, timeouts) ·
//! `worker` (a node that only runs jobs of a shared store; leases in `jobs/lease`).
use clap::{Parser, Subcommand};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

mod api;
mod auth;
mod bench;
mod bench_plane;
mod calibration;
mod dashboard;
mod datalock;
mod downloads;
mod ensemble;
mod etag;
mod execute;
mod exports;
mod fem_snapshot;
// One font module for the client's and the server's plots, beside the font it embeds.
#[path = "../../assets/fonts/font.rs"]
mod font;
mod frames;
#[cfg(test)]
mod fuzz_tests;
mod history;
#[cfg(test)]
mod http_tests;
mod idempotency;
mod input;
mod jobs;
mod limits;
mod local_run;
mod maps;
mod metrics;
mod net;
mod openapi;
mod paging;
mod parquet_file;
mod plane_run;
mod queue;
mod routes;
mod snapshots;
#[cfg(test)]
mod stop_tests;
mod store;
mod stream;
mod study;
mod study_dimension;
mod study_front;
mod study_replot;
mod study_report;
#[cfg(test)]
mod table_tests;
mod thread_probe;
mod vtk;
mod worker;

#[derive(Parser)]
#[command(name = "rockcut-server", version, about = "rockcut simulation service")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Settings of `serve`. Every flag can also come from the environment
/// (`ROCKCUT_BIND`, `ROCKCUT_DATA`, ...), e.g. a systemd `EnvironmentFile`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on; port 0 picks a free port (the bound address is printed).
    #[arg(long, env = "ROCKCUT_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,
    /// Data directory: the SQLite store and one folder per job (with a
    /// shared store: the same directory on every node, e.g. an NFS mount).
    #[arg(long, env = "ROCKCUT_DATA", default_value = "./rockcut-data")]
    pub data: PathBuf,
    /// Store shared by several nodes, `postgres://USER[:PASSWORD]@HOST[:PORT]/DB`
    /// (default: the embedded SQLite store in --data, one server).
    #[arg(long, env = "ROCKCUT_STORE")]
    pub store: Option<String>,
    #[command(flatten)]
    pub node: NodeArgs,
    /// Jobs run at the same time (with a shared store, 0: an API node only).
    #[arg(long, env = "ROCKCUT_JOBS", default_value_t = 1)]
    pub jobs: usize,
    /// Threads of each job's pool (default: all cores / jobs).
    #[arg(long, env = "ROCKCUT_THREADS_PER_JOB")]
    pub threads_per_job: Option<usize>,
    /// Checkpoint a running job after this much wall time, s.
    #[arg(long, env = "ROCKCUT_CHECKPOINT_INTERVAL_S", default_value_t = 30.0)]
    pub checkpoint_interval_s: f64,
    /// Also checkpoint every this many force intervals.
    #[arg(long, env = "ROCKCUT_CHECKPOINT_EVERY_SAMPLES")]
    pub checkpoint_every_samples: Option<u64>,
    /// Require bearer tokens: on unless `--auth off` is given, whatever the bind address.
    #[arg(long, env = "ROCKCUT_AUTH", value_enum, default_value = "on")]
    pub auth: auth::AuthMode,
    /// Lifetime of a dashboard session cookie, s.
    #[arg(long, env = "ROCKCUT_SESSION_MAX_AGE_S", default_value_t = 43_200,
          value_parser = clap::value_parser!(u64).range(1..=31_536_000))]
    pub session_max_age_s: u64,
    /// Clients reach the server over TLS (a proxy in front): cookies get `Secure`.
    #[arg(long, env = "ROCKCUT_BEHIND_TLS")]
    pub behind_tls: bool,
    /// Delete finished jobs (their rows and files) this many days after they ended.
    #[arg(long, env = "ROCKCUT_RETAIN_DAYS")]
    pub retain_days: Option<f64>,
    /// A job that was running when the server died this many times in a row
    /// (no checkpoint between) is failed and never picked up again.
    #[arg(long, env = "ROCKCUT_MAX_JOB_CRASHES", default_value_t = 2,
          value_parser = clap::value_parser!(u32).range(1..))]
    pub max_job_crashes: u32,
    #[command(flatten)]
    pub limits: limits::Limits,
    #[command(flatten)]
    pub http: net::HttpLimits,
    #[command(flatten)]
    pub downloads: downloads::DownloadArgs,
}

/// A node of a shared store: its lease and its name.
#[derive(clap::Args, Debug, Clone)]
pub struct NodeArgs {
    /// A job claimed by a node is resumed by another when the node has not
    /// renewed its lease for this long, s (a shared store only).
    #[arg(long, env = "ROCKCUT_LEASE_S", default_value_t = jobs::SharedNode::DEFAULT_LEASE_S,
          value_parser = parse_lease_s)]
    pub lease_s: f64,
    /// This node's name in the store's leases (default: HOSTNAME-PID).
    #[arg(long, env = "ROCKCUT_NODE")]
    pub node_name: Option<String>,
}

impl NodeArgs {
    pub fn shared_node(&self) -> jobs::SharedNode {
        let name = self
            .node_name
            .clone()
            .unwrap_or_else(jobs::SharedNode::default_name);
        let mut node = jobs::SharedNode::named(&name);
        node.lease_s = self.lease_s;
        node
    }
}

fn parse_lease_s(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if (0.2..=3600.0).contains(&v) => Ok(v),
        Ok(v) => Err(format!("lease_s must be within 0.2…3600 s, got {v}")),
        Err(e) => Err(format!("lease_s: {e}")),
    }
}

// Parsed once at start-up: the size of `Serve` costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Serve the HTTP API, the dashboard and the job queue.
    Serve(ServeArgs),
    /// Run jobs of a shared store only (no HTTP): claim, run, checkpoint,
    /// finish; any number of workers on any machines sharing --data.
    Worker(worker::WorkerArgs),
    /// Exit 0 when the server on this address answers `GET /healthz` with 200
    /// (the container HEALTHCHECK; needs no token and no curl).
    Healthcheck {
        /// The server's bind address (0.0.0.0 is reached over loopback).
        #[arg(long, env = "ROCKCUT_BIND", default_value = "127.0.0.1:8080")]
        bind: SocketAddr,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 3)]
        timeout_s: u64,
    },
    /// API tokens of a server's data directory: create, list, revoke.
    Token {
        #[command(subcommand)]
        command: auth::TokenCommand,
    },
    /// Run one scenario without HTTP; writes result.json, forces.csv, snapshots.mcap
    /// and the ParaView series (series.pvd, particles_NNNN.vtu, fem_NNNN.vtu, tools_NNNN.vtp).
    Run {
        scenario: PathBuf,
        #[arg(long, short)]
        out: PathBuf,
        /// Data directory whose stored calibrations (DATA/calibrations) a macro rock reuses.
        #[arg(long, env = "ROCKCUT_DATA", default_value = "./rockcut-data")]
        data: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
    },
    /// Run variants of one scenario (resolution, time step, model) and write
    /// DIR/report.md with the speed/error front and convergence orders.
    Study {
        #[arg(required_unless_present = "replot")]
        scenario: Option<PathBuf>,
        /// Families to vary, comma-separated: resolution, dt, model, graded,
        /// dimension (a 3D linear cut against its 2D counterpart).
        #[arg(long, value_delimiter = ',', default_value = "resolution,dt")]
        vary: Vec<String>,
        #[arg(long, short)]
        out: PathBuf,
        /// Worker threads per run (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Reuse variants already run into OUT (same scenario) instead of running them again.
        #[arg(long)]
        reuse: bool,
        /// Run nothing: draw OUT/front.png again from the figures of OUT/report.md.
        #[arg(long)]
        replot: bool,
        /// Run every variant with this many seeds (the scenario's seed, +1, …) and
        /// compare means over them, with their standard deviations.
        #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=64))]
        seeds: u64,
    },
    /// Calibrate the macro rock of a scenario (or a bare rock material) alone:
    /// progress on stderr, then one JSON line of each property's target,
    /// achieved and rel_error, the micro-parameters and the wall time.
    Calibrate {
        file: PathBuf,
        /// Also write the whole calibration to OUT/calibration.json.
        #[arg(long, short)]
        out: Option<PathBuf>,
        /// Data directory whose calibration store (DATA/calibrations) is read and filled.
        #[arg(long, env = "ROCKCUT_DATA", default_value = "./rockcut-data")]
        data: PathBuf,
    },
    /// Print the scenario JSON Schema (`rockcut-server schema > scenarios/schema.json`).
    Schema,
    /// Run the bonded-block benchmark and print one JSON line.
    Bench {
        /// Use this packing (`x y z r` per line, metres) instead of generating one.
        #[arg(long)]
        packing: Option<PathBuf>,
        /// Time K steps of this scenario instead of the bonded block (wall time per simulated ms).
        #[arg(long, conflicts_with = "packing")]
        scenario: Option<PathBuf>,
        #[arg(long, default_value_t = 40_000)]
        particles: usize,
        #[arg(long, default_value_t = 200)]
        steps: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// With --scenario: run this many steps untimed first (to time mid-cut).
        #[arg(long, default_value_t = 0, requires = "scenario")]
        skip_steps: u64,
        /// 2: the bonded block of discs in the plane (`bench_plane`); 3 (default): spheres.
        #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u8).range(2..=3))]
        dimension: u8,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match try_main(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rockcut-server: {e}");
            ExitCode::FAILURE
        }
    }
}

fn init_tracing() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
}

fn try_main(cli: Cli) -> Result<(), String> {
    match cli.command {
        Command::Serve(args) => {
            init_tracing();
            api::serve(args)
        }
        Command::Worker(args) => {
            init_tracing();
            worker::run(args)
        }
        Command::Token { command } => auth::token_command(command),
        Command::Healthcheck { bind, timeout_s } => {
            net::healthcheck(bind, std::time::Duration::from_secs(timeout_s.max(1)))
        }
        Command::Schema => {
            print!("{}", openapi::scenario_schema_file());
            Ok(())
        }
        Command::Calibrate { file, out, data } => {
            let line = calibration::command(&file, &data, out.as_deref())?;
            println!("{line}");
            Ok(())
        }
        Command::Run {
            scenario,
            out,
            data,
            threads,
            quiet,
        } => local_run::run(
            &scenario,
            &out,
            &data,
            threads.unwrap_or_else(default_threads),
            quiet,
        ),
        Command::Study {
            scenario,
            vary,
            out,
            threads,
            reuse,
            replot,
            seeds,
        } => match (replot, scenario) {
            (true, _) => study_replot::replot(&out),
            (false, scenario) => study::run(
                &scenario.unwrap_or_default(),
                &vary,
                &out,
                threads.unwrap_or_else(default_threads),
                reuse,
                seeds,
            ),
        },
        Command::Bench {
            dimension: 2,
            particles,
            steps,
            threads,
            ..
        } => {
            let threads = threads.unwrap_or_else(default_threads);
            println!("{}", bench_plane::run(particles, steps, threads)?);
            Ok(())
        }
        Command::Bench {
            packing,
            scenario: Some(file),
            steps,
            threads,
            skip_steps,
            ..
        } => {
            let threads = threads.unwrap_or_else(default_threads);
            let out = bench::scene(&file, skip_steps, steps, threads)?;
            println!("{out}");
            let _ = packing;
            Ok(())
        }
        Command::Bench {
            packing,
            scenario: None,
            particles,
            steps,
            threads,
            ..
        } => {
            let threads = threads.unwrap_or_else(default_threads);
            let out = bench::run(&bench::BenchArgs {
                packing: packing.as_deref(),
                particles,
                steps,
                threads,
            })?;
            println!("{out}");
            Ok(())
        }
    }
}
