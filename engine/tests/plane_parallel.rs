//! The parallel bond in 2D (`rock.bond.law: "parallel"`, `plane::bending`):
//! the bending moment M = k_bend θ_b with k_bend = kn r_b² / 3, breaks at the
//! fibre stress σ = F_n/A + |M| r_b/I in bending alone and with tension, the
//! undamped energy drift of a bonded block, exact restart, and a 2D cut.
mod common;
use rockcut_engine::bonds::BreakMode;
use rockcut_engine::plane::bonds::{PlaneBond, PlaneBonds, PlaneStrength};
use rockcut_engine::plane::discs::Discs;
use rockcut_engine::plane::simulation::PlaneSimulation;
use rockcut_engine::plane::Vec2;
use rockcut_engine::{never, NullObserver};
use rockcut_proto::Scenario;

const R: f64 = 1e-3;
const T: f64 = 0.05;
const LAMBDA: f64 = 0.8;

use common::undamped_plane_settings as settings;

/// Disc 0 at the origin spinning at −ω, disc 1 at (2R, 0) moving at `v` along
/// x and spinning at +ω (both prescribed): the contact points do not slide
/// (u_t stays 0), θ_b grows by 2 ω dt a step and u_n by v dt.
fn bent_pair(v: f64, omega: f64) -> (PlaneSimulation, PlaneBond, f64) {
    pair(v, [-omega, omega], 1e30, 0.0)
}

/// The pair with spins `omega` (rad/s), shear strength `tau_pa` and tan φ_b.
fn pair(v: f64, omega: [f64; 2], tau_pa: f64, tan_phi: f64) -> (PlaneSimulation, PlaneBond, f64) {
    let mut d = Discs::new(T);
    d.push(Vec2::zeros(), R, 2700.0);
    d.push(Vec2::new(2.0 * R, 0.0), R, 2700.0);
    d.prescribe(0, Vec2::zeros(), omega[0]);
    d.prescribe(1, Vec2::new(v, 0.0), omega[1]);
    let r_b = LAMBDA * R;
    let area = 2.0 * r_b * T;
    let kn = 50e9 * area / (2.0 * R);
    let bond = PlaneBond {
        i: 0,
        j: 1,
        kn,
        kt: 0.3 * kn,
        rn: 20e6 * area,
        rt: tau_pa * area,
        d0: 2.0 * R,
    };
    let bonds = PlaneBonds::new(vec![bond], PlaneStrength { tan_phi }).with_parallel(vec![r_b]);
    let sim = PlaneSimulation::new(d, Some(bonds), None, vec![], settings(1e-8));
    (sim, bond, r_b)
}

/// Steps the pair until its bond breaks, checking M = k_bend θ_b and F_n on
/// disc 0 each intact step; returns the step it broke in and (F_n, M) then.
fn load_to_break(v: f64, omega: f64) -> (u64, f64, f64, PlaneBond, f64) {
    let (mut sim, b, r_b) = bent_pair(v, omega);
    let dt = sim.settings.dt;
    // k_bend = kn I / A with A = 2 r_b t, I = (2 r_b)³ t / 12.
    let (area, inertia) = (2.0 * r_b * T, (2.0 * r_b).powi(3) * T / 12.0);
    let k_bend = b.kn * inertia / area;
    for k in 0..2_000_000u64 {
        // Rotation and stretch at the step's start; increments begin at the
        // second step (nothing had moved before it).
        let (theta, un) = (k as f64 * 2.0 * omega * dt, k as f64 * v * dt);
        sim.step().unwrap();
        if sim.bonds_broken() > 0 {
            let e = &sim.bonds.as_ref().unwrap().events[0];
            assert_eq!(e.mode, BreakMode::Tension);
            return (k, b.kn * un, k_bend * theta, b, r_b);
        }
        let (f, m) = (sim.discs.force[0], sim.discs.torque[0]);
        assert!((m - k_bend * theta).abs() <= 1e-9 * (k_bend * theta).abs().max(1e-30));
        assert!((f.x - b.kn * un).abs() <= 1e-9 * b.rn, "step {k}: {f:?}");
        assert!(f.y.abs() <= 1e-12 * b.rn, "no shear: {f:?}");
        // The moment on disc 1 is the opposite one.
        assert!(
            (sim.discs.torque[1] + k_bend * theta).abs()
                <= 1e-9 * (k_bend * theta).abs().max(1e-30)
        );
    }
    panic!("no break");
}

/// σ = F_n/A + |M| r_b/I on the bond's rectangular cross-section, Pa.
fn fibre_stress(f_n: f64, m: f64, r_b: f64) -> f64 {
    let (area, inertia) = (2.0 * r_b * T, (2.0 * r_b).powi(3) * T / 12.0);
    f_n / area + m.abs() * r_b / inertia
}

