//! `FemModel`: explicit linear-elastic finite elements on a [`TetMesh`].
//!
//! Lumped mass, central differences in the DEM's leapfrog convention —
//! v(t+dt/2) = v(t−dt/2) + dt f(t)/m, u(t+dt) = u(t) + dt v(t+dt/2) — or, in a
//! hybrid scene, multi-rate: the model's own forces act as a kick every FE step
//! Δt = n dt, the coupling's (`ext`) every dt, and the nodes drift every dt
//! (the impulse form of leapfrog, exactly leapfrog at Δt where no `ext` acts) — with fixed
//! and prescribed-velocity components, constant tractions lumped to nodes, and
//! Lysmer–Kuhlemeyer dashpots (ρ c_p A normal, ρ c_s A tangential per face,
//! lumped A/3 to each node) that let waves leave the model.
//!
//! Small strain assembles K = Σ_e w_e K_e once (rebuilt when the weights
//! change) and computes f_int = −K u row by row; co-rotational elements are
//! evaluated one by one. Determinism: rows (or element slots, then each node's
//! slots in ascending (element, corner) order) in parallel chunks; sums of
//! energies run serially in element/node order. Results do not depend on the
//! thread count.
use super::element::{Elastic, Tet};
use super::mesh::TetMesh;
use crate::particles::Vec3;
use nalgebra::Matrix3;
use rayon::prelude::*;

/// Parallel work is split into chunks of this many elements or nodes.
const CHUNK: usize = 1024;

/// Sums of one FE step. Energies in J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FemSums {
    /// ½ m v(t−dt/2)·v(t+dt/2), measured when asked.
    pub kinetic_j: f64,
    /// Strain energy at u(t), measured when asked.
    pub strain_j: f64,
    /// Dissipated by the absorbing dashpots this step.
    pub damping_j: f64,
    /// Work of prescribed-velocity components (through their reactions) and of tractions this step.
    pub boundary_work_j: f64,
    pub max_v2: f64,
    /// First node with a non-finite velocity.
    pub first_bad: Option<usize>,
}

#[derive(Clone, Debug)]
pub struct FemModel {
    /// Reference mesh.
    pub mesh: TetMesh,
    pub material: Elastic,
    /// Co-rotational kinematics (large rotations, small strains); off: small strain.
    pub corotational: bool,
    pub tets: Vec<Tet>,
    /// Bridging weight of each element (1 outside a coupling overlap); scales its
    /// stiffness and its lumped mass alike.
    pub tet_weight: Vec<f64>,
    /// Displacement at the current full step, m.
    pub u: Vec<Vec3>,
    /// Velocity at the last half step, m/s.
    pub v: Vec<Vec3>,
    /// Lumped mass Σ_e w_e ρ V_e / 4, kg.
    pub mass: Vec<f64>,
    /// Per component: true where the velocity is prescribed (held at `v`).
    pub prescribed: Vec<[bool; 3]>,
    /// External force of this step (coupling), N; cleared after each step.
    pub ext: Vec<Vec3>,
    /// Constant nodal loads from tractions, N.
    pub loads: Vec<Vec3>,
    /// Dashpot matrix of each node, N·s/m (empty: no absorbing boundary).
    pub damp: Vec<Matrix3<f64>>,
    /// The model's own force on each node at the last kick (internal + loads +
    /// dashpot; not `ext`), N.
    pub force: Vec<Vec3>,
    elem_f: Vec<[Vec3; 4]>,
    elem_e: Vec<f64>,
    /// Node → slots (4 · element + corner), CSR.
    slot_start: Vec<u32>,
    slots: Vec<u32>,
    /// Σ_e w_e K_e assembled (small strain only; co-rotational elements are
    /// evaluated one by one).
    stiffness: Option<Stiffness>,
    /// ½ u_a · (K u)_a per node at the last measured step, J.
    node_e: Vec<f64>,
}

/// A symmetric stiffness in 3 × 3 blocks, row by node (CSR, columns ascending),
/// N/m. For small strain, f_int = −K u costs one block product per node pair —
/// about a quarter of evaluating every element's stress and gathering it.
#[derive(Clone, Debug, Default)]
struct Stiffness {
    row_start: Vec<u32>,
    col: Vec<u32>,
    block: Vec<Matrix3<f64>>,
}

