//! `study --vary dimension`: a 3D linear-cutting scene against its 2D
//! counterparts (the cut in plane strain), compared by force per unit width
//! and wall time over the study's seeds (means ± standard errors).
//!
//! The counterpart rule ([`plane_counterparts`]): the 3D scenario with
//! `dimension: 2` and `thickness_m: 1` (forces per metre), everything else
//! kept — block x and z (the block's y extent has no role in the plane), radii,
//! density, cutter radius (its circle section; the tip width and V profile are
//! the 3D cutter's only), penetration, speed, cutting length, tool contact,
//! damping, run and seed. A micro rock keeps its micro-parameters. A macro
//! rock gives two counterparts: the micro-parameters of its 3D calibration
//! (the one the 3D run reads from the same store) and the macro rock itself,
//! calibrated in the plane (`plane::calibrate`); both calibrations are done
//! before the runs. A scene with no 2D counterpart is refused naming the field:
//! another scene kind, a scene already 2D, and whatever the 2D validation
//! refuses (a previous groove, a particle ring, graded radii, absorbing
//! sides, the hybrid model, joints, materials, layers, a rolling cutter,
//! Hertz–Mindlin, a bond law other than the seed's).
//!
//! The 3D force is divided by two widths, as docs/plane-2d.md does: the tip
//! width and the kerf at the penetration, tip + 2 p tan(flank half-angle).
//! The front compares each 2D force per metre with the 3D force over the tip
//! width.
use crate::calibration::{obtain, obtain_plane, CalibrationStore};
use crate::ensemble::stats::describe;
use crate::study::Variant;
use crate::study_front::FrontPoint;
use rockcut_engine::calibrate::{POISSON_RATIO, TENSILE_STRENGTH, UCS, YOUNG_MODULUS};
use rockcut_engine::{Calibration, CalibrationInput};
use rockcut_proto::{RockModel, RunSummary, Scenario, Scene};
use serde_json::Value;
use std::fmt::Write as _;

pub(crate) const FAMILY: &str = "dimension";

/// The thickness of the 2D counterpart's discs, m: forces come per metre.
const PLANE_THICKNESS_M: f64 = 1.0;

/// The variants: the scenario itself (3D, the reference) and its 2D
/// counterparts ([`plane_counterparts`]); a macro rock is calibrated in 3D
/// first (or read) through `store`, the run of the 3D variant reads it there.
pub(crate) fn variants(base: &Value, store: &CalibrationStore) -> Result<Vec<Variant>, String> {
    let scenario: Scenario = serde_json::from_value(base.clone())
        .map_err(|e| format!("--vary dimension: the scenario does not parse: {e}"))?;
    let calibrated = |input: &CalibrationInput| {
        eprintln!(
            "study: calibrating the rock in 3D for its 2D counterpart (or reading the store)"
        );
        obtain(Some(store), input, &rockcut_engine::never, &mut |_| {})
            .map(|o| o.calibration)
            .map_err(|e| format!("--vary dimension: cannot calibrate the rock: {e}"))
    };
    let counterparts = plane_counterparts(&scenario, &calibrated)?;
    if let Some(input) = rockcut_engine::calibration_input(&scenario) {
        // Before the runs, so that no run's wall time holds a calibration.
        eprintln!("study: calibrating the rock in 2D (or reading the store)");
        obtain_plane(Some(store), &input, &rockcut_engine::never, &mut |_| {})
            .map_err(|e| format!("--vary dimension: cannot calibrate the rock in 2D: {e}"))?;
    }
    let mut out = vec![Variant {
        family: FAMILY,
        name: "dimension-3d".into(),
        level: 0.0,
        label: "3D spheres".into(),
        scenario: base.clone(),
    }];
    for (k, c) in counterparts.into_iter().enumerate() {
        out.push(Variant {
            family: FAMILY,
            name: format!("dimension-2d-{}", c.name),
            level: 1.0 + k as f64,
            label: c.label.into(),
            scenario: serde_json::to_value(&c.scenario).map_err(|e| e.to_string())?,
        });
    }
    Ok(out)
}

