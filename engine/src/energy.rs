//! The energy ledger: stored energies are measured at check steps, dissipation
//! and external work are accumulated every step, so
//! E_now − E_0 = W_tools + W_boundary + W_gravity − D_damping − D_friction − D_breaks − E_removed − E_worn.
use rockcut_proto::EnergyReport;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyLedger {
    /// Total stored energy at the first check, J.
    pub initial_j: Option<f64>,
    pub damping_j: f64,
    pub friction_j: f64,
    pub tool_work_j: f64,
    pub boundary_work_j: f64,
    pub gravity_work_j: f64,
    pub removed_j: f64,
    pub break_released_j: f64,
    /// Contact strain released when worn tool surfaces receded.
    #[serde(default)]
    pub worn_j: f64,
    /// Stored − initial − work + losses at the last check, J.
    #[serde(default)]
    pub imbalance_j: f64,
    /// Hybrid scenes: FE kinetic and strain energy and the coupling (penalty)
    /// strain energy at the last check, J (also inside the stored total).
    #[serde(default)]
    pub fem_kinetic_j: f64,
    #[serde(default)]
    pub fem_strain_j: f64,
    #[serde(default)]
    pub coupling_strain_j: f64,
    /// Largest |error| seen at any check.
    pub worst_error: f64,
    pub last: EnergyReport,
}

/// Energy that crossed the books' boundary in one stage, J: work done on the
/// particles, dissipation, and what left with broken bonds, removed particles and
/// worn tool surfaces. Booked every step by [`EnergyLedger::book`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageFlows {
    pub tool_work_j: f64,
    pub boundary_work_j: f64,
    pub gravity_work_j: f64,
    pub damping_j: f64,
    pub friction_j: f64,
    pub break_released_j: f64,
    pub removed_j: f64,
    pub worn_j: f64,
}

impl StageFlows {
    /// Work in (tools, boundaries, gravity), J.
    pub fn work_j(&self) -> f64 {
        self.tool_work_j + self.boundary_work_j + self.gravity_work_j
    }

    /// Continuous dissipation (damping, friction), J.
    pub fn dissipated_j(&self) -> f64 {
        self.damping_j + self.friction_j
    }
}

impl std::ops::AddAssign for StageFlows {
    fn add_assign(&mut self, o: StageFlows) {
        self.tool_work_j += o.tool_work_j;
        self.boundary_work_j += o.boundary_work_j;
        self.gravity_work_j += o.gravity_work_j;
        self.damping_j += o.damping_j;
        self.friction_j += o.friction_j;
        self.break_released_j += o.break_released_j;
        self.removed_j += o.removed_j;
        self.worn_j += o.worn_j;
    }
}

/// Stored energy a stage measured at a check step, J (a removal's correction is
/// negative: what it booked as removed leaves this step's measurement).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stored {
    pub kinetic_j: f64,
    pub bond_strain_j: f64,
    pub contact_strain_j: f64,
    /// FE kinetic and strain, coupling strain (hybrid scenes), J.
    pub fem_j: f64,
}

impl std::ops::AddAssign for Stored {
    fn add_assign(&mut self, o: Stored) {
        self.kinetic_j += o.kinetic_j;
        self.bond_strain_j += o.bond_strain_j;
        self.contact_strain_j += o.contact_strain_j;
        self.fem_j += o.fem_j;
    }
}

/// What one stage returns to the books.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageEnergy {
    pub flows: StageFlows,
    pub stored: Stored,
}

impl std::ops::AddAssign for StageEnergy {
    fn add_assign(&mut self, o: StageEnergy) {
        self.flows += o.flows;
        self.stored += o.stored;
    }
}

impl EnergyLedger {
    /// Book a step's (or an action's) flows: the one place the ledger's sums change.
    pub fn book(&mut self, f: &StageFlows) {
        self.tool_work_j += f.tool_work_j;
        self.boundary_work_j += f.boundary_work_j;
        self.gravity_work_j += f.gravity_work_j;
        self.damping_j += f.damping_j;
        self.friction_j += f.friction_j;
        self.break_released_j += f.break_released_j;
        self.removed_j += f.removed_j;
        self.worn_j += f.worn_j;
    }

    /// The continuous flows (work in, dissipation out) booked so far, J.
    pub fn flows(&self) -> (f64, f64) {
        (
            self.tool_work_j + self.boundary_work_j + self.gravity_work_j,
            self.damping_j + self.friction_j,
        )
    }

    /// Close the books at a check step with the stored energies measured now,
    /// after this step's flows `step` were booked. A step's flows (F(t)·v dt)
    /// stand for the interval t ± dt/2, of which only the first half has passed
    /// at t: they count half. That makes the sums trapezoid rules, exact for a
    /// linear spring, instead of left-point rules ahead by ½ F v dt.
    pub fn check(&mut self, measured: &Stored, step: &StageFlows) -> &EnergyReport {
        let Stored {
            kinetic_j,
            bond_strain_j,
            contact_strain_j,
            fem_j: extra_stored_j,
        } = *measured;
        let stored = kinetic_j + bond_strain_j + contact_strain_j + extra_stored_j;
        let e0 = *self.initial_j.get_or_insert(stored);
        let (work_now, loss_now) = self.flows();
        let work = work_now - 0.5 * step.work_j();
        let lost = loss_now - 0.5 * step.dissipated_j()
            + self.removed_j
            + self.break_released_j
            + self.worn_j;
        let imbalance = stored - e0 - work + lost;
        self.imbalance_j = imbalance;
        let scale = e0.abs().max(stored.abs()).max(work.abs()).max(lost.abs());
        let error = if scale > 0.0 {
            imbalance.abs() / scale
        } else {
            0.0
        };
        self.worst_error = self.worst_error.max(error);
        self.last = EnergyReport {
            kinetic_j,
            bond_strain_j,
            contact_strain_j,
            damping_dissipated_j: self.damping_j,
            friction_dissipated_j: self.friction_j,
            bond_break_released_j: self.break_released_j,
            tool_work_j: self.tool_work_j,
            boundary_work_j: self.boundary_work_j,
            gravity_work_j: self.gravity_work_j,
            removed_j: self.removed_j,
            worn_j: self.worn_j,
            fem_kinetic_j: self.fem_kinetic_j,
            fem_strain_j: self.fem_strain_j,
            coupling_strain_j: self.coupling_strain_j,
            error,
        };
        &self.last
    }
}
