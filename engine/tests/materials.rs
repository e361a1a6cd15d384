//! Materials, layers and the plane tool (docs/materials.md), each against its
//! closed form: two materials in contact give the harmonic-mean stiffness
//! (to 1e-12) and the contact time π√(m*/kn) of that stiffness (within 0.5 %);
//! a bond across two materials breaks at the weaker tensile strength
//! (elongation within one step's travel of Rn/kn with series stiffness); a
//! layered packing puts every particle in the layer of its centre and each
//! layer's share of particles within 10 % of its share of the volume; a
//! particle dropped on a plane tool rebounds at e × the impact speed (1 %)
//! after π√(m/kn) (0.5 %, e = 1); bad input names its field; a material equal
//! to the rock changes nothing, bit for bit.
use rockcut_engine::particles::Vec3;
use rockcut_engine::BuiltScene;
use rockcut_proto::*;
use serde_json::{json, Value};
use std::f64::consts::PI;

fn scenario(scene: Value, duration_s: f64, dt: f64) -> Scenario {
    let v = json!({
        "version": 1, "seed": 3, "scene": scene,
        "run": { "duration_s": duration_s, "force_interval_s": duration_s,
                 "time_step": { "fixed_s": dt } }
    });
    let s: Scenario = serde_json::from_value(v).unwrap();
    s.validate().unwrap();
    s
}

fn build(s: &Scenario) -> BuiltScene {
    rockcut_engine::build(s).unwrap()
}

fn close(what: &str, got: f64, want: f64, tol: f64) {
    let rel = (got - want).abs() / want.abs();
    assert!(
        rel <= tol,
        "{what}: got {got:.6e}, want {want:.6e} (rel. error {rel:.2e} > {tol})"
    );
}

const R: f64 = 0.001;
const E_SOFT: f64 = 10e9;
const E_HARD: f64 = 40e9;

/// An unbonded rock of E_SOFT (material 0) and a material "hard" of E_HARD.
fn two_material_rock(restitution: f64) -> Value {
    json!({
        "region": { "shape": "box", "min_m": [-0.01, -0.01, -0.01], "max_m": [0.01, 0.01, 0.01] },
        "radius_min_m": R, "radius_max_m": R, "density_kg_m3": 2700.0,
        "contact": { "young_modulus_pa": E_SOFT, "friction": 0.6, "restitution": restitution },
        "materials": [{ "name": "hard", "density_kg_m3": 7800.0,
                        "contact": { "young_modulus_pa": E_HARD, "friction": 0.3 } }]
    })
}

#[test]
fn two_materials_in_contact_follow_the_harmonic_mean_stiffness() {
    let v = 0.5;
    let gap = 0.001 * R;
    let scene = json!({
        "kind": "generic", "rock": two_material_rock(1.0),
        "particles": [
            { "position_m": [-R - gap, 0.0, 0.0], "radius_m": R, "velocity_m_s": [v, 0.0, 0.0] },
            { "position_m": [R + gap, 0.0, 0.0], "radius_m": R, "material": 1,
              "velocity_m_s": [-v, 0.0, 0.0] }
        ]
    });
    let (m0, m1) = (
        2700.0 * 4.0 / 3.0 * PI * R.powi(3),
        7800.0 * 4.0 / 3.0 * PI * R.powi(3),
    );
    let m_star = m0 * m1 / (m0 + m1);
    let e12 = 2.0 * E_SOFT * E_HARD / (E_SOFT + E_HARD);
    let kn = e12 * 2.0 * (0.5 * R);
    let t_c = PI * (m_star / kn).sqrt();
    let dt = t_c / 2000.0;
    let mut b = build(&scenario(scene, 3.0 * t_c, dt));
    let p = &b.sim.particles;
    assert_eq!(p.material, vec![0, 1]);
    close("mass of the hard particle", p.mass[1], m1, 1e-12);
    let law = *b.sim.contacts.as_ref().unwrap().law_between(p, 0, 1);
    close("mixed stiffness modulus", law.stiffness_modulus, e12, 1e-12);
    assert_eq!(law.friction, 0.3, "the smaller friction");
    // Contact time of the mixed kn (an unmixed E_SOFT would give +26 %).
    let mut in_contact = 0usize;
    let mut touched = false;
    for _ in 0..6000 {
        b.sim.step().unwrap();
        let p = &b.sim.particles;
        if (p.pos[1] - p.pos[0]).norm() < 2.0 * R {
            in_contact += 1;
            touched = true;
        } else if touched {
            break;
        }
    }
    close("contact time", in_contact as f64 * dt, t_c, 5e-3);
    // Elastic: the relative speed comes back whole.
    let p = &b.sim.particles;
    close("rebound speed", (p.vel[0] - p.vel[1]).norm(), 2.0 * v, 1e-3);
}

