//! 2D calibration: the virtual lab tests of the plane, giving E, UCS and σt of
//! a 2D rock (micro-parameters in, macro properties out), as the 3D lab
//! ([`crate::scenes::lab`]) does for spheres.
//!
//! - **Biaxial, unconfined** (plane-strain UCS): a rectangle of bonded discs
//!   between two rigid platens (box tools), the top one moving down at a
//!   constant speed. Stress σ = F / (W t) from the platens' mean load; strain
//!   from two gauge bands of discs at ¼ and ¾ of the height (as strain gauges
//!   on a specimen: the platens' end constraint does not enter E). E is the
//!   least-squares slope of σ against the gauge strain between 10 % and 50 %
//!   of the peak (before it); UCS is the peak.
//! - **Brazilian**: a disc of bonded discs (cut from a packed square) between
//!   two platens; σt = 2 F_peak / (π D t).
//!
//! A test ends when the stress (force) has fallen below half its peak after
//! the peak, or at the largest strain (displacement) asked for.
use super::build::{build_with_packing, PlaneScene};
use super::packing::{pack_rectangle, PlanePacking};
use super::Vec2;
use crate::cancel::never;
use crate::error::EngineError;
use rockcut_proto::*;

/// Micro-parameters of a 2D rock and the thickness of its discs (SI).
#[derive(Clone, Debug)]
pub struct PlaneRock {
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    pub density_kg_m3: f64,
    pub bond: BondSpec,
    pub contact: ContactSpec,
    pub thickness_m: f64,
}

/// How a test loads: platen speed = `speed_ratio` × √(E_bond / ρ), m/s;
/// Cundall local damping; one curve sample every `sample_steps` steps.
#[derive(Clone, Copy, Debug)]
pub struct Loading {
    pub speed_ratio: f64,
    pub local_damping: f64,
    /// Largest strain (biaxial) or platen approach over D (Brazilian).
    pub max_strain: f64,
    pub sample_steps: u64,
    pub seed: u64,
}

/// A biaxial (plane-strain UCS) result: E and UCS in Pa; the curve is
/// (gauge strain, stress Pa), compression positive.
#[derive(Clone, Debug)]
pub struct BiaxialResult {
    pub young_modulus_pa: f64,
    pub strength_pa: f64,
    pub curve: Vec<[f64; 2]>,
    pub bonds: usize,
    pub bonds_broken: usize,
    pub steps: u64,
}

/// A Brazilian result: σt = 2 F / (π D t), Pa; the curve is (platen approach
/// m, platen force N).
#[derive(Clone, Debug)]
pub struct BrazilianResult {
    pub tensile_strength_pa: f64,
    pub peak_force_n: f64,
    pub diameter_m: f64,
    pub curve: Vec<[f64; 2]>,
    pub bonds_broken: usize,
    pub steps: u64,
}

/// A packed rectangle of `width_m` × `height_m` for the biaxial test.
pub fn biaxial_packing(
    rock: &PlaneRock,
    width_m: f64,
    height_m: f64,
    seed: u64,
) -> Result<PlanePacking, EngineError> {
    pack_rectangle(
        Vec2::zeros(),
        Vec2::new(width_m, height_m),
        rock.radius_min_m,
        rock.radius_max_m,
        seed,
        &never,
        "specimen",
    )
}

/// Equal discs of radius `r` in a triangular lattice, `nx` per row, `nz`
/// rows, touching (rows √3 r apart, every other row shifted by r).
pub fn hexagonal(nx: usize, nz: usize, r: f64) -> PlanePacking {
    let (mut centers, mut radii) = (Vec::new(), Vec::new());
    for row in 0..nz {
        let shift = if row % 2 == 1 { r } else { 0.0 };
        for k in 0..nx {
            let x = r + shift + 2.0 * r * k as f64;
            centers.push(Vec2::new(x, r + 3f64.sqrt() * r * row as f64));
            radii.push(r);
        }
    }
    let (lo, hi) = bounds(&centers, &radii);
    let area: f64 = radii.iter().map(|r| std::f64::consts::PI * r * r).sum();
    PlanePacking {
        area_fraction: area / ((hi.x - lo.x) * (hi.y - lo.y)),
        centers,
        radii,
    }
}

/// The discs of `p` that lie wholly inside the circle of diameter `d` centred
/// in the packing's bounding box (the Brazilian specimen).
pub fn cut_disc(p: &PlanePacking, d: f64) -> PlanePacking {
    let (lo, hi) = bounds(&p.centers, &p.radii);
    let c = (lo + hi) * 0.5;
    let keep: Vec<usize> = (0..p.centers.len())
        .filter(|&i| (p.centers[i] - c).norm() + p.radii[i] <= 0.5 * d)
        .collect();
    let area: f64 = keep
        .iter()
        .map(|&i| std::f64::consts::PI * p.radii[i] * p.radii[i])
        .sum();
    PlanePacking {
        centers: keep.iter().map(|&i| p.centers[i] - c).collect(),
        radii: keep.iter().map(|&i| p.radii[i]).collect(),
        area_fraction: area / (std::f64::consts::PI * 0.25 * d * d),
    }
}

