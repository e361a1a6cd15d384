//! Grains (clumps) of strengthened intra-grain bonds (`rock.bond.grains`,
//! docs/rock-model.md "Grains"): the Voronoi partition is deterministic and the
//! same on any thread count; every particle is in exactly one grain (its
//! nearest seed) and the grain count is the volume over the grain volume; a
//! pulled intra-grain pair holds past the inter-grain strength and breaks at
//! strength_factor × it, an inter-grain pair at the strength itself (both in the
//! step kn·u_n passes the limit); factors of 1 give the results of no grains bit
//! for bit; a run with grains is the same on 1 and 3 threads and after a
//! checkpoint; bad fields are refused naming them.
mod common;
use rockcut_engine::build::build;
use rockcut_engine::grains::{grain_count, grain_volume, partition, seed_points};
use rockcut_engine::particles::Vec3;
use rockcut_engine::Simulation;
use rockcut_proto::*;

const R: f64 = 0.001;
const MODULUS: f64 = 50e9;
const STRENGTH: f64 = 10e6;

fn grains(size_m: f64, strength_factor: f64, stiffness_factor: f64) -> Option<GrainSpec> {
    Some(GrainSpec {
        size_m,
        strength_factor,
        stiffness_factor,
    })
}

/// The test block of `common` (r 1–1.5 mm, bond strengths 2 MPa: its random
/// velocities of 0.5 m/s break bonds within a few hundred steps) with grains.
fn block(n: usize, g: Option<GrainSpec>) -> Scenario {
    let mut s = common::bonded_block(n, 2e6, 0.5);
    if let Scene::Generic(scene) = &mut s.scene {
        scene.rock.bond.as_mut().unwrap().grains = g;
    }
    s
}

fn generic(s: &Scenario) -> &GenericScene {
    match &s.scene {
        Scene::Generic(g) => g,
        _ => unreachable!("a generic scene"),
    }
}

fn bounds(g: &GenericScene) -> (Vec3, Vec3) {
    match g.rock.region {
        RegionSpec::Box { min_m, max_m } => (Vec3::from(min_m), Vec3::from(max_m)),
        _ => unreachable!("a box"),
    }
}

/// Bit patterns of every bond's constants (kn, kt, rn, rt).
fn bond_bits(sim: &Simulation) -> Vec<[u64; 4]> {
    let b = sim.bonds.as_ref().unwrap();
    b.params
        .iter()
        .map(|p| [p.kn, p.kt, p.rn, p.rt].map(f64::to_bits))
        .collect()
}

#[test]
fn the_partition_is_deterministic_and_the_same_on_one_and_three_threads() {
    let s = block(1500, grains(7.5e-3, 1e3, 1.0));
    let built = build(&s).unwrap();
    let centers = built.sim.particles.pos.clone();
    let (lo, hi) = bounds(generic(&s));
    let on = |threads| common::on_threads(threads, || partition(&centers, lo, hi, 7.5e-3, 7));
    let one = on(1);
    assert_eq!(one, on(3), "partition differs between 1 and 3 threads");
    assert_eq!(one, on(1), "partition differs between two runs");
    let bonds_on = |threads| common::on_threads(threads, || bond_bits(&build(&s).unwrap().sim));
    assert_eq!(
        bonds_on(1),
        bonds_on(3),
        "bond constants differ with threads"
    );
    // Another scenario seed draws other grains.
    assert_ne!(one, partition(&centers, lo, hi, 7.5e-3, 8));
}

#[test]
fn every_particle_is_in_its_nearest_seeds_grain_and_the_count_is_volume_over_grain_volume() {
    let s = block(3000, None);
    let built = build(&s).unwrap();
    let centers = &built.sim.particles.pos;
    let (lo, hi) = bounds(generic(&s));
    let volume = (hi - lo).product();
    for (size, tolerance) in [(5e-3, 0.15), (7.5e-3, 0.05), (10e-3, 0.05)] {
        let seeds = seed_points(lo, hi, size, 7);
        let grain = partition(centers, lo, hi, size, 7);
        assert_eq!(grain.len(), centers.len(), "one grain per particle");
        for (x, &g) in centers.iter().zip(&grain) {
            let d = |k: usize| (seeds[k] - x).norm_squared();
            let nearest = (0..seeds.len())
                .min_by(|&a, &b| d(a).total_cmp(&d(b)))
                .unwrap();
            assert_eq!(d(g as usize), d(nearest), "not the nearest seed");
        }
        // Seeds are drawn at one per grain volume; a few cells may hold no centre.
        let expected = volume / grain_volume(size);
        assert_eq!(seeds.len(), expected.round() as usize);
        let count = grain_count(&grain) as f64;
        assert!(
            count <= expected.round() && count >= (1.0 - tolerance) * expected,
            "size {size}: {count} grains against volume / grain volume = {expected:.1}"
        );
    }
}

