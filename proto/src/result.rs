//! What a finished (or running) simulation reports.
use serde::{Deserialize, Serialize};

/// Resultant load on one tool, averaged over one sampling interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ForceSample {
    /// Simulated time at the end of the interval, s.
    pub time_s: f64,
    /// Tool name.
    pub tool: String,
    /// Force exerted by the rock on the tool, global axes, N.
    pub force_n: [f64; 3],
    /// Moment about the tool's reference point, global axes, N·m.
    pub torque_nm: [f64; 3],
}

/// Load on one rolling cutter (a disc that turns on its own axle), averaged
/// over one sampling interval, in the cutter's frame: the per-cutter loads a
/// TBM's cutter monitoring reports. `cutters.csv`, MCAP `/cutters`, SSE `cutters`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct CutterSample {
    /// Simulated time at the end of the interval, s.
    pub time_s: f64,
    /// Name of the tool the cutter is on.
    pub tool: String,
    /// The cutter's index on its tool, 0-based (`{tool}_cutter{k}_…` in the
    /// result's `scene_outputs`).
    pub cutter: u32,
    /// Force of the rock on the cutter out of the rock (along the rim's
    /// radius facing it), N.
    pub normal_n: f64,
    /// Force against the cutter's travel along its track, N.
    pub rolling_n: f64,
    /// Force along the axle, N.
    pub side_n: f64,
    /// Spin about the axle relative to the tool, rad/s.
    pub spin_rad_s: f64,
}

/// One sample of an ensemble's replicate-averaged force history: the mean of
/// sample i over the replicates that have reached it (time included: the
/// replicates' interval ends differ by their packings' time steps), with the
/// half-width of the Student-t 95 % interval of that mean per component.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct MeanForceSample {
    #[serde(flatten)]
    pub mean: ForceSample,
    /// Replicates averaged in this sample (it grows while replicates run).
    pub n: usize,
    /// Half-width of the 95 % interval of the mean force, N: the mean ± this
    /// (t quantile of n − 1 degrees of freedom × sd / √n; 0 when n = 1).
    pub force_ci95_n: [f64; 3],
    /// The same for the torque, N·m.
    pub torque_ci95_nm: [f64; 3],
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ToolSummary {
    pub name: String,
    /// Time average over the whole run, N.
    pub mean_force_n: [f64; 3],
    /// Component-wise largest magnitude (sign kept), N.
    pub peak_force_n: [f64; 3],
    pub mean_torque_nm: [f64; 3],
    /// Volume removed from the tool by wear, m³ (0 without wear).
    pub wear_volume_m3: f64,
    /// The same loads in the scene's natural frame (e.g. rolling, side, normal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub natural: Option<NaturalLoads>,
}

/// Tool loads resolved along the scene's own axes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct NaturalLoads {
    /// Names of the three axes, e.g. ["rolling", "side", "normal"].
    pub axes: [String; 3],
    /// Unit vectors of the axes in global coordinates.
    pub basis: [[f64; 3]; 3],
    pub mean_force_n: [f64; 3],
    pub peak_force_n: [f64; 3],
    pub mean_torque_nm: [f64; 3],
}

/// Outcome of a virtual laboratory test.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct LabTestResult {
    /// `ucs`, `brazilian` or `scb`.
    pub test: String,
    /// UCS: (axial strain, axial stress Pa). Brazilian: (platen displacement m, load N).
    /// SCB: (loader displacement m, load N).
    pub curve: Vec<[f64; 2]>,
    pub young_modulus_pa: Option<f64>,
    pub poisson_ratio: Option<f64>,
    /// UCS: peak axial stress. Brazilian: 2 F_max / (π D t). SCB: P_max / (2 R B).
    pub strength_pa: f64,
    /// Platen speed over the bar wave speed, a check of quasi-static loading.
    pub loading_speed_ratio: f64,
    /// SCB: mode-I fracture toughness K_IC from the peak load (ISRM formula), Pa·√m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fracture_toughness_pa_m05: Option<f64>,
}

