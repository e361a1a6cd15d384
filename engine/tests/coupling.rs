//! DEM/FEM coupling verification (verification.md § DEM/FEM coupling): a wave
//! crossing the overlap from FEM into DEM and back, the penalty trade-off
//! (reflection and constraint error against k_DF), mismatched impedances, energy
//! conservation of the coupled system, and exact restart of a hybrid state.
//!
//! The model: a bar along x of 5 mm tetrahedral cells (one cell across, lateral
//! rollers, ν = 0: 1-D waves at c = √(E/ρ)) on [0, L_F], and a chain of bonded
//! spheres along its axis with k = E A / a and m = ρ A a (the lumped bar it is
//! equivalent to) on [L_F − L_o, L]; the overlap is [L_F − L_o, L_F].
use rockcut_engine::bonds::{BondParams, Bonds};
use rockcut_engine::coupling::{apply_weights, Hybrid, Method, Overlap};
use rockcut_engine::fem::{Elastic, FemModel, TetMesh};
use rockcut_engine::particles::{Particles, Vec3};
use rockcut_engine::simulation::{Settings, Simulation};
use rockcut_engine::timestep::{check_interval, critical_step, fe_substeps};

const H: f64 = 0.005;
const E: f64 = 50e9;
const RHO: f64 = 2500.0;

struct Bar {
    sim: Simulation,
    l_f: f64,
    l_o: f64,
    c: f64,
}

/// `n_fe` FE cells, overlap of `n_o` cells, DEM chain reaching `n_dem` spacings
/// past the FE end, DEM modulus `e_dem`.
fn coupled_bar(n_fe: usize, n_o: usize, n_dem: usize, e_dem: f64, method: Method) -> Bar {
    let l_f = n_fe as f64 * H;
    let l_o = n_o as f64 * H;
    let mesh = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(l_f, H, H), [n_fe, 1, 1]);
    let mat = Elastic {
        young_modulus_pa: E,
        poisson_ratio: 0.0,
        density_kg_m3: RHO,
    };
    let mut fem = FemModel::new(mesh, mat, false).unwrap();
    for a in 0..fem.nodes() {
        fem.prescribe(a, [false, true, true], Vec3::zeros());
    }
    let area = H * H;
    let mut p = Particles::default();
    let x_start = l_f - l_o + 0.5 * H;
    let n_p = n_o + n_dem;
    for i in 0..n_p {
        p.push(
            Vec3::new(x_start + i as f64 * H, 0.5 * H, 0.5 * H),
            0.5 * H,
            0,
            RHO,
        );
        let m = RHO * area * H;
        p.mass[i] = m;
        p.inv_mass[i] = 1.0 / m;
        p.inv_inertia[i] = 1.0 / (0.4 * m * 0.25 * H * H);
    }
    let kn = e_dem * area / H;
    let params = (0..n_p - 1)
        .map(|i| BondParams {
            i: i as u32,
            j: i as u32 + 1,
            kn,
            kt: 0.3 * kn,
            rn: 1e30,
            rt: 1e30,
            d0: H,
        })
        .collect();
    let mut bonds = Bonds::new(n_p, params);
    let big = 1e3;
    let overlap = Overlap {
        core_min: Vec3::new(l_f, -big, -big),
        core_max: Vec3::repeat(big),
        width_m: l_o,
    };
    apply_weights(&overlap, &mut p, Some(&mut bonds), &mut fem);
    let method = match method {
        Method::Penalty { stiffness_n_m } => Method::Penalty {
            stiffness_n_m: stiffness_n_m * kn,
        },
        m => m,
    };
    let hybrid = Hybrid::new(fem, &p, overlap, method).unwrap();
    assert_eq!(hybrid.links.len(), n_o, "one link per overlap particle");
    let dem = critical_step(&p, Some(&bonds), None, &[]);
    let dt = 0.9 * hybrid.critical_step(&p, dem.dt_s);
    let settings = Settings {
        dt,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin: 0.1 * H,
        energy_interval: 50,
        energy_error_limit: 1.0,
        max_speed: 1e3,
        domain: None,
    };
    let mut sim = Simulation::new(p, Some(bonds), None, Vec::new(), settings);
    sim.hybrid = Some(Box::new(hybrid));
    Bar {
        sim,
        l_f,
        l_o,
        c: (E / RHO).sqrt(),
    }
}

