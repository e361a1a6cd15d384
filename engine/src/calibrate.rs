//! Calibration: micro-parameters (bond modulus, strengths) from macroscopic
//! rock properties by iterating the virtual lab tests.
use crate::error::EngineError;
use rockcut_proto::*;

/// Bond and contact micro-parameters for `rock` calibrated to `target`.
pub fn calibrated(_rock: &RockMaterial, _target: &MacroProperties) -> Result<(BondSpec, ContactSpec), EngineError> {
    Err(EngineError::invalid("scene.rock.model", "calibration is being built"))
}
