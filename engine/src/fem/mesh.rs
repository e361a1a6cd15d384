//! Tetrahedral meshes: node coordinates (m), linear tetrahedra, tagged boundary
//! faces. Structured generation for a box (hexahedral cells split into six
//! tetrahedra, Kuhn's split, conforming across cells) and a cylinder (optionally
//! with a bore); Gmsh 4.1 import lives in [`super::gmsh`].
use crate::particles::Vec3;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// A triangle on the boundary, nodes ordered so that the normal points outward.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BoundaryFace {
    pub nodes: [u32; 3],
    /// Boundary tag: box faces 0..6 = x−, x+, y−, y+, z−, z+; cylinder 0 = mantle,
    /// 1 = bore, 4 = base (z = 0), 5 = top; Gmsh: the physical group number.
    pub tag: u32,
}

/// Box face tags.
pub const X_MIN: u32 = 0;
pub const X_MAX: u32 = 1;
pub const Y_MIN: u32 = 2;
pub const Y_MAX: u32 = 3;
pub const Z_MIN: u32 = 4;
pub const Z_MAX: u32 = 5;
/// Cylinder tags.
pub const MANTLE: u32 = 0;
pub const BORE: u32 = 1;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TetMesh {
    /// Reference node coordinates, m.
    pub nodes: Vec<Vec3>,
    /// Node indices of each tetrahedron (positive orientation: det > 0).
    pub tets: Vec<[u32; 4]>,
    pub faces: Vec<BoundaryFace>,
}

/// The six tetrahedra of Kuhn's split of the unit cube, as corner indices
/// (bit 0 = +x, bit 1 = +y, bit 2 = +z); every tet contains the diagonal 0–7,
/// so neighbouring cells split their shared face the same way.
const KUHN: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

fn signed_volume(a: &Vec3, b: &Vec3, c: &Vec3, d: &Vec3) -> f64 {
    (b - a).cross(&(c - a)).dot(&(d - a)) / 6.0
}

impl TetMesh {
    /// Box [min, max] of n[0] × n[1] × n[2] cells, each split into six tets.
    pub fn box_mesh(min: Vec3, max: Vec3, n: [usize; 3]) -> TetMesh {
        Self::box_mesh_where(min, max, n, |_| true)
    }

    /// As [`box_mesh`](Self::box_mesh), keeping only the cells whose centre passes
    /// `keep` (unused nodes are dropped). Faces are tagged by the box side they lie
    /// on; interior faces exposed by dropped cells get the tag 6.
    pub fn box_mesh_where(
        min: Vec3,
        max: Vec3,
        n: [usize; 3],
        keep: impl Fn(&Vec3) -> bool,
    ) -> TetMesh {
        let lines = |k: usize| -> Vec<f64> {
            (0..=n[k])
                .map(|i| min[k] + (max[k] - min[k]) * i as f64 / n[k] as f64)
                .collect()
        };
        Self::grid_mesh_where([&lines(0), &lines(1), &lines(2)], keep)
    }

