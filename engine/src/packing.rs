//! Dense random sphere packing, deterministic from a seed.
//!
//! Method (soft-sphere collective rearrangement): draw radii and put centres
//! uniformly at random at a solid fraction above jamming ([`TARGET_FRACTION`]),
//! then minimise the overlap energy `sum(overlap^2)` with FIRE (Jacobi forces:
//! every sphere sums its own neighbour list in a fixed order, so the result does
//! not depend on rayon's scheduling). While the packing stays jammed the radii are
//! shrunk by a common factor. Finally centres are clamped inside the walls and
//! all radii are scaled by the one factor that removes every remaining overlap.
//!
//! Only `+ - * / sqrt` feed the output (no libm transcendental), so the result is
//! bit-identical across runs, thread counts and IEEE-754 machines.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

type V3 = Vector3<f64>;

/// Solid fraction the spheres are drawn for. Above the jamming fraction of a
/// walled polydisperse packing, so relaxation jams instead of leaving gaps.
pub const TARGET_FRACTION: f64 = 0.65;
/// Largest accepted `r_max / r_min`: the cell grid is sized by `r_max`.
pub const MAX_RADIUS_RATIO: f64 = 8.0;
/// Largest number of spheres [`pack`] creates (memory is ~250 bytes per sphere).
pub const MAX_PARTICLES: usize = 20_000_000;

/// Relaxation stops when the largest overlap is below `TOL * r_min`.
const TOL: f64 = 0.002;
/// Verlet skin in mean radii: lists are rebuilt once a sphere moved `SKIN/2`.
const SKIN: f64 = 0.5;
/// FIRE: largest time step (contact stiffness 1, smallest mass 1) and mixing.
const DT_MAX: f64 = 0.7;
const FIRE_ALPHA: f64 = 0.1;
/// Jammed once the energy fell less than 2% in this many steps.
const PATIENCE: usize = 100;
/// When jammed, radii shrink per step by this times the mean relative overlap.
const SHRINK_RATE: f64 = 0.03;
/// Iteration cap; the final shrink guarantees an overlap-free result anyway.
const MAX_ITERS: usize = 20_000;
/// Work unit for rayon; fixed so that chunked float sums are scheduling-independent.
const CHUNK: usize = 512;

/// Region to fill. All lengths in metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Region {
    Box { min: Vector3<f64>, max: Vector3<f64> },
    /// Circular cylinder: base centre, unit axis direction, radius, length along axis.
    /// A non-unit axis is normalised.
    Cylinder { base: Vector3<f64>, axis: Vector3<f64>, radius: f64, length: f64 },
}

impl Region {
    /// Region volume in m^3.
    pub fn volume(&self) -> f64 {
        match self {
            Region::Box { min, max } => (max - min).iter().product(),
            Region::Cylinder { radius, length, .. } => std::f64::consts::PI * radius * radius * length,
        }
    }

    /// True when the sphere (centre `c`, radius `r` >= 0, metres) lies wholly inside.
    pub fn contains_sphere(&self, c: &Vector3<f64>, r: f64) -> bool {
        if !(r >= 0.0) {
            return false;
        }
        match self {
            Region::Box { min, max } => (0..3).all(|k| c[k] - r >= min[k] && c[k] + r <= max[k]),
            Region::Cylinder { base, axis, radius, length } => {
                let n = axis.norm();
                if !(n > 0.0) || !(r <= *radius) {
                    return false;
                }
                let a = axis / n;
                let d = c - base;
                let t = d.dot(&a);
                let rho = radius - r;
                t - r >= 0.0 && t + r <= *length && (d - a * t).norm_squared() <= rho * rho
            }
        }
    }
}

/// What to pack: radii uniform in `[r_min, r_max]` (metres), seeded ChaCha8.
#[derive(Clone, Debug)]
pub struct PackingSpec {
    pub region: Region,
    pub r_min: f64,
    pub r_max: f64,
    pub seed: u64,
}

