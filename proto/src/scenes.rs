//! The paper's scenes and the virtual laboratory tests, as named scenario kinds.
//! Each is built by the engine from the generic parts (packing, bonds, tools).
use crate::scenario::{
    BondLaw, BondSpec, ContactSpec, DampingSpec, JointSet, LayerSpec, MaterialSpec, ToolContactSpec,
};
use serde::{Deserialize, Serialize};

/// The rock of a named scene: sizes, density, and its micro-parameters, given
/// directly or calibrated from macroscopic properties.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct RockMaterial {
    pub density_kg_m3: f64,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    pub model: RockModel,
    /// Joint sets through the rock (see [`JointSet`]); the calibration, if any,
    /// is of the intact rock.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joints: Vec<JointSet>,
    /// Further materials (see [`MaterialSpec`]); the calibration, if any, is of material 0.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub materials: Vec<MaterialSpec>,
    /// Beds of those materials (see [`LayerSpec`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub layers: Vec<LayerSpec>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(tag = "from", rename_all = "snake_case", deny_unknown_fields)]
pub enum RockModel {
    /// Micro-parameters given directly.
    Micro {
        bond: BondSpec,
        contact: ContactSpec,
    },
    /// Macroscopic properties; micro-parameters come from calibration (cached by input).
    Macro(MacroProperties),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum StrengthTarget {
    /// Match the uniaxial compressive strength; report the tensile one.
    #[default]
    Ucs,
    /// Match the Brazilian tensile strength; report the UCS.
    Tensile,
}

/// Macroscopic rock properties. Default: Lac du Bonnet granite.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct MacroProperties {
    pub young_modulus_pa: f64,
    pub poisson_ratio: f64,
    pub ucs_pa: f64,
    pub tensile_strength_pa: f64,
    #[serde(default)]
    pub match_strength: StrengthTarget,
    /// Inter-particle friction after breakage.
    #[serde(default = "half")]
    pub friction: f64,
    /// The bond law the calibration searches. Absent (default): the seed's
    /// `elastic_brittle` law, matched on E, ν and `match_strength` only (the
    /// other strength is reported as it comes). `parallel`: the parallel bond
    /// with Mohr–Coulomb shear, matched on E, ν, UCS and σt together
    /// (`match_strength` is then ignored); a rock the law cannot reach is
    /// refused naming the property and how close it came.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub law: Option<BondLaw>,
    /// Optional fifth target: mode-I fracture toughness K_IC, Pa·√m (as the
    /// SCB test measures it). A bonded-particle rock's K_IC grows as σt·√r̄,
    /// and the radii are the scenario's, so the calibration meets it by
    /// scaling the bond strengths (UCS and σt move with them) and reports
    /// the mean radius at which all five are met together
    /// (docs/rock-model.md, "K_IC as a target"). Absent: not a target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fracture_toughness_pa_m05: Option<f64>,
}

impl Default for MacroProperties {
    fn default() -> Self {
        MacroProperties {
            young_modulus_pa: 69e9,
            poisson_ratio: 0.26,
            ucs_pa: 200e6,
            tensile_strength_pa: 9e6,
            match_strength: StrengthTarget::Ucs,
            friction: 0.5,
            law: None,
            fracture_toughness_pa_m05: None,
        }
    }
}

fn half() -> f64 {
    0.5
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct DiscCutterSpec {
    pub radius_m: f64,
    pub tip_width_m: f64,
    /// Half-angle of the V profile, rad; 0 = constant cross-section.
    #[serde(default)]
    pub flank_half_angle_rad: f64,
    #[serde(default = "default_segments")]
    pub segments: u32,
    /// The disc turns on its own axle (absent: today's behaviour — a TBM cutter
    /// fixed to the head, a linear-cutting disc turned at speed/radius).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolling: Option<RollingSpec>,
}

fn default_segments() -> u32 {
    96
}

/// How a disc cutter turns on its axle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct RollingSpec {
    pub mode: RollingMode,
    /// `free` only: friction torque of the bearing, N·m, opposing the spin (0: frictionless).
    #[serde(default)]
    pub bearing_torque_nm: f64,
    /// `free` only: moment of inertia about the axle, kg·m²; absent: from the disc's
    /// shape (hub radius = ½ radius) and `density_kg_m3`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub moment_of_inertia_kg_m2: Option<f64>,
    /// Density of the disc for its moment of inertia, kg/m³ (steel: 7850).
    #[serde(default = "steel_density")]
    pub density_kg_m3: f64,
}

