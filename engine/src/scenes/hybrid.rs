//! Hybrid cutting scenes: bonded particles within a zone around the tool path
//! (or a user box), linear tetrahedra elsewhere, tied in an overlap
//! ([`crate::coupling`]).
//!
//! The particles are those of the pure-DEM scene's packing (same region, radii,
//! seed) whose centres lie in the DEM zone or the overlap, so the rock near the
//! tool is the same rock. The FE mesh is a structured box of cells of about
//! `element_size_m`, without the cells inside the DEM zone; the zone is snapped
//! outward to cell faces. The FE material has the calibrated macroscopic E and ν
//! of the bonded rock and its bulk density ρ × solid fraction; its supports are
//! the DEM scene's fixed faces (absorbing faces become Lysmer–Kuhlemeyer dashpots).
use super::cutting::{block, linear_with, pick_with};
use super::rock_spec;
use crate::coupling::{apply_weights, Hybrid, Method, Overlap};
use crate::error::EngineError;
use crate::fem::{mesh, Elastic, FemModel, TetMesh};
use crate::packing::{pack, Packing, PackingSpec};
use crate::particles::Vec3;
use crate::run::RunPlan;
use crate::scene::{region_of, BuiltScene};
use crate::timestep::critical_step;
use rockcut_proto::*;

const FAR: f64 = 1e3;

/// The structured cell grid over the block.
struct Grid {
    n: [usize; 3],
    h: Vec3,
}

impl Grid {
    fn new(b: &[f64; 3], e: f64) -> Grid {
        let n = [0, 1, 2].map(|k| ((b[k] / e).round() as usize).max(1));
        Grid {
            n,
            h: Vec3::new(b[0] / n[0] as f64, b[1] / n[1] as f64, b[2] / n[2] as f64),
        }
    }
    /// Round `lo` down and `hi` up to cell faces (inside the block keeps its meaning).
    fn snap(&self, lo: Vec3, hi: Vec3) -> (Vec3, Vec3) {
        let snap_lo = |k: usize| {
            if lo[k] <= -FAR * 0.5 {
                lo[k]
            } else {
                (lo[k] / self.h[k] + 1e-9).floor() * self.h[k]
            }
        };
        let snap_hi = |k: usize| {
            if hi[k] >= FAR * 0.5 {
                hi[k]
            } else {
                (hi[k] / self.h[k] - 1e-9).ceil() * self.h[k]
            }
        };
        (
            Vec3::new(snap_lo(0), snap_lo(1), snap_lo(2)),
            Vec3::new(snap_hi(0), snap_hi(1), snap_hi(2)),
        )
    }
}

/// The DEM core: the user box, or |y − y_tool| < half-width and z > top − depth
/// along the whole cut; snapped outward to cell faces.
fn core(h: &HybridSpec, b: &[f64; 3], y_tool: f64, grid: &Grid) -> (Vec3, Vec3) {
    let (lo, hi) = match &h.dem_box {
        Some(z) => (
            Vec3::new(z.min_m[0], z.min_m[1], z.min_m[2]),
            Vec3::new(z.max_m[0], z.max_m[1], z.max_m[2]),
        ),
        None => (
            Vec3::new(-FAR, y_tool - h.dem_half_width_m, b[2] - h.dem_depth_m),
            Vec3::new(FAR, y_tool + h.dem_half_width_m, FAR),
        ),
    };
    grid.snap(lo, hi)
}

/// E and ν of the bonded rock as a continuum: the calibration's measured values
/// (macro rock), or the contact spec's (micro rock, an approximation).
fn continuum(rock: &RockMaterial, spec: &RockSpec) -> Result<(f64, f64), EngineError> {
    Ok(match &rock.model {
        RockModel::Macro(m) => {
            let r = crate::calibrate::calibrate_report(rock, m)?;
            (r.young_modulus_pa, r.poisson_ratio)
        }
        RockModel::Micro { .. } => {
            let c = spec
                .contact
                .as_ref()
                .expect("named scenes have a contact law");
            (c.young_modulus_pa, c.poisson_ratio)
        }
    })
}