    /// A tensor-product grid with the given (ascending) coordinate lines per axis,
    /// m — graded meshes, coarse where nothing happens — keeping the cells whose
    /// centre passes `keep`. Tags as for [`box_mesh_where`](Self::box_mesh_where).
    pub fn grid_mesh_where(lines: [&[f64]; 3], keep: impl Fn(&Vec3) -> bool) -> TetMesh {
        let n = lines.map(|l| l.len() - 1);
        let min = Vec3::new(lines[0][0], lines[1][0], lines[2][0]);
        let max = Vec3::new(lines[0][n[0]], lines[1][n[1]], lines[2][n[2]]);
        let id = |i: usize, j: usize, k: usize| (i + (n[0] + 1) * (j + (n[1] + 1) * k)) as u32;
        let mut nodes = Vec::with_capacity((n[0] + 1) * (n[1] + 1) * (n[2] + 1));
        for k in 0..=n[2] {
            for j in 0..=n[1] {
                for i in 0..=n[0] {
                    nodes.push(Vec3::new(lines[0][i], lines[1][j], lines[2][k]));
                }
            }
        }
        let mut tets = Vec::new();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let centre = Vec3::new(
                        0.5 * (lines[0][i] + lines[0][i + 1]),
                        0.5 * (lines[1][j] + lines[1][j + 1]),
                        0.5 * (lines[2][k] + lines[2][k + 1]),
                    );
                    if !keep(&centre) {
                        continue;
                    }
                    let corner = |c: usize| id(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                    for t in KUHN {
                        tets.push([corner(t[0]), corner(t[1]), corner(t[2]), corner(t[3])]);
                    }
                }
            }
        }
        let mut mesh = TetMesh {
            nodes,
            tets,
            faces: Vec::new(),
        };
        mesh.orient();
        mesh.compact();
        let tol = 1e-9 * (max - min).norm();
        mesh.faces = mesh
            .exterior_faces()
            .into_iter()
            .map(|f| {
                let c = (mesh.nodes[f[0] as usize]
                    + mesh.nodes[f[1] as usize]
                    + mesh.nodes[f[2] as usize])
                    / 3.0;
                let tag = if (c.x - min.x).abs() < tol {
                    X_MIN
                } else if (c.x - max.x).abs() < tol {
                    X_MAX
                } else if (c.y - min.y).abs() < tol {
                    Y_MIN
                } else if (c.y - max.y).abs() < tol {
                    Y_MAX
                } else if (c.z - min.z).abs() < tol {
                    Z_MIN
                } else if (c.z - max.z).abs() < tol {
                    Z_MAX
                } else {
                    6
                };
                BoundaryFace { nodes: f, tag }
            })
            .collect();
        mesh
    }

    /// Cylinder about +z from z = 0 to `length`, outer radius `radius`, optional
    /// bore of radius `bore` (0 = solid). `n_radial` cells across the wall (or the
    /// radius), `n_around` around, `n_axial` along. A solid cylinder maps a square
    /// grid of 2·n_radial cells onto the disc (elliptic grid map; `n_around` is
    /// then unused), a bored one uses a polar grid.
    pub fn cylinder(
        radius: f64,
        bore: f64,
        length: f64,
        n_radial: usize,
        n_around: usize,
        n_axial: usize,
    ) -> TetMesh {
        let mut mesh;
        if bore > 0.0 {
            // Polar grid: unit box (r, θ, z), θ periodic via node merging.
            let n = [n_radial, n_around, n_axial];
            mesh = Self::box_mesh(Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0), n);
            for x in &mut mesh.nodes {
                let r = bore + (radius - bore) * x.x;
                let th = 2.0 * std::f64::consts::PI * x.y;
                *x = Vec3::new(r * th.cos(), r * th.sin(), length * x.z);
            }
        } else {
            let m = 2 * n_radial.max(1);
            mesh = Self::box_mesh(
                Vec3::new(-1.0, -1.0, 0.0),
                Vec3::new(1.0, 1.0, 1.0),
                [m, m, n_axial],
            );
            for x in &mut mesh.nodes {
                let (u, v) = (x.x, x.y);
                let px = u * (1.0 - 0.5 * v * v).sqrt();
                let py = v * (1.0 - 0.5 * u * u).sqrt();
                *x = Vec3::new(radius * px, radius * py, length * x.z);
            }
        }
        mesh.merge_coincident(1e-9 * radius);
        mesh.orient();
        mesh.compact();
        let tol = 1e-6 * radius;
        mesh.faces = mesh
            .exterior_faces()
            .into_iter()
            .map(|f| {
                let c = (mesh.nodes[f[0] as usize]
                    + mesh.nodes[f[1] as usize]
                    + mesh.nodes[f[2] as usize])
                    / 3.0;
                let tag = if c.z.abs() < tol {
                    Z_MIN
                } else if (c.z - length).abs() < tol {
                    Z_MAX
                } else if bore > 0.0 && c.xy().norm() < 0.5 * (bore + radius) {
                    BORE
                } else {
                    MANTLE
                };
                BoundaryFace { nodes: f, tag }
            })
            .collect();
        mesh
    }

    /// Merge nodes closer than `tol` (the seam of a polar grid).
    fn merge_coincident(&mut self, tol: f64) {
        let key = |x: &Vec3| {
            (
                (x.x / tol).round() as i64,
                (x.y / tol).round() as i64,
                (x.z / tol).round() as i64,
            )
        };
        let mut seen: HashMap<(i64, i64, i64), u32> = HashMap::new();
        let mut map = vec![0u32; self.nodes.len()];
        for (i, x) in self.nodes.iter().enumerate() {
            map[i] = *seen.entry(key(x)).or_insert(i as u32);
        }
        for t in &mut self.tets {
            for a in t.iter_mut() {
                *a = map[*a as usize];
            }
        }
        // Degenerate tets (a polar grid's axis) cannot occur: bore > 0.
        self.tets.retain(|t| {
            t[0] != t[1]
                && t[0] != t[2]
                && t[0] != t[3]
                && t[1] != t[2]
                && t[1] != t[3]
                && t[2] != t[3]
        });
    }

    /// Make every tet positively oriented (swap two nodes where det < 0).
    pub fn orient(&mut self) {
        for t in &mut self.tets {
            let x = |a: u32| self.nodes[a as usize];
            if signed_volume(&x(t[0]), &x(t[1]), &x(t[2]), &x(t[3])) < 0.0 {
                t.swap(2, 3);
            }
        }
    }

    /// Drop nodes no tet uses, renumbering in ascending order.
    pub fn compact(&mut self) {
        let mut used = vec![u32::MAX; self.nodes.len()];
        for t in &self.tets {
            for &a in t {
                used[a as usize] = 0;
            }
        }
        let mut next = 0u32;
        let mut nodes = Vec::new();
        for (i, u) in used.iter_mut().enumerate() {
            if *u == 0 {
                *u = next;
                next += 1;
                nodes.push(self.nodes[i]);
            }
        }
        for t in &mut self.tets {
            for a in t.iter_mut() {
                *a = used[*a as usize];
            }
        }
        for f in &mut self.faces {
            for a in f.nodes.iter_mut() {
                *a = used[*a as usize];
            }
        }
        self.nodes = nodes;
    }

    /// Faces that belong to exactly one tet, ordered with outward normals, in a
    /// deterministic order (by tet, then local face).
    pub fn exterior_faces(&self) -> Vec<[u32; 3]> {
        let mut count: HashMap<[u32; 3], u32> = HashMap::new();
        let local = [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]];
        for t in &self.tets {
            for l in local {
                let mut f = [t[l[0]], t[l[1]], t[l[2]]];
                f.sort_unstable();
                *count.entry(f).or_default() += 1;
            }
        }
        let mut out = Vec::new();
        for t in &self.tets {
            for l in local {
                let f = [t[l[0]], t[l[1]], t[l[2]]];
                let mut s = f;
                s.sort_unstable();
                if count[&s] == 1 {
                    out.push(f);
                }
            }
        }
        out
    }

    /// Outward area vector of a face (normal × area), m².
    pub fn face_area_vector(&self, f: &[u32; 3]) -> Vec3 {
        let x = |a: u32| self.nodes[a as usize];
        0.5 * (x(f[1]) - x(f[0])).cross(&(x(f[2]) - x(f[0])))
    }

    /// Nodes on faces with tag `tag`, ascending, without repeats.
    pub fn nodes_tagged(&self, tag: u32) -> Vec<u32> {
        let mut v: Vec<u32> = self
            .faces
            .iter()
            .filter(|f| f.tag == tag)
            .flat_map(|f| f.nodes)
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    pub fn tet_volume(&self, t: usize) -> f64 {
        let [a, b, c, d] = self.tets[t].map(|i| self.nodes[i as usize]);
        signed_volume(&a, &b, &c, &d)
    }

    pub fn tet_centroid(&self, t: usize) -> Vec3 {
        self.tets[t]
            .iter()
            .map(|&i| self.nodes[i as usize])
            .sum::<Vec3>()
            / 4.0
    }
}

