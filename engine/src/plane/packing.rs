//! Dense random disc packing of a rectangle or an annulus ([`PlaneRegion`]),
//! deterministic from a seed: the method of [`crate::packing`] in the plane. Radii uniform in [r_min, r_max],
//! centres uniform at an area fraction above jamming ([`DRAW_FRACTION`]); FIRE
//! minimises Σ overlap² (walls as soft contacts) until the energy stalls
//! (jammed), then every radius shrinks by a common factor tracking the mean
//! overlap until the largest is below `TOL · r_min`; a final common factor
//! removes every overlap. Serial pair loop: the result does not depend on the
//! thread count.
use super::grid::{cell_order, verlet_pairs, CellGrid};
use super::Vec2;
use crate::cancel::Cancel;
use crate::error::EngineError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Area fraction the discs are drawn at: above the jamming fraction of a
/// walled polydisperse packing (~0.82–0.84), so relaxation jams instead of leaving gaps.
pub const DRAW_FRACTION: f64 = 0.87;
/// Most discs one packing creates.
pub const MAX_DISCS: usize = 5_000_000;
const TOL: f64 = 0.002;
const SKIN: f64 = 1.0;
const DT_MAX: f64 = 0.7;
const FIRE_ALPHA: f64 = 0.1;
const PATIENCE: usize = 60;
const SHRINK_RATE: f64 = 0.03;
const MAX_ITERS: usize = 20_000;

/// A packing: centres (x, z) and radii, m, and the area fraction Σ π r² / area.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanePacking {
    pub centers: Vec<Vec2>,
    pub radii: Vec<f64>,
    pub area_fraction: f64,
}

/// The region a packing fills, in the x–z plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlaneRegion {
    Rectangle {
        min: Vec2,
        max: Vec2,
    },
    /// The ring between the circles of radius `inner` (0: none) and `outer`.
    Annulus {
        center: Vec2,
        inner: f64,
        outer: f64,
    },
}

impl PlaneRegion {
    /// The x–z region of a scenario's region (None: a cylinder, not a 2D region).
    pub fn of(spec: &rockcut_proto::RegionSpec) -> Option<PlaneRegion> {
        use rockcut_proto::RegionSpec;
        match spec {
            RegionSpec::Box { min_m, max_m } => Some(PlaneRegion::Rectangle {
                min: Vec2::new(min_m[0], min_m[2]),
                max: Vec2::new(max_m[0], max_m[2]),
            }),
            RegionSpec::Annulus {
                center_m,
                inner_radius_m,
                outer_radius_m,
            } => Some(PlaneRegion::Annulus {
                center: Vec2::new(center_m[0], center_m[2]),
                inner: *inner_radius_m,
                outer: *outer_radius_m,
            }),
            RegionSpec::Cylinder { .. } => None,
        }
    }

    pub fn area(&self) -> f64 {
        match *self {
            PlaneRegion::Rectangle { min, max } => (max.x - min.x) * (max.y - min.y),
            PlaneRegion::Annulus { inner, outer, .. } => {
                std::f64::consts::PI * (outer * outer - inner * inner)
            }
        }
    }

    /// The narrowest extent a disc must fit in, m.
    fn width(&self) -> f64 {
        match *self {
            PlaneRegion::Rectangle { min, max } => (max - min).min(),
            PlaneRegion::Annulus { inner, outer, .. } => outer - inner,
        }
    }

    /// Discs drawn for this region and radius range.
    pub fn disc_count(&self, r_min: f64, r_max: f64) -> f64 {
        // E[r²] of r uniform in [r_min, r_max].
        let r2 = (r_min * r_min + r_min * r_max + r_max * r_max) / 3.0;
        DRAW_FRACTION * self.area() / (std::f64::consts::PI * r2)
    }

    /// A centre for a disc of radius r, uniform over where it fits.
    fn draw(&self, rng: &mut ChaCha8Rng, r: f64) -> Vec2 {
        match *self {
            PlaneRegion::Rectangle { min, max } => Vec2::new(
                rng.random_range(min.x + r..=max.x - r),
                rng.random_range(min.y + r..=max.y - r),
            ),
            PlaneRegion::Annulus {
                center,
                inner,
                outer,
            } => {
                let (a, b) = (if inner > 0.0 { inner + r } else { 0.0 }, outer - r);
                // Uniform in area: ρ² uniform in [a², b²].
                let rho = rng.random_range(a * a..=b * b).sqrt();
                let phi = rng.random_range(0.0..std::f64::consts::TAU);
                center + Vec2::new(rho * phi.cos(), rho * phi.sin())
            }
        }
    }