/// One 2D counterpart and how its rock was obtained.
pub(crate) struct Counterpart {
    pub name: &'static str,
    pub label: &'static str,
    pub scenario: Scenario,
}

/// The 2D counterparts of a 3D linear-cutting scenario (the module's rule):
/// a micro rock gives one, its own micro-parameters; a macro rock two, the
/// micro-parameters of its 3D calibration (`calibrated`) and the macro rock
/// itself, which the 2D run calibrates in the plane.
pub(crate) fn plane_counterparts(
    s: &Scenario,
    calibrated: &dyn Fn(&CalibrationInput) -> Result<Calibration, String>,
) -> Result<Vec<Counterpart>, String> {
    let refuse = |field: &str, why: &str| {
        Err(format!(
            "--vary dimension: {field}: {why}; the scene has no 2D counterpart"
        ))
    };
    let Scene::LinearCutting(cut) = &s.scene else {
        return refuse(
            "scene.kind",
            &format!(
                "is {}, only linear_cutting has a 2D counterpart (the cut in plane strain)",
                s.scene.kind()
            ),
        );
    };
    if cut.dimension != 3 {
        return refuse("scene.dimension", "is already 2 (the study starts from 3D)");
    }
    let mut plane = s.clone();
    let Scene::LinearCutting(p) = &mut plane.scene else {
        unreachable!("cloned from a linear cutting scene")
    };
    p.dimension = 2;
    p.thickness_m = Some(PLANE_THICKNESS_M);
    if let Err(e) = plane.validate() {
        return refuse(&e.field, &e.reason);
    }
    let Some(input) = rockcut_engine::calibration_input(s) else {
        return Ok(vec![Counterpart {
            name: "micro",
            label: "2D discs",
            scenario: plane,
        }]);
    };
    let c = calibrated(&input)?;
    let mut from_3d = plane.clone();
    if let Scene::LinearCutting(p) = &mut from_3d.scene {
        p.rock.model = RockModel::Micro {
            bond: c.micro_parameters.bond.clone(),
            contact: c.micro_parameters.contact.clone(),
        };
    }
    from_3d
        .validate()
        .map_err(|e| format!("--vary dimension: the 2D counterpart is refused: {e}"))?;
    Ok(vec![
        Counterpart {
            name: "3d-calibration",
            label: "2D discs (3D micro-parameters)",
            scenario: from_3d,
        },
        Counterpart {
            name: "2d-calibration",
            label: "2D discs (2D calibration)",
            scenario: plane,
        },
    ])
}

/// The widths a 3D cut's force is divided by, m: the tip and the kerf at the
/// penetration (tip + 2 p tan(flank half-angle)).
pub(crate) fn widths(scenario: &Value) -> Option<(f64, f64)> {
    let num = |p: &str| scenario.pointer(p).and_then(Value::as_f64);
    let tip = num("/scene/cutter/tip_width_m")?;
    let flank = num("/scene/cutter/flank_half_angle_rad").unwrap_or(0.0);
    let p = num("/scene/penetration_m")?;
    Some((tip, tip + 2.0 * p * flank.tan()))
}

/// What is compared of one cut: mean and peak normal and rolling forces on
/// the cutter (N; per metre in 2D), the damaged volume and the wall time.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CutLoads {
    normal_mean: f64,
    rolling_mean: f64,
    normal_peak: f64,
    rolling_peak: f64,
    damaged_m3: f64,
    wall_s: f64,
}

