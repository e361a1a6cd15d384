//! The energy ledger: stored energies are measured at check steps, dissipation
//! and external work are accumulated every step, so
//! E_now − E_0 = W_tools + W_boundary + W_gravity − D_damping − D_friction − D_breaks − E_removed.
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
    /// Close the books at a check step with the stored energies measured now.
    pub fn check(
        &mut self,
        kinetic_j: f64,
        bond_strain_j: f64,
        contact_strain_j: f64,
    ) -> &EnergyReport {
        self.check_with(kinetic_j, bond_strain_j, contact_strain_j, 0.0)
    }

    /// As [`check`](Self::check) with `extra_stored_j` (FE and coupling energy of a
    /// hybrid scene) in the stored total.
    pub fn check_with(
        &mut self,
        kinetic_j: f64,
        bond_strain_j: f64,
        contact_strain_j: f64,
        extra_stored_j: f64,
    ) -> &EnergyReport {
        let stored = kinetic_j + bond_strain_j + contact_strain_j + extra_stored_j;
        let e0 = *self.initial_j.get_or_insert(stored);
        let work = self.tool_work_j + self.boundary_work_j + self.gravity_work_j;
        let lost = self.damping_j + self.friction_j + self.removed_j + self.break_released_j;
        let imbalance = stored - e0 - work + lost;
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
            fem_kinetic_j: self.fem_kinetic_j,
            fem_strain_j: self.fem_strain_j,
            coupling_strain_j: self.coupling_strain_j,
            error,
        };
        &self.last
    }
}