fn steel_density() -> f64 {
    7850.0
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum RollingMode {
    /// Spin integrated from the rock's torque about the axle minus the bearing torque.
    Free,
    /// Spin prescribed at the local rolling speed v/R (v: the disc centre's speed
    /// along the cut, R: the disc radius).
    Kinematic,
}

/// Archard wear: a surface element wears at ẇ = acceleration · K · p · v_slip / H (m/s).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct WearSpec {
    /// Dimensionless Archard coefficient K.
    pub wear_constant: f64,
    pub hardness_pa: f64,
    /// Wear-acceleration factor: one simulated second stands for this many seconds of work.
    #[serde(default = "one")]
    pub acceleration: f64,
}

fn one() -> f64 {
    1.0
}

/// How the rock of a cutting scene is discretised.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum RockDiscretisation {
    /// Bonded particles everywhere.
    #[default]
    Dem,
    /// Particles near the tool path, finite elements elsewhere, tied in an overlap
    /// (the seed's DEM/FEM coupling); needs `hybrid`.
    Hybrid,
}

/// How the overlap ties particles to the FE displacement field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum CouplingMethod {
    /// Lagrange multipliers: the constraint holds exactly; no time-step penalty.
    #[default]
    Lagrange,
    /// Penalty springs k_DF = `penalty_factor` × the mean bond normal stiffness.
    Penalty,
}

/// An axis-aligned box, m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ZoneBox {
    pub min_m: [f64; 3],
    pub max_m: [f64; 3],
}

/// The hybrid model of a cutting scene: where the particles stay, the overlap,
/// the elements and the coupling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct HybridSpec {
    /// Half-width of the DEM zone across the tool path (y), m; the zone also
    /// ends this far beyond the tool's front at the end of the cut (x).
    #[serde(default)]
    pub dem_half_width_m: f64,
    /// Depth of the DEM zone below the top surface (z), m.
    #[serde(default)]
    pub dem_depth_m: f64,
    /// A user box for the DEM zone instead of the tool-path zone.
    #[serde(default)]
    pub dem_box: Option<ZoneBox>,
    /// Width of the overlap around the DEM zone, m (at least one element).
    pub overlap_m: f64,
    /// Edge of the structured hexahedral cells (each split into six tetrahedra), m.
    pub element_size_m: f64,
    #[serde(default)]
    pub coupling: CouplingMethod,
    /// k_DF in units of the mean bond normal stiffness (penalty only). Default 1.
    #[serde(default = "one")]
    pub penalty_factor: f64,
    /// Co-rotational elements (large rotations) instead of small strain.
    #[serde(default)]
    pub corotational: bool,
    /// Particle time steps per FE time step (multi-rate: the elements take
    /// their own, longer step; 1: they step with the particles). At most the
    /// mesh's critical step; the energy check interval is rounded up to a
    /// multiple of it. Default (null): the largest count within half the
    /// mesh's critical step.
    #[serde(default)]
    pub fe_substeps: Option<u32>,
}

