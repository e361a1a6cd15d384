//! DEM/FEM coupling in an overlap zone (bridging domain, Xiao & Belytschko 2004;
//! the seed's § DEM/FEM coupling).
//!
//! Every particle in the overlap is tied to the FE displacement field through the
//! shape functions N of its host tetrahedron at its reference centre:
//! χ = x_p − Σ_a N_a (X_a + u_a) = 0. Two ways to impose it:
//!
//! * **penalty** — the particle gets −k χ, the nodes +N_a k χ (k = k_DF times the
//!   particle's bridging weight); χ ≠ 0 by O(F/k); the time step accounts for k;
//! * **Lagrange multipliers** — after both sides have taken their trial step,
//!   multipliers λ_p make v_p = Σ N_a v_a hold exactly at t + dt/2 (so χ stays at
//!   round-off): (1/m_p) λ_p + Σ_a N_a^p Σ_q N_a^q λ_q / m_a = −(v*_p − N v*_F)/dt,
//!   a sparse SPD system per Cartesian component. Its matrix is constant while
//!   the links and masses are, so it is factorised once (sparse Cholesky,
//!   [`SparseCholesky`]) and each step costs two triangular sweeps (serial,
//!   fixed order).
//!
//! Bridging weights: the FE weight α_F(x) rises linearly from 0 at the DEM side of
//! the overlap to 1 at its FE side, α_D = 1 − α_F. They are applied once, when the
//! scene is built: element stiffness and lumped mass by α_F at the element
//! centre, particle mass (not its rotational inertia: the FE has no rotations
//! to share it with, and a light spinning particle would set the step) by α_D at
//! the centre, bond stiffness and
//! strength by the smaller of its two particles' weights (so no particle's k/m
//! grows and the DEM step is unchanged). Weights are clamped to [`W_MIN`].
use crate::fem::cholesky::{SolveScratch, SparseCholesky};
use crate::fem::mesh::PointLocator;
use crate::fem::{FemModel, FemSums};
use crate::particles::{Motion, Particles, Vec3};
use serde::{Deserialize, Serialize};

/// Smallest bridging weight given to a particle or element in the overlap.
pub const W_MIN: f64 = 0.05;

/// How the constraint is imposed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Method {
    /// Penalty stiffness k_DF, N/m (scaled per particle by its bridging weight).
    Penalty {
        stiffness_n_m: f64,
    },
    Lagrange,
}

/// The overlap: the DEM core is the box [core_min, core_max]; the overlap is the
/// shell of width `width_m` around it; α_F = distance to the core / width.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Overlap {
    pub core_min: Vec3,
    pub core_max: Vec3,
    pub width_m: f64,
}

impl Overlap {
    /// Distance from the DEM core, m (0 inside).
    pub fn distance(&self, x: &Vec3) -> f64 {
        let d = Vec3::from_fn(|k, _| {
            (self.core_min[k] - x[k])
                .max(x[k] - self.core_max[k])
                .max(0.0)
        });
        d.norm()
    }
    /// FE weight α_F ∈ [0, 1].
    pub fn fe_weight(&self, x: &Vec3) -> f64 {
        (self.distance(x) / self.width_m).clamp(0.0, 1.0)
    }
    /// In the overlap (both models present): 0 < distance < width.
    pub fn in_overlap(&self, x: &Vec3) -> bool {
        let d = self.distance(x);
        d > 0.0 && d < self.width_m
    }
}

/// One constrained particle.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Link {
    pub particle: u32,
    pub nodes: [u32; 4],
    /// Shape functions at the particle's reference centre.
    pub n: [f64; 4],
    /// Penalty stiffness of this link, N/m (0 for Lagrange).
    pub k: f64,
    /// χ at the reference state (round-off of N X = x_p), subtracted so that the
    /// reference state is exactly unloaded, m.
    pub offset: Vec3,
}

