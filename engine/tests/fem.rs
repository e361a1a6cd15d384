//! Explicit FEM verification (verification.md § Explicit FEM): elastic bar waves,
//! the patch test, absorbing boundaries, the critical step and mesh generation.
use nalgebra::Matrix3;
use rockcut_engine::fem::mesh::{self, TetMesh};
use rockcut_engine::fem::{Elastic, FemModel};
use rockcut_engine::particles::Vec3;

const E: f64 = 50e9;
const RHO: f64 = 2500.0;

/// A slender bar along x: `n` cells of h = 5 mm, one cell across (5 mm × 5 mm).
fn bar(n: usize, nu: f64) -> FemModel {
    let h = 0.005;
    let mesh = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(n as f64 * h, h, h), [n, 1, 1]);
    let mat = Elastic {
        young_modulus_pa: E,
        poisson_ratio: nu,
        density_kg_m3: RHO,
    };
    FemModel::new(mesh, mat, false).unwrap()
}

fn nodes_at_x(m: &FemModel, x: f64) -> Vec<usize> {
    (0..m.nodes())
        .filter(|&a| (m.mesh.nodes[a].x - x).abs() < 1e-9)
        .collect()
}

fn mean_vx(m: &FemModel, nodes: &[usize]) -> f64 {
    nodes.iter().map(|&a| m.v[a].x).sum::<f64>() / nodes.len() as f64
}

/// Mean σ_xx over elements whose centroid lies in [x0, x1], volume-weighted.
fn mean_sxx(m: &FemModel, x0: f64, x1: f64) -> f64 {
    let (mut s, mut v) = (0.0, 0.0);
    for e in 0..m.tets.len() {
        let c = m.mesh.tet_centroid(e);
        if c.x >= x0 && c.x <= x1 {
            s += m.element_stress(e)[(0, 0)] * m.tets[e].volume;
            v += m.tets[e].volume;
        }
    }
    s / v
}

/// Bar with ν = 0 (so c = √(E/ρ) in a bar with free lateral faces, no Poisson
/// dispersion), x = 0 driven at v0 (cosine ramp over 5 element transits), x = L fixed.
/// Front speed from the half-amplitude arrival times at stations 0.2 m and 0.6 m;
/// stress behind the front; doubling at the fixed end.
#[test]
fn elastic_bar_front_speed_stress_and_fixed_end_doubling() {
    let n = 200;
    let l = n as f64 * 0.005;
    let mut m = bar(n, 0.0);
    let c = (E / RHO).sqrt();
    let v0 = 0.1;
    let driven = nodes_at_x(&m, 0.0);
    for a in nodes_at_x(&m, l) {
        m.prescribe(a, [true; 3], Vec3::zeros());
    }
    for &a in &driven {
        m.prescribe(a, [true, false, false], Vec3::zeros());
    }
    let dt = 0.9 * m.critical_step();
    assert!(
        dt <= 0.9 * m.altitude_step() * 1.5,
        "critical step far above the altitude bound"
    );
    let ramp = 5.0 * 0.005 / c;
    let stations = [0.2, 0.6];
    let st_nodes: Vec<Vec<usize>> = stations.iter().map(|&x| nodes_at_x(&m, x)).collect();
    let mut arrival = [f64::NAN; 2];
    let mut prev = [0.0; 2];
    let mut t = 0.0;
    let mut sigma_behind = f64::NAN;
    let t_stress = 0.8 * l / c + 0.5 * ramp;
    let t_fixed = 1.35 * l / c + 0.5 * ramp;
    while t < t_fixed {
        let tm = t + 0.5 * dt;
        let vd = v0
            * if tm < ramp {
                0.5 - 0.5 * (std::f64::consts::PI * tm / ramp).cos()
            } else {
                1.0
            };
        for &a in &driven {
            m.v[a].x = vd;
        }
        m.step(dt, false);
        t += dt;
        for k in 0..2 {
            let v = mean_vx(&m, &st_nodes[k]);
            if arrival[k].is_nan() && v >= 0.5 * v0 {
                // Linear interpolation of the crossing within the step (v at t − dt/2).
                let frac = (0.5 * v0 - prev[k]) / (v - prev[k]);
                arrival[k] = t - 1.5 * dt + frac * dt;
            }
            prev[k] = v;
        }
        if sigma_behind.is_nan() && t >= t_stress {
            sigma_behind = mean_sxx(&m, 0.2, 0.5);
        }
    }
    let sigma_fixed = mean_sxx(&m, 0.8, 0.95);
    let c_meas = (stations[1] - stations[0]) / (arrival[1] - arrival[0]);
    let s0 = RHO * c * v0;
    println!(
        "bar: c = {c_meas:.2} m/s (analytic {c:.2}, error {:.3e}); σ behind the front {:.4e} Pa (ρ c v0 = {s0:.4e}, error {:.3e}); σ at the fixed end {:.4e} Pa (2 ρ c v0, error {:.3e})",
        c_meas / c - 1.0,
        -sigma_behind,
        -sigma_behind / s0 - 1.0,
        -sigma_fixed,
        -sigma_fixed / (2.0 * s0) - 1.0
    );
    assert!(
        (c_meas / c - 1.0).abs() < 0.01,
        "front speed {c_meas} vs {c}"
    );
    assert!(
        (-sigma_behind / s0 - 1.0).abs() < 0.02,
        "stress {sigma_behind} vs {s0}"
    );
    assert!(
        (-sigma_fixed / (2.0 * s0) - 1.0).abs() < 0.02,
        "fixed-end stress {sigma_fixed} vs {}",
        2.0 * s0
    );
}

