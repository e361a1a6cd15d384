//! Linear cutting with a disc cutter, and roadheader pick cutting.
//!
//! Both cut along +x through a block [0, Lx] × [0, Ly] × [0, Lz] whose top face
//! is z = Lz. The base is fixed; the far end and the sides (y) are fixed or
//! absorbing; the entry face x = 0 is free. The run lasts
//! until the tool has travelled `cutting_length_m` (`run.duration_s` is replaced).
use super::rock_spec;
use super::BuildContext;
use crate::cancel::Cancel;
use crate::contacts::SurfaceLaw;
use crate::error::EngineError;
use crate::packing::{pack_cancellable, Packing, PackingSpec, Region};
use crate::particles::{Motion, Vec3};
use crate::ring::ParticleRing;
use crate::scene::{build_generic, BuiltScene};
use crate::simulation::{Damper, Simulation};
use crate::tools::NaturalFrame;
use crate::wear::Wear;
use rockcut_proto::*;

/// The disc turns on its own axle (its local y) instead of with the tool: the
/// tool only translates and the whole surface is one roller.
fn rolling_disc(
    tool: &mut crate::tools::Tool,
    spec: &RollingSpec,
    radius: f64,
    s: &LinearCuttingScene,
) -> Result<(), EngineError> {
    use crate::rolling::{Roller, Rollers};
    if s.particle_ring.is_some() || s.wear.is_some() {
        // Wear is kept per triangle of a mesh that does not turn with the spin.
        return Err(EngineError::invalid(
            "scene.cutter.rolling",
            "is not available with wear or particle_ring yet",
        ));
    }
    let mode = super::tbm::spin_mode(spec, &tool.mesh);
    tool.angular_velocity = Vec3::zeros();
    let mut rollers = Rollers {
        part: vec![0; tool.mesh.triangles.len()],
        rollers: vec![Roller::new(
            Vec3::zeros(),
            Vec3::y(),
            -Vec3::z(),
            radius,
            mode,
        )],
    };
    rollers.start_rolling(
        &tool.position,
        &tool.rotation,
        &tool.velocity,
        &tool.angular_velocity,
    );
    tool.rollers = Some(rollers);
    Ok(())
}

/// Forces on the tool as the rock pushes it: resisting the cut (−x), sideways (y), upward (z).
fn cutting_frame(first: &str) -> NaturalFrame {
    NaturalFrame {
        axes: [first.into(), "side".into(), "normal".into()],
        basis: [-Vec3::x(), Vec3::y(), Vec3::z()],
    }
}

/// The block packed in two layers: the rock's radii down to `fine_depth_m`
/// under the top face, radii × `coarse_factor` below (seeds s and s + 1).
fn graded_packing(
    b: &[f64; 3],
    rock: &RockSpec,
    g: &GradedSpec,
    seed: u64,
    cancel: Cancel,
) -> Result<Packing, EngineError> {
    let split = b[2] - g.fine_depth_m;
    let layer = |z0: f64, z1: f64, f: f64, seed: u64| {
        pack_cancellable(
            &PackingSpec {
                region: Region::Box {
                    min: Vec3::new(0.0, 0.0, z0),
                    max: Vec3::new(b[0], b[1], z1),
                },
                r_min: rock.radius_min_m * f,
                r_max: rock.radius_max_m * f,
                seed,
            },
            cancel,
        )
        .map_err(|e| e.at("scene.graded: "))
    };
    let fine = layer(split, b[2], 1.0, seed)?;
    let coarse = layer(0.0, split, g.coarse_factor, seed + 1)?;
    let volume = |p: &Packing| {
        p.radii
            .iter()
            .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r.powi(3))
            .sum::<f64>()
    };
    let solid = (volume(&fine) + volume(&coarse)) / (b[0] * b[1] * b[2]);
    Ok(Packing {
        centers: fine.centers.into_iter().chain(coarse.centers).collect(),
        radii: fine.radii.into_iter().chain(coarse.radii).collect(),
        solid_fraction: solid,
    })
}

