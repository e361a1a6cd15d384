//! Calibration of micro-parameters from macro properties (Lac du Bonnet granite
//! by default), particles r ∈ [1, 1.5] mm. Tolerances are stated at each assert.
use rockcut_engine::build_cancellable;
use rockcut_engine::calibrate::*;
use rockcut_engine::never;
use rockcut_engine::scenes::lab::run_lab;
use rockcut_engine::EngineError;
use rockcut_proto::*;
use std::time::Instant;

fn granite(target: MacroProperties) -> RockMaterial {
    RockMaterial {
        density_kg_m3: 2630.0,
        radius_min_m: 1e-3,
        radius_max_m: 1.5e-3,
        model: RockModel::Macro(target),
        joints: Vec::new(),
        materials: Vec::new(),
        layers: Vec::new(),
    }
}

fn print(r: &Calibration) {
    for (name, f) in &r.properties {
        println!(
            "{name}: target {:.4e} achieved {:.4e} ({:+.2} %)",
            f.target,
            f.achieved,
            100.0 * f.rel_error
        );
    }
    println!(
        "UCS/sigma_t {:.2}, converged {}, {} runs, {:.1} s, {} + {} spheres",
        r.ucs_tensile_ratio,
        r.converged,
        r.iterations.len(),
        r.wall_time_s,
        r.ucs_particles,
        r.brazilian_particles
    );
    println!("bond {:?}", r.micro_parameters.bond);
    for s in &r.iterations {
        println!(
            "  {:9} E_b {:.4e} kt/kn {:.4} sigma_b {:.4e} -> E {:?} nu {:?} S {:.4e} broken {} steps {} {:.2} s",
            s.stage,
            s.bond.modulus_pa,
            s.bond.shear_stiffness_ratio,
            s.bond.shear_strength_pa,
            s.young_modulus_pa,
            s.poisson_ratio,
            s.strength_pa,
            s.bonds_broken,
            s.steps,
            s.wall_time_s
        );
    }
}

fn run(rock: &RockMaterial) -> Result<Calibration, EngineError> {
    calibrate(&CalibrationInput::of(rock).unwrap(), &never, &mut |_| {})
}

fn error(r: &Calibration, name: &str) -> f64 {
    r.fit(name).unwrap().rel_error
}

/// The cost estimate bounds the work the calibration did, and not absurdly.
fn check_estimate(r: &Calibration) {
    let cost = estimate_cost(&r.input);
    let steps: u64 = r.iterations.iter().map(|s| s.steps).sum();
    let done = r.ucs_particles as f64 * steps as f64;
    println!(
        "estimate: {} particles (packed {}), {} runs (ran {}), {} steps (ran {steps}), particle-steps {:.3e} ({:.1} x done)",
        cost.particles,
        r.ucs_particles,
        cost.lab_runs,
        r.iterations.len(),
        cost.lab_steps,
        cost.particle_steps,
        cost.particle_steps / done
    );
    assert!(cost.lab_runs as usize >= r.iterations.len());
    assert!(
        cost.particle_steps >= done,
        "the estimate is no upper bound"
    );
    assert!(
        cost.particle_steps <= 100.0 * done,
        "the estimate is too loose"
    );
}

