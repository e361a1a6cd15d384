//! The plane's contact list: Verlet pairs without an intact bond, evaluated
//! with the shared [`ContactLaw`] on in-plane vectors; a breaking bond adds
//! its pair. Tangential histories survive rebuilds.
use super::discs::Discs;
use super::pair_loads::{PairIndex, PairLoad, PAIR_CHUNK};
use super::{flatten, lift, moment_y};
use crate::contact_law::{ContactGeometry, ContactLaw};
use crate::particles::{Motion, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The 3D law's linear stiffness is kn = stiffness_modulus · 2R*; the plane's
/// is kn = E t for every pair, so the law is built with stiffness_modulus =
/// E t and called with 2R* = 1 (R* = this).
pub const PLANE_R_EFF: f64 = 0.5;

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlaneContacts {
    pub law: ContactLaw,
    /// Sorted by (i, j) after each rebuild; pairs of broken bonds are appended.
    pub pairs: Vec<(u32, u32)>,
    /// Tangential force history on the pair's first disc (y = 0), N.
    pub ft: Vec<Vec3>,
    /// This step's loads and each disc's pairs: rebuilt, not checkpointed.
    #[serde(skip)]
    loads: Vec<PairLoad>,
    #[serde(skip)]
    index: PairIndex,
    /// The pair list changed since `index` was built.
    #[serde(skip)]
    index_stale: bool,
}

/// Strain held and energy dissipated by the contacts in one step, J.
#[derive(Clone, Copy, Debug, Default)]
pub struct ContactSums {
    pub strain_j: f64,
    pub friction_j: f64,
    pub damping_j: f64,
}

impl PlaneContacts {
    pub fn new(law: ContactLaw) -> PlaneContacts {
        PlaneContacts {
            law,
            pairs: Vec::new(),
            ft: Vec::new(),
            loads: Vec::new(),
            index: PairIndex::default(),
            index_stale: true,
        }
    }

    /// New pair list (sorted, intact-bonded pairs already left out); each pair
    /// that was listed keeps its history.
    pub fn rebuild(&mut self, pairs: Vec<(u32, u32)>) {
        let mut old: Vec<((u32, u32), Vec3)> = self
            .pairs
            .iter()
            .copied()
            .zip(self.ft.iter().copied())
            .filter(|(_, f)| *f != Vec3::zeros())
            .collect();
        old.sort_unstable_by_key(|(p, _)| *p);
        let mut ft = vec![Vec3::zeros(); pairs.len()];
        let mut k = 0;
        for (n, p) in pairs.iter().enumerate() {
            while k < old.len() && old[k].0 < *p {
                k += 1;
            }
            if k < old.len() && old[k].0 == *p {
                ft[n] = old[k].1;
            }
        }
        self.pairs = pairs;
        self.ft = ft;
        self.index_stale = true;
    }

    /// Pairs of bonds broken this step join the list (history zero).
    pub fn add_pairs(&mut self, pairs: &[(u32, u32)]) {
        for &p in pairs {
            self.pairs.push(p);
            self.ft.push(Vec3::zeros());
        }
        self.index_stale |= !pairs.is_empty();
    }

    /// Every listed pair evaluates the law (fixed chunks in parallel, their
    /// sums added in chunk order) and each disc gathers its pairs' loads in
    /// list order.
    pub fn compute(&mut self, d: &mut Discs, dt: f64) -> ContactSums {
        if self.index_stale || !self.index.covers(d.len()) {
            self.index = PairIndex::build(d.len(), self.pairs.iter().copied());
            self.index_stale = false;
        }
        self.loads.resize(self.pairs.len(), PairLoad::default());
        let (law, pairs, discs) = (self.law, &self.pairs, &*d);
        let chunks: Vec<ContactSums> = self
            .loads
            .par_chunks_mut(PAIR_CHUNK)
            .zip(self.ft.par_chunks_mut(PAIR_CHUNK))
            .enumerate()
            .map(|(c, (loads, ft))| {
                let mut s = ContactSums::default();
                for k in 0..loads.len() {
                    let (i, j) = pairs[c * PAIR_CHUNK + k];
                    loads[k] =
                        evaluate(&law, discs, i as usize, j as usize, &mut ft[k], dt, &mut s);
                }
                s
            })
            .collect();
        self.index.gather(&self.loads, d);
        let mut s = ContactSums::default();
        for c in &chunks {
            s.strain_j += c.strain_j;
            s.friction_j += c.friction_j;
            s.damping_j += c.damping_j;
        }
        s
    }

    /// Strain energy a pair at this overlap holds with no tangential history, J.
    pub fn stored_energy(&self, overlap: f64) -> f64 {
        self.law.stored_energy(overlap, PLANE_R_EFF, &Vec3::zeros())
    }
}

/// One pair at x(t): its load (inactive when apart or removed, which releases
/// any tangential history as friction), its energies added to `s`.
#[inline(always)]
fn evaluate(
    law: &ContactLaw,
    d: &Discs,
    i: usize,
    j: usize,
    ft: &mut Vec3,
    dt: f64,
    s: &mut ContactSums,
) -> PairLoad {
    let dx = d.pos[j] - d.pos[i];
    let (ri, rj) = (d.radius[i], d.radius[j]);
    let reach = ri + rj;
    let dist2 = dx.norm_squared();
    let removed = d.motion[i] == Motion::Removed || d.motion[j] == Motion::Removed;
    if dist2 >= reach * reach || removed {
        if *ft != Vec3::zeros() {
            s.friction_j += law.released_tangential_energy(ft, PLANE_R_EFF);
            *ft = Vec3::zeros();
        }
        return PairLoad::default();
    }
    let dist = dist2.sqrt();
    let n = dx / dist;
    let (mi, mj) = (d.mass[i], d.mass[j]);
    let g = ContactGeometry {
        n: lift(n),
        overlap: reach - dist,
        r_eff: PLANE_R_EFF,
        m_eff: mi * mj / (mi + mj),
        vrel: lift(super::bonds::contact_velocity(d, i, j, n)),
    };
    let out = law.apply(&g, ft, dt);
    let f = flatten(&out.force);
    s.strain_j += out.strain_j;
    s.friction_j += out.friction_j;
    s.damping_j += out.damping_j;
    PairLoad {
        f,
        torque_i: moment_y(n * ri, f),
        torque_j: moment_y(-n * rj, -f),
        active: true,
    }
}
