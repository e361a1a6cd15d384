//! Tests of the packings: density, overlap, regions, cancellation, neighbour pairs.

use super::*;

const K15: f64 = 1.5;

/// Spec whose `r_min` makes `pack` draw about `n` spheres of ratio `k`.
fn spec_for(region: Region, n: f64, k: f64, seed: u64) -> PackingSpec {
    let m3 = (1.0 + k) * (1.0 + k * k) / 4.0;
    let r_min = (TARGET_FRACTION * region.volume() / (n * 4.0 / 3.0 * PI * m3)).cbrt();
    PackingSpec {
        region,
        r_min,
        r_max: k * r_min,
        seed,
    }
}

fn cube(side: f64) -> Region {
    Region::Box {
        min: V3::new(-0.3, 0.1, 2.0),
        max: V3::new(-0.3 + side, 0.1 + side, 2.0 + side),
    }
}

fn brute_pairs(c: &[V3], r: &[f64], gap: f64) -> Vec<(u32, u32)> {
    let mut out = Vec::new();
    for i in 0..c.len() {
        for j in i + 1..c.len() {
            if (c[i] - c[j]).norm() - r[i] - r[j] < gap {
                out.push((i as u32, j as u32));
            }
        }
    }
    out
}

/// Brute-force checks of everything `pack` promises; returns the packing.
fn packed_valid(spec: &PackingSpec) -> Packing {
    let p = pack(spec).expect("valid spec");
    let (r_min, r_max) = (spec.r_min, spec.r_max);
    let mean_vol = 4.0 / 3.0 * PI * (r_min + r_max) * (r_min * r_min + r_max * r_max) / 4.0;
    let n = (TARGET_FRACTION * spec.region.volume() / mean_vol).floor() as usize;
    assert_eq!((p.centers.len(), p.radii.len()), (n, n));
    let worst = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .map(|(i, j)| p.radii[i] + p.radii[j] - (p.centers[i] - p.centers[j]).norm())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(worst <= 1e-3 * r_min, "overlap {worst:e} > 1e-3 r_min");
    let outside = (0..n).filter(|&i| !spec.region.contains_sphere(&p.centers[i], p.radii[i]));
    assert_eq!(outside.count(), 0, "spheres outside the region");
    let vol: f64 = p.radii.iter().map(|r| 4.0 / 3.0 * PI * r * r * r).sum();
    assert!((p.solid_fraction - vol / spec.region.volume()).abs() < 1e-12);
    // One common factor s in [0.95, 1] on radii drawn uniform in [r_min, r_max].
    let (lo, hi) = (
        p.radii.iter().fold(f64::INFINITY, |a, &b| a.min(b)),
        max_of(&p.radii),
    );
    assert!(lo >= 0.95 * r_min && hi <= r_max && hi / lo <= r_max / r_min * (1.0 + 1e-12));
    let mean = p.radii.iter().sum::<f64>() / n as f64;
    let uniform = (mean / hi - (r_min + r_max) / (2.0 * r_max)).abs() < 0.03;
    assert!(n < 100 || uniform, "radii not uniform");
    p
}

#[test]
fn box_at_ratio_1_5_is_dense() {
    let p = packed_valid(&spec_for(cube(0.05), 5000.0, K15, 11));
    let phi = p.solid_fraction;
    assert!(phi >= 0.60, "solid fraction {phi}");
}

#[test]
fn deterministic_for_seed_and_thread_count() {
    let spec = spec_for(cube(0.02), 2000.0, K15, 5);
    let bits = |p: &Packing| -> Vec<u64> {
        let c = p.centers.iter().flat_map(|c| c.iter().map(|x| x.to_bits()));
        c.chain(p.radii.iter().map(|r| r.to_bits())).collect()
    };
    let on = |threads: usize, spec: &PackingSpec| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build();
        let pool = pool.expect("thread pool");
        bits(&pool.install(|| pack(spec)).expect("valid spec"))
    };
    let reference = on(1, &spec);
    assert_eq!(reference, on(3, &spec), "thread count changed the packing");
    let again = bits(&pack(&spec).expect("valid spec"));
    assert_eq!(reference, again, "second run differs");
    let other = PackingSpec {
        seed: 6,
        ..spec.clone()
    };
    assert_ne!(reference, on(2, &other), "seed ignored");
}

#[test]
fn ratio_1_8_packs_and_pairs_match_brute_force() {
    let p = packed_valid(&spec_for(cube(0.03), 2000.0, 8.0, 3));
    let phi = p.solid_fraction;
    assert!(phi > 0.55, "solid fraction {phi}");
    let mean = p.radii.iter().sum::<f64>() / p.radii.len() as f64;
    for gap in [0.1 * mean, 0.0, -1e-6 * mean, 3.0 * mean, -1e9] {
        let fast = pairs_within_gap(&p.centers, &p.radii, gap);
        assert_eq!(fast, brute_pairs(&p.centers, &p.radii, gap), "gap {gap}");
        let z = mean_coordination(&p.centers, &p.radii, gap);
        assert_eq!(z, 2.0 * fast.len() as f64 / p.radii.len() as f64);
    }
    assert!(pairs_within_gap(&p.centers, &p.radii, 0.1 * mean).len() > p.radii.len());
}

