//! Verification of the 2D mode against closed forms and conservation: a disc
//! pair impact with the linear law, a bonded pair in tension and in shear, the
//! undamped energy drift of a bonded block, exact restart, and a 2D cut.
mod common;
use rockcut_engine::contact_law::{damping_for_restitution, ContactLaw};
use rockcut_engine::plane::bonds::{PlaneBond, PlaneBonds, PlaneStrength};
use rockcut_engine::plane::contacts::PlaneContacts;
use rockcut_engine::plane::discs::Discs;
use rockcut_engine::plane::simulation::PlaneSimulation;
use rockcut_engine::plane::Vec2;
use rockcut_engine::{never, NullObserver};
use rockcut_proto::{ContactModel, Scenario};

use common::undamped_plane_settings as settings;

/// Two discs of radius r (ρ = 2700, t = 0.1 m) closing at `v` along x.
fn impact(restitution: f64, v: f64) -> (PlaneSimulation, f64, f64) {
    let r = 1e-3;
    let mut d = Discs::new(0.1);
    d.push(Vec2::new(0.0, 0.0), r, 2700.0);
    d.push(Vec2::new(2.0 * r + 1e-6, 0.0), r, 2700.0);
    d.vel[0] = Vec2::new(0.5 * v, 0.0);
    d.vel[1] = Vec2::new(-0.5 * v, 0.0);
    let kn = 5e9 * 0.1; // E t
    let law = ContactLaw {
        model: ContactModel::Linear,
        stiffness_modulus: kn,
        shear_ratio: 0.25,
        g_star: 0.0,
        friction: 0.5,
        damping: damping_for_restitution(ContactModel::Linear, restitution),
    };
    let m_eff = 0.5 * d.mass[0];
    let period = std::f64::consts::PI * (m_eff / kn).sqrt();
    let sim = PlaneSimulation::new(
        d,
        None,
        Some(PlaneContacts::new(law)),
        vec![],
        settings(period / 2000.0),
    );
    (sim, kn, m_eff)
}

/// Peak force, contact time and rebound speed ratio of one impact.
fn collide(sim: &mut PlaneSimulation, v: f64) -> (f64, f64, f64) {
    let (mut peak, mut steps_in_contact) = (0.0f64, 0u64);
    for _ in 0..20_000 {
        sim.step().unwrap();
        let f = sim.discs.force[0].norm();
        if f > 0.0 {
            steps_in_contact += 1;
        }
        peak = peak.max(f);
        if steps_in_contact > 0 && f == 0.0 {
            break;
        }
    }
    let rebound = (sim.discs.vel[1] - sim.discs.vel[0]).x / v;
    (peak, steps_in_contact as f64 * sim.settings.dt, rebound)
}

#[test]
fn an_elastic_disc_pair_impact_matches_the_closed_form_within_one_percent() {
    let v = 1.0;
    let (mut sim, kn, m) = impact(1.0, v);
    let (peak, time, e) = collide(&mut sim, v);
    let (peak_exact, time_exact) = (v * (m * kn).sqrt(), std::f64::consts::PI * (m / kn).sqrt());
    println!(
        "peak {:+.2e}, contact time {:+.2e}, restitution {:+.2e} (relative errors)",
        peak / peak_exact - 1.0,
        time / time_exact - 1.0,
        e - 1.0
    );
    assert!(
        (peak / peak_exact - 1.0).abs() < 0.01,
        "peak {peak} vs {peak_exact}"
    );
    assert!(
        (time / time_exact - 1.0).abs() < 0.01,
        "time {time} vs {time_exact}"
    );
    assert!((e - 1.0).abs() < 0.01, "restitution {e}");
}

#[test]
fn a_damped_disc_pair_impact_rebounds_with_the_restitution_asked_for() {
    for target in [0.3, 0.5, 0.8] {
        let v = 2.0;
        let (mut sim, _, _) = impact(target, v);
        let (_, _, e) = collide(&mut sim, v);
        println!("e {target}: {:+.2e} (relative error)", e / target - 1.0);
        assert!((e / target - 1.0).abs() < 0.01, "e {e} for {target}");
    }
}

/// Disc 0 held at the origin, disc 1 at (d0, 0) prescribed; one bond between them.
fn bonded_pair(vel: Vec2, omega: f64) -> (PlaneSimulation, PlaneBond) {
    let (r, t) = (1e-3, 0.05);
    let mut d = Discs::new(t);
    d.push(Vec2::zeros(), r, 2700.0);
    d.push(Vec2::new(2.0 * r, 0.0), r, 2700.0);
    d.prescribe(0, Vec2::zeros(), 0.0);
    d.prescribe(1, vel, omega);
    let area = 2.0 * r * t;
    let kn = 50e9 * area / (2.0 * r);
    let bond = PlaneBond {
        i: 0,
        j: 1,
        kn,
        kt: 0.3 * kn,
        rn: 20e6 * area,
        rt: 30e6 * area,
        d0: 2.0 * r,
    };
    let bonds = PlaneBonds::new(vec![bond], PlaneStrength { tan_phi: 0.0 });
    (
        PlaneSimulation::new(d, Some(bonds), None, vec![], settings(1e-8)),
        bond,
    )
}