/// Linear cutting test: a disc cutter rolls along x over a block, penetration p.
/// Natural frame: rolling (x), side (y), normal (z, up).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct LinearCuttingScene {
    pub rock: RockMaterial,
    /// Block extent along the cut (x), across (y), deep (z), m. Paper: [1.35, 0.10, 0.05].
    pub block_m: [f64; 3],
    pub cutter: DiscCutterSpec,
    pub penetration_m: f64,
    /// Lateral distance to a previous groove cut at the same penetration, m.
    #[serde(default)]
    pub spacing_m: Option<f64>,
    /// Cutting (rolling) speed, m/s. Paper: 10.
    pub speed_m_s: f64,
    /// Distance the cutter travels, m.
    pub cutting_length_m: f64,
    pub contact: ToolContactSpec,
    /// Viscous (non-reflecting) sides instead of fixed ones.
    #[serde(default)]
    pub absorbing_sides: bool,
    #[serde(default)]
    pub wear: Option<WearSpec>,
    /// The seed's variant: the cutter's rim is a ring of spheres that wear by
    /// Archard's law (constants from `wear`) and are removed when worn out.
    #[serde(default)]
    pub particle_ring: Option<ParticleRingSpec>,
    /// Fine particles only near the tool path: see [`GradedSpec`].
    #[serde(default)]
    pub graded: Option<GradedSpec>,
    #[serde(default)]
    pub damping: DampingSpec,
    /// `dem` (default) or `hybrid` (then `hybrid` is required).
    #[serde(default)]
    pub model: RockDiscretisation,
    #[serde(default)]
    pub hybrid: Option<HybridSpec>,
    /// 3 (default): spheres. 2: the cut in plane strain, discs in the x–z plane
    /// (the block's width `block_m[1]` is then unused; see `thickness_m`).
    #[serde(
        default = "crate::scenario::three",
        skip_serializing_if = "crate::scenario::is_three"
    )]
    pub dimension: u8,
    /// Dimension 2 only: disc thickness, m; the forces are those on this width
    /// of the cut. Default 1 m (forces per metre of cut width).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness_m: Option<f64>,
}

/// Graded resolution: the rock's own radii in a layer under the top face (where
/// the tool works), radii × `coarse_factor` below it. The two layers are packed
/// separately and bonded where their spheres meet within the gap tolerance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct GradedSpec {
    /// Thickness of the fine layer, m (more than the tool's depth).
    pub fine_depth_m: f64,
    /// Radius factor of the coarse part (> 1; coarse max over fine min at most 8).
    pub coarse_factor: f64,
}

/// A disc cutter's rim and flanks (down to the penetration plus one rock particle
/// diameter) made of spheres, which meet the rock through the cutter's own contact
/// law (`contact`, as the seed does). At 0.5 mm spheres the ring's mean normal force
/// is within 9 % of the mesh cutter's; at 1 mm it is 55 % above (docs/ring-cutter.md).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ParticleRingSpec {
    /// Radius of the ring's spheres, m (at most half the tip width).
    pub particle_radius_m: f64,
    /// A sphere is removed when its worn volume reaches this fraction of its volume (0, 1].
    pub wear_limit_fraction: f64,
}

/// Roadheader pick: a cone of tip angle θ, tilted by the attack angle, cutting
/// along x at depth d. Natural frame: cutting (x), side (y), normal (z, up).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct PickCuttingScene {
    pub rock: RockMaterial,
    pub block_m: [f64; 3],
    /// Full cone angle at the tip θ, rad.
    pub tip_angle_rad: f64,
    /// Angle between the pick axis and the rock surface normal, rad.
    pub attack_angle_rad: f64,
    /// Length of the conical tip, m.
    pub tip_length_m: f64,
    pub depth_of_cut_m: f64,
    pub speed_m_s: f64,
    pub cutting_length_m: f64,
    pub contact: ToolContactSpec,
    /// Fine particles only near the tool path: see [`GradedSpec`].
    #[serde(default)]
    pub graded: Option<GradedSpec>,
    #[serde(default)]
    pub damping: DampingSpec,
    /// `dem` (default) or `hybrid` (then `hybrid` is required).
    #[serde(default)]
    pub model: RockDiscretisation,
    #[serde(default)]
    pub hybrid: Option<HybridSpec>,
    /// 3 (default): spheres. 2: the cut in plane strain, discs in the x–z
    /// plane and the pick as its axial section, a triangle (the block's width
    /// `block_m[1]` is then unused; see `thickness_m`).
    #[serde(
        default = "crate::scenario::three",
        skip_serializing_if = "crate::scenario::is_three"
    )]
    pub dimension: u8,
    /// Dimension 2 only: disc thickness, m; the forces are those on this width
    /// of the cut. Default 1 m (forces per metre of cut width).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness_m: Option<f64>,
}

