//! 2D packing of a rectangle: area fraction, no overlap, inside the walls,
//! deterministic from the seed.
use rockcut_engine::never;
use rockcut_engine::plane::packing::pack_rectangle;
use rockcut_engine::plane::Vec2;

fn pack(n_side: f64, seed: u64) -> rockcut_engine::plane::packing::PlanePacking {
    let (r_min, r_max) = (1e-3, 1.5e-3);
    let hi = Vec2::new(n_side * 2.5e-3, 0.5 * n_side * 2.5e-3);
    pack_rectangle(Vec2::zeros(), hi, r_min, r_max, seed, &never, "region").unwrap()
}

#[test]
fn a_rectangle_is_packed_at_an_area_fraction_of_at_least_0_82_without_overlap() {
    let p = pack(60.0, 3);
    let hi = Vec2::new(60.0 * 2.5e-3, 30.0 * 2.5e-3);
    assert!(p.centers.len() > 1000, "{} discs", p.centers.len());
    assert!(p.area_fraction >= 0.82, "area fraction {}", p.area_fraction);
    for (i, (c, r)) in p.centers.iter().zip(&p.radii).enumerate() {
        assert!(c.x - r >= -1e-12 && c.y - r >= -1e-12, "disc {i} outside");
        assert!(
            c.x + r <= hi.x + 1e-12 && c.y + r <= hi.y + 1e-12,
            "disc {i} outside"
        );
        for j in i + 1..p.centers.len() {
            let d = (p.centers[j] - c).norm();
            assert!(d >= r + p.radii[j], "discs {i} and {j} overlap");
        }
    }
}

#[test]
fn the_packing_is_a_function_of_the_seed() {
    let (a, b, c) = (pack(20.0, 1), pack(20.0, 1), pack(20.0, 2));
    assert_eq!(a, b);
    assert_ne!(a.centers, c.centers);
}

/// The 40,000-disc figure: `cargo test --release -p rockcut-engine --test plane_packing -- --ignored --nocapture`.
#[test]
#[ignore]
fn forty_thousand_discs() {
    let t = std::time::Instant::now();
    let p = pack(270.0, 1);
    println!(
        "{} discs, area fraction {:.4}, {:.2} s",
        p.centers.len(),
        p.area_fraction,
        t.elapsed().as_secs_f64()
    );
}

/// Stepping figures of the 2D bonded block (as `rockcut-server bench
/// --dimension 2`, here at the test profile's opt-level 3) on 1 and 2 threads,
/// with the stage times and the states compared bit for bit:
/// `cargo test -p rockcut-engine --test plane_packing stepping -- --ignored --nocapture`.
#[test]
#[ignore]
fn stepping_forty_thousand_discs_on_one_and_two_threads() {
    let json = serde_json::json!({
        "version": 1, "name": "bonded block (2D)", "seed": 1,
        "scene": {"kind": "generic", "dimension": 2,
            "rock": {"region": {"shape": "box", "min_m": [0.0, 0.0, 0.0], "max_m": [0.676, 0.01, 0.338]},
                "radius_min_m": 0.001, "radius_max_m": 0.0015, "density_kg_m3": 2700.0,
                "bond": {"modulus_pa": 50e9, "shear_stiffness_ratio": 2.0 / 7.0,
                         "tensile_strength_pa": 1e30, "shear_strength_pa": 1e30},
                "contact": {"young_modulus_pa": 50e9, "friction": 0.5, "shear_stiffness_ratio": 2.0 / 7.0}},
            "initial_velocity_m_s": 0.01},
        "run": {"duration_s": 1.0, "force_interval_s": 1.0}
    });
    let s: rockcut_proto::Scenario = serde_json::from_value(json).unwrap();
    let t = std::time::Instant::now();
    let built = rockcut_engine::plane::build(&s, &never).unwrap();
    println!(
        "{} discs, {} bonds, build {:.2} s, phases {:?}",
        built.sim.len(),
        built.info.bonds,
        t.elapsed().as_secs_f64(),
        built.phases
    );
    let mut states = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut sim = built.sim.clone();
        pool.install(|| {
            sim.step().unwrap();
            let t = std::time::Instant::now();
            for _ in 0..200 {
                sim.step().unwrap();
            }
            let wall = t.elapsed().as_secs_f64();
            println!(
                "{threads} thread(s): {:.3e} particle-steps/s, bonds {:.3} s, integrate {:.3} s, contacts {:.3} s",
                sim.len() as f64 * 200.0 / wall,
                sim.timers.bonds_s,
                sim.timers.integrate_s,
                sim.timers.contacts_s
            );
        });
        states.push((sim.discs.pos, sim.discs.omega));
    }
    assert_eq!(states[0], states[1]);
}
