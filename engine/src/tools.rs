//! Rigid tools: triangle meshes with a prescribed motion, in contact with spheres.
//!
//! The mesh is stored in the tool frame; the tool's origin is its reference point
//! for moments. Each sphere–triangle candidate (found with the particle grid and a
//! skin) is tested against its closest point: face, edge or vertex. A sphere that
//! touches several triangles through one shared edge or vertex gets that contact
//! once: coincident closest points are merged, and an edge/vertex point lying in
//! the plane of a triangle that gives a face contact is dropped.
use crate::contact_law::{ContactGeometry, ContactLaw};
use crate::geometry::{closest_point_on_triangle, point_aabb_dist2, Feature};
use crate::mesh::TriMesh;
use crate::neighbors::CellGrid;
use crate::particles::{Particles, Vec3};
use nalgebra::UnitQuaternion;
use rockcut_proto::ContactModel;

#[derive(Clone, Debug)]
pub struct Tool {
    pub name: String,
    /// Surface in the tool frame, m.
    pub mesh: TriMesh,
    normals: Vec<Vec3>,
    /// Largest distance of a vertex from the tool origin, m.
    reach: f64,
    pub position: Vec3,
    pub rotation: UnitQuaternion<f64>,
    /// Prescribed translation velocity, m/s, and angular velocity about the origin, rad/s (global).
    pub velocity: Vec3,
    pub angular_velocity: Vec3,
    pub law: ContactLaw,
    /// Sphere–triangle candidates (particle, triangle), sorted.
    pub candidates: Vec<(u32, u32)>,
    /// Tangential force history on the particle, per candidate, N.
    pub ft: Vec<Vec3>,
    /// Load the rock puts on the tool this step: force N, moment about the origin N·m.
    pub force: Vec3,
    pub torque: Vec3,
    /// The scene's own axes for reporting this tool's loads.
    pub frame: Option<NaturalFrame>,
    /// Particles touching this tool with no intact bond are removed (the TBM shield rule).
    pub absorbs: bool,
    /// Particles in contact this step (kept only when `absorbs`).
    pub touching: Vec<u32>,
    pub wear: Option<crate::wear::Wear>,
}

/// Named unit axes in global coordinates (e.g. rolling, side, normal).
#[derive(Clone, Debug, PartialEq)]
pub struct NaturalFrame {
    pub axes: [String; 3],
    pub basis: [Vec3; 3],
}

impl NaturalFrame {
    pub fn resolve(&self, v: &Vec3) -> Vec3 {
        Vec3::new(
            self.basis[0].dot(v),
            self.basis[1].dot(v),
            self.basis[2].dot(v),
        )
    }
}

/// Energy terms of one tool pass, J.
#[derive(Clone, Copy, Debug, Default)]
pub struct ToolSums {
    pub work_j: f64,
    pub strain_j: f64,
    pub friction_j: f64,
    pub damping_j: f64,
}

impl Tool {
    pub fn new(
        name: String,
        mesh: TriMesh,
        position: Vec3,
        rotation: UnitQuaternion<f64>,
        law: ContactLaw,
    ) -> Tool {
        let normals = (0..mesh.triangles.len()).map(|t| mesh.normal(t)).collect();
        let reach = mesh.vertices.iter().map(|v| v.norm()).fold(0.0, f64::max);
        Tool {
            name,
            mesh,
            normals,
            reach,
            position,
            rotation,
            velocity: Vec3::zeros(),
            angular_velocity: Vec3::zeros(),
            law,
            candidates: Vec::new(),
            ft: Vec::new(),
            force: Vec3::zeros(),
            torque: Vec3::zeros(),
            frame: None,
            absorbs: false,
            touching: Vec::new(),
            wear: None,
        }
    }

    /// Recompute the cached normals and reach after the mesh changed (wear).
    pub fn mesh_changed(&mut self) {
        self.normals = (0..self.mesh.triangles.len())
            .map(|t| self.mesh.normal(t))
            .collect();
        self.reach = self
            .mesh
            .vertices
            .iter()
            .map(|v| v.norm())
            .fold(0.0, f64::max);
    }

