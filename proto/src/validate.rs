//! Checks of a parsed [`Scenario`] that need no engine: every number finite and in
//! range, every size positive. The first problem found is returned with its JSON path.
use crate::error::FieldError;
use crate::scenario::*;
use crate::scenes::*;

mod materials;
mod plane;
mod rock;
mod tools;
use materials::{materials_ok, RockHas};
pub use materials::{unit_normal, MAX_LAYERS, MAX_MATERIALS};
use plane::plane_ok;
pub use rock::{MAX_FLAT_JOINT_ELEMENTS, MAX_JOINT_FRICTION_ANGLE_DEG, MAX_JOINT_SETS};
use tools::{one_material_for_hertz, segments_ok, tool_contact_ok};

/// Largest supported r_max / r_min (the neighbour search is verified up to this).
pub const MAX_RADIUS_RATIO: f64 = 8.0;

/// Largest bond interaction range factor (bonds reach one mean diameter beyond touching).
pub const MAX_BOND_RANGE_FACTOR: f64 = 2.0;
/// Largest Mohr–Coulomb bond friction angle, degrees (tan φ stays finite and moderate).
pub const MAX_BOND_FRICTION_ANGLE_DEG: f64 = 70.0;

/// Most tools of a generic scene.
pub const MAX_TOOLS: usize = 64;
/// Most disc cutters of a TBM head.
pub const MAX_CUTTERS: usize = 256;
/// Most fixed faces of a generic scene (a box has six).
pub const MAX_FIXED_FACES: usize = 6;
/// Most particles a scene may list one by one (`scene.particles`).
pub const MAX_LISTED_PARTICLES: usize = 1_000_000;

/// A list of at most `max` entries.
fn bounded_list(path: &str, len: usize, max: usize) -> Check {
    if len > max {
        return Err(FieldError::new(
            path,
            format!("has {len} entries, at most {max} are accepted"),
        ));
    }
    Ok(())
}

type Check = Result<(), FieldError>;

fn finite(path: &str, v: f64) -> Check {
    if v.is_finite() {
        Ok(())
    } else {
        Err(FieldError::new(
            path,
            format!("must be a finite number, got {v}"),
        ))
    }
}

fn positive(path: &str, v: f64) -> Check {
    finite(path, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(FieldError::new(path, format!("must be > 0, got {v}")))
    }
}

fn in_range(path: &str, v: f64, lo: f64, hi: f64) -> Check {
    finite(path, v)?;
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(FieldError::new(
            path,
            format!("must be in [{lo}, {hi}], got {v}"),
        ))
    }
}

fn vec3(path: &str, v: &[f64; 3]) -> Check {
    for (k, x) in v.iter().enumerate() {
        finite(&format!("{path}[{k}]"), *x)?;
    }
    Ok(())
}

fn unit_axis(path: &str, v: &[f64; 3]) -> Check {
    vec3(path, v)?;
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > 1e-12 {
        Ok(())
    } else {
        Err(FieldError::new(path, "must be a non-zero direction"))
    }
}

fn boxed(path: &str, min: &[f64; 3], max: &[f64; 3]) -> Check {
    vec3(&format!("{path}.min_m"), min)?;
    vec3(&format!("{path}.max_m"), max)?;
    for k in 0..3 {
        if max[k] <= min[k] {
            return Err(FieldError::new(
                format!("{path}.max_m[{k}]"),
                format!("must exceed min_m[{k}] = {}, got {}", min[k], max[k]),
            ));
        }
    }
    Ok(())
}

impl Scenario {
    /// Validate every field. Errors name the JSON path of the offending value.
    pub fn validate(&self) -> Check {
        if self.version != SCENARIO_VERSION {
            return Err(FieldError::new(
                "version",
                format!(
                    "unsupported scenario version {}, this server reads {SCENARIO_VERSION}",
                    self.version
                ),
            ));
        }
        match &self.scene {
            Scene::Generic(g) => g.validate("scene")?,
            Scene::LinearCutting(s) => s.validate("scene")?,
            Scene::Tbm(s) => s.validate("scene")?,
            Scene::PickCutting(s) => s.validate("scene")?,
            Scene::Ucs(s) => s.validate("scene")?,
            Scene::Brazilian(s) => s.validate("scene")?,
            Scene::Scb(s) => s.validate("scene")?,
        }
        plane_ok("scene", &self.scene)?;
        self.run.validate("run")?;
        validate_replicates("run.replicates", &self.run.replicates, &self.scene)
    }
}

