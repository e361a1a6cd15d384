//! rockcut: the command-line client of rockcut-server (proto and HTTP only).
//!
//! Exit codes: [`http::EXIT_CODES`] (0 success · 1 refused or failed · 2 bad
//! usage · 3 the server cannot be reached · 4 the job ended failed or
//! cancelled · 5 no such job).
use clap::{Parser, Subcommand};
use http::{follow_forces, Api, CliError, Result, StreamEvent};
use indicatif::{ProgressBar, ProgressStyle};
use rockcut_proto::job::{forces_csv_row, FORCES_CSV_HEADER};
use rockcut_proto::{ForceHistory, ForceSample, Job, JobList, JobState};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

mod config;
// One font module for the client's and the server's plots, beside the font it embeds.
#[path = "../../assets/fonts/font.rs"]
mod font;
mod http;
mod load;
mod plot;

#[derive(Parser)]
#[command(
    name = "rockcut",
    version,
    about = "Client of the rockcut simulation server",
    after_help = http::EXIT_CODES
)]
struct Cli {
    /// Server base URL (else `server` in the config file, else http://127.0.0.1:8080).
    #[arg(long, global = true, env = "ROCKCUT_SERVER")]
    server: Option<String>,
    /// API token, sent as `Authorization: Bearer` (else `token` in the config
    /// file: $ROCKCUT_CONFIG or ~/.config/rockcut/config.toml).
    #[arg(long, global = true, env = "ROCKCUT_TOKEN", hide_env_values = true)]
    token: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Submit a scenario file; prints the job id.
    Submit {
        file: PathBuf,
        /// Higher runs first.
        #[arg(long, default_value_t = 0)]
        priority: i32,
        /// Then watch it to its end (exit 4 unless it succeeds).
        #[arg(long)]
        follow: bool,
        /// Run this many packing seeds (seed, seed + 1, …) as one ensemble job,
        /// overriding the file's `run.replicates` (1 … 64).
        #[arg(long)]
        replicates: Option<u32>,
    },
    /// List jobs, newest first, a page at a time (the next page's cursor is printed to stderr).
    List {
        /// Only jobs in this state (queued, running, succeeded, failed, cancelled).
        #[arg(long)]
        state: Option<String>,
        /// Jobs in this page (1 to 10000).
        #[arg(long, default_value_t = 100)]
        limit: u32,
        /// Start after the page that printed this cursor.
        #[arg(long)]
        cursor: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Show one job.
    Status {
        id: u64,
        #[arg(long)]
        json: bool,
    },
    /// Print a finished job's result.json (the run summary, SI units).
    Result { id: u64 },
    /// Progress bar of a job until it ends, driven by its force stream (SSE,
    /// resumed with Last-Event-ID after a dropped connection); exit 4 unless it succeeds.
    Watch { id: u64 },
    /// Print the force history.
    Forces {
        id: u64,
        /// Keep printing samples as they arrive (SSE), to the end of the job
        /// (an ensemble's mean: each sample as first reached, over the
        /// replicates there then; `forces ID` after the end gives the final mean).
        #[arg(long)]
        follow: bool,
        /// CSV (`time_s,tool,fx_n,...`) instead of a table.
        #[arg(long)]
        csv: bool,
        /// Write the history to FILE as Parquet (the CSV's columns) instead of printing it.
        #[arg(long, value_name = "FILE", conflicts_with_all = ["follow", "csv"])]
        parquet: Option<PathBuf>,
        /// Replicate k (from 0) of an ensemble job; without it an ensemble
        /// prints its replicate-averaged history.
        #[arg(long)]
        replicate: Option<u64>,
    },
    /// Cancel a queued or running job.
    Cancel { id: u64 },
    /// Delete a finished job and all its files on the server. A queued or
    /// running job is refused unless --cancel (then it is cancelled first).
    Delete {
        id: u64,
        #[arg(long)]
        cancel: bool,
    },
    /// Download the job's MCAP file, or its snapshots as VTK files.
    Download {
        id: u64,
        /// Where to write the MCAP file.
        #[arg(short, long, required_unless_present = "vtk")]
        output: Option<PathBuf>,
        /// Write the ParaView series: DIR/series.pvd, particles_NNNN.vtu,
        /// fem_NNNN.vtu (hybrid runs) and tools_NNNN.vtp.
        #[arg(long, value_name = "DIR")]
        vtk: Option<PathBuf>,
    },
    /// Plot the force history to a PNG (fx red, fy green, fz blue against time, with a legend).
    Plot {
        id: u64,
        #[arg(short, long, default_value = "forces.png")]
        output: PathBuf,
        #[arg(long, default_value_t = 1200)]
        width: u32,
        #[arg(long, default_value_t = 700)]
        height: u32,
    },
    /// Print the JSON Schema of a scenario.
    Schema,
    /// Print a shell completion script: `rockcut completions bash > /etc/bash_completion.d/rockcut`.
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Load test (loopback servers only): while jobs run, many clients poll
    /// status and follow force streams; prints latency and error counts as JSON.
    Load(load::LoadArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rockcut: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn other(e: impl std::fmt::Display) -> CliError {
    CliError::Other(e.to_string())
}

fn run(cli: Cli) -> Result<()> {
    if let Command::Completions { shell } = cli.command {
        let mut cmd = <Cli as clap::CommandFactory>::command();
        clap_complete::generate(shell, &mut cmd, "rockcut", &mut std::io::stdout());
        return Ok(());
    }
    let file = config::load().map_err(other)?;
    let server = cli
        .server
        .or(file.server)
        .unwrap_or_else(|| config::DEFAULT_SERVER.to_string());
    let token = cli.token.or(file.token).filter(|t| !t.is_empty());
    let api = Api::new(&server, token.as_deref())?;
    match cli.command {
        Command::Submit {
            file,
            priority,
            follow,
            replicates,
        } => {
            let body =
                std::fs::read(&file).map_err(|e| other(format!("{}: {e}", file.display())))?;
            let body = match replicates {
                Some(n) => with_replicates(&body, n)
                    .map_err(|e| other(format!("{}: {e}", file.display())))?,
                None => body,
            };
            let job: Job = api.post_json(&format!("/v1/jobs?priority={priority}"), body)?;
            println!("{}", job.id);
            eprintln!("submitted job {} ({})", job.id, job.state);
            if follow {
                watch(&api, job.id)?;
            }
            Ok(())
        }
        Command::List {
            state,
            limit,
            cursor,
            json,
        } => list(&api, state, limit, cursor, json),
        Command::Result { id } => {
            let text = api.text(&format!("/v1/jobs/{id}/result"))?;
            let v: serde_json::Value = serde_json::from_str(&text).map_err(other)?;
            println!("{}", serde_json::to_string_pretty(&v).map_err(other)?);
            Ok(())
        }
        Command::Status { id, json } => {
            let j: Job = api.json(&format!("/v1/jobs/{id}"))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&j).map_err(other)?);
            } else {
                print_status(&j);
                if j.ensemble.is_some() && j.state == JobState::Succeeded {
                    let r: serde_json::Value = api.json(&format!("/v1/jobs/{id}/result"))?;
                    print_ensemble_quantities(&r);
                }
            }
            Ok(())
        }
        Command::Watch { id } => watch(&api, id),
        Command::Forces {
            parquet: Some(path),
            id,
            replicate,
            ..
        } => {
            let query = replicate.map_or_else(String::new, |k| format!("&replicate={k}"));
            save(
                &api,
                &format!("/v1/jobs/{id}/forces?format=parquet{query}"),
                &path,
            )
        }
        Command::Forces {
            id,
            follow,
            csv,
            replicate,
            ..
        } => forces(&api, id, follow, csv, replicate),
        Command::Cancel { id } => {
            let j: Job = api.post_json(&format!("/v1/jobs/{id}/cancel"), Vec::new())?;
            eprintln!(
                "job {id}: {}",
                if j.state == JobState::Running {
                    "cancel requested"
                } else {
                    j.state.as_str()
                }
            );
            Ok(())
        }
        Command::Delete { id, cancel } => {
            let q = if cancel { "?cancel=true" } else { "" };
            api.delete(&format!("/v1/jobs/{id}{q}"))?;
            eprintln!("job {id}: deleted");
            Ok(())
        }
        Command::Download { id, output, vtk } => download(&api, id, output, vtk),
        Command::Plot {
            id,
            output,
            width,
            height,
        } => {
            let h: ForceHistory = api.json(&format!("/v1/jobs/{id}/forces"))?;
            plot::plot_forces(&h.samples, &output, (width.max(64), height.max(64)))
                .map_err(other)?;
            eprintln!("wrote {} ({} samples)", output.display(), h.samples.len());
            Ok(())
        }
        Command::Load(args) => load::run(&api, &args),
        Command::Completions { .. } => Ok(()),
        Command::Schema => {
            let v: serde_json::Value = api.json("/v1/schema/scenario")?;
            println!("{}", serde_json::to_string_pretty(&v).map_err(other)?);
            Ok(())
        }
    }
}

