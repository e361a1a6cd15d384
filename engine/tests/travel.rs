//! The Verlet list and the tool candidates stay complete when isolated
//! particles get a travel allowance of half their gap instead of half the
//! skin (`travel::travel_scales`): fragments flying through empty space, past
//! a resting cluster and a moving tool. Checked by brute force at every step,
//! and the fast fragments must no longer set the rebuild rate.
use rockcut_engine::contacts::Contacts;
use rockcut_engine::geometry::closest_point_on_triangle;
use rockcut_engine::particles::{Particles, Vec3};
use rockcut_engine::scene::{rock_contact_law, tool_of};
use rockcut_engine::{Settings, Simulation};
use rockcut_proto::*;

const R: f64 = 0.002;
const SKIN: f64 = 0.1 * R;

fn tool(speed_m_s: f64) -> rockcut_engine::tools::Tool {
    let spec = ToolSpec {
        name: "box".into(),
        shape: ToolShape::Box {
            half_extents_m: [0.01, 0.01, 0.01],
        },
        position_m: [0.0, 0.0, 0.03],
        rotation_rad: [0.0; 3],
        velocity_m_s: [0.0, 0.0, -speed_m_s],
        angular_velocity_rad_s: [0.0; 3],
        contact: ToolContactSpec {
            stiffness_modulus_pa: 1e9,
            friction: 0.4,
            restitution: 1.0,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::Linear,
        },
    };
    tool_of(&spec, "tool", None).unwrap()
}

/// A resting 6×6×2 cluster below the tool, and fragments at `speed_m_s`:
/// some aimed at the cluster, some at the tool, some flying apart.
fn scene(speed_m_s: f64, tool_speed_m_s: f64) -> Simulation {
    let mut p = Particles::default();
    for i in 0..6 {
        for j in 0..6 {
            for k in 0..2 {
                let x = Vec3::new(i as f64, j as f64, k as f64) * (2.0 * R)
                    - Vec3::new(5.0, 5.0, 0.0) * R;
                p.push(x, R, 0, 2700.0);
            }
        }
    }
    let fragments = [
        (Vec3::new(-0.03, 0.0, 0.002), Vec3::new(1.0, 0.0, 0.0)),
        (Vec3::new(0.0, 0.03, 0.001), Vec3::new(0.0, -1.0, 0.0)),
        (Vec3::new(0.002, 0.001, 0.06), Vec3::new(0.0, 0.0, -1.0)),
        (
            Vec3::new(0.02, 0.02, 0.03),
            Vec3::new(-1.0, -1.0, 0.0).normalize(),
        ),
        (
            Vec3::new(-0.01, -0.01, 0.01),
            Vec3::new(-1.0, -0.5, 0.3).normalize(),
        ),
        (
            Vec3::new(0.01, -0.01, 0.01),
            Vec3::new(1.0, -0.5, 0.3).normalize(),
        ),
    ];
    for (k, (x, dir)) in fragments.iter().enumerate() {
        p.push(*x, R, 0, 2700.0);
        let i = p.len() - 1;
        p.vel[i] = dir * speed_m_s * (1.0 + 0.1 * k as f64);
    }
    let law = rock_contact_law(&ContactSpec {
        model: ContactModel::Linear,
        young_modulus_pa: 1e9,
        poisson_ratio: 0.2,
        friction: 0.5,
        restitution: 1.0,
        shear_stiffness_ratio: 0.25,
    });
    let settings = Settings {
        dt: 2e-7,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin: SKIN,
        energy_interval: 1000,
        energy_error_limit: 10.0,
        max_speed: 1e4,
        domain: None,
    };
    Simulation::new(
        p,
        None,
        Some(Contacts::new(law)),
        vec![tool(tool_speed_m_s)],
        settings,
    )
}

