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

impl EnergyLedger {
    /// The continuous flows (work in, dissipation out) booked so far, J.
    pub fn flows(&self) -> (f64, f64) {
        (
            self.tool_work_j + self.boundary_work_j + self.gravity_work_j,
            self.damping_j + self.friction_j,
        )
    }

    /// Close the books at a check step with the stored energies measured now.
    /// `flows_before` is [`Self::flows`] at the start of this step. A step's flows
    /// (F(t)·v dt) stand for the interval t ± dt/2, of which only the first half
    /// has passed at t: they count half. That makes the sums trapezoid rules,
    /// exact for a linear spring, instead of left-point rules ahead by ½ F v dt.
    /// `extra_stored_j` is the FE and coupling energy of a hybrid scene (0 otherwise).
    pub fn check(
        &mut self,
        kinetic_j: f64,
        bond_strain_j: f64,
        contact_strain_j: f64,
        extra_stored_j: f64,
        flows_before: (f64, f64),
    ) -> &EnergyReport {
        let stored = kinetic_j + bond_strain_j + contact_strain_j + extra_stored_j;
        let e0 = *self.initial_j.get_or_insert(stored);
        let (work_now, loss_now) = self.flows();
        let work = work_now - 0.5 * (work_now - flows_before.0);
        let lost = loss_now - 0.5 * (loss_now - flows_before.1)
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