impl Stiffness {
    /// Σ_e w_e K_e, each element's K_e symmetrised (it is symmetric up to
    /// round-off), summed in element order.
    fn assemble(tets: &[Tet], weights: &[f64], m: &Elastic, nodes: usize) -> Stiffness {
        let mut rows: Vec<Vec<(u32, Matrix3<f64>)>> = vec![Vec::new(); nodes];
        for (t, w) in tets.iter().zip(weights) {
            let k = t.stiffness(m);
            for (a, &na) in t.nodes.iter().enumerate() {
                for (b, &nb) in t.nodes.iter().enumerate() {
                    let kab = k.fixed_view::<3, 3>(3 * a, 3 * b);
                    let kba = k.fixed_view::<3, 3>(3 * b, 3 * a);
                    let blk = (kab + kba.transpose()) * (0.5 * w);
                    let row = &mut rows[na as usize];
                    match row.iter_mut().find(|(c, _)| *c == nb) {
                        Some((_, sum)) => *sum += blk,
                        None => row.push((nb, blk)),
                    }
                }
            }
        }
        let mut out = Stiffness {
            row_start: Vec::with_capacity(nodes + 1),
            ..Default::default()
        };
        out.row_start.push(0);
        for mut row in rows {
            row.sort_by_key(|(c, _)| *c);
            for (c, blk) in row {
                out.col.push(c);
                out.block.push(blk);
            }
            out.row_start.push(out.col.len() as u32);
        }
        out
    }

    /// (K u)_a, N.
    #[inline]
    fn row_times(&self, a: usize, u: &[Vec3]) -> Vec3 {
        let (s, e) = (self.row_start[a] as usize, self.row_start[a + 1] as usize);
        let mut y = Vec3::zeros();
        for (c, blk) in self.col[s..e].iter().zip(&self.block[s..e]) {
            y += blk * u[*c as usize];
        }
        y
    }
}

impl FemModel {
    /// Build from a mesh; every element weight is 1.
    pub fn new(mesh: TetMesh, material: Elastic, corotational: bool) -> Result<FemModel, String> {
        let mut tets = Vec::with_capacity(mesh.tets.len());
        for (e, t) in mesh.tets.iter().enumerate() {
            let x = t.map(|a| mesh.nodes[a as usize]);
            tets.push(
                Tet::new(*t, &x).ok_or_else(|| format!("element {e} is degenerate or inverted"))?,
            );
        }
        let n = mesh.nodes.len();
        let mut count = vec![0u32; n + 1];
        for t in &tets {
            for &a in &t.nodes {
                count[a as usize + 1] += 1;
            }
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut slots = vec![0u32; 4 * tets.len()];
        for (e, t) in tets.iter().enumerate() {
            for (c, &a) in t.nodes.iter().enumerate() {
                slots[fill[a as usize] as usize] = (4 * e + c) as u32;
                fill[a as usize] += 1;
            }
        }
        let ne = tets.len();
        let mut m = FemModel {
            mesh,
            material,
            corotational,
            tets,
            tet_weight: vec![1.0; ne],
            u: vec![Vec3::zeros(); n],
            v: vec![Vec3::zeros(); n],
            mass: vec![0.0; n],
            prescribed: vec![[false; 3]; n],
            ext: vec![Vec3::zeros(); n],
            loads: vec![Vec3::zeros(); n],
            damp: Vec::new(),
            force: vec![Vec3::zeros(); n],
            elem_f: vec![[Vec3::zeros(); 4]; ne],
            elem_e: vec![0.0; ne],
            slot_start: count,
            slots,
            stiffness: None,
            node_e: vec![0.0; n],
        };
        m.update_weights();
        Ok(m)
    }

    pub fn nodes(&self) -> usize {
        self.u.len()
    }

    /// Recompute what the element weights set: the lumped masses and, for small
    /// strain, the assembled stiffness.
    pub fn update_weights(&mut self) {
        self.update_mass();
        self.stiffness = (!self.corotational).then(|| {
            Stiffness::assemble(&self.tets, &self.tet_weight, &self.material, self.nodes())
        });
    }

    /// Recompute the lumped masses from the element weights.
    fn update_mass(&mut self) {
        self.mass.fill(0.0);
        let rho = self.material.density_kg_m3;
        for (t, w) in self.tets.iter().zip(&self.tet_weight) {
            for &a in &t.nodes {
                self.mass[a as usize] += w * rho * t.volume / 4.0;
            }
        }
    }

    /// Hold the given components of node `a` at velocity `vel` (zero: fixed).
    pub fn prescribe(&mut self, a: usize, components: [bool; 3], vel: Vec3) {
        for k in 0..3 {
            if components[k] {
                self.prescribed[a][k] = true;
                self.v[a][k] = vel[k];
            }
        }
    }

    /// Fix every node of the faces tagged `tag`.
    pub fn fix_tagged(&mut self, tag: u32) {
        for a in self.mesh.nodes_tagged(tag) {
            self.prescribe(a as usize, [true; 3], Vec3::zeros());
        }
    }

    /// Lysmer–Kuhlemeyer dashpots on the faces tagged `tag`: normal ρ c_p, tangential
    /// ρ c_s per unit area, lumped A/3 to each node of a face.
    pub fn add_absorbing(&mut self, tag: u32) {
        if self.damp.is_empty() {
            self.damp = vec![Matrix3::zeros(); self.nodes()];
        }
        let rho = self.material.density_kg_m3;
        let (cp, cs) = (self.material.p_wave_speed(), self.material.s_wave_speed());
        for f in self.mesh.faces.clone().iter().filter(|f| f.tag == tag) {
            let av = self.mesh.face_area_vector(&f.nodes);
            let area = av.norm();
            let n = av / area;
            let nn = n * n.transpose();
            let c = (nn * (rho * cp) + (Matrix3::identity() - nn) * (rho * cs)) * (area / 3.0);
            for &a in &f.nodes {
                self.damp[a as usize] += c;
            }
        }
    }

    /// Critical step of central differences with lumped mass, s: 2/√λ_max with
    /// λ_max bounded by the largest element eigenvalue of M_e⁻¹K_e (the weights
    /// scale K_e and M_e alike and cancel), and the dashpots' c/m.
    pub fn critical_step(&self) -> f64 {
        let lam = self
            .tets
            .par_iter()
            .map(|t| t.max_eigenvalue(&self.material))
            .reduce(|| 0.0, f64::max);
        let mut dt = 2.0 / lam.sqrt();
        // A dashpot alone is stable for dt·c/m < 2; keep it below 1 with stiffness present.
        for (a, c) in self.damp.iter().enumerate() {
            let cmax = c.norm();
            if cmax > 0.0 && self.mass[a] > 0.0 {
                dt = dt.min(self.mass[a] / cmax);
            }
        }
        dt
    }

    /// Smallest altitude of any element over c_d (the verification guide's bound), s.
    pub fn altitude_step(&self) -> f64 {
        let cd = self.material.p_wave_speed();
        let mut h = f64::INFINITY;
        for (e, t) in self.tets.iter().enumerate() {
            let x = self.mesh.tets[e].map(|a| self.mesh.nodes[a as usize]);
            let faces = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];
            let amax = faces
                .iter()
                .map(|f| 0.5 * (x[f[1]] - x[f[0]]).cross(&(x[f[2]] - x[f[0]])).norm())
                .fold(0.0, f64::max);
            h = h.min(3.0 * t.volume / amax);
        }
        h / cd
    }

