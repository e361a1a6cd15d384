//! Sphere against a flat tool face, an edge and a vertex: the force direction and
//! magnitude match the analytic linear contact F = kn δ (kn = E_tool · r), and a
//! contact shared by several triangles is counted once. Tolerance 1e-9 relative.
use rockcut_engine::particles::{Particles, Vec3};
use rockcut_engine::scene::tool_of;
use rockcut_engine::{Settings, Simulation};
use rockcut_proto::*;

const R: f64 = 0.01;
const E_TOOL: f64 = 10e9; // the paper's cutter stiffness modulus
const H: f64 = 0.1; // box half extent

fn box_tool() -> rockcut_engine::tools::Tool {
    tool_of(&box_spec(), "tool", None).unwrap()
}

fn box_spec() -> ToolSpec {
    ToolSpec {
        name: "box".into(),
        shape: ToolShape::Box {
            half_extents_m: [H, H, H],
        },
        position_m: [0.0; 3],
        rotation_rad: [0.0; 3],
        velocity_m_s: [0.0; 3],
        angular_velocity_rad_s: [0.0; 3],
        contact: ToolContactSpec {
            stiffness_modulus_pa: E_TOOL,
            friction: 0.8,
            restitution: 1.0,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::Linear,
        },
    }
}

/// Force on a resting sphere at `centre` after one step.
fn force_at(centre: Vec3) -> (Vec3, Vec3) {
    let mut p = Particles::default();
    p.push(centre, R, 0, 2700.0);
    let settings = Settings {
        dt: 1e-9,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin: 0.1 * R,
        energy_interval: 100,
        energy_error_limit: 10.0,
        max_speed: 1e4,
        domain: None,
    };
    let mut sim = Simulation::new(p, None, None, vec![box_tool()], settings);
    sim.step().unwrap();
    (sim.particles.force[0], sim.tools[0].force)
}

fn check(centre: Vec3, feature_point: Vec3) {
    let d = centre - feature_point;
    let overlap = R - d.norm();
    assert!(overlap > 0.0);
    let (f, on_tool) = force_at(centre);
    let expected = d.normalize() * (E_TOOL * R * overlap);
    assert!(
        (f - expected).norm() <= 1e-9 * expected.norm(),
        "force {f:?}, expected {expected:?}"
    );
    assert!(
        (on_tool + f).norm() <= 1e-12 * expected.norm(),
        "tool reaction must balance"
    );
}

#[test]
fn sphere_on_a_face_is_pushed_along_the_face_normal() {
    check(
        Vec3::new(0.03, -0.02, H + 0.9 * R),
        Vec3::new(0.03, -0.02, H),
    );
}

#[test]
fn sphere_over_the_diagonal_shared_by_two_face_triangles_gets_one_contact() {
    // Each box face is two triangles; their shared diagonal passes through the face centre.
    check(Vec3::new(0.0, 0.0, H + 0.8 * R), Vec3::new(0.0, 0.0, H));
    check(Vec3::new(0.05, 0.05, H + 0.8 * R), Vec3::new(0.05, 0.05, H));
    check(
        Vec3::new(0.05, -0.05, H + 0.8 * R),
        Vec3::new(0.05, -0.05, H),
    );
}

#[test]
fn sphere_on_an_edge_is_pushed_away_from_the_edge() {
    let s = 0.85 * R / 2f64.sqrt();
    check(Vec3::new(H + s, 0.02, H + s), Vec3::new(H, 0.02, H));
    // Off the bisector: the direction still comes from the closest edge point.
    check(
        Vec3::new(H + 0.3 * R, -0.01, H + 0.6 * R),
        Vec3::new(H, -0.01, H),
    );
}

#[test]
fn sphere_on_a_vertex_is_pushed_away_from_the_vertex() {
    let s = 0.9 * R / 3f64.sqrt();
    check(Vec3::new(H + s, H + s, H + s), Vec3::new(H, H, H));
    check(
        Vec3::new(-H - 0.5 * R, H + 0.3 * R, -H - 0.4 * R),
        Vec3::new(-H, H, -H),
    );
}

#[test]
fn sphere_clear_of_the_tool_feels_nothing() {
    let (f, t) = force_at(Vec3::new(0.0, 0.0, H + 1.01 * R));
    assert_eq!(f, Vec3::zeros());
    assert_eq!(t, Vec3::zeros());
}

/// The candidate list after a rebuild is exactly the (sphere, triangle) pairs
/// whose true distance is below r + skin (brute force over a cloud of spheres
/// around a cone's tip): none missing, so every contact is found until the
/// skin is used up, and none that only a facet's bounding box reaches (the
/// sloped facets' boxes hold many spheres they are far from).
#[test]
fn candidates_are_the_pairs_within_the_skin_of_the_surface() {
    use rockcut_engine::geometry::closest_point_on_triangle;
    let spec = ToolSpec {
        name: "cone".into(),
        shape: ToolShape::Cone {
            half_angle_rad: 0.7,
            height_m: 0.05,
            segments: 24,
        },
        ..box_spec()
    };
    let tool = tool_of(&spec, "tool", None).unwrap();
    let (r, skin) = (0.002, 0.0004);
    let mut p = Particles::default();
    let mut seed: u64 = 99;
    let mut next = |lo: f64, hi: f64| {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
    };
    for _ in 0..3000 {
        let x = Vec3::new(next(-0.04, 0.04), next(-0.04, 0.04), next(-0.01, 0.06));
        p.push(x, r, 0, 2700.0);
    }
    let mesh = tool.mesh.clone();
    let settings = Settings {
        dt: 1e-12,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin,
        energy_interval: 100,
        energy_error_limit: 1e9,
        max_speed: 1e4,
        domain: None,
    };
    let mut sim = Simulation::new(p, None, None, vec![tool], settings);
    sim.step().unwrap();
    let mut want = Vec::new();
    for (i, x) in sim.particles.pos.iter().enumerate() {
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|v| mesh.vertices[v as usize]);
            let (q, _) = closest_point_on_triangle(x, &a, &b, &c);
            if (x - q).norm() < r + skin {
                want.push((i as u32, t as u32));
            }
        }
    }
    assert!(
        want.len() > 100,
        "the cloud must reach the surface: {}",
        want.len()
    );
    assert_eq!(sim.tools[0].candidates, want);
}