/// Run the biaxial (unconfined, plane-strain) test on `packing`.
pub fn biaxial(
    rock: &PlaneRock,
    packing: PlanePacking,
    load: &Loading,
) -> Result<BiaxialResult, EngineError> {
    let (lo, hi) = bounds(&packing.centers, &packing.radii);
    let (width, height) = (hi.x - lo.x, hi.y - lo.y);
    let speed = load.speed_ratio * (rock.bond.modulus_pa / rock.density_kg_m3).sqrt();
    let mut scene = platen_scene(rock, packing, lo, hi, speed, load)?;
    let gauges = Gauges::new(
        &scene,
        lo.y + 0.25 * height,
        lo.y + 0.75 * height,
        rock.radius_max_m,
    );
    let area = width * rock.thickness_m;
    let max_steps = (load.max_strain * height / speed / scene.sim.settings.dt).ceil() as u64;
    let (curve, steps) = run_platens(&mut scene, load.sample_steps, max_steps, |sim, force| {
        [gauges.strain(sim), force / area]
    })?;
    let (peak, at_peak) = peak_of(&curve);
    Ok(BiaxialResult {
        young_modulus_pa: elastic_slope(&curve[..=at_peak], peak),
        strength_pa: peak,
        bonds: scene.info.bonds,
        bonds_broken: scene.sim.bonds_broken(),
        curve,
        steps,
    })
}

/// Run the Brazilian test on a disc specimen of diameter `diameter_m` (`packing`
/// from [`cut_disc`]).
pub fn brazilian(
    rock: &PlaneRock,
    packing: PlanePacking,
    diameter_m: f64,
    load: &Loading,
) -> Result<BrazilianResult, EngineError> {
    let (lo, hi) = bounds(&packing.centers, &packing.radii);
    let speed = load.speed_ratio * (rock.bond.modulus_pa / rock.density_kg_m3).sqrt();
    let mut scene = platen_scene(rock, packing, lo, hi, speed, load)?;
    let dt = scene.sim.settings.dt;
    let max_steps = (load.max_strain * diameter_m / speed / dt).ceil() as u64;
    let (curve, steps) = run_platens(&mut scene, load.sample_steps, max_steps, |sim, force| {
        [speed * sim.time_s, force]
    })?;
    let (peak, _) = peak_of(&curve);
    Ok(BrazilianResult {
        tensile_strength_pa: 2.0 * peak / (std::f64::consts::PI * diameter_m * rock.thickness_m),
        peak_force_n: peak,
        diameter_m,
        curve,
        bonds_broken: scene.sim.bonds_broken(),
        steps,
    })
}

/// The specimen between a fixed bottom platen and a top platen moving down
/// at `speed`, both touching it (box tools twice the specimen's width).
fn platen_scene(
    rock: &PlaneRock,
    packing: PlanePacking,
    lo: Vec2,
    hi: Vec2,
    speed: f64,
    load: &Loading,
) -> Result<PlaneScene, EngineError> {
    let half = Vec2::new(hi.x - lo.x, rock.radius_max_m);
    let mid = 0.5 * (lo.x + hi.x);
    let g = GenericScene {
        rock: RockSpec {
            region: RegionSpec::Box {
                min_m: [lo.x, 0.0, lo.y],
                max_m: [hi.x, 1.0, hi.y],
            },
            radius_min_m: rock.radius_min_m,
            radius_max_m: rock.radius_max_m,
            density_kg_m3: rock.density_kg_m3,
            bond: Some(rock.bond.clone()),
            contact: Some(rock.contact.clone()),
            joints: Vec::new(),
            materials: Vec::new(),
            layers: Vec::new(),
        },
        tools: vec![
            platen(rock, "bottom", half, [mid, lo.y - half.y], 0.0),
            platen(rock, "top", half, [mid, hi.y + half.y], -speed),
        ],
        fixed_faces: Vec::new(),
        damping: DampingSpec {
            local: load.local_damping,
        },
        gravity_m_s2: [0.0; 3],
        initial_velocity_m_s: 0.0,
        domain: None,
        dimension: 2,
        thickness_m: Some(rock.thickness_m),
        particles: None,
        bonds: None,
    };
    let scenario = lab_scenario(g, load.seed);
    build_with_packing(&scenario, packing)
}

/// A frictionless rigid platen of half extents `half` (x, z) at `at` (x, z),
/// moving along z at `vz`: the specimen's ends expand freely (uniaxial stress).
fn platen(rock: &PlaneRock, name: &str, half: Vec2, at: [f64; 2], vz: f64) -> ToolSpec {
    ToolSpec {
        name: name.into(),
        shape: ToolShape::Box {
            half_extents_m: [half.x, half.x, half.y],
        },
        position_m: [at[0], 0.0, at[1]],
        rotation_rad: [0.0; 3],
        velocity_m_s: [0.0, 0.0, vz],
        angular_velocity_rad_s: [0.0; 3],
        contact: ToolContactSpec {
            stiffness_modulus_pa: rock.bond.modulus_pa,
            friction: 0.0,
            restitution: 1.0,
            shear_stiffness_ratio: rock.contact.shear_stiffness_ratio,
            model: ContactModel::Linear,
        },
    }
}

