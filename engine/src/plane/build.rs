//! Building a 2D scene (`dimension: 2`) from a scenario: the generic scene and
//! linear cutting (the cut in plane strain), into a [`PlaneSimulation`].
//! Validation is the scenario's own (`Scenario::validate`, which refuses what
//! the plane does not model, naming the field); the time step is decided by
//! the shared [`choose_time_step`].
use super::bonds::{PlaneBond, PlaneBonds, PlaneStrength};
use super::contacts::PlaneContacts;
use super::discs::Discs;
use super::grid::cell_order;
use super::packing::{pack_region, PlanePacking, PlaneRegion};
use super::simulation::{PlaneSettings, PlaneSimulation};
use super::tools::{circle, cone_section, rectangle, PlaneTool};
use super::wear::PlaneWear;
use super::{lift, Vec2};
use crate::calibration::{Calibration, CalibrationInput};
use crate::cancel::{never, Cancel};
use crate::contact_law::{damping_for_restitution, ContactLaw};
use crate::error::EngineError;
use crate::particles::Motion;
use crate::run::RunPlan;
use crate::scene::{rock_contact_law, SceneInfo};
use crate::timestep::{choose_time_step, CriticalStep, StepBounds, ASSUMED_CONTACTS};
use rand::{Rng, SeedableRng};
use rockcut_proto::*;

/// A built 2D scene: the simulation, its run plan, what the builder measured.
pub struct PlaneScene {
    pub sim: PlaneSimulation,
    pub plan: RunPlan,
    pub info: SceneInfo,
    pub run: RunSpec,
    /// Wall time of each build phase, s (printed by `bench --dimension 2`).
    pub phases: BuildPhases,
}

/// Where a 2D build spends its time, s.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct BuildPhases {
    pub packing_s: f64,
    /// Renumbering the packing in cell order and creating the discs.
    pub discs_s: f64,
    pub bond_search_s: f64,
    pub step_bound_s: f64,
}

/// Run `f`, adding its wall time to `acc`.
fn time_into<T>(acc: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = std::time::Instant::now();
    let out = f();
    *acc += t.elapsed().as_secs_f64();
    out
}

/// Build a 2D scenario (generic or linear cutting, `dimension: 2`) whose rock
/// has micro-parameters.
pub fn build(scenario: &Scenario, cancel: Cancel) -> Result<PlaneScene, EngineError> {
    build_calibrated(scenario, None, cancel)
}

/// Build a 2D scenario with the 2D calibration of its macro rock
/// ([`super::calibrate::calibrate_plane`]; None for micro-parameters).
pub fn build_calibrated(
    scenario: &Scenario,
    calibration: Option<&Calibration>,
    cancel: Cancel,
) -> Result<PlaneScene, EngineError> {
    scenario.validate()?;
    let thickness = scenario.scene.thickness_m().ok_or_else(|| {
        EngineError::invalid("scene.dimension", "is not 2: build it with the 3D build")
    })?;
    let scene = match &scenario.scene {
        Scene::Generic(g) => generic(g, scenario, thickness, None, cancel)?,
        Scene::LinearCutting(s) => linear(s, scenario, thickness, calibration, cancel)?,
        Scene::PickCutting(s) => super::cutting::pick(s, scenario, thickness, calibration, cancel)?,
        Scene::Tbm(s) => super::cutting::tbm(s, scenario, thickness, calibration, cancel)?,
        _ => {
            return Err(EngineError::invalid(
                "scene.kind",
                "2D scenes are generic, linear_cutting, pick_cutting or tbm",
            ))
        }
    };
    with_time_step(scene)
}

/// A 2D generic scenario on a packing given instead of packed (the 2D lab's
/// specimens, lattices): validated, its time step chosen as in [`build`].
pub fn build_with_packing(
    scenario: &Scenario,
    packing: PlanePacking,
) -> Result<PlaneScene, EngineError> {
    scenario.validate()?;
    let (Scene::Generic(g), Some(thickness)) = (&scenario.scene, scenario.scene.thickness_m())
    else {
        return Err(EngineError::invalid(
            "scene.kind",
            "a given packing builds a 2D generic scene",
        ));
    };
    let scene = generic(g, scenario, thickness, Some(packing), &never)?;
    with_time_step(scene)
}