/// Scalars of every summary, by their name in `ensemble.quantities`.
const SUMMARY_SCALARS: &[&str] = &[
    "steps",
    "simulated_time_s",
    "time_step_s",
    "particles",
    "bonds_initial",
    "bonds_broken",
    "bonds_broken_tension",
    "bonds_broken_shear",
    "particles_removed",
    "energy_balance_error",
    "particles_freed",
    "damaged_volume_m3",
];
const ENERGY_TERMS: &[&str] = &[
    "kinetic_j",
    "bond_strain_j",
    "contact_strain_j",
    "damping_dissipated_j",
    "friction_dissipated_j",
    "bond_break_released_j",
    "tool_work_j",
    "boundary_work_j",
    "gravity_work_j",
    "removed_j",
    "worn_j",
    "fem_kinetic_j",
    "fem_strain_j",
    "coupling_strain_j",
    "error",
];
const LAB_SCALARS: &[&str] = &[
    "strength_pa",
    "young_modulus_pa",
    "poisson_ratio",
    "loading_speed_ratio",
    "fracture_toughness_pa_m05",
];
const TOOL_VECTORS: &[&str] = &["mean_force_n", "peak_force_n", "mean_torque_nm"];

/// The tools a scene's summary reports, by name; `None` where the names are
/// only known once built (the lab tests' platens).
fn tool_names(scene: &Scene) -> Option<Vec<String>> {
    match scene {
        Scene::Generic(g) => Some(g.tools.iter().map(|t| t.name.clone()).collect()),
        Scene::LinearCutting(_) => Some(vec!["cutter".into()]),
        Scene::PickCutting(_) => Some(vec!["pick".into()]),
        Scene::Tbm(_) => Some(vec!["tbm".into()]),
        Scene::Ucs(_) | Scene::Brazilian(_) | Scene::Scb(_) => None,
    }
}

fn validate_replicates(p: &str, r: &Replicates, scene: &Scene) -> Check {
    let count =
        |path: String, n: u32, lo: u32| in_range(&path, n as f64, lo as f64, MAX_REPLICATES as f64);
    match r {
        Replicates::Count(n) => count(p.to_string(), *n, 1),
        Replicates::Adaptive(a) => {
            count(format!("{p}.min"), a.min, 2)?;
            count(format!("{p}.max"), a.max, a.min)?;
            finite(&format!("{p}.target_rel_ci"), a.target_rel_ci)?;
            if !(a.target_rel_ci > 0.0 && a.target_rel_ci < 1.0) {
                return Err(FieldError::new(
                    format!("{p}.target_rel_ci"),
                    format!("must be in (0, 1), got {}", a.target_rel_ci),
                ));
            }
            quantity_named(&format!("{p}.quantity"), &a.quantity, scene)
        }
    }
}

/// `name` is a scalar of the summary of `scene` (as far as can be told before the run).
fn quantity_named(p: &str, name: &str, scene: &Scene) -> Check {
    let bad = |why: String| Err(FieldError::new(p, why));
    if SUMMARY_SCALARS.contains(&name) {
        return Ok(());
    }
    if let Some(rest) = name.strip_prefix("energy.") {
        return if ENERGY_TERMS.contains(&rest) {
            Ok(())
        } else {
            bad(format!(
                "no energy term `{rest}`; one of {}",
                ENERGY_TERMS.join(", ")
            ))
        };
    }
    if let Some(rest) = name.strip_prefix("lab_test.") {
        return if LAB_SCALARS.contains(&rest) {
            Ok(())
        } else {
            bad(format!(
                "no lab-test scalar `{rest}`; one of {}",
                LAB_SCALARS.join(", ")
            ))
        };
    }
    if name
        .strip_prefix("scene_outputs.")
        .is_some_and(|k| !k.is_empty())
    {
        return Ok(());
    }
    let Some(rest) = name.strip_prefix("tools.") else {
        return bad(format!(
            "`{name}` names no summary scalar: one of {}, energy.TERM, tools.NAME.FIELD, scene_outputs.KEY, lab_test.FIELD",
            SUMMARY_SCALARS.join(", ")
        ));
    };
    let Some((tool, field)) = rest.split_once('.') else {
        return bad(format!(
            "`{name}`: expected tools.NAME.FIELD, e.g. tools.pick.mean_force_n[0]"
        ));
    };
    if let Some(names) = tool_names(scene) {
        if !names.iter().any(|n| n == tool) {
            return bad(format!(
                "this scene has no tool `{tool}`; its tools: {}",
                names.join(", ")
            ));
        }
    }
    tool_field_ok(p, field)
}

