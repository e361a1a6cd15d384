//! Hybrid cutting scenes: what they build, that pure-DEM scenes build none of
//! it, validation with field paths, and a short cut whose coupled energy balance
//! closes and whose overlap particles stay on the FE field.
mod common;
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
    serde_json::json!({"dem_half_width_m": 0.017, "dem_depth_m": 0.015, "overlap_m": 0.005,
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
    // A zone narrower than the pick's footprint is refused when the scene is built.
    let mut h = zone();
    h["dem_half_width_m"] = serde_json::json!(0.004);
    assert_eq!(build_refusal(h), "scene.hybrid.dem_half_width_m");
    let err = tiny_pick("hybrid", None).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid", "{err:?}");
    let mut h = zone();
    h["overlap_m"] = serde_json::json!(0.001);
    let err = tiny_pick("hybrid", Some(h)).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid.overlap_m", "{err:?}");
    let err = tiny_pick("dem", Some(zone())).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid", "{err:?}");
    // FE steps: 0 is refused by validation, one beyond the mesh's critical
    // step when the scene is built (its particle step is known then).
    let mut h = zone();
    h["fe_substeps"] = serde_json::json!(0);
    let err = tiny_pick("hybrid", Some(h)).validate().unwrap_err();
    assert_eq!(err.field, "scene.hybrid.fe_substeps", "{err:?}");
    let mut h = zone();
    h["fe_substeps"] = serde_json::json!(1000);
    assert_eq!(build_refusal(h), "scene.hybrid.fe_substeps");
}

/// The field named by the build's refusal of the tiny hybrid pick with zone `h`.
fn build_refusal(h: serde_json::Value) -> String {
    match rockcut_engine::build(&tiny_pick("hybrid", Some(h))) {
        Err(rockcut_engine::EngineError::Invalid { field, .. }) => field,
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("the build accepted it"),
    }
}

/// The tool-path zone ends one half-width past the pick's end point (snapped
/// up to the element size); beyond it, and past the overlap, only elements.
#[test]
fn the_zone_ends_one_half_width_past_the_end_of_the_cut() {
    // Cut 20 mm, half-width 17 mm: the zone ends at 37 mm, snapped to 40 mm;
    // the overlap (5 mm) keeps particles whose centres lie below 45 mm.
    let built = rockcut_engine::build(&tiny_pick("hybrid", Some(zone()))).unwrap();
    let p = &built.sim.particles;
    let max_x = (0..p.len()).map(|i| p.pos[i].x).fold(f64::MIN, f64::max);
    assert!(max_x < 0.045, "a particle at x = {max_x} m");
    assert!(max_x > 0.040, "the overlap holds particles: {max_x}");
    let fe = built.sim.fem_nodes().unwrap();
    assert!(
        fe.reference_m.iter().any(|x| x.x > 0.07 && x.z > 0.035),
        "elements carry the uncut rock near the surface past the zone"
    );
    // The pure-DEM scene keeps particles along the whole block.
    let dem = rockcut_engine::build(&tiny_pick("dem", None)).unwrap();
    let q = &dem.sim.particles;
    assert!((0..q.len()).any(|i| q.pos[i].x > 0.07));
}

/// The hybrid keeps the pure-DEM packing's particles near the tool (same
/// positions), replaces the rest by elements, and runs a cut whose energy balance
/// closes within 0.05 of the pure-DEM one (see docs/coupling.md: open question) and the overlap tied to round-off (Lagrange) or to O(F/k) (penalty).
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
        let allowed = pure.sim.energy.worst_error + 0.05;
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

/// A hybrid step gives the same bits on 1 and 2 threads (the FE forces run
/// beside the DEM stages; every sum has a fixed order), both ties. The rock
/// starts with a deterministic velocity field so that the bonds, the FE side
/// and the tie all carry load from the first step.
#[test]
fn hybrid_steps_are_bit_identical_on_one_and_two_threads() {
    for coupling in ["lagrange", "penalty"] {
        let run = |threads: usize| {
            common::on_threads(threads, || {
                let mut h = zone();
                h["coupling"] = serde_json::json!(coupling);
                let mut built = rockcut_engine::build(&tiny_pick("hybrid", Some(h))).unwrap();
                let sim = &mut built.sim;
                for (i, v) in sim.particles.vel.iter_mut().enumerate() {
                    let s = (i as f64 * 12.9898).sin() * 43758.5453;
                    *v = rockcut_engine::particles::Vec3::new(
                        s.fract(),
                        (s * 1.7).fract(),
                        (s * 2.3).fract(),
                    ) * 0.05;
                }
                for _ in 0..400 {
                    sim.step().unwrap();
                }
                let hy = sim.hybrid.as_ref().unwrap();
                (
                    sim.particles.pos.clone(),
                    sim.particles.vel.clone(),
                    hy.fem.u.clone(),
                    hy.fem.v.clone(),
                    hy.lambda.clone(),
                )
            })
        };
        let (one, two) = (run(1), run(2));
        assert!(
            one.3.iter().any(|v| v.norm() > 0.0),
            "{coupling}: the FE side never moved"
        );
        assert!(
            one.0 == two.0 && one.1 == two.1,
            "{coupling}: particles differ"
        );
        assert!(
            one.2 == two.2 && one.3 == two.3,
            "{coupling}: FE state differs"
        );
        assert!(one.4 == two.4, "{coupling}: multipliers differ");
    }
}

/// The multiplier solve (a Cholesky factor of the linked nodes' system, taken
/// through the Woodbury identity) makes every linked particle move with the FE
/// field at t + dt/2: v_p = Σ N_a v_a to round-off, in a 3-D zone where the
/// links share nodes, from random initial velocities (which the tie has to undo).
#[test]
fn lagrange_tie_holds_the_velocity_constraint_to_round_off() {
    let mut built = rockcut_engine::build(&tiny_pick("hybrid", Some(zone()))).unwrap();
    let sim = &mut built.sim;
    for (i, v) in sim.particles.vel.iter_mut().enumerate() {
        let s = (i as f64 * 12.9898).sin() * 43758.5453;
        *v = rockcut_engine::particles::Vec3::new(s.fract(), (s * 1.7).fract(), (s * 2.3).fract())
            * 0.05;
    }
    let mut worst: f64 = 0.0;
    for _ in 0..50 {
        sim.step().unwrap();
        let h = sim.hybrid.as_ref().unwrap();
        for l in &h.links {
            let vf: rockcut_engine::particles::Vec3 =
                (0..4).map(|a| h.fem.v[l.nodes[a] as usize] * l.n[a]).sum();
            worst = worst.max((sim.particles.vel[l.particle as usize] - vf).norm());
        }
    }
    let links = sim.hybrid.as_ref().unwrap().links.len();
    println!("{links} links, worst |v_p - N v_F| {worst:.3e} m/s (initial velocities 0.05 m/s)");
    assert!(links > 100, "only {links} links");
    assert!(worst < 1e-12, "velocity constraint error {worst} m/s");
}

/// Timing helper, not a check: `HYBRID_BENCH=a.json,b.json HYBRID_STEPS=2000
/// cargo test --release -p rockcut-engine --test hybrid_scene bench -- --ignored --nocapture`.
#[test]
#[ignore]
fn bench_scenarios() {
    let files =
        std::env::var("HYBRID_BENCH").expect("HYBRID_BENCH=a.json,b.json names the scenarios");
    let steps: u64 = std::env::var("HYBRID_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000);
    for f in files.split(',').filter(|f| !f.is_empty()) {
        let s: Scenario = serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
        let t0 = std::time::Instant::now();
        let mut b = rockcut_engine::build(&s).unwrap();
        let build_s = t0.elapsed().as_secs_f64();
        let t1 = std::time::Instant::now();
        let trace = std::env::var("HYBRID_TRACE").is_ok();
        for k in 0..steps {
            if let Err(e) = b.sim.step() {
                println!("{e}: {:?}", b.sim.energy.last);
                break;
            }
            if trace && k % 5000 == 0 {
                let h = b.sim.hybrid.as_ref().map(|h| h.max_gap(&b.sim.particles));
                println!("step {k}: {:?} gap {h:?}", b.sim.energy.last);
            }
        }
        let run_s = t1.elapsed().as_secs_f64();
        let t = &b.sim.timers;
        if let Some(h) = &b.sim.hybrid {
            println!(
                "links {}, multiplier factor entries {}",
                h.links.len(),
                h.multiplier_factor_entries()
            );
        }
        println!(
            "{f}: {} particles, {} FE nodes, {} elements, dt {:.3e} s, build {build_s:.1} s, {steps} steps {run_s:.2} s ({:.1} µs/step, {:.2} s per simulated ms); bonds {:.2} contacts {:.2} tools {:.2} integrate {:.2} neighbours {:.2} fem {:.2} coupling {:.2} s",
            b.sim.particles.len(),
            b.sim.hybrid.as_ref().map_or(0, |h| h.fem.nodes()),
            b.sim.hybrid.as_ref().map_or(0, |h| h.fem.tets.len()),
            b.sim.settings.dt,
            run_s / steps as f64 * 1e6,
            run_s / (steps as f64 * b.sim.settings.dt) * 1e-3,
            t.bonds_s, t.contacts_s, t.tools_s, t.integrate_s, t.neighbours_s, t.fem_s, t.coupling_s
        );
    }
}

/// Where the bonds break in a full run, to size a hybrid's DEM zone:
/// `HYBRID_DAMAGE=scenario.json cargo test --release -p rockcut-engine --test hybrid_scene damage -- --ignored --nocapture`.
#[test]
#[ignore]
fn damage_extent() {
    let f = std::env::var("HYBRID_DAMAGE").expect("HYBRID_DAMAGE=FILE.json names the scenario");
    let s: Scenario = serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
    let mut b = rockcut_engine::build(&s).unwrap();
    b.sim
        .run(&b.plan, &mut rockcut_engine::NullObserver)
        .unwrap();
    let Scene::PickCutting(p) = &s.scene else {
        panic!("HYBRID_DAMAGE must name a pick_cutting scenario");
    };
    let yc = 0.5 * p.block_m[1];
    let ev = &b.sim.bonds.as_ref().unwrap().events;
    let mut dy: Vec<f64> = ev.iter().map(|e| (e.position_m[1] - yc).abs()).collect();
    let mut dz: Vec<f64> = ev.iter().map(|e| p.block_m[2] - e.position_m[2]).collect();
    dy.sort_by(f64::total_cmp);
    dz.sort_by(f64::total_cmp);
    let q = |v: &[f64], f: f64| v[((v.len() - 1) as f64 * f) as usize];
    println!("{} breaks; |y - y_tool| p50 {:.4} p90 {:.4} p99 {:.4} max {:.4} m; depth p50 {:.4} p90 {:.4} p99 {:.4} max {:.4} m",
        ev.len(), q(&dy, 0.5), q(&dy, 0.9), q(&dy, 0.99), q(&dy, 1.0), q(&dz, 0.5), q(&dz, 0.9), q(&dz, 0.99), q(&dz, 1.0));
}

/// Full runs for the hybrid comparison, in one process one after the other:
/// `HYBRID_RUN=a.json,b.json [HYBRID_WINDOW_S=3e-4] cargo test --release -p rockcut-engine
/// --test hybrid_scene full_runs -- --ignored --nocapture`. Prints the mean natural
/// force of tool 0 and the wall and process CPU time of the run (build excluded
/// and included).
#[test]
#[ignore]
fn full_runs() {
    let files = std::env::var("HYBRID_RUN").expect("HYBRID_RUN=a.json,b.json names the scenarios");
    let window: Option<f64> = std::env::var("HYBRID_WINDOW_S")
        .ok()
        .and_then(|s| s.parse().ok());
    for f in files.split(',').filter(|f| !f.is_empty()) {
        let s: Scenario = serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
        let t0 = std::time::Instant::now();
        let mut b = rockcut_engine::build(&s).unwrap();
        let build_s = t0.elapsed().as_secs_f64();
        if let Some(w) = window {
            b.plan.total_steps = (w / b.sim.settings.dt).ceil() as u64;
        }
        let t1 = std::time::Instant::now();
        b.sim
            .run(&b.plan, &mut rockcut_engine::NullObserver)
            .unwrap();
        let run_s = t1.elapsed().as_secs_f64();
        let sum = b.sim.summary(&b.info.kind, run_s);
        let nat = sum.tools[0].natural.as_ref().unwrap();
        println!(
            "{f}: {} particles, {} FE elements, {} steps, {:.4e} s simulated; build {build_s:.1} s, run {run_s:.1} s wall ({:.2} s per simulated ms); mean force {:?} N; bonds broken {}; energy error {:.3e}",
            b.sim.particles.len(),
            b.sim.hybrid.as_ref().map_or(0, |h| h.fem.tets.len()),
            sum.steps,
            sum.simulated_time_s,
            run_s / sum.simulated_time_s * 1e-3,
            nat.mean_force_n,
            sum.bonds_broken,
            sum.energy_balance_error
        );
    }
}

/// Linear cutting builds a hybrid too, with Lysmer–Kuhlemeyer dashpots on the FE
/// sides when `absorbing_sides` is set, and runs.
#[test]
fn hybrid_linear_cutting_builds_with_absorbing_fe_sides() {
    let v = serde_json::json!({
        "version": 1, "name": "tiny hybrid linear cut", "seed": 3,
        "scene": {
            "kind": "linear_cutting",
            "rock": {"density_kg_m3": 2630.0, "radius_min_m": 0.002, "radius_max_m": 0.003,
                "model": {"from": "micro",
                    "bond": {"modulus_pa": 1e11, "shear_stiffness_ratio": 0.3, "tensile_strength_pa": 4e7,
                             "shear_strength_pa": 8e7, "radius_factor": 1.0, "gap_tolerance": 0.1},
                    "contact": {"model": "linear", "young_modulus_pa": 1e11, "poisson_ratio": 0.25,
                                "friction": 0.5, "restitution": 0.5, "shear_stiffness_ratio": 0.3}}},
            "block_m": [0.08, 0.05, 0.03],
            "cutter": {"radius_m": 0.05, "tip_width_m": 0.006, "flank_half_angle_rad": 0.3, "segments": 48},
            "penetration_m": 0.004, "speed_m_s": 10.0, "cutting_length_m": 0.01,
            "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.8, "restitution": 0.5},
            "absorbing_sides": true,
            "model": "hybrid",
            "hybrid": {"dem_half_width_m": 0.01, "dem_depth_m": 0.012, "overlap_m": 0.005, "element_size_m": 0.005}
        },
        "run": {"duration_s": 1.0, "force_interval_s": 1e-5, "energy_interval_steps": 100, "energy_error_limit": 0.5}
    });
    let s: Scenario = serde_json::from_value(v).unwrap();
    let mut built = rockcut_engine::build(&s).unwrap();
    let h = built.sim.hybrid.as_ref().unwrap();
    assert!(!h.links.is_empty());
    assert!(
        !h.fem.damp.is_empty(),
        "absorbing sides should put dashpots on the FE faces"
    );
    for _ in 0..2000 {
        built.sim.step().unwrap();
    }
}
