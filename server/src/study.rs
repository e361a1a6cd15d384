//! `rockcut-server study SCENARIO.json --vary resolution,dt,model --out DIR`:
//! run a family of variants of one scene and write `DIR/report.md` with the
//! speed/error front (`front.png`) and convergence plots.
//!
//! Families, each measured against its own finest member (the reference):
//! - `resolution`: particle radii × 1, ×√2, ×2 (the scenario's own radii are the
//!   finest); observed order of convergence of the mean forces in particle size;
//! - `dt`: time-step safety factor × ½, × 1, × 2 (capped at 0.9 of critical); the
//!   finest is half the scenario's step;
//! - `model`: `dem` against `hybrid` (the scenario's `scene.hybrid` block; the DEM
//!   variant drops it);
//! - `graded`: uniform radii against fine radii near the tool path and coarse
//!   ones below (linear and pick cutting);
//! - `dimension`: a 3D linear cut against its 2D counterpart, force per unit
//!   width and wall time (`study_dimension`).
//!
//! With `--seeds N` (1 … 64) every variant runs with N packing seeds, seed k
//! being replicate k of its ensemble (`ensemble::run_ensemble`, so the seeds
//! and statistics are an ensemble job's), one run at a time and seed-major
//! (wall times compare on a drifting host); the report (`study_report`) compares
//! the means over the seeds and gives their standard deviations, so that a
//! difference between variants can be told from the run-to-run scatter of a
//! single chaotic cut.
//!
//! Variants are edits of the scenario's JSON, so any scene kind whose rock has
//! `radius_min_m`/`radius_max_m` can be studied. Runs go to `DIR/runs/NAME/`
//! through the same `execute` path as jobs.
use crate::calibration::CalibrationStore;
use crate::ensemble::{run_ensemble, EnsembleOutcome, StopCheck};
use crate::execute::{execute, ExecConfig, Hooks, Outcome};
use crate::input::parse_scenario;
use crate::snapshots::RunFiles;
use crate::study_report::{report, Run};
use rockcut_proto::{Replicates, RunSummary, Scenario};
use serde_json::Value;
use std::path::Path;

struct Quiet;
impl Hooks for Quiet {}

/// One variant: its family, the value varied, its scenario.
pub(crate) struct Variant {
    pub family: &'static str,
    pub name: String,
    /// Particle radius scale, time-step safety factor, 0/1 for dem/hybrid or
    /// for 3D/2D.
    pub level: f64,
    pub label: String,
    pub scenario: Value,
}

/// Seed `k` of a variant: the scenario's seed + k.
fn with_seed(v: &Variant, k: u64) -> Result<Variant, String> {
    let mut scenario = v.scenario.clone();
    if k > 0 {
        // `seed` may be left out (it defaults to 0).
        let obj = scenario
            .as_object_mut()
            .ok_or("the scenario is not an object")?;
        let seed = obj.entry("seed").or_insert(Value::from(0u64));
        let s0 = seed.as_u64().ok_or("`seed` is not an unsigned integer")?;
        *seed = Value::from(
            s0.checked_add(k)
                .ok_or("`seed` + the number of --seeds passes 2^64 - 1")?,
        );
    }
    Ok(Variant {
        family: v.family,
        name: v.name.clone(),
        level: v.level,
        label: v.label.clone(),
        scenario,
    })
}

fn field<'a>(v: &'a mut Value, path: &[&str]) -> Result<&'a mut Value, String> {
    let mut cur = v;
    for (k, p) in path.iter().enumerate() {
        cur = cur
            .get_mut(*p)
            .ok_or_else(|| format!("the scenario has no `{}`", path[..=k].join(".")))?;
    }
    Ok(cur)
}

fn scale_number(v: &mut Value, path: &[&str], factor: f64) -> Result<(), String> {
    let f = field(v, path)?;
    let x = f
        .as_f64()
        .ok_or_else(|| format!("`{}` is not a number", path.join(".")))?;
    *f = Value::from(x * factor);
    Ok(())
}

fn safety_of(s: &Value) -> f64 {
    s.pointer("/run/time_step/safety_factor")
        .and_then(Value::as_f64)
        .unwrap_or(0.5)
}

fn set_safety(s: &mut Value, safety: f64) -> Result<(), String> {
    let run = field(s, &["run"])?;
    let obj = run
        .as_object_mut()
        .ok_or("`run` is not an object".to_string())?;
    let ts = obj
        .entry("time_step")
        .or_insert_with(|| Value::Object(Default::default()));
    ts.as_object_mut()
        .ok_or("`run.time_step` is not an object".to_string())?
        .insert("safety_factor".into(), Value::from(safety));
    Ok(())
}