#[test]
fn a_bonded_pair_in_bending_carries_k_bend_theta_and_breaks_when_sigma_passes_the_strength() {
    let omega = 40.0;
    let (k, f_n, m, b, r_b) = load_to_break(0.0, omega);
    assert_eq!(f_n, 0.0);
    let sigma_t = b.rn / (2.0 * r_b * T);
    // The break step is the first whose σ exceeds σ_t: the one before did not.
    let dm = m / k as f64;
    assert!(fibre_stress(0.0, m, r_b) > sigma_t * (1.0 - 1e-9));
    assert!(fibre_stress(0.0, m - dm, r_b) <= sigma_t * (1.0 + 1e-9));
    assert!(k > 100, "resolved over many steps: {k}");
}

#[test]
fn tension_and_bending_together_break_the_bond_at_the_combined_stress() {
    let (v, omega) = (0.05, 20.0);
    let (k, f_n, m, b, r_b) = load_to_break(v, omega);
    let sigma_t = b.rn / (2.0 * r_b * T);
    let (df, dm) = (f_n / k as f64, m / k as f64);
    assert!(fibre_stress(f_n, m, r_b) > sigma_t * (1.0 - 1e-9));
    assert!(fibre_stress(f_n - df, m - dm, r_b) <= sigma_t * (1.0 + 1e-9));
    // Neither load alone would have broken it in that step.
    assert!(
        f_n < b.rn && fibre_stress(0.0, m, r_b) < sigma_t,
        "{f_n} {m}"
    );
    // Both parts are a sizeable share of σ_t.
    assert!(f_n / b.rn > 0.1 && fibre_stress(0.0, m, r_b) / sigma_t > 0.1);
}

#[test]
fn a_spinning_disc_shears_and_bends_its_bond_and_breaks_it_in_shear_at_the_mohr_coulomb_limit() {
    // Disc 1 spins in place at ω: u_t = k ω R dt and θ_b = k ω dt after k
    // steps; disc 1 is pulled apart at v so F_n > 0 lowers τ_c = c − σ_n tan φ_b.
    let (v, omega, tau, tan_phi) = (0.002, 97.3, 5e6, 0.5);
    let (mut sim, b, r_b) = pair(v, [0.0, omega], tau, tan_phi);
    let dt = sim.settings.dt;
    let k_bend = b.kn * r_b * r_b / 3.0;
    for k in 0..1_000_000u64 {
        let (ut, theta, un) = (
            k as f64 * omega * R * dt,
            k as f64 * omega * dt,
            k as f64 * v * dt,
        );
        sim.step().unwrap();
        // Mohr–Coulomb: τ_c A = c A − F_n tan φ_b (F_n tension positive).
        let limit = |un_: f64| b.rt - b.kn * un_ * tan_phi;
        if sim.bonds_broken() > 0 {
            let e = &sim.bonds.as_ref().unwrap().events[0];
            assert_eq!(e.mode, BreakMode::Shear);
            let tol = 1e-9 * b.rt;
            assert!(b.kt * ut > limit(un) - tol);
            assert!(k > 100, "resolved over many steps: {k}");
            let (ut0, un0) = (ut - omega * R * dt, un - v * dt);
            assert!(b.kt * ut0 <= limit(un0) + tol);
            // Tension lowered the limit by more than the tolerance.
            assert!(limit(un) < 0.99 * b.rt);
            // The fibre stress stayed below σ_t: a shear break, not a tension one.
            assert!(b.kn * un + 3.0 * k_bend * theta / r_b < b.rn);
            return;
        }
        let (f, m) = (sim.discs.force[0], sim.discs.torque[0]);
        assert!((f.y - b.kt * ut).abs() <= 1e-9 * b.rt, "step {k}: {f:?}");
        // The shear force at disc 0's rim (−R F_t) plus the bending moment.
        let expected = -R * b.kt * ut + k_bend * theta;
        assert!(
            (m - expected).abs() <= 1e-9 * b.rt * R,
            "step {k}: {m} vs {expected}"
        );
    }
    panic!("no shear break");
}

fn scenario(json: &str) -> Scenario {
    serde_json::from_str(json).unwrap()
}

/// The 2D bonded block of `plane_physics.rs` with the parallel law and a
/// random velocity field.
fn block_json(v0: f64) -> String {
    format!(
        r#"{{"version": 1, "seed": 5,
        "scene": {{"kind": "generic", "dimension": 2, "thickness_m": 0.01,
          "rock": {{"region": {{"shape": "box", "min_m": [0,0,0], "max_m": [0.02, 0.01, 0.012]}},
            "radius_min_m": 0.001, "radius_max_m": 0.0015, "density_kg_m3": 2700,
            "bond": {{"modulus_pa": 5e10, "tensile_strength_pa": 1e30, "shear_strength_pa": 1e30,
                      "law": "parallel", "radius_factor": 0.8}},
            "contact": {{"young_modulus_pa": 5e10, "friction": 0.0}}}},
          "initial_velocity_m_s": {v0}}},
        "run": {{"duration_s": 1.0, "force_interval_s": 1.0, "energy_interval_steps": 1000,
                 "time_step": {{"safety_factor": 0.2}}}}}}"#
    )
}

