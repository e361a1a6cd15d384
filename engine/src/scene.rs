//! The generic building blocks of a [`Simulation`]: a packed rock region, its
//! bonds and contact law, fixed faces, tools, the time step; the generic scene
//! is made of them and the named scenes ([`crate::scenes`]) reuse them. Everything
//! is checked here, once, with the field path of the offending value; the step
//! loop then trusts its inputs. The entry points are in [`crate::build`].
use crate::bonds::{BondParams, Bonds, LawChoice};
use crate::cancel::Cancel;
use crate::contact_law::{damping_for_restitution, ContactLaw};
use crate::contacts::Contacts;
use crate::error::EngineError;
use crate::mesh::TriMesh;
use crate::packing::{pack_cancellable, region_of, Packing, PackingSpec, Region};
use crate::particles::{Particles, Vec3};
use crate::run::RunPlan;
use crate::simulation::{Settings, Simulation};
use crate::timestep::{critical_step, StepBounds};
use crate::tools::Tool;
use nalgebra::UnitQuaternion;
use rand::{Rng, SeedableRng};
use rockcut_proto::*;

/// A built scene: the simulation, how long to run it, and what the builder measured.
pub struct BuiltScene {
    pub sim: Simulation,
    /// Set with dt by the build's one time-step decision
    /// ([`crate::timestep::choose_time_step`]).
    pub plan: RunPlan,
    pub info: SceneInfo,
    /// The contributors' bounds on the time step, gathered while building.
    pub bounds: StepBounds,
    /// The run the plan follows (a named scene's own duration in it).
    pub run: RunSpec,
}

/// Facts about the built scene, for reports and MCAP metadata.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SceneInfo {
    pub kind: String,
    pub particles: usize,
    pub bonds: usize,
    pub solid_fraction: f64,
    pub mean_coordination: f64,
    pub critical_step_s: f64,
    pub time_step_s: f64,
    pub skin_m: f64,
}