/// The packing of a cutting scene's block: the one given (a hybrid's subset), the
/// graded one, or None for the generic uniform one; a graded rock gets its radius
/// range widened to cover the coarse layer.
fn block_packing(
    b: &[f64; 3],
    rock: &mut RockSpec,
    graded: &Option<GradedSpec>,
    seed: u64,
    given: Option<Packing>,
    cancel: Cancel,
) -> Result<Option<Packing>, EngineError> {
    let Some(g) = graded else { return Ok(given) };
    let packing = match given {
        Some(p) => p,
        None => graded_packing(b, rock, g, seed, cancel)?,
    };
    rock.radius_max_m *= g.coarse_factor;
    Ok(Some(packing))
}

pub(crate) fn block(b: &[f64; 3]) -> RegionSpec {
    RegionSpec::Box {
        min_m: [0.0; 3],
        max_m: *b,
    }
}

/// A generic scene around one tool, with the run set by travel distance.
fn scene_with_tool(
    rock: RockSpec,
    tool: ToolSpec,
    absorbing: bool,
    damping: &DampingSpec,
    scenario: &Scenario,
    travel_s: f64,
) -> (GenericScene, Scenario) {
    // The entry face (x = 0) stays free: the tool enters through it.
    let sides = [Face::XMax, Face::YMin, Face::YMax];
    let mut fixed = vec![Face::ZMin];
    if !absorbing {
        fixed.extend(sides);
    }
    let g = GenericScene {
        rock,
        tools: vec![tool],
        fixed_faces: fixed,
        damping: damping.clone(),
        gravity_m_s2: [0.0; 3],
        initial_velocity_m_s: 0.0,
        domain: None,
        dimension: 3,
        thickness_m: None,
        particles: None,
        bonds: None,
    };
    let mut sc = scenario.clone();
    sc.run.duration_s = travel_s;
    (g, sc)
}

/// Dashpots on the particles within one largest radius of the far end and the two sides:
/// c_n = ρ c_p A, c_t = ρ c_s A with A = π r², c_p = √(E/ρ), c_s = c_p / √3.
fn absorbing_sides(sim: &mut Simulation, b: &[f64; 3], rock: &RockSpec) {
    let e = rock.bond.as_ref().map_or(0.0, |b| b.modulus_pa);
    let rho = rock.density_kg_m3;
    let cp = (e / rho).sqrt();
    let p = &sim.particles;
    let rmax = rock.radius_max_m;
    for i in 0..p.len() {
        if p.motion[i] != Motion::Free {
            continue;
        }
        let x = p.pos[i];
        let normal = if b[0] - x.x < rmax {
            Vec3::x()
        } else if x.y < rmax {
            -Vec3::y()
        } else if b[1] - x.y < rmax {
            Vec3::y()
        } else {
            continue;
        };
        let area = std::f64::consts::PI * p.radius[i] * p.radius[i];
        sim.dampers.push(Damper {
            particle: i as u32,
            normal,
            c_normal: rho * cp * area,
            c_tangential: rho * cp / 3f64.sqrt() * area,
        });
    }
}

/// Macro strengths of the rock when it was given by them (σc, σt in Pa).
fn strengths(rock: &RockMaterial) -> Option<(f64, f64)> {
    match &rock.model {
        RockModel::Macro(m) => Some((m.ucs_pa, m.tensile_strength_pa)),
        RockModel::Micro { .. } => None,
    }
}

/// CSM model (Rostami 1997), verification.md: normal force on a disc cutter, N.
/// All lengths in m, strengths in Pa; the formula itself works in mm and MPa.
pub fn csm_normal_force(r: f64, tip: f64, spacing: f64, p: f64, ucs: f64, tensile: f64) -> f64 {
    let (r, t, s, p) = (r * 1e3, tip * 1e3, spacing * 1e3, p * 1e3);
    let (sc, st) = (ucs * 1e-6, tensile * 1e-6);
    let phi = ((r - p) / r).acos();
    let p0 = 2.12 * (s * sc * sc * st / (phi * (r * t).sqrt())).cbrt();
    let total = t * r * phi * p0 / 1.1;
    total * (0.5 * phi).cos()
}

