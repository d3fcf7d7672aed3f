//! What a step reports: a status and flags, in a `Copy` record.

use crate::error::UnknownName;
use crate::qp::QpStatus;
use std::fmt;
use std::str::FromStr;

/// Why a step fell back to the safe command (which has no barrier rows). Only a state that
/// cannot be evaluated gets there: a joint state that is not finite or beyond any arm's, or (for
/// a model that is not a physical arm) a mass matrix without a factor, or an evaluation whose QP
/// or torque is not finite; every other defect of the input or of the geometry is handled
/// inside the filter and flagged ([`StepFlag`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FaultReason {
    /// A joint state whose dynamics cannot be evaluated: a non-finite number in `q` or `q̇`, or
    /// a value beyond any physical arm's (`|q_j|` above [`crate::MAX_JOINT_POSITION`] rad, or
    /// `|q̇_j|` above [`crate::MAX_SPEED_FACTOR`] times the velocity limit), whose Coriolis terms
    /// and barrier rows overflow.
    InvalidState,
    /// The mass matrix has no Cholesky factor at this `q` (also given when the damped inverse
    /// beyond `max_jacobian_condition` cannot be formed).
    MassMatrix,
    /// The computed torque was not finite.
    NonFiniteTorque,
    /// The QP returned invalid input (non-finite data or result) or hit its iteration bound.
    Qp,
}

/// Prefix of a fault's status name (`fault:qp`).
const FAULT_PREFIX: &str = "fault:";

impl FaultReason {
    /// Every reason, in declaration order.
    pub const ALL: [FaultReason; 4] = [
        FaultReason::InvalidState,
        FaultReason::MassMatrix,
        FaultReason::NonFiniteTorque,
        FaultReason::Qp,
    ];

    /// The reason's name, e.g. `invalid_state`.
    pub fn as_str(self) -> &'static str {
        &self.status_str()[FAULT_PREFIX.len()..]
    }

    /// The name of `StepStatus::Fault(self)`, e.g. `fault:invalid_state` (as in log.csv).
    fn status_str(self) -> &'static str {
        match self {
            FaultReason::InvalidState => "fault:invalid_state",
            FaultReason::MassMatrix => "fault:mass_matrix",
            FaultReason::NonFiniteTorque => "fault:non_finite_torque",
            FaultReason::Qp => "fault:qp",
        }
    }
}

/// Outcome of one step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StepStatus {
    /// The nominal impedance was sent unchanged (no constraint active).
    Nominal,
    /// The safety filter changed the command (a constraint is active).
    Constrained,
    /// The input could not be handled: the safe command (joint damping with gravity
    /// compensation, within the effort limits) was sent.
    Fault(FaultReason),
}

impl StepStatus {
    /// Every status: `Nominal`, `Constrained`, then the faults in [`FaultReason::ALL`] order.
    pub const ALL: [StepStatus; 6] = [
        StepStatus::Nominal,
        StepStatus::Constrained,
        StepStatus::Fault(FaultReason::ALL[0]),
        StepStatus::Fault(FaultReason::ALL[1]),
        StepStatus::Fault(FaultReason::ALL[2]),
        StepStatus::Fault(FaultReason::ALL[3]),
    ];

    /// The status's name in logs: `nominal`, `constrained`, `fault:<reason>`.
    pub fn as_str(self) -> &'static str {
        match self {
            StepStatus::Nominal => "nominal",
            StepStatus::Constrained => "constrained",
            StepStatus::Fault(r) => r.status_str(),
        }
    }
}