    /// The walls' push on a disc (unit stiffness), its largest penetration and
    /// the walls' energy ½ Σ penetration².
    fn wall(&self, x: Vec2, r: f64) -> (Vec2, f64, f64) {
        match *self {
            PlaneRegion::Rectangle { min, max } => {
                // Each side pushes back by its penetration.
                let lo = (min + Vec2::repeat(r) - x).sup(&Vec2::zeros());
                let hi = (x + Vec2::repeat(r) - max).sup(&Vec2::zeros());
                let energy = 0.5 * (lo.norm_squared() + hi.norm_squared());
                (lo - hi, lo.max().max(hi.max()), energy)
            }
            PlaneRegion::Annulus {
                center,
                inner,
                outer,
            } => {
                let (u, rho) = radial(x - center);
                let out = (rho + r - outer).max(0.0);
                let inn = if inner > 0.0 {
                    (inner - (rho - r)).max(0.0)
                } else {
                    0.0
                };
                let energy = 0.5 * (out * out + inn * inn);
                (u * (inn - out), out.max(inn), energy)
            }
        }
    }

    /// The nearest centre at which a disc of radius r lies inside.
    fn clamp(&self, x: Vec2, r: f64) -> Vec2 {
        match *self {
            PlaneRegion::Rectangle { min, max } => x
                .sup(&(min + Vec2::repeat(r)))
                .inf(&(max - Vec2::repeat(r))),
            PlaneRegion::Annulus {
                center,
                inner,
                outer,
            } => {
                let (u, rho) = radial(x - center);
                let lo = if inner > 0.0 { inner + r } else { 0.0 };
                center + u * rho.clamp(lo, outer - r)
            }
        }
    }
}

/// The unit vector along d (x when d = 0) and its length.
fn radial(d: Vec2) -> (Vec2, f64) {
    let rho = d.norm();
    let u = if rho > 0.0 {
        d / rho
    } else {
        Vec2::new(1.0, 0.0)
    };
    (u, rho)
}

/// Discs drawn for this rectangle and radius range.
pub fn disc_count(min: Vec2, max: Vec2, r_min: f64, r_max: f64) -> f64 {
    PlaneRegion::Rectangle { min, max }.disc_count(r_min, r_max)
}

/// Pack the rectangle [min, max] (x, z), m; `field` names the region in errors.
pub fn pack_rectangle(
    min: Vec2,
    max: Vec2,
    r_min: f64,
    r_max: f64,
    seed: u64,
    cancel: Cancel,
    field: &str,
) -> Result<PlanePacking, EngineError> {
    let region = PlaneRegion::Rectangle { min, max };
    pack_region(&region, r_min, r_max, seed, cancel, field)
}

