//! Inputs and the per-step checks that every group of rows shares.

#![allow(unused_imports)]
pub(crate) use crate::common::*;
pub(crate) use nalgebra::{Quaternion, UnitQuaternion, Vector3, Vector4};
pub(crate) use proptest::prelude::*;
pub(crate) use proptest::test_runner::{Config, RngSeed};
pub(crate) use safeteach::*;
pub(crate) use safeteach_dynamics::*;

pub(crate) const DT: f64 = 1e-3;

/// A valid input near the start pose: small random `q` offset, moderate `q̇` and external
/// torque (or wrench), the reference at the start pose.
pub(crate) fn valid_input(t: f64, g: &mut Gen, wrench: bool) -> StepInput<6> {
    StepInput {
        time: t,
        q: q0() + g.vec6(0.1),
        qd: g.vec6(0.5),
        external: if wrench {
            ExternalEstimate::Wrench(g.vec6(10.0))
        } else {
            ExternalEstimate::JointTorque(g.vec6(5.0))
        },
        reference: hold_start(),
    }
}

/// The fields of a [`StepInput`]: q (6), q̇ (6), external torque or wrench (6), reference
/// position (3), reference orientation quaternion coordinates i, j, k, w (4), reference twist
/// (6), time (1).
pub(crate) const FIELDS: usize = 32;

pub(crate) fn field_name(field: usize) -> String {
    match field {
        0..=5 => format!("q[{field}]"),
        6..=11 => format!("qd[{}]", field - 6),
        12..=17 => format!("external[{}]", field - 12),
        18..=20 => format!("reference.position[{}]", field - 18),
        21..=24 => format!("reference.orientation.coords[{}]", field - 21),
        25..=30 => format!("reference.twist[{}]", field - 25),
        _ => "time".into(),
    }
}

pub(crate) fn set_field(inp: &mut StepInput<6>, field: usize, v: f64) {
    match field {
        0..=5 => inp.q[field] = v,
        6..=11 => inp.qd[field - 6] = v,
        12..=17 => match &mut inp.external {
            ExternalEstimate::JointTorque(t) => t[field - 12] = v,
            ExternalEstimate::Wrench(w) => w[field - 12] = v,
        },
        18..=20 => inp.reference.position[field - 18] = v,
        21..=24 => {
            let mut c: Vector4<f64> = inp.reference.orientation.into_inner().coords;
            c[field - 21] = v;
            inp.reference.orientation = UnitQuaternion::new_unchecked(Quaternion::from(c));
        }
        25..=30 => inp.reference.twist[field - 25] = v,
        _ => inp.time = v,
    }
}

/// The poison values: non-finite, the extremes of `f64`, and huge-but-finite values (whose
/// squares overflow, or not).
pub(crate) const POISON: [f64; 13] = [
    f64::NAN,
    f64::INFINITY,
    f64::NEG_INFINITY,
    1e300,
    -1e300,
    f64::MAX,
    f64::MIN,
    1e154,
    -1e154,
    1e20,
    -1e20,
    1e6,
    -1e6,
];

/// What any step must give: finite torques, within the effort limits when the status is Fault,
/// and a tank that needed its clamp at `δ` only on a step flagged `tank_limit` (the unclamped
/// balance of every other step is ≥ δ; the tank energy itself is clamped, so `T ≥ δ` would
/// assert nothing).
pub(crate) fn check_command(ctrl: &Controller<6>, cmd: &Command<6>, what: &str) {
    assert!(
        cmd.tau.iter().all(|x| x.is_finite()),
        "{what}: τ = {:?}",
        cmd.tau.as_slice()
    );
    assert!(
        cmd.tau_without_gravity.iter().all(|x| x.is_finite()),
        "{what}: τ − G = {:?}",
        cmd.tau_without_gravity.as_slice()
    );
    let eff = ctrl.model().limits().effort;
    if matches!(cmd.record.status, StepStatus::Fault(_)) {
        for i in 0..6 {
            assert!(
                cmd.tau[i].abs() <= eff[i],
                "{what}: fault command τ[{i}] = {} beyond the effort limit {}",
                cmd.tau[i],
                eff[i]
            );
        }
    }
    let delta = ctrl.settings().tank.lower_bound;
    let r = &cmd.record;
    assert!(
        r.tank_balance >= delta || r.flags.contains(StepFlag::TankLimit),
        "{what}: balance {} < δ = {delta} without tank_limit",
        r.tank_balance
    );
    assert_eq!(r.tank_energy, ctrl.tank_energy(), "{what}");
}

pub(crate) fn is_fault(s: StepStatus) -> bool {
    matches!(s, StepStatus::Fault(_))
}

/// A tank 10 mJ above `δ`, with the paper's QP (obstacle rows only): these tests put forces of
/// hundreds of newtons on the tool within one step to exercise the tank's booking, which the
/// torque-rate rows would otherwise spread over many steps (and relax the barrier for).
pub(crate) fn tiny_tank() -> Settings {
    Settings {
        tank: TankSettings {
            initial_energy: 0.11,
            lower_bound: 0.1,
            upper_bound: 0.2,
        },
        limits: LimitSettings {
            enabled: false,
            ..LimitSettings::default()
        },
        ..Settings::default()
    }
}
