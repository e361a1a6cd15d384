//! Crack and energy histories, as LAMMPS thermo output or PFC's crack
//! monitoring give them: every bond break (`breaks.csv`, MCAP `/breaks`) and
//! the energy terms at every force interval (`energy.csv`, MCAP `/energy`).
//!
//! `/breaks` and `/energy` are written at each force interval (the engine's
//! [`Observer::interval`](rockcut_engine::observer::Observer::interval));
//! `energy.csv` as the run goes (cut back to the checkpoint's time on a
//! resume, so a resumed run writes the same rows); `breaks.csv` at the end
//! from the simulation's break events, which checkpoints carry.
use rockcut_engine::bonds::{BreakEvent, BreakMode};
use rockcut_engine::simulation::Simulation;
use rockcut_proto::{CutterSample, EnergyReport};
use serde_json::json;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

pub const TOPIC_BREAKS: &str = "/breaks";
pub const TOPIC_ENERGY: &str = "/energy";

pub const BREAKS_CSV_HEADER: &str = "time_s,x_m,y_m,z_m,mode,particle_i,particle_j,released_j\n";

pub const ENERGY_CSV_HEADER: &str = "time_s,step,kinetic_j,bond_strain_j,contact_strain_j,damping_dissipated_j,friction_dissipated_j,bond_break_released_j,tool_work_j,boundary_work_j,gravity_work_j,removed_j,worn_j,fem_kinetic_j,fem_strain_j,coupling_strain_j,error\n";

pub const TOPIC_CUTTERS: &str = "/cutters";

pub const CUTTERS_CSV_HEADER: &str = "time_s,tool,cutter,normal_n,rolling_n,side_n,spin_rad_s\n";

/// One `cutters.csv` row (the tool name quoted RFC 4180 style when it holds a
/// comma, quote or line break, as in `forces.csv`).
pub fn cutters_csv_row(s: &CutterSample) -> String {
    let tool = if s.tool.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.tool.replace('"', "\"\""))
    } else {
        s.tool.clone()
    };
    format!(
        "{},{tool},{},{},{},{},{}\n",
        s.time_s, s.cutter, s.normal_n, s.rolling_n, s.side_n, s.spin_rad_s
    )
}

/// The samples of `cutters.csv` rows (as [`cutters_csv_row`] wrote them).
pub fn parse_cutters_csv(text: &str) -> Result<Vec<CutterSample>, String> {
    crate::parquet_file::csv_records(text)?
        .into_iter()
        .map(|f| {
            let num = |k: usize| -> Result<f64, String> {
                f.get(k)
                    .ok_or_else(|| format!("cutters.csv row {f:?}: missing field {k}"))?
                    .parse()
                    .map_err(|e| format!("cutters.csv row {f:?}: {e}"))
            };
            Ok(CutterSample {
                time_s: num(0)?,
                tool: f.get(1).cloned().unwrap_or_default(),
                cutter: num(2)? as u32,
                normal_n: num(3)?,
                rolling_n: num(4)?,
                side_n: num(5)?,
                spin_rad_s: num(6)?,
            })
        })
        .collect()
}

/// `cutters.csv` to append to (as [`open_energy_csv`]).
pub fn open_cutters_csv(
    path: &std::path::Path,
    resumed_at: Option<f64>,
) -> std::io::Result<std::io::BufWriter<std::fs::File>> {
    open_history_csv(path, CUTTERS_CSV_HEADER, resumed_at)
}

pub fn cutters_channel<W: Write + Seek>(w: &mut mcap::Writer<W>) -> Result<u16, mcap::McapError> {
    channel(
        w,
        TOPIC_CUTTERS,
        "rockcut.CutterLoads",
        include_str!("schemas/CutterLoads.json"),
    )
}

/// The `/cutters` message of one interval's samples.
pub fn cutters_message(samples: &[CutterSample]) -> Vec<u8> {
    let cutters: Vec<serde_json::Value> = samples
        .iter()
        .map(|s| {
            json!({
                "tool": s.tool,
                "cutter": s.cutter,
                "normal_n": s.normal_n,
                "rolling_n": s.rolling_n,
                "side_n": s.side_n,
                "spin_rad_s": s.spin_rad_s,
            })
        })
        .collect();
    let time_s = samples.first().map_or(0.0, |s| s.time_s);
    json!({ "time_s": time_s, "cutters": cutters })
        .to_string()
        .into_bytes()
}

fn mode(m: BreakMode) -> &'static str {
    match m {
        BreakMode::Tension => "tension",
        BreakMode::Shear => "shear",
        BreakMode::Removed => "removed",
    }
}

/// The two particles of the broken bond.
fn pair(sim: &Simulation, e: &BreakEvent) -> (u32, u32) {
    sim.bonds
        .as_ref()
        .and_then(|b| b.params.get(e.bond as usize))
        .map_or((u32::MAX, u32::MAX), |p| (p.i, p.j))
}