#[test]
fn the_undamped_energy_drift_of_a_parallel_bonded_block_stays_below_1e_minus_4() {
    let s = scenario(&block_json(0.5));
    s.validate().unwrap();
    let mut built = rockcut_engine::plane::build(&s, &never).unwrap();
    let sim = &mut built.sim;
    assert!(sim.len() >= 30, "{} discs", sim.len());
    let bonds = sim.bonds.as_ref().unwrap();
    assert!(bonds.bending_stiffness(0) > 0.0, "the parallel law is used");
    for _ in 0..100_000 {
        sim.step().unwrap();
    }
    let bend = &sim.bonds.as_ref().unwrap().bend;
    let max_theta = bend.iter().map(|b| b.theta.abs()).fold(0.0, f64::max);
    let worst = sim.energy.worst_error;
    println!(
        "{} discs, 1e5 steps, drift {worst:.2e}, max θ_b {max_theta:.2e}",
        sim.len()
    );
    assert!(max_theta > 0.0, "the bonds bent");
    assert!(sim.energy.last.kinetic_j > 0.0);
    assert!(worst < 1e-4, "energy drift {worst:.3e}");
}

#[test]
fn a_checkpointed_parallel_bonded_run_continues_bit_identically() {
    let s = scenario(&block_json(2.0));
    let (a, b) = common::plane_straight_and_restored(&s, 500);
    assert_eq!(a.discs.pos, b.discs.pos);
    assert_eq!(a.discs.omega, b.discs.omega);
    assert_eq!(
        a.bonds.as_ref().unwrap().bend,
        b.bonds.as_ref().unwrap().bend
    );
    assert_eq!(a.energy, b.energy);
}

const CUT_2D: &str = r#"{"version": 1, "seed": 2,
  "scene": {"kind": "linear_cutting", "dimension": 2, "thickness_m": 0.005,
    "rock": {"density_kg_m3": 2630, "radius_min_m": 0.001, "radius_max_m": 0.0015,
      "model": {"from": "micro",
        "bond": {"modulus_pa": 5e10, "tensile_strength_pa": 2e7, "shear_strength_pa": 4e7,
                 "law": "parallel", "friction_angle_deg": 30},
        "contact": {"young_modulus_pa": 5e10, "friction": 0.5, "restitution": 0.5}}},
    "block_m": [0.04, 0.01, 0.015],
    "cutter": {"radius_m": 0.02, "tip_width_m": 0.004},
    "penetration_m": 0.002, "speed_m_s": 5.0, "cutting_length_m": 0.01,
    "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.5, "restitution": 0.5},
    "damping": {"local": 0.05}},
  "run": {"duration_s": 1.0, "force_interval_s": 1e-5}}"#;

#[test]
fn a_2d_cut_with_the_parallel_law_runs_and_closes_its_books() {
    let s = scenario(CUT_2D);
    s.validate().unwrap();
    let mut built = rockcut_engine::plane::build(&s, &never).unwrap();
    assert!(built.sim.bonds.as_ref().unwrap().bending_stiffness(0) > 0.0);
    built.sim.run(&built.plan, &mut NullObserver).unwrap();
    let summary = built.sim.summary("linear_cutting", 0.0);
    assert!(summary.bonds_broken > 0);
    let f = summary.tools[0].mean_force_n;
    assert!(f[2] > 0.0 && f[0] < 0.0, "{f:?}");
    assert!(
        summary.energy_balance_error < 0.02,
        "{}",
        summary.energy_balance_error
    );
}

#[test]
fn the_flat_joint_law_is_refused_in_2d_naming_the_field() {
    let json = block_json(0.0).replace("\"parallel\"", "\"flat_joint\"");
    let e = scenario(&json).validate().unwrap_err();
    assert_eq!(e.field, "scene.rock.bond.law");
}

/// The parallel law over several bond chunks (> 2048 bonds), bonds breaking:
/// the same state bit for bit on one and two threads.
#[test]
fn a_parallel_bonded_block_over_many_chunks_is_bit_identical_on_one_and_two_threads() {
    let json = block_json(2.0)
        .replace("[0.02, 0.01, 0.012]", "[0.18, 0.01, 0.09]")
        .replace(
            r#""tensile_strength_pa": 1e30"#,
            r#""tensile_strength_pa": 2e7"#,
        );
    let s = scenario(&json);
    let run = |threads: usize| common::plane_steps_on(threads, &s, 300);
    let (a, b) = (run(1), run(2));
    let (ba, bb) = (a.bonds.as_ref().unwrap(), b.bonds.as_ref().unwrap());
    println!(
        "{} discs, {} bonds ({} broken)",
        a.len(),
        ba.len(),
        ba.broken()
    );
    assert!(ba.len() > 2 * 2048 && ba.broken() > 0 && ba.broken() < ba.len());
    assert_eq!(a.discs.pos, b.discs.pos);
    assert_eq!(a.discs.omega, b.discs.omega);
    assert_eq!(ba.bend, bb.bend);
    assert_eq!(ba.intact, bb.intact);
    assert_eq!(a.energy, b.energy);
}