/// A condition reported alongside the status (several may hold at once, see [`StepFlags`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum StepFlag {
    /// The tool is at or inside the safety distance of an obstacle (`‖Δρ‖ ≤ D_s`).
    AtBoundary,
    /// Some barrier value is negative (the state is outside the safe set).
    Unsafe,
    /// The rows contradict each other: the safety rows (barriers of the obstacles and of the
    /// joint limits) cannot all hold within the torque and torque-rate rows, and were relaxed by
    /// the smallest uniform amount (`StepRecord::safety_relaxation`); `obstacle_relaxed` and
    /// `joint_limit_relaxed` name the kind of row the command violates.
    QpInfeasible,
    /// No stiffness/damping variation with `K', D' ≻ 0` that the tank can pay explains the
    /// correction (51): `K' = K`, `D' = D` and the correction's power `P_u` was booked directly
    /// (information; the step stays passive unless it is also flagged `tank_limit`).
    DecompositionFailed,
    /// The tank could not pay for the step's booking, neither a variation (51) nor the
    /// correction's power: its balance fell below `δ`, the tank was held at `δ` and passivity is
    /// not certified for this step.
    TankLimit,
    /// The damping was increased to keep the tank above `δ` (65)–(67).
    DampingIncreased,
    /// `|τ|` exceeds the model's effort limits.
    EffortLimit,
    /// `|τ̇|` of the command without gravity exceeds the torque-rate limit.
    TorqueRateLimit,
    /// The Jacobian is ill-conditioned (condition number above a tenth of
    /// `max_jacobian_condition`, or above 10³).
    IllConditioned,
    /// The step's time did not advance by one control period since the previous step.
    TimeIrregular,
    /// The run started outside the safe set and has not reached it yet (set from the first step
    /// while `h < 0` without interruption).
    StartedUnsafe,
    /// An obstacle's barrier row is violated by the relaxed solution.
    ObstacleRelaxed,
    /// A joint-limit row (position or velocity) is violated by the relaxed solution.
    JointLimitRelaxed,
    /// The torque and torque-rate rows contradict each other in `u` (a singular Jacobian that
    /// cannot reach the torque box): relaxed like the safety rows; the command is then clamped
    /// in joint space (`torque_clamped`).
    HardRelaxed,
    /// A joint-limit row (position or velocity) is active in the QP.
    JointLimitActive,
    /// A torque or torque-rate row is active in the limits' projection (stage 5 B).
    TorqueLimitActive,
    /// `q` is outside the position limits or `|q̇|` above the velocity limits (the barrier rows
    /// drive it back).
    OutsideJointLimits,
    /// The Jacobian's condition number exceeds `max_jacobian_condition`: `J⁻¹` and `M_ξ` are the
    /// damped ones (`damped_inverse`); the rows need neither and stay exact.
    SingularJacobian,
    /// The reference was not finite, not a unit quaternion, too far or too fast: the last valid
    /// one is used (the tool's own pose at rest if there is none yet).
    ReferenceHeld,
    /// The external-torque estimate was not finite (the last valid one is used) or beyond
    /// `max_external_factor` times the effort limits (clamped to it).
    EstimateClamped,
    /// The last clamp of the command to the torque-rate and effort limits changed it by more
    /// than rounding (only when the QP's hard rows could not hold).
    TorqueClamped,
    /// The tare of the external-torque estimate (`tare_time`) ended in this step and is
    /// subtracted from now on.
    TareApplied,
    /// The tare ended in this step with an offset beyond `external_torque_error` on some joint
    /// (someone touched the arm, or the bound is wrong): nothing is subtracted.
    TareRejected,
    /// The estimated external torque is more than the arm can hold within its effort limits:
    /// `|G_j − τ̂_ext,j| > τ_max,j` on some joint (a static test: holding the arm still against
    /// the push takes `τ = G − τ̂_ext`). No command within the limits then resists the push,
    /// so neither the safety distance nor passivity can be guaranteed while it lasts
    /// (`docs/findings.md`, "Forces beyond the arm's strength").
    BeyondStrength,
}

impl StepFlag {
    /// Every flag, in declaration order (the order of [`StepFlags`]' `Display`).
    pub const ALL: [StepFlag; 24] = [
        StepFlag::AtBoundary,
        StepFlag::Unsafe,
        StepFlag::QpInfeasible,
        StepFlag::DecompositionFailed,
        StepFlag::TankLimit,
        StepFlag::DampingIncreased,
        StepFlag::EffortLimit,
        StepFlag::TorqueRateLimit,
        StepFlag::IllConditioned,
        StepFlag::TimeIrregular,
        StepFlag::StartedUnsafe,
        StepFlag::ObstacleRelaxed,
        StepFlag::JointLimitRelaxed,
        StepFlag::HardRelaxed,
        StepFlag::JointLimitActive,
        StepFlag::TorqueLimitActive,
        StepFlag::OutsideJointLimits,
        StepFlag::SingularJacobian,
        StepFlag::ReferenceHeld,
        StepFlag::EstimateClamped,
        StepFlag::TorqueClamped,
        StepFlag::TareApplied,
        StepFlag::TareRejected,
        StepFlag::BeyondStrength,
    ];