/// The scene's critical step and the run plan it gives.
fn with_time_step(mut scene: PlaneScene) -> Result<PlaneScene, EngineError> {
    let dem = time_into(&mut scene.phases.step_bound_s, || critical_step(&scene.sim));
    let bounds = StepBounds {
        dem,
        coupled_s: None,
    };
    let step = choose_time_step(&bounds, &scene.run)?;
    scene.sim.settings.dt = step.dt_s;
    scene.info.critical_step_s = step.critical_s;
    scene.info.time_step_s = step.dt_s;
    scene.plan = step.plan;
    Ok(scene)
}

/// The generic scene in the plane; `given`: a packing instead of packing here.
pub fn generic(
    g: &GenericScene,
    scenario: &Scenario,
    thickness: f64,
    given: Option<PlanePacking>,
    cancel: Cancel,
) -> Result<PlaneScene, EngineError> {
    let rock = &g.rock;
    let Some(region) = PlaneRegion::of(&rock.region) else {
        return Err(EngineError::invalid(
            "scene.rock.region.shape",
            "a 2D region is a box or an annulus",
        ));
    };
    let mut phases = BuildPhases::default();
    let packing = match given {
        Some(p) => p,
        None => time_into(&mut phases.packing_s, || {
            pack_region(
                &region,
                rock.radius_min_m,
                rock.radius_max_m,
                scenario.seed,
                cancel,
                "scene.rock.region",
            )
        })?,
    };
    let mut discs = time_into(&mut phases.discs_s, || {
        discs_of(&packing, thickness, rock.radius_max_m, rock.density_kg_m3)
    });
    let bonds = time_into(&mut phases.bond_search_s, || {
        rock.bond.as_ref().map(|b| bonds_of(&discs, b))
    });
    let contacts = rock
        .contact
        .as_ref()
        .map(|c| PlaneContacts::new(rock_law(c, thickness)));
    if let PlaneRegion::Rectangle { min, max } = region {
        // An annulus has no faces (validation refuses `fixed_faces` with one).
        fix_faces(&mut discs, &g.fixed_faces, min, max, rock.radius_max_m);
    }
    if g.initial_velocity_m_s > 0.0 {
        random_velocities(&mut discs, g.initial_velocity_m_s, scenario.seed);
    }
    let mut tools = Vec::with_capacity(g.tools.len());
    for t in &g.tools {
        tools.push(tool_of(t, thickness));
    }
    let n = discs.len();
    let r_mean = discs.radius.iter().sum::<f64>() / n.max(1) as f64;
    let info = SceneInfo {
        kind: scenario.scene.kind().into(),
        particles: n,
        bonds: bonds.as_ref().map_or(0, |b| b.len()),
        solid_fraction: packing.area_fraction,
        mean_coordination: 2.0 * bonds.as_ref().map_or(0, |b| b.len()) as f64 / n.max(1) as f64,
        skin_m: 0.1 * r_mean,
        ..Default::default()
    };
    let e_max = rock
        .bond
        .as_ref()
        .map(|b| b.modulus_pa)
        .into_iter()
        .chain(rock.contact.as_ref().map(|c| c.young_modulus_pa))
        .fold(0.0, f64::max);
    let settings = PlaneSettings {
        dt: f64::NAN,
        gravity: Vec2::new(g.gravity_m_s2[0], g.gravity_m_s2[2]),
        local_damping: g.damping.local,
        skin: info.skin_m,
        energy_interval: scenario.run.energy_interval_steps,
        energy_error_limit: scenario.run.energy_error_limit,
        max_speed: (e_max / rock.density_kg_m3).sqrt().max(1.0),
    };
    Ok(PlaneScene {
        sim: PlaneSimulation::new(discs, bonds, contacts, tools, settings),
        plan: RunPlan::default(),
        info,
        run: scenario.run.clone(),
        phases,
    })
}

/// The packing's discs, renumbered in cell order (neighbours close in memory).
fn discs_of(packing: &PlanePacking, thickness: f64, r_max: f64, density: f64) -> Discs {
    let mut discs = Discs::new(thickness);
    for k in cell_order(&packing.centers, 2.0 * r_max) {
        discs.push(packing.centers[k], packing.radii[k], density);
    }
    discs
}

