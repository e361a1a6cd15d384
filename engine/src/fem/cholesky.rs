//! Sparse Cholesky factor P A Pᵀ = L Lᵀ of a symmetric positive definite
//! matrix, for systems whose matrix stays constant over many right-hand sides
//! (the coupling's multiplier system while its links do not change): factorised
//! once, each solve is then two triangular sweeps.
//!
//! Ordering: minimum degree on the explicit elimination graph, ties to the
//! lower index, so the order — and every result — is deterministic. A pivot's
//! neighbours when it is eliminated are exactly the rows of its factor column,
//! so the ordering also gives the factor's pattern. Numeric factorisation:
//! right-looking, column by column in pivot order. Serial throughout: the
//! result does not depend on the thread count.
use crate::particles::Vec3;
use std::collections::BTreeSet;

#[derive(Clone, Debug, Default)]
pub struct SparseCholesky {
    /// `order[k]`: the original index eliminated k-th.
    order: Vec<u32>,
    /// Column k of L below the diagonal: `rows` (pivot positions, ascending)
    /// and `vals` from `col_start[k]` to `col_start[k + 1]`.
    col_start: Vec<u32>,
    rows: Vec<u32>,
    vals: Vec<f64>,
    /// 1 / L_kk.
    inv_diag: Vec<f64>,
    /// The same entries by rows (columns ascending), so the forward sweep
    /// gathers instead of scattering.
    row_start: Vec<u32>,
    cols: Vec<u32>,
    row_vals: Vec<f64>,
}

/// Scratch of [`SparseCholesky::solve`], kept so a step does not allocate.
#[derive(Clone, Debug, Default)]
pub struct SolveScratch {
    xyz: Vec<[f64; 3]>,
}

impl SparseCholesky {
    /// Factorise A given by rows: `a[i]` lists (j, a_ij) of row i, the diagonal
    /// included; pattern and values symmetric, duplicates summed. Errors if A is
    /// not positive definite (names the pivot).
    pub fn factor(a: &[Vec<(u32, f64)>]) -> Result<SparseCholesky, String> {
        let n = a.len();
        let adj: Vec<Vec<u32>> = (0..n)
            .map(|i| {
                let mut r: Vec<u32> = a[i]
                    .iter()
                    .map(|e| e.0)
                    .filter(|&j| j as usize != i)
                    .collect();
                r.sort_unstable();
                r.dedup();
                r
            })
            .collect();
        let (order, patterns) = minimum_degree(adj);
        let mut pos = vec![0u32; n];
        for (k, &p) in order.iter().enumerate() {
            pos[p as usize] = k as u32;
        }
        let mut f = SparseCholesky {
            col_start: vec![0],
            ..Default::default()
        };
        for pat in &patterns {
            let start = f.rows.len();
            f.rows.extend(pat.iter().map(|&i| pos[i as usize]));
            f.rows[start..].sort_unstable();
            f.col_start.push(f.rows.len() as u32);
        }
        f.vals = vec![0.0; f.rows.len()];
        let mut diag = vec![0.0; n];
        for (k, &p) in order.iter().enumerate() {
            let (s, e) = f.col(k);
            for &(j, v) in &a[p as usize] {
                let r = pos[j as usize] as usize;
                if r == k {
                    diag[k] += v;
                } else if r > k {
                    let at = f.rows[s..e].binary_search(&(r as u32)).expect("pattern");
                    f.vals[s + at] += v;
                }
            }
        }
        f.order = order;
        f.numeric(diag)?;
        f.fill_rows();
        Ok(f)
    }

    pub fn len(&self) -> usize {
        self.order.len()
    }

    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// Entries of L below the diagonal.
    pub fn factor_entries(&self) -> usize {
        self.rows.len()
    }

    #[inline]
    fn col(&self, k: usize) -> (usize, usize) {
        (self.col_start[k] as usize, self.col_start[k + 1] as usize)
    }