#[test]
fn pairs_handle_degenerate_input() {
    let c = [
        V3::zeros(),
        V3::new(1.0, 0.0, 0.0),
        V3::repeat(f64::NAN),
        V3::repeat(1e300),
    ];
    let r = [0.6, 0.6, 1.0, 1.0];
    assert_eq!(pairs_within_gap(&c, &r, 0.0), vec![(0, 1)]);
    assert_eq!(
        pairs_within_gap(&c, &r, f64::INFINITY).len(),
        brute_pairs(&c, &r, f64::INFINITY).len()
    );
    assert!(pairs_within_gap(&[], &[], 1.0).is_empty());
    assert_eq!(mean_coordination(&[], &[], 1.0), 0.0);
}

#[test]
fn tilted_cylinder_is_filled_and_contained() {
    let region = Region::Cylinder {
        base: V3::new(0.4, -0.2, 1.0),
        axis: V3::new(1.0, 2.0, 0.5),
        radius: 0.02,
        length: 0.05,
    };
    let p = packed_valid(&spec_for(region, 3000.0, K15, 9));
    let phi = p.solid_fraction;
    assert!(phi > 0.58, "solid fraction {phi}");
}

#[test]
fn region_volume_and_containment() {
    let b = cube(2.0);
    assert!((b.volume() - 8.0).abs() < 1e-12);
    assert!(b.contains_sphere(&V3::new(0.7, 1.1, 3.0), 0.999));
    assert!(!b.contains_sphere(&V3::new(0.7, 1.1, 3.0), 1.01));
    let axis = V3::new(0.0, 0.0, 2.0);
    let c = Region::Cylinder {
        base: V3::zeros(),
        axis,
        radius: 1.0,
        length: 3.0,
    };
    assert!((c.volume() - 3.0 * PI).abs() < 1e-12);
    assert!(c.contains_sphere(&V3::new(0.5, 0.0, 1.0), 0.5));
    assert!(!c.contains_sphere(&V3::new(0.5, 0.1, 1.0), 0.5));
    assert!(!c.contains_sphere(&V3::new(0.0, 0.0, 2.6), 0.5));
    assert!(!c.contains_sphere(&V3::new(0.0, 0.0, 1.0), -0.1));
}

#[test]
fn invalid_input_names_the_field() {
    let good = spec_for(cube(0.01), 500.0, K15, 1);
    let (r, one) = (good.r_min, V3::repeat(1.0));
    let cyl = |base: V3, axis: V3, radius: f64, length: f64| PackingSpec {
        region: Region::Cylinder {
            base,
            axis,
            radius,
            length,
        },
        ..good.clone()
    };
    let boxed = |min: V3, max: V3| PackingSpec {
        region: Region::Box { min, max },
        ..good.clone()
    };
    let radii = |r_min: f64, r_max: f64| PackingSpec {
        r_min,
        r_max,
        ..good.clone()
    };
    let cases = [
        (radii(0.0, r), "r_min"),
        (radii(-r, r), "r_min"),
        (radii(f64::NAN, r), "r_min"),
        (radii(r, 0.9 * r), "r_max"),
        (radii(r, f64::INFINITY), "r_max"),
        (radii(r, 8.01 * r), "r_max"),
        (boxed(V3::zeros(), V3::repeat(10.0)), "r_min"),
        (boxed(V3::repeat(f64::NAN), one), "region.min"),
        (
            boxed(V3::zeros(), V3::new(1.0, f64::INFINITY, 1.0)),
            "region.max",
        ),
        (boxed(V3::zeros(), V3::new(1.0, 0.0, 1.0)), "region.max"),
        (boxed(V3::zeros(), V3::new(1.0, 1.0, 2.9 * r)), "region"),
        (cyl(V3::repeat(f64::NAN), one, 0.1, 0.1), "region.base"),
        (cyl(V3::zeros(), V3::zeros(), 0.1, 0.1), "region.axis"),
        (
            cyl(V3::zeros(), V3::repeat(f64::NAN), 0.1, 0.1),
            "region.axis",
        ),
        (cyl(V3::zeros(), one, 0.0, 0.1), "region.radius"),
        (cyl(V3::zeros(), one, 1.4 * r, 0.1), "region.radius"),
        (cyl(V3::zeros(), one, 0.1, -1.0), "region.length"),
        (cyl(V3::zeros(), one, 0.1, 2.9 * r), "region.length"),
    ];
    for (spec, field) in cases {
        match pack(&spec) {
            Err(PackingError::Invalid { field: f, .. }) => assert_eq!(f, field, "{spec:?}"),
            Ok(p) => panic!("{spec:?} accepted with {} spheres", p.radii.len()),
            Err(PackingError::Cancelled) => unreachable!("nobody cancels"),
        }
    }
    // The smallest regions that fit one r_max sphere are accepted.
    let tight = cyl(V3::zeros(), one, 1.5 * r, 3.0 * r);
    assert_eq!(packed_valid(&tight).radii.len(), 1);
}

/// `cargo test --release -p rockcut-engine packing -- --ignored --nocapture`
#[test]
#[ignore]
fn pack_40k_timing() {
    let region = Region::Box {
        min: V3::zeros(),
        max: V3::new(0.10, 0.05, 0.05),
    };
    let spec = spec_for(region, 40_000.0, K15, 1);
    let t = std::time::Instant::now();
    let p = pack(&spec).expect("valid spec");
    let secs = t.elapsed().as_secs_f64();
    let mean = p.radii.iter().sum::<f64>() / p.radii.len() as f64;
    let z = mean_coordination(&p.centers, &p.radii, 0.1 * mean);
    let (n, phi) = (p.radii.len(), p.solid_fraction);
    eprintln!(
        "pack_40k_timing: N={n} solid_fraction={phi:.4} coordination={z:.3} seconds={secs:.2}"
    );
}
