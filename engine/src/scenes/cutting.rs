//! Linear cutting with a disc cutter, and roadheader pick cutting.
use crate::error::EngineError;
use crate::scene::BuiltScene;
use rockcut_proto::*;

pub fn linear(_s: &LinearCuttingScene, _scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    Err(EngineError::invalid("scene.kind", "linear_cutting is being built"))
}

pub fn pick(_s: &PickCuttingScene, _scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    Err(EngineError::invalid("scene.kind", "pick_cutting is being built"))
}
