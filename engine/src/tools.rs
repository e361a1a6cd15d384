//! Rigid tools: triangle meshes with a prescribed motion, in contact with spheres.
//!
//! The mesh is stored in the tool frame; the tool's origin is its reference point
//! for moments. Each sphere–triangle candidate (found with the particle grid and a
//! skin) is tested against its closest point: face, edge or vertex. A sphere that
//! touches several triangles through one shared edge or vertex gets that contact
//! once: coincident closest points are merged, and an edge/vertex point lying in
//! the plane of a triangle that gives a face contact is dropped.
use crate::contact_law::{ContactGeometry, ContactLaw};
use crate::geometry::{closest_point_on_triangle, point_aabb_dist2, Feature, TriangleBounds};
use crate::mesh::TriMesh;
use crate::neighbors::CellGrid;
use crate::particles::{Motion, Particles, Vec3};
use nalgebra::UnitQuaternion;
use rockcut_proto::ContactModel;

#[derive(Clone, Debug)]
pub struct Tool {
    pub name: String,
    /// Surface in the tool frame, m.
    pub mesh: TriMesh,
    normals: Vec<Vec3>,
    /// Per triangle, tool frame: rejects most candidates before the closest point.
    bounds: Vec<TriangleBounds>,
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
    /// Free particles whose centre lies inside the tool this step: crushed, and
    /// removed after this step's forces ([`crate::removal::remove_crushed`]).
    pub crushed: Vec<u32>,
    pub wear: Option<crate::wear::Wear>,
    /// The tool's surface is a ring of wearing spheres instead of its mesh (the
    /// mesh then only shows the shape and reports the pose).
    pub ring: Option<crate::ring::ParticleRing>,
    /// Parts of the surface that turn on their own axles (rolling disc cutters).
    pub rollers: Option<crate::rolling::Rollers>,
    /// Strain energy of each touching particle's contacts this step (particle, J), by particle.
    held: Vec<(u32, f64)>,
    /// This step's dashpot forces, to book their dissipation at mid-step velocity.
    dashpots: Vec<Dashpot>,
    scratch: Scratch,
}

/// One contact's dashpot force on its particle this step, the lever arm of its
/// contact point and that point's velocity (from v(t − dt/2)) the law saw.
#[derive(Clone, Copy, Debug)]
struct Dashpot {
    particle: u32,
    force: Vec3,
    arm: Vec3,
    v_before: Vec3,
}

/// Reused buffers of the per-sphere contact selection.
#[derive(Clone, Debug, Default)]
struct Scratch {
    hits: Vec<Option<(Vec3, Feature)>>,
    order: Vec<(f64, usize, Vec3, Vec3)>,
    accepted: Vec<Accepted>,
    donors: Vec<usize>,
    /// The last selection found the centre inside the tool (behind every hit).
    inside: bool,
}

/// Two contact normals closer than this (cos 60°) belong to one surface patch: wide
/// enough that a deep sphere on a faceted curve sees one patch, narrow enough that
/// a disc rim and its flank (70° apart) stay two.
const SAME_PATCH_COS: f64 = 0.5;

/// A contact kept for this step: candidate index in the particle's group, closest
/// point (tool frame), normal towards the sphere (tool frame), overlap.
#[derive(Clone, Copy, Debug)]
struct Accepted {
    k: usize,
    c: Vec3,
    nb: Vec3,
    depth: f64,
    /// Candidate (in the group) whose tangential history this contact carries:
    /// `k`, or a dropped candidate's when the contact moved to a new facet.
    history: usize,
}

/// A centre inside the tool (every hit behind its plane): keep only the face hit
/// whose plane is nearest, so the sphere leaves through that face. Edge and
/// vertex hits go when a face hit exists (the nearest plane of a convex part
/// holds the centre's projection).
fn keep_nearest_face(
    hits: &mut [Option<(Vec3, Feature)>],
    normal: impl Fn(usize) -> Vec3,
    xb: &Vec3,
) {
    let depth_behind = |k: usize, c: &Vec3| -(xb - c).dot(&normal(k));
    let nearest = (0..hits.len())
        .filter_map(|k| match hits[k] {
            Some((c, Feature::Face)) => Some((depth_behind(k, &c), k)),
            _ => None,
        })
        .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    if let Some((_, keep)) = nearest {
        for (k, h) in hits.iter_mut().enumerate() {
            if k != keep {
                *h = None;
            }
        }
    }
}