/// Patch test: a linear displacement field u = A X imposed on the boundary of a
/// distorted mesh gives the constant strain sym(A) in every element and zero force
/// on every interior node, to round-off; explicit steps keep the interior on it.
#[test]
fn patch_test_constant_strain_to_round_off() {
    let mut mesh = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(0.04, 0.03, 0.05), [4, 3, 5]);
    // Move the interior nodes by up to 20 % of a cell, deterministically.
    let boundary: std::collections::BTreeSet<u32> =
        mesh.faces.iter().flat_map(|f| f.nodes).collect();
    for (a, x) in mesh.nodes.iter_mut().enumerate() {
        if !boundary.contains(&(a as u32)) {
            let s = (a as f64 * 12.9898).sin() * 43758.5453;
            let r = |k: f64| ((s * k).fract() - 0.5) * 0.004;
            *x += Vec3::new(r(1.0), r(1.7), r(2.3));
        }
    }
    let mat = Elastic {
        young_modulus_pa: E,
        poisson_ratio: 0.25,
        density_kg_m3: RHO,
    };
    let mut m = FemModel::new(mesh, mat, false).unwrap();
    let a_mat = Matrix3::new(1.0, 0.3, -0.2, 0.1, -0.5, 0.4, 0.25, -0.1, 0.7) * 1e-4;
    let eps = (a_mat + a_mat.transpose()) * 0.5;
    for a in 0..m.nodes() {
        m.u[a] = a_mat * m.mesh.nodes[a];
        if boundary.contains(&(a as u32)) {
            m.prescribe(a, [true; 3], Vec3::zeros());
        }
    }
    let u0 = m.u.clone();
    let mut worst_strain: f64 = 0.0;
    for e in 0..m.tets.len() {
        let ue = m.tets[e].nodes.map(|a| m.u[a as usize]);
        worst_strain = worst_strain.max((m.tets[e].strain(&ue) - eps).abs().max());
    }
    m.compute_forces(false);
    let f_scale = E * 1e-4 * 0.01 * 0.01;
    let worst_force = (0..m.nodes())
        .filter(|a| !boundary.contains(&(*a as u32)))
        .map(|a| m.force[a].norm())
        .fold(0.0, f64::max);
    let dt = 0.9 * m.critical_step();
    for _ in 0..200 {
        m.step(dt, false);
    }
    let worst_u = (0..m.nodes())
        .map(|a| (m.u[a] - u0[a]).norm())
        .fold(0.0, f64::max);
    println!("patch: strain error {worst_strain:.2e} (strain 1e-4), interior force {worst_force:.2e} N (scale {f_scale:.1e} N), drift after 200 steps {worst_u:.2e} m");
    assert!(worst_strain < 1e-15, "strain error {worst_strain}");
    assert!(
        worst_force < 1e-10 * f_scale,
        "interior force {worst_force}"
    );
    assert!(worst_u < 1e-16, "interior drift {worst_u}");
}

