//! rockcut-engine: bonded discrete element method for rock cutting.
//!
//! Architecture invariant: this crate does no I/O, no async and no HTTP. It takes
//! a built scene, steps it, and reports through [`observer::Observer`].
//!
//! Map: `particles` (SoA store) · `bonds` (bond store, static array) ·
//! `bond_laws` (elastic–brittle, parallel bond, Mohr–Coulomb strength, bonded pairs) ·
//! `contact_law` + `contacts` (frictional contacts) · `neighbors` (cell grid,
//! Verlet lists) · `adjacency` (race-free gathering) · `tools` + `mesh` +
//! `geometry` (rigid triangle tools) · `ring` (a tool surface of wearing spheres) ·
//! `wear` (Archard wear, receding surfaces) · `integrate` (central differences) ·
//! `timestep` · `energy` (ledger, stage flows) · `recorder` · `simulation` (the
//! step) · `stages` (the step's stages) · `removal` (removal rules) · `run` (run
//! loop, action intervals, summary) · `observer` · `checkpoint` · `packing` ·
//! `scene` (generic building blocks, the generic scene) · `scenes` (named scenes:
//! cutting, TBM, lab tests, hybrid, built of those blocks) · `build` (Scenario →
//! Simulation: validation, dispatch of the kinds; pure, cancellable) ·
//! `calibration` (its input and result, storable) · `calibrate` (micro-parameters
//! from macro properties, a phase before the build) · `probe` (a lab test's
//! measurements) · `cancel` (the cancel check) · `fem` (tetrahedral FE model) ·
//! `coupling` (DEM–FE overlap tie).
// `!(a <= b)` is meant: it is true for NaN, which the monitors must catch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Index loops over parallel arrays mirror the formulas they implement.
#![allow(clippy::needless_range_loop)]
pub mod adjacency;
pub mod bond_lanes;
pub mod bond_laws;
pub mod bonds;
pub mod build;
pub mod calibrate;
pub mod calibration;
pub mod cancel;
pub mod checkpoint;
pub mod contact_law;
pub mod contacts;
pub mod coupling;
pub mod energy;
pub mod error;
pub mod fem;
pub mod geometry;
pub mod grains;
pub mod integrate;
pub mod materials;
pub mod mesh;
pub mod neighbors;
pub mod observer;
pub mod packing;
pub mod particles;
pub mod plane;
pub mod probe;
pub mod recorder;
pub mod removal;
pub mod ring;
pub mod rolling;
pub mod run;
pub mod scene;
pub mod scenes;
pub mod simulation;
pub mod stages;
pub mod timestep;
pub mod tools;
pub mod travel;
pub mod wear;

pub use build::{build, build_cancellable, build_given, build_with_packing, calibration_input};
pub use calibrate::{calibrate, calibrate_and_build};
pub use calibration::{Calibration, CalibrationInput, PropertyFit};
pub use cancel::{never, Cancel};
pub use error::EngineError;
pub use observer::{NullObserver, Observer, Progress};
pub use run::{RunEnd, RunPlan, StopClock, STOP_CHECK_WALL_S};
pub use scene::{BuiltScene, SceneInfo};
pub use simulation::{Settings, Simulation};
