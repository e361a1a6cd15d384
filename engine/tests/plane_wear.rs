//! Archard wear of a 2D tool (a polyline): the worn volume of a segment is
//! A K ∫ N v_slip dt / H, the outline recedes by it, its energy is booked.
use rockcut_engine::plane::build::tool_of;
use rockcut_engine::plane::discs::Discs;
use rockcut_engine::plane::simulation::{PlaneSettings, PlaneSimulation};
use rockcut_engine::plane::wear::PlaneWear;
use rockcut_engine::plane::Vec2;
use rockcut_engine::{never, NullObserver};
use rockcut_proto::{Scenario, ToolContactSpec, ToolShape, ToolSpec, WearSpec};

const WEAR: WearSpec = WearSpec {
    wear_constant: 1e-3,
    hardness_pa: 5e9,
    acceleration: 1e3,
};

/// A box sliding along x at `v` over one fixed disc at a constant overlap:
/// the normal force N is constant and the slip speed is v, so the bottom
/// edge's worn volume after T is A K N v T / H.
#[test]
fn a_sliding_box_wears_its_bottom_edge_by_archards_law() {
    let (r, overlap, v, t) = (1e-3, 1e-5, 2.0, 0.1);
    let mut d = Discs::new(t);
    d.push(Vec2::zeros(), r, 2700.0);
    d.prescribe(0, Vec2::zeros(), 0.0);
    let spec = ToolSpec {
        name: "box".into(),
        shape: ToolShape::Box {
            half_extents_m: [0.05, 0.05, 0.01],
        },
        position_m: [0.0, 0.0, r - overlap + 0.01],
        rotation_rad: [0.0; 3],
        velocity_m_s: [v, 0.0, 0.0],
        angular_velocity_rad_s: [0.0; 3],
        contact: serde_json::from_str::<ToolContactSpec>(
            r#"{"stiffness_modulus_pa": 1e10, "friction": 0.5, "restitution": 1.0}"#,
        )
        .unwrap(),
    };
    let mut tool = tool_of(&spec, t);
    tool.wear = Some(PlaneWear::new(&WEAR, 4, t));
    let settings = PlaneSettings {
        dt: 1e-7,
        gravity: Vec2::zeros(),
        local_damping: 0.0,
        skin: 1e-4,
        energy_interval: 10,
        energy_error_limit: 0.5,
        max_speed: 1e4,
    };
    let mut sim = PlaneSimulation::new(d, None, None, vec![tool], settings);
    let steps = 1000;
    for _ in 0..steps {
        sim.step().unwrap();
    }
    let n = sim.tools[0].force.z;
    assert!(n > 0.0, "the disc pushes the box up: {n}");
    let w = sim.tools[0].wear.clone().unwrap();
    // The first step books no slip (its slip increment is 0, as for contacts).
    let time = (steps - 1) as f64 * 1e-7;
    let want = WEAR.acceleration * WEAR.wear_constant * n * v * time / WEAR.hardness_pa;
    assert!(
        (w.volume_m3[0] / want - 1.0).abs() < 1e-9,
        "{} vs {want}",
        w.volume_m3[0]
    );
    assert_eq!(&w.volume_m3[1..], &[0.0; 3]);
    assert!((w.sliding_m - v * time).abs() < 1e-12);
    // Receding: the bottom vertices move up into the tool, the contact
    // strain let go of is booked as worn.
    let before = sim.tools[0].world_outline();
    sim.apply_wear();
    let after = sim.tools[0].world_outline();
    assert!(after[0].y > before[0].y && after[1].y > before[1].y);
    assert_eq!((after[2], after[3]), (before[2], before[3]));
    assert!(sim.energy.worn_j > 0.0, "worn {}", sim.energy.worn_j);
}

/// A 2D linear cut with wear: the cutter loses volume, its books close.
#[test]
fn a_2d_cut_with_wear_wears_the_cutter_and_closes_its_books() {
    let json = r#"{"version": 1, "seed": 2,
  "scene": {"kind": "linear_cutting", "dimension": 2, "thickness_m": 0.005,
    "rock": {"density_kg_m3": 2630, "radius_min_m": 0.001, "radius_max_m": 0.0015,
      "model": {"from": "micro",
        "bond": {"modulus_pa": 5e10, "tensile_strength_pa": 2e7, "shear_strength_pa": 4e7},
        "contact": {"young_modulus_pa": 5e10, "friction": 0.5, "restitution": 0.5}}},
    "block_m": [0.04, 0.01, 0.015],
    "cutter": {"radius_m": 0.02, "tip_width_m": 0.004},
    "penetration_m": 0.002, "speed_m_s": 5.0, "cutting_length_m": 0.01,
    "contact": {"stiffness_modulus_pa": 1e10, "friction": 0.5, "restitution": 0.5},
    "wear": {"wear_constant": 1e-3, "hardness_pa": 5e9, "acceleration": 1e4},
    "damping": {"local": 0.05}},
  "run": {"duration_s": 1.0, "force_interval_s": 1e-5, "wear_interval_s": 1e-4}}"#;
    let s: Scenario = serde_json::from_str(json).unwrap();
    let mut built = rockcut_engine::plane::build(&s, &never).unwrap();
    built.sim.run(&built.plan, &mut NullObserver).unwrap();
    let summary = built.sim.summary("linear_cutting", 0.0);
    let worn = summary.tools[0].wear_volume_m3;
    assert!(worn > 0.0, "worn volume {worn}");
    assert!(summary.energy.worn_j > 0.0, "{}", summary.energy.worn_j);
    assert!(
        summary.energy_balance_error < 0.02,
        "{}",
        summary.energy_balance_error
    );
    println!(
        "worn {worn:.3e} m³, worn energy {:.3e} J, balance {:.2e}",
        summary.energy.worn_j, summary.energy_balance_error
    );
}