/// Right-going cos² displacement pulse of width `w` centred at `x0` in the FE part.
fn launch(bar: &mut Bar, x0: f64, w: f64, amp: f64) {
    let c = bar.c;
    let h = bar.sim.hybrid.as_mut().unwrap();
    // The FE's velocities live at its own half steps.
    let dt = bar.sim.settings.dt * f64::from(h.fe_substeps);
    let fem = &mut h.fem;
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
    for a in 0..fem.nodes() {
        let x = fem.mesh.nodes[a].x;
        fem.u[a].x = g(x);
        fem.v[a].x = -c * dg(x + 0.5 * c * dt);
    }
}

/// Energy in the FE part left of the overlap (x < L_F − L_o), J.
fn fe_energy_left(bar: &Bar) -> f64 {
    let h = bar.sim.hybrid.as_ref().unwrap();
    let fem = &h.fem;
    let x_end = bar.l_f - bar.l_o;
    let mut e = 0.0;
    for (k, t) in fem.tets.iter().enumerate() {
        if fem.mesh.tet_centroid(k).x < x_end {
            let ue = t.nodes.map(|a| fem.u[a as usize]);
            e += t.internal_forces(&fem.material, &ue, false).1;
        }
    }
    for a in 0..fem.nodes() {
        if fem.mesh.nodes[a].x < x_end - 1e-9 {
            e += 0.5 * fem.mass[a] * fem.v[a].norm_squared();
        } else if fem.mesh.nodes[a].x < x_end + 1e-9 {
            // The boundary node plane: half its mass belongs to the left part.
            e += 0.25 * fem.mass[a] * fem.v[a].norm_squared();
        }
    }
    e
}

fn run_until(bar: &mut Bar, t_end: f64, gap: &mut f64) {
    while bar.sim.time_s < t_end {
        bar.sim.step().unwrap();
        let h = bar.sim.hybrid.as_ref().unwrap();
        *gap = gap.max(h.max_gap(&bar.sim.particles));
    }
}

/// The particles step at dt / `div`, the FE side every `n` of their steps.
fn subcycle(bar: &mut Bar, div: u32, n: u32) {
    bar.sim.settings.dt /= f64::from(div);
    bar.sim.hybrid.as_mut().unwrap().fe_substeps = n;
}

/// The chain `s` times stiffer and lighter: the same impedance (no reflection
/// from the materials), waves `s` times faster, a particle step `s` times
/// shorter; dt becomes 0.9 of the particles' bound and the FE side takes the
/// step `timestep::fe_substeps` chooses.
fn stiff_chain(bar: &mut Bar, s: f64) -> u32 {
    let sim = &mut bar.sim;
    let p = &mut sim.particles;
    for i in 0..p.len() {
        p.mass[i] /= s;
        p.inv_mass[i] *= s;
        p.inv_inertia[i] *= s;
    }
    let b = sim.bonds.as_mut().unwrap();
    for q in &mut b.params {
        q.kn *= s;
        q.kt *= s;
    }
    let dem = critical_step(&sim.particles, sim.bonds.as_ref(), None, &[]);
    let h = sim.hybrid.as_mut().unwrap();
    sim.settings.dt = 0.9 * h.critical_step(&sim.particles, dem.dt_s);
    let (dt, fe) = (sim.settings.dt, h.fem.critical_step());
    h.fe_substeps = fe_substeps(None, dt, fe).unwrap();
    sim.settings.energy_interval = check_interval(sim.settings.energy_interval, h.fe_substeps);
    h.fe_substeps
}

