//! The 2D pick and TBM face section (`dimension: 2` in `pick_cutting` and
//! `tbm`): their tools' geometry, that they cut, and that their forces are
//! per unit width (disc thickness).
use rockcut_engine::plane::PlaneScene;
use rockcut_engine::{never, NullObserver};
use rockcut_proto::{RunSummary, Scenario};

fn scenario(json: &str) -> Scenario {
    serde_json::from_str(json).unwrap()
}

const ROCK: &str = r#""rock": {"density_kg_m3": 2630, "radius_min_m": 0.001, "radius_max_m": 0.0015,
      "model": {"from": "micro",
        "bond": {"modulus_pa": 5e10, "tensile_strength_pa": 2e7, "shear_strength_pa": 4e7},
        "contact": {"young_modulus_pa": 5e10, "friction": 0.5, "restitution": 0.5}}}"#;

const CONTACT: &str =
    r#""contact": {"stiffness_modulus_pa": 1e10, "friction": 0.5, "restitution": 0.5}"#;

/// A small 2D pick: tip angle 80°, attack angle 45°, 4 mm deep, over 8 mm.
fn pick(thickness: f64) -> Scenario {
    scenario(&format!(
        r#"{{"version": 1, "seed": 2,
  "scene": {{"kind": "pick_cutting", "dimension": 2, "thickness_m": {thickness}, {ROCK},
    "block_m": [0.03, 0.01, 0.012], "tip_angle_rad": 1.396, "attack_angle_rad": 0.785,
    "tip_length_m": 0.01, "depth_of_cut_m": 0.004, "speed_m_s": 5.0, "cutting_length_m": 0.008,
    {CONTACT}, "damping": {{"local": 0.05}}}},
  "run": {{"duration_s": 1.0, "force_interval_s": 1e-5}}}}"#
    ))
}

/// A small face section: two cutters 12 mm apart, 1.25 mm per revolution.
fn tbm(thickness: f64) -> Scenario {
    scenario(&format!(
        r#"{{"version": 1, "seed": 2,
  "scene": {{"kind": "tbm", "dimension": 2, "thickness_m": {thickness}, {ROCK},
    "rock_radius_m": 0.03, "rock_length_m": 0.012, "tbm_radius_m": 0.025,
    "cutter_positions_m": [0.008, 0.02],
    "cutter": {{"radius_m": 0.02, "tip_width_m": 0.003, "flank_half_angle_rad": 0.35}},
    "cutter_protrusion_m": 0.005, "advance_rate_m_h": 3.0, "rotation_rpm": 40.0,
    "time_scaling": 1.0, "advance_m": 0.001, "indentation_speed_m_s": 0.5,
    {CONTACT}, "damping": {{"local": 0.05}}}},
  "run": {{"duration_s": 1.0, "force_interval_s": 1e-5}}}}"#
    ))
}

fn run(s: &Scenario) -> (PlaneScene, RunSummary) {
    let mut built = rockcut_engine::plane::build(s, &never).unwrap();
    built.sim.run(&built.plan, &mut NullObserver).unwrap();
    let summary = built.sim.summary(s.scene.kind(), 0.0);
    (built, summary)
}

/// Forces of a run of thickness t against the same run of thickness 1 m:
/// every mass, stiffness and strength is ∝ t, so with t = 0.5 (exact in binary)
/// the trajectory is the same and each force exactly t times the other's.
fn assert_per_unit_width(unit: &RunSummary, half: &RunSummary) {
    assert_eq!(unit.bonds_broken, half.bonds_broken);
    for (a, b) in unit.tools.iter().zip(&half.tools) {
        for k in 0..3 {
            assert_eq!(b.mean_force_n[k], 0.5 * a.mean_force_n[k], "{}", a.name);
            assert_eq!(b.peak_force_n[k], 0.5 * a.peak_force_n[k], "{}", a.name);
        }
    }
}

#[test]
fn the_2d_pick_is_the_cones_axial_section_tilted_by_the_attack_angle() {
    let built = rockcut_engine::plane::build(&pick(1.0), &never).unwrap();
    let tool = &built.sim.tools[0];
    let w = tool.world_outline();
    // The tip at the depth of cut below the block's top (z = 0.012 m).
    assert!((w[0].y - 0.008).abs() < 1e-15, "tip z {}", w[0].y);
    // The front flank leans forward from the vertical by θ/2 − attack angle.
    let front = w[1] - w[0];
    let lean = front.x.atan2(front.y);
    assert!((lean - (0.698 - 0.785)).abs() < 1e-12, "front flank {lean}");
    // The back flank from the vertical by θ/2 + attack angle (backwards).
    let back = w[2] - w[0];
    assert!((back.x.atan2(back.y) + (0.698 + 0.785)).abs() < 1e-12);
    // Flank length: the cone's slant, tip length / cos(θ/2).
    assert!((front.norm() - 0.01 / 0.698f64.cos()).abs() < 1e-12);
}

