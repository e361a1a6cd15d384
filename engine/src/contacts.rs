//! Dynamic frictional contacts between particles without an intact bond.
//!
//! The list holds every Verlet pair (centres within r_i + r_j + skin) that is not
//! held by an intact bond; a bond that breaks adds its pair at once. Each entry
//! keeps its tangential force history across steps and across list rebuilds.
use crate::adjacency::{Adjacency, PairSlot, Rows};
use crate::bonds::Bonds;
use crate::contact_law::{ContactGeometry, ContactLaw};
use crate::materials::PairLaws;
use crate::particles::{Particles, Vec3};
use rayon::prelude::*;

/// Contacts are processed in chunks of this size (fixed, as the bonds'
/// [`crate::bonds::CHUNK`], and small for the same reason).
pub const CHUNK: usize = 512;

#[derive(Clone, Copy, Debug, Default)]
pub struct ContactChunkSums {
    pub strain_j: f64,
    pub friction_j: f64,
    pub damping_j: f64,
}

/// Particles from `from` on are a tool's surface (the seed's particle ring):
/// a pair with one of them meets through the tool's own contact law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceLaw {
    pub from: u32,
    pub law: ContactLaw,
}

fn pair_law<'a>(
    rock: &'a ContactLaw,
    surface: &'a Option<SurfaceLaw>,
    i: usize,
    j: usize,
) -> &'a ContactLaw {
    match surface {
        Some(s) if i.max(j) >= s.from as usize => &s.law,
        _ => rock,
    }
}

#[derive(Clone, Debug)]
pub struct Contacts {
    /// The rock's law (material 0 with itself); every pair's when `mixing` is None.
    pub law: ContactLaw,
    pub surface: Option<SurfaceLaw>,
    /// Several materials: the law of each pair of materials.
    pub mixing: Option<PairLaws>,
    pub pairs: Vec<(u32, u32)>,
    /// Tangential force on the pair's first particle, N.
    pub ft: Vec<Vec3>,
    pub slots: Vec<PairSlot>,
    adjacency: Adjacency,
    adjacency_stale: bool,
    sums: Vec<ContactChunkSums>,
}

impl Contacts {
    pub fn new(law: ContactLaw) -> Contacts {
        Contacts {
            law,
            surface: None,
            mixing: None,
            pairs: Vec::new(),
            ft: Vec::new(),
            slots: Vec::new(),
            adjacency: Adjacency::default(),
            adjacency_stale: true,
            sums: Vec::new(),
        }
    }

    /// Replace the list with `verlet` minus intact-bonded pairs, carrying the
    /// history of pairs that persist.
    pub fn rebuild(&mut self, verlet: &[(u32, u32)], bonds: Option<&Bonds>) {
        let mut old: Vec<((u32, u32), Vec3)> = self
            .pairs
            .iter()
            .copied()
            .zip(self.ft.iter().copied())
            .filter(|(_, f)| *f != Vec3::zeros())
            .collect();
        old.sort_unstable_by_key(|(p, _)| *p);
        let bonded = |i: u32, j: u32| -> bool {
            bonds.is_some_and(|b| {
                b.adjacency.row(i as usize).iter().any(|&e| {
                    let bp = &b.params[(e >> 1) as usize];
                    e & 1 == 0 && bp.j == j && b.intact[(e >> 1) as usize]
                })
            })
        };
        self.pairs.clear();
        self.ft.clear();
        let mut k = 0;
        for &(i, j) in verlet {
            if bonded(i, j) {
                continue;
            }
            while k < old.len() && old[k].0 < (i, j) {
                k += 1;
            }
            let f = if k < old.len() && old[k].0 == (i, j) {
                old[k].1
            } else {
                Vec3::zeros()
            };
            self.pairs.push((i, j));
            self.ft.push(f);
        }
        self.adjacency_stale = true;
    }

    /// The law of the pair (i, j): the tool's when either is a surface sphere.
    #[inline]
    pub fn law_of(&self, i: usize, j: usize) -> &ContactLaw {
        pair_law(&self.law, &self.surface, i, j)
    }

    /// Add pairs whose bond just broke (they start with no history).
    pub fn add_pairs(&mut self, pairs: &[(u32, u32)]) {
        for &p in pairs {
            self.pairs.push(p);
            self.ft.push(Vec3::zeros());
        }
        self.adjacency_stale = !pairs.is_empty() || self.adjacency_stale;
    }

    /// With several materials: the law between the materials of particles i and j.
    pub fn with_mixing(mut self, mixing: Option<PairLaws>) -> Contacts {
        self.mixing = mixing;
        self
    }

    /// The law between particles i and j: the cutter's for a ring sphere, else the materials' mix.
    #[inline]
    pub fn law_between(&self, p: &Particles, i: usize, j: usize) -> &ContactLaw {
        match (&self.surface, &self.mixing) {
            (Some(s), _) if i.max(j) >= s.from as usize => &s.law,
            (_, Some(m)) => m.between(p.material[i], p.material[j]),
            _ => &self.law,
        }
    }