#[derive(Clone, Debug)]
pub struct Packing {
    pub centers: Vec<Vector3<f64>>,
    pub radii: Vec<f64>,
    /// Sphere volume / region volume (spheres lie wholly inside the region).
    pub solid_fraction: f64,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PackingError {
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
}

fn invalid(field: &'static str, reason: impl Into<String>) -> PackingError {
    PackingError::Invalid { field, reason: reason.into() }
}

/// The region in a local frame: `world = origin + x e0 + y e1 + z e2`.
/// Box: `[0, ext]`; cylinder: disk of `radius` around the z axis, `z in [0, length]`.
#[derive(Clone, Copy, Debug)]
enum Shape {
    Box { ext: V3 },
    Cyl { radius: f64, length: f64 },
}

struct Frame {
    origin: V3,
    e: [V3; 3],
    shape: Shape,
    /// Largest world coordinate magnitude, for the rounding margin.
    scale: f64,
}

fn clamp1(x: f64, lo: f64, hi: f64) -> f64 {
    if hi < lo {
        0.5 * (lo + hi)
    } else {
        x.max(lo).min(hi)
    }
}

impl Shape {
    /// Nearest centre to `p` for which a sphere of radius `r` lies inside.
    fn clamp(&self, p: &V3, r: f64) -> V3 {
        match *self {
            Shape::Box { ext } => V3::new(clamp1(p.x, r, ext.x - r), clamp1(p.y, r, ext.y - r), clamp1(p.z, r, ext.z - r)),
            Shape::Cyl { radius, length } => {
                let rho_max = (radius - r).max(0.0);
                let rho2 = p.x * p.x + p.y * p.y;
                let s = if rho2 > rho_max * rho_max { rho_max / rho2.sqrt() } else { 1.0 };
                V3::new(p.x * s, p.y * s, clamp1(p.z, r, length - r))
            }
        }
    }