/// Measured at a check step / accumulated each step, J.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct HybridSums {
    pub fem: FemSums,
    /// ½ Σ k |χ|² at x(t) (penalty).
    pub coupling_strain_j: f64,
    /// Largest |χ| at the last penalty evaluation, m.
    pub max_gap_m: f64,
    /// Change of the measured kinetic energy by the Lagrange correction.
    pub kinetic_correction_j: f64,
    /// Largest particle velocity change of the Lagrange correction, m/s.
    pub max_dv: f64,
}

/// The FE side of a hybrid scene with its coupling.
#[derive(Clone, Debug)]
pub struct Hybrid {
    pub fem: FemModel,
    pub method: Method,
    pub overlap: Overlap,
    pub links: Vec<Link>,
    pub last: HybridSums,
    /// FE node velocities before the trial step (Lagrange, check steps), m/s.
    v_before: Vec<Vec3>,
    /// Particle velocities before the DEM step, per link (Lagrange, measured
    /// steps), m/s.
    vp_before: Vec<Vec3>,
    /// The FE nodes of the links, for the Lagrange solve.
    tie: TieNodes,
    /// The last step's multipliers, N (checkpointed with the state; the direct
    /// solve does not start from them).
    pub lambda: Vec<Vec3>,
    /// Penalty force on each link's particle this step, N (empty for Lagrange).
    pub link_force: Vec<Vec3>,
    buffers: SolveBuffers,
    /// The multiplier matrix's factor (Lagrange), built at the first solve.
    factor: Option<MultiplierFactor>,
    /// Particle steps per FE step (multi-rate; 1: the FE steps with the
    /// particles), set with the time step ([`crate::timestep::fe_substeps`]).
    pub fe_substeps: u32,
    /// The scenario's `fe_substeps` (None: the automatic FE step).
    pub fe_substeps_asked: Option<u32>,
}

/// The FE side's trial step: it needs no particle (at a kick, the FE forces at
/// u(t); at every step [`Hybrid::prepare`]'s `ext` and the move of the FE
/// nodes), so it may run beside the DEM stages.
pub struct FeTrial<'a> {
    pub fem: &'a mut FemModel,
    /// FE node velocities before the move (Lagrange, measured steps).
    v_before: &'a mut Vec<Vec3>,
    lagrange: bool,
    /// The FE step Δt if this step is a kick, s ([`Hybrid::fe_kick`]).
    pub kick_s: Option<f64>,
}

impl FeTrial<'_> {
    /// At a kick, forces at u(t) (the strain energy if `measure`); then
    /// v(t + dt/2), u(t + dt).
    pub fn run(self, dt: f64, measure: bool) -> FemSums {
        if self.lagrange && measure {
            self.v_before.clone_from(&self.fem.v);
        }
        let strain = match self.kick_s {
            Some(_) => self.fem.compute_forces(measure),
            None => 0.0,
        };
        let mut s = self.fem.advance(dt, self.kick_s, measure);
        s.strain_j = strain;
        s
    }
}

/// The multiplier system solved through the linked nodes (Woodbury):
/// A⁻¹ = D − D G S⁻¹ Gᵀ D with D = diag(m_p), A = D⁻¹ + G M_F⁻¹ Gᵀ and
/// S = M_F + Gᵀ D G, whose pattern is the hosting elements' edges — sparser
/// than A's (links that share any node), so its factor is about half the size.
/// S is factorised once per distinct component (they differ only where a tie
/// node is prescribed in some components: that node drops out of S), for the
/// linked particles' masses it was built with.
#[derive(Clone, Debug)]
struct MultiplierFactor {
    /// 1/m_p per link, 1/kg: what the factor was built with.
    inv_mp: Vec<f64>,
    /// m_p = 1/(1/m_p) per link, kg (D's diagonal, as S was built with it).
    mp: Vec<f64>,
    factors: Vec<SparseCholesky>,
    /// Which factor serves each Cartesian component.
    of_component: [usize; 3],
}