    /// Evaluate every listed pair into its slot. Returns the chunk sums, added in order.
    pub fn compute(&mut self, p: &Particles, dt: f64) -> ContactChunkSums {
        let m = self.pairs.len();
        if self.adjacency_stale {
            self.adjacency = Adjacency::build(p.len(), self.pairs.iter().copied());
            self.slots.resize(m, PairSlot::default());
            self.sums
                .resize(m.div_ceil(CHUNK), ContactChunkSums::default());
            self.adjacency_stale = false;
        }
        // The loop is monomorphic in the lookup: one material never looks up.
        // A ring sphere's pairs take the cutter's law before any material's.
        let surface = self.surface;
        match self.mixing.take() {
            None => {
                let law = self.law;
                self.evaluate(p, dt, |i, j| *pair_law(&law, &surface, i, j));
            }
            Some(mixing) => {
                let (ma, table) = (&p.material, &mixing);
                self.evaluate(p, dt, |i, j| match &surface {
                    Some(s) if i.max(j) >= s.from as usize => s.law,
                    _ => *table.between(ma[i], ma[j]),
                });
                self.mixing = Some(mixing);
            }
        }
        let mut total = ContactChunkSums::default();
        for s in &self.sums {
            total.strain_j += s.strain_j;
            total.friction_j += s.friction_j;
            total.damping_j += s.damping_j;
        }
        total
    }

    /// Every pair's law into its slot and the chunk sums, `law_of(i, j)` its constants.
    fn evaluate(
        &mut self,
        p: &Particles,
        dt: f64,
        law_of: impl Fn(usize, usize) -> ContactLaw + Sync,
    ) {
        let pairs = &self.pairs;
        self.slots
            .par_chunks_mut(CHUNK)
            .zip(self.ft.par_chunks_mut(CHUNK))
            .zip(self.sums.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((slots, ft), chunk_out))| {
                let mut local = ContactChunkSums::default();
                let sums = &mut local;
                for k in 0..slots.len() {
                    let (i, j) = pairs[c * CHUNK + k];
                    let (i, j) = (i as usize, j as usize);
                    let law = law_of(i, j);
                    let d = p.pos[j] - p.pos[i];
                    let (ri, rj) = (p.radius[i], p.radius[j]);
                    let dist2 = d.norm_squared();
                    let reach = ri + rj;
                    if dist2 >= reach * reach || !p.is_active(i) || !p.is_active(j) {
                        if ft[k] != Vec3::zeros() {
                            sums.friction_j +=
                                law.released_tangential_energy(&ft[k], ri * rj / reach);
                        }
                        ft[k] = Vec3::zeros();
                        slots[k] = PairSlot::default();
                        continue;
                    }
                    let dist = dist2.sqrt();
                    let n = d / dist;
                    let (mi, mj) = (p.mass[i], p.mass[j]);
                    let g = ContactGeometry {
                        n,
                        overlap: reach - dist,
                        r_eff: ri * rj / reach,
                        m_eff: mi * mj / (mi + mj),
                        vrel: p.vel[j] - p.vel[i] - (p.omega[i] * ri + p.omega[j] * rj).cross(&n),
                    };
                    let out = law.apply(&g, &mut ft[k], dt);
                    slots[k] = PairSlot {
                        force: out.force,
                        n_cross_ft: n.cross(&out.ft),
                    };
                    sums.strain_j += out.strain_j;
                    sums.friction_j += out.friction_j;
                    sums.damping_j += out.damping_j;
                }
                *chunk_out = local;
            });
    }

    /// Sum of this particle's contact contributions, in ascending list order.
    #[inline]
    pub fn gather(&self, i: usize, radius: f64) -> (Vec3, Vec3) {
        self.adjacency.gather(&self.slots, i, radius)
    }

    /// Rows `first..first + n` of the contact adjacency, checked for gathering.
    pub fn rows(&self, first: usize, n: usize) -> Rows<'_> {
        self.adjacency.rows(&self.slots, first, n)
    }

    /// Drop every contact of particle i (it was removed); returns the strain energy they held, J.
    pub fn release_particle(&mut self, i: usize, p: &Particles) -> f64 {
        let mut held = 0.0;
        for k in 0..self.pairs.len() {
            let (a, b) = (self.pairs[k].0 as usize, self.pairs[k].1 as usize);
            if a != i && b != i {
                continue;
            }
            let reach = p.radius[a] + p.radius[b];
            let overlap = reach - (p.pos[b] - p.pos[a]).norm();
            if overlap > 0.0 {
                let law = self.law_between(p, a, b);
                held += law.stored_energy(overlap, p.radius[a] * p.radius[b] / reach, &self.ft[k]);
            }
            self.ft[k] = Vec3::zeros();
        }
        held
    }

    /// Call `f(other, force on i)` for every contact of particle i that touches.
    pub fn for_each_touching(&self, i: usize, mut f: impl FnMut(usize, Vec3)) {
        for &e in self.adjacency.row(i) {
            let k = (e >> 1) as usize;
            let force = self.slots[k].force;
            if force == Vec3::zeros() {
                continue;
            }
            let (a, b) = self.pairs[k];
            // Slots hold the force on the pair's first particle.
            if a as usize == i {
                f(b as usize, force);
            } else {
                f(a as usize, -force);
            }
        }
    }

    /// Number of pairs currently touching.
    pub fn touching(&self) -> usize {
        self.slots
            .iter()
            .filter(|s| s.force != Vec3::zeros())
            .count()
    }
}
