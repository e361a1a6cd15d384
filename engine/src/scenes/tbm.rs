//! TBM advance with removal of freed particles.
use crate::error::EngineError;
use crate::scene::BuiltScene;
use rockcut_proto::*;

pub fn build(_s: &TbmScene, _scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    Err(EngineError::invalid("scene.kind", "tbm is being built"))
}