/// Two touching particles of tensile strengths 5 and 20 MPa, bonded, pulled apart.
fn pulled_bond(v: f64) -> Value {
    let bond =
        |s: f64| json!({ "modulus_pa": 20e9, "tensile_strength_pa": s, "shear_strength_pa": 1e9 });
    let mut rock = json!({
        "region": { "shape": "box", "min_m": [-0.01, -0.01, -0.01], "max_m": [0.01, 0.01, 0.01] },
        "radius_min_m": R, "radius_max_m": R, "density_kg_m3": 2700.0,
        "bond": { "modulus_pa": 60e9, "tensile_strength_pa": 20e6, "shear_strength_pa": 1e9 },
        "materials": [{ "name": "weak", "density_kg_m3": 2700.0, "bond": bond(5e6) }]
    });
    rock["bond"]["shear_stiffness_ratio"] = json!(0.3);
    json!({
        "kind": "generic", "rock": rock,
        "particles": [
            { "position_m": [-R, 0.0, 0.0], "radius_m": R, "fixed": true },
            { "position_m": [R, 0.0, 0.0], "radius_m": R, "material": 1, "fixed": true,
              "velocity_m_s": [v, 0.0, 0.0] }
        ],
        "bonds": [[0, 1]]
    })
}

#[test]
fn a_bond_across_two_materials_breaks_at_the_weaker_strength() {
    let v = 0.01;
    let area = PI * R * R;
    let kn = area / (R / 60e9 + R / 20e9);
    let stretch_at_break = 5e6 * area / kn;
    let dt = 1e-9;
    let steps = (3.0 * stretch_at_break / (v * dt)) as usize;
    let mut b = build(&scenario(pulled_bond(v), steps as f64 * dt, dt));
    let bonds = b.sim.bonds.as_ref().unwrap();
    close("series bond stiffness", bonds.params[0].kn, kn, 1e-12);
    close(
        "weaker tensile strength",
        bonds.params[0].rn,
        5e6 * area,
        1e-12,
    );
    for _ in 0..steps {
        b.sim.step().unwrap();
        if !b.sim.bonds.as_ref().unwrap().intact[0] {
            break;
        }
    }
    assert!(!b.sim.bonds.as_ref().unwrap().intact[0], "the bond held");
    let p = &b.sim.particles;
    let stretch = (p.pos[1] - p.pos[0]).norm() - 2.0 * R;
    // Checked after the step that moved it past the limit: within one step's travel.
    assert!(
        stretch >= stretch_at_break && stretch <= stretch_at_break + 2.0 * v * dt,
        "broke at a stretch of {stretch:.4e} m, the weaker strength gives {stretch_at_break:.4e} m"
    );
}

#[test]
fn a_layered_packing_assigns_each_particle_the_layer_of_its_centre() {
    let h = 0.012;
    let rock = json!({
        "region": { "shape": "box", "min_m": [0.0, 0.0, 0.0], "max_m": [h, h, h] },
        "radius_min_m": 0.0006, "radius_max_m": 0.0008, "density_kg_m3": 2700.0,
        "contact": { "young_modulus_pa": 10e9, "friction": 0.5 },
        "materials": [
            { "name": "shale", "density_kg_m3": 2400.0, "contact": { "young_modulus_pa": 5e9, "friction": 0.4 } },
            { "name": "sand", "density_kg_m3": 2200.0, "contact": { "young_modulus_pa": 2e9, "friction": 0.6 } }
        ],
        "layers": [
            { "material": "shale", "normal": [0.0, 0.0, 2.0], "to_m": 0.3 * h },
            { "material": "sand", "from_m": 0.7 * h }
        ]
    });
    let b = build(&scenario(
        json!({ "kind": "generic", "rock": rock }),
        1e-6,
        1e-8,
    ));
    let p = &b.sim.particles;
    let n = p.len() as f64;
    let mut counts = [0.0; 3];
    for i in 0..p.len() {
        let z = p.pos[i].z;
        let want = if z < 0.3 * h {
            1
        } else if z >= 0.7 * h {
            2
        } else {
            0
        };
        assert_eq!(p.material[i], want, "particle {i} at z = {z}");
        let rho = [2700.0, 2400.0, 2200.0][want as usize];
        close(
            "density by material",
            p.mass[i] / (4.0 / 3.0 * PI * p.radius[i].powi(3)),
            rho,
            1e-12,
        );
        counts[want as usize] += 1.0;
    }
    // Each outer layer meets one wall of the box, where the packing is looser.
    for (k, share) in [(0, 0.4), (1, 0.3), (2, 0.3)] {
        close(
            &format!("share of material {k}"),
            counts[k] / n,
            share,
            0.10,
        );
    }
}

