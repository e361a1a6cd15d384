//! K_IC as a fifth calibration target (`fracture_toughness_pa_m05`,
//! engine/src/calibrate/toughness.rs; docs/rock-model.md, "K_IC as a target").
use rockcut_engine::calibrate::*;
use rockcut_engine::never;
use rockcut_proto::*;

fn marble_kic() -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/rock-marble-kic.json"
    );
    let text = std::fs::read_to_string(path).expect("scenario file");
    serde_json::from_str(&text).expect("scenario parses")
}

fn with_toughness(k: f64) -> Scenario {
    let mut sc = marble_kic();
    let Scene::Ucs(s) = &mut sc.scene else {
        panic!("a UCS scene")
    };
    let RockModel::Macro(m) = &mut s.rock.model else {
        panic!("a macro rock")
    };
    m.fracture_toughness_pa_m05 = Some(k);
    sc
}

/// A K_IC that is not finite and positive is refused naming the field.
#[test]
fn a_bad_fracture_toughness_is_refused_naming_the_field() {
    assert!(with_toughness(1e6).validate().is_ok());
    for k in [0.0, -1e6, f64::NAN, f64::INFINITY] {
        let e = with_toughness(k).validate().unwrap_err();
        assert_eq!(
            e.field, "scene.rock.model.fracture_toughness_pa_m05",
            "{k}: {e:?}"
        );
    }
}

/// The marble of scenarios/rock-marble-kic.json (E 50 GPa, ν 0.25, UCS 80 MPa,
/// σt 8 MPa, K_IC 1 MPa√m): K_IC met within 5 %; E and ν, which do not depend
/// on the strengths, still within the requirement; UCS and σt moved by the
/// strength scale g (each within 10 % of g × its target); the reported radius
/// is the size rule's; `converged` says whether all five hold.
#[test]
#[ignore = "a full calibration and the K_IC stage: minutes in the test profile \
            (cargo test --profile test -p rockcut-engine --test calibrate_toughness -- --ignored --nocapture)"]
fn marble_meets_k_ic_by_scaling_the_strengths() {
    let sc = marble_kic();
    let input = rockcut_engine::calibration_input(&sc).expect("a macro rock");
    let t = input.target.clone();
    let k_t = t.fracture_toughness_pa_m05.unwrap();
    let c = calibrate(&input, &never, &mut |s| {
        println!(
            "  {:9} sigma_c {:.4e} c {:.4e} -> E {:?} nu {:?} S {:.4e} steps {} {:.1} s",
            s.stage,
            s.bond.tensile_strength_pa,
            s.bond.shear_strength_pa,
            s.young_modulus_pa,
            s.poisson_ratio,
            s.strength_pa,
            s.steps,
            s.wall_time_s
        )
    })
    .expect("calibrates");
    println!("{}", serde_json::to_string(&c.properties).unwrap());
    println!("{}", serde_json::to_string(&c.toughness).unwrap());
    let fit = c.fit(FRACTURE_TOUGHNESS).expect("K_IC reported");
    assert!(fit.rel_error.abs() <= 0.05, "K_IC {fit:?}");
    let tf = c.toughness.expect("toughness reported");
    assert!(c.iterations.iter().any(|s| s.stage == "scb"));
    assert!((c.achieved(YOUNG_MODULUS) / t.young_modulus_pa - 1.0).abs() <= 0.05);
    assert!((c.achieved(POISSON_RATIO) - t.poisson_ratio).abs() <= 0.03);
    let g = tf.strength_scale;
    for (name, target) in [(UCS, t.ucs_pa), (TENSILE_STRENGTH, t.tensile_strength_pa)] {
        let moved = c.achieved(name) / (g * target);
        assert!((moved - 1.0).abs() <= 0.10, "{name}: {moved} of g × target");
    }
    let r_mean = 0.5 * (input.radius_min_m + input.radius_max_m);
    let r_star = r_mean * (k_t / tf.unscaled_pa_m05).powi(2);
    assert!((tf.radius_for_all_five_m / r_star - 1.0).abs() < 1e-12);
    let all = c.properties.iter().all(|(name, f)| {
        if name == POISSON_RATIO {
            (f.achieved - f.target).abs() <= 0.03
        } else {
            f.rel_error.abs() <= 0.05
        }
    });
    assert_eq!(c.converged, all);
}
