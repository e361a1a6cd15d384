//! Neighbour search: a uniform cell grid and Verlet lists with a skin.
//!
//! Cells are at least `2 r_max + skin` wide, so every pair within reach of any two
//! radii lies in adjacent cells whatever the radius ratio (1:8 included); the cost
//! stays linear in N, with a constant that grows with the ratio. Lists are rebuilt
//! only when the particles may have moved more than half the skin.
use crate::particles::{Particles, Vec3};
use rayon::prelude::*;

/// Largest number of cells along one axis: particles that fly far away enlarge the
/// cells (still correct, only slower) instead of the grid's memory.
const MAX_CELLS_PER_AXIS: usize = 1024;

/// A grid over the active particles, rebuilt with each Verlet list.
#[derive(Clone, Debug, Default)]
pub struct CellGrid {
    pub origin: Vec3,
    pub cell: f64,
    pub dims: [usize; 3],
    /// `start[c]..start[c+1]` indexes `items` for cell c.
    pub start: Vec<u32>,
    pub items: Vec<u32>,
}

impl CellGrid {
    /// Bin the active particles; `reach` is the largest centre distance of interest.
    pub fn build(p: &Particles, reach: f64) -> CellGrid {
        let active: Vec<u32> = (0..p.len() as u32)
            .filter(|&i| p.is_active(i as usize))
            .collect();
        let mut lo = Vec3::repeat(f64::INFINITY);
        let mut hi = Vec3::repeat(f64::NEG_INFINITY);
        for &i in &active {
            lo = lo.inf(&p.pos[i as usize]);
            hi = hi.sup(&p.pos[i as usize]);
        }
        if active.is_empty() {
            lo = Vec3::zeros();
            hi = Vec3::zeros();
        }
        let extent = (hi - lo).max();
        let cell = reach
            .max(extent / MAX_CELLS_PER_AXIS as f64)
            .max(f64::MIN_POSITIVE);
        let mut dims = [1usize; 3];
        for k in 0..3 {
            dims[k] = (((hi[k] - lo[k]) / cell).floor() as usize + 1).min(MAX_CELLS_PER_AXIS);
        }
        let mut grid = CellGrid {
            origin: lo,
            cell,
            dims,
            start: Vec::new(),
            items: Vec::new(),
        };
        let ncell = dims[0] * dims[1] * dims[2];
        let mut count = vec![0u32; ncell + 1];
        let cells: Vec<u32> = active
            .iter()
            .map(|&i| grid.cell_of(&p.pos[i as usize]) as u32)
            .collect();
        for &c in &cells {
            count[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; active.len()];
        for (k, &c) in cells.iter().enumerate() {
            items[fill[c as usize] as usize] = active[k];
            fill[c as usize] += 1;
        }
        grid.start = count;
        grid.items = items;
        grid
    }

    pub fn coords(&self, x: &Vec3) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..3 {
            let f = ((x[k] - self.origin[k]) / self.cell).floor();
            c[k] = if f > 0.0 {
                (f as usize).min(self.dims[k] - 1)
            } else {
                0
            };
        }
        c
    }

    pub fn cell_of(&self, x: &Vec3) -> usize {
        let c = self.coords(x);
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Call `f(j)` for every particle in the cells overlapping the box [lo, hi].
    pub fn for_each_in_box(&self, lo: &Vec3, hi: &Vec3, mut f: impl FnMut(u32)) {
        let a = self.coords(lo);
        let b = self.coords(hi);
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                for x in a[0]..=b[0] {
                    let c = (z * self.dims[1] + y) * self.dims[0] + x;
                    for &j in &self.items[self.start[c] as usize..self.start[c + 1] as usize] {
                        f(j);
                    }
                }
            }
        }
    }
}

/// All active pairs (i < j) with |x_i - x_j| < r_i + r_j + skin, sorted by (i, j).
/// Deterministic: each i collects its partners independently, then lists are
/// concatenated in i order.
pub fn verlet_pairs(p: &Particles, grid: &CellGrid, skin: f64) -> Vec<(u32, u32)> {
    let n = p.len();
    let chunk = 1024;
    let parts: Vec<Vec<(u32, u32)>> = (0..n.div_ceil(chunk))
        .into_par_iter()
        .map(|c| {
            let mut out = Vec::new();
            let mut mine = Vec::new();
            for i in c * chunk..((c + 1) * chunk).min(n) {
                if !p.is_active(i) {
                    continue;
                }
                let xi = p.pos[i];
                let ri = p.radius[i];
                let r = Vec3::repeat(grid.cell);
                mine.clear();
                grid.for_each_in_box(&(xi - r), &(xi + r), |j| {
                    let ju = j as usize;
                    if ju > i {
                        let cut = ri + p.radius[ju] + skin;
                        if (p.pos[ju] - xi).norm_squared() < cut * cut {
                            mine.push(j);
                        }
                    }
                });
                mine.sort_unstable();
                out.extend(mine.iter().map(|&j| (i as u32, j)));
            }
            out
        })
        .collect();
    parts.concat()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn random_particles(n: usize, rmin: f64, rmax: f64, size: f64, seed: u64) -> Particles {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut p = Particles::default();
        for _ in 0..n {
            let x = Vec3::new(
                rng.random::<f64>(),
                rng.random::<f64>(),
                rng.random::<f64>(),
            ) * size;
            p.push(x, rng.random_range(rmin..=rmax), 0, 1000.0);
        }
        p
    }

    fn brute(p: &Particles, skin: f64) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        for i in 0..p.len() {
            for j in i + 1..p.len() {
                let cut = p.radius[i] + p.radius[j] + skin;
                if (p.pos[j] - p.pos[i]).norm_squared() < cut * cut {
                    out.push((i as u32, j as u32));
                }
            }
        }
        out
    }

    #[test]
    fn verlet_pairs_match_brute_force_at_radius_ratio_1_to_8() {
        // Dense enough that many small spheres overlap large ones.
        let p = random_particles(3000, 0.001, 0.008, 0.1, 3);
        let skin = 0.0002;
        let grid = CellGrid::build(&p, 2.0 * p.max_radius() + skin);
        let fast = verlet_pairs(&p, &grid, skin);
        let slow = brute(&p, skin);
        assert!(
            slow.len() > 3000,
            "test scene too sparse: {} pairs",
            slow.len()
        );
        assert_eq!(fast, slow);
    }

    #[test]
    fn removed_particles_are_not_listed() {
        let mut p = random_particles(500, 0.002, 0.003, 0.05, 9);
        for i in (0..500).step_by(3) {
            p.remove(i);
        }
        let grid = CellGrid::build(&p, 2.0 * p.max_radius());
        let pairs = verlet_pairs(&p, &grid, 0.0);
        assert!(!pairs.is_empty());
        assert!(pairs.iter().all(|&(i, j)| i % 3 != 0 && j % 3 != 0));
    }

    #[test]
    fn a_far_escapee_does_not_blow_up_the_grid() {
        let mut p = random_particles(200, 0.002, 0.003, 0.05, 1);
        p.pos[7] = Vec3::new(1e6, -1e6, 3e5);
        let grid = CellGrid::build(&p, 2.0 * p.max_radius());
        assert!(grid.dims.iter().all(|&d| d <= MAX_CELLS_PER_AXIS));
        assert_eq!(verlet_pairs(&p, &grid, 0.0), brute(&p, 0.0));
    }
}
