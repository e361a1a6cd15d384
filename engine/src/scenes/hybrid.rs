//! Hybrid cutting scenes: bonded particles within a zone around the tool path
//! (or a user box), linear tetrahedra elsewhere, tied in an overlap
//! ([`crate::coupling`]).
//!
//! The particles are those of the pure-DEM scene's packing (same region, radii,
//! seed) whose centres lie in the DEM zone or the overlap, so the rock near the
//! tool is the same rock. The FE mesh is a graded tensor grid of hexahedral cells
//! (six tetrahedra each): `element_size_m` at the DEM zone's faces, growing with
//! the distance from it, twice as long along the cut; cells inside the DEM zone
//! are left out. The zone is snapped outward to multiples of the element size. The FE material has the calibrated macroscopic E and ν
//! of the bonded rock and its bulk density ρ × solid fraction; its supports are
//! the DEM scene's fixed faces (absorbing faces become Lysmer–Kuhlemeyer dashpots).
use super::cutting::{block, linear_with, pick_with};
use super::{continuum, rock_spec, BuildContext};
use crate::coupling::{apply_weights, Hybrid, Method, Overlap};
use crate::error::EngineError;
use crate::fem::{mesh, Elastic, FemModel, TetMesh};
use crate::packing::region_of;
use crate::packing::{pack_cancellable, Packing, PackingSpec};
use crate::particles::Vec3;
use crate::scene::BuiltScene;
use crate::timestep::critical_step;
use rockcut_proto::*;

const FAR: f64 = 1e3;

/// Growth of the element size with the distance from the DEM zone, m per m.
const GROWTH: f64 = 0.5;
/// Largest element as a multiple of `element_size_m`.
const MAX_SIZE: f64 = 4.0;
/// Element length along an axis the DEM zone spans entirely (the cut direction,
/// when the zone runs to the far end), as a multiple of `element_size_m`: nothing
/// varies along it at the zone's faces.
const ALONG_SIZE: f64 = 2.0;

/// The graded tensor grid over the block: cells of `element_size_m` at the DEM
/// zone's faces, growing by [`GROWTH`] with the distance up to [`MAX_SIZE`] ×.
struct Grid {
    lines: [Vec<f64>; 3],
}

impl Grid {
    /// Lines along one axis of the block [0, len] with the zone's faces `faces`
    /// (those inside the block become lines), by equidistributing 1/h(x).
    fn axis(len: f64, faces: &[f64], e: f64) -> Vec<f64> {
        let inner: Vec<f64> = faces
            .iter()
            .cloned()
            .filter(|&f| f > 1e-9 * len && f < len * (1.0 - 1e-9))
            .collect();
        let h = |x: f64| {
            if inner.is_empty() {
                ALONG_SIZE * e
            } else {
                let d = inner
                    .iter()
                    .map(|f| (x - f).abs())
                    .fold(f64::INFINITY, f64::min);
                (e + GROWTH * d).min(MAX_SIZE * e)
            }
        };
        let mut breaks = vec![0.0];
        breaks.extend(inner.iter().cloned());
        breaks.push(len);
        breaks.sort_by(f64::total_cmp);
        let mut lines = vec![0.0];
        for w in breaks.windows(2) {
            let (a, b) = (w[0], w[1]);
            const S: usize = 2000;
            let dx = (b - a) / S as f64;
            let mut cum = vec![0.0; S + 1];
            for i in 0..S {
                cum[i + 1] = cum[i] + dx / h(a + (i as f64 + 0.5) * dx);
            }
            let n = (cum[S].round() as usize).max(1);
            let mut i = 0;
            for c in 1..n {
                let target = cum[S] * c as f64 / n as f64;
                while cum[i + 1] < target {
                    i += 1;
                }
                let frac = (target - cum[i]) / (cum[i + 1] - cum[i]);
                lines.push(a + (i as f64 + frac) * dx);
            }
            lines.push(b);
        }
        lines
    }