/// One particle of radius R falling at `v` onto a plane tool through the
/// origin with normal `n`, under gravity along −n.
fn drop_on_plane(n: [f64; 3], restitution: f64, v: f64) -> (f64, f64, f64) {
    let nn = Vec3::new(n[0], n[1], n[2]).normalize();
    let start = nn * (R * 1.001);
    let g = 9.81;
    let rock = json!({
        "region": { "shape": "box", "min_m": [-0.01, -0.01, -0.01], "max_m": [0.01, 0.01, 0.01] },
        "radius_min_m": R, "radius_max_m": R, "density_kg_m3": 2700.0
    });
    let modulus = 1e9;
    let scene = json!({
        "kind": "generic", "rock": rock, "gravity_m_s2": [-g * nn.x, -g * nn.y, -g * nn.z],
        "particles": [{ "position_m": [start.x, start.y, start.z], "radius_m": R,
                        "velocity_m_s": [-v * nn.x, -v * nn.y, -v * nn.z] }],
        "tools": [{ "name": "floor", "position_m": [0.0, 0.0, 0.0],
                    "shape": { "shape": "plane", "normal": n, "half_extent_m": 0.01 },
                    "contact": { "stiffness_modulus_pa": modulus, "friction": 0.0,
                                 "restitution": restitution } }]
    });
    let m = 2700.0 * 4.0 / 3.0 * PI * R.powi(3);
    let t_c = PI * (m / (modulus * R)).sqrt();
    let dt = t_c / 2000.0;
    let mut b = build(&scenario(scene, 4.0 * t_c, dt));
    let (mut in_contact, mut touched, mut v_in) = (0usize, false, 0.0);
    for _ in 0..8000 {
        let before = b.sim.particles.vel[0].dot(&nn);
        b.sim.step().unwrap();
        if b.sim.tools[0].force.norm() > 0.0 {
            if !touched {
                v_in = -before;
            }
            in_contact += 1;
            touched = true;
        } else if touched {
            break;
        }
    }
    assert!(touched, "the particle never met the plane");
    let v_out = b.sim.particles.vel[0].dot(&nn);
    (v_out / v_in, in_contact as f64 * dt, t_c)
}

#[test]
fn a_particle_dropped_on_a_plane_tool_rebounds_as_the_closed_form_impact() {
    let (ratio, t, t_c) = drop_on_plane([0.0, 0.0, 1.0], 1.0, 0.5);
    close("elastic rebound ratio", ratio, 1.0, 1e-2);
    close("contact time π√(m/kn)", t, t_c, 5e-3);
    let (ratio, _, _) = drop_on_plane([0.0, 0.0, 1.0], 0.5, 0.5);
    close("rebound ratio at e = 0.5", ratio, 0.5, 1e-2);
    // A tilted wall pushes along its own normal.
    let (ratio, t, t_c) = drop_on_plane([1.0, 0.0, 1.0], 1.0, 0.5);
    close("tilted elastic rebound ratio", ratio, 1.0, 1e-2);
    close("tilted contact time", t, t_c, 5e-3);
}

fn field_of(scene: Value) -> String {
    let v = json!({ "version": 1, "scene": scene,
                    "run": { "duration_s": 1e-3, "force_interval_s": 1e-4 } });
    let s: Scenario = serde_json::from_value(v).unwrap();
    s.validate().expect_err("accepted").field
}