/// Evans (1984), verification.md: cutting force on a conical pick, N.
pub fn evans_cutting_force(tip_angle: f64, depth: f64, ucs: f64, tensile: f64) -> f64 {
    16.0 * std::f64::consts::PI * tensile * tensile * depth * depth
        / (ucs * (0.5 * tip_angle).cos().powi(2))
}

/// Centres (cutter frame: axle along y, centre at the origin) of a ring of
/// spheres of radius a covering the rim and the flanks down to `depth` below the
/// edge: rows across the tip at the edge, then one row on each flank per 2a of
/// depth; each row spaced 2.02 a around the circumference, so no two touch.
fn ring_centres(s: &LinearCuttingScene, a: f64, depth: f64) -> Vec<Vec3> {
    let (r, half_tip, tan) = (
        s.cutter.radius_m,
        0.5 * s.cutter.tip_width_m,
        s.cutter.flank_half_angle_rad.tan(),
    );
    let mut rows: Vec<(f64, f64)> = Vec::new(); // (radius of the centre, y)
    let across = ((2.0 * (half_tip - a)) / (2.02 * a)).floor().max(0.0) as usize;
    for k in 0..=across {
        let y = if across == 0 {
            0.0
        } else {
            -(half_tip - a) + 2.0 * (half_tip - a) * k as f64 / across as f64
        };
        rows.push((r - a, y));
    }
    let mut d = 2.0 * a;
    while d <= depth {
        let y = half_tip + d * tan - a / s.cutter.flank_half_angle_rad.cos();
        rows.push((r - d - a, y));
        rows.push((r - d - a, -y));
        d += 2.0 * a;
    }
    let mut out = Vec::new();
    for (rho, y) in rows {
        let n = (2.0 * std::f64::consts::PI * rho / (2.02 * a)).floor() as usize;
        for k in 0..n {
            let phi = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            out.push(Vec3::new(rho * phi.cos(), y, rho * phi.sin()));
        }
    }
    out
}

pub fn linear(
    s: &LinearCuttingScene,
    scenario: &Scenario,
    ctx: BuildContext,
) -> Result<BuiltScene, EngineError> {
    match s.model {
        RockDiscretisation::Dem => Ok(linear_with(s, scenario, None, ctx)?.0),
        RockDiscretisation::Hybrid => super::hybrid::linear(s, scenario, ctx),
    }
}