/// Reflected fraction at the first crossing (FEM → DEM), fraction lost after the
/// round trip (DEM free end, back into FEM), and max |χ| / amplitude.
fn crossing(method: Method, width_cells: usize, div: u32, n: u32) -> (f64, f64, f64) {
    let (n_fe, n_o) = (4 * width_cells, 4);
    let n_dem = 3 * width_cells;
    let mut bar = coupled_bar(n_fe, n_o, n_dem, E, method);
    subcycle(&mut bar, div, n);
    let w = width_cells as f64 * H;
    let amp = 1e-6;
    let x0 = bar.l_f - bar.l_o - 1.5 * w;
    launch(&mut bar, x0, w, amp);
    let e0 = fe_energy_left(&bar);
    let c = bar.c;
    let mut gap = 0.0;
    // Fully past the overlap into the chain (front at ~L_F + w), before the chain end.
    let t1 = (bar.l_f - x0 + 0.5 * w + 0.5 * width_cells as f64 * H) / c;
    run_until(&mut bar, t1, &mut gap);
    let r1 = fe_energy_left(&bar) / e0;
    // Back from the free end and fully into the pure FE part again.
    let l_end = bar.l_f - bar.l_o + (n_o + n_dem) as f64 * H;
    let t2 = (l_end - x0 + (l_end - bar.l_f + bar.l_o) + 2.0 * w) / c;
    run_until(&mut bar, t2, &mut gap);
    let back = fe_energy_left(&bar) / e0;
    (r1, 1.0 - back, gap / amp)
}

/// Lagrange multipliers: a wave of 10, 20 and 40 element lengths crosses the
/// overlap with under 2 % of its energy reflected, and comes back through it with
/// under 2 % lost; the constraint holds to round-off.
#[test]
fn lagrange_coupling_transmits_long_waves() {
    for cells in [10, 20, 40] {
        let (r, lost, gap) = crossing(Method::Lagrange, cells, 1, 1);
        println!("lagrange, wavelength {cells} h: reflected {r:.3e}, lost after the round trip {lost:.3e}, max |χ|/amplitude {gap:.2e}");
        assert!(r < 0.02, "reflected energy {r} for {cells} h");
        assert!(lost.abs() < 0.02, "round-trip loss {lost} for {cells} h");
        // χ stays at round-off: the multipliers are solved directly (factorised).
        assert!(gap < 1e-8, "constraint error {gap}");
    }
}

/// Multi-rate at the automatic rule's FE step (0.45 of the mesh's critical
/// step, 5 particle steps): the waves cross the overlap and come back with
/// reflection and loss within 0.3 % of the energy of single-rate runs at the
/// same particle step (whose loss is the chain's own dispersion), and the
/// velocity tie holds at every particle step.
#[test]
fn multirate_lagrange_coupling_transmits_long_waves() {
    for cells in [10, 20, 40] {
        let (r1, lost1, _) = crossing(Method::Lagrange, cells, 10, 1);
        let (r, lost, gap) = crossing(Method::Lagrange, cells, 10, 5);
        println!("lagrange, wavelength {cells} h, particle step 0.09 of the critical: single-rate reflected {r1:.3e}, lost {lost1:.3e}; 5 particle steps per FE step reflected {r:.3e}, lost {lost:.3e}, max |χ|/amplitude {gap:.2e}");
        assert!(r < 0.02, "reflected energy {r} for {cells} h");
        assert!(
            (r - r1).abs() < 3e-3,
            "reflected {r} against {r1} single-rate"
        );
        assert!(
            (lost - lost1).abs() < 3e-3,
            "lost {lost} against {lost1} single-rate"
        );
        assert!(gap < 1e-8, "constraint error {gap}");
    }
}