/// `wear_volume_m3` or `[natural.]VECTOR[k]` with k in 0..3.
fn tool_field_ok(p: &str, field: &str) -> Check {
    if field == "wear_volume_m3" {
        return Ok(());
    }
    let vector = field.strip_prefix("natural.").unwrap_or(field);
    let ok = TOOL_VECTORS.iter().any(|v| {
        vector
            .strip_prefix(v)
            .is_some_and(|k| matches!(k, "[0]" | "[1]" | "[2]"))
    });
    if ok {
        Ok(())
    } else {
        Err(FieldError::new(
            p,
            format!(
                "no tool scalar `{field}`: wear_volume_m3 or [natural.]{}[0..2]",
                TOOL_VECTORS.join("|")
            ),
        ))
    }
}

impl GenericScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        bounded_list(&format!("{p}.tools"), self.tools.len(), MAX_TOOLS)?;
        bounded_list(
            &format!("{p}.fixed_faces"),
            self.fixed_faces.len(),
            MAX_FIXED_FACES,
        )?;
        for (k, t) in self.tools.iter().enumerate() {
            t.validate(&format!("{p}.tools[{k}]"))?;
            let c = format!("{p}.tools[{k}].contact");
            one_material_for_hertz(&c, &t.contact, &self.rock.materials)?;
        }
        // One pass with a set (was a pairwise scan: O(n²) on a list of tools).
        let mut seen = std::collections::HashSet::with_capacity(self.tools.len());
        for (a, ta) in self.tools.iter().enumerate() {
            if !seen.insert(ta.name.as_str()) {
                return Err(FieldError::new(
                    format!("{p}.tools[{a}].name"),
                    format!("duplicate tool name {:?}", ta.name),
                ));
            }
        }
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)?;
        vec3(&format!("{p}.gravity_m_s2"), &self.gravity_m_s2)?;
        in_range(
            &format!("{p}.initial_velocity_m_s"),
            self.initial_velocity_m_s,
            0.0,
            1e3,
        )?;
        if let Some(d) = &self.domain {
            boxed(&format!("{p}.domain"), &d.min_m, &d.max_m)?;
        }
        self.explicit_particles_ok(p)
    }

    fn explicit_particles_ok(&self, p: &str) -> Check {
        let Some(list) = &self.particles else {
            if self.bonds.is_some() {
                return Err(FieldError::new(
                    format!("{p}.bonds"),
                    "lists pairs of scene.particles, which is absent",
                ));
            }
            return Ok(());
        };
        if list.is_empty() {
            return Err(FieldError::new(format!("{p}.particles"), "is empty"));
        }
        if !self.rock.layers.is_empty() {
            return Err(FieldError::new(
                format!("{p}.rock.layers"),
                "is for packed rock: listed particles give each its `material`",
            ));
        }
        bounded_list(&format!("{p}.particles"), list.len(), MAX_LISTED_PARTICLES)?;
        let (mut r_min, mut r_max) = (f64::INFINITY, 0.0f64);
        for (k, q) in list.iter().enumerate() {
            let at = format!("{p}.particles[{k}]");
            vec3(&format!("{at}.position_m"), &q.position_m)?;
            positive(&format!("{at}.radius_m"), q.radius_m)?;
            vec3(&format!("{at}.velocity_m_s"), &q.velocity_m_s)?;
            vec3(&format!("{at}.spin_rad_s"), &q.spin_rad_s)?;
            if q.material as usize > self.rock.materials.len() {
                return Err(FieldError::new(
                    format!("{at}.material"),
                    format!(
                        "must be at most {}: 0 is scene.rock, k is rock.materials[k - 1]",
                        self.rock.materials.len()
                    ),
                ));
            }
            (r_min, r_max) = (r_min.min(q.radius_m), r_max.max(q.radius_m));
        }
        if r_max > MAX_RADIUS_RATIO * r_min {
            return Err(FieldError::new(
                format!("{p}.particles"),
                format!("radius ratio {:.3} above {MAX_RADIUS_RATIO}", r_max / r_min),
            ));
        }
        let Some(bonds) = &self.bonds else {
            return Ok(());
        };
        if self.rock.bond.is_none() {
            return Err(FieldError::new(
                format!("{p}.bonds"),
                "needs scene.rock.bond (the bonds' parameters)",
            ));
        }
        bounded_list(&format!("{p}.bonds"), bonds.len(), 16 * list.len())?;
        let mut seen = std::collections::HashSet::with_capacity(bonds.len());
        for (k, &[i, j]) in bonds.iter().enumerate() {
            let at = format!("{p}.bonds[{k}]");
            if i as usize >= list.len() || j as usize >= list.len() {
                return Err(FieldError::new(at, "names a particle past the list"));
            }
            if i == j || !seen.insert((i.min(j), i.max(j))) {
                return Err(FieldError::new(
                    at,
                    "bonds a particle to itself or repeats a pair",
                ));
            }
        }
        Ok(())
    }
}