/// Linear cutting in plane strain: a block of [x, z] = [block_m[0], block_m[2]],
/// the cutter's section a circle rolling along x at the penetration; bottom and
/// far end fixed, the entry face free (as in 3D).
fn linear(
    s: &LinearCuttingScene,
    scenario: &Scenario,
    thickness: f64,
    calibration: Option<&Calibration>,
    cancel: Cancel,
) -> Result<PlaneScene, EngineError> {
    let b = s.block_m;
    let rock = box_rock(&s.rock, [0.0; 3], b, calibration)?;
    let (r, p) = (s.cutter.radius_m, s.penetration_m);
    let half_chord = (2.0 * r * p - p * p).sqrt();
    let x0 = -half_chord - rock.radius_max_m;
    let cutter = ToolSpec {
        name: "cutter".into(),
        shape: ToolShape::DiscCutter {
            radius_m: r,
            tip_width_m: s.cutter.tip_width_m,
            flank_half_angle_rad: s.cutter.flank_half_angle_rad,
            hub_radius_m: 0.5 * r,
            segments: s.cutter.segments,
        },
        position_m: [x0, 0.0, b[2] + r - p],
        rotation_rad: [0.0; 3],
        velocity_m_s: [s.speed_m_s, 0.0, 0.0],
        // Rolling without slip on the rock surface.
        angular_velocity_rad_s: [0.0, s.speed_m_s / r, 0.0],
        contact: s.contact.clone(),
    };
    let g = plane_scene(
        rock,
        vec![cutter],
        vec![Face::ZMin, Face::XMax],
        &s.damping,
        thickness,
    );
    let mut sc = scenario.clone();
    sc.run.duration_s = (s.cutting_length_m + x0.abs()) / s.speed_m_s;
    let mut scene = generic(&g, &sc, thickness, None, cancel)?;
    if let Some(w) = &s.wear {
        let tool = &mut scene.sim.tools[0];
        tool.wear = Some(PlaneWear::new(w, tool.outline.len(), thickness));
    }
    record_calibration(&mut scene, &s.rock, calibration);
    Ok(scene)
}

/// A named scene's rock packed in the box [lo, hi] (its x–z rectangle), with
/// its micro-parameters or its 2D calibration's.
pub(super) fn box_rock(
    rock: &RockMaterial,
    lo: [f64; 3],
    hi: [f64; 3],
    calibration: Option<&Calibration>,
) -> Result<RockSpec, EngineError> {
    let (bond, contact) = micro_of(rock, calibration)?;
    Ok(RockSpec {
        region: RegionSpec::Box {
            min_m: lo,
            max_m: hi,
        },
        radius_min_m: rock.radius_min_m,
        radius_max_m: rock.radius_max_m,
        density_kg_m3: rock.density_kg_m3,
        bond: Some(bond.clone()),
        contact: Some(contact.clone()),
        joints: Vec::new(),
        materials: Vec::new(),
        layers: Vec::new(),
    })
}

/// The generic 2D scene of a named scene: its rock, tools and fixed faces.
pub(super) fn plane_scene(
    rock: RockSpec,
    tools: Vec<ToolSpec>,
    fixed_faces: Vec<Face>,
    damping: &DampingSpec,
    thickness: f64,
) -> GenericScene {
    GenericScene {
        rock,
        tools,
        fixed_faces,
        damping: damping.clone(),
        gravity_m_s2: [0.0; 3],
        initial_velocity_m_s: 0.0,
        domain: None,
        dimension: 2,
        thickness_m: Some(thickness),
        particles: None,
        bonds: None,
    }
}

/// A macro rock's 2D calibration (target, achieved, error of each property)
/// into `scene_outputs`, so result.json states it.
pub(super) fn record_calibration(
    scene: &mut PlaneScene,
    rock: &RockMaterial,
    calibration: Option<&Calibration>,
) {
    if let (RockModel::Macro(_), Some(c)) = (&rock.model, calibration) {
        let out = &mut scene.sim.scene_outputs;
        for (name, fit) in &c.properties {
            out.insert(format!("calibration_{name}_target"), fit.target);
            out.insert(format!("calibration_{name}_achieved"), fit.achieved);
            out.insert(format!("calibration_{name}_rel_error"), fit.rel_error);
        }
    }
}