/// Penalty: reflection and constraint error against k_DF (in units of the bond kn).
/// Larger k_DF ties the sides closer (χ falls monotonically) and the step shrinks;
/// the table is docs/coupling.md's.
#[test]
fn penalty_table_reflection_and_constraint_error_against_k() {
    println!("| k_DF / k_n | dt / dt(k=0) | reflected energy | round-trip loss | max abs(χ) / amplitude |");
    println!("|---|---|---|---|---|");
    let mut rows = Vec::new();
    let dt0 = coupled_bar(80, 4, 60, E, Method::Penalty { stiffness_n_m: 0.0 })
        .sim
        .settings
        .dt;
    for f in [0.01, 0.1, 1.0, 10.0, 100.0] {
        let (r, lost, gap) = crossing(Method::Penalty { stiffness_n_m: f }, 20, 1, 1);
        let dt = coupled_bar(80, 4, 60, E, Method::Penalty { stiffness_n_m: f })
            .sim
            .settings
            .dt;
        println!(
            "| {f} | {:.3} | {r:.3e} | {lost:.3e} | {gap:.3e} |",
            dt / dt0
        );
        rows.push((f, dt / dt0, r, gap));
    }
    for w in rows.windows(2) {
        assert!(
            w[1].3 < w[0].3,
            "constraint error should fall with k_DF: {:?}",
            w
        );
        assert!(
            w[1].1 <= w[0].1 + 1e-12,
            "step should not grow with k_DF: {:?}",
            w
        );
    }
    // A weak penalty leaves the sides nearly uncoupled: most of the pulse reflects
    // off the FE end; a stiff one transmits like the Lagrange tie.
    assert!(rows[0].2 > 0.5, "k = 0.01 kn reflects {}", rows[0].2);
    assert!(rows[3].2 < 0.05, "k = 10 kn reflects {}", rows[3].2);
}

/// Mismatched impedances: the chain four times stiffer (Z2 = 2 Z1) reflects a long
/// wave with the stress ratio (Z2 − Z1)/(Z2 + Z1) = 1/3 within 10 %.
#[test]
fn mismatched_impedance_reflects_the_analytic_ratio() {
    let cells = 40;
    let mut bar = coupled_bar(4 * cells, 2, 3 * cells, 4.0 * E, Method::Lagrange);
    let w = cells as f64 * H;
    let amp = 1e-6;
    let x0 = bar.l_f - bar.l_o - 1.5 * w;
    launch(&mut bar, x0, w, amp);
    let peak = |bar: &Bar| {
        let fem = &bar.sim.hybrid.as_ref().unwrap().fem;
        let x_end = bar.l_f - bar.l_o;
        let mut best = 0.0f64;
        for k in 0..fem.tets.len() {
            if fem.mesh.tet_centroid(k).x < x_end {
                let s = fem.element_stress(k)[(0, 0)];
                if s.abs() > best.abs() {
                    best = s;
                }
            }
        }
        best
    };
    let s_in = peak(&bar);
    let c = bar.c;
    // The reflected pulse fully back in the pure FE part, before it reaches x = 0.
    let t = (bar.l_f - bar.l_o - x0 + 1.0 * w) / c;
    let mut gap = 0.0;
    run_until(&mut bar, t, &mut gap);
    let s_out = peak(&bar);
    let ratio = s_out / s_in;
    let z = 2.0;
    let expect = (z - 1.0) / (z + 1.0);
    println!(
        "impedance ratio 2: reflected stress ratio {ratio:.4} (analytic {expect:.4}, error {:.2e})",
        ratio / expect - 1.0
    );
    assert!(
        (ratio / expect - 1.0).abs() < 0.10,
        "ratio {ratio} vs {expect}"
    );
}