impl RunSpec {
    fn validate(&self, p: &str) -> Check {
        positive(&format!("{p}.duration_s"), self.duration_s)?;
        in_range(
            &format!("{p}.time_step.safety_factor"),
            self.time_step.safety_factor,
            1e-6,
            1.0,
        )?;
        if let Some(dt) = self.time_step.fixed_s {
            positive(&format!("{p}.time_step.fixed_s"), dt)?;
        }
        positive(&format!("{p}.force_interval_s"), self.force_interval_s)?;
        if let Some(t) = self.wear_interval_s {
            positive(&format!("{p}.wear_interval_s"), t)?;
        }
        if let Some(t) = self.lab_sample_interval_s {
            positive(&format!("{p}.lab_sample_interval_s"), t)?;
        }
        in_range(
            &format!("{p}.snapshot_interval_s"),
            self.snapshot_interval_s,
            0.0,
            f64::MAX,
        )?;
        if self.energy_interval_steps == 0 {
            return Err(FieldError::new(
                format!("{p}.energy_interval_steps"),
                "must be >= 1",
            ));
        }
        positive(&format!("{p}.energy_error_limit"), self.energy_error_limit)
    }
}

fn block_ok(p: &str, b: &[f64; 3]) -> Check {
    for (k, x) in b.iter().enumerate() {
        positive(&format!("{p}[{k}]"), *x)?;
    }
    Ok(())
}

fn cutter_ok(p: &str, c: &DiscCutterSpec) -> Check {
    positive(&format!("{p}.radius_m"), c.radius_m)?;
    positive(&format!("{p}.tip_width_m"), c.tip_width_m)?;
    if c.tip_width_m > c.radius_m {
        return Err(FieldError::new(
            format!("{p}.tip_width_m"),
            "must not exceed radius_m",
        ));
    }
    in_range(
        &format!("{p}.flank_half_angle_rad"),
        c.flank_half_angle_rad,
        0.0,
        1.2,
    )?;
    segments_ok(&format!("{p}.segments"), c.segments)?;
    match &c.rolling {
        Some(r) => rolling_ok(&format!("{p}.rolling"), r),
        None => Ok(()),
    }
}

fn rolling_ok(p: &str, r: &RollingSpec) -> Check {
    let bearing = format!("{p}.bearing_torque_nm");
    if !(r.bearing_torque_nm.is_finite() && r.bearing_torque_nm >= 0.0) {
        return Err(FieldError::new(bearing, "must be finite and ≥ 0"));
    }
    positive(&format!("{p}.density_kg_m3"), r.density_kg_m3)?;
    if let Some(i) = r.moment_of_inertia_kg_m2 {
        positive(&format!("{p}.moment_of_inertia_kg_m2"), i)?;
    }
    let free_only = r.bearing_torque_nm != 0.0 || r.moment_of_inertia_kg_m2.is_some();
    if r.mode == RollingMode::Kinematic && free_only {
        let field = if r.bearing_torque_nm != 0.0 {
            bearing
        } else {
            format!("{p}.moment_of_inertia_kg_m2")
        };
        return Err(FieldError::new(field, "applies to mode \"free\" only"));
    }
    Ok(())
}