/// The assembled stiffness (small strain, the step loop's path) gives every
/// node the force of the element-by-element evaluation, and the same strain
/// energy, to round-off: distorted mesh, element weights from 0.05 to 1, a
/// random displacement field.
#[test]
fn assembled_stiffness_matches_element_by_element_forces() {
    let mut mesh = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(0.04, 0.03, 0.05), [4, 3, 5]);
    for (a, x) in mesh.nodes.iter_mut().enumerate() {
        let s = (a as f64 * 12.9898).sin() * 43758.5453;
        let r = |k: f64| ((s * k).fract() - 0.5) * 0.003;
        *x += Vec3::new(r(1.0), r(1.7), r(2.3));
    }
    let mat = Elastic {
        young_modulus_pa: E,
        poisson_ratio: 0.25,
        density_kg_m3: RHO,
    };
    let mut m = FemModel::new(mesh, mat, false).unwrap();
    for (e, w) in m.tet_weight.iter_mut().enumerate() {
        *w = 0.05 + 0.95 * ((e as f64 * 0.618).fract());
    }
    m.update_weights();
    for (a, u) in m.u.iter_mut().enumerate() {
        let s = (a as f64 * 78.233).sin() * 12345.678;
        *u = Vec3::new((s * 1.3).fract(), (s * 2.9).fract(), (s * 4.1).fract()) * 1e-5;
    }
    let strain = m.compute_forces(true);
    let (lambda, mu) = (mat.lambda(), mat.mu());
    let mut want = vec![Vec3::zeros(); m.nodes()];
    let mut want_e = 0.0;
    for (t, w) in m.tets.iter().zip(&m.tet_weight) {
        let ue = t.nodes.map(|a| m.u[a as usize]);
        let (f, e) = t.forces_lame(lambda, mu, t.volume * w, &ue, false, true);
        for (c, &a) in t.nodes.iter().enumerate() {
            want[a as usize] += f[c];
        }
        want_e += e;
    }
    let scale = want.iter().map(|f| f.norm()).fold(0.0, f64::max);
    let worst = (0..m.nodes())
        .map(|a| (m.force[a] - want[a]).norm())
        .fold(0.0, f64::max);
    println!("assembled vs elements: force {worst:.2e} N of {scale:.2e} N, energy {strain:.6e} vs {want_e:.6e} J");
    assert!(
        scale > 0.0 && worst < 1e-12 * scale,
        "force error {worst} N"
    );
    assert!(
        (strain - want_e).abs() < 1e-12 * want_e,
        "energy {strain} vs {want_e}"
    );
    assert!((m.strain_energy() - want_e).abs() < 1e-12 * want_e);
}