fn print_status(j: &Job) {
    let p = &j.progress;
    println!("job {}  {}  ({})", j.id, j.state, j.name);
    println!(
        "  progress     {:.1}%  step {}/{}",
        100.0 * p.fraction,
        p.step,
        p.total_steps
    );
    println!("  simulated    {:.6e} s", p.simulated_time_s);
    println!(
        "  wall         {:.2} s{}",
        p.wall_time_s,
        p.eta_s
            .map(|e| format!("  ETA {e:.1} s"))
            .unwrap_or_default()
    );
    println!("  energy error {:.3e}", p.energy_error);
    println!("  bonds broken {}", p.bonds_broken);
    println!(
        "  samples      {}   snapshots {}",
        p.force_samples, p.snapshots
    );
    if j.resumes > 0 {
        println!("  resumed      {} time(s)", j.resumes);
    }
    if let Some(e) = &j.error {
        println!("  error        {e}");
    }
    if let Some(e) = &j.ensemble {
        println!(
            "  replicates   {} done, {} running, at most {}",
            e.replicates_done, e.replicates_running, e.replicates_max
        );
        if let Some(t) = &e.target {
            println!("  target       {} = {}", t.quantity, mean_ci(&t.stat));
        }
    }
}

/// `mean ± half-width [low, high] (n = N)` of a 95 % interval.
fn mean_ci(s: &rockcut_proto::EnsembleStat) -> String {
    format!(
        "{:.4e} ± {:.3e}  [{:.4e}, {:.4e}]  (95 % CI, n = {})",
        s.mean,
        0.5 * (s.ci95_high - s.ci95_low),
        s.ci95_low,
        s.ci95_high,
        s.n
    )
}