#[test]
fn bad_materials_layers_and_planes_name_their_field() {
    let base = json!({ "kind": "generic", "rock": two_material_rock(1.0) });
    let with = |path: &[&str], value: Value| {
        let mut s = base.clone();
        let mut at = &mut s;
        for k in &path[..path.len() - 1] {
            at = &mut at[*k];
        }
        at[path[path.len() - 1]] = value;
        s
    };
    let layers = |l: Value| with(&["rock", "layers"], l);
    assert_eq!(
        field_of(layers(json!([{ "material": "granite" }]))),
        "scene.rock.layers[0].material"
    );
    assert_eq!(
        field_of(layers(
            json!([{ "material": "hard", "normal": [0.0, 0.0, 0.0] }])
        )),
        "scene.rock.layers[0].normal"
    );
    assert_eq!(
        field_of(layers(json!([
            { "material": "hard", "to_m": 0.002 },
            { "material": "rock", "from_m": 0.001 }
        ]))),
        "scene.rock.layers[1].from_m"
    );
    assert_eq!(
        field_of(layers(json!([
            { "material": "hard", "to_m": 0.0 },
            { "material": "rock", "normal": [1.0, 0.0, 0.0], "from_m": 0.001 }
        ]))),
        "scene.rock.layers[1].normal"
    );
    assert_eq!(
        field_of(layers(
            json!([{ "material": "hard", "from_m": 0.002, "to_m": 0.001 }])
        )),
        "scene.rock.layers[0].to_m"
    );
    let materials = |m: Value| with(&["rock", "materials"], m);
    assert_eq!(
        field_of(materials(json!([{ "name": "rock", "density_kg_m3": 1.0,
            "contact": { "young_modulus_pa": 1e9, "friction": 0.1 } }]))),
        "scene.rock.materials[0].name"
    );
    assert_eq!(
        field_of(materials(json!([{ "name": "x", "density_kg_m3": 1.0 }]))),
        "scene.rock.materials[0].contact"
    );
    let listed = with(
        &["particles"],
        json!([{ "position_m": [0.0, 0.0, 0.0], "radius_m": R, "material": 2 }]),
    );
    assert_eq!(field_of(listed), "scene.particles[0].material");
    let plane = with(
        &["tools"],
        json!([{ "name": "w", "position_m": [0.0, 0.0, 0.0],
                 "shape": { "shape": "plane", "normal": [0.0, 0.0, 0.0], "half_extent_m": 1.0 },
                 "contact": { "stiffness_modulus_pa": 1e9, "friction": 0.1 } }]),
    );
    assert_eq!(field_of(plane), "scene.tools[0].shape.normal");
}

#[test]
fn a_material_equal_to_the_rock_changes_nothing_bit_for_bit() {
    let rock = |materials: Value, layers: Value| {
        json!({
            "region": { "shape": "box", "min_m": [0.0, 0.0, 0.0], "max_m": [0.008, 0.006, 0.006] },
            "radius_min_m": 0.0005, "radius_max_m": 0.0007, "density_kg_m3": 2700.0,
            "bond": { "modulus_pa": 30e9, "tensile_strength_pa": 2e6, "shear_strength_pa": 4e6 },
            "contact": { "young_modulus_pa": 31.7e9, "friction": 0.5, "restitution": 0.5 },
            "materials": materials, "layers": layers
        })
    };
    let twin = json!([{ "name": "twin", "density_kg_m3": 2700.0,
        "bond": { "modulus_pa": 30e9, "tensile_strength_pa": 2e6, "shear_strength_pa": 4e6 },
        "contact": { "young_modulus_pa": 31.7e9, "friction": 0.5 } }]);
    let run = |rock: Value| {
        let scene = json!({ "kind": "generic", "rock": rock, "initial_velocity_m_s": 2.0 });
        let mut b = build(&scenario(scene, 1.0, 2e-8));
        for _ in 0..300 {
            b.sim.step().unwrap();
        }
        let p = &b.sim.particles;
        (p.pos.clone(), p.vel.clone(), p.material.clone())
    };
    let (x0, v0, m0) = run(rock(json!([]), json!([])));
    let (x1, v1, m1) = run(rock(twin, json!([{ "material": "twin", "from_m": 0.003 }])));
    assert!(m0.iter().all(|&m| m == 0) && m1.contains(&1) && m1.contains(&0));
    assert!(x0 == x1 && v0 == v1, "a twin material changed the run");
}