#[test]
fn a_bonded_pair_in_tension_follows_kn_un_and_breaks_at_the_tensile_strength() {
    let v = 0.1003;
    let (mut sim, b) = bonded_pair(Vec2::new(v, 0.0), 0.0);
    let dt = sim.settings.dt;
    let break_un = b.rn / b.kn;
    for k in 0..100_000u64 {
        let un = k as f64 * v * dt; // stretch at the step's start (x(t))
        sim.step().unwrap();
        if sim.bonds_broken() > 0 {
            // It breaks at the first step whose stretch exceeds Rn / kn.
            let tol = 1e-9 * b.rn;
            assert!(
                b.kn * un > b.rn - tol && b.kn * (un - v * dt) <= b.rn + tol,
                "un {un}"
            );
            let e = &sim.bonds.as_ref().unwrap().events[0];
            assert_eq!(e.mode, rockcut_engine::bonds::BreakMode::Tension);
            return;
        }
        let f = sim.discs.force[0];
        assert!((f.x - b.kn * un).abs() <= 1e-9 * b.rn, "step {k}: {f:?}");
        assert!(f.y.abs() <= 1e-12 * b.rn);
    }
    panic!(
        "no break up to un = {} (Rn/kn = {break_un})",
        100_000.0 * v * dt
    );
}

#[test]
fn a_bonded_pair_in_shear_follows_kt_ut_and_breaks_at_the_shear_strength() {
    // Disc 1 spins in place: its contact point slides tangentially at ω r, the
    // distance stays d0, so ut = ω r t exactly and F_t = kt ut on disc 0.
    let (omega, r) = (97.3, 1e-3);
    let (mut sim, b) = bonded_pair(Vec2::zeros(), omega);
    let dt = sim.settings.dt;
    for k in 0..1_000_000u64 {
        // Shear increments start at the second step (nothing moved before it).
        let ut = k as f64 * omega * r * dt;
        sim.step().unwrap();
        if sim.bonds_broken() > 0 {
            let tol = 1e-9 * b.rt;
            assert!(b.kt * ut > b.rt - tol && b.kt * (ut - omega * r * dt) <= b.rt + tol);
            let e = &sim.bonds.as_ref().unwrap().events[0];
            assert_eq!(e.mode, rockcut_engine::bonds::BreakMode::Shear);
            return;
        }
        let (f, m) = (sim.discs.force[0], sim.discs.torque[0]);
        assert!(f.x.abs() <= 1e-9 * b.rt, "step {k}: {f:?}");
        assert!(
            (f.y - b.kt * ut).abs() <= 1e-9 * b.rt,
            "step {k}: {f:?} vs {}",
            b.kt * ut
        );
        // The shear force acts at disc 0's rim: M_y = r_z F_x − r_x F_z = −r F_t.
        assert!((m + r * b.kt * ut).abs() <= 1e-9 * b.rt * r);
    }
    panic!("no shear break");
}

fn scenario(json: &str) -> Scenario {
    serde_json::from_str(json).unwrap()
}

/// A small bonded block of discs (2D generic scene) with a random velocity field.
fn block_json(v0: f64, extra: &str) -> String {
    format!(
        r#"{{"version": 1, "seed": 5,
        "scene": {{"kind": "generic", "dimension": 2, "thickness_m": 0.01,
          "rock": {{"region": {{"shape": "box", "min_m": [0,0,0], "max_m": [0.02, 0.01, 0.012]}},
            "radius_min_m": 0.001, "radius_max_m": 0.0015, "density_kg_m3": 2700,
            "bond": {{"modulus_pa": 5e10, "tensile_strength_pa": 1e30, "shear_strength_pa": 1e30}},
            "contact": {{"young_modulus_pa": 5e10, "friction": 0.0}}}},
          "initial_velocity_m_s": {v0} {extra}}},
        "run": {{"duration_s": 1.0, "force_interval_s": 1.0, "energy_interval_steps": 1000,
                 "time_step": {{"safety_factor": 0.2}}}}}}"#
    )
}

#[test]
fn the_undamped_energy_drift_of_a_bonded_block_stays_below_1e_minus_4_over_1e5_steps() {
    let s = scenario(&block_json(0.5, ""));
    let mut built = rockcut_engine::plane::build(&s, &never).unwrap();
    assert!(built.sim.len() >= 30, "{} discs", built.sim.len());
    let sim = &mut built.sim;
    for _ in 0..100_000 {
        sim.step().unwrap();
    }
    let worst = sim.energy.worst_error;
    println!("{} discs, 1e5 steps, energy drift {worst:.2e}", sim.len());
    assert!(sim.energy.last.kinetic_j > 0.0);
    assert!(worst < 1e-4, "energy drift {worst:.3e}");
}

#[test]
fn a_checkpointed_plane_run_continues_bit_identically() {
    let s = scenario(&block_json(2.0, ""));
    let (a, b) = common::plane_straight_and_restored(&s, 500);
    assert_eq!(a.discs.pos, b.discs.pos);
    assert_eq!(a.discs.vel, b.discs.vel);
    assert_eq!(a.discs.omega, b.discs.omega);
    assert_eq!(a.energy, b.energy);
}