/// The loads in the cutting frame: rolling resists the cut (−x), normal is
/// upward (z); the summary's natural loads when it has them (3D), else its
/// x–z forces in that frame (2D: the frame is axis-aligned, so the peaks
/// transform with it).
fn cut_loads(s: &RunSummary) -> Option<CutLoads> {
    let t = s.tools.first()?;
    let (rolling_mean, normal_mean, rolling_peak, normal_peak) = match &t.natural {
        Some(n) => {
            let k = |name: &str| n.axes.iter().position(|a| a == name);
            let (r, z) = (k("rolling")?, k("normal")?);
            (
                n.mean_force_n[r],
                n.mean_force_n[z],
                n.peak_force_n[r],
                n.peak_force_n[z],
            )
        }
        None => (
            -t.mean_force_n[0],
            t.mean_force_n[2],
            -t.peak_force_n[0],
            t.peak_force_n[2],
        ),
    };
    Some(CutLoads {
        normal_mean,
        rolling_mean,
        normal_peak,
        rolling_peak,
        damaged_m3: s.damaged_volume_m3,
        wall_s: s.wall_time_s,
    })
}

/// Mean and standard error of one quantity over the seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
struct MeanSe {
    mean: f64,
    se: f64,
}

impl MeanSe {
    fn of(xs: &[f64]) -> MeanSe {
        let d = describe(xs);
        MeanSe {
            mean: d.mean,
            se: d.sem,
        }
    }

    fn scaled(self, f: f64) -> MeanSe {
        MeanSe {
            mean: self.mean * f,
            se: self.se * f.abs(),
        }
    }

    /// a / b with the first-order standard error of independent a and b.
    fn ratio(a: MeanSe, b: MeanSe) -> MeanSe {
        let r = a.mean / b.mean;
        let rel = ((a.se / a.mean).powi(2) + (b.se / b.mean).powi(2)).sqrt();
        MeanSe {
            mean: r,
            se: (r * rel).abs(),
        }
    }

    fn show(self) -> String {
        format!("{:.4e} ± {:.2e}", self.mean, self.se)
    }

    fn show_ratio(self) -> String {
        format!("{:.3} ± {:.3}", self.mean, self.se)
    }
}

/// One variant of the family over its seeds.
pub(crate) struct DimensionRuns<'a> {
    pub variant: &'a Variant,
    pub runs: Vec<&'a RunSummary>,
}

/// The quantities of one variant over its seeds (mean ± se), in the order of
/// [`CutLoads`]'s fields.
fn stats(g: &DimensionRuns) -> Result<[MeanSe; 6], String> {
    let loads: Vec<CutLoads> = g
        .runs
        .iter()
        .map(|s| cut_loads(s))
        .collect::<Option<_>>()
        .ok_or_else(|| format!("variant {}: a run has no cutter loads", g.variant.name))?;
    let q = |f: fn(&CutLoads) -> f64| MeanSe::of(&loads.iter().map(f).collect::<Vec<_>>());
    Ok([
        q(|l| l.normal_mean),
        q(|l| l.rolling_mean),
        q(|l| l.normal_peak),
        q(|l| l.rolling_peak),
        q(|l| l.damaged_m3),
        q(|l| l.wall_s),
    ])
}

