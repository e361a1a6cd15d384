//! The calibration phase of a job, of `rockcut-server run` and of
//! `rockcut-server calibrate`: the engine's [`calibrate`] behind a store in the
//! data directory, `DATA/calibrations/<sha256 of the canonical input JSON>.json`
//! (written to a temporary file, then renamed into place), so a restart or
//! another job with the same rock reuses it instead of calibrating again.
//!
//! The key is the SHA-256 of the engine's `CalibrationInput` as serde_json
//! writes it (fields in declaration order, floats in their shortest round-trip
//! form): equal keys ⇔ equal inputs. A stored file that is unreadable or holds
//! another input is ignored (and overwritten by the next calibration). Two jobs
//! calibrating the same rock at the same moment both calibrate (the results are
//! identical: the calibration is deterministic); nothing is locked.
use rockcut_engine::calibrate::{CalibrationStep, TENSILE_STRENGTH, UCS};
use rockcut_engine::calibrate::{POISSON_RATIO, YOUNG_MODULUS};
use rockcut_engine::{calibrate, Calibration, CalibrationInput, Cancel, EngineError};
use rockcut_proto::Scenario;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// The stored calibrations of one data directory.
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationStore {
    dir: PathBuf,
}

/// Distinguishes the temporary files of concurrent writers in one process.
static TEMP_SEQUENCE: AtomicU64 = AtomicU64::new(0);

impl CalibrationStore {
    /// The store of the data directory `data` (`DATA/calibrations`).
    pub fn in_data_dir(data: &Path) -> CalibrationStore {
        CalibrationStore {
            dir: data.join("calibrations"),
        }
    }

    /// The store of 2D calibrations (`plane::calibrate`), beside this one:
    /// the same input calibrates another rock in the plane.
    pub fn plane(&self) -> CalibrationStore {
        CalibrationStore {
            dir: self.dir.join("plane"),
        }
    }

    /// The file that holds (or will hold) the calibration of `input`.
    pub fn path_of(&self, input: &CalibrationInput) -> PathBuf {
        self.dir.join(format!("{}.json", key(input)))
    }

    /// The stored calibration of `input`, if there is a readable one.
    pub fn load(&self, input: &CalibrationInput) -> Option<Calibration> {
        let path = self.path_of(input);
        let bytes = std::fs::read(&path).ok()?;
        match serde_json::from_slice::<Calibration>(&bytes) {
            Ok(c) if &c.input == input => Some(c),
            Ok(_) => {
                tracing::warn!("{}: holds another rock's calibration", path.display());
                None
            }
            Err(e) => {
                tracing::warn!("{}: unreadable calibration ({e})", path.display());
                None
            }
        }
    }

    /// Store `c` under its input's key: a temporary file renamed into place, so
    /// a reader never sees half a file.
    pub fn save(&self, c: &Calibration) -> std::io::Result<PathBuf> {
        std::fs::create_dir_all(&self.dir)?;
        let path = self.path_of(&c.input);
        let seq = TEMP_SEQUENCE.fetch_add(1, Ordering::Relaxed);
        let tmp = self.dir.join(format!(
            ".{}.{}-{seq}.tmp",
            key(&c.input),
            std::process::id()
        ));
        let text = serde_json::to_vec_pretty(c).map_err(std::io::Error::other)?;
        std::fs::write(&tmp, text)?;
        std::fs::rename(&tmp, &path).inspect_err(|_| {
            let _ = std::fs::remove_file(&tmp);
        })?;
        Ok(path)
    }
}