/// Every touching pair is in the contact list and every (sphere, triangle)
/// within r of the tool is a candidate.
fn assert_lists_complete(sim: &Simulation, step: usize) {
    let p = &sim.particles;
    let pairs = &sim.contacts.as_ref().unwrap().pairs;
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            if (p.pos[i] - p.pos[j]).norm() < p.radius[i] + p.radius[j] {
                assert!(
                    pairs.binary_search(&(i as u32, j as u32)).is_ok(),
                    "step {step}: pair ({i}, {j}) touches but is not listed"
                );
            }
        }
    }
    let t = &sim.tools[0];
    let inv = t.rotation.inverse();
    for i in 0..p.len() {
        let xb = inv * (p.pos[i] - t.position);
        for (k, tri) in t.mesh.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|v| t.mesh.vertices[v as usize]);
            let (q, _) = closest_point_on_triangle(&xb, &a, &b, &c);
            if (xb - q).norm() < p.radius[i] {
                assert!(
                    t.candidates.binary_search(&(i as u32, k as u32)).is_ok(),
                    "step {step}: sphere {i} touches triangle {k} but is no candidate"
                );
            }
        }
    }
}

#[test]
fn lists_stay_complete_with_fast_fragments_and_a_moving_tool() {
    let mut sim = scene(40.0, 5.0);
    let mut touched = 0;
    for step in 0..3000 {
        sim.step().unwrap();
        assert_lists_complete(&sim, step);
        touched += usize::from(sim.tools[0].force != Vec3::zeros());
    }
    // The fragments did reach the cluster and the tool.
    let hit = (72..78)
        .filter(|&i| (sim.particles.vel[i].norm() - 40.0).abs() > 1.0)
        .count();
    assert!(hit >= 2, "only {hit} fragments changed speed");
    assert!(touched > 0, "the tool never touched a sphere");
}

#[test]
fn fragments_in_empty_space_do_not_set_the_rebuild_rate() {
    // Without the isolated particles' allowance the 56 and 60 m/s fragments
    // use up half the skin (1e-4 m) in 8–9 steps of 2e-7 s: 223 rebuilds in
    // 2000 steps; with it 70 (the tool's bound, from its facets' bounding
    // spheres, is loose near the tool). Required: under half the plain rule's.
    let mut sim = scene(40.0, 0.0);
    // Only the fragments flying apart: the others would hit something.
    for i in 72..76 {
        sim.particles.vel[i] = Vec3::zeros();
    }
    for _ in 0..2000 {
        sim.step().unwrap();
    }
    let rebuilds = sim.neighbours.rebuilds;
    assert!(rebuilds < 112, "{rebuilds} rebuilds in 2000 steps");
}

/// A fixed particle on a prescribed path (a generic scene's `fixed` particle
/// with a velocity) must make the lists stale too: before, only free
/// particles' speeds counted, and this one passed into a resting sphere
/// unseen by the contact list.
#[test]
fn a_prescribed_particle_moving_onto_a_resting_one_is_listed_before_they_touch() {
    let mut p = Particles::default();
    p.push(Vec3::zeros(), R, 0, 2700.0);
    p.push(Vec3::new(-(2.0 * R + 3.0 * SKIN), 0.0, 0.0), R, 0, 2700.0);
    p.prescribe(1, Vec3::new(5.0, 0.0, 0.0), Vec3::zeros());
    let mut sim = scene(0.0, 0.0);
    sim.particles = p;
    sim.tools.clear();
    let mut touched = false;
    for step in 0..2000 {
        sim.step().unwrap();
        let gap = (sim.particles.pos[1] - sim.particles.pos[0]).norm() - 2.0 * R;
        if gap < 0.0 {
            touched = true;
            let pairs = &sim.contacts.as_ref().unwrap().pairs;
            assert!(
                pairs.contains(&(0, 1)),
                "step {step}: overlap {} m with no contact",
                -gap
            );
        }
    }
    assert!(touched, "the spheres never met");
    assert!(
        sim.particles.vel[0].x > 0.0,
        "the resting sphere was never pushed"
    );
}
