//! Bonded pair pulled apart and sheared slowly (verification.md, Bonds): the force
//! follows kn·un (kt·ut) and drops to zero in the step in which Rn (Rt) is
//! exceeded; the bond never re-forms; the break mode is recorded.
use rockcut_engine::bonds::{BondParams, Bonds, BreakMode};
use rockcut_engine::particles::{Particles, Vec3};
use rockcut_engine::{Settings, Simulation};

const R: f64 = 0.001;
const KN: f64 = 1e8;
const KT: f64 = 3e7;

fn pair(rn: f64, rt: f64, pull: Vec3) -> Simulation {
    let mut p = Particles::default();
    p.push(Vec3::zeros(), R, 0, 2700.0);
    p.push(Vec3::new(2.0 * R, 0.0, 0.0), R, 0, 2700.0);
    p.prescribe(0, Vec3::zeros(), Vec3::zeros());
    p.prescribe(1, pull, Vec3::zeros());
    let bonds = Bonds::new(
        2,
        vec![BondParams {
            i: 0,
            j: 1,
            kn: KN,
            kt: KT,
            rn,
            rt,
            d0: 2.0 * R,
        }],
    );
    let settings = Settings {
        dt: 1e-7,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin: 0.1 * R,
        energy_interval: 100,
        energy_error_limit: 10.0,
        max_speed: 1e4,
        domain: None,
    };
    Simulation::new(p, Some(bonds), None, vec![], settings)
}

/// Step and return (the displacement at which the force was evaluated, the bond force on particle 0).
fn step(sim: &mut Simulation) -> (Vec3, Vec3) {
    let d = sim.particles.pos[1] - sim.particles.pos[0];
    sim.step().unwrap();
    (d, sim.bonds.as_ref().unwrap().slots[0].force)
}

#[test]
fn bond_in_tension_follows_kn_un_and_breaks_in_the_step_rn_is_exceeded() {
    let rn = 50.0; // N: breaks at un = 0.5 µm
    let mut sim = pair(rn, 1e30, Vec3::new(1e-3, 0.0, 0.0)); // 0.1 nm per step
    let mut broke_at = None;
    for k in 0..20_000 {
        let (d, f) = step(&mut sim);
        let expected = KN * (d.norm() - 2.0 * R);
        let intact = sim.bonds.as_ref().unwrap().intact[0];
        if expected > rn {
            assert!(
                !intact,
                "step {k}: kn·un = {expected} > Rn but the bond holds"
            );
            assert_eq!(
                f,
                Vec3::zeros(),
                "step {k}: force must drop to zero at once"
            );
            broke_at.get_or_insert(k);
            break;
        }
        assert!(intact, "step {k}: broke early at kn·un = {expected}");
        assert!(
            (f.x - expected).abs() <= 1e-9 * rn,
            "step {k}: force {} vs kn·un {expected}",
            f.x
        );
        assert!(f.y.abs() + f.z.abs() < 1e-12 * rn);
    }
    assert!(broke_at.is_some(), "never broke");
    let b = sim.bonds.as_ref().unwrap();
    assert_eq!(b.events.len(), 1);
    assert_eq!(b.events[0].mode, BreakMode::Tension);
    // Push the particles back together: the bond never re-forms.
    sim.particles.vel[1] = Vec3::new(-1e-3, 0.0, 0.0);
    for _ in 0..10_000 {
        let (_, f) = step(&mut sim);
        assert_eq!(f, Vec3::zeros());
    }
    assert!(!sim.bonds.as_ref().unwrap().intact[0]);
    assert!(
        sim.particles.pos[1].x < 2.0 * R,
        "the test must reach compression"
    );
}

#[test]
fn bond_in_shear_follows_kt_ut_and_breaks_in_the_step_rt_is_exceeded() {
    let rt = 30.0; // N: breaks at ut = 1 µm
    let mut sim = pair(1e30, rt, Vec3::new(0.0, 1e-3, 0.0));
    let mut broke = false;
    for k in 0..20_000 {
        let (d, f) = step(&mut sim);
        let n = d.normalize();
        let ft = f - n * n.dot(&f);
        // Accumulated shear is the sum of the tangential increments so far.
        let expected = KT * d.y;
        let intact = sim.bonds.as_ref().unwrap().intact[0];
        if expected > rt * (1.0 + 1e-6) {
            assert!(
                !intact,
                "step {k}: kt·ut = {expected} > Rt but the bond holds"
            );
            assert_eq!(f, Vec3::zeros());
            broke = true;
            break;
        }
        if intact {
            assert!(
                (ft.norm() - expected).abs() <= 1e-3 * expected.max(1e-9),
                "step {k}: |Ft| {} vs kt·ut {expected}",
                ft.norm()
            );
        } else {
            assert!(
                expected > rt * (1.0 - 1e-3),
                "broke early at kt·ut = {expected}"
            );
            broke = true;
            break;
        }
    }
    assert!(broke, "never broke");
    let b = sim.bonds.as_ref().unwrap();
    assert_eq!(b.events.len(), 1);
    assert_eq!(b.events[0].mode, BreakMode::Shear);
    for _ in 0..1000 {
        let (_, f) = step(&mut sim);
        assert_eq!(f, Vec3::zeros());
    }
}

#[test]
fn shear_displacement_is_kept_in_the_contact_plane_under_rigid_rotation() {
    // Rotate the pair rigidly (no relative sliding): the shear spring must not load up.
    let mut sim = pair(1e30, 1e30, Vec3::zeros());
    let w = 10.0; // rad/s about z, about particle 0
    for _ in 0..5000 {
        let x1 = sim.particles.pos[1];
        sim.particles.vel[1] = Vec3::new(-w * x1.y, w * x1.x, 0.0);
        sim.particles.omega[0] = Vec3::new(0.0, 0.0, w);
        sim.particles.omega[1] = Vec3::new(0.0, 0.0, w);
        sim.step().unwrap();
    }
    let ut = sim.bonds.as_ref().unwrap().ut[0];
    let angle = w * 5000.0 * 1e-7;
    assert!(angle > 1e-3);
    // Rigid rotation of 5 mrad: shear stays at the discretisation level.
    assert!(
        ut.norm() < 1e-3 * angle * 2.0 * R,
        "|ut| = {:e} m after a rigid rotation",
        ut.norm()
    );
}