impl MultiplierFactor {
    fn new(links: &[Link], tie: &TieNodes, inv_mp: &[f64]) -> Result<MultiplierFactor, String> {
        let mut rows: Vec<Vec<Vec<(u32, f64)>>> = Vec::new();
        let mut of_component = [0; 3];
        for (k, slot) in of_component.iter_mut().enumerate() {
            let a = tie.schur_rows(links, inv_mp, k);
            *slot = match rows.iter().position(|r| *r == a) {
                Some(i) => i,
                None => {
                    rows.push(a);
                    rows.len() - 1
                }
            };
        }
        let factors = rows
            .iter()
            .map(|a| SparseCholesky::factor(a))
            .collect::<Result<_, _>>()?;
        Ok(MultiplierFactor {
            inv_mp: inv_mp.to_vec(),
            mp: inv_mp.iter().map(|im| 1.0 / im).collect(),
            factors,
            of_component,
        })
    }

    /// Whether the linked particles' masses are still those it was built with.
    fn fits(&self, links: &[Link], p: &Particles) -> bool {
        links
            .iter()
            .zip(&self.inv_mp)
            .all(|(l, &im)| p.inv_mass[l.particle as usize] == im)
    }

    /// y = S⁻¹ t per component, from `s.t` (= Gᵀ D b) into `s.y`.
    fn solve(&self, tie: &TieNodes, s: &mut SolveBuffers) {
        // A prescribed component's node is not in S: it takes no share.
        for (t, w) in s.t.iter_mut().zip(&tie.inv_mf) {
            for k in 0..3 {
                if w[k] == 0.0 {
                    t[k] = 0.0;
                }
            }
        }
        s.y.resize(tie.nodes.len(), Vec3::zeros());
        self.factors[0].solve(&s.t, &mut s.y, &mut s.work);
        for (f, factor) in self.factors.iter().enumerate().skip(1) {
            s.part.resize(tie.nodes.len(), Vec3::zeros());
            factor.solve(&s.t, &mut s.part, &mut s.work);
            for k in (0..3).filter(|&k| self.of_component[k] == f) {
                for (y, q) in s.y.iter_mut().zip(s.part.iter()) {
                    y[k] = q[k];
                }
            }
        }
    }
}

/// Scratch of the multiplier solve, kept so the step loop does not allocate.
#[derive(Clone, Debug, Default)]
struct SolveBuffers {
    /// The right-hand side per link, m/s².
    b: Vec<Vec3>,
    /// t = Gᵀ D b (N) and y = S⁻¹ t (m/s²) per tie node.
    t: Vec<Vec3>,
    y: Vec<Vec3>,
    part: Vec<Vec3>,
    work: SolveScratch,
}

/// The FE nodes the links name, in the order they first name them, and each
/// link's corners as tie-node indices: Nᵀx and N y are then one pass over the
/// links each, with no full-mesh scratch to clear.
#[derive(Clone, Debug, Default)]
struct TieNodes {
    nodes: Vec<u32>,
    /// 1/m per tie node and component (0 where prescribed), 1/kg.
    inv_mf: Vec<Vec3>,
    /// Tie-node index of each link's corners.
    corner: Vec<[u32; 4]>,
}

impl TieNodes {
    fn new(links: &[Link], inv_mf_of: impl Fn(usize) -> Vec3) -> TieNodes {
        let mut t = TieNodes::default();
        let mut index = std::collections::HashMap::new();
        for l in links {
            let mut corner = [0u32; 4];
            for a in 0..4 {
                corner[a] = *index.entry(l.nodes[a]).or_insert_with(|| {
                    t.nodes.push(l.nodes[a]);
                    t.inv_mf.push(inv_mf_of(l.nodes[a] as usize));
                    t.nodes.len() as u32 - 1
                });
            }
            t.corner.push(corner);
        }
        t
    }