    /// Upper bound of how far any point of the surface moves in one step, m.
    pub fn max_step_motion(&self, dt: f64) -> f64 {
        (self.velocity.norm() + self.angular_velocity.norm() * self.reach) * dt
    }

    /// Advance the prescribed motion by dt.
    pub fn advance(&mut self, dt: f64) {
        self.position += self.velocity * dt;
        let spin = UnitQuaternion::from_scaled_axis(self.angular_velocity * dt);
        self.rotation = spin * self.rotation;
    }

    fn world_triangle_aabb(&self, t: usize) -> (Vec3, Vec3) {
        let tri = self.mesh.triangles[t];
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for &v in &tri {
            let w = self.rotation * self.mesh.vertices[v as usize] + self.position;
            lo = lo.inf(&w);
            hi = hi.sup(&w);
        }
        (lo, hi)
    }

    /// Rebuild the candidate list: every (particle, triangle) whose distance is
    /// below r + skin. History of persisting candidates is kept.
    pub fn rebuild(&mut self, p: &Particles, grid: &CellGrid, skin: f64) {
        let r_max = p.max_radius();
        let mut found = Vec::new();
        for t in 0..self.mesh.triangles.len() {
            let (lo, hi) = self.world_triangle_aabb(t);
            let pad = Vec3::repeat(r_max + skin);
            grid.for_each_in_box(&(lo - pad), &(hi + pad), |j| {
                let r = p.radius[j as usize] + skin;
                if point_aabb_dist2(&p.pos[j as usize], &lo, &hi) < r * r {
                    found.push((j, t as u32));
                }
            });
        }
        found.sort_unstable();
        let mut ft = Vec::with_capacity(found.len());
        let mut k = 0;
        for c in &found {
            while k < self.candidates.len() && self.candidates[k] < *c {
                k += 1;
            }
            ft.push(if k < self.candidates.len() && self.candidates[k] == *c {
                self.ft[k]
            } else {
                Vec3::zeros()
            });
        }
        self.candidates = found;
        self.ft = ft;
    }

