//! Dense random sphere packing, deterministic from a seed.
//!
//! Method (soft-sphere collective rearrangement): draw radii and put centres
//! uniformly at random at a solid fraction above jamming ([`TARGET_FRACTION`]),
//! then minimise the overlap energy `sum(overlap^2)` with FIRE. Forces are Jacobi
//! style: every sphere sums its own neighbour list in a fixed order, so nothing
//! depends on rayon's scheduling. Once the packing is jammed, all radii shrink by
//! a common factor each step until the overlaps are gone. Finally centres are
//! clamped inside the walls and the radii scaled by the one factor that removes
//! every remaining overlap.
//!
//! Only `+ - * / sqrt` feed the output (no libm transcendental), so the result is
//! bit-identical across runs, thread counts and IEEE-754 machines.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::f64::consts::PI;

type V3 = Vector3<f64>;

/// Solid fraction the spheres are drawn for: above the jamming fraction of a
/// walled packing (~0.61-0.64), so relaxation jams instead of leaving gaps.
pub const TARGET_FRACTION: f64 = 0.65;
/// Largest accepted `r_max / r_min`.
pub const MAX_RADIUS_RATIO: f64 = 8.0;
/// Largest number of spheres [`pack`] creates (it needs ~300 bytes per sphere).
pub const MAX_PARTICLES: usize = 20_000_000;

/// Relaxation stops when the largest overlap is below `TOL * r_min`.
const TOL: f64 = 0.002;
/// Verlet skin in mean radii: lists are rebuilt once a sphere moved `SKIN / 2`.
const SKIN: f64 = 0.8;
/// FIRE: largest time step (contact stiffness 1, smallest mass 1) and mixing.
const DT_MAX: f64 = 0.7;
const FIRE_ALPHA: f64 = 0.1;
/// Jammed once the energy fell by less than 2% in this many steps.
const PATIENCE: usize = 100;
/// When jammed, radii shrink per step by this times the mean relative overlap.
const SHRINK_RATE: f64 = 0.03;
/// Iteration cap; the final shrink guarantees an overlap-free result anyway.
const MAX_ITERS: usize = 20_000;
/// Rayon work unit; fixed, so chunked float sums do not depend on the thread count.
const CHUNK: usize = 512;

/// Region to fill. All lengths in metres.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Region {
    Box {
        min: Vector3<f64>,
        max: Vector3<f64>,
    },
    /// Circular cylinder: base centre, unit axis direction, radius, length along axis.
    /// A non-unit axis is normalised.
    Cylinder {
        base: Vector3<f64>,
        axis: Vector3<f64>,
        radius: f64,
        length: f64,
    },
}

impl Region {
    /// Region volume in m^3.
    pub fn volume(&self) -> f64 {
        match self {
            Region::Box { min, max } => (max - min).iter().product(),
            Region::Cylinder { radius, length, .. } => PI * radius * radius * length,
        }
    }

    /// Axis-aligned bounding box (lo, hi), m.
    pub fn bounds(&self) -> (Vector3<f64>, Vector3<f64>) {
        match self {
            Region::Box { min, max } => (*min, *max),
            Region::Cylinder {
                base,
                axis,
                radius,
                length,
            } => {
                let a = axis / axis.norm();
                let top = base + a * *length;
                let ext = Vector3::from_fn(|k, _| radius * (1.0 - a[k] * a[k]).max(0.0).sqrt());
                (base.inf(&top) - ext, base.sup(&top) + ext)
            }
        }
    }

    /// True when the sphere (centre `c`, radius `r >= 0`, metres) lies wholly inside.
    pub fn contains_sphere(&self, c: &Vector3<f64>, r: f64) -> bool {
        match self {
            _ if r.is_nan() || r < 0.0 => false,
            Region::Box { min, max } => (0..3).all(|k| c[k] - r >= min[k] && c[k] + r <= max[k]),
            Region::Cylinder {
                base,
                axis,
                radius,
                length,
            } => {
                let a = axis / axis.norm();
                let d = c - base;
                let (t, rho) = (d.dot(&a), radius - r);
                rho >= 0.0 && t >= r && t + r <= *length && (d - a * t).norm_squared() <= rho * rho
            }
        }
    }
}

/// What to pack: radii uniform in `[r_min, r_max]` (metres) from a seeded ChaCha8.
#[derive(Clone, Debug)]
pub struct PackingSpec {
    pub region: Region,
    pub r_min: f64,
    pub r_max: f64,
    pub seed: u64,
}