/// Energy balance terms, J. `error` is the relative imbalance
/// |E_now - E_0 - W_in + D| / max(E_0 + |W_in| + D, tiny).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct EnergyReport {
    pub kinetic_j: f64,
    pub bond_strain_j: f64,
    pub contact_strain_j: f64,
    pub damping_dissipated_j: f64,
    pub friction_dissipated_j: f64,
    /// Strain energy released when bonds broke, J.
    pub bond_break_released_j: f64,
    pub tool_work_j: f64,
    pub boundary_work_j: f64,
    pub gravity_work_j: f64,
    /// Kinetic energy carried away by particles that left the domain or were removed, J.
    pub removed_j: f64,
    /// Contact strain energy given up when worn tool surfaces receded, J.
    #[serde(default)]
    pub worn_j: f64,
    /// Hybrid scenes: FE kinetic and strain energy, coupling (penalty) strain
    /// energy, J (0 for pure DEM). Always serialised: checkpoints use postcard,
    /// which cannot skip fields.
    #[serde(default)]
    pub fem_kinetic_j: f64,
    #[serde(default)]
    pub fem_strain_j: f64,
    #[serde(default)]
    pub coupling_strain_j: f64,
    pub error: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RunSummary {
    /// Scenario kind, e.g. `generic`.
    pub scenario: String,
    pub steps: u64,
    pub simulated_time_s: f64,
    pub wall_time_s: f64,
    pub time_step_s: f64,
    pub particles: usize,
    pub bonds_initial: usize,
    pub bonds_broken: usize,
    pub bonds_broken_tension: usize,
    pub bonds_broken_shear: usize,
    pub particles_removed: usize,
    pub energy_balance_error: f64,
    pub energy: EnergyReport,
    pub tools: Vec<ToolSummary>,
    /// Particles that lost every bond they had (chips), count.
    #[serde(default)]
    pub particles_freed: usize,
    /// Volume of the particles with at least one broken bond (removed ones included), m³.
    #[serde(default)]
    pub damaged_volume_m3: f64,
    /// Scene-specific scalars with their unit in the key (e.g. `time_scaling`, `removed_volume_m3`).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub scene_outputs: std::collections::BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lab_test: Option<LabTestResult>,
    /// Threads the run stepped most of its steps on: one or the requested
    /// count, as checks on its own steps chose (scenes above 100,000
    /// particles: the requested count, unchecked; 0: not recorded).
    #[serde(default)]
    pub stepping_threads: usize,
}

/// Mean, spread and Student-t 95 % interval of one summary scalar over an ensemble.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct EnsembleStat {
    pub mean: f64,
    /// Sample standard deviation (n − 1), 0 for one replicate.
    pub sd: f64,
    /// Standard error of the mean, sd / √n.
    pub sem: f64,
    pub ci95_low: f64,
    pub ci95_high: f64,
    /// Replicates the figures are over.
    pub n: usize,
}

/// Why an ensemble ran the replicates it ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The target quantity's interval reached `target_rel_ci`.
    TargetReached,
    /// `max` replicates ran without reaching the target.
    MaxReached,
    /// `replicates` was a count.
    FixedCount,
}

/// The statistics of an ensemble (`result.json`'s `ensemble`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct EnsembleReport {
    /// Replicates the statistics are over.
    pub replicates: usize,
    /// Their packing seeds, replicate k first at index k.
    pub seeds: Vec<u64>,
    pub stopped_because: StopReason,
    /// Every scalar of the summaries by name, e.g. `tools.pick.mean_force_n[0]`,
    /// `energy.error`, `bonds_broken` (`wall_time_s` excluded).
    pub quantities: std::collections::BTreeMap<String, EnsembleStat>,
}

/// `result.json` of an ensemble: the summary's fields hold the replicate means
/// (counts rounded to the nearest integer, `wall_time_s` the sum over the
/// replicates, a lab test's curve that of replicate 0), then the statistics and
/// every replicate's own summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct EnsembleResult {
    #[serde(flatten)]
    pub mean: RunSummary,
    pub ensemble: EnsembleReport,
    pub replicates: Vec<RunSummary>,
}