/// A graded layer must hold the tool's depth and keep the radius ratio the
/// neighbour search supports.
fn graded_ok(
    p: &str,
    g: &GradedSpec,
    rock: &RockMaterial,
    tool_depth: f64,
    block_depth: f64,
) -> Check {
    positive(&format!("{p}.fine_depth_m"), g.fine_depth_m)?;
    if g.fine_depth_m <= tool_depth || g.fine_depth_m >= block_depth {
        return Err(FieldError::new(
            format!("{p}.fine_depth_m"),
            "must exceed the tool's depth and stay below the block depth",
        ));
    }
    finite(&format!("{p}.coarse_factor"), g.coarse_factor)?;
    let ratio = g.coarse_factor * rock.radius_max_m / rock.radius_min_m;
    if g.coarse_factor <= 1.0 || ratio > 8.0 {
        return Err(FieldError::new(
            format!("{p}.coarse_factor"),
            format!("must be above 1 with coarse radius_max / fine radius_min at most 8 (here {ratio:.2})"),
        ));
    }
    Ok(())
}

impl LinearCuttingScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        block_ok(&format!("{p}.block_m"), &self.block_m)?;
        cutter_ok(&format!("{p}.cutter"), &self.cutter)?;
        positive(&format!("{p}.penetration_m"), self.penetration_m)?;
        if self.penetration_m >= self.block_m[2] || self.penetration_m >= self.cutter.radius_m {
            return Err(FieldError::new(
                format!("{p}.penetration_m"),
                "must be below the block depth and the cutter radius",
            ));
        }
        if let Some(s) = self.spacing_m {
            positive(&format!("{p}.spacing_m"), s)?;
        }
        positive(&format!("{p}.speed_m_s"), self.speed_m_s)?;
        positive(&format!("{p}.cutting_length_m"), self.cutting_length_m)?;
        tool_contact_ok(&format!("{p}.contact"), &self.contact)?;
        one_material_for_hertz(&format!("{p}.contact"), &self.contact, &self.rock.materials)?;
        if let Some(w) = &self.wear {
            in_range(
                &format!("{p}.wear.wear_constant"),
                w.wear_constant,
                0.0,
                1.0,
            )?;
            positive(&format!("{p}.wear.hardness_pa"), w.hardness_pa)?;
            in_range(&format!("{p}.wear.acceleration"), w.acceleration, 1.0, 1e12)?;
        }
        if let Some(g) = &self.graded {
            graded_ok(
                &format!("{p}.graded"),
                g,
                &self.rock,
                self.penetration_m,
                self.block_m[2],
            )?;
        }
        if let Some(ring) = &self.particle_ring {
            let q = format!("{p}.particle_ring");
            if self.wear.is_none() {
                return Err(FieldError::new(
                    q.clone(),
                    "needs `wear` (its Archard constants wear the ring's spheres)",
                ));
            }
            positive(&format!("{q}.particle_radius_m"), ring.particle_radius_m)?;
            if ring.particle_radius_m > 0.5 * self.cutter.tip_width_m {
                return Err(FieldError::new(
                    format!("{q}.particle_radius_m"),
                    "must be at most half the cutter's tip width",
                ));
            }
            if ring.particle_radius_m < 0.1 * self.rock.radius_min_m {
                return Err(FieldError::new(
                    format!("{q}.particle_radius_m"),
                    "must be at least a tenth of the rock's smallest radius (neighbour search ratio)",
                ));
            }
            positive(
                &format!("{q}.wear_limit_fraction"),
                ring.wear_limit_fraction,
            )?;
            in_range(
                &format!("{q}.wear_limit_fraction"),
                ring.wear_limit_fraction,
                0.0,
                1.0,
            )?;
        }
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)?;
        hybrid_ok(
            p,
            self.model,
            self.hybrid.as_ref(),
            &self.block_m,
            &self.rock,
        )
    }
}