/// The main quantities of an ensemble's result with their 95 % intervals:
/// every tool's mean forces (natural axes where the scene has them), bonds
/// broken, damaged volume, energy error.
fn print_ensemble_quantities(result: &serde_json::Value) {
    let Some(q) = result["ensemble"]["quantities"].as_object() else {
        return;
    };
    let main = |name: &str| {
        (name.starts_with("tools.") && name.contains("mean_force_n"))
            || matches!(
                name,
                "bonds_broken" | "damaged_volume_m3" | "energy_balance_error"
            )
    };
    println!("  ensemble means (Student-t 95 % intervals):");
    for (name, v) in q.iter().filter(|(n, _)| main(n)) {
        if let Ok(s) = serde_json::from_value::<rockcut_proto::EnsembleStat>(v.clone()) {
            println!("    {name:<36} {}", mean_ci(&s));
        }
    }
}

/// The scenario file's bytes with `run.replicates` set to `n`.
fn with_replicates(body: &[u8], n: u32) -> std::result::Result<Vec<u8>, String> {
    let mut v: serde_json::Value =
        serde_json::from_slice(body).map_err(|e| format!("not JSON: {e}"))?;
    let run = v
        .get_mut("run")
        .and_then(|r| r.as_object_mut())
        .ok_or("no `run` object to set replicates in")?;
    run.insert("replicates".into(), serde_json::json!(n));
    serde_json::to_vec(&v).map_err(|e| e.to_string())
}

fn ended(j: &Job) -> Result<()> {
    match j.state {
        JobState::Succeeded => {
            eprintln!(
                "job {} succeeded: {} steps, {:.2} s wall",
                j.id, j.progress.step, j.progress.wall_time_s
            );
            Ok(())
        }
        s => Err(CliError::JobEnded(format!(
            "job {} {s}{}",
            j.id,
            j.error
                .as_deref()
                .map(|e| format!(": {e}"))
                .unwrap_or_default()
        ))),
    }
}