    fn new(b: &[f64; 3], e: f64, core: &(Vec3, Vec3)) -> Grid {
        let lines = [0, 1, 2].map(|k| Self::axis(b[k], &[core.0[k], core.1[k]], e));
        Grid { lines }
    }

    /// Snap `lo` down and `hi` up to multiples of `e` (inside the block).
    fn snap(lo: Vec3, hi: Vec3, e: f64) -> (Vec3, Vec3) {
        let f = |x: f64, up: bool| {
            if x.abs() >= 0.5 * FAR {
                x
            } else if up {
                (x / e - 1e-9).ceil() * e
            } else {
                (x / e + 1e-9).floor() * e
            }
        };
        (lo.map(|x| f(x, false)), hi.map(|x| f(x, true)))
    }
}

/// The DEM core: the user box, or the tool path's zone: |y − y_tool| < half-width,
/// z > top − depth, and x up to one half-width beyond the tool's front at the end
/// of the cut (the rock past it is never cut: finite elements carry it);
/// snapped outward to multiples of the element size.
fn core(h: &HybridSpec, b: &[f64; 3], y_tool: f64, path_end_x: f64) -> (Vec3, Vec3) {
    let (lo, hi) = match &h.dem_box {
        Some(z) => (
            Vec3::new(z.min_m[0], z.min_m[1], z.min_m[2]),
            Vec3::new(z.max_m[0], z.max_m[1], z.max_m[2]),
        ),
        None => {
            // A zone ending within one element of the far end runs to it: a
            // thin layer of elements there would only cut the FE step.
            let x_end = path_end_x + h.dem_half_width_m;
            let x_end = if x_end > b[0] - h.element_size_m {
                FAR
            } else {
                x_end
            };
            (
                Vec3::new(-FAR, y_tool - h.dem_half_width_m, b[2] - h.dem_depth_m),
                Vec3::new(x_end, y_tool + h.dem_half_width_m, FAR),
            )
        }
    };
    Grid::snap(lo, hi, h.element_size_m)
}

struct Plan<'a> {
    /// The build's cancel check and calibration.
    ctx: BuildContext<'a>,
    h: &'a HybridSpec,
    rock: &'a RockMaterial,
    b: [f64; 3],
    y_tool: f64,
    /// Farthest x the tool's front reaches, at the end of the cut, m.
    path_end_x: f64,
    fixed: Vec<u32>,
    absorbing: Vec<u32>,
}

/// The packing of the pure-DEM scene, kept where the DEM lives (zone + overlap).
fn dem_packing(
    p: &Plan,
    spec: &RockSpec,
    overlap: &Overlap,
    seed: u64,
) -> Result<Packing, EngineError> {
    let mut packing = pack_cancellable(
        &PackingSpec {
            region: region_of(&spec.region),
            r_min: spec.radius_min_m,
            r_max: spec.radius_max_m,
            seed,
        },
        p.ctx.cancel,
    )
    .map_err(|e| e.at("scene.rock."))?;
    let keep: Vec<bool> = packing
        .centers
        .iter()
        .map(|c| overlap.distance(c) < overlap.width_m)
        .collect();
    let mut k = keep.iter();
    packing.centers.retain(|_| *k.next().unwrap());
    let mut k = keep.iter();
    packing.radii.retain(|_| *k.next().unwrap());
    let _ = p;
    Ok(packing)
}

