//! Particle-impact verification (verification.md cases 1, 1b, 2, 3, 4; after
//! Chung & Ooi 2011). Tolerances: Fmax, δmax, tc within 2 % of Hertz theory,
//! restitution within 1 %, oblique rebound within 3 % of the rigid-body limits.
use rockcut_engine::contacts::Contacts;
use rockcut_engine::particles::{Particles, Vec3};
use rockcut_engine::scene::{rock_contact_law, tool_of};
use rockcut_engine::{Settings, Simulation};
use rockcut_proto::*;

fn settings(dt: f64, skin: f64) -> Settings {
    Settings {
        dt,
        gravity: Vec3::zeros(),
        local_damping: 0.0,
        skin,
        energy_interval: 100,
        energy_error_limit: 1.0,
        max_speed: 1e4,
        domain: None,
    }
}

fn material(e: f64, nu: f64, restitution: f64, friction: f64) -> ContactSpec {
    ContactSpec {
        model: ContactModel::HertzMindlin,
        young_modulus_pa: e,
        poisson_ratio: nu,
        friction,
        restitution,
        shear_stiffness_ratio: 0.25,
    }
}

struct Hertz {
    f_max: f64,
    delta_max: f64,
    t_c: f64,
}

/// verification.md: δmax, Fmax, tc from E*, R*, m*, approach speed v.
fn hertz(e_star: f64, r_star: f64, m_star: f64, v: f64) -> Hertz {
    let delta_max = (15.0 * m_star * v * v / (16.0 * e_star * r_star.sqrt())).powf(0.4);
    let f_max = 4.0 / 3.0 * e_star * r_star.sqrt() * delta_max.powf(1.5);
    let t_c = 2.87 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2);
    Hertz {
        f_max,
        delta_max,
        t_c,
    }
}

struct Measured {
    f_max: f64,
    delta_max: f64,
    t_c: f64,
    v_after: Vec3,
    w_after: Vec3,
}

/// Step until the contact has opened again, tracking the peak force and overlap.
fn measure(
    sim: &mut Simulation,
    overlap: impl Fn(&Simulation) -> f64,
    force: impl Fn(&Simulation) -> f64,
    watch: usize,
) -> Measured {
    let (mut f_max, mut delta_max, mut steps_in_contact) = (0.0f64, 0.0f64, 0u64);
    let mut touched = false;
    for _ in 0..2_000_000 {
        sim.step().unwrap();
        let f = force(sim);
        let d = overlap(sim);
        f_max = f_max.max(f);
        delta_max = delta_max.max(d);
        if f > 0.0 {
            steps_in_contact += 1;
            touched = true;
        } else if touched {
            break;
        }
    }
    assert!(touched, "no contact happened");
    Measured {
        f_max,
        delta_max,
        t_c: steps_in_contact as f64 * sim.settings.dt,
        v_after: sim.particles.vel[watch],
        w_after: sim.particles.omega[watch],
    }
}

fn within(what: &str, got: f64, want: f64, tol: f64) {
    let rel = (got - want).abs() / want.abs();
    assert!(
        rel <= tol,
        "{what}: got {got:.5e}, want {want:.5e} (rel. error {rel:.2e} > {tol})"
    );
}

/// Two equal spheres, each at `v` head-on.
fn sphere_pair(r: f64, e: f64, nu: f64, rho: f64, v: f64) -> (Measured, Hertz) {
    let mut p = Particles::default();
    let gap = 0.01 * r;
    p.push(Vec3::new(-r - gap, 0.0, 0.0), r, 0, rho);
    p.push(Vec3::new(r + gap, 0.0, 0.0), r, 0, rho);
    p.vel[0] = Vec3::new(v, 0.0, 0.0);
    p.vel[1] = Vec3::new(-v, 0.0, 0.0);
    let m = p.mass[0];
    let e_star = e / (2.0 * (1.0 - nu * nu));
    let expect = hertz(e_star, 0.5 * r, 0.5 * m, 2.0 * v);
    let law = rock_contact_law(&material(e, nu, 1.0, 0.0));
    let dt = expect.t_c / 4000.0;
    let mut sim = Simulation::new(
        p,
        None,
        Some(Contacts::new(law)),
        vec![],
        settings(dt, 0.1 * r),
    );
    let got = measure(
        &mut sim,
        |s| 2.0 * r - (s.particles.pos[1] - s.particles.pos[0]).norm(),
        |s| {
            s.contacts
                .as_ref()
                .unwrap()
                .slots
                .first()
                .map_or(0.0, |sl| sl.force.norm())
        },
        1,
    );
    (got, expect)
}

#[test]
fn case_1_glass_spheres_head_on_match_hertz() {
    let (got, want) = sphere_pair(0.010, 48e9, 0.20, 2800.0, 10.0);
    // The published figures, to check the formulas themselves.
    within("theory Fmax", want.f_max, 10.70e3, 0.01);
    within("theory δmax", want.delta_max, 274.1e-6, 0.01);
    within("theory tc", want.t_c, 40.4e-6, 0.01);
    within("Fmax", got.f_max, want.f_max, 0.02);
    within("δmax", got.delta_max, want.delta_max, 0.02);
    within("tc", got.t_c, want.t_c, 0.02);
    within("rebound speed", got.v_after.norm(), 10.0, 0.01);
}