/// The rock's micro-parameters: its own, or its 2D calibration's.
pub(super) fn micro_of<'a>(
    rock: &'a RockMaterial,
    calibration: Option<&'a Calibration>,
) -> Result<(&'a BondSpec, &'a ContactSpec), EngineError> {
    match (&rock.model, calibration) {
        (RockModel::Micro { bond, contact }, _) => Ok((bond, contact)),
        (RockModel::Macro(_), Some(c)) if CalibrationInput::of(rock).as_ref() == Some(&c.input) => {
            Ok((&c.micro_parameters.bond, &c.micro_parameters.contact))
        }
        (RockModel::Macro(_), Some(_)) => Err(EngineError::invalid(
            "scene.rock.model",
            "the calibration given is of another rock (density, radii or macro properties differ)",
        )),
        (RockModel::Macro(_), None) => Err(EngineError::invalid(
            "scene.rock.model",
            "macro properties need a 2D calibration first (plane::calibrate::calibrate_plane)",
        )),
    }
}

/// The bonds between neighbours (the 3D pair rule on the lifted centres):
/// r_b = λ min(r_i, r_j), A = 2 r_b t, kn = E A / (r_i + r_j); the seed's law,
/// or the parallel law (bending about y) when `law` is parallel.
fn bonds_of(d: &Discs, b: &BondSpec) -> PlaneBonds {
    let centers: Vec<_> = d.pos.iter().map(|&p| lift(p)).collect();
    let r_mean = d.radius.iter().sum::<f64>() / d.len().max(1) as f64;
    let pairs = crate::bond_laws::pairs::bonded_pairs(&centers, &d.radius, b, r_mean);
    let params = pairs
        .iter()
        .map(|&(i, j)| {
            let (ri, rj) = (d.radius[i as usize], d.radius[j as usize]);
            let area = 2.0 * b.radius_factor * ri.min(rj) * d.thickness_m;
            let kn = b.modulus_pa * area / (ri + rj);
            PlaneBond {
                i,
                j,
                kn,
                kt: b.shear_stiffness_ratio * kn,
                rn: b.tensile_strength_pa * area,
                rt: b.shear_strength_pa * area,
                d0: (d.pos[j as usize] - d.pos[i as usize]).norm(),
            }
        })
        .collect();
    let strength = PlaneStrength {
        tan_phi: b.friction_angle_deg.to_radians().tan(),
    };
    let bonds = PlaneBonds::new(params, strength);
    if b.law != BondLaw::Parallel {
        return bonds;
    }
    let r_b = pairs
        .iter()
        .map(|&(i, j)| b.radius_factor * d.radius[i as usize].min(d.radius[j as usize]))
        .collect();
    bonds.with_parallel(r_b)
}

/// The rock's law with kn = E t (see [`super::contacts::PLANE_R_EFF`]).
fn rock_law(c: &ContactSpec, thickness: f64) -> ContactLaw {
    let mut law = rock_contact_law(c);
    law.stiffness_modulus = c.young_modulus_pa * thickness;
    law
}

/// Discs within one largest radius of a fixed face are held.
fn fix_faces(d: &mut Discs, faces: &[Face], lo: Vec2, hi: Vec2, r: f64) {
    for i in 0..d.len() {
        let x = d.pos[i];
        let on = |f: &Face| match f {
            Face::XMin => x.x - lo.x < r,
            Face::XMax => hi.x - x.x < r,
            Face::ZMin => x.y - lo.y < r,
            Face::ZMax => hi.y - x.y < r,
            Face::YMin | Face::YMax => false,
        };
        if faces.iter().any(on) {
            d.prescribe(i, Vec2::zeros(), 0.0);
        }
    }
}

/// Uniform in ±a per component, the mean momentum removed.
fn random_velocities(d: &mut Discs, a: f64, seed: u64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_7e10_c17e);
    let free: Vec<usize> = (0..d.len()).filter(|&i| d.inv_mass[i] > 0.0).collect();
    let (mut momentum, mut mass) = (Vec2::zeros(), 0.0);
    for &i in &free {
        let v = Vec2::new(rng.random_range(-a..=a), rng.random_range(-a..=a));
        d.vel[i] = v;
        momentum += v * d.mass[i];
        mass += d.mass[i];
    }
    let drift = momentum / mass.max(f64::MIN_POSITIVE);
    for &i in &free {
        d.vel[i] -= drift;
    }
}