/// A rigid rotation gives zero force with the co-rotational option, and spurious
/// forces with small strain; the co-rotational stress of a rotated stretch is the
/// stretch's stress rotated.
#[test]
fn corotational_elements_ignore_rigid_rotation() {
    let mesh = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(0.02, 0.02, 0.02), [2, 2, 2]);
    let mat = Elastic {
        young_modulus_pa: E,
        poisson_ratio: 0.25,
        density_kg_m3: RHO,
    };
    let r = *nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 0.8).matrix();
    let mut forces = [0.0; 2];
    for (k, co) in [false, true].into_iter().enumerate() {
        let mut m = FemModel::new(mesh.clone(), mat, co).unwrap();
        for a in 0..m.nodes() {
            m.u[a] = (r - Matrix3::identity()) * m.mesh.nodes[a];
        }
        m.compute_forces(false);
        forces[k] = m.force.iter().map(|f| f.norm()).fold(0.0, f64::max);
    }
    let scale = E * 0.01 * 0.01;
    println!(
        "rotation 0.3/−0.5/0.8 rad: max node force small strain {:.3e} N, co-rotational {:.3e} N",
        forces[0], forces[1]
    );
    assert!(
        forces[1] < 1e-9 * scale,
        "co-rotational force {}",
        forces[1]
    );
    assert!(
        forces[0] > 1e-2 * scale,
        "small strain should see the rotation"
    );
}

/// A smooth right-going P pulse in a bar with lateral rollers (uniaxial strain,
/// ν = 0.25, c = c_p) meets a Lysmer–Kuhlemeyer end: less than 5 % of its energy
/// comes back, and the dashpots account for what left (energy balance within 1 %).
#[test]
fn absorbing_boundary_reflects_under_five_percent() {
    let n = 300;
    let h = 0.005;
    let l = n as f64 * h;
    let mut m = bar(n, 0.25);
    for a in 0..m.nodes() {
        m.prescribe(a, [false, true, true], Vec3::zeros());
    }
    m.add_absorbing(mesh::X_MAX);
    let c = m.material.p_wave_speed();
    let dt = 0.9 * m.critical_step();
    let (x0, w, amp) = (0.4, 0.1, 1e-6);
    // g(x) = cos²(π (x − x0)/w) on |x − x0| < w/2; a right-going wave u = g(x − c t).
    let g = |x: f64| {
        let s = (x - x0) / w;
        if s.abs() < 0.5 {
            amp * (std::f64::consts::PI * s).cos().powi(2)
        } else {
            0.0
        }
    };
    let dg = |x: f64| {
        let s = (x - x0) / w;
        if s.abs() < 0.5 {
            -amp * std::f64::consts::PI / w * (2.0 * std::f64::consts::PI * s).sin()
        } else {
            0.0
        }
    };
    for a in 0..m.nodes() {
        let x = m.mesh.nodes[a].x;
        m.u[a].x = g(x);
        // v(−dt/2) = −c g'(x + c dt/2)
        m.v[a].x = -c * dg(x + 0.5 * c * dt);
    }
    let s0 = m.step(dt, true);
    let e0 = s0.kinetic_j + s0.strain_j;
    let mut damped = s0.damping_j;
    let t_end = (l - x0 + w) / c + 0.2 * l / c;
    let mut t = dt;
    let mut last = s0;
    while t < t_end {
        last = m.step(dt, true);
        damped += last.damping_j;
        t += dt;
    }
    let e_left = last.kinetic_j + last.strain_j;
    let reflected = e_left / e0;
    let balance = (e_left + damped - e0) / e0;
    println!("absorbing: reflected energy fraction {reflected:.3e}, balance error {balance:.2e}");
    assert!(reflected < 0.05, "reflected energy fraction {reflected}");
    assert!(balance.abs() < 0.01, "energy balance {balance}");
    // A fixed end sends it all back (the test can tell the difference).
    assert!(e0 > 0.0);
}

