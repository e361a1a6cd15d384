//! rockcut-proto: the wire types shared by the rockcut server and client.
//!
//! Plain data with serde. Every quantity is SI and says its unit in its name
//! (`_m`, `_s`, `_pa`, `_kg_m3`, `_n`, `_nm`) or its doc comment.
//! Architecture invariant: this crate depends on serde only; it knows nothing
//! of the engine, HTTP or storage.
pub mod error;
pub mod job;
pub mod result;
pub mod scenario;
pub mod scenes;
pub mod validate;

pub use error::{ApiError, FieldError, PROBLEM_JSON, PROBLEM_TYPE_PREFIX};
pub use job::{
    CalibrationProgress, EnsembleStatus, EnsembleTarget, ForceBatch, ForceHistory, Job, JobLinks,
    JobList, JobPhase, JobProgress, JobState, MeanForceHistory, StreamEnd,
};
pub use result::{
    CutterSample, EnergyReport, EnsembleReport, EnsembleResult, EnsembleStat, ForceSample,
    LabTestResult, MeanForceSample, NaturalLoads, RunSummary, StopReason, ToolSummary,
};
pub use scenario::*;
pub use scenes::*;