/// TBM advance into a rock cylinder along −z, rotating about its axis.
/// Natural frame: thrust along the axis, torque about it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct TbmScene {
    pub rock: RockMaterial,
    pub rock_radius_m: f64,
    pub rock_length_m: f64,
    /// Radius of the cutterhead and shield, m.
    pub tbm_radius_m: f64,
    /// Radial positions of the disc cutters on the face, m.
    pub cutter_positions_m: Vec<f64>,
    pub cutter: DiscCutterSpec,
    /// How far the cutters stand proud of the face, m.
    pub cutter_protrusion_m: f64,
    /// Advance rate, m/h. Paper: 5.
    pub advance_rate_m_h: f64,
    /// Rotation speed, rev/min. Paper: 10.
    pub rotation_rpm: f64,
    /// Both rates are multiplied by this factor (penetration per revolution kept).
    pub time_scaling: f64,
    /// Advance to simulate, m.
    pub advance_m: f64,
    pub contact: ToolContactSpec,
    #[serde(default)]
    pub damping: DampingSpec,
    /// 3 (default): the rock cylinder and the turning head. 2: a face section,
    /// the plane through the tunnel axis (x radial, z along the axis): the
    /// cutters' V profiles pressed into the face at their radii by the
    /// penetration per revolution (docs/plane-2d.md; `advance_m` is the 3D
    /// run's and is not used).
    #[serde(
        default = "crate::scenario::three",
        skip_serializing_if = "crate::scenario::is_three"
    )]
    pub dimension: u8,
    /// Dimension 2 only: disc thickness (along the cutters' tracks), m; forces
    /// are those on this length of track. Default 1 m (per metre of track).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness_m: Option<f64>,
    /// Dimension 2 only: the speed at which the cutters are pressed into the
    /// face, m/s. Default: the speed at which a cutter's edge sinks through the
    /// section in 3D, p v_t / √(2 R p − p²) at the cutters' mean radius
    /// (v_t the time-scaled rim speed of the head there, R the cutter radius,
    /// p the penetration per revolution).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub indentation_speed_m_s: Option<f64>,
}

/// Virtual uniaxial compression: a cylinder between two platens closing at a
/// constant strain rate. Outputs the stress–strain curve, E, ν and UCS.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct UcsScene {
    pub rock: RockMaterial,
    pub specimen_radius_m: f64,
    pub specimen_height_m: f64,
    /// Axial strain rate, 1/s (quasi-static when the platen speed is far below the wave speed).
    pub strain_rate_per_s: f64,
    /// Stop at this axial strain, or once the stress fell below half its peak.
    pub max_strain: f64,
    #[serde(default)]
    pub damping: DampingSpec,
}

/// Virtual Brazilian test: a disc loaded across a diameter by two platens.
/// Outputs the load–displacement curve and σt = 2 F_max / (π D t).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct BrazilianScene {
    pub rock: RockMaterial,
    pub disc_radius_m: f64,
    pub thickness_m: f64,
    /// Speed of each platen, m/s.
    pub platen_speed_m_s: f64,
    /// Stop at this total platen displacement, or after the load fell below half its peak.
    pub max_displacement_m: f64,
    #[serde(default)]
    pub damping: DampingSpec,
}

/// Virtual semi-circular bend test (ISRM suggested method, Kuruppu et al. 2014):
/// a half disc of radius R and thickness B (axis y, flat face down at z = 0)
/// with a straight notch of length a up its symmetry plane x = 0 from the flat
/// face, resting on two supports at x = ±s and loaded at the top of its arc.
/// Outputs the load–displacement curve and
/// K_IC = Y' P_max √(π a) / (2 R B), with
/// Y' = −1.297 + 9.516 s/R − (0.47 + 16.457 s/R) β + (1.071 + 34.401 s/R) β², β = a/R.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(deny_unknown_fields)]
pub struct ScbScene {
    pub rock: RockMaterial,
    /// R, m.
    pub radius_m: f64,
    /// B, m.
    pub thickness_m: f64,
    /// a, m; the formula holds for 0.2 ≤ a/R ≤ 0.6.
    pub notch_length_m: f64,
    /// s: half the distance between the supports, m; the formula holds for 0.5 ≤ s/R ≤ 0.8.
    pub half_span_m: f64,
    /// Closing speed of loader and supports, m/s (each moves at half of it).
    pub loader_speed_m_s: f64,
    /// Stop at this loader displacement, or after the load fell below half its peak.
    pub max_displacement_m: f64,
    #[serde(default)]
    pub damping: DampingSpec,
}
