//! Names of dynamics forms and step statuses as the sweep writes them (`runs.csv`, `sweep.json`,
//! replay file names).

use safeteach::{DynamicsForm, FaultReason, StepStatus};

/// The short name of a dynamics form (as in scenario files).
pub fn form_name(f: DynamicsForm) -> &'static str {
    match f {
        DynamicsForm::Exact => "exact",
        DynamicsForm::Exact6 => "exact6",
        DynamicsForm::Paper => "paper",
        DynamicsForm::Kinematic => "kinematic",
    }
}

/// Parses a form name.
pub fn parse_form(s: &str) -> Option<DynamicsForm> {
    match s.trim() {
        "exact" => Some(DynamicsForm::Exact),
        "exact6" => Some(DynamicsForm::Exact6),
        "paper" => Some(DynamicsForm::Paper),
        "kinematic" => Some(DynamicsForm::Kinematic),
        _ => None,
    }
}

/// Names of the bits of [`crate::sweep::RunRowCore::statuses`], bit `i` named by entry `i`.
const STATUS_NAMES: [&str; 9] = [
    "nominal",
    "constrained",
    "fault:non_finite_input",
    "fault:outside_joint_limits",
    "fault:singular_jacobian",
    "fault:mass_matrix",
    "fault:non_finite_torque",
    "fault:qp",
    "fault:implausible_input",
];

/// Bits of the statuses that are not faults (`nominal`, `constrained`).
pub(crate) const NON_FAULT_BITS: u32 = 0b11;

/// The bit of a status in [`crate::sweep::RunRowCore::statuses`].
pub(crate) fn status_bit(s: StepStatus) -> u32 {
    1 << match s {
        StepStatus::Nominal => 0,
        StepStatus::Constrained => 1,
        StepStatus::Fault(FaultReason::NonFiniteInput) => 2,
        StepStatus::Fault(FaultReason::OutsideJointLimits) => 3,
        StepStatus::Fault(FaultReason::SingularJacobian) => 4,
        StepStatus::Fault(FaultReason::MassMatrix) => 5,
        StepStatus::Fault(FaultReason::NonFiniteTorque) => 6,
        StepStatus::Fault(FaultReason::Qp) => 7,
        StepStatus::Fault(FaultReason::ImplausibleInput) => 8,
    }
}

/// `|`-separated names of the statuses in a bit set of [`crate::sweep::RunRowCore::statuses`].
pub fn status_names(bits: u32) -> String {
    STATUS_NAMES
        .iter()
        .enumerate()
        .filter(|(i, _)| bits & (1 << i) != 0)
        .map(|(_, n)| *n)
        .collect::<Vec<_>>()
        .join("|")
}
