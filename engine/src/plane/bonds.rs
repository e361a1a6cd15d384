//! The plane's bonds: the seed's elastic–perfectly-brittle law (eq. 2–3) on
//! discs. Normal force kn·un (un = d − d0, tension positive) along n, shear
//! force kt·ut along the tangent, ut accumulated from the relative velocity of
//! the contact points; broken for good when kn·un > Rn or |kt·ut| exceeds the
//! shear limit (the 3D law's [`ShearStrength`], constant or Mohr–Coulomb).
//! With the parallel law the bond also carries a bending moment
//! ([`super::bending`]) and its tension test is on the section's fibre stress.
use super::bending::{BondBend, PlaneBondLaw};
use super::discs::Discs;
use super::pair_loads::{PairIndex, PairLoad, PAIR_CHUNK};
use super::{moment_y, spin_cross, Vec2};
use crate::bond_laws::strength::ShearStrength;
use crate::bonds::BreakMode;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Constants of one bond, SI (as [`crate::bonds::BondParams`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneBond {
    pub i: u32,
    pub j: u32,
    pub kn: f64,
    pub kt: f64,
    pub rn: f64,
    pub rt: f64,
    pub d0: f64,
}

/// One broken bond.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneBreak {
    pub bond: u32,
    pub time_s: f64,
    pub mode: BreakMode,
    pub released_j: f64,
}

/// Shear strength of the scene: constant or Mohr–Coulomb (tan φ_b).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlaneStrength {
    pub tan_phi: f64,
}

