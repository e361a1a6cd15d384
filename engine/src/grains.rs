//! Grains (clumps) of a bonded rock (`rock.bond.grains`; Cho, Martin & Sego
//! 2007, Potyondy's grain-based model): the particles are partitioned into
//! grains and the bonds inside a grain are strengthened, so that after the
//! bonds between grains fail the irregular grains interlock.
//!
//! The partition is a Voronoi tessellation of seed points drawn from the
//! scenario's seed, uniformly over the rock region's bounding box at one per
//! grain volume π/6 · size³; each particle belongs to the seed nearest its
//! centre (ties to the lower seed index). Each particle's grain depends only
//! on its centre and the seeds, so the result is the same for any particle
//! order and thread count.
use crate::bonds::BondParams;
use crate::particles::Vec3;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use rockcut_proto::GrainSpec;

/// Mixed into the scenario seed so the grain seeds are a stream of their own
/// (independent of the packing's and the initial velocities' draws).
const GRAIN_STREAM: u64 = 0x0067_7261_696e_5eed;

/// Volume of one grain, m³: a sphere of diameter `size_m`.
pub fn grain_volume(size_m: f64) -> f64 {
    std::f64::consts::PI / 6.0 * size_m.powi(3)
}

/// The grain seeds of the box [lo, hi]: round(box volume / grain volume)
/// points (at least one), uniform in the box.
pub fn seed_points(lo: Vec3, hi: Vec3, size_m: f64, seed: u64) -> Vec<Vec3> {
    let extent = hi - lo;
    let volume = extent.x * extent.y * extent.z;
    let n = (volume / grain_volume(size_m)).round().max(1.0) as usize;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ GRAIN_STREAM);
    (0..n)
        .map(|_| {
            let u = Vec3::new(rng.random(), rng.random(), rng.random());
            lo + extent.component_mul(&u)
        })
        .collect()
}

/// Seeds binned on a cubic grid (cell side about the grain size), for the
/// nearest-seed search.
struct SeedGrid<'a> {
    seeds: &'a [Vec3],
    lo: Vec3,
    cell: f64,
    dims: [usize; 3],
    /// Seeds of cell c are `order[start[c]..start[c + 1]]` (ascending index).
    start: Vec<usize>,
    order: Vec<u32>,
}