/// Hex SHA-256 of the canonical JSON of `input`.
pub fn key(input: &CalibrationInput) -> String {
    let canonical = serde_json::to_vec(input).expect("a calibration input serialises");
    Sha256::digest(&canonical)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A calibration and whether it was computed now (false: read from the store).
pub struct Obtained {
    pub calibration: Calibration,
    pub computed: bool,
}

/// The calibration of `input`: from `store` when it holds one, else computed
/// (each virtual test reported to `progress`) and stored. A failure to store
/// is logged, not fatal: the calibration is still good for this run.
pub fn obtain(
    store: Option<&CalibrationStore>,
    input: &CalibrationInput,
    cancel: Cancel,
    progress: &mut dyn FnMut(&CalibrationStep),
) -> Result<Obtained, EngineError> {
    obtain_by(store, input, cancel, progress, calibrate)
}

/// The calibration function of [`obtain`] and [`obtain_plane`].
type Calibrate = fn(
    &CalibrationInput,
    Cancel,
    &mut dyn FnMut(&CalibrationStep),
) -> Result<Calibration, EngineError>;

/// [`obtain`] in the plane: the 2D calibration, in `store`'s [`CalibrationStore::plane`].
pub fn obtain_plane(
    store: Option<&CalibrationStore>,
    input: &CalibrationInput,
    cancel: Cancel,
    progress: &mut dyn FnMut(&CalibrationStep),
) -> Result<Obtained, EngineError> {
    let plane = store.map(CalibrationStore::plane);
    let f: Calibrate = rockcut_engine::plane::calibrate::calibrate_plane;
    obtain_by(plane.as_ref(), input, cancel, progress, f)
}

fn obtain_by(
    store: Option<&CalibrationStore>,
    input: &CalibrationInput,
    cancel: Cancel,
    progress: &mut dyn FnMut(&CalibrationStep),
    calibrate: Calibrate,
) -> Result<Obtained, EngineError> {
    if let Some(c) = store.and_then(|s| s.load(input)) {
        return Ok(Obtained {
            calibration: c,
            computed: false,
        });
    }
    let calibration = calibrate(input, cancel, progress)?;
    if let Some(s) = store {
        if let Err(e) = s.save(&calibration) {
            tracing::warn!("cannot store the calibration in {}: {e}", s.dir.display());
        }
    }
    Ok(Obtained {
        calibration,
        computed: true,
    })
}

/// The store of `ROCKCUT_DATA` (default `./rockcut-data`), as `serve`, `run`
/// and `calibrate` default to it.
pub fn default_store() -> CalibrationStore {
    let data = std::env::var_os("ROCKCUT_DATA").unwrap_or_else(|| "./rockcut-data".into());
    CalibrationStore::in_data_dir(Path::new(&data))
}

/// The calibration a scenario's build needs (None: micro-parameters), through
/// the [`default_store`]; for tools that build directly (bench).
pub fn for_scenario(scenario: &Scenario) -> Result<Option<Calibration>, String> {
    let Some(input) = rockcut_engine::calibration_input(scenario) else {
        return Ok(None);
    };
    let store = default_store();
    eprintln!(
        "calibrating the rock (or reading {})",
        store.path_of(&input).display()
    );
    obtain(Some(&store), &input, &rockcut_engine::never, &mut |_| {})
        .map(|o| Some(o.calibration))
        .map_err(|e| format!("cannot calibrate the rock: {e}"))
}

/// The one JSON line `rockcut-server calibrate` prints: each property's fit
/// under its scenario name, the micro-parameters and the wall time.
pub fn summary_line(c: &Calibration, wall_time_s: f64) -> Value {
    let mut line = serde_json::Map::new();
    for name in [YOUNG_MODULUS, POISSON_RATIO, UCS, TENSILE_STRENGTH] {
        if let Some(f) = c.fit(name) {
            line.insert(name.into(), json!(f));
        }
    }
    // Properties added later (other bond laws) follow the four.
    for (name, f) in &c.properties {
        line.entry(name.clone()).or_insert_with(|| json!(f));
    }
    // With a K_IC target: the strength scale that met it and the mean radius
    // at which all five targets hold together.
    if let Some(t) = &c.toughness {
        line.insert("toughness".into(), json!(t));
    }
    line.insert("micro_parameters".into(), json!(c.micro_parameters));
    line.insert("converged".into(), json!(c.converged));
    line.insert("wall_time_s".into(), json!(wall_time_s));
    Value::Object(line)
}

/// `rockcut-server calibrate FILE.json [--out DIR]`: calibrate the rock of FILE
/// (a scenario whose rock has macro properties, or a bare rock material) through
/// the store of `data`; progress lines go to stderr, the summary line is
/// returned. With `out`, the whole calibration is also written to
/// `OUT/calibration.json`.
pub fn command(file: &Path, data: &Path, out: Option<&Path>) -> Result<Value, String> {
    let bytes = std::fs::read(file).map_err(|e| format!("{}: {e}", file.display()))?;
    let input = input_of_file(&bytes).map_err(|e| format!("{}: {e}", file.display()))?;
    let store = CalibrationStore::in_data_dir(data);
    let t0 = Instant::now();
    let mut tests = 0;
    let obtained = obtain(Some(&store), &input, &rockcut_engine::never, &mut |s| {
        tests += 1;
        eprintln!(
            "calibrate: test {tests} {} E_bond {:.4e} Pa -> E {:?} Pa, nu {:?}, strength {:.4e} Pa ({} steps, {:.1} s)",
            s.stage, s.bond.modulus_pa, s.young_modulus_pa, s.poisson_ratio, s.strength_pa, s.steps, s.wall_time_s
        );
    })
    .map_err(|e| format!("calibration failed: {e}"))?;
    let c = &obtained.calibration;
    eprintln!(
        "calibrate: {} {}",
        if obtained.computed {
            "stored in"
        } else {
            "reused"
        },
        store.path_of(&input).display()
    );
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let path = dir.join("calibration.json");
        let text = serde_json::to_vec_pretty(c).map_err(|e| e.to_string())?;
        std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(summary_line(c, t0.elapsed().as_secs_f64()))
}

/// The calibration input of a scenario file's rock or of a bare rock material.
fn input_of_file(bytes: &[u8]) -> Result<CalibrationInput, String> {
    let value: Value = serde_json::from_slice(bytes).map_err(|e| format!("not JSON: {e}"))?;
    if value.get("scene").is_some() {
        let scenario: Scenario =
            crate::input::parse_scenario(bytes).map_err(|e| format!("invalid scenario at {e}"))?;
        return rockcut_engine::calibration_input(&scenario).ok_or_else(|| {
            "scene.rock.model: the scenario's rock has micro-parameters (or none): nothing to calibrate".into()
        });
    }
    let rock: rockcut_proto::RockMaterial =
        serde_json::from_value(value).map_err(|e| format!("neither a scenario nor a rock: {e}"))?;
    CalibrationInput::of(&rock)
        .ok_or_else(|| "model: the rock has micro-parameters: nothing to calibrate".into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rockcut_proto::{MacroProperties, RockMaterial, RockModel};

    fn input(density: f64) -> CalibrationInput {
        CalibrationInput::of(&RockMaterial {
            density_kg_m3: density,
            radius_min_m: 0.002,
            radius_max_m: 0.003,
            model: RockModel::Macro(MacroProperties::default()),
            joints: Vec::new(),
            materials: Vec::new(),
            layers: Vec::new(),
        })
        .unwrap()
    }

    #[test]
    fn keys_differ_exactly_when_inputs_do() {
        assert_eq!(key(&input(2630.0)), key(&input(2630.0)));
        assert_ne!(key(&input(2630.0)), key(&input(2630.0 + 1e-9)));
        assert_eq!(key(&input(2630.0)).len(), 64);
    }

    #[test]
    fn a_file_of_another_input_or_unreadable_is_not_used() {
        let dir = std::env::temp_dir().join(format!("rockcut-calstore-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = CalibrationStore::in_data_dir(&dir);
        std::fs::create_dir_all(dir.join("calibrations")).unwrap();
        std::fs::write(store.path_of(&input(1.0)), b"{ half a fi").unwrap();
        assert!(store.load(&input(1.0)).is_none());
        assert!(store.load(&input(2.0)).is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Hears the phases of a run and stops it once the build starts.
    #[derive(Default)]
    struct Phases {
        seen: Vec<rockcut_proto::JobPhase>,
        lab_tests: u32,
    }

    impl crate::execute::Hooks for Phases {
        fn phase(&mut self, phase: rockcut_proto::JobPhase) {
            self.seen.push(phase);
        }
        fn calibrating(&mut self, p: &rockcut_proto::CalibrationProgress) {
            self.lab_tests = p.lab_tests;
        }
        fn cancel_requested(&self) -> bool {
            self.seen.contains(&rockcut_proto::JobPhase::Building)
        }
    }

    fn mtime(p: &Path) -> std::time::SystemTime {
        std::fs::metadata(p).unwrap().modified().unwrap()
    }

    /// `calibrate` on pick-small prints the four fits, stores the calibration;
    /// a job of the same rock then reuses it (no lab test, the file untouched),
    /// a different rock calibrates and is stored beside it.
    #[test]
    fn the_command_prints_its_line_and_stored_calibrations_are_reused() {
        use rockcut_engine::calibrate::{POISSON_RATIO, TENSILE_STRENGTH, UCS, YOUNG_MODULUS};
        let dir = std::env::temp_dir().join(format!("rockcut-calcmd-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/pick-small.json");
        let line = command(&file, &dir, Some(&dir.join("out"))).unwrap();
        let text = line.to_string();
        assert!(!text.contains('\n'));
        let v: Value = serde_json::from_str(&text).unwrap();
        for name in [YOUNG_MODULUS, POISSON_RATIO, UCS, TENSILE_STRENGTH] {
            let f = |k: &str| {
                v[name][k]
                    .as_f64()
                    .unwrap_or_else(|| panic!("{name}.{k}: {v}"))
            };
            assert!(f("target") > 0.0 && f("achieved") > 0.0, "{name}");
            assert!((f("rel_error") - (f("achieved") / f("target") - 1.0)).abs() < 1e-12);
        }
        assert!(
            v["micro_parameters"]["bond"]["modulus_pa"]
                .as_f64()
                .unwrap()
                > 0.0
        );
        assert!(v["wall_time_s"].as_f64().unwrap() > 0.0);
        // Tolerance 5 % on E, as the calibration promises.
        assert!(
            v[YOUNG_MODULUS]["rel_error"].as_f64().unwrap().abs() < 0.05,
            "{v}"
        );
        assert!(dir.join("out/calibration.json").exists());

        let bytes = std::fs::read(&file).unwrap();
        let scenario = crate::input::parse_scenario(&bytes).unwrap();
        let input = rockcut_engine::calibration_input(&scenario).unwrap();
        let store = CalibrationStore::in_data_dir(&dir);
        let stored = store.path_of(&input);
        let written = mtime(&stored);

        // A job of the same rock: calibrating phase, no lab test, then the build.
        let cfg = crate::execute::ExecConfig {
            threads: 1,
            checkpoint_every_s: None,
            checkpoint_every_intervals: None,
            limits: None,
            calibrations: Some(store.clone()),
        };
        let files = crate::snapshots::RunFiles::new(dir.join("job"));
        let mut hooks = Phases::default();
        let out = crate::execute::execute(&scenario, &files, &cfg, false, &mut hooks);
        assert!(
            matches!(out, crate::execute::Outcome::Cancelled(None)),
            "{out:?}"
        );
        use rockcut_proto::JobPhase::{Building, Calibrating};
        assert_eq!(hooks.seen, vec![Calibrating, Building]);
        assert_eq!(hooks.lab_tests, 0, "calibrated again");
        assert_eq!(
            mtime(&stored),
            written,
            "the stored calibration was rewritten"
        );

        // Another rock (denser): calibrated, stored under its own key.
        let other = CalibrationInput {
            density_kg_m3: input.density_kg_m3 + 100.0,
            ..input.clone()
        };
        let mut tests = 0;
        let o = obtain(Some(&store), &other, &rockcut_engine::never, &mut |_| {
            tests += 1
        })
        .unwrap();
        assert!(o.computed && tests > 0);
        assert_eq!(o.calibration.input, other);
        assert!(store.path_of(&other).exists() && store.path_of(&other) != stored);
        assert_eq!(store.load(&input).unwrap().input, input);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