/// A progress bar fed by the job's force stream: every batch shows the
/// latest force, and the percentage is refreshed from the job at most once a
/// second while batches arrive (no polling loop); the stream's `end` ends it.
fn watch(api: &Api, id: u64) -> Result<()> {
    let bar = ProgressBar::new(1000);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {percent:>3}% {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut job: Job = api.json(&format!("/v1/jobs/{id}"))?;
    let mut refreshed = std::time::Instant::now();
    let mut force = String::new();
    show_progress(&bar, &job, &force);
    follow_forces(api, id, None, |ev| {
        if let StreamEvent::Forces(b) = ev {
            if let Some(s) = b.samples.last() {
                force = format!(
                    "  {} F=({:.3e}, {:.3e}, {:.3e}) N",
                    s.tool, s.force_n[0], s.force_n[1], s.force_n[2]
                );
            }
            if refreshed.elapsed() >= Duration::from_secs(1) {
                job = api.json(&format!("/v1/jobs/{id}"))?;
                refreshed = std::time::Instant::now();
            }
            show_progress(&bar, &job, &force);
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    ended(&api.json(&format!("/v1/jobs/{id}"))?)
}

fn show_progress(bar: &ProgressBar, j: &Job, force: &str) {
    let p = &j.progress;
    bar.set_position((p.fraction * 1000.0).round() as u64);
    let eta = p
        .eta_s
        .map(|e| format!("ETA {e:.1}s"))
        .unwrap_or_else(|| "ETA ?".into());
    bar.set_message(format!(
        "{} step {}/{} {eta}{force}",
        j.state, p.step, p.total_steps
    ));
}

/// One page of the job list; the cursor of the next one goes to stderr.
fn list(
    api: &Api,
    state: Option<String>,
    limit: u32,
    cursor: Option<String>,
    json: bool,
) -> Result<()> {
    let mut q = vec![format!("limit={limit}")];
    if let Some(s) = &state {
        q.push(format!("state={s}"));
    }
    if let Some(c) = &cursor {
        q.push(format!("cursor={c}"));
    }
    let list: JobList = api.json(&format!("/v1/jobs?{}", q.join("&")))?;
    if json {
        println!("{}", serde_json::to_string_pretty(&list).map_err(other)?);
    } else {
        println!(
            "{:>6}  {:<10} {:>6}  {:>9}  name",
            "id", "state", "done", "wall_s"
        );
        for j in &list.jobs {
            println!(
                "{:>6}  {:<10} {:>5.1}%  {:>9.2}  {}",
                j.id,
                j.state.as_str(),
                100.0 * j.progress.fraction,
                j.progress.wall_time_s,
                j.name
            );
        }
    }
    if let Some(c) = list.next.as_deref().and_then(cursor_of) {
        eprintln!("more: rockcut list --limit {limit} --cursor {c}");
    }
    Ok(())
}

/// The `cursor` of a `next` link.
fn cursor_of(link: &str) -> Option<String> {
    let (_, query) = link.split_once('?')?;
    query
        .split('&')
        .find_map(|kv| kv.strip_prefix("cursor="))
        .map(str::to_string)
}

fn table_row(s: &ForceSample) -> String {
    format!(
        "{:>14.6e} {:<12} {:>13.5e} {:>13.5e} {:>13.5e} {:>13.5e} {:>13.5e} {:>13.5e}\n",
        s.time_s,
        s.tool,
        s.force_n[0],
        s.force_n[1],
        s.force_n[2],
        s.torque_nm[0],
        s.torque_nm[1],
        s.torque_nm[2]
    )
}

fn forces(api: &Api, id: u64, follow: bool, csv: bool, replicate: Option<u64>) -> Result<()> {
    let query = replicate.map(|k| format!("replicate={k}"));
    let out = std::io::stdout();
    let mut out = out.lock();
    let w = |out: &mut std::io::StdoutLock, s: &str| out.write_all(s.as_bytes()).map_err(other);
    let header = if csv {
        FORCES_CSV_HEADER.to_string()
    } else {
        format!(
            "{:>14} {:<12} {:>13} {:>13} {:>13} {:>13} {:>13} {:>13}\n",
            "time_s", "tool", "fx_n", "fy_n", "fz_n", "tx_nm", "ty_nm", "tz_nm"
        )
    };
    if !follow {
        if csv {
            return w(
                &mut out,
                &api.text(&format!(
                    "/v1/jobs/{id}/forces?format=csv{}",
                    query.as_ref().map(|q| format!("&{q}")).unwrap_or_default()
                ))?,
            );
        }
        let h: ForceHistory = api.json(&format!(
            "/v1/jobs/{id}/forces{}",
            query.as_ref().map(|q| format!("?{q}")).unwrap_or_default()
        ))?;
        w(&mut out, &header)?;
        for s in &h.samples {
            w(&mut out, &table_row(s))?;
        }
        return Ok(());
    }
    w(&mut out, &header)?;
    let mut end = None;
    // An ensemble's mean stream sends a sample again when another replicate
    // reaches it: print each index once, as first reached.
    let mut printed = 0u64;
    follow_forces(api, id, replicate, |ev| {
        match ev {
            StreamEvent::Forces(b) => {
                let skip = printed.saturating_sub(b.first) as usize;
                printed = printed.max(b.first + b.samples.len() as u64);
                for s in b.samples.iter().skip(skip) {
                    w(
                        &mut out,
                        &if csv { forces_csv_row(s) } else { table_row(s) },
                    )?;
                }
                out.flush().map_err(other)?;
            }
            StreamEvent::End(e) => end = Some(e.clone()),
        }
        Ok(())
    })?;
    match end {
        Some(e) if e.state != JobState::Succeeded => Err(CliError::JobEnded(format!(
            "job {id} {}{}",
            e.state,
            e.error.map(|m| format!(": {m}")).unwrap_or_default()
        ))),
        _ => Ok(()),
    }
}

/// Save the body of GET `url` to `path` (through `path.part`, renamed when whole).
fn save(api: &Api, url: &str, path: &std::path::Path) -> Result<()> {
    let mut resp = api.get_long(url, None)?;
    let tmp = path.with_extension("part");
    let mut f =
        std::fs::File::create(&tmp).map_err(|e| other(format!("{}: {e}", tmp.display())))?;
    let n = resp
        .copy_to(&mut f)
        .map_err(|e| other(format!("download: {e}")))?;
    f.sync_all().map_err(other)?;
    std::fs::rename(&tmp, path).map_err(|e| other(format!("{}: {e}", path.display())))?;
    eprintln!("wrote {} ({n} bytes)", path.display());
    Ok(())
}

fn download(api: &Api, id: u64, output: Option<PathBuf>, vtk: Option<PathBuf>) -> Result<()> {
    if let Some(path) = output {
        save(api, &format!("/v1/jobs/{id}/snapshots.mcap"), &path)?;
    }
    if let Some(dir) = vtk {
        download_series(api, id, &dir)?;
    }
    Ok(())
}

/// The ParaView series of a job into `dir`: `series.pvd` and every file it names.
fn download_series(api: &Api, id: u64, dir: &std::path::Path) -> Result<()> {
    let pvd = api.text(&format!("/v1/jobs/{id}/snapshots/series.pvd"))?;
    let names: Vec<&str> = pvd
        .split("file=\"")
        .skip(1)
        .filter_map(|rest| rest.split('"').next())
        .collect();
    if names.is_empty() {
        return Err(other(format!("job {id} has no snapshots yet")));
    }
    std::fs::create_dir_all(dir).map_err(|e| other(format!("{}: {e}", dir.display())))?;
    for name in &names {
        // The server names files particles_NNNN.vtu etc.; nothing else is written.
        if name.contains('/') || name.contains('\\') || name.starts_with('.') {
            return Err(other(format!("series.pvd names an unsafe file {name:?}")));
        }
        let text = api.text(&format!("/v1/jobs/{id}/snapshots/{name}"))?;
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|e| other(format!("{}: {e}", p.display())))?;
    }
    let p = dir.join("series.pvd");
    std::fs::write(&p, &pvd).map_err(|e| other(format!("{}: {e}", p.display())))?;
    eprintln!(
        "wrote series.pvd and {} file(s) to {}",
        names.len(),
        dir.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn help_lists_the_exit_codes_and_they_map_from_errors() {
        let help = Cli::command().render_long_help().to_string();
        for line in http::EXIT_CODES.lines() {
            assert!(help.contains(line.trim()), "help lacks {line:?}");
        }
        let api = |status| CliError::Api {
            status,
            error: Box::new(rockcut_proto::ApiError::new(status, "x", "y", None)),
        };
        assert_eq!(api(404).exit_code(), 5);
        assert_eq!(api(422).exit_code(), 1);
        assert_eq!(CliError::Connect("x".into()).exit_code(), 3);
        assert_eq!(CliError::JobEnded("x".into()).exit_code(), 4);
        let usage = Cli::try_parse_from(["rockcut", "nope"]).err().unwrap();
        assert_eq!(usage.exit_code(), 2);
    }

    #[test]
    fn completions_name_the_subcommands() {
        for shell in [
            clap_complete::Shell::Bash,
            clap_complete::Shell::Zsh,
            clap_complete::Shell::Fish,
        ] {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "rockcut", &mut out);
            let text = String::from_utf8(out).unwrap();
            for sub in ["submit", "watch", "list", "completions"] {
                assert!(text.contains(sub), "{shell}: no {sub}");
            }
        }
    }

    #[test]
    fn the_cursor_comes_from_the_next_link() {
        assert_eq!(
            cursor_of("/v1/jobs?state=queued&limit=2&cursor=41").as_deref(),
            Some("41")
        );
        assert_eq!(cursor_of("/v1/jobs?limit=2"), None);
    }
}