/// Centres and radii in metres; radii are the drawn ones times a common factor just
/// below 1 (see [`pack`]).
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
    #[error("cancelled")]
    Cancelled,
}

/// The region in a local frame, `world = origin + x e0 + y e1 + z e2`.
/// Box: `[0, ext]`; cylinder: disk of `radius` about the z axis, `0 <= z <= length`.
#[derive(Clone, Copy, Debug)]
enum Shape {
    Box { ext: V3 },
    Cyl { radius: f64, length: f64 },
}

fn clamp1(x: f64, lo: f64, hi: f64) -> f64 {
    if hi < lo {
        0.5 * (lo + hi)
    } else {
        x.max(lo).min(hi)
    }
}

impl Shape {
    /// Nearest centre to `p` at which a sphere of radius `r` lies inside.
    fn clamp(&self, p: &V3, r: f64) -> V3 {
        match *self {
            Shape::Box { ext } => V3::from_fn(|k, _| clamp1(p[k], r, ext[k] - r)),
            Shape::Cyl { radius, length } => {
                let (rho, rho2) = ((radius - r).max(0.0), p.x * p.x + p.y * p.y);
                let s = if rho2 > rho * rho {
                    rho / rho2.sqrt()
                } else {
                    1.0
                };
                V3::new(p.x * s, p.y * s, clamp1(p.z, r, length - r))
            }
        }
    }

    /// Uniform random admissible centre for a sphere of radius `r`.
    fn random_center(&self, rng: &mut ChaCha8Rng, r: f64) -> V3 {
        let mut span = |lo: f64, hi: f64| lo + (hi - lo).max(0.0) * rng.random::<f64>();
        match *self {
            Shape::Box { ext } => ext.map(|e| span(r, e - r)),
            Shape::Cyl { radius, length } => {
                let (z, rho) = (span(r, length - r), (radius - r).max(0.0));
                loop {
                    let (x, y) = (span(-1.0, 1.0), span(-1.0, 1.0));
                    if x * x + y * y <= 1.0 {
                        return V3::new(x * rho, y * rho, z);
                    }
                }
            }
        }
    }
}