/// The variants of the families asked for; `store`: where a macro rock's
/// calibration is read or stored (`dimension` derives its 2D rock from it).
fn variants(
    base: &Value,
    families: &[String],
    store: &CalibrationStore,
) -> Result<Vec<Variant>, String> {
    let mut out = Vec::new();
    for fam in families {
        match fam.as_str() {
            "resolution" => {
                for (k, scale) in [1.0, std::f64::consts::SQRT_2, 2.0].into_iter().enumerate() {
                    let mut s = base.clone();
                    scale_number(&mut s, &["scene", "rock", "radius_min_m"], scale)?;
                    scale_number(&mut s, &["scene", "rock", "radius_max_m"], scale)?;
                    out.push(Variant {
                        family: "resolution",
                        name: format!("resolution-{k}"),
                        level: scale,
                        label: format!("radii × {scale:.3}"),
                        scenario: s,
                    });
                }
            }
            "dt" => {
                let s0 = safety_of(base);
                for (k, f) in [0.5, 1.0, 2.0].into_iter().enumerate() {
                    let safety = (s0 * f).min(0.9);
                    let mut s = base.clone();
                    set_safety(&mut s, safety)?;
                    out.push(Variant {
                        family: "dt",
                        name: format!("dt-{k}"),
                        level: safety,
                        label: format!("safety {safety:.3} of critical"),
                        scenario: s,
                    });
                }
            }
            "model" => {
                if base.pointer("/scene/hybrid").is_none() {
                    return Err("--vary model: the scenario needs a `scene.hybrid` block \
                                (zone, overlap, element size), e.g. scenarios/pick-small-hybrid.json"
                        .into());
                }
                for (k, model) in ["dem", "hybrid"].into_iter().enumerate() {
                    let mut s = base.clone();
                    let scene = field(&mut s, &["scene"])?
                        .as_object_mut()
                        .ok_or("`scene` is not an object".to_string())?;
                    scene.insert("model".into(), Value::from(model));
                    if model == "dem" {
                        scene.remove("hybrid");
                    }
                    out.push(Variant {
                        family: "model",
                        name: format!("model-{model}"),
                        level: k as f64,
                        label: model.to_string(),
                        scenario: s,
                    });
                }
            }
            "graded" => {
                // Fine radii down to twice the tool's depth plus one particle
                // diameter, radii × 2 below (less where the ratio would pass 8).
                let num = |p: &str| base.pointer(p).and_then(Value::as_f64);
                let depth = num("/scene/depth_of_cut_m")
                    .or_else(|| num("/scene/penetration_m"))
                    .ok_or("--vary graded: the scene has no depth_of_cut_m or penetration_m")?;
                let (rmin, rmax) = (
                    num("/scene/rock/radius_min_m")
                        .ok_or("--vary graded: no scene.rock.radius_min_m")?,
                    num("/scene/rock/radius_max_m")
                        .ok_or("--vary graded: no scene.rock.radius_max_m")?,
                );
                let block_depth =
                    num("/scene/block_m/2").ok_or("--vary graded: no scene.block_m")?;
                let fine = (2.0 * depth + 4.0 * rmax).min(0.5 * block_depth);
                let factor = (8.0 * rmin / rmax).min(2.0);
                for (k, graded) in [false, true].into_iter().enumerate() {
                    let mut s = base.clone();
                    if graded {
                        field(&mut s, &["scene"])?
                            .as_object_mut()
                            .ok_or("`scene` is not an object".to_string())?
                            .insert(
                                "graded".into(),
                                serde_json::json!({ "fine_depth_m": fine, "coarse_factor": factor }),
                            );
                    }
                    out.push(Variant {
                        family: "graded",
                        name: format!("graded-{k}"),
                        level: k as f64,
                        label: if graded {
                            format!("fine {:.1} mm, coarse × {factor:.2}", fine * 1e3)
                        } else {
                            "uniform".into()
                        },
                        scenario: s,
                    });
                }
            }
            "dimension" => out.extend(crate::study_dimension::variants(base, store)?),
            other => {
                return Err(format!(
                    "--vary: unknown family `{other}` (resolution, dt, model, graded, dimension)"
                ))
            }
        }
    }
    Ok(out)
}

