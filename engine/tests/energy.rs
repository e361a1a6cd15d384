//! Energy conservation of the central-difference scheme (verification.md, Bonds).
mod common;
use rockcut_proto::Scene;

/// Kinetic + bond strain energy of an undamped bonded lattice with a random
/// velocity field stays within 1e-4 (relative) of its start over 1e5 steps.
#[test]
fn undamped_bonded_packing_conserves_energy_over_1e5_steps() {
    let mut s = common::bonded_block(400, 1e30, 0.05);
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g.rock.contact = None; // a pure bonded lattice: kinetic + bond strain only
    s.run.energy_interval_steps = 1000;
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    assert!(sim.bonds.as_ref().unwrap().len() > 1000);
    for _ in 0..100_000 {
        sim.step().unwrap();
    }
    let e = &sim.energy.last;
    assert!(
        e.kinetic_j > 0.1 * e.bond_strain_j,
        "energy must have been exchanged: {e:?}"
    );
    assert!(
        sim.energy.worst_error < 1e-4,
        "energy drift {:.3e}",
        sim.energy.worst_error
    );
}

/// Frictional collisions: energy lost to friction and damping is booked, so the
/// balance closes to the discretisation error of contact onset (stated: 1e-2).
#[test]
fn granular_gas_energy_balance_closes_with_friction_and_damping() {
    let mut s = common::bonded_block(300, 1e30, 0.5);
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g.rock.bond = None;
    if let Some(c) = &mut g.rock.contact {
        c.restitution = 0.7;
        c.friction = 0.3;
    }
    s.run.time_step.safety_factor = 0.2;
    s.run.energy_interval_steps = 200;
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    for _ in 0..20_000 {
        sim.step().unwrap();
    }
    let e = &sim.energy.last;
    assert!(
        e.friction_dissipated_j > 0.0 && e.damping_dissipated_j > 0.0,
        "{e:?}"
    );
    assert!(
        e.friction_dissipated_j + e.damping_dissipated_j > 0.05 * e.kinetic_j,
        "too few collisions: {e:?}"
    );
    assert!(
        sim.energy.worst_error < 1e-2,
        "energy balance error {:.3e}",
        sim.energy.worst_error
    );
}