pub fn breaks_csv_row(sim: &Simulation, e: &BreakEvent) -> String {
    let (i, j) = pair(sim, e);
    let [x, y, z] = e.position_m;
    format!(
        "{},{x},{y},{z},{},{i},{j},{}\n",
        e.time_s,
        mode(e.mode),
        e.released_j
    )
}

/// Every break of the run, in the order they happened.
pub fn breaks_csv(sim: &Simulation) -> String {
    let mut out = BREAKS_CSV_HEADER.to_string();
    for e in sim.bonds.iter().flat_map(|b| &b.events) {
        out.push_str(&breaks_csv_row(sim, e));
    }
    out
}

fn energy_terms(r: &EnergyReport) -> [f64; 15] {
    [
        r.kinetic_j,
        r.bond_strain_j,
        r.contact_strain_j,
        r.damping_dissipated_j,
        r.friction_dissipated_j,
        r.bond_break_released_j,
        r.tool_work_j,
        r.boundary_work_j,
        r.gravity_work_j,
        r.removed_j,
        r.worn_j,
        r.fem_kinetic_j,
        r.fem_strain_j,
        r.coupling_strain_j,
        r.error,
    ]
}

/// The energy ledger at this interval (as of its last energy check).
pub fn energy_csv_row(sim: &Simulation) -> String {
    let mut row = format!("{},{}", sim.time_s, sim.step);
    for v in energy_terms(&sim.energy.last) {
        row.push_str(&format!(",{v}"));
    }
    row.push('\n');
    row
}

/// `energy.csv` as it was when the checkpoint at `time_s` was taken: the
/// header and the rows up to that time (a resumed run writes the rest again).
#[cfg(test)]
pub fn energy_csv_upto(text: &str, time_s: f64) -> String {
    csv_upto(ENERGY_CSV_HEADER, text, time_s)
}

/// A history CSV (`header`, then rows starting with their time) cut back to
/// the rows at or before `time_s`.
fn csv_upto(header: &str, text: &str, time_s: f64) -> String {
    let mut out = header.to_string();
    for line in text.lines().skip(1) {
        let t = line.split(',').next().and_then(|t| t.parse::<f64>().ok());
        match t {
            Some(t) if t <= time_s => {
                out.push_str(line);
                out.push('\n');
            }
            _ => break,
        }
    }
    out
}

/// `energy.csv` to append to: new with its header, or, resuming from a
/// checkpoint at `resumed_at` s, cut back to that time.
pub fn open_energy_csv(
    path: &std::path::Path,
    resumed_at: Option<f64>,
) -> std::io::Result<std::io::BufWriter<std::fs::File>> {
    open_history_csv(path, ENERGY_CSV_HEADER, resumed_at)
}

fn open_history_csv(
    path: &std::path::Path,
    header: &str,
    resumed_at: Option<f64>,
) -> std::io::Result<std::io::BufWriter<std::fs::File>> {
    let text = match resumed_at {
        Some(t) => csv_upto(
            header,
            &std::fs::read_to_string(path).unwrap_or_default(),
            t,
        ),
        None => header.to_string(),
    };
    let mut f = std::fs::File::create(path)?;
    f.write_all(text.as_bytes())?;
    Ok(std::io::BufWriter::new(f))
}

fn channel<W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    topic: &str,
    schema_name: &str,
    schema: &str,
) -> Result<u16, mcap::McapError> {
    let s = w.add_schema(schema_name, "jsonschema", schema.as_bytes())?;
    w.add_channel(s, topic, "json", &BTreeMap::new())
}

pub fn breaks_channel<W: Write + Seek>(w: &mut mcap::Writer<W>) -> Result<u16, mcap::McapError> {
    channel(
        w,
        TOPIC_BREAKS,
        "rockcut.BondBreak",
        include_str!("schemas/BondBreak.json"),
    )
}

pub fn energy_channel<W: Write + Seek>(w: &mut mcap::Writer<W>) -> Result<u16, mcap::McapError> {
    channel(
        w,
        TOPIC_ENERGY,
        "rockcut.Energy",
        include_str!("schemas/Energy.json"),
    )
}

/// The `/breaks` messages of the events from `first` on, and one `/energy`
/// message: (channel, time s, JSON) for the MCAP writer.
pub fn interval_messages<W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    sim: &Simulation,
    first: usize,
) -> Result<Vec<(u16, f64, Vec<u8>)>, mcap::McapError> {
    let mut out = Vec::new();
    let events = sim.bonds.as_ref().map_or(&[][..], |b| &b.events[..]);
    if events.len() > first {
        let ch = breaks_channel(w)?;
        for e in &events[first..] {
            let (i, j) = pair(sim, e);
            let msg = json!({
                "time_s": e.time_s,
                "position_m": e.position_m,
                "mode": mode(e.mode),
                "particles": [i, j],
                "released_j": e.released_j,
            });
            out.push((ch, e.time_s, msg.to_string().into_bytes()));
        }
    }
    let mut energy = serde_json::to_value(&sim.energy.last).unwrap_or_default();
    energy["time_s"] = sim.time_s.into();
    energy["step"] = sim.step.into();
    out.push((
        energy_channel(w)?,
        sim.time_s,
        energy.to_string().into_bytes(),
    ));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_csv_is_cut_back_to_the_checkpoint_time() {
        let text = format!("{ENERGY_CSV_HEADER}1e-6,1,0\n2e-6,2,0\n3e-6,3,0\n");
        assert_eq!(
            energy_csv_upto(&text, 2e-6),
            format!("{ENERGY_CSV_HEADER}1e-6,1,0\n2e-6,2,0\n")
        );
        assert_eq!(energy_csv_upto("", 1.0), ENERGY_CSV_HEADER);
        assert_eq!(ENERGY_CSV_HEADER.split(',').count(), 2 + 15);
    }
}