    /// Uniform random admissible centre for a sphere of radius `r`.
    fn random_center(&self, rng: &mut ChaCha8Rng, r: f64) -> V3 {
        let mut span = |lo: f64, hi: f64| lo + (hi - lo).max(0.0) * rng.random::<f64>();
        match *self {
            Shape::Box { ext } => {
                let x = span(r, ext.x - r);
                let y = span(r, ext.y - r);
                V3::new(x, y, span(r, ext.z - r))
            }
            Shape::Cyl { radius, length } => {
                let z = span(r, length - r);
                let rho = (radius - r).max(0.0);
                loop {
                    let x = 2.0 * rng.random::<f64>() - 1.0;
                    let y = 2.0 * rng.random::<f64>() - 1.0;
                    if x * x + y * y <= 1.0 {
                        return V3::new(x * rho, y * rho, z);
                    }
                }
            }
        }
    }
}

fn finite3(v: &V3) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Validates the spec and returns the local frame and the number of spheres.
fn validate(spec: &PackingSpec) -> Result<(Frame, usize), PackingError> {
    let (r_min, r_max) = (spec.r_min, spec.r_max);
    if !(r_min.is_finite() && r_min > 0.0) {
        return Err(invalid("r_min", format!("must be finite and > 0, got {r_min}")));
    }
    if !(r_max.is_finite() && r_max >= r_min) {
        return Err(invalid("r_max", format!("must be finite and >= r_min, got {r_max}")));
    }
    if r_max > MAX_RADIUS_RATIO * r_min {
        return Err(invalid("r_max", format!("r_max / r_min = {} exceeds {MAX_RADIUS_RATIO}", r_max / r_min)));
    }
    let frame = match &spec.region {
        Region::Box { min, max } => {
            if !finite3(min) {
                return Err(invalid("region.min", "must be finite"));
            }
            if !finite3(max) {
                return Err(invalid("region.max", "must be finite"));
            }
            let ext = max - min;
            if !ext.iter().all(|&e| e > 0.0) {
                return Err(invalid("region.max", "must exceed region.min on every axis"));
            }
            if !ext.iter().all(|&e| e >= 2.0 * r_max) {
                return Err(invalid("region", "a side is shorter than 2 r_max: no sphere fits"));
            }
            let scale = min.amax().max(max.amax());
            Frame { origin: *min, e: [V3::x(), V3::y(), V3::z()], shape: Shape::Box { ext }, scale }
        }
        Region::Cylinder { base, axis, radius, length } => {
            if !finite3(base) {
                return Err(invalid("region.base", "must be finite"));
            }
            let n = axis.norm();
            if !(finite3(axis) && n.is_finite() && n > 0.0) {
                return Err(invalid("region.axis", "must be finite and non-zero"));
            }
            if !(radius.is_finite() && *radius > 0.0) {
                return Err(invalid("region.radius", format!("must be finite and > 0, got {radius}")));
            }
            if !(length.is_finite() && *length > 0.0) {
                return Err(invalid("region.length", format!("must be finite and > 0, got {length}")));
            }
            if *radius < r_max {
                return Err(invalid("region.radius", "smaller than r_max: no sphere fits"));
            }
            if *length < 2.0 * r_max {
                return Err(invalid("region.length", "shorter than 2 r_max: no sphere fits"));
            }
            let a = axis / n;
            let h = if a.x.abs() < 0.9 { V3::x() } else { V3::y() };
            let u = (h - a * h.dot(&a)).normalize();
            let v = a.cross(&u);
            let scale = base.amax() + radius + length;
            Frame { origin: *base, e: [u, v, a], shape: Shape::Cyl { radius: *radius, length: *length }, scale }
        }
    };
    // Mean sphere volume for r uniform in [a, b]: (4/3) pi E[r^3], E[r^3] = (a+b)(a^2+b^2)/4.
    let mean_r3 = (r_min + r_max) * (r_min * r_min + r_max * r_max) / 4.0;
    let mean_vol = 4.0 / 3.0 * std::f64::consts::PI * mean_r3;
    let n = (TARGET_FRACTION * spec.region.volume() / mean_vol).floor();
    if !(n <= MAX_PARTICLES as f64) {
        return Err(invalid("r_min", format!("implies {n:e} spheres, more than {MAX_PARTICLES}")));
    }
    if n < 1.0 {
        return Err(invalid("region", "too small for even one sphere"));
    }
    Ok((frame, n as usize))
}

/// Fills `spec.region` with a dense random packing.
///
/// The number of spheres is `floor(TARGET_FRACTION * V / v_mean)`, `V` the region
/// volume and `v_mean = (4/3) pi E[r^3]` the mean volume of a radius uniform in
/// `[r_min, r_max]`. Radii are drawn from `ChaCha8Rng::seed_from_u64(seed)`, then
/// all multiplied by one common factor `s < 1` (typically 0.98-0.99) that removes
/// the last overlaps, so the radius ratio is kept exactly. Spheres may touch.
pub fn pack(spec: &PackingSpec) -> Result<Packing, PackingError> {
    let (frame, n) = validate(spec)?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let r: Vec<f64> = (0..n).map(|_| spec.r_min + (spec.r_max - spec.r_min) * rng.random::<f64>()).collect();
    let x: Vec<V3> = r.iter().map(|&ri| frame.shape.random_center(&mut rng, ri)).collect();
    // Renumber in cell order so neighbours are close in memory (cache-bound otherwise).
    let order = Grid::new(&x, 2.0 * spec.r_max, 2).items;
    let mut x: Vec<V3> = order.iter().map(|&i| x[i as usize]).collect();
    let mut r: Vec<f64> = order.iter().map(|&i| r[i as usize]).collect();
    relax(&frame.shape, &mut x, &mut r, spec.r_min);

    // Hard walls with a margin so world-frame rounding cannot poke a sphere out.
    let margin = 1e-7 * spec.r_min + 1e-14 * frame.scale;
    x.par_iter_mut().zip(r.par_iter()).for_each(|(xi, &ri)| *xi = frame.shape.clamp(xi, ri + margin));
    // One common factor removes every overlap; 1e-9 keeps exact touching safe.
    let r_max = max_of(&r);
    let grid = Grid::new(&x, 2.0 * r_max, 2);
    let s_pairs = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut s = 1.0f64;
            grid.within(&x[i], r[i] + r_max, |j| {
                if j > i {
                    let (d, sum) = ((x[i] - x[j]).norm(), r[i] + r[j]);
                    if d < sum {
                        s = s.min(d / sum);
                    }
                }
            });
            s
        })
        .reduce(|| 1.0, f64::min);
    let s = s_pairs * (1.0 - 1e-9);
    r.iter_mut().for_each(|ri| *ri *= s);

    let centers: Vec<V3> = x.iter().map(|p| frame.origin + frame.e[0] * p.x + frame.e[1] * p.y + frame.e[2] * p.z).collect();
    let vol: f64 = r.iter().map(|&ri| 4.0 / 3.0 * std::f64::consts::PI * ri * ri * ri).sum();
    Ok(Packing { centers, radii: r, solid_fraction: vol / spec.region.volume() })
}

