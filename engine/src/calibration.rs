//! What a calibration is: its input (a rock's packing parameters and the macro
//! properties to match), its result (the micro-parameters found and, per named
//! property, target / achieved / relative error) and its log. Plain data with
//! serde, so a caller can store it; [`crate::calibrate`] computes it and
//! [`crate::build`] takes it.
use rockcut_proto::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One virtual test of the calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationStep {
    /// `elastic`, `ucs`, `brazilian` or `scb` (the K_IC stage).
    pub stage: String,
    pub bond: BondSpec,
    pub young_modulus_pa: Option<f64>,
    pub poisson_ratio: Option<f64>,
    /// Peak stress (UCS) or σt (Brazilian), Pa.
    pub strength_pa: f64,
    pub bonds_broken: usize,
    pub steps: u64,
    pub wall_time_s: f64,
}

/// What a calibration depends on: the rock's packing parameters (density,
/// radii) and the macro properties it is matched to. Its canonical JSON keys a
/// stored calibration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationInput {
    pub density_kg_m3: f64,
    pub radius_min_m: f64,
    pub radius_max_m: f64,
    pub target: MacroProperties,
}

impl CalibrationInput {
    /// The input of a rock given by macro properties (None for micro-parameters).
    pub fn of(rock: &RockMaterial) -> Option<CalibrationInput> {
        match &rock.model {
            RockModel::Macro(m) => Some(CalibrationInput {
                density_kg_m3: rock.density_kg_m3,
                radius_min_m: rock.radius_min_m,
                radius_max_m: rock.radius_max_m,
                target: m.clone(),
            }),
            RockModel::Micro { .. } => None,
        }
    }

    /// The rock of the specimens: these packing parameters and macro properties.
    pub fn rock(&self) -> RockMaterial {
        RockMaterial {
            density_kg_m3: self.density_kg_m3,
            radius_min_m: self.radius_min_m,
            radius_max_m: self.radius_max_m,
            model: RockModel::Macro(self.target.clone()),
            joints: Vec::new(),
            materials: Vec::new(),
            layers: Vec::new(),
        }
    }
}

/// The micro-parameters a calibration found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MicroParameters {
    pub bond: BondSpec,
    pub contact: ContactSpec,
}

/// How one macro property was matched (measured with the final parameters).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PropertyFit {
    pub target: f64,
    pub achieved: f64,
    /// achieved / target − 1.
    pub rel_error: f64,
}

impl PropertyFit {
    /// The fit of `achieved` to `target`.
    pub fn new(target: f64, achieved: f64) -> PropertyFit {
        PropertyFit {
            target,
            achieved,
            rel_error: achieved / target.max(f64::MIN_POSITIVE) - 1.0,
        }
    }
}

/// Names of the properties every calibration reports, as in the scenario.
pub const YOUNG_MODULUS: &str = "young_modulus_pa";
pub const POISSON_RATIO: &str = "poisson_ratio";
pub const UCS: &str = "ucs_pa";
pub const TENSILE_STRENGTH: &str = "tensile_strength_pa";
/// The optional fifth property (K_IC, Pa·√m).
pub const FRACTURE_TOUGHNESS: &str = "fracture_toughness_pa_m05";

/// The result of a calibration: the micro-parameters found and, per named macro
/// property, target / achieved / relative error. Serde, so it can be stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub input: CalibrationInput,
    pub micro_parameters: MicroParameters,
    /// Keyed by the property's scenario name ([`YOUNG_MODULUS`], …); a new
    /// property is one more entry.
    pub properties: BTreeMap<String, PropertyFit>,
    /// Achieved UCS / σt (Lac du Bonnet in the lab: ≈ 22; bonded spheres: ≈ 5–10).
    pub ucs_tensile_ratio: f64,
    /// E and the matched strength within 5 %.
    pub converged: bool,
    pub specimen_radius_m: f64,
    pub specimen_height_m: f64,
    pub ucs_particles: usize,
    pub brazilian_particles: usize,
    pub iterations: Vec<CalibrationStep>,
    /// Wall time of the calibration when it was computed, s.
    pub wall_time_s: f64,
    /// How the optional K_IC target was met (None: not a target).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub toughness: Option<ToughnessFit>,
}

/// How K_IC (`MacroProperties::fracture_toughness_pa_m05`) was met: a
/// bonded-particle rock's K_IC grows as σt·√r̄, the radii are the scenario's,
/// so the bond strengths were scaled (docs/rock-model.md, "K_IC as a target").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ToughnessFit {
    /// K_IC of the rock matched on E, ν, UCS and σt, before scaling, Pa·√m.
    pub unscaled_pa_m05: f64,
    /// Factor on both bond strengths (tensile and cohesion) that met K_IC.
    pub strength_scale: f64,
    /// Mean particle radius at which the unscaled rock meets all five
    /// targets together: r̄ (K_IC target / K_IC unscaled)², m.
    pub radius_for_all_five_m: f64,
    /// Radius of the SCB specimens, m.
    pub scb_radius_m: f64,
}

impl Calibration {
    /// The fit of the property named `name` (e.g. [`YOUNG_MODULUS`]).
    pub fn fit(&self, name: &str) -> Option<&PropertyFit> {
        self.properties.get(name)
    }

    /// The achieved value of `name`, NaN when it was not measured.
    pub fn achieved(&self, name: &str) -> f64 {
        self.fit(name).map_or(f64::NAN, |f| f.achieved)
    }
}