    /// The flag's name in logs, e.g. `at_boundary`.
    pub fn as_str(self) -> &'static str {
        match self {
            StepFlag::AtBoundary => "at_boundary",
            StepFlag::Unsafe => "unsafe",
            StepFlag::QpInfeasible => "qp_infeasible",
            StepFlag::DecompositionFailed => "decomposition_failed",
            StepFlag::TankLimit => "tank_limit",
            StepFlag::DampingIncreased => "damping_increased",
            StepFlag::EffortLimit => "effort_limit",
            StepFlag::TorqueRateLimit => "torque_rate_limit",
            StepFlag::IllConditioned => "ill_conditioned",
            StepFlag::TimeIrregular => "time_irregular",
            StepFlag::StartedUnsafe => "started_unsafe",
            StepFlag::ObstacleRelaxed => "obstacle_relaxed",
            StepFlag::JointLimitRelaxed => "joint_limit_relaxed",
            StepFlag::HardRelaxed => "hard_relaxed",
            StepFlag::JointLimitActive => "joint_limit_active",
            StepFlag::TorqueLimitActive => "torque_limit_active",
            StepFlag::OutsideJointLimits => "outside_joint_limits",
            StepFlag::SingularJacobian => "singular_jacobian",
            StepFlag::ReferenceHeld => "reference_held",
            StepFlag::EstimateClamped => "estimate_clamped",
            StepFlag::TorqueClamped => "torque_clamped",
            StepFlag::TareApplied => "tare_applied",
            StepFlag::TareRejected => "tare_rejected",
            StepFlag::BeyondStrength => "beyond_strength",
        }
    }

    fn bit(self) -> u32 {
        1 << self as u32
    }
}

/// A set of [`StepFlag`]s (`Copy`, no allocation). `Display` writes the names `|`-separated
/// in [`StepFlag::ALL`] order (empty for no flag), as in log.csv; `FromStr` reads that back.
#[derive(Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct StepFlags(u32);

impl StepFlags {
    /// Whether `flag` is in the set.
    pub fn contains(&self, flag: StepFlag) -> bool {
        self.0 & flag.bit() != 0
    }
    /// Adds `flag`.
    pub fn insert(&mut self, flag: StepFlag) {
        self.0 |= flag.bit();
    }
    /// Removes `flag`.
    pub fn remove(&mut self, flag: StepFlag) {
        self.0 &= !flag.bit();
    }
    /// Whether no flag is set.
    pub fn is_empty(&self) -> bool {
        self.0 == 0
    }
    /// The flags in the set, in [`StepFlag::ALL`] order.
    pub fn iter(&self) -> impl Iterator<Item = StepFlag> + '_ {
        StepFlag::ALL.into_iter().filter(|f| self.contains(*f))
    }
}

impl std::ops::BitOr for StepFlags {
    type Output = StepFlags;
    /// The union.
    fn bitor(self, rhs: StepFlags) -> StepFlags {
        StepFlags(self.0 | rhs.0)
    }
}

impl std::ops::BitOrAssign for StepFlags {
    fn bitor_assign(&mut self, rhs: StepFlags) {
        self.0 |= rhs.0;
    }
}

impl FromIterator<StepFlag> for StepFlags {
    fn from_iter<I: IntoIterator<Item = StepFlag>>(iter: I) -> Self {
        let mut s = StepFlags::default();
        for f in iter {
            s.insert(f);
        }
        s
    }
}

impl fmt::Display for StepFlags {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, flag) in self.iter().enumerate() {
            if i > 0 {
                f.write_str("|")?;
            }
            f.write_str(flag.as_str())?;
        }
        Ok(())
    }
}