/// The summary of a run already in `dir` for exactly this scenario, if any.
fn finished_run(dir: &Path, scenario: &Value) -> Option<RunSummary> {
    let text = std::fs::read(dir.join("scenario.json")).ok()?;
    let stored = parse_scenario(&text).ok()?;
    if serde_json::to_value(&stored).ok()? != *scenario {
        return None;
    }
    serde_json::from_slice(&std::fs::read(dir.join("result.json")).ok()?).ok()
}

/// Seed `k` of variant `v` through the ensembles' machinery: a one-replicate
/// ensemble of the scenario at seed + k, whose replicate is exactly replicate
/// k of the variant's `seeds`-replicate ensemble (the plain scenario of
/// seed + k), so a study's seeds are an ensemble job's replicates. It runs into
/// `out/runs/NAME` (k = 0) or `out/runs/NAME-seedK`.
fn variant_seed(
    v: &Variant,
    scenario: &Scenario,
    k: usize,
    out: &Path,
    run_one: &(dyn Fn(usize, &Scenario, &Path) -> Outcome + Sync),
) -> Result<RunSummary, String> {
    let mut ens = scenario.clone();
    ens.seed += k as u64;
    ens.run.replicates = Replicates::Count(1);
    let dir = out.join("runs").join(if k == 0 {
        v.name.clone()
    } else {
        format!("{}-seed{k}", v.name)
    });
    let one = |_: usize, s: &Scenario, _stop: &StopCheck| run_one(k, s, &dir);
    match run_ensemble(&ens, 1, &one, &|_| {}) {
        EnsembleOutcome::Succeeded(mut r) if r.replicates.len() == 1 => Ok(r.replicates.remove(0)),
        EnsembleOutcome::Succeeded(_) => {
            Err(format!("variant {}: no result for seed +{k}", v.name))
        }
        EnsembleOutcome::Failed(e) => Err(format!("variant {}: {e}", v.name)),
        EnsembleOutcome::Cancelled | EnsembleOutcome::Interrupted => {
            Err(format!("variant {} was stopped", v.name))
        }
    }
}

/// Seed `k` of variant `v` (`s`, its scenario) into `dir`, or its result
/// already there with `reuse`.
fn run_seed(
    v: &Variant,
    k: usize,
    s: &Scenario,
    dir: &Path,
    cfg: &ExecConfig,
    reuse: bool,
) -> Outcome {
    let vk = match with_seed(v, k as u64) {
        Ok(vk) => vk,
        Err(e) => return Outcome::Failed(e),
    };
    if reuse {
        if let Some(summary) = finished_run(dir, &vk.scenario) {
            eprintln!("study: {} reused from {}", v.name, dir.display());
            return Outcome::Succeeded(summary);
        }
    }
    let text = serde_json::to_vec(&vk.scenario).unwrap_or_default();
    let written =
        std::fs::create_dir_all(dir).and_then(|_| std::fs::write(dir.join("scenario.json"), &text));
    if let Err(e) = written {
        return Outcome::Failed(format!("{}: {e}", dir.display()));
    }
    eprintln!("study: running {} ({}, seed +{k})", v.name, v.label);
    let outcome = execute(s, &RunFiles::new(dir), cfg, false, &mut Quiet);
    if let Outcome::Succeeded(summary) = &outcome {
        eprintln!(
            "study: {} done in {:.1} s wall ({} particles, {} steps)",
            v.name, summary.wall_time_s, summary.particles, summary.steps
        );
    }
    outcome
}

/// Where a variant's runs come from: its own scenario, or an earlier variant
/// with the same scenario (the study's scenario is in several families; it
/// runs once).
enum Source {
    Own(Box<Scenario>),
    SameAs(usize),
}

/// Each variant with its defaults written out (so that equal scenarios
/// compare equal) and where its runs come from; checks that its last seed
/// can be set.
fn plan(variants: Vec<Variant>, seeds: u64) -> Result<Vec<(Variant, Source)>, String> {
    let mut planned: Vec<(Variant, Source)> = Vec::new();
    for mut v in variants {
        let text = serde_json::to_vec(&v.scenario).map_err(|e| e.to_string())?;
        let scenario = parse_scenario(&text)
            .map_err(|e| format!("variant {}: invalid scenario at {e}", v.name))?;
        v.scenario = serde_json::to_value(&scenario).map_err(|e| e.to_string())?;
        with_seed(&v, seeds - 1)?;
        let same = planned
            .iter()
            .position(|(w, src)| matches!(src, Source::Own(_)) && w.scenario == v.scenario);
        let source = match same {
            Some(j) => {
                eprintln!(
                    "study: {} is the same scenario as {}",
                    v.name, planned[j].0.name
                );
                Source::SameAs(j)
            }
            None => Source::Own(Box::new(scenario)),
        };
        planned.push((v, source));
    }
    Ok(planned)
}