fn max_of(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

/// Per-chunk statistics of one force evaluation (combined in chunk order).
#[derive(Clone, Copy, Default)]
struct Stats {
    max_ov: f64,
    energy: f64,
    /// Sums of overlap and of `ri + rj` over contacts: mean relative overlap.
    ov_sum: f64,
    rs_sum: f64,
    power: f64,
    ff: f64,
    vv: f64,
}

/// Sphere packed as (x, y, z, r): one neighbour costs one cache line.
type Xr = [f64; 4];

fn pos(q: &Xr) -> V3 {
    V3::new(q[0], q[1], q[2])
}

/// FIRE minimisation of `sum(overlap^2)`, walls as soft contacts (penetration
/// depth = `clamp(x) - x`). Once the energy stalls (jammed) all radii shrink by
/// a common factor each step, tracking the mean overlap, until the overlaps go.
/// Waiting for the stall at the initial over-compression is what makes the
/// packing dense: the rearrangements there raise the jamming fraction.
fn relax(shape: &Shape, x: &mut [V3], r: &mut [f64], r_min: f64) {
    let n = x.len();
    let tol = TOL * r_min;
    let skin = SKIN * r.iter().sum::<f64>() / n as f64;
    let mut p: Vec<Xr> = x.iter().zip(r.iter()).map(|(c, &ri)| [c.x, c.y, c.z, ri]).collect();
    // Mass ~ surface area ~ number of contacts, so one time step suits all sizes.
    let inv_m: Vec<f64> = r.iter().map(|&ri| (r_min / ri) * (r_min / ri)).collect();
    let mut v = vec![V3::zeros(); n];
    let mut f = vec![V3::zeros(); n];
    let (mut start, mut list) = verlet(&p, skin);
    let mut x_ref: Vec<V3> = x.to_vec();
    let (mut dt, mut alpha, mut n_pos) = (0.1f64, FIRE_ALPHA, 0usize);
    let (mut best, mut stall, mut jammed) = (f64::INFINITY, 0usize, false);
    for _ in 0..MAX_ITERS {
        let st = forces(shape, &p, &v, &start, &list, &mut f);
        if st.max_ov < tol {
            break;
        }
        let mean_rel = if st.rs_sum > 0.0 { st.ov_sum / st.rs_sum } else { 0.0 };
        if jammed {
            let s = 1.0 - SHRINK_RATE * mean_rel;
            p.iter_mut().for_each(|q| q[3] *= s);
        } else if st.energy < 0.98 * best {
            (best, stall) = (st.energy, 0);
        } else {
            stall += 1;
            if stall > PATIENCE {
                // The first shrink removes the mean overlap at once.
                jammed = true;
                p.iter_mut().for_each(|q| q[3] *= 1.0 - mean_rel);
            }
        }
        // FIRE (Bitzek et al. 2006): steer the velocity along the force; stop when uphill.
        let uphill = st.power <= 0.0;
        let mix = if uphill || st.ff == 0.0 { 0.0 } else { alpha * (st.vv / st.ff).sqrt() };
        if uphill {
            (dt, alpha, n_pos) = (dt * 0.5, FIRE_ALPHA, 0);
        } else {
            n_pos += 1;
            if n_pos > 5 {
                dt = (dt * 1.1).min(DT_MAX);
                alpha *= 0.99;
            }
        }
        let moved = p
            .par_chunks_mut(CHUNK)
            .zip(v.par_chunks_mut(CHUNK))
            .enumerate()
            .map(|(c, (pc, vc))| {
                let mut m = 0.0f64;
                for (k, (q, vi)) in pc.iter_mut().zip(vc.iter_mut()).enumerate() {
                    let i = c * CHUNK + k;
                    let mut xi = pos(q);
                    if uphill {
                        xi -= *vi * (0.5 * dt);
                        *vi = V3::zeros();
                    } else {
                        *vi = *vi * (1.0 - alpha) + f[i] * mix;
                    }
                    *vi += f[i] * (dt * inv_m[i]);
                    xi += *vi * dt;
                    (q[0], q[1], q[2]) = (xi.x, xi.y, xi.z);
                    m = m.max((xi - x_ref[i]).norm_squared());
                }
                m
            })
            .reduce(|| 0.0, f64::max);
        // Radii only shrink, so the lists stay valid until something moved skin/2.
        if moved > 0.25 * skin * skin {
            (start, list) = verlet(&p, skin);
            x_ref.iter_mut().zip(&p).for_each(|(xr, q)| *xr = pos(q));
        }
    }
    for ((xi, ri), q) in x.iter_mut().zip(r.iter_mut()).zip(&p) {
        (*xi, *ri) = (pos(q), q[3]);
    }
}

/// Soft-contact forces (units of length) into `f`, plus global statistics.
fn forces(shape: &Shape, p: &[Xr], v: &[V3], start: &[usize], list: &[u32], f: &mut [V3]) -> Stats {
    let parts: Vec<Stats> = f
        .par_chunks_mut(CHUNK)
        .enumerate()
        .map(|(c, fc)| {
            let mut st = Stats::default();
            for (k, fi) in fc.iter_mut().enumerate() {
                let i = c * CHUNK + k;
                let (xi, ri) = (pos(&p[i]), p[i][3]);
                let mut sum = shape.clamp(&xi, ri) - xi;
                let w = sum.norm();
                if w > 0.0 {
                    st.max_ov = st.max_ov.max(w);
                    st.energy += w * w;
                    st.ov_sum += w;
                    st.rs_sum += 2.0 * ri;
                }
                for &j in &list[start[i]..start[i + 1]] {
                    let q = &p[j as usize];
                    let d = V3::new(xi.x - q[0], xi.y - q[1], xi.z - q[2]);
                    let (d2, rs) = (d.norm_squared(), ri + q[3]);
                    if d2 < rs * rs {
                        let dist = d2.sqrt();
                        let ov = rs - dist;
                        // Coincident centres: separate along x, by index, deterministically.
                        sum += if dist > 1e-12 * rs { d * (ov / dist) } else { V3::x() * if i < j as usize { -ov } else { ov } };
                        st.max_ov = st.max_ov.max(ov);
                        st.energy += ov * ov;
                        st.ov_sum += ov;
                        st.rs_sum += rs;
                    }
                }
                *fi = sum;
                st.power += sum.dot(&v[i]);
                st.ff += sum.norm_squared();
                st.vv += v[i].norm_squared();
            }
            st
        })
        .collect();
    parts.iter().fold(Stats::default(), |a, b| Stats {
        max_ov: a.max_ov.max(b.max_ov),
        energy: a.energy + b.energy,
        ov_sum: a.ov_sum + b.ov_sum,
        rs_sum: a.rs_sum + b.rs_sum,
        power: a.power + b.power,
        ff: a.ff + b.ff,
        vv: a.vv + b.vv,
    })
}

/// Full Verlet lists (both directions) in CSR form: pairs closer than `ri+rj+skin`.
fn verlet(p: &[Xr], skin: f64) -> (Vec<usize>, Vec<u32>) {
    let x: Vec<V3> = p.iter().map(pos).collect();
    let r_max = p.iter().map(|q| q[3]).fold(0.0, f64::max);
    let grid = Grid::new(&x, 0.5 * (2.0 * r_max + skin), 8);
    let parts: Vec<(Vec<u32>, Vec<usize>)> = (0..x.len().div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let (mut nb, mut counts) = (Vec::new(), Vec::new());
            for i in c * CHUNK..((c + 1) * CHUNK).min(x.len()) {
                let before = nb.len();
                let ri = p[i][3];
                grid.within(&x[i], ri + r_max + skin, |j| {
                    let cut = ri + p[j][3] + skin;
                    if j != i && (x[i] - x[j]).norm_squared() < cut * cut {
                        nb.push(j as u32);
                    }
                });
                counts.push(nb.len() - before);
            }
            (nb, counts)
        })
        .collect();
    let mut start = Vec::with_capacity(x.len() + 1);
    start.push(0);
    let mut list = Vec::with_capacity(parts.iter().map(|p| p.0.len()).sum());
    for (nb, counts) in parts {
        for c in counts {
            start.push(start[start.len() - 1] + c);
        }
        list.extend_from_slice(&nb);
    }
    (start, list)
}