fn v3(a: &[f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

/// Order particles along a Morton curve so neighbours sit close in memory.
fn morton_order(centers: &[Vec3], cell: f64) -> Vec<u32> {
    let lo = centers
        .iter()
        .fold(Vec3::repeat(f64::INFINITY), |a, c| a.inf(c));
    let spread = |x: u64| {
        let mut x = x & 0x1f_ffff;
        x = (x | x << 32) & 0x1f00000000ffff;
        x = (x | x << 16) & 0x1f0000ff0000ff;
        x = (x | x << 8) & 0x100f00f00f00f00f;
        x = (x | x << 4) & 0x10c30c30c30c30c3;
        (x | x << 2) & 0x1249249249249249
    };
    let mut keyed: Vec<(u64, u32)> = centers
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let q = |k: usize| ((c[k] - lo[k]) / cell).max(0.0) as u64;
            (
                spread(q(0)) | spread(q(1)) << 1 | spread(q(2)) << 2,
                i as u32,
            )
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Contact law of the rock from its spec.
pub fn rock_contact_law(c: &ContactSpec) -> ContactLaw {
    let (e, nu) = (c.young_modulus_pa, c.poisson_ratio);
    let g = e / (2.0 * (1.0 + nu));
    let stiffness_modulus = match c.model {
        ContactModel::Linear => e,
        ContactModel::HertzMindlin => e / (2.0 * (1.0 - nu * nu)),
    };
    ContactLaw {
        model: c.model,
        stiffness_modulus,
        shear_ratio: c.shear_stiffness_ratio,
        g_star: g / (2.0 * (2.0 - nu)),
        friction: c.friction,
        damping: damping_for_restitution(c.model, c.restitution),
    }
}

fn tool_mesh(shape: &ToolShape, field: &str) -> Result<TriMesh, EngineError> {
    let err =
        |e: crate::mesh::MeshError| EngineError::invalid(format!("{field}.shape"), e.to_string());
    match shape {
        ToolShape::Box { half_extents_m } => TriMesh::cuboid(v3(half_extents_m)).map_err(err),
        ToolShape::Cylinder {
            radius_m,
            length_m,
            segments,
        } => TriMesh::cylinder(*radius_m, *length_m, *segments).map_err(err),
        ToolShape::DiscCutter {
            radius_m,
            tip_width_m,
            flank_half_angle_rad,
            hub_radius_m,
            segments,
        } => TriMesh::disc_cutter(
            *radius_m,
            *tip_width_m,
            *flank_half_angle_rad,
            *hub_radius_m,
            *segments,
        )
        .map_err(err),
        ToolShape::Cone {
            half_angle_rad,
            height_m,
            segments,
        } => TriMesh::cone(*half_angle_rad, *height_m, *segments).map_err(err),
        ToolShape::Plane {
            normal,
            half_extent_m,
        } => TriMesh::square(v3(normal), *half_extent_m).map_err(err),
        ToolShape::Stl { data_base64, scale } => {
            use base64::Engine;
            let bytes = base64::engine::general_purpose::STANDARD
                .decode(data_base64.as_bytes())
                .map_err(|e| {
                    EngineError::invalid(
                        format!("{field}.shape.data_base64"),
                        format!("not base64: {e}"),
                    )
                })?;
            TriMesh::from_stl(&bytes, *scale).map_err(err)
        }
    }
}

pub fn tool_of(
    spec: &ToolSpec,
    field: &str,
    rock: Option<&ContactSpec>,
) -> Result<Tool, EngineError> {
    let mesh = tool_mesh(&spec.shape, field)?;
    let c = &spec.contact;
    let stiffness_modulus = match c.model {
        ContactModel::Linear => c.stiffness_modulus_pa,
        ContactModel::HertzMindlin => {
            let rock = rock.ok_or_else(|| {
                EngineError::invalid(
                    format!("{field}.contact.model"),
                    "hertz_mindlin needs scene.rock.contact (its E and ν)",
                )
            })?;
            rock.young_modulus_pa / (1.0 - rock.poisson_ratio * rock.poisson_ratio)
        }
    };
    let g_star = rock.map_or(0.0, |r| {
        let g = r.young_modulus_pa / (2.0 * (1.0 + r.poisson_ratio));
        g / (2.0 - r.poisson_ratio)
    });
    let law = ContactLaw {
        model: c.model,
        stiffness_modulus,
        shear_ratio: c.shear_stiffness_ratio,
        g_star,
        friction: c.friction,
        damping: damping_for_restitution(c.model, c.restitution),
    };
    let rotation = UnitQuaternion::from_scaled_axis(v3(&spec.rotation_rad));
    let mut tool = Tool::new(spec.name.clone(), mesh, v3(&spec.position_m), rotation, law);
    tool.velocity = v3(&spec.velocity_m_s);
    tool.angular_velocity = v3(&spec.angular_velocity_rad_s);
    Ok(tool)
}

/// The particles a scene lists, as a packing (in their order).
fn listed_packing(list: &[ParticleSpec], region_volume: f64) -> Packing {
    let volume: f64 = list
        .iter()
        .map(|q| 4.0 / 3.0 * std::f64::consts::PI * q.radius_m.powi(3))
        .sum();
    Packing {
        centers: list.iter().map(|q| v3(&q.position_m)).collect(),
        radii: list.iter().map(|q| q.radius_m).collect(),
        solid_fraction: volume / region_volume,
    }
}

/// Listed particles' initial velocity and spin; a fixed one keeps them (prescribed).
fn set_listed_motion(p: &mut Particles, list: &[ParticleSpec]) {
    for (i, q) in list.iter().enumerate() {
        let (v, w) = (v3(&q.velocity_m_s), v3(&q.spin_rad_s));
        if q.fixed {
            p.prescribe(i, v, w);
        } else {
            p.vel[i] = v;
            p.omega[i] = w;
        }
    }
}

/// The generic scene: a packed (or given) rock region, its bonds and contact
/// law, fixed faces, tools, initial velocities and the time step.
pub fn build_generic(
    g: &GenericScene,
    scenario: &Scenario,
    given: Option<Packing>,
    cancel: Cancel,
) -> Result<BuiltScene, EngineError> {
    let rock = &g.rock;
    let region = region_of(&rock.region);
    let listed = g.particles.as_deref();
    let packing = packing_of(g, scenario, given, cancel)?;
    // Listed particles keep the user's order, so index k is entry k in every output.
    let order = match listed {
        Some(_) => (0..packing.centers.len() as u32).collect(),
        None => morton_order(&packing.centers, 2.0 * rock.radius_max_m),
    };
    let centers: Vec<Vec3> = order.iter().map(|&i| packing.centers[i as usize]).collect();
    let radii: Vec<f64> = order.iter().map(|&i| packing.radii[i as usize]).collect();
    let materials = materials_of(g, &centers, &order);
    let densities = crate::materials::densities(rock);
    let mut particles = Particles::default();
    for ((c, r), &m) in centers.iter().zip(&radii).zip(&materials) {
        particles.push(*c, *r, m, densities[m as usize]);
    }
    let r_mean = radii.iter().sum::<f64>() / radii.len().max(1) as f64;
    let mut info = SceneInfo {
        kind: scenario.scene.kind().into(),
        particles: particles.len(),
        solid_fraction: packing.solid_fraction,
        ..Default::default()
    };

    let grain = grains_of(g, &centers, &region, scenario.seed);
    let bonds = bonds_of(g, &centers, &radii, &materials, r_mean, grain.as_deref());
    info.bonds = bonds.as_ref().map_or(0, |b| b.len());
    info.mean_coordination = crate::packing::mean_coordination(&centers, &radii, 0.1 * r_mean);
    let contacts = rock.contact.as_ref().map(|c| {
        Contacts::new(rock_contact_law(c)).with_mixing(crate::materials::PairLaws::of(rock))
    });

    fix_faces(&mut particles, &g.fixed_faces, &region, rock.radius_max_m);
    if let Some(list) = listed {
        set_listed_motion(&mut particles, list);
    }
    if g.initial_velocity_m_s > 0.0 {
        random_initial_velocities(&mut particles, g.initial_velocity_m_s, scenario.seed);
    }

    let mut tools = Vec::with_capacity(g.tools.len());
    for (k, t) in g.tools.iter().enumerate() {
        tools.push(tool_of(
            t,
            &format!("scene.tools[{k}]"),
            rock.contact.as_ref(),
        )?);
    }

    hertz_tools_need_one_material(g)?;
    let tool_laws: Vec<ContactLaw> = tools.iter().map(|t| t.law).collect();
    let contact_bound = contacts
        .as_ref()
        .map(|c| c.mixing.as_ref().map_or(c.law, |m| m.envelope()));
    let crit = critical_step(
        &particles,
        bonds.as_ref(),
        contact_bound.as_ref(),
        &tool_laws,
    );
    // dt is decided once the whole scene is assembled (`build`): NaN until then.
    let dt = f64::NAN;
    info.skin_m = 0.1 * r_mean;

    let settings = settings_of(g, scenario, &region, dt, info.skin_m);
    Ok(BuiltScene {
        sim: Simulation::new(particles, bonds, contacts, tools, settings),
        plan: RunPlan::default(),
        info,
        bounds: StepBounds {
            dem: crit,
            coupled_s: None,
        },
        run: scenario.run.clone(),
    })
}

/// The rock's particles: the listed ones, a given packing, or a new one.
fn packing_of(
    g: &GenericScene,
    scenario: &Scenario,
    given: Option<Packing>,
    cancel: Cancel,
) -> Result<Packing, EngineError> {
    let rock = &g.rock;
    let packing = match (given, g.particles.as_deref()) {
        (_, Some(list)) => listed_packing(list, region_of(&rock.region).volume()),
        (Some(p), None) => p,
        (None, None) => pack_cancellable(
            &PackingSpec {
                region: region_of(&rock.region),
                r_min: rock.radius_min_m,
                r_max: rock.radius_max_m,
                seed: scenario.seed,
            },
            cancel,
        )
        .map_err(|e| e.at("scene.rock."))?,
    };
    if packing.centers.is_empty() {
        return Err(EngineError::invalid(
            "scene.rock",
            "the packing holds no particle",
        ));
    }
    Ok(packing)
}

/// Each particle's material: listed, or by layer (in the particles' `order`).
fn materials_of(g: &GenericScene, centers: &[Vec3], order: &[u32]) -> Vec<u16> {
    if let Some(list) = g.particles.as_deref() {
        return order.iter().map(|&i| list[i as usize].material).collect();
    }
    match crate::materials::Layers::of(&g.rock) {
        Some(layers) => centers.iter().map(|c| layers.material_at(c)).collect(),
        None => vec![0; centers.len()],
    }
}

/// A Hertz tool's stiffness is from the rock's E and ν: one material only.
fn hertz_tools_need_one_material(g: &GenericScene) -> Result<(), EngineError> {
    if g.rock.materials.is_empty() {
        return Ok(());
    }
    match g
        .tools
        .iter()
        .position(|t| t.contact.model == ContactModel::HertzMindlin)
    {
        Some(k) => Err(EngineError::invalid(
            format!("scene.tools[{k}].contact.model"),
            "hertz_mindlin tool contact takes the rock's E and ν: not available with rock.materials (use linear)",
        )),
        None => Ok(()),
    }
}

/// The rock's bonds (listed pairs or the pairing rule), with their law and joints.
fn bonds_of(
    g: &GenericScene,
    centers: &[Vec3],
    radii: &[f64],
    materials: &[u16],
    r_mean: f64,
    grain: Option<&[u32]>,
) -> Option<Bonds> {
    let rock = &g.rock;
    let per_material = crate::materials::bond_materials(rock)?;
    rock.bond.as_ref().map(|b| {
        let pairs = match &g.bonds {
            Some(listed) => listed.iter().map(|&[i, j]| (i.min(j), i.max(j))).collect(),
            None => crate::bond_laws::pairs::bonded_pairs(centers, radii, b, r_mean),
        };
        let mut params: Vec<BondParams> = pairs
            .iter()
            .map(|&(i, j)| {
                let (ri, rj) = (radii[i as usize], radii[j as usize]);
                let rb = b.radius_factor * ri.min(rj);
                let area = std::f64::consts::PI * rb * rb;
                let (mi, mj) = (materials[i as usize], materials[j as usize]);
                let (kn, rn, rt) = crate::materials::bond_constants(
                    &per_material[mi as usize],
                    &per_material[mj as usize],
                    ri,
                    rj,
                    area,
                );
                BondParams {
                    i,
                    j,
                    kn,
                    kt: b.shear_stiffness_ratio * kn,
                    rn,
                    rt,
                    d0: (centers[j as usize] - centers[i as usize]).norm(),
                }
            })
            .collect();
        // Before the joints: a jointed bond takes the joint's strengths, not the grain's.
        if let (Some(grain), Some(spec)) = (grain, b.grains.as_ref()) {
            crate::grains::strengthen_intra_grain(&mut params, grain, spec);
        }
        let joints =
            crate::bond_laws::joints::assign_joints(&rock.joints, centers, radii, &mut params);
        Bonds::new(centers.len(), params)
            .with_law(LawChoice::of(b))
            .with_joints(&joints)
    })
}

/// Each particle's grain (`rock.bond.grains`; None without grains).
fn grains_of(g: &GenericScene, centers: &[Vec3], region: &Region, seed: u64) -> Option<Vec<u32>> {
    let spec = g.rock.bond.as_ref()?.grains.as_ref()?;
    let (lo, hi) = region.bounds();
    Some(crate::grains::partition(centers, lo, hi, spec.size_m, seed))
}

/// Fixed faces: particles within one largest radius of a face of the region's bounding box.
fn fix_faces(particles: &mut Particles, faces: &[Face], region: &Region, r_max: f64) {
    let (lo, hi) = region.bounds();
    for i in 0..particles.len() {
        let x = particles.pos[i];
        let r = r_max;
        let on = |f: &Face| match f {
            Face::XMin => x.x - lo.x < r,
            Face::XMax => hi.x - x.x < r,
            Face::YMin => x.y - lo.y < r,
            Face::YMax => hi.y - x.y < r,
            Face::ZMin => x.z - lo.z < r,
            Face::ZMax => hi.z - x.z < r,
        };
        if faces.iter().any(on) {
            particles.prescribe(i, Vec3::zeros(), Vec3::zeros());
        }
    }
}

/// Uniform random velocities in ±a per component for the free particles,
/// with the mean momentum taken out (the rock as a whole stays at rest).
fn random_initial_velocities(particles: &mut Particles, a: f64, seed: u64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed_7e10_c17e);
    let (mut momentum, mut mass) = (Vec3::zeros(), 0.0);
    let free: Vec<usize> = (0..particles.len())
        .filter(|&i| particles.inv_mass[i] > 0.0)
        .collect();
    for &i in &free {
        let v = Vec3::new(
            rng.random_range(-a..=a),
            rng.random_range(-a..=a),
            rng.random_range(-a..=a),
        );
        particles.vel[i] = v;
        momentum += v * particles.mass[i];
        mass += particles.mass[i];
    }
    let drift = momentum / mass.max(f64::MIN_POSITIVE);
    for &i in &free {
        particles.vel[i] -= drift;
    }
}

/// The simulation settings of a generic scene: damping, gravity, energy
/// checks, the runaway-speed limit and the escape domain.
fn settings_of(
    g: &GenericScene,
    scenario: &Scenario,
    region: &Region,
    dt: f64,
    skin: f64,
) -> Settings {
    let rock = &g.rock;
    let (lo, hi) = region.bounds();
    let further = rock.materials.iter().flat_map(|m| {
        let bond = m.bond.as_ref().map(|b| b.modulus_pa);
        bond.into_iter()
            .chain(m.contact.as_ref().map(|c| c.young_modulus_pa))
    });
    let e_max = rock
        .bond
        .as_ref()
        .map(|b| b.modulus_pa)
        .into_iter()
        .chain(rock.contact.as_ref().map(|c| c.young_modulus_pa))
        .chain(further)
        .fold(0.0, f64::max);
    let rho_min = crate::materials::densities(rock)
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let domain = match &g.domain {
        Some(d) => (v3(&d.min_m), v3(&d.max_m)),
        None => {
            let grow = Vec3::repeat((hi - lo).max());
            (lo - grow, hi + grow)
        }
    };
    Settings {
        dt,
        gravity: v3(&g.gravity_m_s2),
        local_damping: g.damping.local,
        skin,
        energy_interval: scenario.run.energy_interval_steps,
        energy_error_limit: scenario.run.energy_error_limit,
        max_speed: (e_max / rho_min).sqrt().max(1.0),
        domain: Some(domain),
    }
}