#[test]
fn lac_du_bonnet_reaches_e_and_ucs_within_5_percent_and_builds_from_its_result() {
    let target = MacroProperties::default();
    let rock = granite(target.clone());
    let r = run(&rock).unwrap();
    print(&r);
    check_estimate(&r);
    // Tolerance 5 % on E and on the matched strength (UCS).
    assert!(r.converged);
    let e_err = error(&r, YOUNG_MODULUS);
    assert!(e_err.abs() < 0.05, "E error {e_err}");
    assert!(error(&r, UCS).abs() < 0.05, "UCS error {}", error(&r, UCS));
    // The other strength is measured and reported, whatever it is.
    assert!(r.achieved(TENSILE_STRENGTH) > 0.0 && r.ucs_tensile_ratio.is_finite());
    assert!(r.ucs_tensile_ratio > 1.0);
    assert!(r.iterations.iter().any(|s| s.stage == "brazilian"));
    // ν is reported honestly: within 0.05 of the target here (no hard requirement).
    let nu = r.achieved(POISSON_RATIO);
    assert!((nu - target.poisson_ratio).abs() < 0.05, "nu {nu}");
    // Stored and read back, it is the same calibration.
    let json = serde_json::to_string(&r).unwrap();
    assert_eq!(serde_json::from_str::<Calibration>(&json).unwrap(), r);
    let (bond, contact) = (&r.micro_parameters.bond, &r.micro_parameters.contact);
    assert_eq!(contact.young_modulus_pa, bond.modulus_pa);
    assert_eq!(contact.friction, target.friction);

    // A UCS scene on the macro rock builds from the calibration and reproduces it:
    // same specimen size and loading as the calibration's UCS runs.
    let v = UCS_SPEED_RATIO * (bond.modulus_pa / rock.density_kg_m3).sqrt();
    let h = r.specimen_height_m;
    let rate = 2.0 * v / h;
    let sc = Scenario {
        version: SCENARIO_VERSION,
        name: "macro ucs".into(),
        seed: CALIBRATION_SEED,
        scene: Scene::Ucs(UcsScene {
            rock: rock.clone(),
            specimen_radius_m: r.specimen_radius_m,
            specimen_height_m: h,
            strain_rate_per_s: rate,
            max_strain: 0.01,
            damping: DampingSpec { local: DAMPING },
        }),
        run: RunSpec {
            duration_s: 0.01 / rate,
            time_step: TimeStepSpec::default(),
            force_interval_s: 0.01 / rate / 500.0,
            snapshot_interval_s: 0.0,
            energy_interval_steps: 100,
            energy_error_limit: 0.5,
            wear_interval_s: None,
            lab_sample_interval_s: None,
            replicates: Default::default(),
        },
    };
    let t = Instant::now();
    let mut b = build_cancellable(&sc, Some(&r), &never).unwrap();
    assert!(t.elapsed().as_secs_f64() < 5.0, "build recalibrated?");
    let res = run_lab(&mut b).unwrap();
    let (de, du) = (
        res.young_modulus_pa.unwrap() / target.young_modulus_pa - 1.0,
        res.strength_pa / target.ucs_pa - 1.0,
    );
    println!(
        "macro UCS scene: E {:+.2} %, UCS {:+.2} %",
        100.0 * de,
        100.0 * du
    );
    // Tolerance 5 % again (sampling interval and drop fraction differ from the calibration's).
    assert!(de.abs() < 0.05 && du.abs() < 0.05);
}

#[test]
fn tensile_match_reaches_e_and_sigma_t_within_5_percent() {
    let target = MacroProperties {
        match_strength: StrengthTarget::Tensile,
        ..MacroProperties::default()
    };
    let r = run(&granite(target.clone())).unwrap();
    print(&r);
    check_estimate(&r);
    // Tolerance 5 % on E and σt.
    assert!(r.converged);
    let e_err = error(&r, YOUNG_MODULUS);
    assert!(e_err.abs() < 0.05, "E error {e_err}");
    let st_err = error(&r, TENSILE_STRENGTH);
    assert!(st_err.abs() < 0.05, "sigma_t error {st_err}");
    assert!(r.achieved(UCS) > r.achieved(TENSILE_STRENGTH));
}

#[test]
fn invalid_targets_are_refused() {
    let target = MacroProperties {
        young_modulus_pa: -1.0,
        ..MacroProperties::default()
    };
    let e = run(&granite(target.clone())).unwrap_err();
    assert!(
        matches!(e, EngineError::Invalid { ref field, .. } if field == "scene.rock.model.young_modulus_pa"),
        "{e}"
    );
}

#[test]
fn a_macro_rock_does_not_build_without_its_own_calibration() {
    let target = MacroProperties::default();
    let rock = granite(target.clone());
    let mut sc: Scenario =
        serde_json::from_str(include_str!("../../scenarios/pick-small.json")).unwrap();
    let Scene::PickCutting(p) = &mut sc.scene else {
        panic!("pick-small is a pick scene")
    };
    p.rock = rock.clone();
    let field = |r: Result<_, EngineError>| match r {
        Err(EngineError::Invalid { field, .. }) => field,
        other => panic!("expected a refusal, got {:?}", other.err()),
    };
    // None given: refused at once, naming the field, without calibrating.
    let t = Instant::now();
    assert_eq!(field(rockcut_engine::build(&sc)), "scene.rock.model");
    assert!(t.elapsed().as_secs_f64() < 1.0);
    // One of another rock (a hand-made result: only its input matters here).
    let other = Calibration {
        input: CalibrationInput {
            density_kg_m3: 2000.0,
            ..CalibrationInput::of(&rock).unwrap()
        },
        micro_parameters: serde_json::from_str(
            r#"{"bond": {"modulus_pa": 1e9, "tensile_strength_pa": 1e6, "shear_strength_pa": 1e6},
                "contact": {"young_modulus_pa": 1e9, "friction": 0.5}}"#,
        )
        .unwrap(),
        properties: Default::default(),
        ucs_tensile_ratio: 1.0,
        converged: true,
        specimen_radius_m: 0.0,
        specimen_height_m: 0.0,
        ucs_particles: 0,
        brazilian_particles: 0,
        iterations: vec![],
        wall_time_s: 0.0,
        toughness: None,
    };
    let r = build_cancellable(&sc, Some(&other), &never);
    assert_eq!(field(r), "scene.rock.model");
}