/// `model` and `hybrid` of a cutting scene.
fn hybrid_ok(
    p: &str,
    model: RockDiscretisation,
    h: Option<&HybridSpec>,
    block: &[f64; 3],
    rock: &RockMaterial,
) -> Check {
    let Some(h) = h else {
        return match model {
            RockDiscretisation::Dem => Ok(()),
            RockDiscretisation::Hybrid => Err(FieldError::new(
                format!("{p}.hybrid"),
                "is required when model is \"hybrid\"",
            )),
        };
    };
    if model == RockDiscretisation::Dem {
        return Err(FieldError::new(
            format!("{p}.hybrid"),
            "is only read when model is \"hybrid\"",
        ));
    }
    if !rock.materials.is_empty() || !rock.layers.is_empty() {
        return Err(FieldError::new(
            format!("{p}.rock.materials"),
            "a hybrid model's finite elements have one material: use model \"dem\"",
        ));
    }
    let q = format!("{p}.hybrid");
    positive(&format!("{q}.element_size_m"), h.element_size_m)?;
    let smallest = block.iter().cloned().fold(f64::INFINITY, f64::min);
    if h.element_size_m > 0.5 * smallest {
        return Err(FieldError::new(
            format!("{q}.element_size_m"),
            format!(
                "must be at most half the smallest block side ({smallest} m), got {}",
                h.element_size_m
            ),
        ));
    }
    // Elements smaller than the particles they couple to resolve nothing, and
    // their count grows as the inverse cube (1e-7 m asked for ~1e16 elements).
    if h.element_size_m < rock.radius_min_m {
        return Err(FieldError::new(
            format!("{q}.element_size_m"),
            format!(
                "must be at least the smallest particle radius (scene.rock.radius_min_m = {} m), got {}",
                rock.radius_min_m, h.element_size_m
            ),
        ));
    }
    positive(&format!("{q}.overlap_m"), h.overlap_m)?;
    if h.overlap_m < h.element_size_m {
        return Err(FieldError::new(
            format!("{q}.overlap_m"),
            format!(
                "must be at least one element ({} m), got {}",
                h.element_size_m, h.overlap_m
            ),
        ));
    }
    in_range(&format!("{q}.penalty_factor"), h.penalty_factor, 1e-6, 1e6)?;
    if let Some(n) = h.fe_substeps {
        if !(1..=1000).contains(&n) {
            return Err(FieldError::new(
                format!("{q}.fe_substeps"),
                format!("must be 1 … 1000 particle steps per FE step, got {n}"),
            ));
        }
    }
    match &h.dem_box {
        Some(b) => boxed(&format!("{q}.dem_box"), &b.min_m, &b.max_m),
        None => {
            positive(&format!("{q}.dem_half_width_m"), h.dem_half_width_m)?;
            positive(&format!("{q}.dem_depth_m"), h.dem_depth_m)
        }
    }
}

impl PickCuttingScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        block_ok(&format!("{p}.block_m"), &self.block_m)?;
        in_range(&format!("{p}.tip_angle_rad"), self.tip_angle_rad, 0.1, 3.0)?;
        in_range(
            &format!("{p}.attack_angle_rad"),
            self.attack_angle_rad,
            0.0,
            1.5,
        )?;
        positive(&format!("{p}.tip_length_m"), self.tip_length_m)?;
        positive(&format!("{p}.depth_of_cut_m"), self.depth_of_cut_m)?;
        if self.depth_of_cut_m >= self.block_m[2] {
            return Err(FieldError::new(
                format!("{p}.depth_of_cut_m"),
                "must be below the block depth",
            ));
        }
        positive(&format!("{p}.speed_m_s"), self.speed_m_s)?;
        positive(&format!("{p}.cutting_length_m"), self.cutting_length_m)?;
        tool_contact_ok(&format!("{p}.contact"), &self.contact)?;
        one_material_for_hertz(&format!("{p}.contact"), &self.contact, &self.rock.materials)?;
        if let Some(g) = &self.graded {
            graded_ok(
                &format!("{p}.graded"),
                g,
                &self.rock,
                self.depth_of_cut_m,
                self.block_m[2],
            )?;
        }
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)?;
        hybrid_ok(
            p,
            self.model,
            self.hybrid.as_ref(),
            &self.block_m,
            &self.rock,
        )
    }
}