/// Uniform cell grid over the points' bounding box (cells at least `cell` wide,
/// at most `cap * N + 64` cells), filled by a counting sort: deterministic, linear in N.
struct Grid {
    lo: V3,
    inv: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn new(points: &[V3], cell: f64, cap: usize) -> Grid {
        let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
        for p in points.iter().filter(|p| finite3(p)) {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        if lo.x > hi.x {
            (lo, hi) = (V3::zeros(), V3::zeros());
        }
        let ext = hi - lo;
        let mut cell = cell;
        let mut dims = [1usize; 3];
        if cell.is_finite() && cell > 0.0 && ext.iter().all(|e| e.is_finite()) {
            let max_cells = (cap * points.len() + 64) as f64;
            loop {
                let d = ext.map(|e| (e / cell).floor().max(1.0));
                if d.x * d.y * d.z <= max_cells {
                    dims = [d.x as usize, d.y as usize, d.z as usize];
                    break;
                }
                cell *= 2.0;
            }
        }
        let inv = if dims == [1, 1, 1] { 0.0 } else { 1.0 / cell };
        let mut grid = Grid { lo, inv, dims, start: Vec::new(), items: Vec::new() };
        let ids: Vec<usize> = points.iter().map(|p| grid.index(grid.coord(p))).collect();
        let mut start = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        for &c in &ids {
            start[c + 1] += 1;
        }
        for c in 1..start.len() {
            start[c] += start[c - 1];
        }
        let mut fill = start.clone();
        let mut items = vec![0u32; points.len()];
        for (i, &c) in ids.iter().enumerate() {
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        (grid.start, grid.items) = (start, items);
        grid
    }

    fn coord(&self, p: &V3) -> [usize; 3] {
        let mut c = [0usize; 3];
        for k in 0..3 {
            let t = ((p[k] - self.lo[k]) * self.inv).floor();
            let top = self.dims[k] - 1;
            c[k] = if !(t >= 0.0) { 0 } else if t >= top as f64 { top } else { t as usize };
        }
        c
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Calls `f(j)` for every point in the cells meeting the cube `p +- reach`,
    /// in a fixed order (includes every point closer than `reach`).
    fn within(&self, p: &V3, reach: f64, mut f: impl FnMut(usize)) {
        let (a, b) = (self.coord(&p.add_scalar(-reach)), self.coord(&p.add_scalar(reach)));
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                let row = self.index([0, y, z]);
                let (s, e) = (self.start[row + a[0]] as usize, self.start[row + b[0] + 1] as usize);
                for &j in &self.items[s..e] {
                    f(j as usize);
                }
            }
        }
    }
}

/// All pairs (i<j, sorted lexicographically) whose surface gap |xi-xj|-ri-rj is below `gap` (gap may be negative = overlap). Cell-grid based, linear in N, correct for any radius ratio (cell size from the largest radius). Used to create bonds and compute coordination.
///
/// # Panics
/// If `centers` and `radii` differ in length or hold more than `u32::MAX` entries.
pub fn pairs_within_gap(centers: &[Vector3<f64>], radii: &[f64], gap: f64) -> Vec<(u32, u32)> {
    assert_eq!(centers.len(), radii.len(), "pairs_within_gap: one radius per centre");
    assert!(centers.len() <= u32::MAX as usize, "pairs_within_gap: too many spheres");
    let cut = 2.0 * max_of(radii) + gap;
    if centers.is_empty() || !(cut > 0.0) {
        return Vec::new();
    }
    let r_max = max_of(radii);
    let grid = Grid::new(centers, cut, 2);
    let per: Vec<Vec<(u32, u32)>> = (0..centers.len())
        .into_par_iter()
        .map(|i| {
            let mut out = Vec::new();
            grid.within(&centers[i], radii[i] + r_max + gap, |j| {
                if j > i && (centers[i] - centers[j]).norm() - radii[i] - radii[j] < gap {
                    out.push((i as u32, j as u32));
                }
            });
            out.sort_unstable();
            out
        })
        .collect();
    per.concat()
}

/// Mean coordination number: 2 * pairs_within_gap(..., gap).len() / N.
pub fn mean_coordination(centers: &[Vector3<f64>], radii: &[f64], gap: f64) -> f64 {
    if centers.is_empty() {
        return 0.0;
    }
    2.0 * pairs_within_gap(centers, radii, gap).len() as f64 / centers.len() as f64
}