/// A small cut through `execute`: the histories agree with the result.
#[cfg(test)]
mod run_tests {
    use super::*;
    use crate::execute::{execute, ExecConfig, Hooks, Outcome};
    use crate::snapshots::{read_messages, RunFiles};
    use rockcut_proto::{RunSummary, Scenario};

    struct NoHooks;
    impl Hooks for NoHooks {}

    /// Fails the run after finishing step 1 (result.json written, a checkpoint
    /// still on disk), as a crash there would.
    struct CrashAfterResult;
    impl Hooks for CrashAfterResult {
        fn finishing(&mut self, step: u32) -> Result<(), crate::snapshots::Error> {
            match step {
                1 => Err("injected crash".into()),
                _ => Ok(()),
            }
        }
    }

    fn small_cut() -> Scenario {
        let mut s: Scenario =
            serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap();
        s.run.duration_s = 0.002;
        s
    }

    fn cfg() -> ExecConfig {
        ExecConfig {
            threads: 1,
            checkpoint_every_s: None,
            checkpoint_every_intervals: Some(5),
            limits: None,
            calibrations: None,
        }
    }

    fn topic_count(files: &RunFiles, topic: &str) -> usize {
        read_messages(&files.mcap())
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic == topic)
            .count()
    }

    #[test]
    fn breaks_and_energy_histories_agree_with_the_result() {
        let root = std::env::temp_dir().join(format!("rockcut-hist-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let files = RunFiles::new(root.join("whole"));
        let Outcome::Succeeded(summary) =
            execute(&small_cut(), &files, &cfg(), false, &mut NoHooks)
        else {
            panic!("the small cut runs")
        };
        let breaks = std::fs::read_to_string(files.breaks_csv()).unwrap();
        assert!(breaks.starts_with(BREAKS_CSV_HEADER));
        let rows: Vec<&str> = breaks.lines().skip(1).collect();
        assert!(summary.bonds_broken > 0, "the cut breaks bonds");
        assert_eq!(rows.len(), summary.bonds_broken);
        let tension = rows.iter().filter(|r| r.contains(",tension,")).count();
        assert_eq!(tension, summary.bonds_broken_tension);
        assert_eq!(topic_count(&files, TOPIC_BREAKS), summary.bonds_broken);

        let energy = std::fs::read_to_string(files.energy_csv()).unwrap();
        let last: Vec<f64> = energy
            .lines()
            .last()
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        let r: RunSummary =
            serde_json::from_slice(&std::fs::read(files.result()).unwrap()).unwrap();
        assert_eq!(last[0], r.simulated_time_s);
        assert_eq!(last[1], r.steps as f64);
        for (k, (got, want)) in last[2..].iter().zip(energy_terms(&r.energy)).enumerate() {
            // Both are the shortest round-trip decimal of the same f64.
            assert_eq!(*got, want, "energy.csv column {}", k + 2);
        }
        let intervals = energy.lines().count() - 1;
        assert_eq!(topic_count(&files, TOPIC_ENERGY), intervals);
        let forces = std::fs::read_to_string(files.forces_csv()).unwrap();
        let tools = r.tools.len().max(1);
        assert_eq!(
            intervals * tools,
            forces.lines().count() - 1,
            "a row per interval"
        );

        // A crash after result.json resumes from the checkpoint to the same histories.
        let again = RunFiles::new(root.join("crashed"));
        let crashed = execute(&small_cut(), &again, &cfg(), true, &mut CrashAfterResult);
        assert!(matches!(crashed, Outcome::Failed(_)), "{crashed:?}");
        let resumed = execute(&small_cut(), &again, &cfg(), true, &mut NoHooks);
        assert!(matches!(resumed, Outcome::Succeeded(_)), "{resumed:?}");
        assert_eq!(std::fs::read_to_string(again.energy_csv()).unwrap(), energy);
        assert_eq!(std::fs::read_to_string(again.breaks_csv()).unwrap(), breaks);
        assert_eq!(topic_count(&again, TOPIC_BREAKS), summary.bonds_broken);
        let _ = std::fs::remove_dir_all(&root);
    }
}
