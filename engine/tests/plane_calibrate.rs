//! The 2D calibration loop (`plane::calibrate`): a macro rock in a 2D linear
//! cut builds with its 2D calibration, and the calibrated rock meets E and
//! UCS within 5 % on the plane's virtual biaxial (σt is reported, and not met
//! for the rock tested: see the test).
//! The calibration itself takes tens of seconds, so it is ignored in CI:
//! `cargo test --profile test -p rockcut-engine --test plane_calibrate -- --ignored --nocapture`
//! (the search logic has fast unit tests on a cheap model:
//! `cargo test -p rockcut-engine --lib plane::calibrate`).
use rockcut_engine::calibrate::{PropertyFit, TENSILE_STRENGTH, UCS, YOUNG_MODULUS};
use rockcut_engine::never;
use rockcut_engine::plane::calibrate::{calibrate_plane_quiet, PlaneLab, SpecimenLab};
use rockcut_engine::{Calibration, CalibrationInput};
use rockcut_proto::{MacroProperties, Scenario, StrengthTarget};

const MACRO_CUT_2D: &str = r#"{"version": 1, "seed": 2,
  "scene": {"kind": "linear_cutting", "dimension": 2, "thickness_m": 0.005,
    "rock": {"density_kg_m3": 2630, "radius_min_m": 0.001, "radius_max_m": 0.0015,
      "model": {"from": "macro", "young_modulus_pa": 3e10, "poisson_ratio": 0.25,
        "ucs_pa": 1e8, "tensile_strength_pa": 1.4e7}},
    "block_m": [0.04, 0.01, 0.015],
    "cutter": {"radius_m": 0.02, "tip_width_m": 0.004},
    "penetration_m": 0.002, "speed_m_s": 5.0, "cutting_length_m": 0.01,
    "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.5, "restitution": 0.5},
    "damping": {"local": 0.05}},
  "run": {"duration_s": 1.0, "force_interval_s": 1e-5}}"#;

fn scenario(json: &str) -> Scenario {
    serde_json::from_str(json).unwrap()
}

/// A calibration of `input` with given micro-parameters (not searched).
fn given(input: CalibrationInput) -> Calibration {
    let bond = rockcut_engine::plane::calibrate::bond_of(5e10, 4e-4, 2.0);
    let contact: rockcut_proto::ContactSpec = serde_json::from_value(
        serde_json::json!({"young_modulus_pa": 5e10, "friction": 0.5, "restitution": 0.5}),
    )
    .unwrap();
    Calibration {
        input,
        micro_parameters: rockcut_engine::calibrate::MicroParameters { bond, contact },
        properties: [(YOUNG_MODULUS.to_string(), PropertyFit::new(3e10, 2.9e10))].into(),
        ucs_tensile_ratio: 7.0,
        converged: true,
        specimen_radius_m: 0.0,
        specimen_height_m: 0.0,
        ucs_particles: 0,
        brazilian_particles: 0,
        iterations: Vec::new(),
        wall_time_s: 0.0,
        toughness: None,
    }
}

/// A macro rock is accepted in a 2D cut and builds with the calibration of
/// that rock only; its fit goes to the run's `scene_outputs`.
#[test]
fn a_macro_rock_in_a_2d_cut_builds_with_its_2d_calibration() {
    let s = scenario(MACRO_CUT_2D);
    s.validate().unwrap();
    let input = rockcut_engine::calibration_input(&s).unwrap();
    let e = rockcut_engine::plane::build(&s, &never).err().unwrap();
    assert!(e.to_string().starts_with("scene.rock.model"), "{e}");
    let mut other = input.clone();
    other.radius_max_m = 0.002;
    let e = rockcut_engine::plane::build_calibrated(&s, Some(&given(other)), &never)
        .err()
        .unwrap();
    assert!(e.to_string().contains("another rock"), "{e}");
    let built = rockcut_engine::plane::build_calibrated(&s, Some(&given(input)), &never).unwrap();
    let out = &built.sim.scene_outputs;
    assert_eq!(out["calibration_young_modulus_pa_target"], 3e10);
    assert_eq!(out["calibration_young_modulus_pa_achieved"], 2.9e10);
    let bonds = built.sim.bonds.as_ref().unwrap();
    assert_ne!(bonds.len(), 0);
    let parallel = MACRO_CUT_2D.replace(
        r#""tensile_strength_pa": 1.4e7}"#,
        r#""tensile_strength_pa": 1.4e7, "law": "parallel"}"#,
    );
    let e = scenario(&parallel).validate().unwrap_err();
    assert_eq!(e.field, "scene.rock.model.law");
}

fn check(fit: &PropertyFit, name: &str) {
    println!(
        "{name}: target {:.4e}, achieved {:.4e}, error {:+.2} %",
        fit.target,
        fit.achieved,
        100.0 * fit.rel_error
    );
    assert!(fit.rel_error.abs() <= 0.05, "{name}: {fit:?}");
}

/// E and the matched strength (UCS) are met within 5 %; σt is reported with
/// its error. σt is NOT met for this rock (+170 % measured): the Brazilian's
/// σt is the peak load within its approach limit, which for bonds of high
/// shear strength is not the splitting load (docs/plane-2d.md).
#[test]
#[ignore = "about 150 s: the 2D calibration's virtual tests (run with --ignored)"]
fn a_calibrated_2d_rock_meets_e_and_ucs_within_5_percent_and_reports_sigma_t() {
    let input = CalibrationInput {
        density_kg_m3: 2700.0,
        radius_min_m: 1e-3,
        radius_max_m: 1.5e-3,
        target: MacroProperties {
            young_modulus_pa: 30e9,
            poisson_ratio: 0.25,
            ucs_pa: 100e6,
            tensile_strength_pa: 14e6,
            match_strength: StrengthTarget::Ucs,
            ..Default::default()
        },
    };
    let t0 = std::time::Instant::now();
    let c = calibrate_plane_quiet(&input).unwrap();
    println!(
        "2D calibration: {} tests, {:.1} s, {} biaxial discs, {} Brazilian discs, bond {:?}",
        c.iterations.len(),
        t0.elapsed().as_secs_f64(),
        c.ucs_particles,
        c.brazilian_particles,
        c.micro_parameters.bond
    );
    for name in [YOUNG_MODULUS, UCS] {
        check(c.fit(name).unwrap(), name);
    }
    let st = c.fit(TENSILE_STRENGTH).unwrap();
    println!(
        "tensile_strength_pa (reported, not matched): target {:.4e}, achieved {:.4e}, error {:+.1} %, converged: {}",
        st.target,
        st.achieved,
        100.0 * st.rel_error,
        c.converged
    );
    assert!(st.achieved.is_finite() && st.achieved > 0.0);
    assert_eq!(c.converged, st.rel_error.abs() <= 0.05);
    // The figures are the lab's on the returned micro-parameters: measured
    // again on fresh specimens of the same rock, they are the same.
    let mut quiet = |_: &rockcut_engine::calibrate::CalibrationStep| {};
    let mut lab = SpecimenLab::new(&input, &never, &mut quiet).unwrap();
    let m = lab.measure(&c.micro_parameters.bond).unwrap();
    assert_eq!(m.young_modulus_pa, c.achieved(YOUNG_MODULUS));
    assert_eq!(m.ucs_pa, c.achieved(UCS));
    assert_eq!(m.tensile_strength_pa, c.achieved(TENSILE_STRENGTH));
}