#[test]
fn the_2d_pick_cuts_and_its_force_is_per_unit_width() {
    let (built, unit) = run(&pick(1.0));
    assert!(unit.bonds_broken > 0, "the pick breaks bonds");
    // The rock pushes the pick back (−x) and up (+z).
    let f = unit.tools[0].mean_force_n;
    assert!(f[0] < 0.0 && f[2] > 0.0, "{f:?}");
    assert!(
        unit.energy_balance_error < 0.02,
        "{}",
        unit.energy_balance_error
    );
    assert_eq!(built.sim.scene_outputs["depth_of_cut_m"], 0.004);
    let (_, half) = run(&pick(0.5));
    assert_per_unit_width(&unit, &half);
}

#[test]
fn the_tbm_section_presses_every_cutter_to_the_penetration_per_revolution() {
    let s = tbm(1.0);
    let built = rockcut_engine::plane::build(&s, &never).unwrap();
    let p = 3.0 / 60.0 / 40.0;
    let out = &built.sim.scene_outputs;
    assert_eq!(out["penetration_per_revolution_m"], p);
    assert_eq!(out["indentation_speed_m_s"], 0.5);
    let names: Vec<_> = built.sim.tools.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        ["cutter0", "cutter0_opposite", "cutter1", "cutter1_opposite"]
    );
    // Each a V profile: the flat tip of 3 mm at the face, flanks at 0.35 rad.
    for (t, x) in built.sim.tools.iter().zip([0.008, -0.008, 0.02, -0.02]) {
        let w = t.world_outline();
        assert_eq!((w[0].x, w[1].x, w[0].y), (x - 0.0015, x + 0.0015, 0.0));
        let flank = w[2] - w[1];
        assert!((flank.x.atan2(flank.y) - 0.35).abs() < 1e-12);
    }
    // The run ends with the rims at depth p.
    let steps = built.plan.total_steps as f64;
    let depth = 0.5 * steps * built.sim.settings.dt;
    assert!((depth / p - 1.0).abs() < 1e-3, "depth {depth} vs p {p}");
}

#[test]
fn the_tbm_section_breaks_bonds_under_every_cutter_per_unit_width() {
    let (_, unit) = run(&tbm(1.0));
    assert!(unit.bonds_broken > 0);
    for t in &unit.tools {
        // The rock pushes each cutter back along the axis (+z).
        assert!(t.mean_force_n[2] > 0.0, "{} {:?}", t.name, t.mean_force_n);
    }
    assert!(
        unit.energy_balance_error < 0.02,
        "{}",
        unit.energy_balance_error
    );
    let (_, half) = run(&tbm(0.5));
    assert_per_unit_width(&unit, &half);
}

#[test]
fn a_2d_pick_or_tbm_is_refused_where_the_plane_does_not_model_it() {
    let field = |s: Scenario| s.validate().unwrap_err().field;
    let mut s = pick(1.0);
    if let rockcut_proto::Scene::PickCutting(p) = &mut s.scene {
        p.graded = Some(rockcut_proto::GradedSpec {
            fine_depth_m: 0.006,
            coarse_factor: 2.0,
        });
    }
    assert_eq!(field(s), "scene.graded");
    let deep = serde_json::to_string(&tbm(1.0))
        .unwrap()
        .replace("\"rotation_rpm\":40.0", "\"rotation_rpm\":4.0");
    assert_eq!(field(scenario(&deep)), "scene.cutter_protrusion_m");
    let slow = serde_json::to_string(&tbm(1.0)).unwrap().replace(
        "\"indentation_speed_m_s\":0.5",
        "\"indentation_speed_m_s\":-1.0",
    );
    assert_eq!(field(scenario(&slow)), "scene.indentation_speed_m_s");
    let three = serde_json::to_string(&tbm(1.0))
        .unwrap()
        .replace("\"dimension\":2,", "")
        .replace("\"thickness_m\":1.0,", "");
    assert_eq!(field(scenario(&three)), "scene.indentation_speed_m_s");
}