/// Drop edge and vertex hits whose triangle lies in the plane of a face hit.
fn drop_coplanar_edges(
    hits: &mut [Option<(Vec3, Feature)>],
    normal: impl Fn(usize) -> Vec3,
    r: f64,
) {
    let faces: Vec<(Vec3, Vec3)> = (0..hits.len())
        .filter_map(|k| match hits[k] {
            Some((c, Feature::Face)) => Some((c, normal(k))),
            _ => None,
        })
        .collect();
    for (k, h) in hits.iter_mut().enumerate() {
        let Some((c, f)) = *h else { continue };
        let n = normal(k);
        let coplanar = |&(cf, nf): &(Vec3, Vec3)| {
            nf.dot(&n) > 1.0 - 1e-9 && nf.dot(&(c - cf)).abs() < 1e-9 * r
        };
        if f != Feature::Face && faces.iter().any(coplanar) {
            *h = None;
        }
    }
}

/// Whether particle i's tool contacts enter the energy books: not for a
/// prescribed (fixed) particle. Its contact with a prescribed tool is an exchange
/// between two prescribed motions that moves nothing: the tool's work on it and
/// its strain are equal and opposite only while the contact lasts, and a tool
/// driven through fixed particles sinks their centres more than r behind every
/// face, where the contact ends and its strain (½ k (2r)², 12–25 J each in
/// `tiny-cut` at 0.5 m/s) would leave the books unpaid (issue 18, item 6).
/// A tool with rollers keeps them all: a free disc's spin is a state of its
/// own that those contacts drive (a disc rolling on a fixed bed).
fn on_the_books(p: &Particles, i: usize, rolls: bool) -> bool {
    rolls || p.motion[i] == Motion::Free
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

/// What one `compute` pass threads through its per-contact steps.
struct Pass<'a> {
    p: &'a mut Particles,
    rollers: &'a mut Option<crate::rolling::Rollers>,
    scratch: &'a mut Scratch,
    sums: &'a mut ToolSums,
    /// Global to tool frame.
    inv: UnitQuaternion<f64>,
    dt: f64,
}

/// Energy terms of one tool pass, J.
#[derive(Clone, Copy, Debug, Default)]
pub struct ToolSums {
    pub work_j: f64,
    pub strain_j: f64,
    pub friction_j: f64,
    pub damping_j: f64,
    /// Free rollers: spin kinetic energy at t and bearing work this step.
    pub spin_kinetic_j: f64,
    pub bearing_j: f64,
}

impl Tool {
    pub fn new(
        name: String,
        mesh: TriMesh,
        position: Vec3,
        rotation: UnitQuaternion<f64>,
        law: ContactLaw,
    ) -> Tool {
        let mut tool = Tool {
            name,
            mesh,
            normals: Vec::new(),
            bounds: Vec::new(),
            reach: 0.0,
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
            crushed: Vec::new(),
            wear: None,
            ring: None,
            rollers: None,
            held: Vec::new(),
            dashpots: Vec::new(),
            scratch: Scratch::default(),
        };
        tool.mesh_changed();
        tool
    }