/// Linear cutting on the given packing (None: packed here); also returns the
/// run's duration, s.
pub(crate) fn linear_with(
    s: &LinearCuttingScene,
    scenario: &Scenario,
    given: Option<Packing>,
    ctx: BuildContext,
) -> Result<(BuiltScene, f64), EngineError> {
    let b = s.block_m;
    let rock = rock_spec(&s.rock, block(&b), ctx)?;
    let (r, p) = (s.cutter.radius_m, s.penetration_m);
    // Two grooves side by side when a spacing is given, centred in the block.
    let spacing = s.spacing_m.unwrap_or(0.0);
    if spacing > 0.0 && (spacing + s.cutter.tip_width_m) >= b[1] {
        return Err(EngineError::invalid(
            "scene.spacing_m",
            "the two grooves do not fit across the block",
        ));
    }
    let y_cut = 0.5 * (b[1] + spacing);
    let half_chord = (2.0 * r * p - p * p).sqrt();
    let x0 = -half_chord - rock.radius_max_m;
    let tool = ToolSpec {
        name: "cutter".into(),
        shape: ToolShape::DiscCutter {
            radius_m: r,
            tip_width_m: s.cutter.tip_width_m,
            flank_half_angle_rad: s.cutter.flank_half_angle_rad,
            hub_radius_m: 0.5 * r,
            segments: s.cutter.segments,
        },
        position_m: [x0, y_cut, b[2] + r - p],
        rotation_rad: [0.0; 3],
        velocity_m_s: [s.speed_m_s, 0.0, 0.0],
        // Rolling without slip on the rock surface.
        angular_velocity_rad_s: [0.0, s.speed_m_s / r, 0.0],
        contact: s.contact.clone(),
    };
    let travel = (s.cutting_length_m + (x0.abs())) / s.speed_m_s;
    let mut rock = rock;
    let packing = block_packing(&b, &mut rock, &s.graded, scenario.seed, given, ctx.cancel)?;
    let (g, sc) = scene_with_tool(
        rock.clone(),
        tool,
        s.absorbing_sides,
        &s.damping,
        scenario,
        travel,
    );
    let mut built = build_generic(&g, &sc, packing, ctx.cancel)?;
    let sim = &mut built.sim;
    if s.absorbing_sides {
        absorbing_sides(sim, &b, &rock);
    }
    if spacing > 0.0 {
        // The previous groove: remove the rock the same cutter would have taken out.
        let yg = y_cut - spacing;
        let tan = s.cutter.flank_half_angle_rad.tan();
        for i in 0..sim.particles.len() {
            let x = sim.particles.pos[i];
            let depth = b[2] - x.z;
            let half_width = 0.5 * s.cutter.tip_width_m + (p - depth).max(0.0) * tan;
            if depth < p && (x.y - yg).abs() < half_width && sim.particles.motion[i] == Motion::Free
            {
                sim.remove_particle(i);
            }
        }
        // Pre-cut material is not a result of this run.
        sim.removed = 0;
        sim.energy = Default::default();
        if let Some(bonds) = &mut sim.bonds {
            bonds.exclude_broken();
        }
    }
    match (&s.particle_ring, &s.wear) {
        (Some(ring), Some(w)) => {
            let local = ring_centres(s, ring.particle_radius_m, p + 2.0 * rock.radius_max_m);
            let first = sim.particles.len();
            for c in &local {
                // Prescribed: their mass never enters the dynamics.
                sim.particles.push(*c, ring.particle_radius_m, 1, 7850.0);
                let i = sim.particles.len() - 1;
                sim.particles.prescribe(i, Vec3::zeros(), Vec3::zeros());
            }
            if let Some(b) = &mut sim.bonds {
                b.resize_particles(sim.particles.len());
            }
            let tool = &mut sim.tools[0];
            // The ring is the cutter's surface: it meets the rock through the
            // cutter's contact law (stiffness, friction, restitution), as in the seed.
            if let Some(c) = &mut sim.contacts {
                c.surface = Some(SurfaceLaw {
                    from: first as u32,
                    law: tool.law,
                });
            }
            tool.ring = Some(ParticleRing {
                members: (first as u32..sim.particles.len() as u32).collect(),
                worn_m3: vec![0.0; local.len()],
                local,
                wear_constant: w.wear_constant,
                hardness_pa: w.hardness_pa,
                acceleration: w.acceleration,
                limit_fraction: ring.wear_limit_fraction,
                removed: 0,
            });
            sim.neighbours.needs_rebuild = true;
        }
        (None, Some(w)) => {
            let tool = &mut sim.tools[0];
            tool.wear = Some(Wear::new(
                &tool.mesh,
                w.wear_constant,
                w.hardness_pa,
                w.acceleration,
            ));
        }
        _ => {}
    }
    if let Some(spec) = &s.cutter.rolling {
        rolling_disc(&mut sim.tools[0], spec, r, s)?;
    }
    sim.tools[0].frame = Some(cutting_frame("rolling"));
    sim.scene_outputs.insert("penetration_m".into(), p);
    sim.scene_outputs.insert("cutter_radius_m".into(), r);
    sim.scene_outputs
        .insert("tip_width_m".into(), s.cutter.tip_width_m);
    if spacing > 0.0 {
        sim.scene_outputs.insert("spacing_m".into(), spacing);
    }
    if let (Some((ucs, tensile)), true) = (strengths(&s.rock), spacing > 0.0) {
        let csm = csm_normal_force(r, s.cutter.tip_width_m, spacing, p, ucs, tensile);
        sim.scene_outputs.insert("csm_normal_force_n".into(), csm);
    }
    if let Some(ring) = &built.sim.tools[0].ring {
        built
            .sim
            .scene_outputs
            .insert("ring_spheres".into(), ring.members.len() as f64);
    }
    built.info.kind = "linear_cutting".into();
    Ok((built, travel))
}