    /// Contact forces of this step. Adds the particles' forces and moments to
    /// `p.force` / `p.torque`, sets the tool's resultant, returns the energy terms.
    pub fn compute(&mut self, p: &mut Particles, dt: f64) -> ToolSums {
        let mut sums = ToolSums::default();
        self.force = Vec3::zeros();
        self.torque = Vec3::zeros();
        self.touching.clear();
        let inv = self.rotation.inverse();
        let mut start = 0;
        // Accepted contacts of the current particle: (closest point, feature, triangle).
        let mut accepted: Vec<(Vec3, Feature, u32)> = Vec::with_capacity(8);
        let mut hits: Vec<Option<(Vec3, Feature)>> = Vec::with_capacity(16);
        while start < self.candidates.len() {
            let i = self.candidates[start].0 as usize;
            let mut end = start;
            while end < self.candidates.len() && self.candidates[end].0 as usize == i {
                end += 1;
            }
            if !p.is_active(i) {
                self.ft[start..end].fill(Vec3::zeros());
                start = end;
                continue;
            }
            let r = p.radius[i];
            let xb = inv * (p.pos[i] - self.position);
            accepted.clear();
            let group = end - start;
            hits.clear();
            hits.resize(group, None);
            for k in 0..group {
                let t = self.candidates[start + k].1 as usize;
                let tri = self.mesh.triangles[t];
                let v = |q: usize| &self.mesh.vertices[tri[q] as usize];
                let (c, f) = closest_point_on_triangle(&xb, v(0), v(1), v(2));
                if (xb - c).norm_squared() < r * r {
                    hits[k] = Some((c, f));
                }
            }
            // A face seen from behind belongs to the far side of a thin part (the
            // other flank of a disc rim) when the sphere also touches something
            // from the front: drop it then. With nothing else the centre is inside
            // the tool, and the behind faces push it out along their normals.
            let behind = |k: usize, hit: &(Vec3, Feature)| {
                let t = self.candidates[start + k].1 as usize;
                hit.1 == Feature::Face && (xb - hit.0).dot(&self.normals[t]) <= 0.0
            };
            let front = (0..group).any(|k| hits[k].is_some_and(|h| !behind(k, &h)));
            if front {
                for k in 0..group {
                    if hits[k].is_some_and(|h| behind(k, &h)) {
                        hits[k] = None;
                    }
                }
            }
            // Faces first, then edges/vertices not already represented.
            for pass_faces in [true, false] {
                for k in 0..group {
                    let Some((c, f)) = hits[k] else { continue };
                    if (f == Feature::Face) != pass_faces {
                        continue;
                    }
                    let t = self.candidates[start + k].1;
                    let tol = 1e-9 * r;
                    let duplicate = accepted.iter().any(|(c2, f2, t2)| {
                        (c - c2).norm_squared() < tol * tol
                            || (*f2 == Feature::Face && f != Feature::Face && {
                                let a = self.mesh.vertices
                                    [self.mesh.triangles[*t2 as usize][0] as usize];
                                (c - a).dot(&self.normals[*t2 as usize]).abs() < tol
                            })
                    });
                    if !duplicate {
                        accepted.push((c, f, t));
                    }
                }
            }
            for k in 0..group {
                let t = self.candidates[start + k].1;
                let Some(&(c, f, _)) = accepted.iter().find(|a| a.2 == t) else {
                    let r_eff = if self.law.model == ContactModel::Linear {
                        0.5 * r
                    } else {
                        r
                    };
                    sums.friction_j += self
                        .law
                        .released_tangential_energy(&self.ft[start + k], r_eff);
                    self.ft[start + k] = Vec3::zeros();
                    continue;
                };
                let d = xb - c;
                let dist = d.norm();
                // Normal from the particle towards the tool, world frame.
                let nb = if f == Feature::Face || dist < 1e-12 * r {
                    self.normals[t as usize]
                } else {
                    d / dist
                };
                let n = -(self.rotation * nb);
                let cw = self.rotation * c + self.position;
                let v_tool = self.velocity + self.angular_velocity.cross(&(cw - self.position));
                let v_part = p.vel[i] + p.omega[i].cross(&(n * r));
                let overlap = if f == Feature::Face {
                    r - d.dot(&nb)
                } else {
                    r - dist
                };
                let r_eff = match self.law.model {
                    ContactModel::Linear => 0.5 * r, // kn = modulus · r
                    ContactModel::HertzMindlin => r, // sphere on a rigid half-space
                };
                let g = ContactGeometry {
                    n,
                    overlap,
                    r_eff,
                    m_eff: p.mass[i],
                    vrel: v_tool - v_part,
                };
                let out = self.law.apply(&g, &mut self.ft[start + k], dt);
                if let Some(w) = &mut self.wear {
                    // Archard: the normal load times the slip speed of this contact.
                    let vrel = v_tool - v_part;
                    let slip = (vrel - n * n.dot(&vrel)).norm();
                    w.add(t as usize, (-out.force.dot(&n)).max(0.0), slip, dt);
                }
                if self.absorbs && self.touching.last() != Some(&(i as u32)) {
                    self.touching.push(i as u32);
                }
                p.force[i] += out.force;
                p.torque[i] += (n * r).cross(&out.force);
                self.force -= out.force;
                self.torque -= (cw - self.position).cross(&out.force);
                sums.work_j += out.force.dot(&v_tool) * dt;
                sums.strain_j += out.strain_j;
                sums.friction_j += out.friction_j;
                sums.damping_j += out.damping_j;
            }
            start = end;
        }
        sums
    }

    /// Let go of particle i (it was removed): its contact histories are dropped.
    pub fn release_particle(&mut self, i: u32) {
        let from = self.candidates.partition_point(|c| c.0 < i);
        let to = self.candidates.partition_point(|c| c.0 <= i);
        self.ft[from..to].fill(Vec3::zeros());
    }

    /// World coordinates of the mesh vertices at the current pose.
    pub fn world_vertices(&self) -> Vec<Vec3> {
        self.mesh
            .vertices
            .iter()
            .map(|v| self.rotation * v + self.position)
            .collect()
    }
}