/// The coupled system with the penalty conserves energy (FE + DEM + coupling
/// spring) to 1e-3 of the pulse energy, checked by the engine's own ledger.
#[test]
fn coupled_energy_is_conserved_by_the_ledger() {
    // The hard case of issue 7: the penalty from 0.1× to 100× its default
    // (the bond kn) stays stable, the step shrinking with it.
    for method in [
        Method::Penalty { stiffness_n_m: 0.1 },
        Method::Penalty { stiffness_n_m: 1.0 },
        Method::Penalty {
            stiffness_n_m: 10.0,
        },
        Method::Penalty {
            stiffness_n_m: 100.0,
        },
        Method::Lagrange,
    ] {
        let mut bar = coupled_bar(80, 4, 60, E, method);
        bar.sim.settings.energy_error_limit = 1e-3;
        let x0 = bar.l_f - bar.l_o - 0.15;
        launch(&mut bar, x0, 0.1, 1e-6);
        let t = 0.6 / bar.c;
        let mut gap = 0.0;
        run_until(&mut bar, t, &mut gap);
        let err = bar.sim.energy.worst_error;
        println!("{method:?}: worst energy balance error {err:.3e}");
        assert!(err < 1e-3, "energy error {err}");
        assert!(bar.sim.energy.fem_kinetic_j > 0.0 || bar.sim.energy.fem_strain_j > 0.0);
    }
}

/// Multi-rate with a chain whose own step is a sixth of the FE's: the FE side
/// takes the automatic step (2–3 particle steps, under half the mesh's
/// critical step) and the ledger closes to 1e-3 of the pulse energy,
/// undamped, for both ties, as single-rate does. (Its error is no longer at
/// round-off: the kicked overlap nodes' energy is measured to O(Δt²) while
/// the wave crosses the overlap, and returns to ~1e-6 once it has left.)
#[test]
fn multirate_coupled_energy_is_conserved_by_the_ledger() {
    for method in [
        Method::Penalty { stiffness_n_m: 1.0 },
        Method::Penalty {
            stiffness_n_m: 10.0,
        },
        Method::Lagrange,
    ] {
        let mut bar = coupled_bar(80, 4, 60, E, method);
        let n = stiff_chain(&mut bar, 6.0);
        assert!(n >= 2, "{method:?}: {n} particle steps per FE step");
        bar.sim.settings.energy_error_limit = 1e-3;
        let x0 = bar.l_f - bar.l_o - 0.15;
        launch(&mut bar, x0, 0.1, 1e-6);
        let (t, mut gap) = (0.6 / bar.c, 0.0);
        run_until(&mut bar, t, &mut gap);
        let err = bar.sim.energy.worst_error;
        println!("{method:?}, {n} particle steps per FE step: worst energy balance error {err:.3e}, at the end {:.3e}", bar.sim.energy.last.error);
        assert!(err < 1e-3, "energy error {err}");
        assert!(bar.sim.energy.fem_kinetic_j > 0.0 || bar.sim.energy.fem_strain_j > 0.0);
    }
}

/// A hybrid state restored onto a fresh build continues bit-identically (both
/// ties, and multi-rate restored between two kicks; the Lagrange multipliers'
/// warm start is part of the state).
#[test]
fn hybrid_checkpoint_restores_bit_identically() {
    let lagrange_multirate = (Method::Lagrange, 5);
    for (method, n) in [
        (Method::Penalty { stiffness_n_m: 1.0 }, 1),
        (Method::Lagrange, 1),
        lagrange_multirate,
    ] {
        let make = || {
            let mut b = coupled_bar(60, 4, 40, E, method);
            subcycle(&mut b, n, n);
            launch(&mut b, 0.2, 0.1, 1e-6);
            b
        };
        let mut a = make();
        // 301: mid-way through an FE step when it is 5 particle steps long.
        for _ in 0..301 {
            a.sim.step().unwrap();
        }
        let cp = a.sim.checkpoint();
        for _ in 0..300 {
            a.sim.step().unwrap();
        }
        let mut b = make();
        b.sim.restore(cp).unwrap();
        for _ in 0..300 {
            b.sim.step().unwrap();
        }
        let (ha, hb) = (
            a.sim.hybrid.as_ref().unwrap(),
            b.sim.hybrid.as_ref().unwrap(),
        );
        assert!(ha.fem.v.iter().any(|v| v.x != 0.0), "nothing moved");
        assert_eq!(ha.fem.u, hb.fem.u);
        assert_eq!(ha.fem.v, hb.fem.v);
        assert_eq!(a.sim.particles.pos, b.sim.particles.pos);
        assert_eq!(a.sim.particles.vel, b.sim.particles.vel);
    }
}
