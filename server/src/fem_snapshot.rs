//! The FE nodes of a hybrid run in the MCAP file: channel `/fem/nodes`
//! (`foxglove.PointCloud`, JSON, one message per snapshot, written beside
//! `/particles`): per node x, y, z (current position X + u), ux, uy, uz and |u|
//! as float32, m; and `/fem/stress` (`rockcut.FemStress`: the Cauchy stress of
//! every tetrahedron, Pa). The tetrahedra themselves are the attachment
//! `fem/tets.u32le`, written once. Pure-DEM runs write none of these. The
//! channels are added on first use (the MCAP writer returns the same id for the
//! same channel).
use base64::Engine as _;
use mcap::records::MessageHeader;
use rockcut_engine::Simulation;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

pub const TOPIC_FEM_NODES: &str = "/fem/nodes";
pub const TOPIC_FEM_STRESS: &str = "/fem/stress";
pub const TETS_ATTACHMENT: &str = "fem/tets.u32le";
/// The order of the stress components per element.
pub const STRESS_COMPONENTS: [&str; 6] = ["xx", "yy", "zz", "xy", "yz", "xz"];
const FIELDS: [&str; 7] = ["x", "y", "z", "ux", "uy", "uz", "u"];
const STRIDE: usize = 4 * FIELDS.len();

/// The foxglove.PointCloud JSON of the FE nodes; None for a pure-DEM scene.
pub fn fem_nodes_json(sim: &Simulation) -> Option<Vec<u8>> {
    let fe = sim.fem_nodes()?;
    let mut data = Vec::with_capacity(fe.reference_m.len() * STRIDE);
    for (x, u) in fe.reference_m.iter().zip(fe.displacement_m) {
        let p = x + u;
        for f in [p.x, p.y, p.z, u.x, u.y, u.z, u.norm()] {
            data.extend_from_slice(&(f as f32).to_le_bytes());
        }
    }
    Some(crate::snapshots::point_cloud_message(
        sim.time_s, &FIELDS, &data,
    ))
}

/// The FE tetrahedra as little-endian u32 node indices; None for a pure-DEM scene.
pub fn tets_attachment(sim: &Simulation) -> Option<Vec<u8>> {
    let fe = sim.fem_nodes()?;
    Some(
        fe.tets
            .iter()
            .flatten()
            .flat_map(|i| i.to_le_bytes())
            .collect(),
    )
}

/// The rockcut.FemStress JSON of every element; None for a pure-DEM scene.
pub fn fem_stress_json(sim: &Simulation) -> Option<Vec<u8>> {
    let h = sim.hybrid.as_ref()?;
    let n = h.fem.mesh.tets.len();
    let mut data = Vec::with_capacity(n * 24);
    for e in 0..n {
        let s = h.fem.element_stress(e);
        for v in [
            s[(0, 0)],
            s[(1, 1)],
            s[(2, 2)],
            s[(0, 1)],
            s[(1, 2)],
            s[(0, 2)],
        ] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    let msg = serde_json::json!({
        "time_s": sim.time_s,
        "components": STRESS_COMPONENTS,
        "data": base64::engine::general_purpose::STANDARD.encode(data),
    });
    Some(msg.to_string().into_bytes())
}

/// The `/fem/stress` channel's id (added on first use).
pub fn stress_channel<W: Write + Seek>(w: &mut mcap::Writer<W>) -> Result<u16, mcap::McapError> {
    let schema = w.add_schema(
        "rockcut.FemStress",
        "jsonschema",
        include_str!("schemas/FemStress.json").as_bytes(),
    )?;
    w.add_channel(schema, TOPIC_FEM_STRESS, "json", &BTreeMap::new())
}

/// The `/fem/nodes` channel's id (added on first use; the same id after that).
pub fn channel<W: Write + Seek>(w: &mut mcap::Writer<W>) -> Result<u16, mcap::McapError> {
    let schema = w.add_schema(
        "foxglove.PointCloud",
        "jsonschema",
        include_str!("schemas/PointCloud.json").as_bytes(),
    )?;
    w.add_channel(schema, TOPIC_FEM_NODES, "json", &BTreeMap::new())
}

/// Write the FE nodes and stresses of this snapshot (nothing for a pure-DEM scene).
pub fn write<W: Write + Seek>(
    w: &mut mcap::Writer<W>,
    sequence: &mut u32,
    sim: &Simulation,
) -> Result<(), mcap::McapError> {
    let (Some(nodes), Some(stress)) = (fem_nodes_json(sim), fem_stress_json(sim)) else {
        return Ok(());
    };
    for (ch, data) in [(channel(w)?, nodes), (stress_channel(w)?, stress)] {
        *sequence = sequence.wrapping_add(1);
        let h = MessageHeader {
            channel_id: ch,
            sequence: *sequence,
            log_time: (sim.time_s * 1e9).round() as u64,
            publish_time: sim.step,
        };
        w.write_to_known_channel(&h, &data)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rockcut_engine::coupling::{Hybrid, Method, Overlap};
    use rockcut_engine::fem::{Elastic, FemModel, TetMesh};
    use rockcut_engine::particles::{Particles, Vec3};
    use rockcut_engine::Settings;

    #[test]
    fn fem_nodes_only_for_hybrid_scenes_with_every_node() {
        let settings = Settings {
            dt: 1e-7,
            gravity: Vec3::zeros(),
            local_damping: 0.0,
            skin: 1e-4,
            energy_interval: 100,
            energy_error_limit: 1.0,
            max_speed: 1e3,
            domain: None,
        };
        let mut sim = Simulation::new(Particles::default(), None, None, Vec::new(), settings);
        assert!(fem_nodes_json(&sim).is_none());
        let mesh = TetMesh::box_mesh(Vec3::zeros(), Vec3::new(0.02, 0.01, 0.01), [2, 1, 1]);
        let mat = Elastic {
            young_modulus_pa: 5e10,
            poisson_ratio: 0.25,
            density_kg_m3: 2500.0,
        };
        let mut fem = FemModel::new(mesh, mat, false).unwrap();
        fem.u[3] = Vec3::new(1e-6, 0.0, 0.0);
        let overlap = Overlap {
            core_min: Vec3::repeat(1.0),
            core_max: Vec3::repeat(2.0),
            width_m: 0.01,
        };
        let h = Hybrid::new(fem, &sim.particles, overlap, Method::Lagrange).unwrap();
        let n = h.fem.nodes();
        sim.hybrid = Some(Box::new(h));
        let v: serde_json::Value = serde_json::from_slice(&fem_nodes_json(&sim).unwrap()).unwrap();
        let data = base64::engine::general_purpose::STANDARD
            .decode(v["data"].as_str().unwrap())
            .unwrap();
        assert_eq!(data.len(), n * STRIDE);
        let f = |k: usize| f32::from_le_bytes(data[k * 4..k * 4 + 4].try_into().unwrap());
        // Node 3: ux and |u| carry the displacement.
        assert_eq!(f(3 * 7 + 3), 1e-6f32);
        assert_eq!(f(3 * 7 + 6), 1e-6f32);
    }
}