/// Finds the tetrahedron that holds a point, with its barycentric coordinates,
/// through a uniform grid of tet bounding boxes.
pub struct PointLocator<'a> {
    mesh: &'a TetMesh,
    lo: Vec3,
    cell: f64,
    dims: [usize; 3],
    cells: Vec<Vec<u32>>,
}

impl<'a> PointLocator<'a> {
    pub fn new(mesh: &'a TetMesh) -> PointLocator<'a> {
        let (mut lo, mut hi) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
        for x in &mesh.nodes {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        let n = mesh.tets.len().max(1) as f64;
        let ext = (hi - lo).map(|e| e.max(1e-12));
        let cell = (ext.x * ext.y * ext.z / n).cbrt() * 1.5;
        let dims = [0, 1, 2].map(|k| ((ext[k] / cell).ceil() as usize).max(1));
        let mut cells = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        let idx = |x: &Vec3, k: usize| {
            (((x[k] - lo[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1)
        };
        for (t, tet) in mesh.tets.iter().enumerate() {
            let (mut a, mut b) = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
            for &i in tet {
                a = a.inf(&mesh.nodes[i as usize]);
                b = b.sup(&mesh.nodes[i as usize]);
            }
            for k in idx(&a, 2)..=idx(&b, 2) {
                for j in idx(&a, 1)..=idx(&b, 1) {
                    for i in idx(&a, 0)..=idx(&b, 0) {
                        cells[i + dims[0] * (j + dims[1] * k)].push(t as u32);
                    }
                }
            }
        }
        PointLocator {
            mesh,
            lo,
            cell,
            dims,
            cells,
        }
    }

    /// The tet containing `x` (within a relative tolerance) and its barycentric
    /// coordinates; the first in tet order if `x` lies on a shared face.
    pub fn locate(&self, x: &Vec3) -> Option<(u32, [f64; 4])> {
        let mut c = [0usize; 3];
        for k in 0..3 {
            let f = ((x[k] - self.lo[k]) / self.cell).floor();
            if f < -1.0 || f > self.dims[k] as f64 {
                return None;
            }
            c[k] = (f.max(0.0) as usize).min(self.dims[k] - 1);
        }
        let mut best: Option<(u32, [f64; 4], f64)> = None;
        for &t in &self.cells[c[0] + self.dims[0] * (c[1] + self.dims[1] * c[2])] {
            let n = barycentric(self.mesh, t as usize, x);
            let worst = n.iter().cloned().fold(f64::INFINITY, f64::min);
            if best.as_ref().is_none_or(|b| worst > b.2) {
                best = Some((t, n, worst));
            }
        }
        match best {
            Some((t, n, w)) if w > -1e-9 => Some((t, n)),
            _ => None,
        }
    }
}

/// Barycentric coordinates (the linear shape functions) of `x` in tet `t`.
pub fn barycentric(mesh: &TetMesh, t: usize, x: &Vec3) -> [f64; 4] {
    let [a, b, c, d] = mesh.tets[t].map(|i| mesh.nodes[i as usize]);
    let v = signed_volume(&a, &b, &c, &d);
    let n1 = signed_volume(&a, x, &c, &d) / v;
    let n2 = signed_volume(&a, &b, x, &d) / v;
    let n3 = signed_volume(&a, &b, &c, x) / v;
    [1.0 - n1 - n2 - n3, n1, n2, n3]
}