impl<'a> SeedGrid<'a> {
    fn new(seeds: &'a [Vec3], lo: Vec3, hi: Vec3, cell: f64) -> SeedGrid<'a> {
        let extent = hi - lo;
        let dim = |e: f64| ((e / cell).ceil() as usize).max(1);
        let dims = [dim(extent.x), dim(extent.y), dim(extent.z)];
        let mut grid = SeedGrid {
            seeds,
            lo,
            cell,
            dims,
            start: vec![0; dims[0] * dims[1] * dims[2] + 1],
            order: Vec::with_capacity(seeds.len()),
        };
        // Counting sort by cell: stable, so each cell lists its seeds by index.
        let cells: Vec<usize> = seeds.iter().map(|s| grid.index(grid.coords(s))).collect();
        for &c in &cells {
            grid.start[c + 1] += 1;
        }
        for c in 0..grid.start.len() - 1 {
            grid.start[c + 1] += grid.start[c];
        }
        let mut fill = grid.start.clone();
        grid.order = vec![0; seeds.len()];
        for (k, &c) in cells.iter().enumerate() {
            grid.order[fill[c]] = k as u32;
            fill[c] += 1;
        }
        grid
    }

    /// The cell of a point, clamped to the grid.
    fn coords(&self, x: &Vec3) -> [usize; 3] {
        let q = |v: f64, n: usize| ((v / self.cell).floor().max(0.0) as usize).min(n - 1);
        let d = x - self.lo;
        [
            q(d.x, self.dims[0]),
            q(d.y, self.dims[1]),
            q(d.z, self.dims[2]),
        ]
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Index of the seed nearest `x` (the lower index on a tie). Cells are
    /// searched in rings of growing Chebyshev distance k around x's cell; a
    /// seed beyond ring k is at least k cells away, so the search stops once
    /// the best distance is within k · cell.
    fn nearest(&self, x: &Vec3) -> u32 {
        let c = self.coords(x);
        let mut best = (f64::INFINITY, u32::MAX);
        let max_ring = self.dims.iter().copied().max().unwrap_or(1);
        for k in 0..=max_ring {
            self.visit_ring(c, k, &mut |s| {
                let d2 = (self.seeds[s as usize] - x).norm_squared();
                if (d2, s) < best {
                    best = (d2, s);
                }
            });
            let reach = k as f64 * self.cell;
            if best.1 != u32::MAX && best.0 <= reach * reach {
                break;
            }
        }
        best.1
    }

    /// Every seed of the cells at Chebyshev distance exactly `k` from `c`.
    fn visit_ring(&self, c: [usize; 3], k: usize, f: &mut dyn FnMut(u32)) {
        let k = k as isize;
        let range = |a: usize, n: usize| {
            let a = a as isize;
            (a - k).max(0)..=(a + k).min(n as isize - 1)
        };
        for z in range(c[2], self.dims[2]) {
            for y in range(c[1], self.dims[1]) {
                for x in range(c[0], self.dims[0]) {
                    let ring = (x - c[0] as isize)
                        .abs()
                        .max((y - c[1] as isize).abs())
                        .max((z - c[2] as isize).abs());
                    if ring != k {
                        continue;
                    }
                    let cell = self.index([x as usize, y as usize, z as usize]);
                    for &s in &self.order[self.start[cell]..self.start[cell + 1]] {
                        f(s);
                    }
                }
            }
        }
    }
}

/// Each centre's grain: the index of its nearest seed of [`seed_points`]
/// over the box [lo, hi].
pub fn partition(centers: &[Vec3], lo: Vec3, hi: Vec3, size_m: f64, seed: u64) -> Vec<u32> {
    let seeds = seed_points(lo, hi, size_m, seed);
    let grid = SeedGrid::new(&seeds, lo, hi, size_m);
    centers.par_iter().map(|x| grid.nearest(x)).collect()
}

/// Number of distinct grains that hold at least one particle.
pub fn grain_count(grain: &[u32]) -> usize {
    let mut ids = grain.to_vec();
    ids.sort_unstable();
    ids.dedup();
    ids.len()
}

/// Strengthen (and stiffen) the bonds whose two particles share a grain;
/// returns how many there are.
pub fn strengthen_intra_grain(params: &mut [BondParams], grain: &[u32], g: &GrainSpec) -> usize {
    let mut intra = 0;
    for b in params
        .iter_mut()
        .filter(|b| grain[b.i as usize] == grain[b.j as usize])
    {
        b.rn *= g.strength_factor;
        b.rt *= g.strength_factor;
        b.kn *= g.stiffness_factor;
        b.kt *= g.stiffness_factor;
        intra += 1;
    }
    intra
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The grid search agrees with a brute-force nearest seed, ties included.
    #[test]
    fn grid_search_finds_the_brute_force_nearest_seed() {
        let (lo, hi) = (Vec3::zeros(), Vec3::new(0.03, 0.02, 0.01));
        let seeds = seed_points(lo, hi, 0.004, 3);
        let grid = SeedGrid::new(&seeds, lo, hi, 0.004);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..2000 {
            // Some points outside the box too (listed particles may lie there).
            let u = Vec3::new(rng.random(), rng.random(), rng.random()) * 1.2 - Vec3::repeat(0.1);
            let x = lo + (hi - lo).component_mul(&u);
            let brute = (0..seeds.len() as u32)
                .min_by(|&a, &b| {
                    let d = |s: u32| (seeds[s as usize] - x).norm_squared();
                    d(a).total_cmp(&d(b)).then(a.cmp(&b))
                })
                .unwrap();
            assert_eq!(grid.nearest(&x), brute);
        }
    }
}
