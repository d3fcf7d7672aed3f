//! The robust margin for the external-torque estimate in closed loop: the egg experiment with a
//! constant per-joint bias of the estimate inside the declared bound `external_torque_error`.
//! Without the margin the same bias takes the tool into the `D_s` sphere (the case is not
//! vacuous); with it the tool stays outside, within the 1 mm tolerance of the safety verdict.

use safeteach::{PerJoint, StepStatus};
use safeteach_sim::run::{run, RunOptions};
use safeteach_sim::scenario::Scenario;
use safeteach_sim::truth::RunTruth;

/// A bias of 0.3 Nm with alternating signs on the six joints: the largest error the bound
/// 0.3 Nm allows on every joint.
const BIAS: [f64; 6] = [-0.3, 0.3, -0.3, 0.3, -0.3, 0.3];

/// The egg run with the bias on τ̂_ext and the declared bound `bound` (Nm per joint); returns
/// its ground truth and the number of steps whose rows were tightened.
fn biased_egg(bound: f64) -> (RunTruth, usize) {
    let mut file = Scenario::egg().expect("egg").file;
    file.sensors.bias = PerJoint::Each(BIAS.to_vec());
    file.controller.external_torque_error = PerJoint::All(bound);
    let sc = Scenario::resolve(file, "egg with a biased estimate", None).expect("scenario");
    let r = run(
        &sc,
        &RunOptions {
            time_steps: false,
            ..Default::default()
        },
    )
    .expect("run");
    assert!(r.plant_failure.is_none());
    assert!(
        r.samples
            .iter()
            .all(|s| !matches!(s.record.status, StepStatus::Fault(_))),
        "a step faulted (bound {bound})"
    );
    // Steps where the QP changed k^d: the barrier was in force.
    let constrained = r
        .samples
        .iter()
        .filter(|s| s.record.status == StepStatus::Constrained)
        .count();
    (RunTruth::measure(&sc, &r), constrained)
}

#[test]
fn bias_inside_the_bound_keeps_the_tool_outside_with_the_margin_only() {
    // The safety verdict's tolerance: ‖Δρ‖ ≥ D_s − 1 mm.
    let tolerance = 1e-3;
    let (without, _) = biased_egg(0.0);
    let closest = without.closest.expect("an obstacle").margin_m;
    assert!(
        without.first_intrusion.is_some() && closest < -tolerance,
        "the bias alone must break the unguarded barrier for the test to mean anything: closest {closest} m"
    );
    let (with, constrained) = biased_egg(0.3);
    let closest = with.closest.expect("an obstacle").margin_m;
    assert!(
        with.first_intrusion.is_none() && closest >= -tolerance,
        "with the margin: closest {closest} m"
    );
    // The barrier was active, not merely far away from the start.
    assert!(constrained > 100, "{constrained} constrained steps");
}
