//! How a running simulation talks to whoever drives it, without knowing who.
use crate::plane::PlaneSimulation;
use crate::simulation::Simulation;
use rockcut_proto::{CutterSample, ForceSample};

/// Where the run stands, sent every energy check.
#[derive(Clone, Debug, PartialEq)]
pub struct Progress {
    pub step: u64,
    pub total_steps: u64,
    pub time_s: f64,
    pub energy_error: f64,
    pub bonds_broken: usize,
}

/// Receives what the run produces. Every method has a default that ignores it.
pub trait Observer {
    /// Tool-force samples of one interval, one per tool, in tool order.
    fn forces(&mut self, _samples: &[ForceSample]) {}
    /// Rolling cutters' loads of the same interval, after [`Self::forces`]
    /// (only scenes with rolling cutters send them), in tool and cutter order.
    fn cutters(&mut self, _samples: &[CutterSample]) {}
    fn progress(&mut self, _p: &Progress) {}
    /// A snapshot point: read what you need from `sim`.
    fn snapshot(&mut self, _sim: &Simulation) {}
    /// After the force samples of each interval: read what you need from `sim`
    /// (the bond-break events so far, the energy ledger).
    fn interval(&mut self, _sim: &Simulation) {}
    /// Asked after every force sample and at least every
    /// [`crate::run::STOP_CHECK_WALL_S`] of wall time; `true` stops the run cleanly at that step.
    fn should_stop(&mut self, _sim: &Simulation) -> bool {
        false
    }
    /// [`Self::snapshot`] of a 2D run (`dimension: 2`).
    fn plane_snapshot(&mut self, _sim: &PlaneSimulation) {}
    /// [`Self::interval`] of a 2D run.
    fn plane_interval(&mut self, _sim: &PlaneSimulation) {}
    /// [`Self::should_stop`] of a 2D run.
    fn plane_should_stop(&mut self, _sim: &PlaneSimulation) -> bool {
        false
    }
}

/// An observer that keeps nothing.
pub struct NullObserver;
impl Observer for NullObserver {}