#[test]
fn a_2d_scenario_is_refused_where_the_plane_does_not_model_it() {
    let field = |json: String| scenario(&json).validate().unwrap_err().field;
    assert_eq!(
        field(block_json(0.0, "").replace("\"dimension\": 2", "\"dimension\": 4")),
        "scene.dimension"
    );
    assert_eq!(
        field(block_json(0.0, "").replace("\"dimension\": 2,", "")),
        "scene.thickness_m"
    );
    assert_eq!(
        field(block_json(0.0, r#", "fixed_faces": ["x_min", "y_max"]"#)),
        "scene.fixed_faces[1]"
    );
    assert_eq!(
        field(block_json(0.0, r#", "gravity_m_s2": [0, -9.81, 0]"#)),
        "scene.gravity_m_s2[1]"
    );
    // The 3D build refuses a 2D scene rather than building spheres.
    let e = rockcut_engine::build(&scenario(&block_json(0.0, "")))
        .err()
        .unwrap();
    assert!(e.to_string().starts_with("scene.dimension"), "{e}");
}

const CUT_2D: &str = r#"{"version": 1, "seed": 2,
  "scene": {"kind": "linear_cutting", "dimension": 2, "thickness_m": 0.005,
    "rock": {"density_kg_m3": 2630, "radius_min_m": 0.001, "radius_max_m": 0.0015,
      "model": {"from": "micro",
        "bond": {"modulus_pa": 5e10, "tensile_strength_pa": 2e7, "shear_strength_pa": 4e7},
        "contact": {"young_modulus_pa": 5e10, "friction": 0.5, "restitution": 0.5}}},
    "block_m": [0.04, 0.01, 0.015],
    "cutter": {"radius_m": 0.02, "tip_width_m": 0.004},
    "penetration_m": 0.002, "speed_m_s": 5.0, "cutting_length_m": 0.01,
    "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.5, "restitution": 0.5},
    "damping": {"local": 0.05}},
  "run": {"duration_s": 1.0, "force_interval_s": 1e-5}}"#;

#[test]
fn a_2d_cut_breaks_bonds_and_loads_the_cutter_upwards_with_the_books_closed() {
    let mut built = rockcut_engine::plane::build(&scenario(CUT_2D), &never).unwrap();
    built.sim.run(&built.plan, &mut NullObserver).unwrap();
    let s = built.sim.summary("linear_cutting", 0.0);
    assert!(s.bonds_broken > 0);
    // The rock pushes the cutter up (+z) and back (−x).
    let f = s.tools[0].mean_force_n;
    assert!(f[2] > 0.0 && f[0] < 0.0, "{f:?}");
    assert_eq!(f[1], 0.0);
    assert!(s.energy_balance_error < 0.02, "{}", s.energy_balance_error);
}

#[test]
fn a_lifted_in_plane_vector_has_no_y() {
    let v = rockcut_engine::plane::lift(Vec2::new(1.0, 2.0));
    assert_eq!((v.x, v.y, v.z), (1.0, 0.0, 2.0));
}

#[test]
fn a_2d_run_is_bit_identical_on_one_and_two_threads() {
    let s = scenario(CUT_2D);
    let run = |threads: usize| {
        let sim = common::plane_steps_on(threads, &s, 3000);
        (sim.discs.pos, sim.discs.omega, sim.energy)
    };
    assert_eq!(run(1), run(2));
}

/// Bonds, contacts and discs over several parallel chunks (> 2048 bonds and
/// contact pairs, > 1024 discs), bonds breaking: the chunked stages give the
/// same state bit for bit on one and two threads.
#[test]
fn a_2d_block_over_many_chunks_is_bit_identical_on_one_and_two_threads() {
    let json = block_json(2.0, "")
        .replace("[0.02, 0.01, 0.012]", "[0.18, 0.01, 0.09]")
        .replace(
            r#""tensile_strength_pa": 1e30"#,
            r#""tensile_strength_pa": 2e5"#,
        );
    let s = scenario(&json);
    let run = |threads: usize| common::plane_steps_on(threads, &s, 300);
    let (a, b) = (run(1), run(2));
    let (bonds, contacts) = (a.bonds.as_ref().unwrap(), a.contacts.as_ref().unwrap());
    println!(
        "{} discs, {} bonds ({} broken), {} contact pairs",
        a.len(),
        bonds.len(),
        bonds.broken(),
        contacts.pairs.len()
    );
    assert!(a.len() > 2 * 1024 && bonds.len() > 2 * 2048);
    assert!(bonds.broken() > 0 && contacts.pairs.len() > 2048);
    assert_eq!(
        (&a.discs.pos, &a.discs.vel, &a.discs.omega),
        (&b.discs.pos, &b.discs.vel, &b.discs.omega)
    );
    assert_eq!(bonds.intact, b.bonds.as_ref().unwrap().intact);
    assert_eq!(a.energy, b.energy);
}
