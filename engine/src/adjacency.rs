//! Per-particle lists of the pair slots that touch it, for race-free gathering.
//!
//! Pair forces are computed in parallel, each into its own slot; every particle
//! then sums its slots in ascending slot order. That order depends only on the
//! pair list, never on the thread count, so results are bit-identical for any
//! number of threads.

use crate::particles::Vec3;

/// Compressed rows: `entries[start[i]..start[i+1]]` are particle i's slots, each
/// `slot << 1 | side`, side 0 when i is the pair's first particle, 1 when second.
#[derive(Clone, Debug, Default)]
pub struct Adjacency {
    pub start: Vec<u32>,
    pub entries: Vec<u32>,
}

impl Adjacency {
    pub fn build(n: usize, pairs: impl Iterator<Item = (u32, u32)> + Clone) -> Adjacency {
        let mut start = vec![0u32; n + 1];
        for (i, j) in pairs.clone() {
            start[i as usize + 1] += 1;
            start[j as usize + 1] += 1;
        }
        for k in 0..n {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut entries = vec![0u32; start[n] as usize];
        // Slots are visited in ascending order, so each row ends up sorted.
        for (s, (i, j)) in pairs.enumerate() {
            let s = s as u32;
            entries[fill[i as usize] as usize] = s << 1;
            fill[i as usize] += 1;
            entries[fill[j as usize] as usize] = (s << 1) | 1;
            fill[j as usize] += 1;
        }
        Adjacency { start, entries }
    }

    #[inline]
    pub fn row(&self, i: usize) -> &[u32] {
        &self.entries[self.start[i] as usize..self.start[i + 1] as usize]
    }

    /// Sum particle i's slots in ascending slot order: +force on a pair's first
    /// particle, −force on its second; moment: its own radius × Σ n × F_t.
    /// The side enters as a flip of the sign bit, not a branch (sides alternate
    /// unpredictably) nor a multiplication by ±1 (the same bits, more work).
    /// Always inlined: integration calls it per particle, and a call costs as
    /// much as a short row.
    #[inline(always)]
    pub fn gather(&self, slots: &[PairSlot], i: usize, radius: f64) -> (Vec3, Vec3) {
        let mut f = Vec3::zeros();
        let mut t = Vec3::zeros();
        for &e in self.row(i) {
            let s = &slots[(e >> 1) as usize];
            f += signed(&s.force, e);
            t += s.n_cross_ft;
        }
        (f, t * radius)
    }

    /// Sum particle i's moment slots in ascending slot order: +moment on a
    /// pair's first particle, −moment on its second.
    #[inline(always)]
    pub fn gather_moments(&self, moments: &[Vec3], i: usize) -> Vec3 {
        let mut t = Vec3::zeros();
        for &e in self.row(i) {
            t += signed(&moments[(e >> 1) as usize], e);
        }
        t
    }

    /// Rows `first..first + n` with the slots they index, checked once here
    /// (each row within the entries, every entry naming a slot) so that
    /// integration gathers a row without a bounds test per entry.
    /// Always inlined: its checks then compile for the caller's instruction set.
    #[inline(always)]
    pub fn rows<'a>(&'a self, slots: &'a [PairSlot], first: usize, n: usize) -> Rows<'a> {
        let start = &self.start[first..first + n + 1];
        let entries = &self.entries[..];
        // Folds, not short-circuits: the compiler vectorizes them.
        let ordered = start
            .windows(2)
            .fold(start[n] as usize <= entries.len(), |ok, w| {
                ok & (w[0] <= w[1])
            });
        assert!(
            ordered,
            "adjacency rows {first}..{} out of order",
            first + n
        );
        let named = &entries[start[0] as usize..start[n] as usize];
        let top = named.iter().fold(0, |m: u32, &e| m.max(e));
        assert!(
            named.is_empty() || ((top >> 1) as usize) < slots.len(),
            "adjacency entry past the {} slots",
            slots.len()
        );
        Rows {
            start,
            entries,
            slots,
        }
    }

    pub fn degree(&self, i: usize) -> usize {
        (self.start[i + 1] - self.start[i]) as usize
    }
}

/// Checked rows of an [`Adjacency`] and their slots ([`Adjacency::rows`]).
pub struct Rows<'a> {
    /// `start[k]..start[k + 1]` is row `first + k`; ordered and within `entries`.
    start: &'a [u32],
    entries: &'a [u32],
    /// Every entry of these rows names one of these.
    slots: &'a [PairSlot],
}

impl Rows<'_> {
    /// No row holds an entry.
    #[inline(always)]
    pub fn is_empty(&self) -> bool {
        self.start[0] == self.start[self.start.len() - 1]
    }

    /// [`Adjacency::gather`] of row `first + k`: the same sums in the same order.
    #[inline(always)]
    pub fn gather(&self, k: usize, radius: f64) -> (Vec3, Vec3) {
        let (a, b) = (self.start[k] as usize, self.start[k + 1] as usize);
        let mut f = Vec3::zeros();
        let mut t = Vec3::zeros();
        for x in a..b {
            // SAFETY: `rows` checked a <= b <= entries.len() for every row it
            // holds, and that every entry of them names one of `slots`.
            let e = unsafe { *self.entries.get_unchecked(x) };
            let s = unsafe { self.slots.get_unchecked((e >> 1) as usize) };
            f += signed(&s.force, e);
            t += s.n_cross_ft;
        }
        (f, t * radius)
    }
}

/// `v` for entry `e` on its pair's first particle, −`v` on its second: the
/// sign bit flipped, bit for bit what `v * -1.0` gives.
#[inline(always)]
fn signed(v: &Vec3, e: u32) -> Vec3 {
    let flip = ((e & 1) as u64) << 63;
    v.map(|x| f64::from_bits(x.to_bits() ^ flip))
}

/// Force on a pair's first particle and the moment factor n × F_t, whose product
/// with a particle's own radius is the moment on that particle (either side).
#[derive(Clone, Copy, Debug, Default)]
#[repr(C)]
pub struct PairSlot {
    pub force: Vec3,
    pub n_cross_ft: Vec3,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Random pairs among 50 particles (some with no pair) and random slots.
    fn scene() -> (Adjacency, Vec<PairSlot>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let pairs: Vec<(u32, u32)> = (0..300)
            .map(|_| (rng.random_range(0..40), rng.random_range(0..40)))
            .filter(|(i, j)| i != j)
            .collect();
        let mut v = || Vec3::new(rng.random(), rng.random(), rng.random()) - Vec3::repeat(0.5);
        let slots = (0..pairs.len())
            .map(|_| PairSlot {
                force: v(),
                n_cross_ft: v(),
            })
            .collect();
        (Adjacency::build(50, pairs.into_iter()), slots)
    }

    #[test]
    fn checked_rows_gather_the_same_bits() {
        let (adj, slots) = scene();
        for (first, n) in [(0, 50), (10, 17), (45, 5)] {
            let rows = adj.rows(&slots, first, n);
            for k in 0..n {
                let bits = |(f, t): (Vec3, Vec3)| {
                    f.iter()
                        .chain(t.iter())
                        .map(|x| x.to_bits())
                        .collect::<Vec<_>>()
                };
                assert_eq!(
                    bits(rows.gather(k, 1.5e-3)),
                    bits(adj.gather(&slots, first + k, 1.5e-3)),
                    "row {}",
                    first + k
                );
            }
        }
    }

    #[test]
    #[should_panic(expected = "adjacency entry past the")]
    fn rows_refuse_an_entry_past_the_slots() {
        let (adj, slots) = scene();
        adj.rows(&slots[..slots.len() - 1], 0, 50);
    }
}