impl TbmScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        positive(&format!("{p}.rock_radius_m"), self.rock_radius_m)?;
        positive(&format!("{p}.rock_length_m"), self.rock_length_m)?;
        positive(&format!("{p}.tbm_radius_m"), self.tbm_radius_m)?;
        if self.tbm_radius_m >= self.rock_radius_m {
            return Err(FieldError::new(
                format!("{p}.tbm_radius_m"),
                "must be below rock_radius_m",
            ));
        }
        bounded_list(
            &format!("{p}.cutter_positions_m"),
            self.cutter_positions_m.len(),
            MAX_CUTTERS,
        )?;
        if self.cutter_positions_m.is_empty() {
            return Err(FieldError::new(
                format!("{p}.cutter_positions_m"),
                "needs at least one cutter",
            ));
        }
        for (k, r) in self.cutter_positions_m.iter().enumerate() {
            in_range(
                &format!("{p}.cutter_positions_m[{k}]"),
                *r,
                0.0,
                self.tbm_radius_m,
            )?;
        }
        cutter_ok(&format!("{p}.cutter"), &self.cutter)?;
        positive(
            &format!("{p}.cutter_protrusion_m"),
            self.cutter_protrusion_m,
        )?;
        positive(&format!("{p}.advance_rate_m_h"), self.advance_rate_m_h)?;
        positive(&format!("{p}.rotation_rpm"), self.rotation_rpm)?;
        in_range(&format!("{p}.time_scaling"), self.time_scaling, 1.0, 1e9)?;
        positive(&format!("{p}.advance_m"), self.advance_m)?;
        tool_contact_ok(&format!("{p}.contact"), &self.contact)?;
        one_material_for_hertz(&format!("{p}.contact"), &self.contact, &self.rock.materials)?;
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)
    }
}

impl UcsScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        positive(&format!("{p}.specimen_radius_m"), self.specimen_radius_m)?;
        positive(&format!("{p}.specimen_height_m"), self.specimen_height_m)?;
        positive(&format!("{p}.strain_rate_per_s"), self.strain_rate_per_s)?;
        in_range(&format!("{p}.max_strain"), self.max_strain, 1e-6, 0.5)?;
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)
    }
}

impl BrazilianScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        positive(&format!("{p}.disc_radius_m"), self.disc_radius_m)?;
        positive(&format!("{p}.thickness_m"), self.thickness_m)?;
        positive(&format!("{p}.platen_speed_m_s"), self.platen_speed_m_s)?;
        positive(&format!("{p}.max_displacement_m"), self.max_displacement_m)?;
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)
    }
}

/// Where the ISRM SCB formula for Y' was fitted (Kuruppu et al. 2014).
pub const SCB_NOTCH_RATIO: (f64, f64) = (0.2, 0.6);
pub const SCB_SPAN_RATIO: (f64, f64) = (0.5, 0.8);

impl ScbScene {
    fn validate(&self, p: &str) -> Check {
        self.rock.validate(&format!("{p}.rock"))?;
        positive(&format!("{p}.radius_m"), self.radius_m)?;
        positive(&format!("{p}.thickness_m"), self.thickness_m)?;
        let (r, (lo, hi)) = (self.radius_m, SCB_NOTCH_RATIO);
        in_range(
            &format!("{p}.notch_length_m"),
            self.notch_length_m,
            lo * r,
            hi * r,
        )?;
        let (lo, hi) = SCB_SPAN_RATIO;
        in_range(
            &format!("{p}.half_span_m"),
            self.half_span_m,
            lo * r,
            hi * r,
        )?;
        positive(&format!("{p}.loader_speed_m_s"), self.loader_speed_m_s)?;
        positive(&format!("{p}.max_displacement_m"), self.max_displacement_m)?;
        in_range(&format!("{p}.damping.local"), self.damping.local, 0.0, 0.99)
    }
}

#[cfg(test)]
mod tests {
    use crate::*;

    fn run() -> RunSpec {
        RunSpec {
            duration_s: 1e-3,
            time_step: TimeStepSpec::default(),
            force_interval_s: 1e-5,
            snapshot_interval_s: 0.0,
            energy_interval_steps: 100,
            energy_error_limit: 0.5,
            wear_interval_s: None,
            lab_sample_interval_s: None,
            replicates: Default::default(),
        }
    }

    #[test]
    fn action_intervals_must_be_positive_and_name_their_field() {
        assert!(run().validate("run").is_ok());
        let mut r = run();
        r.wear_interval_s = Some(0.0);
        assert_eq!(r.validate("run").unwrap_err().field, "run.wear_interval_s");
        let mut r = run();
        r.lab_sample_interval_s = Some(f64::NAN);
        let e = r.validate("run").unwrap_err();
        assert_eq!(e.field, "run.lab_sample_interval_s");
    }

    #[test]
    fn action_intervals_default_to_the_former_behaviour() {
        assert_eq!(run().wear_interval(), DEFAULT_WEAR_INTERVAL_S);
        assert_eq!(run().lab_sample_interval(), 1e-3 / DEFAULT_LAB_SAMPLES);
    }
}