/// The first failing `(ok, field, reason)` check as an error.
fn first_failure(checks: &[(bool, &'static str, &str)]) -> Result<(), PackingError> {
    match checks.iter().find(|c| !c.0) {
        Some(&(_, field, why)) => Err(PackingError::Invalid {
            field,
            reason: why.into(),
        }),
        None => Ok(()),
    }
}

fn finite3(v: &V3) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Validates the spec; returns the local frame (origin, axes, shape), a rounding
/// margin for the walls (m) and the number of spheres.
fn validate(spec: &PackingSpec) -> Result<(V3, [V3; 3], Shape, f64, usize), PackingError> {
    let (r_min, r_max) = (spec.r_min, spec.r_max);
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let fits = "too small for even one sphere of radius r_max";
    let (max_ok, ratio_ok) = (
        positive(r_max) && r_max >= r_min,
        r_max <= MAX_RADIUS_RATIO * r_min,
    );
    first_failure(&[
        (positive(r_min), "r_min", "must be finite and > 0"),
        (max_ok, "r_max", "must be finite and >= r_min"),
        (ratio_ok, "r_max", "r_max / r_min must not exceed 8"),
    ])?;
    let (origin, e, shape, scale) = match &spec.region {
        Region::Box { min, max } => {
            let ext = max - min;
            let (size_ok, fit_ok) = (ext.min() > 0.0, ext.min() >= 2.0 * r_max);
            first_failure(&[
                (finite3(min), "region.min", "must be finite"),
                (finite3(max), "region.max", "must be finite"),
                (size_ok, "region.max", "must exceed min on every axis"),
                (fit_ok, "region", fits),
            ])?;
            let axes = [V3::x(), V3::y(), V3::z()];
            (*min, axes, Shape::Box { ext }, min.amax().max(max.amax()))
        }
        Region::Cylinder {
            base,
            axis,
            radius,
            length,
        } => {
            let (radius, length, n) = (*radius, *length, axis.norm());
            first_failure(&[
                (finite3(base), "region.base", "must be finite"),
                (positive(n), "region.axis", "must be finite and non-zero"),
                (positive(radius), "region.radius", "must be finite and > 0"),
                (positive(length), "region.length", "must be finite and > 0"),
                (radius >= r_max, "region.radius", fits),
                (length >= 2.0 * r_max, "region.length", fits),
            ])?;
            // Orthonormal axes from arithmetic and sqrt only (reproducible).
            let a = axis / n;
            let h = if a.x.abs() < 0.9 { V3::x() } else { V3::y() };
            let u = (h - a * h.dot(&a)).normalize();
            let scale = base.amax() + radius + length;
            (
                *base,
                [u, a.cross(&u), a],
                Shape::Cyl { radius, length },
                scale,
            )
        }
    };
    // Mean sphere volume for r uniform in [a, b]: (4/3) pi E[r^3], E[r^3] = (a+b)(a^2+b^2)/4.
    let mean_vol = PI / 3.0 * (r_min + r_max) * (r_min * r_min + r_max * r_max);
    let n = (TARGET_FRACTION * spec.region.volume() / mean_vol).floor();
    let why = "implies more than 20 million spheres";
    first_failure(&[(n <= MAX_PARTICLES as f64, "r_min", why)])?;
    // Centres are clamped this far inside, so world-frame rounding cannot poke out.
    let margin = 1e-7 * r_min + 1e-14 * scale;
    // The fit checks guarantee room for one sphere.
    Ok((origin, e, shape, margin, n.max(1.0) as usize))
}

/// Fills `spec.region` with a dense random packing.
///
/// The number of spheres is `floor(TARGET_FRACTION * V / v_mean)` (at least 1), `V`
/// the region volume and `v_mean = (4/3) pi E[r^3]` the mean volume of a radius
/// uniform in `[r_min, r_max]`. Radii come from `ChaCha8Rng::seed_from_u64(seed)`,
/// then all are multiplied by one common factor `s < 1` (typically 0.98-0.99; the
/// packing jams below `TARGET_FRACTION`), so the radius ratio is kept exactly.
/// Spheres may touch. Expect a solid fraction of ~0.61 for 5,000 spheres of ratio
/// 1.5 in a cube, ~0.62 for 40,000; walls cost density, bulk is ~0.64.
pub fn pack(spec: &PackingSpec) -> Result<Packing, PackingError> {
    pack_cancellable(spec, &crate::cancel::never)
}

/// [`pack`], abandoned with [`PackingError::Cancelled`] once `cancel` answers true
/// (asked every relaxation iteration).
pub fn pack_cancellable(
    spec: &PackingSpec,
    cancel: crate::cancel::Cancel,
) -> Result<Packing, PackingError> {
    let (origin, e, shape, margin, n) = validate(spec)?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let (r_min, dr) = (spec.r_min, spec.r_max - spec.r_min);
    let r: Vec<f64> = (0..n).map(|_| r_min + dr * rng.random::<f64>()).collect();
    let x: Vec<V3> = r
        .iter()
        .map(|&ri| shape.random_center(&mut rng, ri))
        .collect();
    // Renumber in cell order so neighbours are close in memory (cache-bound otherwise).
    let order = Grid::new(&x, 2.0 * spec.r_max, 2).items;
    let mut x: Vec<V3> = order.iter().map(|&i| x[i as usize]).collect();
    let mut r: Vec<f64> = order.iter().map(|&i| r[i as usize]).collect();
    relax(&shape, &mut x, &mut r, r_min, cancel)?;

    // Hard walls, then one common factor removes every overlap (1e-9: touching stays safe).
    x.iter_mut()
        .zip(&r)
        .for_each(|(xi, &ri)| *xi = shape.clamp(xi, ri + margin));
    let r_max = max_of(&r);
    let grid = Grid::new(&x, 2.0 * r_max, 2);
    let s = (0..n)
        .into_par_iter()
        .map(|i| {
            let mut s = 1.0f64;
            grid.within(&x[i], r[i] + r_max, |j| {
                let (d, sum) = ((x[i] - x[j]).norm(), r[i] + r[j]);
                if j > i && d < sum {
                    s = s.min(d / sum);
                }
            });
            s
        })
        .reduce(|| 1.0, f64::min);
    r.iter_mut().for_each(|ri| *ri *= s * (1.0 - 1e-9));
    let centers = x
        .iter()
        .map(|p| origin + e[0] * p.x + e[1] * p.y + e[2] * p.z)
        .collect();
    let vol: f64 = r.iter().map(|&ri| 4.0 / 3.0 * PI * ri * ri * ri).sum();
    Ok(Packing {
        centers,
        radii: r,
        solid_fraction: vol / spec.region.volume(),
    })
}

fn max_of(v: &[f64]) -> f64 {
    v.iter().copied().fold(0.0, f64::max)
}

/// Per-chunk statistics of one force evaluation (combined in chunk order).
#[derive(Clone, Copy, Default)]
struct Stats {
    max_ov: f64,
    energy: f64,
    /// Sums of overlap and of `ri + rj` over contacts: the mean relative overlap.
    ov_sum: f64,
    rs_sum: f64,
    /// FIRE: F.v, F.F, v.v.
    power: f64,
    ff: f64,
    vv: f64,
}

impl Stats {
    fn merge(self, o: Stats) -> Stats {
        Stats {
            max_ov: self.max_ov.max(o.max_ov),
            energy: self.energy + o.energy,
            ov_sum: self.ov_sum + o.ov_sum,
            rs_sum: self.rs_sum + o.rs_sum,
            power: self.power + o.power,
            ff: self.ff + o.ff,
            vv: self.vv + o.vv,
        }
    }
}

/// Sphere packed as (x, y, z, r): one neighbour costs one cache line.
type Xr = [f64; 4];

fn pos(q: &Xr) -> V3 {
    V3::new(q[0], q[1], q[2])
}

/// FIRE minimisation of `sum(overlap^2)`, walls as soft contacts (penetration
/// `clamp(x) - x`). Once the energy stalls (jammed), all radii shrink each step by
/// a common factor tracking the mean overlap until the largest is below `TOL`.
/// Waiting for the stall at the initial over-compression is what makes the
/// packing dense: the slow rearrangements there raise the jamming fraction.
fn relax(
    shape: &Shape,
    x: &mut [V3],
    r: &mut [f64],
    r_min: f64,
    cancel: crate::cancel::Cancel,
) -> Result<(), PackingError> {
    let n = x.len();
    let skin = SKIN * r.iter().sum::<f64>() / n as f64;
    let mut p: Vec<Xr> = x
        .iter()
        .zip(r.iter())
        .map(|(c, &ri)| [c.x, c.y, c.z, ri])
        .collect();
    // Mass ~ surface area ~ number of contacts, so one time step suits all sizes.
    let inv_m: Vec<f64> = r.iter().map(|&ri| (r_min / ri) * (r_min / ri)).collect();
    let (mut v, mut f) = (vec![V3::zeros(); n], vec![V3::zeros(); n]);
    let (mut start, mut list) = verlet(&p, skin);
    let mut x_ref: Vec<V3> = x.to_vec();
    let (mut dt, mut alpha, mut n_pos) = (0.1f64, FIRE_ALPHA, 0usize);
    let (mut best, mut stall, mut jammed) = (f64::INFINITY, 0usize, false);
    for _ in 0..MAX_ITERS {
        if cancel() {
            return Err(PackingError::Cancelled);
        }
        let st = forces(shape, &p, &v, &start, &list, &mut f);
        if st.max_ov < TOL * r_min {
            break;
        }
        let mean_rel = st.ov_sum / st.rs_sum.max(f64::MIN_POSITIVE);
        if jammed {
            let s = 1.0 - SHRINK_RATE * mean_rel;
            p.iter_mut().for_each(|q| q[3] *= s);
        } else if st.energy < 0.98 * best {
            (best, stall) = (st.energy, 0);
        } else {
            stall += 1;
            // Jammed: the first shrink removes the mean overlap at once.
            jammed = stall > PATIENCE;
            if jammed {
                p.iter_mut().for_each(|q| q[3] *= 1.0 - mean_rel);
            }
        }
        // FIRE (Bitzek et al. 2006): steer the velocity along the force; stop when uphill.
        let uphill = st.power <= 0.0;
        let mix = if uphill || st.ff == 0.0 {
            0.0
        } else {
            alpha * (st.vv / st.ff).sqrt()
        };
        if uphill {
            (dt, alpha, n_pos) = (dt * 0.5, FIRE_ALPHA, 0);
        } else {
            n_pos += 1;
            if n_pos > 5 {
                (dt, alpha) = ((dt * 1.1).min(DT_MAX), alpha * 0.99);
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
                    }
                    *vi = *vi * (1.0 - alpha) + f[i] * mix + f[i] * (dt * inv_m[i]);
                    xi += *vi * dt;
                    (q[0], q[1], q[2]) = (xi.x, xi.y, xi.z);
                    m = m.max((xi - x_ref[i]).norm_squared());
                }
                m
            })
            .reduce(|| 0.0, f64::max);
        // Radii only shrink, so the lists stay valid until a sphere moved skin/2.
        if moved > 0.25 * skin * skin {
            (start, list) = verlet(&p, skin);
            x_ref.iter_mut().zip(&p).for_each(|(xr, q)| *xr = pos(q));
        }
    }
    for ((xi, ri), q) in x.iter_mut().zip(r.iter_mut()).zip(&p) {
        (*xi, *ri) = (pos(q), q[3]);
    }
    Ok(())
}