/// The lab scene as a scenario (the run is stepped by the test, not planned).
fn lab_scenario(g: GenericScene, seed: u64) -> Scenario {
    Scenario {
        version: SCENARIO_VERSION,
        name: "2D lab test".into(),
        seed,
        scene: Scene::Generic(g),
        run: RunSpec {
            duration_s: 1.0,
            time_step: TimeStepSpec::default(),
            force_interval_s: 1.0,
            snapshot_interval_s: 0.0,
            energy_interval_steps: 100,
            energy_error_limit: 1.0,
            wear_interval_s: None,
            lab_sample_interval_s: None,
            replicates: Default::default(),
        },
    }
}

/// Step until `max_steps` or until the load has fallen below half its peak
/// after the peak (bonds broken); `sample(sim, platen load N)` every `every` steps.
fn run_platens(
    scene: &mut PlaneScene,
    every: u64,
    max_steps: u64,
    sample: impl Fn(&super::PlaneSimulation, f64) -> [f64; 2],
) -> Result<(Vec<[f64; 2]>, u64), EngineError> {
    let sim = &mut scene.sim;
    let (mut curve, mut peak) = (Vec::new(), 0.0f64);
    while sim.step < max_steps {
        sim.step()?;
        if !sim.step.is_multiple_of(every.max(1)) {
            continue;
        }
        // The mean of the two platens' loads: the specimen's, whatever lag
        // the loading wave leaves between its ends.
        let force = 0.5 * (sim.tools[1].force.z - sim.tools[0].force.z);
        let s = sample(sim, force);
        curve.push(s);
        peak = peak.max(s[1]);
        // Failure, not an elastic transient: bonds have broken.
        if s[1] < 0.5 * peak && sim.bonds_broken() > 0 {
            break;
        }
    }
    if curve.is_empty() {
        return Err(EngineError::invalid("lab", "the test took no sample"));
    }
    Ok((curve, sim.step))
}

/// Mean z of the discs in two bands: the gauge length between them.
struct Gauges {
    lower: Vec<usize>,
    upper: Vec<usize>,
    length0: f64,
}

impl Gauges {
    fn new(scene: &PlaneScene, z_lower: f64, z_upper: f64, band: f64) -> Gauges {
        let pos = &scene.sim.discs.pos;
        let near = |z: f64| {
            (0..pos.len())
                .filter(|&i| (pos[i].y - z).abs() < band)
                .collect()
        };
        let mut g = Gauges {
            lower: near(z_lower),
            upper: near(z_upper),
            length0: 0.0,
        };
        g.length0 = g.length(&scene.sim);
        g
    }

    fn length(&self, sim: &super::PlaneSimulation) -> f64 {
        let mean = |set: &[usize]| {
            set.iter().map(|&i| sim.discs.pos[i].y).sum::<f64>() / set.len().max(1) as f64
        };
        mean(&self.upper) - mean(&self.lower)
    }

    /// Compressive strain between the bands.
    fn strain(&self, sim: &super::PlaneSimulation) -> f64 {
        1.0 - self.length(sim) / self.length0
    }
}

/// The largest load of the curve and its sample.
fn peak_of(curve: &[[f64; 2]]) -> (f64, usize) {
    curve
        .iter()
        .enumerate()
        .fold((f64::NEG_INFINITY, 0), |best, (k, s)| {
            if s[1] > best.0 {
                (s[1], k)
            } else {
                best
            }
        })
}

/// Least-squares slope of stress over strain for the samples between 10 %
/// and 50 % of the peak stress (NaN with fewer than two).
fn elastic_slope(curve: &[[f64; 2]], peak: f64) -> f64 {
    let pts: Vec<&[f64; 2]> = curve
        .iter()
        .filter(|s| s[1] >= 0.1 * peak && s[1] <= 0.5 * peak)
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = (
        pts.iter().map(|s| s[0]).sum::<f64>() / n,
        pts.iter().map(|s| s[1]).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|s| (s[0] - mx) * (s[1] - my)).sum();
    let sxx: f64 = pts.iter().map(|s| (s[0] - mx) * (s[0] - mx)).sum();
    sxy / sxx
}

/// Bounding box of the discs (their outlines), m.
fn bounds(centers: &[Vec2], radii: &[f64]) -> (Vec2, Vec2) {
    centers.iter().zip(radii).fold(
        (Vec2::repeat(f64::INFINITY), Vec2::repeat(f64::NEG_INFINITY)),
        |(lo, hi), (c, &r)| {
            (
                lo.inf(&(c - Vec2::repeat(r))),
                hi.sup(&(c + Vec2::repeat(r))),
            )
        },
    )
}