    /// Rows of S = M_F + Gᵀ D G for Cartesian component `k` over the tie
    /// nodes: S_ab = δ_ab m_a + Σ over the links on a and b of N_a m_p N_b,
    /// summed link by link (duplicates are summed by the factor). A node
    /// prescribed in `k` keeps a unit row and no coupling (its share is 0).
    fn schur_rows(&self, links: &[Link], inv_mp: &[f64], k: usize) -> Vec<Vec<(u32, f64)>> {
        let free = |c: usize| self.inv_mf[c][k] != 0.0;
        let mut rows: Vec<Vec<(u32, f64)>> = self
            .inv_mf
            .iter()
            .enumerate()
            .map(|(c, w)| vec![(c as u32, if w[k] != 0.0 { 1.0 / w[k] } else { 1.0 })])
            .collect();
        for (i, l) in links.iter().enumerate() {
            let mp = 1.0 / inv_mp[i];
            for a in 0..4 {
                let ca = self.corner[i][a] as usize;
                if !free(ca) {
                    continue;
                }
                for b in 0..4 {
                    let cb = self.corner[i][b];
                    if free(cb as usize) {
                        rows[ca].push((cb, l.n[a] * mp * l.n[b]));
                    }
                }
            }
        }
        rows
    }
}

impl Hybrid {
    /// Link every free particle inside the overlap to its host tet. Particles in
    /// the overlap that no tet holds are an error (the mesh must cover the overlap).
    pub fn new(
        fem: FemModel,
        particles: &Particles,
        overlap: Overlap,
        method: Method,
    ) -> Result<Hybrid, String> {
        let loc = PointLocator::new(&fem.mesh);
        let mut links = Vec::new();
        for i in 0..particles.len() {
            let x = particles.pos[i];
            if particles.motion[i] != Motion::Free || !overlap.in_overlap(&x) {
                continue;
            }
            let (t, n) = loc.locate(&x).ok_or_else(|| {
                format!("particle {i} at {x:?} lies in the overlap but in no element")
            })?;
            let nodes = fem.mesh.tets[t as usize];
            let xf: Vec3 = (0..4)
                .map(|a| (fem.mesh.nodes[nodes[a] as usize] + fem.u[nodes[a] as usize]) * n[a])
                .sum();
            links.push(Link {
                particle: i as u32,
                nodes,
                n,
                k: 0.0,
                offset: x - xf,
            });
        }
        let tie = TieNodes::new(&links, |a| {
            Vec3::from_fn(|k, _| {
                if fem.prescribed[a][k] || fem.mass[a] <= 0.0 {
                    0.0
                } else {
                    1.0 / fem.mass[a]
                }
            })
        });
        let mut h = Hybrid {
            fem,
            method,
            overlap,
            links,
            last: HybridSums::default(),
            v_before: Vec::new(),
            vp_before: Vec::new(),
            tie,
            lambda: Vec::new(),
            link_force: Vec::new(),
            buffers: SolveBuffers::default(),
            factor: None,
            fe_substeps: 1,
            fe_substeps_asked: None,
        };
        h.set_method(method);
        if method == Method::Lagrange && !h.links.is_empty() {
            // Factorise now, so a matrix that cannot be factorised fails the build.
            let inv_mp: Vec<f64> = h
                .links
                .iter()
                .map(|l| particles.inv_mass[l.particle as usize])
                .collect();
            h.factor = Some(MultiplierFactor::new(&h.links, &h.tie, &inv_mp)?);
        }
        Ok(h)
    }

    /// Entries below the diagonal of the multiplier matrix's Cholesky factors
    /// (0 before the first Lagrange solve or for the penalty).
    pub fn multiplier_factor_entries(&self) -> usize {
        self.factor
            .as_ref()
            .map_or(0, |f| f.factors.iter().map(|c| c.factor_entries()).sum())
    }

