//! Archard wear of a tool surface: each triangle accumulates worn volume
//! dV = A · K · F_n · v_slip · dt / H (A the wear-acceleration factor), and the
//! surface recedes: every vertex moves inward along its normal by the mean worn
//! depth of the triangles around it, so shape and forces change as wear grows.
use crate::mesh::TriMesh;
use crate::particles::Vec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wear {
    /// Dimensionless Archard coefficient K.
    pub wear_constant: f64,
    pub hardness_pa: f64,
    pub acceleration: f64,
    /// Worn volume per triangle, m³.
    pub volume_m3: Vec<f64>,
    /// Worn depth already applied to each vertex, m.
    pub applied_depth_m: Vec<f64>,
    /// Sliding distance summed over all contacts, m (for reports).
    pub sliding_m: f64,
}

impl Wear {
    pub fn new(mesh: &TriMesh, wear_constant: f64, hardness_pa: f64, acceleration: f64) -> Wear {
        Wear {
            wear_constant,
            hardness_pa,
            acceleration,
            volume_m3: vec![0.0; mesh.triangles.len()],
            applied_depth_m: vec![0.0; mesh.vertices.len()],
            sliding_m: 0.0,
        }
    }

    /// Book one contact on triangle `t`: normal force N, slip speed m/s, over dt.
    #[inline]
    pub fn add(&mut self, t: usize, normal_force_n: f64, slip_m_s: f64, dt: f64) {
        self.volume_m3[t] +=
            self.acceleration * self.wear_constant * normal_force_n * slip_m_s * dt
                / self.hardness_pa;
        self.sliding_m += slip_m_s * dt;
    }

    pub fn total_volume_m3(&self) -> f64 {
        self.volume_m3.iter().sum()
    }

    /// Worn depth of each triangle, m.
    pub fn triangle_depth(&self, mesh: &TriMesh) -> Vec<f64> {
        (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.triangles[t].map(|v| mesh.vertices[v as usize]);
                let area = 0.5 * (b - a).cross(&(c - a)).norm();
                if area > 0.0 {
                    self.volume_m3[t] / area
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// Worn depth at each vertex: mean over its triangles, area-weighted, m.
    pub fn vertex_depth(&self, mesh: &TriMesh) -> Vec<f64> {
        let mut vol = vec![0.0; mesh.vertices.len()];
        let mut area = vec![0.0; mesh.vertices.len()];
        for (t, tri) in mesh.triangles.iter().enumerate() {
            let [a, b, c] = tri.map(|v| mesh.vertices[v as usize]);
            let at = 0.5 * (b - a).cross(&(c - a)).norm();
            for &v in tri {
                vol[v as usize] += self.volume_m3[t] / 3.0;
                area[v as usize] += at / 3.0;
            }
        }
        vol.iter()
            .zip(&area)
            .map(|(v, a)| if *a > 0.0 { v / a } else { 0.0 })
            .collect()
    }

    /// Move the surface inward by the depth worn since the last call; returns
    /// the largest distance a vertex moved, m (no point of the surface moved more).
    pub fn recede(&mut self, mesh: &mut TriMesh) -> f64 {
        let depth = self.vertex_depth(mesh);
        let mut normals = vec![Vec3::zeros(); mesh.vertices.len()];
        for tri in &mesh.triangles {
            let [a, b, c] = tri.map(|v| mesh.vertices[v as usize]);
            let n = (b - a).cross(&(c - a)); // area-weighted
            for &v in tri {
                normals[v as usize] += n;
            }
        }
        let mut moved: f64 = 0.0;
        for (v, n) in normals.iter().enumerate() {
            let d = depth[v] - self.applied_depth_m[v];
            let len = n.norm();
            if d > 0.0 && len > 0.0 {
                mesh.vertices[v] -= n / len * d;
                self.applied_depth_m[v] = depth[v];
                moved = moved.max(d);
            }
        }
        moved
    }
}
