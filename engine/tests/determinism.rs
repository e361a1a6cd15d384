//! Bit-identical results whatever the thread count, and exact checkpoints.
mod common;
use rockcut_engine::{NullObserver, Simulation};
use rockcut_proto::*;

/// A small cutting scene: weak bonds, contacts, a box tool pushed into the block.
fn cutting_scene() -> Scenario {
    let mut s = common::bonded_block(1500, 20e6, 0.0);
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g.fixed_faces = vec![Face::ZMin];
    let Some(RegionSpec::Box { max_m, .. }) = Some(g.rock.region.clone()) else {
        unreachable!()
    };
    g.tools.push(ToolSpec {
        name: "pusher".into(),
        shape: ToolShape::Box {
            half_extents_m: [0.004, max_m[1], 0.004],
        },
        position_m: [-0.0039, 0.5 * max_m[1], max_m[2] - 0.002],
        rotation_rad: [0.0, 0.3, 0.0],
        velocity_m_s: [10.0, 0.0, 0.0],
        angular_velocity_rad_s: [0.0, 0.0, 0.0],
        contact: ToolContactSpec {
            stiffness_modulus_pa: 10e9,
            friction: 0.8,
            restitution: 0.5,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::Linear,
        },
    });
    if let Some(c) = &mut g.rock.contact {
        c.restitution = 0.5;
    }
    s.run.force_interval_s = 1e-6;
    s
}

fn run_on(threads: usize, steps: u64) -> Simulation {
    common::on_threads(threads, || {
        let mut sim = rockcut_engine::build(&cutting_scene()).unwrap().sim;
        for _ in 0..steps {
            sim.step().unwrap();
        }
        sim
    })
}

fn assert_identical(a: &Simulation, b: &Simulation) {
    assert_eq!(a.step, b.step);
    let bits = |v: &[rockcut_engine::particles::Vec3]| -> Vec<u64> {
        v.iter()
            .flat_map(|x| x.iter().map(|c| c.to_bits()).collect::<Vec<_>>())
            .collect()
    };
    assert!(
        bits(&a.particles.pos) == bits(&b.particles.pos),
        "positions differ"
    );
    assert!(
        bits(&a.particles.vel) == bits(&b.particles.vel),
        "velocities differ"
    );
    assert!(
        bits(&a.particles.omega) == bits(&b.particles.omega),
        "spins differ"
    );
    assert_eq!(
        a.tools[0].force.map(f64::to_bits),
        b.tools[0].force.map(f64::to_bits),
        "tool forces differ"
    );
    assert_eq!(a.recorder, b.recorder, "force histories differ");
    assert_eq!(a.energy, b.energy, "energy ledgers differ");
}

#[test]
fn one_and_two_threads_give_bit_identical_state() {
    let one = run_on(1, 1500);
    let two = run_on(2, 1500);
    assert!(
        one.bonds_broken() > 0,
        "the scene must break bonds to exercise that path"
    );
    assert!(one.contacts.as_ref().unwrap().touching() > 0);
    assert!(one.tools[0].force.norm() > 0.0);
    assert_identical(&one, &two);
}

#[test]
fn a_run_restored_from_a_checkpoint_continues_bit_identically() {
    let straight = run_on(2, 1500);
    let half = run_on(1, 700);
    let cp = half.checkpoint();
    // Through a byte encoding and back, as the service stores it.
    let bytes = serde_json::to_vec(&cp).unwrap();
    let cp: rockcut_engine::checkpoint::Checkpoint = serde_json::from_slice(&bytes).unwrap();
    let mut resumed = rockcut_engine::build(&cutting_scene()).unwrap().sim;
    resumed.restore(cp).unwrap();
    for _ in 700..1500 {
        resumed.step().unwrap();
    }
    assert_identical(&straight, &resumed);
}

#[test]
fn the_run_loop_reports_one_sample_per_tool_per_interval() {
    struct Count(usize, f64);
    impl rockcut_engine::Observer for Count {
        fn forces(&mut self, s: &[ForceSample]) {
            self.0 += s.len();
            self.1 = s[0].time_s;
        }
    }
    let built = rockcut_engine::build(&cutting_scene()).unwrap();
    let mut sim = built.sim;
    let mut plan = built.plan;
    plan.total_steps = 300;
    let mut c = Count(0, 0.0);
    sim.run(&plan, &mut c).unwrap();
    assert_eq!(c.0 as u64, plan.total_steps.div_ceil(plan.force_every));
    assert_eq!(c.1, sim.time_s);
    let _ = NullObserver;
}