    /// Set the method, and for the penalty each link's stiffness k_DF · α_D at its
    /// reference centre.
    pub fn set_method(&mut self, method: Method) {
        self.method = method;
        for l in &mut self.links {
            l.k = 0.0;
        }
        if let Method::Penalty { stiffness_n_m } = method {
            for l in &mut self.links {
                // Reference centre of the link: Σ N_a X_a (the particle's start).
                let x: Vec3 = (0..4)
                    .map(|a| self.fem.mesh.nodes[l.nodes[a] as usize] * l.n[a])
                    .sum();
                let w = (1.0 - self.overlap.fe_weight(&x)).max(W_MIN);
                l.k = stiffness_n_m * w;
            }
        }
    }

    /// χ of a link at the current state, m.
    #[inline]
    pub fn gap(&self, l: &Link, p: &Particles) -> Vec3 {
        let mut xf = Vec3::zeros();
        for a in 0..4 {
            let i = l.nodes[a] as usize;
            xf += (self.fem.mesh.nodes[i] + self.fem.u[i]) * l.n[a];
        }
        p.pos[l.particle as usize] - xf - l.offset
    }

    /// Largest |χ| now, m.
    pub fn max_gap(&self, p: &Particles) -> f64 {
        self.links
            .iter()
            .map(|l| self.gap(l, p).norm())
            .fold(0.0, f64::max)
    }

    /// Stage 1 (before the particles move), the tie's side that reads only the
    /// state at t: penalty forces at x(t), u(t) into the FE nodes' `ext` and
    /// [`Self::link_force`] (the particles get them in [`add_link_forces`]);
    /// for Lagrange on measured steps, remember the particle velocities
    /// v(t − dt/2). Run before the DEM stages, so the FE forces can be
    /// computed beside them.
    pub fn prepare(&mut self, p: &Particles, measure: bool) {
        self.last = HybridSums::default();
        self.link_force.clear();
        match self.method {
            Method::Penalty { .. } => {
                let (mut e, mut gmax) = (0.0, 0.0f64);
                for k in 0..self.links.len() {
                    let l = self.links[k];
                    let chi = self.gap(&l, p);
                    let f = chi * (-l.k);
                    self.link_force.push(f);
                    for a in 0..4 {
                        self.fem.ext[l.nodes[a] as usize] -= f * l.n[a];
                    }
                    if measure {
                        e += 0.5 * l.k * chi.norm_squared();
                        gmax = gmax.max(chi.norm());
                    }
                }
                self.last.coupling_strain_j = e;
                self.last.max_gap_m = gmax;
            }
            Method::Lagrange if measure => {
                self.vp_before.clear();
                self.vp_before
                    .extend(self.links.iter().map(|l| p.vel[l.particle as usize]));
            }
            Method::Lagrange => {}
        }
    }

    /// The FE step Δt = n dt if particle step `step` starts one (a kick), s.
    pub fn fe_kick(&self, step: u64, dt: f64) -> Option<f64> {
        let n = self.fe_substeps.max(1);
        step.is_multiple_of(u64::from(n)).then(|| f64::from(n) * dt)
    }

    /// [`Self::prepare`], then the state split for the rest of the step: the
    /// links with their penalty forces (for the particles) and the FE trial step.
    pub fn prepare_split(
        &mut self,
        p: &Particles,
        kick_s: Option<f64>,
        measure: bool,
    ) -> (&[Link], &[Vec3], FeTrial<'_>) {
        self.prepare(p, measure);
        let lagrange = self.method == Method::Lagrange;
        let trial = FeTrial {
            fem: &mut self.fem,
            v_before: &mut self.v_before,
            lagrange,
            kick_s,
        };
        (&self.links, &self.link_force, trial)
    }

    /// Stage 2 (after the particles moved), given the FE trial step's sums: for
    /// Lagrange, correct both sides so the velocity constraint holds.
    pub fn finish_step(
        &mut self,
        p: &mut Particles,
        dt: f64,
        fe: FemSums,
        measure: bool,
    ) -> HybridSums {
        self.last.fem = fe;
        if self.method == Method::Lagrange {
            self.lagrange_correct(p, dt, measure);
        }
        self.last
    }

