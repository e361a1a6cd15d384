//! Virtual laboratory tests: UCS and Brazilian.
use crate::error::EngineError;
use crate::scene::BuiltScene;
use crate::simulation::Simulation;
use rockcut_proto::*;
use serde::{Deserialize, Serialize};

/// What a lab test measures while it runs (sampled at every force interval).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LabProbe {
    pub test: String,
    pub curve: Vec<[f64; 2]>,
}

impl LabProbe {
    pub fn sample(&mut self, _sim: &Simulation) {}

    pub fn finished(&self) -> bool {
        false
    }

    pub fn result(&self) -> LabTestResult {
        LabTestResult { test: self.test.clone(), curve: self.curve.clone(), ..Default::default() }
    }
}

pub fn ucs(_s: &UcsScene, _scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    Err(EngineError::invalid("scene.kind", "ucs is being built"))
}

pub fn brazilian(_s: &BrazilianScene, _scenario: &Scenario) -> Result<BuiltScene, EngineError> {
    Err(EngineError::invalid("scene.kind", "brazilian is being built"))
}