/// The family's section of the report and its front points (each 2D variant
/// against the 3D force over the tip width).
pub(crate) fn section(
    groups: &[DimensionRuns],
    store: &CalibrationStore,
) -> Result<(String, Vec<FrontPoint>), String> {
    let g3 = groups
        .iter()
        .find(|g| g.variant.level == 0.0)
        .ok_or("--vary dimension: the 3D variant is missing")?;
    let (tip, kerf) = widths(&g3.variant.scenario).ok_or("the 3D scene has no cutter widths")?;
    let s3 = stats(g3)?;
    let n = g3.runs.len();
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Family `dimension`\n\n\
         The 3D scene against its 2D counterparts (`server/src/study_dimension.rs`): the same \
         block x and z, radii, density, cutter radius (its circle section), penetration, \
         speed, cutting length, tool contact, damping, run and seed; `dimension: 2`, \
         `thickness_m: {PLANE_THICKNESS_M}` (2D forces are per metre). Values are means over \
         {n} seeds ± the standard error of the mean (sd/√{n}); ratios carry the first-order \
         standard error of independent means.\n"
    );
    rock_rule(&mut md, &g3.variant.scenario, store);
    let _ = writeln!(
        md,
        "| variant | particles (seed 1) | steps (seed 1) | dt (s) (seed 1) | wall (s) | \
         mean normal force (N) | mean rolling force (N) | peak normal force (N) | \
         peak rolling force (N) | damaged volume (m³) |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    let mut all = Vec::new();
    for g in groups {
        let st = stats(g)?;
        let r = g.runs[0];
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.3e} | {} | {} | {} | {} | {} | {} |",
            g.variant.label,
            r.particles,
            r.steps,
            r.time_step_s,
            st[5].show(),
            st[0].show(),
            st[1].show(),
            st[2].show(),
            st[3].show(),
            st[4].show()
        );
        all.push((g, st));
    }
    let planes: Vec<_> = all.iter().filter(|(g, _)| g.variant.level > 0.0).collect();
    per_width_table(&mut md, &s3, &planes, tip, kerf);
    let mut front = Vec::new();
    for (g, s2) in planes {
        let speedup = MeanSe::ratio(s3[5], s2[5]);
        let _ = writeln!(
            md,
            "\nWall time, {}: 3D {:.1} ± {:.1} s, 2D {:.2} ± {:.2} s: {:.1} ± {:.1} × faster \
             (each run's own wall time; the calibrations were read from the store).",
            g.variant.label, s3[5].mean, s3[5].se, s2[5].mean, s2[5].se, speedup.mean, speedup.se
        );
        for (quantity, k) in [(0, 0), (1, 2)] {
            front.push(FrontPoint {
                family: FAMILY,
                label: g.variant.label.clone(),
                quantity,
                wall_s: s2[5].mean,
                error: rel(s2[k].mean, s3[k].mean / tip),
            });
        }
    }
    let _ = writeln!(md);
    Ok((md, front))
}

fn rel(x: f64, reference: f64) -> f64 {
    ((x - reference) / reference).abs()
}

/// How each 2D rock was obtained, with the calibrations' target / achieved /
/// error (3D: from the store; 2D: from the run's `scene_outputs`).
fn rock_rule(md: &mut String, solid: &Value, store: &CalibrationStore) {
    let scenario: Option<Scenario> = serde_json::from_value(solid.clone()).ok();
    let Some(input) = scenario
        .as_ref()
        .and_then(rockcut_engine::calibration_input)
    else {
        let _ = writeln!(
            md,
            "The 3D rock has micro-parameters; the 2D rock has the same.\n"
        );
        return;
    };
    let fits = |c: &Calibration| {
        [YOUNG_MODULUS, POISSON_RATIO, UCS, TENSILE_STRENGTH]
            .into_iter()
            .filter_map(|name| {
                c.fit(name)
                    .map(|f| (name, f.target, f.achieved, f.rel_error))
            })
            .collect::<Vec<_>>()
    };
    let _ = writeln!(
        md,
        "The 3D rock is given by macro properties. \"2D discs (3D micro-parameters)\" has the \
         micro-parameters of its 3D calibration (in the plane they make another macro rock); \
         \"2D discs (2D calibration)\" keeps the macro rock, calibrated in the plane \
         (`plane::calibrate`: biaxial and Brazilian tests).\n"
    );
    for (what, c) in [
        ("3D", store.load(&input)),
        ("2D", store.plane().load(&input)),
    ] {
        let Some(c) = c else { continue };
        let _ = writeln!(
            md,
            "{what} calibration ({:.0} s when computed, converged: {}): bond `{}`\n\n\
             | property | target | achieved ({what}) | error |\n|---|---|---|---|",
            c.wall_time_s,
            c.converged,
            serde_json::to_string(&c.micro_parameters.bond).unwrap_or_default()
        );
        for (name, target, achieved, err) in fits(&c) {
            let _ = writeln!(
                md,
                "| {name} | {target:.4e} | {achieved:.4e} | {:+.1} % |",
                100.0 * err
            );
        }
        let _ = writeln!(md);
    }
}