    /// Solve for the multipliers and apply v += dt λ / m (particle), v −= dt Nᵀλ / m (nodes).
    ///
    /// Woodbury (see [`MultiplierFactor`]): with b = −(v*_p − N v*_F)/dt per
    /// link and y = S⁻¹ Gᵀ D b per tie node, λ/m_p = b − N y and the nodes'
    /// share M⁻¹ Nᵀλ = y. Two passes over the links around one solve.
    fn lagrange_correct(&mut self, p: &mut Particles, dt: f64, measure: bool) {
        if self.links.is_empty() {
            return;
        }
        // The matrix depends on the links, the node masses (fixed at build) and
        // the linked particles' masses: factorise again only if those changed.
        if !self.factor.as_ref().is_some_and(|f| f.fits(&self.links, p)) {
            let inv_mp: Vec<f64> = self
                .links
                .iter()
                .map(|l| p.inv_mass[l.particle as usize])
                .collect();
            let f = MultiplierFactor::new(&self.links, &self.tie, &inv_mp)
                .expect("the multiplier matrix is SPD for positive masses");
            self.factor = Some(f);
        }
        let mut buffers = std::mem::take(&mut self.buffers);
        let factor = self.factor.as_ref().expect("factorised above");
        self.tie_right_hand_side(p, dt, factor, &mut buffers);
        factor.solve(&self.tie, &mut buffers);
        let (ke_p, max_dv) = self.correct_particles(p, dt, &buffers, measure);
        let ke_f = self.correct_nodes(dt, &buffers.y, measure);
        self.last.kinetic_correction_j = ke_p + ke_f;
        self.last.max_dv = max_dv;
        self.buffers = buffers;
    }

    /// b per link into `s.b`, and t = Gᵀ D b = Σ over a node's links of
    /// N_a m_p b (summed in link order) into `s.t`.
    fn tie_right_hand_side(
        &self,
        p: &Particles,
        dt: f64,
        factor: &MultiplierFactor,
        s: &mut SolveBuffers,
    ) {
        let (fem, tie, inv_dt) = (&self.fem, &self.tie, 1.0 / dt);
        s.t.clear();
        s.t.resize(tie.nodes.len(), Vec3::zeros());
        s.b.clear();
        for (k, l) in self.links.iter().enumerate() {
            let vf: Vec3 = (0..4).map(|a| fem.v[l.nodes[a] as usize] * l.n[a]).sum();
            let b = (vf - p.vel[l.particle as usize]) * inv_dt;
            s.b.push(b);
            let db = b * factor.mp[k];
            for a in 0..4 {
                s.t[tie.corner[k][a] as usize] += db * l.n[a];
            }
        }
    }

    /// v_p += dt λ/m_p (and x_p += dt² λ/m_p) per link, the multipliers kept
    /// in [`Self::lambda`]; the kinetic-energy change (if `measure`) and the
    /// largest velocity change.
    fn correct_particles(
        &mut self,
        p: &mut Particles,
        dt: f64,
        s: &SolveBuffers,
        measure: bool,
    ) -> (f64, f64) {
        let factor = self.factor.as_ref().expect("factorised before the solve");
        let (tie, y) = (&self.tie, &s.y);
        self.lambda.resize(self.links.len(), Vec3::zeros());
        let (mut ke, mut max_dv2) = (0.0, 0.0f64);
        for (k, l) in self.links.iter().enumerate() {
            let mut gy = Vec3::zeros();
            for a in 0..4 {
                gy += y[tie.corner[k][a] as usize] * l.n[a];
            }
            let lam_per_m = s.b[k] - gy;
            self.lambda[k] = lam_per_m * factor.mp[k];
            let i = l.particle as usize;
            let dv = lam_per_m * dt;
            if measure {
                ke += 0.5 * p.mass[i] * self.vp_before[k].dot(&dv);
            }
            // One square root for the largest (the same bits: it is monotonic).
            max_dv2 = max_dv2.max(dv.norm_squared());
            p.vel[i] += dv;
            p.pos[i] += dv * dt;
        }
        (ke, max_dv2.sqrt())
    }