impl PackingError {
    /// As an engine error, the field under `prefix` (e.g. `scene.rock.`).
    pub fn at(self, prefix: &str) -> crate::error::EngineError {
        match self {
            PackingError::Invalid { field, reason } => {
                crate::error::EngineError::invalid(format!("{prefix}{field}"), reason)
            }
            PackingError::Cancelled => crate::error::EngineError::Cancelled,
        }
    }
}

/// Soft-contact forces (overlap vectors, m) into `f`, plus global statistics.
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
                // Branch-free over the list (contact or not is unpredictable): a
                // non-contact adds exact zeros.
                for &j in &list[start[i]..start[i + 1]] {
                    let q = &p[j as usize];
                    let d = V3::new(xi.x - q[0], xi.y - q[1], xi.z - q[2]);
                    let (rs, dist) = (ri + q[3], d.norm());
                    let ov = (rs - dist).max(0.0);
                    if dist > 1e-12 * rs {
                        sum += d * (ov / dist);
                    } else {
                        // Coincident centres: part along x, by index, deterministically.
                        sum.x += if i < j as usize { -ov } else { ov };
                    }
                    st.max_ov = st.max_ov.max(ov);
                    st.energy += ov * ov;
                    st.ov_sum += ov;
                    st.rs_sum += if ov > 0.0 { rs } else { 0.0 };
                }
                *fi = sum;
                st.power += sum.dot(&v[i]);
                st.ff += sum.norm_squared();
                st.vv += v[i].norm_squared();
            }
            st
        })
        .collect();
    parts.into_iter().fold(Stats::default(), Stats::merge)
}