pub fn pick(
    s: &PickCuttingScene,
    scenario: &Scenario,
    ctx: BuildContext,
) -> Result<BuiltScene, EngineError> {
    match s.model {
        RockDiscretisation::Dem => Ok(pick_with(s, scenario, None, ctx)?.0),
        RockDiscretisation::Hybrid => super::hybrid::pick(s, scenario, ctx),
    }
}

/// Pick cutting on the given packing (None: packed here); also returns the run's
/// duration, s.
pub(crate) fn pick_with(
    s: &PickCuttingScene,
    scenario: &Scenario,
    given: Option<Packing>,
    ctx: BuildContext,
) -> Result<(BuiltScene, f64), EngineError> {
    let b = s.block_m;
    let rock = rock_spec(&s.rock, block(&b), ctx)?;
    let (a, half) = (s.attack_angle_rad, 0.5 * s.tip_angle_rad);
    let d = s.depth_of_cut_m;
    // The cone's front generatrix leans forward when the attack angle is below half the tip angle.
    let lead = d * (half - a).max(0.0).tan();
    let x0 = -lead - rock.radius_max_m;
    let tool = ToolSpec {
        name: "pick".into(),
        shape: ToolShape::Cone {
            half_angle_rad: half,
            height_m: s.tip_length_m,
            segments: 48,
        },
        position_m: [x0, 0.5 * b[1], b[2] - d],
        // Tip at the origin, body up and back: the cone axis tilted from +z by the attack angle.
        rotation_rad: [0.0, -a, 0.0],
        velocity_m_s: [s.speed_m_s, 0.0, 0.0],
        angular_velocity_rad_s: [0.0; 3],
        contact: s.contact.clone(),
    };
    let travel = (s.cutting_length_m + x0.abs()) / s.speed_m_s;
    let mut rock = rock;
    let packing = block_packing(&b, &mut rock, &s.graded, scenario.seed, given, ctx.cancel)?;
    let (g, sc) = scene_with_tool(rock, tool, false, &s.damping, scenario, travel);
    let mut built = build_generic(&g, &sc, packing, ctx.cancel)?;
    built.sim.tools[0].frame = Some(cutting_frame("cutting"));
    built.sim.scene_outputs.insert("depth_of_cut_m".into(), d);
    built
        .sim
        .scene_outputs
        .insert("tip_angle_rad".into(), s.tip_angle_rad);
    if let Some((ucs, tensile)) = strengths(&s.rock) {
        let evans = evans_cutting_force(s.tip_angle_rad, d, ucs, tensile);
        built
            .sim
            .scene_outputs
            .insert("evans_cutting_force_n".into(), evans);
    }
    built.info.kind = "pick_cutting".into();
    Ok((built, travel))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_formulas_reproduce_the_verification_examples() {
        let csm = csm_normal_force(0.216, 0.0127, 0.076, 0.006, 150e6, 8e6);
        assert!((csm / 128e3 - 1.0).abs() < 0.01, "CSM {csm} N vs 128 kN");
        let evans = evans_cutting_force(80f64.to_radians(), 0.010, 150e6, 8e6);
        assert!(
            (evans / 3.65e3 - 1.0).abs() < 0.01,
            "Evans {evans} N vs 3.65 kN"
        );
    }
}