    /// Recompute the cached normals, bounds and reach after the mesh changed (wear).
    pub fn mesh_changed(&mut self) {
        let m = &self.mesh;
        self.normals = (0..m.triangles.len()).map(|t| m.normal(t)).collect();
        self.bounds = m
            .triangles
            .iter()
            .map(|tri| tri.map(|v| m.vertices[v as usize]))
            .map(|[a, b, c]| TriangleBounds::new(&a, &b, &c))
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
        if self.ring.is_some() {
            // Its spheres touch the rock through the particle contacts.
            self.candidates.clear();
            self.ft.clear();
            return;
        }
        let r_max = p.max_radius();
        let inv = self.rotation.inverse();
        let mut found = Vec::new();
        for t in 0..self.mesh.triangles.len() {
            let (lo, hi) = self.world_triangle_aabb(t);
            let pad = Vec3::repeat(r_max + skin);
            grid.for_each_in_box(&(lo - pad), &(hi + pad), |j| {
                let r = p.radius[j as usize] + skin;
                let x = &p.pos[j as usize];
                // The box first, then the triangle itself: a sloped facet's box
                // holds many spheres its surface is far from.
                if point_aabb_dist2(x, &lo, &hi) < r * r
                    && self.within(t, &(inv * (x - self.position)), r)
                {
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

    /// A lower bound of the distance from the world point x to the surface, m.
    pub fn distance_at_least(&self, x: &Vec3) -> f64 {
        let xb = self.rotation.inverse() * (x - self.position);
        self.bounds
            .iter()
            .map(|b| b.distance_at_least(&xb))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether triangle t comes within r of the tool-frame point xb.
    fn within(&self, t: usize, xb: &Vec3, r: f64) -> bool {
        if self.bounds[t].misses(xb, r) {
            return false;
        }
        let tri = self.mesh.triangles[t];
        let v = |q: usize| &self.mesh.vertices[tri[q] as usize];
        let (c, _) = closest_point_on_triangle(xb, v(0), v(1), v(2));
        (xb - c).norm_squared() < r * r
    }

    /// Contact forces of this step. Adds the particles' forces and moments to
    /// `p.force` / `p.torque`, sets the tool's resultant, returns the energy terms.
    pub fn compute(&mut self, p: &mut Particles, dt: f64) -> ToolSums {
        let mut sums = ToolSums::default();
        self.force = Vec3::zeros();
        self.torque = Vec3::zeros();
        self.touching.clear();
        self.crushed.clear();
        self.held.clear();
        self.dashpots.clear();
        let mut scratch = std::mem::take(&mut self.scratch);
        let mut rollers = self.rollers.take();
        if let Some(r) = &mut rollers {
            let (x, q) = (self.position, self.rotation);
            r.begin_step(&x, &q, &self.velocity, &self.angular_velocity);
        }
        let mut pass = Pass {
            p,
            rollers: &mut rollers,
            scratch: &mut scratch,
            sums: &mut sums,
            inv: self.rotation.inverse(),
            dt,
        };
        let mut start = 0;
        while start < self.candidates.len() {
            let i = self.candidates[start].0 as usize;
            let mut end = start;
            while end < self.candidates.len() && self.candidates[end].0 as usize == i {
                end += 1;
            }
            if pass.p.is_active(i) {
                self.particle_contacts(&mut pass, i, start, end);
            } else {
                self.ft[start..end].fill(Vec3::zeros());
            }
            start = end;
        }
        if let Some(r) = &mut rollers {
            let s = r.end_step(&self.rotation, &self.velocity, &self.angular_velocity, dt);
            sums.spin_kinetic_j = s.kinetic_j;
            sums.bearing_j = s.bearing_j;
        }
        self.rollers = rollers;
        self.scratch = scratch;
        sums
    }

    /// Particle i's contacts with its candidates `start..end`: the accepted
    /// ones apply their force, the others let their tangential history go.
    fn particle_contacts(&mut self, pass: &mut Pass, i: usize, start: usize, end: usize) {
        let r = pass.p.radius[i];
        let xb = pass.inv * (pass.p.pos[i] - self.position);
        let kinematic = !on_the_books(pass.p, i, pass.rollers.is_some());
        self.select(start, end, &xb, r, pass.scratch);
        if pass.scratch.inside && !kinematic && pass.p.motion[i] == Motion::Free {
            self.crushed.push(i as u32);
        }
        for a in &pass.scratch.accepted {
            if a.history != a.k {
                self.ft[start + a.k] = std::mem::take(&mut self.ft[start + a.history]);
            }
        }
        for k in 0..end - start {
            let accepted = pass.scratch.accepted.iter().find(|a| a.k == k);
            match accepted.map(|a| (a.c, a.nb, a.depth)) {
                Some(hit) => self.apply_contact(pass, i, start + k, hit, kinematic),
                None => {
                    if !kinematic {
                        let r_eff = self.r_eff(r);
                        pass.sums.friction_j += self
                            .law
                            .released_tangential_energy(&self.ft[start + k], r_eff);
                    }
                    self.ft[start + k] = Vec3::zeros();
                }
            }
        }
    }

    /// Candidate `slot`'s contact of particle i at (tool-frame point c, normal
    /// nb, depth): the law's force on both sides, wear, rollers, the books.
    fn apply_contact(
        &mut self,
        pass: &mut Pass,
        i: usize,
        slot: usize,
        (c, nb, overlap): (Vec3, Vec3, f64),
        kinematic: bool,
    ) {
        let (p, dt) = (&mut *pass.p, pass.dt);
        let t = self.candidates[slot].1 as usize;
        let r = p.radius[i];
        let n = -(self.rotation * nb);
        let cw = self.rotation * c + self.position;
        let (v_tool, v_drive) = self.surface_velocity(pass.rollers, t, &cw, &n);
        let v_part = p.vel[i] + p.omega[i].cross(&(n * r));
        let g = ContactGeometry {
            n,
            overlap,
            r_eff: self.r_eff(r),
            m_eff: p.mass[i],
            vrel: v_tool - v_part,
        };
        let out = self.law.apply(&g, &mut self.ft[slot], dt);
        if let Some(w) = &mut self.wear {
            // Archard: the normal load times the slip speed of this contact.
            let vrel = v_tool - v_part;
            let slip = (vrel - n * n.dot(&vrel)).norm();
            w.add(t, (-out.force.dot(&n)).max(0.0), slip, dt);
        }
        if self.absorbs && self.touching.last() != Some(&(i as u32)) {
            self.touching.push(i as u32);
        }
        self.force -= out.force;
        self.torque -= (cw - self.position).cross(&out.force);
        if let Some(rl) = pass.rollers.as_mut() {
            rl.add_load(t, &cw, &n, &-out.force, &self.position, &self.rotation);
        }
        if kinematic {
            // Two prescribed motions: the tool feels the support, but
            // the contact is no part of the books (see `on_the_books`).
            return;
        }
        p.force[i] += out.force;
        p.torque[i] += (n * r).cross(&out.force);
        let sums = &mut *pass.sums;
        sums.work_j += out.force.dot(&v_drive) * dt;
        sums.strain_j += out.strain_j;
        match self.held.last_mut() {
            Some(h) if h.0 == i as u32 => h.1 += out.strain_j,
            _ => self.held.push((i as u32, out.strain_j)),
        }
        sums.friction_j += out.friction_j;
        sums.damping_j += out.damping_j;
        if out.dashpot_n != 0.0 {
            self.dashpots.push(Dashpot {
                particle: i as u32,
                force: -n * out.dashpot_n,
                arm: n * r,
                v_before: v_part,
            });
        }
    }

    /// The tool surface's velocity at cw (with a roller's spin) and the part
    /// of it that counts as drive work: a free roller's spin is the tool's own state.
    fn surface_velocity(
        &self,
        rollers: &Option<crate::rolling::Rollers>,
        t: usize,
        cw: &Vec3,
        n: &Vec3,
    ) -> (Vec3, Vec3) {
        let mut v_tool = self.velocity + self.angular_velocity.cross(&(cw - self.position));
        let mut v_drive = v_tool;
        if let Some(rl) = rollers {
            if let Some((v_spin, free)) =
                rl.surface_velocity(t, cw, n, &self.position, &self.rotation)
            {
                v_tool += v_spin;
                if !free {
                    v_drive = v_tool;
                }
            }
        }
        (v_tool, v_drive)
    }

    /// Effective radius of a sphere of radius r on the tool's rigid surface.
    fn r_eff(&self, r: f64) -> f64 {
        match self.law.model {
            ContactModel::Linear => 0.5 * r, // kn = modulus · r
            ContactModel::HertzMindlin => r, // sphere on a rigid half-space
        }
    }

    /// The contacts sphere (centre `xb` in the tool frame, radius r) makes with
    /// its candidates `start..end`, into `s.accepted`.
    fn select(&self, start: usize, end: usize, xb: &Vec3, r: f64, s: &mut Scratch) {
        let group = end - start;
        let (hits, order, accepted) = (&mut s.hits, &mut s.order, &mut s.accepted);
        hits.clear();
        accepted.clear();
        hits.resize(group, None);
        for k in 0..group {
            let t = self.candidates[start + k].1 as usize;
            if self.bounds[t].misses(xb, r) {
                continue;
            }
            let tri = self.mesh.triangles[t];
            let v = |q: usize| &self.mesh.vertices[tri[q] as usize];
            let (c, f) = closest_point_on_triangle(xb, v(0), v(1), v(2));
            if (xb - c).norm_squared() < r * r {
                hits[k] = Some((c, f));
            }
        }
        // A hit whose centre lies behind its triangle's plane belongs to the far
        // side of a thin part (the other flank of a disc rim), or to a facet
        // beside the one the centre sank through: drop it when the sphere also
        // touches something from the front. With nothing in front the centre is
        // inside the tool, and one contact pushes it out through the nearest
        // face: the depth is then r + distance to that face, continuous with the
        // outside (r − distance) wherever the centre crosses the surface. Two or
        // more inside contacts (one per face) would add ½ k r² per extra face the
        // moment the centre crosses in next to an edge: the energy jump of a
        // sphere crushed into a tool's edge by fixed particles (issue 18, item 6).
        let behind = |k: usize, hit: &(Vec3, Feature)| {
            let t = self.candidates[start + k].1 as usize;
            (xb - hit.0).dot(&self.normals[t]) <= 0.0
        };
        let front = (0..group).any(|k| hits[k].is_some_and(|h| !behind(k, &h)));
        s.inside = !front && hits.iter().any(Option::is_some);
        if front {
            for k in 0..group {
                if hits[k].is_some_and(|h| behind(k, &h)) {
                    hits[k] = None;
                }
            }
        } else {
            keep_nearest_face(
                hits,
                |k| self.normals[self.candidates[start + k].1 as usize],
                xb,
            );
        }
        // An edge or vertex hit in the plane of a face hit is that face's own
        // boundary (the diagonal of a split quad): past an overlap of r/2 its
        // normal leaves the patch cone and would add a second contact.
        drop_coplanar_edges(
            hits,
            |k| self.normals[self.candidates[start + k].1 as usize],
            r,
        );
        // One contact per surface patch: deepest first, and a hit whose normal
        // lies within SAME_PATCH_COS of an accepted one is the same patch seen
        // through a neighbouring facet (or the same point via a shared edge or
        // vertex) and is dropped. Concave corners keep one contact per side.
        // The potential stays continuous: a switch between near-equal depths.
        order.clear();
        for k in 0..group {
            let Some((c, f)) = hits[k] else { continue };
            let t = self.candidates[start + k].1 as usize;
            let d = xb - c;
            let dist = d.norm();
            let (depth, nb) = if f == Feature::Face || dist < 1e-12 * r {
                (r - d.dot(&self.normals[t]), self.normals[t])
            } else {
                (r - dist, d / dist)
            };
            order.push((depth, k, c, nb));
        }
        order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        for &(depth, k, c, nb) in order.iter() {
            if accepted.iter().all(|a| a.nb.dot(&nb) < SAME_PATCH_COS) {
                accepted.push(Accepted {
                    k,
                    c,
                    nb,
                    depth,
                    history: k,
                });
            }
        }
        // A contact that moved to a neighbouring facet keeps its tangential
        // history: a new contact takes the history of a dropped candidate.
        let zero = Vec3::zeros();
        let donors = &mut s.donors;
        donors.clear();
        donors.extend(
            (0..group).filter(|&q| self.ft[start + q] != zero && accepted.iter().all(|a| a.k != q)),
        );
        let mut next = donors.iter();
        for a in accepted.iter_mut() {
            if self.ft[start + a.k] == zero {
                if let Some(&q) = next.next() {
                    a.history = q;
                }
            }
        }
    }

    /// Strain energy the tool's contacts hold at the current positions, J (normal
    /// springs at their overlaps, tangential springs at their histories).
    pub fn stored_energy(&self, p: &Particles) -> f64 {
        let inv = self.rotation.inverse();
        let mut scratch = Scratch::default();
        let mut total = 0.0;
        let mut start = 0;
        while start < self.candidates.len() {
            let i = self.candidates[start].0 as usize;
            let end = start + self.candidates[start..].partition_point(|c| c.0 as usize == i);
            if on_the_books(p, i, self.rollers.is_some()) {
                let r = p.radius[i];
                let xb = inv * (p.pos[i] - self.position);
                self.select(start, end, &xb, r, &mut scratch);
                let r_eff = match self.law.model {
                    ContactModel::Linear => 0.5 * r,
                    ContactModel::HertzMindlin => r,
                };
                for a in &scratch.accepted {
                    total += self
                        .law
                        .stored_energy(a.depth, r_eff, &self.ft[start + a.history]);
                }
            }
            start = end;
        }
        total
    }

    /// Correction to this step's booked dashpot dissipation, J, once the particles
    /// have moved: the law used the contact-point velocity at t − dt/2; the
    /// central-difference power uses the mean of t ∓ dt/2. Without it a fast tool
    /// hitting resting spheres books too much by ½ F_d·Δv dt every step.
    pub fn dashpot_correction(&self, p: &Particles, dt: f64) -> f64 {
        self.dashpots
            .iter()
            .map(|d| {
                let i = d.particle as usize;
                let v_after = p.vel[i] + p.omega[i].cross(&d.arm);
                -0.5 * d.force.dot(&(v_after - d.v_before)) * dt
            })
            .sum()
    }

    /// Let go of particle i (it was removed): its contact histories are dropped.
    /// Returns the strain energy its contacts with this tool held this step, J.
    pub fn release_particle(&mut self, i: u32) -> f64 {
        let from = self.candidates.partition_point(|c| c.0 < i);
        let to = self.candidates.partition_point(|c| c.0 <= i);
        self.ft[from..to].fill(Vec3::zeros());
        match self.held.binary_search_by_key(&i, |h| h.0) {
            Ok(k) => std::mem::take(&mut self.held[k].1),
            Err(_) => 0.0,
        }
    }
}
