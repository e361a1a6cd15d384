//! Pair loads and their gather: the bond and contact stages evaluate their
//! pairs in parallel into one [`PairLoad`] each, then every disc adds the loads
//! of its pairs in ascending pair order ([`PairIndex`]). That is the order a
//! serial scatter over the pairs would add them in, so the result is the same
//! bit for bit whatever the thread count (as [`crate::bonds`] in 3D).
use super::discs::Discs;
use super::Vec2;
use crate::adjacency::Adjacency;
use rayon::prelude::*;

/// Pairs per parallel chunk (fixed: the chunk sums do not depend on the threads).
pub const PAIR_CHUNK: usize = 2048;
/// Discs per parallel chunk of the gather.
const DISC_CHUNK: usize = 1024;

/// What one pair applies this step: `f` on its first disc (−f on the second)
/// and the moment about y on each; nothing unless `active`.
#[derive(Clone, Copy, Debug, Default)]
pub struct PairLoad {
    pub f: Vec2,
    pub torque_i: f64,
    pub torque_j: f64,
    pub active: bool,
}

/// Each disc's pairs, ascending, as `pair << 1 | side` (1 if the disc is the
/// pair's second): the 3D mode's [`Adjacency`] over the pair list.
#[derive(Clone, Debug, Default)]
pub struct PairIndex(Adjacency);

impl PairIndex {
    /// The index of `pairs` over `n` discs (counting sort: linear time).
    pub fn build(n: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> PairIndex {
        PairIndex(Adjacency::build(n, pairs))
    }

    /// Built for `n` discs (a restored or new index is empty).
    pub fn covers(&self, n: usize) -> bool {
        self.0.start.len() == n + 1
    }

    /// Every disc adds its active pairs' loads, in ascending pair order.
    pub fn gather(&self, loads: &[PairLoad], d: &mut Discs) {
        d.force
            .par_chunks_mut(DISC_CHUNK)
            .zip(d.torque.par_chunks_mut(DISC_CHUNK))
            .enumerate()
            .for_each(|(c, (force, torque))| {
                for k in 0..force.len() {
                    let i = c * DISC_CHUNK + k;
                    for &e in self.0.row(i) {
                        let load = &loads[(e >> 1) as usize];
                        if !load.active {
                            continue;
                        }
                        if e & 1 == 0 {
                            force[k] += load.f;
                            torque[k] += load.torque_i;
                        } else {
                            force[k] -= load.f;
                            torque[k] += load.torque_j;
                        }
                    }
                }
            });
    }
}
