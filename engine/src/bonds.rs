//! Cohesive bonds: the seed's elastic–perfectly-brittle law (eq. 2–3).
//!
//! While intact: normal force kn·un (un = d − d0, positive in tension) and
//! tangential force kt·ut, ut accumulated incrementally from the relative
//! velocity of the contact points and kept in the current contact plane. The bond
//! breaks for good when kn·un > Rn (tension) or |kt·ut| > Rt (shear). Bonds are
//! created once, live in a static array and are broken in place.
use crate::adjacency::{Adjacency, PairSlot};
use crate::particles::{Particles, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Bonds are processed in chunks of this size. Fixed (not thread-dependent) so
/// per-chunk partial sums are added in the same order on any thread count.
pub const CHUNK: usize = 2048;

/// Static per-bond constants (SI): stiffnesses N/m, strengths N, d0 m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BondParams {
    pub i: u32,
    pub j: u32,
    pub kn: f64,
    pub kt: f64,
    /// Tensile strength as a force, N.
    pub rn: f64,
    /// Shear strength as a force, N.
    pub rt: f64,
    /// Centre distance at creation, m.
    pub d0: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum BreakMode {
    Tension,
    Shear,
    /// Broken because one of its particles was taken out of the simulation.
    Removed,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BreakEvent {
    pub bond: u32,
    pub mode: BreakMode,
    pub time_s: f64,
    /// Midpoint between the two centres at the break, m.
    pub position_m: [f64; 3],
    /// Strain energy the bond held when it broke, J.
    pub released_j: f64,
}

/// Per-chunk sums of one pass, added in chunk order afterwards.
#[derive(Clone, Copy, Debug, Default)]
pub struct BondChunkSums {
    pub breaks: u32,
    pub strain_j: f64,
}

#[derive(Clone, Debug, Default)]
pub struct Bonds {
    pub params: Vec<BondParams>,
    /// Tangential displacement, m, in the current contact plane.
    pub ut: Vec<Vec3>,
    pub intact: Vec<bool>,
    /// What broke this step: 0 none, 1 tension, 2 shear. Cleared when collected.
    pub broke: Vec<u8>,
    pub slots: Vec<PairSlot>,
    pub adjacency: Adjacency,
    pub events: Vec<BreakEvent>,
    pub intact_count: usize,
    /// Bonds taken out while the scene was built (a pre-cut groove); not part of any result.
    pub excluded: usize,
    sums: Vec<BondChunkSums>,
}

impl Bonds {
    /// Particles were appended after the bonds were made (tool spheres): they
    /// have no bonds, but every per-particle lookup must cover them.
    pub fn resize_particles(&mut self, n_particles: usize) {
        self.adjacency = Adjacency::build(n_particles, self.params.iter().map(|b| (b.i, b.j)));
    }

    pub fn new(n_particles: usize, params: Vec<BondParams>) -> Bonds {
        let m = params.len();
        let adjacency = Adjacency::build(n_particles, params.iter().map(|b| (b.i, b.j)));
        Bonds {
            ut: vec![Vec3::zeros(); m],
            intact: vec![true; m],
            broke: vec![0; m],
            slots: vec![PairSlot::default(); m],
            adjacency,
            events: Vec::new(),
            intact_count: m,
            excluded: 0,
            sums: vec![BondChunkSums::default(); m.div_ceil(CHUNK)],
            params,
        }
    }

    pub fn len(&self) -> usize {
        self.params.len()
    }

    /// Bonds the run started with.
    pub fn initial(&self) -> usize {
        self.params.len() - self.excluded
    }

    /// Bonds broken during the run.
    pub fn broken(&self) -> usize {
        self.initial() - self.intact_count
    }

    /// Forget the breaks so far: they belong to the scene's construction.
    pub fn exclude_broken(&mut self) {
        self.excluded = self.params.len() - self.intact_count;
        self.events.clear();
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Evaluate every bond into its slot. With `energy`, also sums the strain
    /// energy. Returns (number broken this step, strain energy J).
    pub fn compute(&mut self, p: &Particles, dt: f64, energy: bool) -> (u32, f64) {
        let params = &self.params;
        self.slots
            .par_chunks_mut(CHUNK)
            .zip(self.ut.par_chunks_mut(CHUNK))
            .zip(self.intact.par_chunks_mut(CHUNK))
            .zip(self.broke.par_chunks_mut(CHUNK))
            .zip(self.sums.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((((slots, ut), intact), broke), chunk_out))| {
                let base = c * CHUNK;
                let mut local = BondChunkSums::default();
                let sums = &mut local;
                for k in 0..slots.len() {
                    if !intact[k] {
                        slots[k] = PairSlot::default();
                        continue;
                    }
                    let b = &params[base + k];
                    let out = bond_law(b, p, &mut ut[k], dt);
                    match out {
                        BondOutcome::Intact(slot) => {
                            slots[k] = slot;
                            if energy {
                                sums.strain_j += strain_energy(b, p, &ut[k]);
                            }
                        }
                        BondOutcome::Broken(mode) => {
                            intact[k] = false;
                            broke[k] = mode as u8 + 1;
                            slots[k] = PairSlot::default();
                            sums.breaks += 1;
                        }
                    }
                }
                *chunk_out = local;
            });
        let mut breaks = 0;
        let mut strain = 0.0;
        for s in &self.sums {
            breaks += s.breaks;
            strain += s.strain_j;
        }
        (breaks, strain)
    }

    /// Record this step's breaks (ascending bond index) and return their pairs,
    /// booking the energy each bond gives up ([`released_energy`]).
    pub fn collect_breaks(&mut self, p: &Particles, time_s: f64, dt: f64) -> Vec<(u32, u32)> {
        let mut pairs = Vec::new();
        for c in 0..self.sums.len() {
            if self.sums[c].breaks == 0 {
                continue;
            }
            let end = ((c + 1) * CHUNK).min(self.params.len());
            for b in c * CHUNK..end {
                if self.broke[b] == 0 {
                    continue;
                }
                let mode = if self.broke[b] == 1 {
                    BreakMode::Tension
                } else {
                    BreakMode::Shear
                };
                self.broke[b] = 0;
                let bp = self.params[b];
                let mid = (p.pos[bp.i as usize] + p.pos[bp.j as usize]) * 0.5;
                self.events.push(BreakEvent {
                    bond: b as u32,
                    mode,
                    time_s,
                    position_m: [mid.x, mid.y, mid.z],
                    released_j: released_energy(&bp, p, &self.ut[b], dt),
                });
                self.intact_count -= 1;
                pairs.push((bp.i, bp.j));
            }
            self.sums[c].breaks = 0;
        }
        pairs
    }

    /// Break a bond from outside the law (its particle was removed).
    pub fn force_break(&mut self, b: usize, p: &Particles, time_s: f64) {
        if !self.intact[b] {
            return;
        }
        self.intact[b] = false;
        let bp = self.params[b];
        let mid = (p.pos[bp.i as usize] + p.pos[bp.j as usize]) * 0.5;
        self.events.push(BreakEvent {
            bond: b as u32,
            mode: BreakMode::Removed,
            time_s,
            position_m: [mid.x, mid.y, mid.z],
            released_j: strain_energy(&bp, p, &self.ut[b]),
        });
        self.intact_count -= 1;
    }

    /// Sum of this particle's bond contributions, in ascending bond order.
    #[inline]
    pub fn gather(&self, i: usize, radius: f64) -> (Vec3, Vec3) {
        self.adjacency.gather(&self.slots, i, radius)
    }

    /// Fraction of each particle's initial bonds that are broken (0 for none).
    pub fn damage(&self, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| {
                let row = self.adjacency.row(i);
                if row.is_empty() {
                    return 0.0;
                }
                let broken = row
                    .iter()
                    .filter(|&&e| !self.intact[(e >> 1) as usize])
                    .count();
                broken as f64 / row.len() as f64
            })
            .collect()
    }

    /// Number of intact bonds on particle i.
    pub fn intact_on(&self, i: usize) -> usize {
        self.adjacency
            .row(i)
            .iter()
            .filter(|&&e| self.intact[(e >> 1) as usize])
            .count()
    }
}

pub enum BondOutcome {
    Intact(PairSlot),
    Broken(BreakMode),
}

/// The shear displacement after this step: the accumulated one kept in the
/// current contact plane (normal `n`), plus this step's slip of the contact points.
#[inline(always)]
fn shear_after_step(b: &BondParams, p: &Particles, n: &Vec3, ut: &Vec3, dt: f64) -> Vec3 {
    let (i, j) = (b.i as usize, b.j as usize);
    // Relative velocity of j's contact point with respect to i's (half-step values).
    let vrel = p.vel[j] - p.vel[i] - (p.omega[i] * p.radius[i] + p.omega[j] * p.radius[j]).cross(n);
    let vt = vrel - n * n.dot(&vrel);
    (ut - n * n.dot(ut)) + vt * dt
}

/// The law for one bond: updates its tangential displacement and returns the slot.
#[inline(always)]
pub fn bond_law(b: &BondParams, p: &Particles, ut: &mut Vec3, dt: f64) -> BondOutcome {
    let d = p.pos[b.j as usize] - p.pos[b.i as usize];
    let dist = d.norm();
    let n = d / dist;
    let f_n = b.kn * (dist - b.d0);
    if f_n > b.rn {
        return BondOutcome::Broken(BreakMode::Tension);
    }
    let u = shear_after_step(b, p, &n, ut, dt);
    let ft = u * b.kt;
    if ft.norm_squared() > b.rt * b.rt {
        // `ut` keeps its last applied value: the release is booked from both.
        return BondOutcome::Broken(BreakMode::Shear);
    }
    *ut = u;
    BondOutcome::Intact(PairSlot {
        force: n * f_n + ft,
        n_cross_ft: n.cross(&ft),
    })
}

/// Energy a bond gives up when it breaks in this step: ½ k s_prev · s_now for
/// each spring, with s_prev its last applied state (positions x − v dt and the
/// stored shear) and s_now this step's. For central differences this is exactly
/// the drop of the conserved energy when a linear spring is removed.
fn released_energy(b: &BondParams, p: &Particles, ut_prev: &Vec3, dt: f64) -> f64 {
    let (i, j) = (b.i as usize, b.j as usize);
    let d = p.pos[j] - p.pos[i];
    let dist = d.norm();
    let n = d / dist;
    let un_now = dist - b.d0;
    let un_prev = (d - (p.vel[j] - p.vel[i]) * dt).norm() - b.d0;
    let ut_now = shear_after_step(b, p, &n, ut_prev, dt);
    0.5 * b.kn * un_prev * un_now + 0.5 * b.kt * ut_prev.dot(&ut_now)
}

/// ½ kn un² + ½ kt |ut|², J.
pub fn strain_energy(b: &BondParams, p: &Particles, ut: &Vec3) -> f64 {
    let un = (p.pos[b.j as usize] - p.pos[b.i as usize]).norm() - b.d0;
    0.5 * b.kn * un * un + 0.5 * b.kt * ut.norm_squared()
}