impl fmt::Debug for StepFlags {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_set().entries(self.iter()).finish()
    }
}

impl FromStr for StepFlags {
    type Err = UnknownName;
    /// Parses the `Display` form: names separated by `|`; the empty string is the empty set.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.is_empty() {
            return Ok(StepFlags::default());
        }
        s.split('|').map(str::parse::<StepFlag>).collect()
    }
}

/// `Display` (the name) and `FromStr` (by name, an [`UnknownName`] otherwise) of a name-owning
/// enum.
macro_rules! named {
    ($t:ty, $kind:literal) => {
        impl ::std::fmt::Display for $t {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.pad(self.as_str())
            }
        }
        impl ::std::str::FromStr for $t {
            type Err = $crate::error::UnknownName;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                $crate::error::parse_name($kind, s, &<$t>::ALL, <$t>::as_str)
            }
        }
    };
}
pub(crate) use named;

named!(FaultReason, "fault reason");
named!(StepStatus, "step status");
named!(StepFlag, "step flag");

/// The QP's outcome as kept in the record.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpRecord {
    /// Status (`Solved` when there was nothing to solve).
    pub status: QpStatus,
    /// Number of rows.
    pub rows: usize,
    /// Number of active rows.
    pub active: usize,
    /// Iterations.
    pub iterations: usize,
    /// Largest KKT residual (stationarity, primal, complementarity).
    pub kkt: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every name parses back to its value, and a wrong name is refused with the list.
    #[test]
    fn names_round_trip() {
        for x in FaultReason::ALL {
            assert_eq!(x.as_str().parse::<FaultReason>(), Ok(x));
        }
        for x in StepStatus::ALL {
            assert_eq!(x.as_str().parse::<StepStatus>(), Ok(x));
        }
        for x in StepFlag::ALL {
            assert_eq!(x.as_str().parse::<StepFlag>(), Ok(x));
        }
        let e = "fault:nope".parse::<StepStatus>().unwrap_err();
        assert_eq!(e.value, "fault:nope");
        assert_eq!(e.accepted.len(), StepStatus::ALL.len());
        assert!(e.to_string().contains("fault:qp"), "{e}");
    }

    /// `ALL` lists each value once (so that it is a complete, unambiguous name table).
    #[test]
    fn all_names_are_distinct() {
        let names: std::collections::BTreeSet<_> =
            StepStatus::ALL.iter().map(|s| s.as_str()).collect();
        assert_eq!(names.len(), StepStatus::ALL.len());
        let names: std::collections::BTreeSet<_> =
            StepFlag::ALL.iter().map(|s| s.as_str()).collect();
        assert_eq!(names.len(), StepFlag::ALL.len());
        for (i, f) in StepFlag::ALL.iter().enumerate() {
            assert_eq!(*f as usize, i, "ALL is in declaration order");
        }
    }

    #[test]
    fn flag_set_operations_and_display() {
        let mut s = StepFlags::default();
        assert!(s.is_empty() && s.to_string().is_empty());
        s.insert(StepFlag::TankLimit);
        s.insert(StepFlag::AtBoundary);
        s.insert(StepFlag::StartedUnsafe);
        assert!(s.contains(StepFlag::TankLimit) && !s.contains(StepFlag::Unsafe));
        assert_eq!(s.to_string(), "at_boundary|tank_limit|started_unsafe");
        assert_eq!(s.to_string().parse::<StepFlags>(), Ok(s));
        s.remove(StepFlag::TankLimit);
        assert_eq!(
            s.iter().collect::<Vec<_>>(),
            [StepFlag::AtBoundary, StepFlag::StartedUnsafe]
        );
        let all: StepFlags = StepFlag::ALL.into_iter().collect();
        assert_eq!(all.to_string().parse::<StepFlags>(), Ok(all));
        assert_eq!(all.iter().count(), StepFlag::ALL.len());
        assert_eq!("".parse::<StepFlags>(), Ok(StepFlags::default()));
        assert!("unsafe|bogus".parse::<StepFlags>().is_err());
    }
}