    /// Right-looking elimination: scale column k, then subtract its outer
    /// product from the later columns (each of its rows below j lies in
    /// column j's pattern: the pivot's neighbours became a clique).
    fn numeric(&mut self, mut diag: Vec<f64>) -> Result<(), String> {
        let n = diag.len();
        self.inv_diag = vec![0.0; n];
        let mut at = vec![0u32; n];
        for k in 0..n {
            if !(diag[k] > 0.0) || !diag[k].is_finite() {
                return Err(format!(
                    "matrix not positive definite at pivot {} (row {})",
                    k, self.order[k]
                ));
            }
            let inv = 1.0 / diag[k].sqrt();
            self.inv_diag[k] = inv;
            let (s, e) = self.col(k);
            for v in &mut self.vals[s..e] {
                *v *= inv;
            }
            for jj in s..e {
                let j = self.rows[jj] as usize;
                let ljk = self.vals[jj];
                diag[j] -= ljk * ljk;
                let (js, je) = self.col(j);
                for idx in js..je {
                    at[self.rows[idx] as usize] = idx as u32;
                }
                for ii in jj + 1..e {
                    let i = self.rows[ii] as usize;
                    self.vals[at[i] as usize] -= self.vals[ii] * ljk;
                }
            }
        }
        Ok(())
    }

