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

#[test]
fn an_annulus_is_packed_at_an_area_fraction_of_at_least_0_82_without_overlap() {
    use rockcut_engine::plane::packing::{pack_region, PlaneRegion};
    let (r_min, r_max) = (1e-3, 1.5e-3);
    let (center, inner, outer) = (Vec2::new(0.01, -0.02), 0.03, 0.06);
    let region = PlaneRegion::Annulus {
        center,
        inner,
        outer,
    };
    let p = pack_region(&region, r_min, r_max, 3, &never, "region").unwrap();
    println!(
        "annulus: {} discs, area fraction {:.4}",
        p.centers.len(),
        p.area_fraction
    );
    assert!(p.centers.len() > 1000, "{} discs", p.centers.len());
    assert!(p.area_fraction >= 0.82, "area fraction {}", p.area_fraction);
    // Σ π r² over the annulus's own area, π (R² − r²).
    let area: f64 = p.radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
    let ring = std::f64::consts::PI * (outer * outer - inner * inner);
    assert!((p.area_fraction - area / ring).abs() < 1e-12);
    let grid_side = 2.0 * r_max;
    let mut cells = std::collections::HashMap::<(i64, i64), Vec<usize>>::new();
    for (i, (c, r)) in p.centers.iter().zip(&p.radii).enumerate() {
        let rho = (c - center).norm();
        assert!(
            rho + r <= outer + 1e-12,
            "disc {i} outside the outer circle"
        );
        assert!(rho - r >= inner - 1e-12, "disc {i} inside the inner circle");
        let key = (
            (c.x / grid_side).floor() as i64,
            (c.y / grid_side).floor() as i64,
        );
        cells.entry(key).or_default().push(i);
    }
    // No two discs overlap (neighbours within one cell of each other).
    for (&(kx, kz), members) in &cells {
        for &i in members {
            for dx in -1..=1 {
                for dz in -1..=1 {
                    for &j in cells.get(&(kx + dx, kz + dz)).into_iter().flatten() {
                        let d = (p.centers[j] - p.centers[i]).norm();
                        assert!(j == i || d >= p.radii[i] + p.radii[j], "{i}, {j} overlap");
                    }
                }
            }
        }
    }
}

#[test]
fn a_2d_generic_scene_packs_an_annulus_region() {
    let json = serde_json::json!({
        "version": 1, "seed": 1,
        "scene": {"kind": "generic", "dimension": 2,
            "rock": {"region": {"shape": "annulus", "center_m": [0.0, 0.0, 0.0],
                    "inner_radius_m": 0.02, "outer_radius_m": 0.05},
                "radius_min_m": 0.001, "radius_max_m": 0.0015, "density_kg_m3": 2630,
                "bond": {"modulus_pa": 5e10, "tensile_strength_pa": 2e7, "shear_strength_pa": 4e7}}},
        "run": {"duration_s": 1e-6, "force_interval_s": 1e-6}
    });
    let s: rockcut_proto::Scenario = serde_json::from_value(json.clone()).unwrap();
    let built = rockcut_engine::plane::build(&s, &never).unwrap();
    println!(
        "annulus scene: {} discs, area fraction {:.4}",
        built.info.particles, built.info.solid_fraction
    );
    assert!(
        built.info.solid_fraction >= 0.82,
        "{}",
        built.info.solid_fraction
    );
    assert!(built.info.bonds > built.info.particles, "bonded");
    for p in &built.sim.discs.pos {
        assert!((0.02..=0.05).contains(&p.norm()), "{p:?}");
    }
    let refused = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut j = json.clone();
        edit(&mut j);
        let s: rockcut_proto::Scenario = serde_json::from_value(j).unwrap();
        s.validate().unwrap_err().field
    };
    assert_eq!(
        refused(&|j| j["scene"]["fixed_faces"] = serde_json::json!(["x_min"])),
        "scene.fixed_faces"
    );
    assert_eq!(
        refused(&|j| j["scene"]["rock"]["region"]["center_m"][1] = 0.5.into()),
        "scene.rock.region.center_m[1]"
    );
    assert_eq!(
        refused(&|j| j["scene"]["rock"]["region"]["outer_radius_m"] = 0.005.into()),
        "scene.rock.region.outer_radius_m"
    );
    assert_eq!(
        refused(&|j| j["scene"]["dimension"] = 3.into()),
        "scene.rock.region.shape"
    );
}