/// Two spheres of radius R bonded along x (1 pulled at `v`, 0 held) in a box
/// of 6R × 4R × 4R, with grains of size 4R drawn from `seed`.
fn pair(seed: u64, v: f64, g: Option<GrainSpec>) -> Scenario {
    let mut s = common::bonded_block(10, STRENGTH, 0.0);
    s.seed = seed;
    // Both spheres are prescribed: no free particle sets a critical step.
    s.run.time_step.fixed_s = Some(1e-7);
    let Scene::Generic(scene) = &mut s.scene else {
        unreachable!()
    };
    scene.rock.region = RegionSpec::Box {
        min_m: [-2.0 * R, -2.0 * R, -2.0 * R],
        max_m: [4.0 * R, 2.0 * R, 2.0 * R],
    };
    scene.rock.radius_min_m = R;
    scene.rock.radius_max_m = R;
    scene.rock.contact = None;
    let bond = scene.rock.bond.as_mut().unwrap();
    bond.modulus_pa = MODULUS;
    bond.shear_strength_pa = 1e3 * STRENGTH;
    bond.grains = g;
    let particle = |x: f64, vx: f64| ParticleSpec {
        position_m: [x, 0.0, 0.0],
        radius_m: R,
        material: 0,
        velocity_m_s: [vx, 0.0, 0.0],
        spin_rad_s: [0.0; 3],
        fixed: true,
    };
    scene.particles = Some(vec![particle(0.0, 0.0), particle(2.0 * R, v)]);
    scene.bonds = Some(vec![[0, 1]]);
    s
}

/// Whether the pair of [`pair`] with this scenario seed lies in one grain.
fn same_grain(seed: u64) -> bool {
    let centers = [Vec3::zeros(), Vec3::new(2.0 * R, 0.0, 0.0)];
    let g = partition(
        &centers,
        Vec3::repeat(-2.0 * R),
        Vec3::new(4.0 * R, 2.0 * R, 2.0 * R),
        4.0 * R,
        seed,
    );
    g[0] == g[1]
}

/// Pull the pair until its bond breaks: the bond must hold in every step in
/// which kn·u_n ≤ `limit` and break in the first step it exceeds it; returns
/// the force at the break.
fn pull_to_break(mut sim: Simulation, limit: f64) -> f64 {
    let p = sim.bonds.as_ref().unwrap().params[0];
    for k in 0..100_000 {
        let d = (sim.particles.pos[1] - sim.particles.pos[0]).norm();
        sim.step().unwrap();
        let f = p.kn * (d - p.d0);
        let intact = sim.bonds.as_ref().unwrap().intact[0];
        if f > limit {
            assert!(
                !intact,
                "step {k}: kn·u_n = {f} N > {limit} N but the bond holds"
            );
            return f;
        }
        assert!(intact, "step {k}: broke at kn·u_n = {f} N below {limit} N");
    }
    panic!("never broke");
}

#[test]
fn an_intra_grain_pair_holds_past_the_inter_grain_strength_and_breaks_at_the_factor_times_it() {
    let intra_seed = (1..100)
        .find(|&s| same_grain(s))
        .expect("a seed with one grain");
    let inter_seed = (1..100).find(|&s| !same_grain(s)).expect("a seed with two");
    let area = std::f64::consts::PI * R * R;
    let (factor, stiffening) = (3.0, 2.0);
    let g = grains(4.0 * R, factor, stiffening);
    let v = 2.0; // m/s: ≈ 10³ steps to the inter-grain strength
    let unstiffened = MODULUS * area / (2.0 * R);
    for (seed, rn, kn) in [
        (inter_seed, STRENGTH * area, unstiffened),
        (
            intra_seed,
            factor * STRENGTH * area,
            stiffening * unstiffened,
        ),
    ] {
        let sim = build(&pair(seed, v, g)).unwrap().sim;
        let p = sim.bonds.as_ref().unwrap().params[0];
        assert!(
            (p.rn / rn - 1.0).abs() < 1e-12,
            "seed {seed}: Rn {} against {rn}",
            p.rn
        );
        assert!(
            (p.kn / kn - 1.0).abs() < 1e-12,
            "seed {seed}: kn {} against {kn}",
            p.kn
        );
        let f = pull_to_break(sim, rn);
        assert!(
            f > STRENGTH * area,
            "the break is beyond the inter-grain strength"
        );
    }
    // Without grains the same pair (either seed) breaks at the rock's strength.
    for seed in [intra_seed, inter_seed] {
        pull_to_break(build(&pair(seed, v, None)).unwrap().sim, STRENGTH * area);
    }
}