/// Full Verlet lists (both directions) in CSR form: pairs closer than `ri + rj + skin`.
fn verlet(p: &[Xr], skin: f64) -> (Vec<usize>, Vec<u32>) {
    let x: Vec<V3> = p.iter().map(pos).collect();
    let r_max = p.iter().map(|q| q[3]).fold(0.0, f64::max);
    // Cells of half the largest cutoff: small spheres then scan far less volume.
    let grid = Grid::new(&x, 0.5 * (2.0 * r_max + skin), 8);
    let parts: Vec<(Vec<u32>, Vec<usize>)> = (0..x.len().div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let (mut nb, mut counts) = (Vec::new(), Vec::new());
            for i in c * CHUNK..((c + 1) * CHUNK).min(x.len()) {
                let (before, ri) = (nb.len(), p[i][3]);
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
    let mut start = vec![0];
    let mut list = Vec::with_capacity(parts.iter().map(|p| p.0.len()).sum());
    for (nb, counts) in parts {
        for c in counts {
            start.push(start[start.len() - 1] + c);
        }
        list.extend_from_slice(&nb);
    }
    (start, list)
}

/// Uniform cell grid over the points' bounding box (cells at least `cell` wide, at
/// most `cap * N + 64` of them), filled by a counting sort: deterministic, linear in N.
struct Grid {
    lo: V3,
    inv: f64,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn new(points: &[V3], mut cell: f64, cap: usize) -> Grid {
        let (mut lo, mut hi) = (V3::repeat(f64::INFINITY), V3::repeat(f64::NEG_INFINITY));
        for p in points.iter().filter(|p| finite3(p)) {
            (lo, hi) = (lo.inf(p), hi.sup(p));
        }
        let ext = if lo.x <= hi.x { hi - lo } else { V3::zeros() };
        let mut dims = [1usize; 3];
        if cell.is_finite() && cell > 0.0 && finite3(&ext) {
            loop {
                let d = ext.map(|e| (e / cell).floor().max(1.0));
                if d.product() <= (cap * points.len() + 64) as f64 {
                    dims = [d.x as usize, d.y as usize, d.z as usize];
                    break;
                }
                cell *= 2.0;
            }
        }
        let inv = if dims == [1, 1, 1] { 0.0 } else { 1.0 / cell };
        let mut g = Grid {
            lo,
            inv,
            dims,
            start: vec![0; dims.iter().product::<usize>() + 1],
            items: vec![],
        };
        let ids: Vec<usize> = points.iter().map(|p| g.index(g.coord(p))).collect();
        ids.iter().for_each(|&c| g.start[c + 1] += 1);
        for c in 1..g.start.len() {
            g.start[c] += g.start[c - 1];
        }
        let (mut fill, mut items) = (g.start.clone(), vec![0u32; points.len()]);
        for (i, &c) in ids.iter().enumerate() {
            items[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        g.items = items;
        g
    }

    fn coord(&self, p: &V3) -> [usize; 3] {
        // Saturating cast: NaN and below-range go to cell 0, beyond-range to the last.
        std::array::from_fn(|k| {
            let t = ((p[k] - self.lo[k]) * self.inv).floor();
            (t as usize).min(self.dims[k] - 1)
        })
    }

    fn index(&self, c: [usize; 3]) -> usize {
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    /// Calls `f(j)` for every point in the cells meeting the cube `p +- reach`, in a
    /// fixed order: a superset of the points closer than `reach`.
    fn within(&self, p: &V3, reach: f64, mut f: impl FnMut(usize)) {
        let (a, b) = (
            self.coord(&p.add_scalar(-reach)),
            self.coord(&p.add_scalar(reach)),
        );
        for z in a[2]..=b[2] {
            for y in a[1]..=b[1] {
                let row = self.index([0, y, z]);
                let (s, e) = (self.start[row + a[0]], self.start[row + b[0] + 1]);
                self.items[s as usize..e as usize]
                    .iter()
                    .for_each(|&j| f(j as usize));
            }
        }
    }
}

/// All pairs (i<j, sorted lexicographically) whose surface gap |xi-xj|-ri-rj is below `gap` (gap may be negative = overlap). Cell-grid based, linear in N, correct for any radius ratio (cell size from the largest radius). Used to create bonds and compute coordination.
///
/// Lengths in metres. Non-finite centres or radii never pair.
/// # Panics
/// If `centers` and `radii` differ in length or hold more than `u32::MAX` entries.
pub fn pairs_within_gap(centers: &[Vector3<f64>], radii: &[f64], gap: f64) -> Vec<(u32, u32)> {
    assert_eq!(
        centers.len(),
        radii.len(),
        "pairs_within_gap: one radius per centre"
    );
    assert!(
        centers.len() <= u32::MAX as usize,
        "pairs_within_gap: too many spheres"
    );
    let r_max = max_of(radii);
    let cell = 2.0 * r_max + gap;
    if cell.is_nan() || cell <= 0.0 {
        return Vec::new();
    }
    let grid = Grid::new(centers, cell, 2);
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
    match centers.len() {
        0 => 0.0,
        n => 2.0 * pairs_within_gap(centers, radii, gap).len() as f64 / n as f64,
    }
}

fn v3(a: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

/// The packing region of a scenario's region spec.
pub fn region_of(spec: &rockcut_proto::RegionSpec) -> Region {
    use rockcut_proto::RegionSpec;
    match spec {
        RegionSpec::Box { min_m, max_m } => Region::Box {
            min: v3(min_m),
            max: v3(max_m),
        },
        RegionSpec::Cylinder {
            base_m,
            axis,
            radius_m,
            length_m,
        } => Region::Cylinder {
            base: v3(base_m),
            axis: v3(axis).normalize(),
            radius: *radius_m,
            length: *length_m,
        },
        // 2D only (refused in 3D by validation): its bounding cylinder along y.
        RegionSpec::Annulus {
            center_m,
            outer_radius_m,
            ..
        } => Region::Cylinder {
            base: v3(center_m) - Vector3::new(0.0, *outer_radius_m, 0.0),
            axis: Vector3::y(),
            radius: *outer_radius_m,
            length: 2.0 * outer_radius_m,
        },
    }
}

#[cfg(test)]
#[path = "packing_tests.rs"]
mod tests;