/// Pack a region, m; `field` names the region in errors.
pub fn pack_region(
    region: &PlaneRegion,
    r_min: f64,
    r_max: f64,
    seed: u64,
    cancel: Cancel,
    field: &str,
) -> Result<PlanePacking, EngineError> {
    let side = region.width();
    if !(side > 2.0 * r_max) {
        return Err(EngineError::invalid(
            field,
            format!("the region ({side:.3e} m across) must be wider than one disc (2 r_max)"),
        ));
    }
    let count = region.disc_count(r_min, r_max);
    if count > MAX_DISCS as f64 {
        return Err(EngineError::invalid(
            field,
            format!("would hold {count:.3e} discs, at most {MAX_DISCS} are packed"),
        ));
    }
    let n = (count as usize).max(1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let r: Vec<f64> = (0..n)
        .map(|_| r_min + (r_max - r_min) * rng.random::<f64>())
        .collect();
    let x: Vec<Vec2> = r.iter().map(|&ri| region.draw(&mut rng, ri)).collect();
    // Renumber in cell order so neighbours are close in memory (cache-bound otherwise).
    let order = cell_order(&x, 2.0 * r_max);
    let mut x: Vec<Vec2> = order.iter().map(|&i| x[i]).collect();
    let mut r: Vec<f64> = order.iter().map(|&i| r[i]).collect();
    relax(region, &mut x, &mut r, r_min, cancel)?;
    for (xi, &ri) in x.iter_mut().zip(&r) {
        *xi = region.clamp(*xi, ri);
    }
    let s = overlap_free_factor(&x, &r);
    r.iter_mut().for_each(|ri| *ri *= s * (1.0 - 1e-9));
    let area: f64 = r.iter().map(|&ri| std::f64::consts::PI * ri * ri).sum();
    Ok(PlanePacking {
        area_fraction: area / region.area(),
        centers: x,
        radii: r,
    })
}

/// The largest common radius factor (≤ 1) at which no two discs overlap.
fn overlap_free_factor(x: &[Vec2], r: &[f64]) -> f64 {
    let grid = CellGrid::build(x, 2.0 * r.iter().copied().fold(0.0, f64::max));
    verlet_pairs(x, r, &grid, 0.0)
        .iter()
        .map(|&(i, j)| {
            let (i, j) = (i as usize, j as usize);
            (x[j] - x[i]).norm() / (r[i] + r[j])
        })
        .fold(1.0, f64::min)
}

/// One evaluation of the soft overlap forces (k = 1), walls included.
#[derive(Default)]
struct Stats {
    max_ov: f64,
    energy: f64,
    ov_sum: f64,
    rs_sum: f64,
}

fn forces(
    region: &PlaneRegion,
    x: &[Vec2],
    r: &[f64],
    pairs: &[(u32, u32)],
    f: &mut [Vec2],
) -> Stats {
    let mut st = Stats::default();
    for (i, fi) in f.iter_mut().enumerate() {
        let (push, ov, energy) = region.wall(x[i], r[i]);
        *fi = push;
        st.max_ov = st.max_ov.max(ov);
        st.energy += energy;
    }
    for &(i, j) in pairs {
        let (i, j) = (i as usize, j as usize);
        let d = x[j] - x[i];
        let sum = r[i] + r[j];
        let d2 = d.norm_squared();
        if d2 >= sum * sum {
            continue;
        }
        let dist = d2.sqrt();
        let ov = sum - dist;
        let push = if dist > 0.0 {
            d * (ov / dist)
        } else {
            Vec2::new(ov, 0.0)
        };
        f[i] -= push;
        f[j] += push;
        st.max_ov = st.max_ov.max(ov);
        st.energy += 0.5 * ov * ov;
        st.ov_sum += ov;
        st.rs_sum += sum;
    }
    st
}

/// FIRE (Bitzek et al. 2006) on Σ overlap², then the common shrink once jammed.
fn relax(
    region: &PlaneRegion,
    x: &mut [Vec2],
    r: &mut [f64],
    r_min: f64,
    cancel: Cancel,
) -> Result<(), EngineError> {
    let n = x.len();
    let skin = SKIN * r.iter().sum::<f64>() / n as f64;
    // Mass ~ perimeter ~ number of contacts, so one time step suits all sizes.
    let inv_m: Vec<f64> = r.iter().map(|&ri| r_min / ri).collect();
    let (mut v, mut f) = (vec![Vec2::zeros(); n], vec![Vec2::zeros(); n]);
    let lists = |x: &[Vec2], r: &[f64]| {
        let grid = CellGrid::build(x, 2.0 * r.iter().copied().fold(0.0, f64::max) + skin);
        verlet_pairs(x, r, &grid, skin)
    };
    let mut pairs = lists(x, r);
    let mut x_ref = x.to_vec();
    let (mut dt, mut alpha, mut n_pos) = (0.1f64, FIRE_ALPHA, 0usize);
    let (mut best, mut stall, mut jammed) = (f64::INFINITY, 0usize, false);
    for _ in 0..MAX_ITERS {
        if cancel() {
            return Err(EngineError::Cancelled);
        }
        let st = forces(region, x, r, &pairs, &mut f);
        if st.max_ov < TOL * r_min {
            break;
        }
        let mean_rel = st.ov_sum / st.rs_sum.max(f64::MIN_POSITIVE);
        if jammed {
            r.iter_mut()
                .for_each(|ri| *ri *= 1.0 - SHRINK_RATE * mean_rel);
        } else if st.energy < 0.98 * best {
            (best, stall) = (st.energy, 0);
        } else {
            stall += 1;
            jammed = stall > PATIENCE;
            if jammed {
                r.iter_mut().for_each(|ri| *ri *= 1.0 - mean_rel);
            }
        }
        let (mut power, mut ff, mut vv) = (0.0, 0.0, 0.0);
        for i in 0..n {
            power += f[i].dot(&v[i]);
            ff += f[i].norm_squared();
            vv += v[i].norm_squared();
        }
        let uphill = power <= 0.0;
        let mix = if uphill || ff == 0.0 {
            0.0
        } else {
            alpha * (vv / ff).sqrt()
        };
        if uphill {
            (dt, alpha, n_pos) = (dt * 0.5, FIRE_ALPHA, 0);
        } else {
            n_pos += 1;
            if n_pos > 5 {
                (dt, alpha) = ((dt * 1.1).min(DT_MAX), alpha * 0.99);
            }
        }
        let mut moved = 0.0f64;
        for i in 0..n {
            if uphill {
                x[i] -= v[i] * (0.5 * dt);
                v[i] = Vec2::zeros();
            }
            // Unit stiffness and masses ≥ 1: dt is dimensionless, stable below ~0.8.
            v[i] = v[i] * (1.0 - alpha) + f[i] * mix + f[i] * (inv_m[i] * dt);
            x[i] += v[i] * dt;
            moved = moved.max((x[i] - x_ref[i]).norm_squared());
        }
        if moved > 0.25 * skin * skin {
            pairs = lists(x, r);
            x_ref.copy_from_slice(x);
        }
    }
    Ok(())
}