/// A tool's outline: a box is its x–z rectangle, a cylinder or disc cutter its
/// circle section; kn = stiffness_modulus_pa · t.
pub fn tool_of(spec: &ToolSpec, thickness: f64) -> PlaneTool {
    let (outline, closed) = match &spec.shape {
        ToolShape::Box { half_extents_m: h } => (rectangle(h[0], h[2]), true),
        ToolShape::Cylinder {
            radius_m, segments, ..
        }
        | ToolShape::DiscCutter {
            radius_m, segments, ..
        } => (circle(*radius_m, *segments), true),
        ToolShape::Cone {
            half_angle_rad,
            height_m,
            ..
        } => (cone_section(*half_angle_rad, *height_m), true),
        // Refused by validation (`Scenario::validate`).
        ToolShape::Stl { .. } | ToolShape::Plane { .. } => (rectangle(0.0, 0.0), true),
    };
    let c = &spec.contact;
    let law = ContactLaw {
        model: ContactModel::Linear,
        stiffness_modulus: c.stiffness_modulus_pa * thickness,
        shear_ratio: c.shear_stiffness_ratio,
        g_star: 0.0,
        friction: c.friction,
        damping: damping_for_restitution(ContactModel::Linear, c.restitution),
    };
    PlaneTool {
        name: spec.name.clone(),
        outline,
        closed,
        position: Vec2::new(spec.position_m[0], spec.position_m[2]),
        angle_rad: spec.rotation_rad[1],
        velocity: Vec2::new(spec.velocity_m_s[0], spec.velocity_m_s[2]),
        angular_velocity: spec.angular_velocity_rad_s[1],
        law,
        candidates: Vec::new(),
        ft: Vec::new(),
        force: Default::default(),
        torque: Default::default(),
        wear: None,
    }
}

/// Gershgorin bound of the discs' critical step (as [`crate::timestep::critical_step`]):
/// ω² ≤ 2 Σk/m + Σk_r/J over bonds, assumed contacts and tools.
pub fn critical_step(sim: &PlaneSimulation) -> CriticalStep {
    let d = &sim.discs;
    let mut best = CriticalStep {
        dt_s: f64::INFINITY,
        particle: 0,
    };
    let n = d.len();
    let (mut k_sum, mut kr_sum, mut nbonds) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    if let Some(b) = &sim.bonds {
        for (k, p) in b.params.iter().enumerate() {
            let (i, j) = (p.i as usize, p.j as usize);
            // The bending spring's row: k_bend on the diagonal and off it.
            let k_bend2 = 2.0 * b.bending_stiffness(k);
            for (a, o) in [(i, j), (j, i)] {
                k_sum[a] += p.kn.max(p.kt);
                kr_sum[a] += p.kt * d.radius[a] * (d.radius[a] + d.radius[o]) + k_bend2;
                nbonds[a] += 1.0;
            }
        }
    }
    let laws: Vec<&ContactLaw> = sim.contacts.iter().map(|c| &c.law).collect();
    let damping_factor = laws
        .iter()
        .copied()
        .chain(sim.tools.iter().map(|t| &t.law))
        .map(|l| l.damping_step_factor())
        .fold(1.0, f64::min);
    for i in 0..n {
        if d.motion[i] != Motion::Free {
            continue;
        }
        let r = d.radius[i];
        let (mut k, mut kr) = (k_sum[i], kr_sum[i]);
        if let Some(law) = laws.first() {
            let kc = law.stiffness_bound(super::contacts::PLANE_R_EFF);
            let z = ASSUMED_CONTACTS.max(nbonds[i]);
            k = k.max(z * kc);
            kr = kr.max(z * kc * law.shear_ratio.min(1.0) * 2.0 * r * r);
        }
        for t in &sim.tools {
            let kc = t.law.stiffness_bound(super::contacts::PLANE_R_EFF);
            k += kc;
            kr += kc * r * r;
        }
        let w2 = 2.0 * k * d.inv_mass[i] + kr * d.inv_inertia[i];
        if w2 > 0.0 {
            let dt = 2.0 / w2.sqrt() * damping_factor;
            if dt < best.dt_s {
                best = CriticalStep {
                    dt_s: dt,
                    particle: i,
                };
            }
        }
    }
    best
}