/// The tools move along x only: every point of a tool's surface inside the block
/// must lie in the DEM core across the cut (y, z) — the FE side has no contact
/// with tools, and the overlap's particles are tied to it.
fn tool_stays_in_zone(
    sim: &crate::simulation::Simulation,
    p: &Plan,
    zone: &Overlap,
) -> Result<(), EngineError> {
    const K: usize = 8;
    for t in &sim.tools {
        let m = &t.mesh;
        for tri in &m.triangles {
            let v = tri.map(|i| t.position + t.rotation * m.vertices[i as usize]);
            for a in 0..=K {
                for b in 0..=K - a {
                    let (wa, wb) = (a as f64 / K as f64, b as f64 / K as f64);
                    let x = v[0] * wa + v[1] * wb + v[2] * (1.0 - wa - wb);
                    if x.z >= p.b[2] || x.z <= 0.0 || x.y <= 0.0 || x.y >= p.b[1] {
                        continue;
                    }
                    let inside =
                        x.y >= zone.core_min.y && x.y <= zone.core_max.y && x.z >= zone.core_min.z;
                    if !inside {
                        let field = if p.h.dem_box.is_some() {
                            "scene.hybrid.dem_box"
                        } else if x.z < zone.core_min.z {
                            "scene.hybrid.dem_depth_m"
                        } else {
                            "scene.hybrid.dem_half_width_m"
                        };
                        return Err(EngineError::invalid(
                            field,
                            format!(
                                "the tool {} reaches ({:.4}, {:.4}) m in y, z, outside the DEM zone y ∈ [{:.4}, {:.4}], z ≥ {:.4} m (snapped to the element size): widen the zone",
                                t.name, x.y, x.z, zone.core_min.y, zone.core_max.y, zone.core_min.z
                            ),
                        ));
                    }
                }
            }
        }
    }
    Ok(())
}

/// Mesh, weights, links and the FE/coupling time-step bound: turn a DEM scene on the reduced packing into the hybrid.
fn attach(
    built: &mut BuiltScene,
    duration_s: f64,
    p: &Plan,
    spec: &RockSpec,
    overlap: Overlap,
    grid: &Grid,
) -> Result<(), EngineError> {
    let (e, nu) = continuum(p.rock, spec, p.ctx)?;
    let material = Elastic {
        young_modulus_pa: e,
        poisson_ratio: nu,
        density_kg_m3: p.rock.density_kg_m3 * built.info.solid_fraction,
    };
    let l = &grid.lines;
    let mesh = TetMesh::grid_mesh_where([&l[0], &l[1], &l[2]], |c| overlap.distance(c) > 0.0);
    if mesh.tets.is_empty() {
        return Err(EngineError::invalid(
            "scene.hybrid",
            "the DEM zone covers the whole block: no finite element is left",
        ));
    }
    let mut fem = FemModel::new(mesh, material, p.h.corotational)
        .map_err(|e| EngineError::invalid("scene.hybrid.element_size_m", e))?;
    for &t in &p.fixed {
        fem.fix_tagged(t);
    }
    for &t in &p.absorbing {
        fem.add_absorbing(t);
    }
    let sim = &mut built.sim;
    tool_stays_in_zone(sim, p, &overlap)?;
    let mean_kn = sim.bonds.as_ref().map_or(0.0, |b| {
        b.params.iter().map(|q| q.kn).sum::<f64>() / b.params.len().max(1) as f64
    });
    let tool_laws: Vec<_> = sim.tools.iter().map(|t| t.law).collect();
    let dem_step = |sim: &crate::simulation::Simulation| {
        critical_step(
            &sim.particles,
            sim.bonds.as_ref(),
            sim.contacts.as_ref().map(|c| &c.law),
            &tool_laws,
        )
    };
    // A Lagrange-tied particle moves with its element: a contact on it acts on the
    // particle's share plus the nodes' (≈ the unweighted mass), so its step is the
    // unweighted one. A penalty-tied particle is on its own with its weighted mass.
    let unweighted = dem_step(sim);
    apply_weights(&overlap, &mut sim.particles, sim.bonds.as_mut(), &mut fem);
    let method = match p.h.coupling {
        CouplingMethod::Lagrange => Method::Lagrange,
        CouplingMethod::Penalty => Method::Penalty {
            stiffness_n_m: p.h.penalty_factor * mean_kn,
        },
    };
    let dem = match method {
        Method::Lagrange => unweighted,
        Method::Penalty { .. } => dem_step(sim),
    };
    let mut hybrid = Hybrid::new(fem, &sim.particles, overlap, method)
        .map_err(|e| EngineError::invalid("scene.hybrid", e))?;
    hybrid.fe_substeps_asked = p.h.fe_substeps;
    // The FE and coupling bound; dt follows in the build's one decision.
    built.bounds.coupled_s = Some(hybrid.critical_step(&sim.particles, dem.dt_s));
    let out = &mut sim.scene_outputs;
    out.insert("fe_nodes".into(), hybrid.fem.nodes() as f64);
    out.insert("fe_elements".into(), hybrid.fem.tets.len() as f64);
    out.insert("coupled_particles".into(), hybrid.links.len() as f64);
    out.insert(
        "multiplier_factor_entries".into(),
        hybrid.multiplier_factor_entries() as f64,
    );
    out.insert("fe_young_modulus_pa".into(), e);
    out.insert("fe_critical_step_s".into(), hybrid.fem.critical_step());
    sim.hybrid = Some(Box::new(hybrid));
    built.run.duration_s = duration_s;
    Ok(())
}