/// Every variant's own runs, seed-major: seed k of every variant before
/// seed k + 1 of any, so a host whose speed drifts during the study slows
/// every variant alike and their wall-time ratios stay fair (the rule for
/// benchmarks). Variants that share another's scenario get no runs here.
fn seed_major(
    planned: &[(Variant, Source)],
    seeds: usize,
    mut run: impl FnMut(&Variant, &Scenario, usize) -> Result<RunSummary, String>,
) -> Result<Vec<Vec<RunSummary>>, String> {
    let mut summaries: Vec<Vec<RunSummary>> = vec![Vec::new(); planned.len()];
    for k in 0..seeds {
        for (i, (v, source)) in planned.iter().enumerate() {
            if let Source::Own(scenario) = source {
                summaries[i].push(run(v, scenario, k)?);
            }
        }
    }
    Ok(summaries)
}

/// `reuse`: take the result of a variant already run into `out` (same scenario)
/// instead of running it again.
pub fn run(
    scenario_path: &Path,
    families: &[String],
    out: &Path,
    threads: usize,
    reuse: bool,
    seeds: u64,
) -> Result<(), String> {
    let bytes =
        std::fs::read(scenario_path).map_err(|e| format!("{}: {e}", scenario_path.display()))?;
    parse_scenario(&bytes)
        .map_err(|e| format!("{}: invalid scenario at {e}", scenario_path.display()))?;
    let base: Value = serde_json::from_slice(&bytes).map_err(|e| e.to_string())?;
    let mut unique: Vec<String> = Vec::new();
    for f in families {
        if !unique.contains(f) {
            unique.push(f.clone());
        }
    }
    if !(1..=64).contains(&seeds) {
        return Err(format!(
            "--seeds: {seeds} is not in [1, 64] (an ensemble's replicates)"
        ));
    }
    std::fs::create_dir_all(out.join("runs")).map_err(|e| format!("{}: {e}", out.display()))?;
    let cfg = ExecConfig {
        threads,
        checkpoint_every_s: None,
        checkpoint_every_intervals: None,
        limits: None,
        calibrations: Some(CalibrationStore::in_data_dir(out)),
    };
    let store = CalibrationStore::in_data_dir(out);
    let planned = plan(variants(&base, &unique, &store)?, seeds)?;
    let summaries = seed_major(&planned, seeds as usize, |v, scenario, k| {
        let run_one = |k: usize, s: &Scenario, dir: &Path| run_seed(v, k, s, dir, &cfg, reuse);
        variant_seed(v, scenario, k, out, &run_one)
    })?;
    let mut runs: Vec<Run> = Vec::new();
    for (i, (v, source)) in planned.iter().enumerate() {
        let own = match source {
            Source::Own(_) => &summaries[i],
            Source::SameAs(j) => &summaries[*j],
        };
        for (k, summary) in own.iter().enumerate() {
            let variant = with_seed(v, k as u64)?;
            runs.push(Run {
                variant,
                summary: summary.clone(),
            });
        }
    }
    let report = report(scenario_path, &runs, (seeds, threads), out, &store)?;
    std::fs::write(out.join("report.md"), report).map_err(|e| e.to_string())?;
    eprintln!("study: wrote {}", out.join("report.md").display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study_report::groups;

    /// A store the families without a calibration never touch.
    fn no_store() -> CalibrationStore {
        CalibrationStore::in_data_dir(Path::new("/nonexistent-study-store"))
    }

    #[test]
    fn seeds_are_consecutive_and_groups_give_mean_and_sample_sd() {
        let v = Variant {
            family: "model",
            name: "model-dem".into(),
            level: 0.0,
            label: "dem".into(),
            scenario: serde_json::json!({ "seed": 7 }),
        };
        let seeds: Vec<u64> = (0..3)
            .map(|k| with_seed(&v, k).unwrap().scenario["seed"].as_u64().unwrap())
            .collect();
        assert_eq!(seeds, vec![7, 8, 9]);
        let unseeded = Variant {
            scenario: serde_json::json!({}),
            ..with_seed(&v, 0).unwrap()
        };
        assert_eq!(with_seed(&unseeded, 2).unwrap().scenario["seed"], 2);
        let top = Variant {
            scenario: serde_json::json!({ "seed": u64::MAX }),
            ..with_seed(&v, 0).unwrap()
        };
        assert!(with_seed(&top, 1).is_err());
        let runs: Vec<Run> = [1.0, 3.0]
            .into_iter()
            .map(|d| Run {
                variant: with_seed(&v, 0).unwrap(),
                summary: RunSummary {
                    damaged_volume_m3: d,
                    wall_time_s: 2.0 * d,
                    ..Default::default()
                },
            })
            .collect();
        let g = groups(&runs);
        assert_eq!(g.len(), 1);
        let (name, mean, sd) = g[0].metrics().pop().unwrap();
        assert!(name.starts_with("damaged volume"));
        assert_eq!((mean, sd), (2.0, 2f64.sqrt()));
        assert_eq!(g[0].mean_of(|s| s.wall_time_s), 4.0);
    }

    /// A variant's seed k runs as replicate k of its ensemble would: seed + k
    /// into `runs/NAME` and `runs/NAME-seedK`.
    #[test]
    fn a_variants_seeds_are_an_ensembles_replicates() {
        let scenario: Scenario =
            serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap();
        let v = Variant {
            family: "dt",
            name: "dt-x1".into(),
            level: 1.0,
            label: "×1".into(),
            scenario: serde_json::to_value(&scenario).unwrap(),
        };
        let out = Path::new("/study");
        let seen = std::sync::Mutex::new(Vec::new());
        let fake = |k: usize, s: &Scenario, dir: &Path| {
            seen.lock().unwrap().push((k, s.seed, dir.to_path_buf()));
            assert!(s.run.replicates.is_single());
            Outcome::Succeeded(RunSummary {
                steps: s.seed,
                ..Default::default()
            })
        };
        let got: Vec<RunSummary> = (0..3)
            .map(|k| variant_seed(&v, &scenario, k, out, &fake).unwrap())
            .collect();
        let s0 = scenario.seed;
        assert_eq!(
            got.iter().map(|s| s.steps).collect::<Vec<_>>(),
            [s0, s0 + 1, s0 + 2]
        );
        let seen = seen.into_inner().unwrap();
        assert_eq!(seen.len(), 3);
        for (k, seed, dir) in seen {
            assert_eq!(seed, s0 + k as u64);
            let name = if k == 0 {
                "dt-x1".to_string()
            } else {
                format!("dt-x1-seed{k}")
            };
            assert_eq!(dir, out.join("runs").join(name));
        }
    }

    /// Seeds run seed-major across the variants (a drifting host slows all
    /// alike); a variant with another's scenario runs nothing of its own.
    #[test]
    fn seeds_run_seed_major_across_variants() {
        let scenario: Scenario =
            serde_json::from_str(include_str!("../../scenarios/tiny-cut.json")).unwrap();
        let v = |name: &str| Variant {
            family: "model",
            name: name.into(),
            level: 0.0,
            label: name.into(),
            scenario: serde_json::to_value(&scenario).unwrap(),
        };
        let planned = vec![
            (v("a"), Source::Own(Box::new(scenario.clone()))),
            (v("b"), Source::Own(Box::new(scenario.clone()))),
            (v("c"), Source::SameAs(0)),
        ];
        let mut order = Vec::new();
        let got = seed_major(&planned, 3, |v, _, k| {
            order.push(format!("{}{k}", v.name));
            Ok(RunSummary::default())
        })
        .unwrap();
        assert_eq!(order, ["a0", "b0", "a1", "b1", "a2", "b2"]);
        assert_eq!(got.iter().map(Vec::len).collect::<Vec<_>>(), [3, 3, 0]);
    }

    #[test]
    fn variants_edit_the_radii_and_the_step_and_name_a_missing_field() {
        let base: Value = serde_json::json!({
            "scene": { "rock": { "radius_min_m": 0.001, "radius_max_m": 0.0015 } },
            "run": { "time_step": { "safety_factor": 0.5 } }
        });
        let v = variants(&base, &["resolution".into(), "dt".into()], &no_store()).unwrap();
        assert_eq!(v.len(), 6);
        let r = v[2]
            .scenario
            .pointer("/scene/rock/radius_min_m")
            .unwrap()
            .as_f64()
            .unwrap();
        assert!((r - 0.002).abs() < 1e-15);
        let s: Vec<f64> = v[3..].iter().map(|v| safety_of(&v.scenario)).collect();
        assert_eq!(s, vec![0.25, 0.5, 0.9]);
        let e = variants(
            &serde_json::json!({"scene": {}}),
            &["resolution".into()],
            &no_store(),
        )
        .err()
        .unwrap();
        assert!(e.contains("scene.rock"), "{e}");
        assert!(variants(&base, &["colour".into()], &no_store()).is_err());
    }
}