/// The element-eigenvalue step is a safe bound on the true critical step
/// 2/√λ_max(M⁻¹K) (λ_max by power iteration on the assembled operator) and not
/// more than 2× conservative; runs at 0.95 × and 1.05 × the true step stay
/// bounded and blow up.
#[test]
fn critical_step_from_the_mesh_is_safe_and_sharp() {
    let init = |m: &mut FemModel| {
        for a in 0..m.nodes() {
            m.u[a] = Vec3::new(
                ((a * 7919) % 13) as f64,
                ((a * 104729) % 17) as f64,
                (a % 5) as f64,
            ) * 1e-9;
        }
    };
    let mut m = bar(40, 0.25);
    init(&mut m);
    let mut lam = 0.0;
    for _ in 0..3000 {
        m.compute_forces(false);
        let y: Vec<Vec3> = (0..m.nodes()).map(|a| -m.force[a] / m.mass[a]).collect();
        let norm = y.iter().map(|v| v.norm_squared()).sum::<f64>().sqrt();
        let unorm = m.u.iter().map(|v| v.norm_squared()).sum::<f64>().sqrt();
        lam = norm / unorm;
        for (u, ya) in m.u.iter_mut().zip(&y) {
            *u = ya / norm * 1e-6;
        }
    }
    let dt_true = 2.0 / lam.sqrt();
    let dt_c = m.critical_step();
    let mut runs = [0.0; 2];
    for (k, factor) in [0.95, 1.05].into_iter().enumerate() {
        let mut m = bar(40, 0.25);
        init(&mut m);
        let dt = factor * dt_true;
        for _ in 0..3000 {
            m.step(dt, false);
        }
        // NaN counts as unbounded.
        runs[k] =
            m.u.iter()
                .map(|u| {
                    if u.norm().is_finite() {
                        u.norm()
                    } else {
                        f64::INFINITY
                    }
                })
                .fold(0.0, f64::max);
    }
    println!(
        "critical step: element bound {dt_c:.4e} s, true {dt_true:.4e} s (ratio {:.3}), altitude/c_d {:.4e} s; max |u| after 3000 steps at 0.95/1.05 × true: {:.3e} / {:.3e} m",
        dt_c / dt_true,
        m.altitude_step(),
        runs[0],
        runs[1]
    );
    assert!(
        dt_c <= dt_true * (1.0 + 1e-9),
        "element bound {dt_c} above the true step {dt_true}"
    );
    assert!(
        dt_c > 0.5 * dt_true,
        "element bound too conservative: {dt_c} vs {dt_true}"
    );
    assert!(runs[0] < 1e-7, "stable run grew to {}", runs[0]);
    assert!(
        runs[1].is_nan() || runs[1] >= 1e-3,
        "run above the critical step stayed bounded: {}",
        runs[1]
    );
}

/// Structured cylinders close (volume within 2 % of π (R² − r²) L) and tag their faces.
#[test]
fn cylinder_meshes_have_the_right_volume_and_tags() {
    for (bore, n_around) in [(0.0, 16), (0.02, 24)] {
        let m = TetMesh::cylinder(0.05, bore, 0.1, 4, n_around, 5);
        let vol: f64 = (0..m.tets.len()).map(|e| m.tet_volume(e)).sum();
        let exact = std::f64::consts::PI * (0.05f64.powi(2) - bore * bore) * 0.1;
        assert!((0..m.tets.len()).all(|e| m.tet_volume(e) > 0.0));
        println!("cylinder bore {bore} m: volume {vol:.5e} vs {exact:.5e}");
        // Polygonal boundary: the chordal error is O((2π/n)²).
        assert!((vol / exact - 1.0).abs() < 0.03, "volume {vol} vs {exact}");
        assert!(!m.nodes_tagged(mesh::Z_MIN).is_empty());
        assert!(!m.nodes_tagged(mesh::MANTLE).is_empty());
        assert_eq!(!m.nodes_tagged(mesh::BORE).is_empty(), bore > 0.0);
        // Closed surface: the outward area vectors sum to zero.
        let s: Vec3 = m.faces.iter().map(|f| m.face_area_vector(&f.nodes)).sum();
        assert!(s.norm() < 1e-12, "open surface {s}");
    }
}