/// [`digest`] after `steps` steps.
fn state_after(s: &Scenario, steps: usize) -> u64 {
    let mut sim = build(s).unwrap().sim;
    for _ in 0..steps {
        sim.step().unwrap();
    }
    digest(&sim)
}

/// FNV-1a of the bits of every position, velocity and spin.
fn digest(sim: &Simulation) -> u64 {
    let p = &sim.particles;
    p.pos
        .iter()
        .chain(&p.vel)
        .chain(&p.omega)
        .flat_map(|x| [x.x, x.y, x.z].map(f64::to_bits))
        .fold(0xcbf2_9ce4_8422_2325, |h, bits| {
            (h ^ bits).wrapping_mul(0x0100_0000_01b3)
        })
}

#[test]
fn grains_with_factors_of_one_give_the_results_of_no_grains_bit_for_bit() {
    let (none, ones) = (block(400, None), block(400, grains(5e-3, 1.0, 1.0)));
    let strong = block(400, grains(5e-3, 1e3, 1.0));
    assert_eq!(
        bond_bits(&build(&none).unwrap().sim),
        bond_bits(&build(&ones).unwrap().sim)
    );
    let base = state_after(&none, 400);
    assert_eq!(
        base,
        state_after(&ones, 400),
        "factors of 1 changed the run"
    );
    // Strong grains change the run: some bonds are intra-grain, and fewer break.
    let (weak, strong_sim) = (build(&none).unwrap().sim, build(&strong).unwrap().sim);
    let pairs = weak.bonds.as_ref().unwrap().params.iter();
    let strengthened = pairs.zip(&strong_sim.bonds.as_ref().unwrap().params);
    let intra = strengthened.filter(|(a, b)| b.rn == 1e3 * a.rn).count();
    assert!(intra > 0, "some bonds are intra-grain");
    assert_ne!(
        base,
        state_after(&strong, 400),
        "strong grains changed nothing"
    );
}

#[test]
fn bad_grain_fields_are_refused_naming_the_field() {
    let refused = |g: GrainSpec, field: &str| {
        let err = block(100, Some(g)).validate().unwrap_err();
        assert_eq!(
            err.field,
            format!("scene.rock.bond.grains.{field}"),
            "{err:?}"
        );
        assert!(!err.reason.is_empty());
    };
    let ok = GrainSpec {
        size_m: 5e-3,
        strength_factor: 10.0,
        stiffness_factor: 1.0,
    };
    assert!(block(100, Some(ok)).validate().is_ok());
    refused(GrainSpec { size_m: 0.0, ..ok }, "size_m");
    refused(
        GrainSpec {
            size_m: f64::NAN,
            ..ok
        },
        "size_m",
    );
    refused(
        GrainSpec {
            size_m: 1.5e-3,
            ..ok
        },
        "size_m",
    ); // < 2 × radius_min_m
    refused(
        GrainSpec {
            strength_factor: 0.5,
            ..ok
        },
        "strength_factor",
    );
    refused(
        GrainSpec {
            strength_factor: 1e7,
            ..ok
        },
        "strength_factor",
    );
    refused(
        GrainSpec {
            stiffness_factor: 0.0,
            ..ok
        },
        "stiffness_factor",
    );
    refused(
        GrainSpec {
            stiffness_factor: 1e3,
            ..ok
        },
        "stiffness_factor",
    );
    // Defaults: absent factors are 1000 and 1.
    let parsed: GrainSpec = serde_json::from_str(r#"{"size_m": 0.005}"#).unwrap();
    assert_eq!(
        (parsed.strength_factor, parsed.stiffness_factor),
        (1e3, 1.0)
    );
}

#[test]
fn a_run_with_grains_is_bit_identical_on_one_and_three_threads_and_after_a_checkpoint() {
    let s = block(1500, grains(5e-3, 1e3, 2.0));
    let run_on = |threads| common::on_threads(threads, || state_after(&s, 300));
    let one = run_on(1);
    assert_eq!(one, run_on(3), "threads changed a run with grains");
    // Checkpoint at 150 steps, restore into a fresh build, continue to 300.
    let mut half = build(&s).unwrap().sim;
    for _ in 0..150 {
        half.step().unwrap();
    }
    let bytes = serde_json::to_vec(&half.checkpoint()).unwrap();
    let mut resumed = build(&s).unwrap().sim;
    resumed
        .restore(serde_json::from_slice(&bytes).unwrap())
        .unwrap();
    for _ in 0..150 {
        resumed.step().unwrap();
    }
    assert!(resumed.bonds_broken() > 0, "the run breaks bonds");
    assert_eq!(
        one,
        digest(&resumed),
        "checkpoint → restore → continue differs"
    );
}