    /// Internal forces (into element slots) and, if asked, the strain energy at u(t).
    fn element_forces(&mut self, energy: bool) -> f64 {
        let (u, co) = (&self.u, self.corotational);
        let (lambda, mu) = (self.material.lambda(), self.material.mu());
        let (tets, w) = (&self.tets, &self.tet_weight);
        self.elem_f
            .par_chunks_mut(CHUNK)
            .zip(self.elem_e.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (fs, es))| {
                for k in 0..fs.len() {
                    let e = c * CHUNK + k;
                    let t = &tets[e];
                    let ue = t.nodes.map(|a| u[a as usize]);
                    let (f, en) = t.forces_lame(lambda, mu, t.volume * w[e], &ue, co, energy);
                    fs[k] = f;
                    es[k] = en;
                }
            });
        if energy {
            self.elem_e.iter().sum()
        } else {
            0.0
        }
    }

    /// Strain energy at the current displacement, J (recomputes element forces).
    pub fn strain_energy(&mut self) -> f64 {
        self.element_forces(true)
    }

    /// The model's own force (internal + load + dashpot; the coupling's `ext`
    /// is added by [`advance`](Self::advance)) on every node at u(t) and
    /// v(t−dt/2), without moving anything. Dashpot forces use v(t−dt/2). Returns
    /// the strain energy at u(t) if `measure` (else 0), J.
    pub fn compute_forces(&mut self, measure: bool) -> f64 {
        if self.stiffness.is_some() {
            return self.assembled_forces(measure);
        }
        let strain = self.element_forces(measure);
        let (elem_f, slots, start) = (&self.elem_f, &self.slots, &self.slot_start);
        let (loads, damp, v) = (&self.loads, &self.damp, &self.v);
        self.force.par_iter_mut().enumerate().for_each(|(a, f)| {
            let mut s = loads[a];
            for &slot in &slots[start[a] as usize..start[a + 1] as usize] {
                s += elem_f[(slot >> 2) as usize][(slot & 3) as usize];
            }
            if !damp.is_empty() {
                s -= damp[a] * v[a];
            }
            *f = s;
        });
        strain
    }

    /// [`compute_forces`](Self::compute_forces) with f_int = −K u (small
    /// strain): nodes in parallel chunks, each row in ascending column order;
    /// the strain energy ½ uᵀ K u summed in node order.
    fn assembled_forces(&mut self, measure: bool) -> f64 {
        let Some(k) = &self.stiffness else {
            return 0.0;
        };
        let (loads, damp, v, u) = (&self.loads, &self.damp, &self.v, &self.u);
        self.force
            .par_chunks_mut(CHUNK)
            .zip(self.node_e.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, (fs, es))| {
                for (i, (f, e)) in fs.iter_mut().zip(es.iter_mut()).enumerate() {
                    let a = c * CHUNK + i;
                    let ku = k.row_times(a, u);
                    let mut s = loads[a] - ku;
                    if !damp.is_empty() {
                        s -= damp[a] * v[a];
                    }
                    *f = s;
                    if measure {
                        *e = 0.5 * u[a].dot(&ku);
                    }
                }
            });
        if measure {
            self.node_e.iter().sum()
        } else {
            0.0
        }
    }

    /// One step dt. At a kick (`kick_s` = the FE step Δt, [`compute_forces`]
    /// just called) the model's own forces act over Δt; `ext` acts over dt at
    /// every step; then u += dt v. With Δt = dt at every step this is plain
    /// leapfrog: v(t+dt/2) = v(t−dt/2) + dt f/m on free components, u += dt v.
    /// The energy flows (dashpots, supports, tractions) are booked at the kick
    /// for the whole Δt; the kinetic energy ½ m v_before·v_after measured at a
    /// kick is the one that closes leapfrog's balance.
    ///
    /// [`compute_forces`]: Self::compute_forces
    pub fn advance(&mut self, dt: f64, kick_s: Option<f64>, measure: bool) -> FemSums {
        let mut s = FemSums::default();
        for a in 0..self.nodes() {
            let v0 = self.v[a];
            let v1 = match kick_s {
                Some(kick_dt) => self.kicked_velocity(a, dt, kick_dt, &mut s),
                None => self.coupled_velocity(a, dt),
            };
            if measure {
                s.kinetic_j += 0.5 * self.mass[a] * v0.dot(&v1);
            }
            self.v[a] = v1;
            self.u[a] += v1 * dt;
            let v2 = v1.norm_squared();
            if !v2.is_finite() {
                s.first_bad.get_or_insert(a);
            }
            s.max_v2 = s.max_v2.max(v2);
        }
        self.ext.fill(Vec3::zeros());
        s
    }

    /// Node `a`'s velocity after a kick of the model's forces over `kick_dt` and
    /// `ext` over `dt`, booking the flows of the kick into `s`.
    fn kicked_velocity(&self, a: usize, dt: f64, kick_dt: f64, s: &mut FemSums) -> Vec3 {
        let (f, e, v0, m) = (self.force[a], self.ext[a], self.v[a], self.mass[a]);
        let fd = if self.damp.is_empty() {
            Vec3::zeros()
        } else {
            -(self.damp[a] * v0)
        };
        let mut v1 = v0;
        for k in 0..3 {
            if self.prescribed[a][k] {
                // The support takes every load on this component; the elements
                // receive the work −f_int,k v_k Δt from it.
                let f_int = f[k] - self.loads[a][k] - fd[k];
                s.boundary_work_j -= f_int * v0[k] * kick_dt;
            } else {
                v1[k] = v0[k] + (kick_dt * f[k] + dt * e[k]) / m;
                let vm = 0.5 * (v0[k] + v1[k]);
                s.damping_j -= fd[k] * vm * kick_dt;
                s.boundary_work_j += self.loads[a][k] * vm * kick_dt;
            }
        }
        v1
    }

    /// Node `a`'s velocity after `ext` over `dt` alone (a step between kicks).
    fn coupled_velocity(&self, a: usize, dt: f64) -> Vec3 {
        let (e, mut v) = (self.ext[a], self.v[a]);
        if e == Vec3::zeros() {
            // Nothing to add (every node under the Lagrange tie): skip the divisions.
            return v;
        }
        for k in 0..3 {
            if !self.prescribed[a][k] {
                v[k] += dt * e[k] / self.mass[a];
            }
        }
        v
    }

    /// One full step on its own (no coupling): forces at t, then move.
    pub fn step(&mut self, dt: f64, measure: bool) -> FemSums {
        let strain = self.compute_forces(measure);
        let mut s = self.advance(dt, Some(dt), measure);
        s.strain_j = strain;
        s
    }

    /// Current node positions X + u, m.
    pub fn positions(&self) -> Vec<Vec3> {
        self.mesh
            .nodes
            .iter()
            .zip(&self.u)
            .map(|(x, u)| x + u)
            .collect()
    }

    /// Stress of element `e` at the current displacement (small strain), Pa.
    pub fn element_stress(&self, e: usize) -> Matrix3<f64> {
        let t = &self.tets[e];
        let ue = t.nodes.map(|a| self.u[a as usize]);
        self.material.stress(&t.strain(&ue))
    }
}
