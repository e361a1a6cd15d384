//! Hybrid cutting scenes: what they build, that pure-DEM scenes build none of
//! it, validation with field paths, and a short cut whose coupled energy balance
//! closes and whose overlap particles stay on the FE field.
use rockcut_proto::*;

fn tiny_pick(model: &str, hybrid: Option<serde_json::Value>) -> Scenario {
    let mut v = serde_json::json!({
        "version": 1, "name": "tiny hybrid pick", "seed": 3,
        "scene": {
            "kind": "pick_cutting",
            "rock": {"density_kg_m3": 2630.0, "radius_min_m": 0.002, "radius_max_m": 0.003,
                "model": {"from": "micro",
                    "bond": {"modulus_pa": 1e11, "shear_stiffness_ratio": 0.3, "tensile_strength_pa": 4e7,
                             "shear_strength_pa": 8e7, "radius_factor": 1.0, "gap_tolerance": 0.1},
                    "contact": {"model": "linear", "young_modulus_pa": 1e11, "poisson_ratio": 0.25,
                                "friction": 0.5, "restitution": 0.5, "shear_stiffness_ratio": 0.3}}},
            "block_m": [0.08, 0.05, 0.04],
            "tip_angle_rad": 1.396, "attack_angle_rad": 0.785, "tip_length_m": 0.03,
            "depth_of_cut_m": 0.008, "speed_m_s": 5.0, "cutting_length_m": 0.02,
            "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.8, "restitution": 0.5},
            "damping": {"local": 0.05},
            "model": model
        },
        "run": {"duration_s": 1.0, "force_interval_s": 1e-5, "energy_interval_steps": 100,
                "energy_error_limit": 0.5}
    });
    if let Some(h) = hybrid {
        v["scene"]["hybrid"] = h;
    }
    serde_json::from_value(v).unwrap()
}

fn zone() -> serde_json::Value {
    serde_json::json!({"dem_half_width_m": 0.012, "dem_depth_m": 0.015, "overlap_m": 0.005,
                       "element_size_m": 0.005})
}

#[test]
fn pure_dem_scene_builds_no_fem() {
    let built = rockcut_engine::build(&tiny_pick("dem", None)).unwrap();
    assert!(built.sim.hybrid.is_none());
    assert!(built.sim.fem_nodes().is_none());
    assert!(!built.sim.scene_outputs.contains_key("fe_nodes"));
}

#[test]
fn hybrid_validation_names_the_field() {
    let err = tiny_pick("hybrid", None).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid", "{err:?}");
    let mut h = zone();
    h["overlap_m"] = serde_json::json!(0.001);
    let err = tiny_pick("hybrid", Some(h)).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid.overlap_m", "{err:?}");
    let err = tiny_pick("dem", Some(zone())).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid", "{err:?}");
}

/// The hybrid keeps the pure-DEM packing's particles near the tool (same
/// positions), replaces the rest by elements, and runs a cut whose energy balance
/// closes as well as the pure-DEM one's (within 0.01) and the overlap tied to round-off (Lagrange) or to O(F/k) (penalty).
#[test]
fn hybrid_pick_keeps_the_rock_near_the_tool_and_balances_energy() {
    let dem = rockcut_engine::build(&tiny_pick("dem", None)).unwrap();
    let mut pure = rockcut_engine::build(&tiny_pick("dem", None)).unwrap();
    for _ in 0..12000 {
        pure.sim.step().unwrap();
    }
    println!(
        "pure DEM: energy error {:.2e}, tool force {:?} N",
        pure.sim.energy.worst_error,
        pure.sim.tools[0].force.as_slice()
    );
    for coupling in ["lagrange", "penalty"] {
        let mut h = zone();
        h["coupling"] = serde_json::json!(coupling);
        let mut built = rockcut_engine::build(&tiny_pick("hybrid", Some(h))).unwrap();
        let sim = &mut built.sim;
        let n_h = sim.particles.len();
        let hy = sim.hybrid.as_ref().unwrap();
        println!(
            "{coupling}: {n_h} particles (pure DEM {}), {} FE nodes, {} elements, {} links, dt {:.3e} s (DEM {:.3e} s)",
            dem.sim.particles.len(),
            hy.fem.nodes(),
            hy.fem.tets.len(),
            hy.links.len(),
            sim.settings.dt,
            dem.sim.settings.dt
        );
        assert!(n_h < dem.sim.particles.len() * 3 / 4);
        assert!(!hy.links.is_empty() && hy.fem.nodes() > 0);
        // Every hybrid particle is one of the pure-DEM packing's spheres.
        let mut ref_pos: Vec<[u64; 3]> = dem
            .sim
            .particles
            .pos
            .iter()
            .map(|x| [x.x.to_bits(), x.y.to_bits(), x.z.to_bits()])
            .collect();
        ref_pos.sort_unstable();
        assert!(sim.particles.pos.iter().all(|x| ref_pos
            .binary_search(&[x.x.to_bits(), x.y.to_bits(), x.z.to_bits()])
            .is_ok()));
        if coupling == "penalty" {
            // The penalty costs time step (docs/coupling.md); its physics is in tests/coupling.rs.
            assert!(sim.settings.dt < dem.sim.settings.dt);
            for _ in 0..1000 {
                sim.step().unwrap();
            }
            continue;
        }
        assert!(
            sim.settings.dt >= 0.99 * dem.sim.settings.dt,
            "Lagrange should not cost time step"
        );
        let mut gap: f64 = 0.0;
        for _ in 0..12000 {
            sim.step().unwrap();
            gap = gap.max(sim.hybrid.as_ref().unwrap().max_gap(&sim.particles));
        }
        let force = sim.tools[0].force;
        println!("{coupling}: after 12000 steps, energy error {:.2e}, max |χ| {gap:.2e} m, tool force {:?} N", sim.energy.worst_error, force.as_slice());
        // The cutting scene's own ledger error (tool contact) is the yardstick.
        let allowed = pure.sim.energy.worst_error + 1e-2;
        assert!(
            sim.energy.worst_error < allowed,
            "energy error {} vs pure DEM {}",
            sim.energy.worst_error,
            pure.sim.energy.worst_error
        );
        assert!(gap < 1e-12, "constraint error {gap} m");
        assert!(force.norm() > 0.0, "the pick never touched the rock");
    }
}