#[test]
fn case_1b_limestone_spheres_head_on_match_hertz() {
    let (got, want) = sphere_pair(0.010, 20e9, 0.25, 2500.0, 10.0);
    within("theory Fmax", want.f_max, 7.108e3, 0.01);
    within("theory δmax", want.delta_max, 368.3e-6, 0.01);
    within("theory tc", want.t_c, 54.2e-6, 0.01);
    within("Fmax", got.f_max, want.f_max, 0.02);
    within("δmax", got.delta_max, want.delta_max, 0.02);
    within("tc", got.t_c, want.t_c, 0.02);
    within("rebound speed", got.v_after.norm(), 10.0, 0.01);
}

/// A sphere dropped onto the top face (z = 0) of a large box tool.
fn onto_plane(
    r: f64,
    mat: ContactSpec,
    rho: f64,
    v: Vec3,
    dt_per_tc: f64,
) -> (Measured, Hertz, f64) {
    let mut p = Particles::default();
    p.push(Vec3::new(0.0, 0.0, r * 1.01), r, 0, rho);
    p.vel[0] = v;
    let m = p.mass[0];
    let (e, nu) = (mat.young_modulus_pa, mat.poisson_ratio);
    let expect = hertz(e / (1.0 - nu * nu), r, m, -v.z);
    let spec = ToolSpec {
        name: "plane".into(),
        shape: ToolShape::Box {
            half_extents_m: [100.0 * r, 100.0 * r, 10.0 * r],
        },
        position_m: [0.0, 0.0, -10.0 * r],
        rotation_rad: [0.0; 3],
        velocity_m_s: [0.0; 3],
        angular_velocity_rad_s: [0.0; 3],
        contact: ToolContactSpec {
            stiffness_modulus_pa: e,
            friction: mat.friction,
            restitution: mat.restitution,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::HertzMindlin,
        },
    };
    let tool = tool_of(&spec, "tool", Some(&mat)).unwrap();
    let dt = expect.t_c / dt_per_tc;
    let mut sim = Simulation::new(p, None, None, vec![tool], settings(dt, 0.1 * r));
    let got = measure(
        &mut sim,
        |s| r - s.particles.pos[0].z,
        |s| s.tools[0].force.norm(),
        0,
    );
    (got, expect, m)
}

#[test]
fn case_2_aluminium_sphere_onto_rigid_plane_matches_hertz() {
    let mat = material(70e9, 0.30, 1.0, 0.0);
    let (got, want, _) = onto_plane(0.10, mat, 2699.0, Vec3::new(0.0, 0.0, -0.2), 4000.0);
    within("theory Fmax", want.f_max, 11.37e3, 0.01);
    within("theory δmax", want.delta_max, 49.7e-6, 0.01);
    within("theory tc", want.t_c, 732e-6, 0.01);
    within("Fmax", got.f_max, want.f_max, 0.02);
    within("δmax", got.delta_max, want.delta_max, 0.02);
    within("tc", got.t_c, want.t_c, 0.02);
    within("rebound speed", got.v_after.z, 0.2, 0.01);
}

#[test]
fn case_3_prescribed_restitution_is_reproduced() {
    for e in [0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0] {
        let mat = material(380e9, 0.23, e, 0.0);
        let (got, _, _) = onto_plane(0.0025, mat, 4000.0, Vec3::new(0.0, 0.0, -3.9), 2000.0);
        let ratio = got.v_after.z / 3.9;
        if e == 0.0 {
            assert!(ratio.abs() < 0.01, "e = 0: rebound ratio {ratio}");
        } else {
            within(&format!("restitution e = {e}"), ratio, e, 0.01);
        }
    }
}

#[test]
fn case_4_oblique_impact_in_gross_sliding_meets_rigid_body_limits() {
    let (mu, e, speed, r) = (0.092, 0.98, 3.9, 0.0025);
    let mut checked = 0;
    for deg in [5.0f64, 20.0, 35.0, 45.0, 60.0, 75.0, 85.0] {
        let th = deg.to_radians(); // incidence from the normal
        if th.tan() <= 3.5 * mu * (1.0 + e) {
            continue; // sticking range: Mindlin compliance matters, no rigid-body limit
        }
        let (vt, vn) = (speed * th.sin(), speed * th.cos());
        let mat = material(380e9, 0.23, e, mu);
        let (got, _, _) = onto_plane(r, mat, 4000.0, Vec3::new(vt, 0.0, -vn), 2000.0);
        within(
            &format!("{deg}°: v't"),
            got.v_after.x,
            vt - mu * (1.0 + e) * vn,
            0.03,
        );
        within(
            &format!("{deg}°: ω'"),
            got.w_after.y,
            2.5 * mu * (1.0 + e) * vn / r,
            0.03,
        );
        checked += 1;
    }
    assert!(checked >= 4);
}
