//! Hard cases (issue: speed against error, stability): each runs stable — energy
//! balance error below 1 %, no particle escaping unnoticed — or is refused up
//! front with a clear message. Listed with outcomes in docs/hard-cases.md.
mod common;
use rockcut_engine::Simulation;
use rockcut_proto::*;

fn run_steps(s: &Scenario, steps: u64) -> Simulation {
    let mut sim = rockcut_engine::build(s).unwrap().sim;
    for _ in 0..steps {
        sim.step().unwrap();
    }
    sim
}

/// Printed so `cargo test --test hard_cases -- --nocapture` gives the table in docs/hard-cases.md.
fn report(sim: &Simulation) {
    eprintln!(
        "worst energy error {:.2e}, particles {}, bonds broken {}, removed {}, dt {:.3e} s",
        sim.energy.worst_error,
        sim.particles.len(),
        sim.bonds_broken(),
        sim.removed,
        sim.settings.dt
    );
}

fn generic(s: &mut Scenario) -> &mut GenericScene {
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g
}

fn plate(z: f64, vz: f64, modulus: f64) -> ToolSpec {
    ToolSpec {
        name: "plate".into(),
        shape: ToolShape::Box {
            half_extents_m: [0.1, 0.1, 0.005],
        },
        position_m: [0.0, 0.0, z],
        rotation_rad: [0.0; 3],
        velocity_m_s: [0.0, 0.0, vz],
        angular_velocity_rad_s: [0.0; 3],
        contact: ToolContactSpec {
            stiffness_modulus_pa: modulus,
            friction: 0.5,
            restitution: 1.0,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::Linear,
        },
    }
}

#[test]
fn radius_ratio_1_to_8_bonded_block_is_stable() {
    let mut s = common::bonded_block(5000, 1e30, 0.05);
    let g = generic(&mut s);
    g.rock.radius_min_m = 0.0005;
    g.rock.radius_max_m = 0.004;
    let sim = run_steps(&s, 20_000);
    report(&sim);
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy error {:e}",
        sim.energy.worst_error
    );
    assert_eq!(sim.removed, 0);
}

#[test]
fn tool_rock_stiffness_contrast_of_1000_is_stable() {
    let mut s = common::bonded_block(600, 1e30, 0.0);
    let g = generic(&mut s);
    let b = g.rock.bond.as_mut().unwrap();
    b.modulus_pa = 1e9;
    g.rock.contact.as_mut().unwrap().young_modulus_pa = 1e9;
    let Some(RegionSpec::Box { max_m, .. }) = Some(g.rock.region.clone()) else {
        unreachable!()
    };
    g.fixed_faces = vec![Face::ZMin];
    // The tool is 1000 times stiffer than the rock; the critical step accounts for it.
    g.tools.push(plate(max_m[2] + 0.005, -0.5, 1e12));
    let sim = run_steps(&s, 20_000);
    assert!(
        sim.tools[0].force.norm() > 0.0,
        "the plate must be pressing"
    );
    report(&sim);
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy error {:e}",
        sim.energy.worst_error
    );
    assert_eq!(sim.removed, 0);
}

#[test]
fn impact_at_50_m_s_is_stable() {
    // A plate strikes the top of a block held at its base at 50 m/s and crushes
    // it by a quarter of its height.
    let mut s = common::bonded_block(600, 20e6, 0.0);
    let g = generic(&mut s);
    let Some(RegionSpec::Box { max_m, .. }) = Some(g.rock.region.clone()) else {
        unreachable!()
    };
    g.fixed_faces = vec![Face::ZMin];
    g.tools.push(plate(max_m[2] + 0.0051, -50.0, 1e10));
    let crit_dt = rockcut_engine::build(&s).unwrap().sim.settings.dt;
    let steps = (0.25 * max_m[2] / 50.0 / crit_dt) as u64;
    let sim = run_steps(&s, steps);
    assert!(sim.bonds_broken() > 0, "a 50 m/s impact must break bonds");
    assert_eq!(sim.removed, 0, "no particle may escape the domain");
    report(&sim);
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy error {:e}",
        sim.energy.worst_error
    );
}

#[test]
fn bonds_with_near_zero_strength_fail_at_once_and_the_balance_holds() {
    let mut s = common::bonded_block(600, 1.0, 0.05);
    s.run.energy_interval_steps = 10;
    let sim = run_steps(&s, 5_000);
    let b = sim.bonds.as_ref().unwrap();
    assert!(
        b.broken() as f64 > 0.99 * b.initial() as f64,
        "{} of {} broken",
        b.broken(),
        b.initial()
    );
    report(&sim);
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy error {:e}",
        sim.energy.worst_error
    );
}

#[test]
fn particles_leaving_the_domain_are_removed_and_booked() {
    let mut s = common::bonded_block(400, 1e30, 5.0);
    let g = generic(&mut s);
    g.rock.bond = None;
    let Some(RegionSpec::Box { max_m, .. }) = Some(g.rock.region.clone()) else {
        unreachable!()
    };
    let margin = 0.0005;
    g.domain = Some(BoxSpec {
        min_m: [-margin; 3],
        max_m: [max_m[0] + margin, max_m[1] + margin, max_m[2] + margin],
    });
    s.run.time_step.safety_factor = 0.2;
    let sim = run_steps(&s, 20_000);
    assert!(sim.removed > 10, "particles must leave: {}", sim.removed);
    assert!(sim.energy.last.removed_j > 0.0);
    report(&sim);
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy error {:e}",
        sim.energy.worst_error
    );
}
