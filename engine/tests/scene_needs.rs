//! A scene builds and runs only what it needs.
mod common;
use rockcut_proto::*;

#[test]
fn a_bonded_scene_without_contacts_or_tools_builds_no_neighbour_search() {
    let mut s = common::bonded_block(300, 1e30, 0.05);
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g.rock.contact = None;
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    for _ in 0..100 {
        sim.step().unwrap();
    }
    assert!(sim.contacts.is_none() && sim.tools.is_empty());
    assert_eq!(
        sim.neighbours.rebuilds, 0,
        "no contacts, no tools: the grid must never be built"
    );
    assert_eq!(sim.timers.tools_s, 0.0);
    assert!(sim.bonds.is_some());
}

#[test]
fn a_granular_scene_without_bonds_allocates_no_bond_store() {
    let mut s = common::bonded_block(300, 1e30, 0.05);
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g.rock.bond = None;
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    sim.step().unwrap();
    assert!(sim.bonds.is_none());
    assert_eq!(sim.neighbours.rebuilds, 1);
}

#[test]
fn prescribed_tool_motion_translates_and_rotates_about_its_origin() {
    let mut s = common::bonded_block(300, 1e30, 0.0);
    let Scene::Generic(g) = &mut s.scene else {
        unreachable!()
    };
    g.tools.push(ToolSpec {
        name: "spinner".into(),
        shape: ToolShape::Cylinder {
            radius_m: 0.001,
            length_m: 0.002,
            segments: 12,
        },
        position_m: [0.0, 0.0, 0.1],
        rotation_rad: [0.0; 3],
        velocity_m_s: [1.0, 0.0, 0.0],
        angular_velocity_rad_s: [0.0, 0.0, 100.0],
        contact: ToolContactSpec {
            stiffness_modulus_pa: 10e9,
            friction: 0.8,
            restitution: 1.0,
            shear_stiffness_ratio: 0.25,
            model: ContactModel::Linear,
        },
    });
    let mut sim = rockcut_engine::build(&s).unwrap().sim;
    let n = 1000;
    for _ in 0..n {
        sim.step().unwrap();
    }
    let t = sim.time_s;
    let tool = &sim.tools[0];
    assert!((tool.position.x - t).abs() < 1e-12 && tool.position.z == 0.1);
    let angle = tool.rotation.angle();
    assert!(
        (angle - 100.0 * t).abs() < 1e-9,
        "rotation {angle} vs {}",
        100.0 * t
    );
    assert!((tool.rotation.axis().unwrap().z - 1.0).abs() < 1e-12);
}