/// Force per unit width: 3D over the tip and over the kerf, each 2D variant
/// per metre, and the 2D / 3D ratios.
fn per_width_table(
    md: &mut String,
    s3: &[MeanSe; 6],
    planes: &[&(&DimensionRuns, [MeanSe; 6])],
    tip: f64,
    kerf: f64,
) {
    let _ = writeln!(
        md,
        "\nForce per unit width (N/m): the 3D force over the tip width and over the kerf width \
         (tip + 2 p tan(flank half-angle)), the 2D force per metre of thickness:\n\n\
         | variant | width (m) | mean normal | mean rolling | peak normal |\n|---|---|---|---|---|"
    );
    let per = |s: &[MeanSe; 6], w: f64| [0, 1, 2].map(|k| s[k].scaled(1.0 / w));
    let rows: Vec<(String, f64, [MeanSe; 3])> = [
        ("3D over the tip width", tip),
        ("3D over the kerf width", kerf),
    ]
    .into_iter()
    .map(|(what, w)| (what.to_string(), w, per(s3, w)))
    .chain(planes.iter().map(|(g, s2)| {
        (
            g.variant.label.clone(),
            PLANE_THICKNESS_M,
            per(s2, PLANE_THICKNESS_M),
        )
    }))
    .collect();
    for (what, w, f) in &rows {
        let _ = writeln!(
            md,
            "| {what} | {w:.5} | {} | {} | {} |",
            f[0].show(),
            f[1].show(),
            f[2].show()
        );
    }
    let _ = writeln!(
        md,
        "\n2D / 3D per unit width:\n\n| 2D variant | 3D width | mean normal | mean rolling | \
         peak normal |\n|---|---|---|---|---|"
    );
    for (label, _, f2) in rows.iter().skip(2) {
        for (what, _, f3) in rows.iter().take(2) {
            let r = |k: usize| MeanSe::ratio(f2[k], f3[k]);
            let _ = writeln!(
                md,
                "| {label} | {} | {} | {} | {} |",
                what.trim_start_matches("3D over the "),
                r(0).show_ratio(),
                r(1).show_ratio(),
                r(2).show_ratio()
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rockcut_proto::BondLaw;

    fn small() -> Scenario {
        let mut s: Scenario =
            serde_json::from_str(include_str!("../../scenarios/linear-cutting-small.json"))
                .unwrap();
        if let Scene::LinearCutting(c) = &mut s.scene {
            c.spacing_m = None;
            c.wear = None;
        }
        s
    }

    fn no_calibration(_: &CalibrationInput) -> Result<Calibration, String> {
        Err("not calibrated in this test".into())
    }

    #[test]
    fn scenes_without_a_2d_counterpart_are_refused_naming_the_field() {
        let groove: Scenario =
            serde_json::from_str(include_str!("../../scenarios/linear-cutting-small.json"))
                .unwrap();
        let e = plane_counterparts(&groove, &no_calibration).err().unwrap();
        assert!(e.contains("scene.spacing_m"), "{e}");
        let pick: Scenario =
            serde_json::from_str(include_str!("../../scenarios/pick-small.json")).unwrap();
        let e = plane_counterparts(&pick, &no_calibration).err().unwrap();
        assert!(e.contains("scene.kind"), "{e}");
        let plane: Scenario =
            serde_json::from_str(include_str!("../../scenarios/linear-cutting-2d.json")).unwrap();
        let e = plane_counterparts(&plane, &no_calibration).err().unwrap();
        assert!(e.contains("scene.dimension"), "{e}");
        let mut parallel = small();
        if let Scene::LinearCutting(c) = &mut parallel.scene {
            if let RockModel::Macro(m) = &mut c.rock.model {
                m.law = Some(BondLaw::Parallel);
            }
        }
        let e = plane_counterparts(&parallel, &no_calibration)
            .err()
            .unwrap();
        assert!(e.contains("scene.rock.model.law"), "{e}");
    }

    /// The rule keeps the cut and takes the 3D calibration's micro-parameters:
    /// the 2D scene of `linear-cutting-small` (no groove, no wear) with the
    /// micro-parameters of linear-cutting-2d.json is that file's scene; the
    /// second counterpart keeps the macro rock.
    #[test]
    fn the_counterpart_keeps_the_cut_and_takes_the_3d_calibration() {
        let reference: Scenario =
            serde_json::from_str(include_str!("../../scenarios/linear-cutting-2d.json")).unwrap();
        let Scene::LinearCutting(r) = &reference.scene else {
            panic!()
        };
        let RockModel::Micro { bond, contact } = r.rock.model.clone() else {
            panic!()
        };
        let calibrated = |input: &CalibrationInput| {
            assert_eq!(input.radius_min_m, 0.002);
            Ok(Calibration {
                input: input.clone(),
                micro_parameters: rockcut_engine::calibrate::MicroParameters {
                    bond: bond.clone(),
                    contact: contact.clone(),
                },
                properties: Default::default(),
                ucs_tensile_ratio: 0.0,
                converged: true,
                specimen_radius_m: 0.0,
                specimen_height_m: 0.0,
                ucs_particles: 0,
                brazilian_particles: 0,
                iterations: Vec::new(),
                wall_time_s: 0.0,
                toughness: None,
            })
        };
        let got = plane_counterparts(&small(), &calibrated).unwrap();
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].scenario.scene, reference.scene);
        let g = &got[0].scenario;
        assert_eq!((g.seed, &g.run), (reference.seed, &reference.run));
        // The second keeps the macro rock, for the 2D calibration.
        let Scene::LinearCutting(c) = &got[1].scenario.scene else {
            panic!()
        };
        let Scene::LinearCutting(c3) = &small().scene else {
            panic!()
        };
        assert_eq!((c.dimension, &c.rock), (2, &c3.rock));
        let (tip, kerf) = widths(&serde_json::to_value(small()).unwrap()).unwrap();
        assert_eq!(tip, 0.006);
        assert!((kerf - (0.006 + 0.008 * 0.35f64.tan())).abs() < 1e-15);
    }

    #[test]
    fn loads_are_read_in_the_cutting_frame_and_ratios_carry_the_errors() {
        let mut s = RunSummary::default();
        s.tools.push(rockcut_proto::ToolSummary {
            mean_force_n: [-3.0, 0.0, 5.0],
            peak_force_n: [-7.0, 1.0, 11.0],
            ..Default::default()
        });
        let l = cut_loads(&s).unwrap();
        assert_eq!(
            (l.rolling_mean, l.normal_mean, l.rolling_peak, l.normal_peak),
            (3.0, 5.0, 7.0, 11.0)
        );
        s.tools[0].natural = Some(rockcut_proto::NaturalLoads {
            axes: ["rolling".into(), "side".into(), "normal".into()],
            mean_force_n: [2.0, 0.0, 4.0],
            peak_force_n: [6.0, 0.0, 8.0],
            ..Default::default()
        });
        let l = cut_loads(&s).unwrap();
        assert_eq!((l.rolling_mean, l.normal_peak), (2.0, 8.0));
        let m = MeanSe::of(&[1.0, 3.0]);
        assert_eq!((m.mean, m.se), (2.0, 1.0));
        let r = MeanSe::ratio(MeanSe { mean: 4.0, se: 0.4 }, MeanSe { mean: 2.0, se: 0.2 });
        assert_eq!(r.mean, 2.0);
        assert!((r.se - 2.0 * 0.02f64.sqrt()).abs() < 1e-12);
    }
}