fn build_hybrid(
    p: Plan,
    scenario: &Scenario,
    dem: impl FnOnce(Packing) -> Result<(BuiltScene, f64), EngineError>,
) -> Result<BuiltScene, EngineError> {
    let spec = rock_spec(p.rock, block(&p.b), p.ctx)?;
    let (core_min, core_max) = core(p.h, &p.b, p.y_tool, p.path_end_x);
    let grid = Grid::new(&p.b, p.h.element_size_m, &(core_min, core_max));
    let overlap = Overlap {
        core_min,
        core_max,
        width_m: p.h.overlap_m,
    };
    let packing = dem_packing(&p, &spec, &overlap, scenario.seed)?;
    let (mut built, duration) = dem(packing)?;
    attach(&mut built, duration, &p, &spec, overlap, &grid)?;
    Ok(built)
}

pub fn pick(
    s: &PickCuttingScene,
    scenario: &Scenario,
    ctx: BuildContext,
) -> Result<BuiltScene, EngineError> {
    let h = s
        .hybrid
        .as_ref()
        .ok_or_else(|| EngineError::invalid("scene.hybrid", "required"))?;
    let plan = Plan {
        h,
        rock: &s.rock,
        b: s.block_m,
        y_tool: 0.5 * s.block_m[1],
        // The tip ends at the cutting length; the cone's front generatrix leans
        // ahead of it when the attack angle is below half the tip angle.
        path_end_x: s.cutting_length_m
            + s.depth_of_cut_m * (0.5 * s.tip_angle_rad - s.attack_angle_rad).max(0.0).tan(),
        fixed: vec![mesh::Z_MIN, mesh::X_MAX, mesh::Y_MIN, mesh::Y_MAX],
        absorbing: vec![],
        ctx,
    };
    build_hybrid(plan, scenario, |packing| {
        pick_with(s, scenario, Some(packing), ctx)
    })
}

pub fn linear(
    s: &LinearCuttingScene,
    scenario: &Scenario,
    ctx: BuildContext,
) -> Result<BuiltScene, EngineError> {
    let h = s
        .hybrid
        .as_ref()
        .ok_or_else(|| EngineError::invalid("scene.hybrid", "required"))?;
    let sides = vec![mesh::X_MAX, mesh::Y_MIN, mesh::Y_MAX];
    let (fixed, absorbing) = if s.absorbing_sides {
        (vec![mesh::Z_MIN], sides)
    } else {
        ([vec![mesh::Z_MIN], sides].concat(), vec![])
    };
    let plan = Plan {
        h,
        rock: &s.rock,
        b: s.block_m,
        y_tool: 0.5 * (s.block_m[1] + s.spacing_m.unwrap_or(0.0)),
        // The disc's centre ends at the cutting length, its contact chord half a chord ahead.
        path_end_x: s.cutting_length_m
            + (s.cutter.radius_m.powi(2) - (s.cutter.radius_m - s.penetration_m).powi(2))
                .max(0.0)
                .sqrt(),
        fixed,
        absorbing,
        ctx,
    };
    build_hybrid(plan, scenario, |packing| {
        linear_with(s, scenario, Some(packing), ctx)
    })
}
