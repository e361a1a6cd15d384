//! Calibration of the parallel bond with Mohr–Coulomb shear on E, ν, UCS and σt
//! together (`law: parallel`), particles r ∈ [1, 1.5] mm (the calibration's own
//! specimen sizes). Tolerances are the requirement of issue 14 item 3: 5 % on E,
//! UCS and σt, 0.03 on ν.
use rockcut_engine::calibrate::*;
use rockcut_engine::never;
use rockcut_engine::EngineError;
use rockcut_proto::*;

fn rock(target: MacroProperties) -> RockMaterial {
    RockMaterial {
        density_kg_m3: 2300.0,
        radius_min_m: 1e-3,
        radius_max_m: 1.5e-3,
        model: RockModel::Macro(target),
        joints: Vec::new(),
        materials: Vec::new(),
        layers: Vec::new(),
    }
}

fn parallel(e: f64, nu: f64, ucs: f64, st: f64) -> MacroProperties {
    MacroProperties {
        young_modulus_pa: e,
        poisson_ratio: nu,
        ucs_pa: ucs,
        tensile_strength_pa: st,
        law: Some(BondLaw::Parallel),
        ..MacroProperties::default()
    }
}

fn run(target: MacroProperties) -> Result<Calibration, EngineError> {
    let input = CalibrationInput::of(&rock(target)).unwrap();
    calibrate(&input, &never, &mut |s| {
        println!(
            "  {:9} E_b {:.4e} kt/kn {:.3} lambda {:.3} sigma_c {:.4e} c {:.4e} -> E {:?} nu {:?} S {:.4e} steps {} {:.1} s",
            s.stage,
            s.bond.modulus_pa,
            s.bond.shear_stiffness_ratio,
            s.bond.radius_factor,
            s.bond.tensile_strength_pa,
            s.bond.shear_strength_pa,
            s.young_modulus_pa,
            s.poisson_ratio,
            s.strength_pa,
            s.steps,
            s.wall_time_s
        )
    })
}

/// The sandstone of scenarios/rock-sandstone.json (typical values: E 20 GPa,
/// ν 0.2, UCS 50 MPa, σt 5.5 MPa) meets all four targets, every figure
/// measured, and the cost estimate bounds the work.
#[test]
#[ignore = "a full calibration: several minutes in the test profile"]
fn sandstone_meets_e_nu_ucs_and_sigma_t_with_the_parallel_law() {
    let target = parallel(20e9, 0.2, 50e6, 5.5e6);
    let r = run(target.clone()).unwrap();
    for (name, f) in &r.properties {
        println!(
            "{name}: target {:.4e} achieved {:.4e} ({:+.2} %)",
            f.target,
            f.achieved,
            100.0 * f.rel_error
        );
    }
    assert!(r.converged);
    for name in [YOUNG_MODULUS, UCS, TENSILE_STRENGTH] {
        let err = r.fit(name).unwrap().rel_error;
        assert!(err.abs() <= 0.05, "{name} error {err}");
    }
    let nu = r.achieved(POISSON_RATIO);
    assert!((nu - target.poisson_ratio).abs() <= 0.03, "nu {nu}");
    assert_eq!(r.micro_parameters.bond.law, BondLaw::Parallel);
    assert!(r.micro_parameters.bond.friction_angle_deg > 0.0);
    assert!((r.ucs_tensile_ratio - r.achieved(UCS) / r.achieved(TENSILE_STRENGTH)).abs() < 1e-9);
    // The last logged strength tests are the reported ones (nothing extrapolated).
    let last = |stage: &str| {
        r.iterations
            .iter()
            .rev()
            .find(|s| s.stage == stage)
            .unwrap()
    };
    assert!(r
        .iterations
        .iter()
        .any(|s| s.bond == r.micro_parameters.bond && s.stage == "ucs"));
    assert!(last("brazilian").strength_pa > 0.0);
    // The estimate is an upper bound of the runs and the particle-steps done.
    let cost = estimate_cost(&r.input);
    let steps: u64 = r.iterations.iter().map(|s| s.steps).sum();
    let done = r.ucs_particles as f64 * steps as f64;
    println!(
        "estimate {} runs (ran {}), {:.3e} particle-steps ({:.1} x done)",
        cost.lab_runs,
        r.iterations.len(),
        cost.particle_steps,
        cost.particle_steps / done
    );
    assert!(cost.lab_runs as usize >= r.iterations.len());
    assert!(
        cost.particle_steps >= done,
        "the estimate is no upper bound"
    );
}

/// UCS/σt = 60 is beyond the parallel law: refused naming UCS and giving the
/// highest ratio it reached.
#[test]
fn an_unreachable_ucs_over_sigma_t_is_refused_naming_the_property() {
    let e = run(parallel(50e9, 0.25, 300e6, 5e6)).unwrap_err();
    println!("{e}");
    let EngineError::Invalid { field, .. } = &e else {
        panic!("expected a refusal, got {e:?}")
    };
    assert_eq!(field, "scene.rock.model.ucs_pa");
    let text = e.to_string();
    assert!(text.contains("UCS/σt = 60.0"), "{text}");
    assert!(text.contains("the highest it reached was"), "{text}");
}