    /// The factor by rows, from its columns.
    fn fill_rows(&mut self) {
        let n = self.len();
        let mut count = vec![0u32; n + 1];
        for &r in &self.rows {
            count[r as usize + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let mut next = count.clone();
        self.cols = vec![0; self.rows.len()];
        self.row_vals = vec![0.0; self.rows.len()];
        for k in 0..n {
            let (s, e) = self.col(k);
            for idx in s..e {
                let r = self.rows[idx] as usize;
                let at = next[r] as usize;
                self.cols[at] = k as u32;
                self.row_vals[at] = self.vals[idx];
                next[r] += 1;
            }
        }
        self.row_start = count;
    }

    /// x = A⁻¹ b for three right-hand sides at once (the components of `b`).
    pub fn solve(&self, b: &[Vec3], x: &mut [Vec3], s: &mut SolveScratch) {
        self.sweeps(b, [0, 1, 2], &mut s.xyz);
        for (&p, w) in self.order.iter().zip(&s.xyz) {
            x[p as usize] = Vec3::new(w[0], w[1], w[2]);
        }
    }

    /// L y = P b, then Lᵀ (P x) = y, for the components `comps` of `b`; the
    /// result in pivot order in `work`.
    fn sweeps<const K: usize>(&self, b: &[Vec3], comps: [usize; K], work: &mut Vec<[f64; K]>) {
        work.clear();
        work.extend(self.order.iter().map(|&p| comps.map(|c| b[p as usize][c])));
        for k in 0..self.len() {
            let (s, e) = (self.row_start[k] as usize, self.row_start[k + 1] as usize);
            let known = gathered(&self.cols[s..e], &self.row_vals[s..e], work);
            work[k] = std::array::from_fn(|i| (work[k][i] - known[i]) * self.inv_diag[k]);
        }
        for k in (0..self.len()).rev() {
            let (s, e) = self.col(k);
            let known = gathered(&self.rows[s..e], &self.vals[s..e], work);
            work[k] = std::array::from_fn(|i| (work[k][i] - known[i]) * self.inv_diag[k]);
        }
    }
}

/// Σ l · work[c] over one row (or column) of the factor, in two interleaved
/// partial sums: a sweep is a chain of dependent additions otherwise, bound
/// by their latency, not by the arithmetic.
#[inline(always)]
fn gathered<const K: usize>(at: &[u32], vals: &[f64], work: &[[f64; K]]) -> [f64; K] {
    let (mut even, mut odd) = ([0.0; K], [0.0; K]);
    let (pairs, vals2) = (at.chunks_exact(2), vals.chunks_exact(2));
    let rest = pairs.remainder().iter().zip(vals2.remainder());
    for (c, l) in pairs.zip(vals2) {
        let (w0, w1) = (work[c[0] as usize], work[c[1] as usize]);
        for i in 0..K {
            even[i] += w0[i] * l[0];
            odd[i] += w1[i] * l[1];
        }
    }
    for (&c, &l) in rest {
        let w = work[c as usize];
        for i in 0..K {
            even[i] += w[i] * l;
        }
    }
    std::array::from_fn(|i| even[i] + odd[i])
}

/// Minimum-degree order of the graph `adj` (sorted neighbour lists, no self
/// loops), with each pivot's neighbours at its elimination (original indices).
fn minimum_degree(mut adj: Vec<Vec<u32>>) -> (Vec<u32>, Vec<Vec<u32>>) {
    let n = adj.len();
    let mut queue: BTreeSet<(u32, u32)> = (0..n).map(|i| (adj[i].len() as u32, i as u32)).collect();
    let (mut order, mut patterns) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut merged = Vec::new();
    while let Some((_, p)) = queue.pop_first() {
        let nb = std::mem::take(&mut adj[p as usize]);
        for &u in &nb {
            let list = &mut adj[u as usize];
            queue.remove(&(list.len() as u32, u));
            // adj[u] ∪ nb, less p and u, both sorted.
            merged.clear();
            let (mut i, mut j) = (0, 0);
            while i < list.len() || j < nb.len() {
                let next = match (list.get(i), nb.get(j)) {
                    (Some(&a), Some(&b)) if a == b => {
                        i += 1;
                        j += 1;
                        a
                    }
                    (Some(&a), Some(&b)) if a < b => {
                        i += 1;
                        a
                    }
                    (Some(&a), None) => {
                        i += 1;
                        a
                    }
                    (_, Some(&b)) => {
                        j += 1;
                        b
                    }
                    (None, None) => unreachable!(),
                };
                if next != p && next != u {
                    merged.push(next);
                }
            }
            std::mem::swap(list, &mut merged);
            queue.insert((list.len() as u32, u));
        }
        order.push(p);
        patterns.push(nb);
    }
    (order, patterns)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2-D grid Laplacian plus a diagonal shift: SPD, with fill.
    fn grid(nx: usize, ny: usize) -> Vec<Vec<(u32, f64)>> {
        let id = |x: usize, y: usize| (x + nx * y) as u32;
        let mut a = vec![Vec::new(); nx * ny];
        for y in 0..ny {
            for x in 0..nx {
                let i = id(x, y) as usize;
                a[i].push((i as u32, 4.5 + 0.01 * i as f64));
                if x > 0 {
                    a[i].push((id(x - 1, y), -1.0));
                }
                if x + 1 < nx {
                    a[i].push((id(x + 1, y), -1.0));
                }
                if y > 0 {
                    a[i].push((id(x, y - 1), -1.0));
                }
                if y + 1 < ny {
                    a[i].push((id(x, y + 1), -1.0));
                }
            }
        }
        a
    }

    fn times(a: &[Vec<(u32, f64)>], x: &[Vec3]) -> Vec<Vec3> {
        a.iter()
            .map(|row| row.iter().map(|&(j, v)| x[j as usize] * v).sum())
            .collect()
    }

    #[test]
    fn solves_a_grid_laplacian_to_round_off() {
        let a = grid(23, 17);
        let f = SparseCholesky::factor(&a).unwrap();
        let x0: Vec<Vec3> = (0..a.len())
            .map(|i| {
                Vec3::new(
                    (i as f64).sin(),
                    (0.3 * i as f64).cos(),
                    1.0 + (i % 7) as f64,
                )
            })
            .collect();
        let b = times(&a, &x0);
        let (mut x, mut work) = (vec![Vec3::zeros(); a.len()], SolveScratch::default());
        f.solve(&b, &mut x, &mut work);
        let err = x
            .iter()
            .zip(&x0)
            .map(|(p, q)| (p - q).amax())
            .fold(0.0, f64::max);
        assert!(err < 1e-12, "max error {err}");
        // Minimum degree keeps the fill far below the dense n²/2.
        assert!(
            f.factor_entries() < a.len() * 40,
            "fill {}",
            f.factor_entries()
        );
    }

    #[test]
    fn an_indefinite_matrix_is_refused() {
        let mut a = grid(4, 4);
        a[5][0].1 = -3.0;
        let e = SparseCholesky::factor(&a).unwrap_err();
        assert!(e.contains("not positive definite"), "{e}");
    }
}