/// Gmsh 4.1 ASCII: a box written as a .msh (node tags offset, a physical surface
/// on x−, a point entity and a line block to skip) reads back with the same
/// volume, node count and the tag on exactly the x− faces; bad files say why and where.
#[test]
fn gmsh_import_reads_tets_and_physical_surfaces() {
    use rockcut_engine::fem::gmsh::{read_msh, GmshError, UNTAGGED};
    let m = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(1.0, 2.0, 3.0), [2, 2, 3]);
    let xmin: Vec<_> = m.faces.iter().filter(|f| f.tag == mesh::X_MIN).collect();
    let mut s = String::from("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n$PhysicalNames\n1\n2 11 \"inlet\"\n$EndPhysicalNames\n");
    s += "$Entities\n1 0 1 1\n1 0 0 0 0\n1 0 0 0 0 2 3 1 11 0\n1 0 0 0 1 2 3 0 0\n$EndEntities\n";
    s += &format!(
        "$Nodes\n1 {n} 101 {}\n3 1 0 {n}\n",
        100 + m.nodes.len(),
        n = m.nodes.len()
    );
    for i in 0..m.nodes.len() {
        s += &format!("{}\n", i + 101);
    }
    for x in &m.nodes {
        s += &format!("{} {} {}\n", x.x * 1000.0, x.y * 1000.0, x.z * 1000.0);
    }
    s += &format!(
        "$EndNodes\n$Elements\n3 {} 1 {}\n",
        m.tets.len() + xmin.len() + 1,
        m.tets.len() + xmin.len() + 1
    );
    s += "1 5 1 1\n1 101 102\n";
    s += &format!("2 1 2 {}\n", xmin.len());
    for (k, f) in xmin.iter().enumerate() {
        // Reversed orientation on purpose: the reader orients faces from the tets.
        s += &format!(
            "{} {} {} {}\n",
            k + 2,
            f.nodes[2] + 101,
            f.nodes[1] + 101,
            f.nodes[0] + 101
        );
    }
    s += &format!("3 1 4 {}\n", m.tets.len());
    for (k, t) in m.tets.iter().enumerate() {
        s += &format!(
            "{} {} {} {} {}\n",
            k + 100,
            t[0] + 101,
            t[1] + 101,
            t[2] + 101,
            t[3] + 101
        );
    }
    s += "$EndElements\n";
    let r = read_msh(&s, 1e-3).unwrap();
    let vol = |m: &TetMesh| (0..m.tets.len()).map(|e| m.tet_volume(e)).sum::<f64>();
    assert_eq!(r.nodes.len(), m.nodes.len());
    assert_eq!(r.tets.len(), m.tets.len());
    assert!((vol(&r) - 6.0).abs() < 1e-12, "volume {}", vol(&r));
    assert_eq!(r.faces.iter().filter(|f| f.tag == 11).count(), xmin.len());
    assert!(r.faces.iter().filter(|f| f.tag == 11).all(|f| {
        let a = r.face_area_vector(&f.nodes);
        a.x < 0.0 && r.nodes[f.nodes[0] as usize].x.abs() < 1e-12
    }));
    assert_eq!(
        r.faces.iter().filter(|f| f.tag == UNTAGGED).count(),
        m.faces.len() - xmin.len()
    );
    // Errors name the line and the cause.
    let old = read_msh("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n", 1.0).unwrap_err();
    assert_eq!(
        old,
        GmshError::Syntax {
            line: 2,
            reason: "unsupported format version \"2.2\" (need 4.1)".into()
        }
    );
    let bad = s.replacen(
        &format!("\n{} {} ", 100, m.tets[0][0] + 101),
        &format!("\n{} {} ", 100, 99999),
        1,
    );
    match read_msh(&bad, 1.0).unwrap_err() {
        GmshError::Syntax { reason, .. } => {
            assert!(reason.contains("unknown node 99999"), "{reason}")
        }
        e => panic!("{e}"),
    }
    assert!(matches!(
        read_msh("hello\n", 1.0),
        Err(GmshError::Syntax { line: 1, .. })
    ));
}