impl ShearStrength for PlaneStrength {
    #[inline(always)]
    fn limit(&self, rt: f64, f_n: f64) -> f64 {
        if self.tan_phi == 0.0 {
            crate::bond_laws::strength::Constant.limit(rt, f_n)
        } else {
            crate::bond_laws::strength::MohrCoulomb {
                tan_phi: self.tan_phi,
            }
            .limit(rt, f_n)
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PlaneBonds {
    pub params: Vec<PlaneBond>,
    /// Tangential displacement (along the current tangent), m.
    pub ut: Vec<f64>,
    pub intact: Vec<bool>,
    pub strength: PlaneStrength,
    pub law: PlaneBondLaw,
    /// Each bond's half-width and bending rotation (zeros, unused, unless
    /// `law` is parallel).
    pub bend: Vec<BondBend>,
    pub events: Vec<PlaneBreak>,
    /// This step's loads and each disc's bonds: rebuilt, not checkpointed.
    #[serde(skip)]
    loads: Vec<PairLoad>,
    #[serde(skip)]
    index: PairIndex,
}

/// A bond that breaks this step: its index, how, the energy it releases.
type Breaking = (usize, BreakMode, f64);

/// One chunk's strain energy and breaks (ascending bond order).
#[derive(Default)]
struct ChunkOut {
    strain_j: f64,
    breaks: Vec<Breaking>,
}

/// What the bond stage returns: strain at x(t) (measured steps) and the pairs
/// of the bonds broken this step, with the energy they released.
#[derive(Debug, Default)]
pub struct BondStage {
    pub strain_j: f64,
    pub released_j: f64,
    pub broken_pairs: Vec<(u32, u32)>,
}

/// Relative velocity of j's contact point with respect to i's, m/s.
#[inline(always)]
pub fn contact_velocity(d: &Discs, i: usize, j: usize, n: Vec2) -> Vec2 {
    d.vel[j] - d.vel[i] + spin_cross(d.omega[j], -n * d.radius[j])
        - spin_cross(d.omega[i], n * d.radius[i])
}

impl PlaneBonds {
    pub fn new(params: Vec<PlaneBond>, strength: PlaneStrength) -> PlaneBonds {
        let n = params.len();
        PlaneBonds {
            params,
            ut: vec![0.0; n],
            intact: vec![true; n],
            strength,
            law: PlaneBondLaw::ElasticBrittle,
            bend: vec![BondBend::default(); n],
            events: Vec::new(),
            loads: Vec::new(),
            index: PairIndex::default(),
        }
    }

    /// The parallel law with these half-widths r_b (m), one per bond.
    pub fn with_parallel(mut self, r_b: Vec<f64>) -> PlaneBonds {
        assert_eq!(r_b.len(), self.params.len(), "one half-width per bond");
        self.law = PlaneBondLaw::Parallel;
        self.bend = r_b
            .into_iter()
            .map(|r_b| BondBend { r_b, theta: 0.0 })
            .collect();
        self
    }

    /// k_bend of bond `k` (0 for the seed's law), N·m/rad.
    pub fn bending_stiffness(&self, k: usize) -> f64 {
        match self.law {
            PlaneBondLaw::ElasticBrittle => 0.0,
            PlaneBondLaw::Parallel => self.bend[k].stiffness(self.params[k].kn),
        }
    }

    pub fn len(&self) -> usize {
        self.params.len()
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    pub fn broken(&self) -> usize {
        self.events.len()
    }

    /// Every intact bond adds its force and moments to the discs' loads
    /// (evaluated in fixed chunks in parallel, gathered per disc in bond
    /// order); a bond that breaks this step adds nothing and books
    /// ½ kn un(t−dt) un(t) + ½ kt ut(t−dt) ut(t) as released.
    pub fn compute(&mut self, d: &mut Discs, time_s: f64, dt: f64, measure: bool) -> BondStage {
        if !self.index.covers(d.len()) {
            self.index = PairIndex::build(d.len(), self.params.iter().map(|b| (b.i, b.j)));
        }
        self.loads.resize(self.params.len(), PairLoad::default());
        let (params, strength, discs) = (&self.params, &self.strength, &*d);
        let parallel = self.law == PlaneBondLaw::Parallel;
        let chunks: Vec<ChunkOut> = self
            .loads
            .par_chunks_mut(PAIR_CHUNK)
            .zip(self.ut.par_chunks_mut(PAIR_CHUNK))
            .zip(self.intact.par_chunks_mut(PAIR_CHUNK))
            .zip(self.bend.par_chunks_mut(PAIR_CHUNK))
            .enumerate()
            .map(|(c, (((loads, ut), intact), bend))| {
                let base = c * PAIR_CHUNK;
                let mut out = ChunkOut::default();
                for k in 0..loads.len() {
                    loads[k].active = false;
                    if !intact[k] {
                        continue;
                    }
                    let b = &params[base + k];
                    let bend_k = parallel.then_some(&mut bend[k]);
                    match evaluate(b, strength, discs, (&mut ut[k], bend_k), dt) {
                        Ok((load, strain)) => {
                            loads[k] = load;
                            if measure {
                                out.strain_j += strain;
                            }
                        }
                        Err((mode, released)) => {
                            intact[k] = false;
                            out.breaks.push((base + k, mode, released));
                        }
                    }
                }
                out
            })
            .collect();
        self.index.gather(&self.loads, d);
        self.book(chunks, time_s)
    }

    /// The chunks' strain (in chunk order) and breaks (in bond order).
    fn book(&mut self, chunks: Vec<ChunkOut>, time_s: f64) -> BondStage {
        let mut out = BondStage::default();
        for c in chunks {
            out.strain_j += c.strain_j;
            for (k, mode, released) in c.breaks {
                let b = &self.params[k];
                self.events.push(PlaneBreak {
                    bond: k as u32,
                    time_s,
                    mode,
                    released_j: released,
                });
                out.released_j += released;
                out.broken_pairs.push((b.i, b.j));
            }
        }
        out
    }

    /// Bonds per disc that are still intact.
    pub fn intact_on(&self, n: usize) -> Vec<u32> {
        let mut count = vec![0; n];
        for (b, &ok) in self.params.iter().zip(&self.intact) {
            if ok {
                count[b.i as usize] += 1;
                count[b.j as usize] += 1;
            }
        }
        count
    }

    /// Bonds per disc at the start.
    pub fn degree(&self, n: usize) -> Vec<u32> {
        let mut count = vec![0; n];
        for b in &self.params {
            count[b.i as usize] += 1;
            count[b.j as usize] += 1;
        }
        count
    }
}

/// One intact bond at x(t): its load and strain energy, or how it breaks and
/// the energy it releases (its `ut` and θ_b are then left at the last intact
/// values). `bend` is the bond's bending state under the parallel law.
#[inline(always)]
fn evaluate(
    b: &PlaneBond,
    strength: &PlaneStrength,
    d: &Discs,
    (ut_k, bend): (&mut f64, Option<&mut BondBend>),
    dt: f64,
) -> Result<(PairLoad, f64), (BreakMode, f64)> {
    let (i, j) = (b.i as usize, b.j as usize);
    let dx = d.pos[j] - d.pos[i];
    let dist = dx.norm();
    let n = dx / dist;
    let t = Vec2::new(-n.y, n.x);
    let un = dist - b.d0;
    let f_n = b.kn * un;
    let ut = *ut_k + contact_velocity(d, i, j, n).dot(&t) * dt;
    let f_t = b.kt * ut;
    let limit = strength.limit(b.rt, f_n);
    // Under the parallel law: θ_b(t), M and the fibre's σ A; else F_n alone.
    let (theta, k_bend, moment, tension) = match &bend {
        Some(bb) => {
            let theta = bb.theta + (d.omega[j] - d.omega[i]) * dt;
            let k_bend = bb.stiffness(b.kn);
            let m = k_bend * theta;
            (theta, k_bend, m, bb.tension_load(f_n, m))
        }
        None => (0.0, 0.0, 0.0, f_n),
    };
    let mode = if tension > b.rn {
        Some(BreakMode::Tension)
    } else if f_t.abs() > limit {
        Some(BreakMode::Shear)
    } else {
        None
    };
    if let Some(mode) = mode {
        let un_prev = (dx - (d.vel[j] - d.vel[i]) * dt).norm() - b.d0;
        let mut released = 0.5 * b.kn * un_prev * un + 0.5 * b.kt * *ut_k * ut;
        if let Some(bb) = &bend {
            released += 0.5 * k_bend * bb.theta * theta;
        }
        return Err((mode, released));
    }
    *ut_k = ut;
    let f = n * f_n + t * f_t;
    let mut load = PairLoad {
        f,
        torque_i: moment_y(n * d.radius[i], f),
        torque_j: moment_y(-n * d.radius[j], -f),
        active: true,
    };
    let mut strain = 0.5 * b.kn * un * un + 0.5 * b.kt * ut * ut;
    if let Some(bb) = bend {
        bb.theta = theta;
        load.torque_i += moment;
        load.torque_j -= moment;
        strain += 0.5 * k_bend * theta * theta;
    }
    Ok((load, strain))
}
