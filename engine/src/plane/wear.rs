//! Archard wear of a polyline tool, as [`crate::wear`] does for a mesh: each
//! segment accumulates worn volume dV = A · K · F_n · v_slip · dt / H (A the
//! wear-acceleration factor; F_n the force on the tool's thickness t, so V is
//! a volume over t); its worn depth is V / (L t), L its length. On recession
//! every vertex moves inward along its normal (the length-weighted mean of its
//! two segments' outward normals) by the depth its share of the volume worn
//! since the last recession makes over its share of the length (half of each
//! segment's), so a recession without new wear moves nothing.
use super::Vec2;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneWear {
    /// Dimensionless Archard coefficient K.
    pub wear_constant: f64,
    pub hardness_pa: f64,
    pub acceleration: f64,
    /// Tool thickness (the discs'), m.
    pub thickness_m: f64,
    /// Worn volume per segment (segment k joins vertices k and k + 1), m³.
    pub volume_m3: Vec<f64>,
    /// Worn volume already applied at each vertex (half of each of its segments'), m³.
    pub applied_volume_m3: Vec<f64>,
    /// Sliding distance summed over all contacts, m.
    pub sliding_m: f64,
}

impl PlaneWear {
    /// No wear yet on a closed outline of `vertices` vertices (as many segments).
    pub fn new(spec: &rockcut_proto::WearSpec, vertices: usize, thickness_m: f64) -> PlaneWear {
        PlaneWear {
            wear_constant: spec.wear_constant,
            hardness_pa: spec.hardness_pa,
            acceleration: spec.acceleration,
            thickness_m,
            volume_m3: vec![0.0; vertices],
            applied_volume_m3: vec![0.0; vertices],
            sliding_m: 0.0,
        }
    }

    /// Book one contact on segment `k`: normal force N, slip speed m/s, over dt.
    #[inline]
    pub fn add(&mut self, k: usize, normal_force_n: f64, slip_m_s: f64, dt: f64) {
        self.volume_m3[k] +=
            self.acceleration * self.wear_constant * normal_force_n * slip_m_s * dt
                / self.hardness_pa;
        self.sliding_m += slip_m_s * dt;
    }

    pub fn total_volume_m3(&self) -> f64 {
        self.volume_m3.iter().sum()
    }

    /// Move the closed outline (tool frame) inward by the depth worn since the
    /// last call.
    pub fn recede(&mut self, outline: &mut [Vec2]) {
        let m = outline.len();
        // Signed area > 0: counter-clockwise in (x, z), outward normal (dz, −dx).
        let twice_area: f64 = (0..m)
            .map(|k| {
                let (a, b) = (outline[k], outline[(k + 1) % m]);
                a.x * b.y - b.x * a.y
            })
            .sum();
        let orient = if twice_area >= 0.0 { 1.0 } else { -1.0 };
        let (mut vol, mut len) = (vec![0.0; m], vec![0.0; m]);
        let mut normal = vec![Vec2::zeros(); m];
        for k in 0..m {
            let (v0, v1) = (k, (k + 1) % m);
            let d = outline[v1] - outline[v0];
            let l = d.norm();
            // Length-weighted outward normal of segment k.
            let n = Vec2::new(d.y, -d.x) * orient;
            for v in [v0, v1] {
                vol[v] += 0.5 * self.volume_m3[k];
                len[v] += 0.5 * l;
                normal[v] += n;
            }
        }
        for v in 0..m {
            let (new, n) = (vol[v] - self.applied_volume_m3[v], normal[v].norm());
            if new > 0.0 && len[v] > 0.0 && n > 0.0 {
                outline[v] -= normal[v] / n * (new / (len[v] * self.thickness_m));
                self.applied_volume_m3[v] = vol[v];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> rockcut_proto::WearSpec {
        rockcut_proto::WearSpec {
            wear_constant: 1e-3,
            hardness_pa: 1e9,
            acceleration: 1.0,
        }
    }

    /// A square worn on its bottom edge only: its two bottom vertices recede
    /// by half the edge's depth each way they are shared (mean over their two
    /// segments), along the mean normal of the bottom and the side.
    #[test]
    fn a_worn_edge_recedes_by_its_archard_depth() {
        let mut square = vec![
            Vec2::new(-1.0, -1.0),
            Vec2::new(1.0, -1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(-1.0, 1.0),
        ];
        let mut w = PlaneWear::new(&spec(), 4, 0.5);
        // N = 1e6 N sliding 1 m/s for 1 s: V = 1e-3 · 1e6 · 1 / 1e9 = 1e-6 m³.
        w.add(0, 1e6, 1.0, 1.0);
        assert!((w.total_volume_m3() - 1e-6).abs() < 1e-18);
        w.recede(&mut square);
        // Vertex 0: volume ½ V over length ½ (2 + 2) = 2 m, thickness 0.5 m.
        let depth = 0.5e-6 / (2.0 * 0.5);
        let along = depth / 2f64.sqrt();
        assert!((square[0] - Vec2::new(-1.0 + along, -1.0 + along)).norm() < 1e-15);
        assert!((square[1] - Vec2::new(1.0 - along, -1.0 + along)).norm() < 1e-15);
        assert_eq!(square[2], Vec2::new(1.0, 1.0));
        // A second recession with no new wear moves nothing.
        let before = square.clone();
        w.recede(&mut square);
        assert_eq!(square, before);
    }
}