struct Plan<'a> {
    h: &'a HybridSpec,
    rock: &'a RockMaterial,
    b: [f64; 3],
    y_tool: f64,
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
    let mut packing = pack(&PackingSpec {
        region: region_of(&spec.region),
        r_min: spec.radius_min_m,
        r_max: spec.radius_max_m,
        seed,
    })
    .map_err(|crate::packing::PackingError::Invalid { field, reason }| {
        EngineError::invalid(format!("scene.rock.{field}"), reason)
    })?;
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

/// Mesh, weights, links and time step: turn a DEM scene on the reduced packing into the hybrid.
fn attach(
    built: &mut BuiltScene,
    duration_s: f64,
    p: &Plan,
    spec: &RockSpec,
    overlap: Overlap,
    grid: &Grid,
    scenario: &Scenario,
) -> Result<(), EngineError> {
    let (e, nu) = continuum(p.rock, spec)?;
    let material = Elastic {
        young_modulus_pa: e,
        poisson_ratio: nu,
        density_kg_m3: p.rock.density_kg_m3 * built.info.solid_fraction,
    };
    let mesh = TetMesh::box_mesh_where(Vec3::zeros(), Vec3::from(p.b), grid.n, |c| {
        overlap.distance(c) > 0.0
    });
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
    let hybrid = Hybrid::new(fem, &sim.particles, overlap, method)
        .map_err(|e| EngineError::invalid("scene.hybrid", e))?;
    let crit = hybrid.critical_step(&sim.particles, dem.dt_s);
    let ts = &scenario.run.time_step;
    let dt = match ts.fixed_s {
        Some(dt) if dt > crit && !ts.force => {
            return Err(EngineError::invalid(
                "run.time_step.fixed_s",
                format!("{dt:.4e} s exceeds the hybrid critical step {crit:.4e} s; use a smaller step or set run.time_step.force = true"),
            ))
        }
        Some(dt) => dt,
        None => ts.safety_factor * crit,
    };
    sim.settings.dt = dt;
    let out = &mut sim.scene_outputs;
    out.insert("fe_nodes".into(), hybrid.fem.nodes() as f64);
    out.insert("fe_elements".into(), hybrid.fem.tets.len() as f64);
    out.insert("coupled_particles".into(), hybrid.links.len() as f64);
    out.insert("fe_young_modulus_pa".into(), e);
    out.insert("fe_critical_step_s".into(), hybrid.fem.critical_step());
    sim.hybrid = Some(Box::new(hybrid));
    built.info.critical_step_s = crit;
    built.info.time_step_s = dt;
    let mut run = scenario.run.clone();
    run.duration_s = duration_s;
    built.plan = RunPlan::new(&run, dt);
    Ok(())
}

fn build_hybrid(
    p: Plan,
    scenario: &Scenario,
    dem: impl FnOnce(Packing) -> Result<(BuiltScene, f64), EngineError>,
) -> Result<BuiltScene, EngineError> {
    let spec = rock_spec(p.rock, block(&p.b))?;
    let grid = Grid::new(&p.b, p.h.element_size_m);
    let (core_min, core_max) = core(p.h, &p.b, p.y_tool, &grid);
    let overlap = Overlap {
        core_min,
        core_max,
        width_m: p.h.overlap_m,
    };
    let packing = dem_packing(&p, &spec, &overlap, scenario.seed)?;
    let (mut built, duration) = dem(packing)?;
    attach(&mut built, duration, &p, &spec, overlap, &grid, scenario)?;
    Ok(built)
}

pub fn pick(s: &PickCuttingScene, scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    let h = s
        .hybrid
        .as_ref()
        .ok_or_else(|| EngineError::invalid("scene.hybrid", "required"))?;
    let plan = Plan {
        h,
        rock: &s.rock,
        b: s.block_m,
        y_tool: 0.5 * s.block_m[1],
        fixed: vec![mesh::Z_MIN, mesh::X_MAX, mesh::Y_MIN, mesh::Y_MAX],
        absorbing: vec![],
    };
    build_hybrid(plan, scenario, |packing| {
        pick_with(s, scenario, Some(packing))
    })
}

pub fn linear(s: &LinearCuttingScene, scenario: &Scenario) -> Result<BuiltScene, EngineError> {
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
        fixed,
        absorbing,
    };
    build_hybrid(plan, scenario, |packing| {
        linear_with(s, scenario, Some(packing))
    })
}