    /// Each linked node once, in the order the links first name them: v −= dt y
    /// (0 in prescribed components); the kinetic-energy change if `measure`.
    fn correct_nodes(&mut self, dt: f64, y: &[Vec3], measure: bool) -> f64 {
        let mut ke = 0.0;
        for (c, &node) in self.tie.nodes.iter().enumerate() {
            let (i, y) = (node as usize, y[c]);
            if y == Vec3::zeros() {
                continue;
            }
            let dv = -y * dt;
            if measure {
                ke += 0.5 * self.fem.mass[i] * self.v_before[i].dot(&dv);
            }
            self.fem.v[i] += dv;
            self.fem.u[i] += dv * dt;
        }
        ke
    }

    /// Extra squared frequency the penalty adds (Gershgorin over its rows), 1/s².
    pub fn penalty_omega2(&self, p: &Particles) -> f64 {
        let mut w2: f64 = 0.0;
        let mut node_k = vec![0.0; self.fem.nodes()];
        for l in &self.links {
            let i = l.particle as usize;
            // Row of the particle: k (1 + Σ N) = 2k.
            w2 = w2.max(2.0 * l.k * p.inv_mass[i]);
            for a in 0..4 {
                node_k[l.nodes[a] as usize] += 2.0 * l.k * l.n[a].abs();
            }
        }
        for (a, k) in node_k.iter().enumerate() {
            if *k > 0.0 && self.fem.mass[a] > 0.0 {
                w2 = w2.max(k / self.fem.mass[a]);
            }
        }
        w2
    }

    /// Critical step of the coupled system, s: with A = blockdiag(DEM, FE) and B the
    /// penalty, λ_max(A + B) ≤ max(ω²_DEM, ω²_FE) + λ_max(B).
    pub fn critical_step(&self, p: &Particles, dem_dt: f64) -> f64 {
        let w_dem = if dem_dt.is_finite() {
            2.0 / dem_dt
        } else {
            0.0
        };
        let w_fe = 2.0 / self.fem.critical_step();
        2.0 / (w_dem.max(w_fe).powi(2) + self.penalty_omega2(p)).sqrt()
    }
}

/// The penalty forces of [`Hybrid::prepare`] onto their particles' external
/// load, in link order (empty for Lagrange).
pub fn add_link_forces(links: &[Link], link_force: &[Vec3], p: &mut Particles) {
    for (l, f) in links.iter().zip(link_force) {
        p.force[l.particle as usize] += f;
    }
}

/// Apply the bridging weights once, at build time: particle mass (not inertia) by
/// α_D, bond kn, kt, Rn, Rt by min(α_D,i, α_D,j), element weights by α_F at the
/// centroid (and the FE lumped masses from them).
pub fn apply_weights(
    overlap: &Overlap,
    p: &mut Particles,
    bonds: Option<&mut crate::bonds::Bonds>,
    fem: &mut FemModel,
) {
    let wp: Vec<f64> = p
        .pos
        .iter()
        .map(|x| (1.0 - overlap.fe_weight(x)).max(W_MIN))
        .collect();
    for (i, &w) in wp.iter().enumerate() {
        if w < 1.0 {
            p.mass[i] *= w;
            p.inv_mass[i] /= w;
        }
    }
    if let Some(b) = bonds {
        for bp in &mut b.params {
            let w = wp[bp.i as usize].min(wp[bp.j as usize]);
            if w < 1.0 {
                bp.kn *= w;
                bp.kt *= w;
                bp.rn *= w;
                bp.rt *= w;
            }
        }
    }
    for e in 0..fem.tets.len() {
        let c = fem.mesh.tet_centroid(e);
        fem.tet_weight[e] = overlap.fe_weight(&c).max(W_MIN);
    }
    fem.update_weights();
}
