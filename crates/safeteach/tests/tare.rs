//! The tare of the external-torque estimate (`Settings::tare_time`): the per-joint median of the
//! first `tare_time` of estimates is subtracted from then on if it lies within
//! `external_torque_error`, and rejected otherwise; a short impulse in the window does not move
//! it; the step allocates nothing, also in the step that ends the window.

mod common;

use allocation_counter::measure;
use common::*;
use safeteach::*;
use safeteach_dynamics::*;

/// The arm held at the start pose with a constant estimate `raw(k)`; `steps` steps. Returns each
/// step's record and the `J⁻ᵀ` of that step (to recompute `F̂_ext` from a torque).
fn run(
    settings: &Settings,
    steps: usize,
    raw: impl Fn(usize) -> JointVec<6>,
) -> Vec<(StepRecord, nalgebra::SMatrix<f64, 6, 6>)> {
    let mut c = Controller::new(model(), settings.clone(), &[egg([0.0, 0.3, 0.0])]).unwrap();
    (0..steps)
        .map(|k| {
            let input = StepInput {
                time: k as f64 * settings.dt,
                q: q0(),
                qd: JointVec::zeros(),
                external: ExternalEstimate::JointTorque(raw(k)),
                reference: hold_start(),
            };
            let rec = c.step(&input).record;
            let jinv = c.data().jacobian_inverse;
            (
                rec,
                nalgebra::SMatrix::<f64, 6, 6>::from_fn(|i, j| jinv[(i, j)]),
            )
        })
        .collect()
}

fn settings(tare_time: f64) -> Settings {
    Settings {
        external_torque_error: PerJoint::All(0.5),
        tare_time,
        ..Settings::default()
    }
}

/// `F̂_ext` of a joint-torque estimate `tau` as the controller forms it: `J⁻ᵀ τ`.
fn wrench(jinv: &nalgebra::SMatrix<f64, 6, 6>, tau: &JointVec<6>) -> Vec6 {
    jinv.tr_mul(tau)
}

/// Relative difference of two wrenches.
fn rel(a: &Vec6, b: &Vec6) -> f64 {
    (a - b).amax() / (1.0 + b.amax())
}

#[test]
fn a_bias_within_the_bound_is_tared_even_with_an_impulse_in_the_window() {
    let bias = JointVec::<6>::from_column_slice(&[0.3, -0.2, 0.25, -0.3, 0.1, -0.15]);
    // 100 ms of tare = 100 steps; an impulse of 4 Nm on every joint during 20 of them.
    let raw = |k: usize| {
        let impulse = if (40..60).contains(&k) { 4.0 } else { 0.0 };
        bias.add_scalar(impulse)
    };
    let recs = run(&settings(0.1), 300, raw);
    for (k, (rec, jinv)) in recs.iter().enumerate() {
        let flagged = rec.flags.contains(StepFlag::TareApplied);
        assert_eq!(flagged, k == 99, "step {k}: tare_applied {flagged}");
        assert!(!rec.flags.contains(StepFlag::TareRejected), "step {k}");
        // Up to the tare's end the raw estimate is used; from the step after, raw − bias
        // (the median of identical values is the bias itself). The same operations as the
        // controller's (J⁻ᵀ of the same torque), so to rounding of one subtraction.
        let used = if k < 99 { raw(k) } else { raw(k) - bias };
        let e = rel(&rec.fext_hat, &wrench(jinv, &used));
        assert!(e < 1e-12, "step {k}: F̂_ext off by {e:e}");
    }
    // After the window the tared estimate is zero (no force on the arm).
    assert!(
        recs[299].0.fext_hat.amax() < 1e-12,
        "{}",
        recs[299].0.fext_hat
    );
}

#[test]
fn an_offset_beyond_the_bound_is_rejected_and_nothing_is_subtracted() {
    // 0.8 Nm on joint 3 (someone leaning on the arm, or a bound that is too small).
    let raw = |_: usize| JointVec::<6>::from_column_slice(&[0.1, 0.0, 0.8, 0.0, 0.0, 0.0]);
    let recs = run(&settings(0.05), 120, raw);
    for (k, (rec, jinv)) in recs.iter().enumerate() {
        assert_eq!(
            rec.flags.contains(StepFlag::TareRejected),
            k == 49,
            "step {k}"
        );
        assert!(!rec.flags.contains(StepFlag::TareApplied), "step {k}");
        let e = rel(&rec.fext_hat, &wrench(jinv, &raw(k)));
        assert!(e < 1e-12, "step {k}: F̂_ext off by {e:e}");
    }
}

#[test]
fn without_a_tare_the_estimate_is_used_as_given() {
    let raw = |k: usize| JointVec::<6>::from_element(0.2 + 1e-3 * k as f64);
    for (k, (rec, jinv)) in run(&settings(0.0), 80, raw).iter().enumerate() {
        assert!(
            !rec.flags.contains(StepFlag::TareApplied)
                && !rec.flags.contains(StepFlag::TareRejected)
        );
        let e = rel(&rec.fext_hat, &wrench(jinv, &raw(k)));
        assert!(e < 1e-12, "step {k}: F̂_ext off by {e:e}");
    }
}

#[test]
fn the_tare_is_validated() {
    let bad = |s: Settings, field: &str| {
        let Err(e) = Controller::new(model(), s, &[]) else {
            panic!("accepted a tare that names {field}");
        };
        assert!(e.to_string().contains(field), "{e}");
    };
    bad(settings(-0.1), "tare_time");
    bad(settings(f64::NAN), "tare_time");
    bad(settings(10.0), "tare_time"); // 10 000 steps > MAX_TARE_STEPS
    bad(
        Settings {
            tare_time: 0.5,
            ..Settings::default()
        },
        "external_torque_error",
    );
}

#[test]
fn the_step_that_ends_the_tare_allocates_nothing() {
    let mut c = Controller::new(model(), settings(0.05), &[egg([0.0, 0.3, 0.0])]).unwrap();
    let input = |k: usize| StepInput {
        time: k as f64 * 1e-3,
        q: q0(),
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::from_element(0.1)),
        reference: hold_start(),
    };
    let probe = measure(|| {
        std::hint::black_box(vec![1u8; 8]);
    });
    assert_eq!(probe.count_total, 1, "counting allocator not installed");
    let mut applied = false;
    for k in 0..80 {
        let inp = input(k);
        let mut cmd = None;
        let counted = measure(|| {
            cmd = Some(c.step(&inp));
        });
        applied |= cmd.unwrap().record.flags.contains(StepFlag::TareApplied);
        assert_eq!(counted.count_total, 0, "step {k} allocated");
    }
    assert!(applied, "the tare did not end within the measured steps");
}
