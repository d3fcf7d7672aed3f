//! The step allocates nothing, and no input — NaN, ±∞, huge values in any field, a
//! configuration far outside the limits, a singular Jacobian — makes it panic or return a
//! non-finite command: it returns the documented safe command with a `Fault` status.
//!
//! The counting allocator is `allocation-counter`'s (per-thread counts; the workspace forbids
//! `unsafe`, which a hand-written `GlobalAlloc` needs).

mod common;
use allocation_counter::measure;
use common::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use safeteach::*;
use safeteach_dynamics::*;

fn input(t: f64, q: JointVec<6>, qd: JointVec<6>, tau: JointVec<6>) -> StepInput<6> {
    StepInput {
        time: t,
        q,
        qd,
        external: ExternalEstimate::JointTorque(tau),
        reference: hold_start(),
    }
}

#[test]
fn the_step_allocates_nothing() {
    let probe = measure(|| {
        std::hint::black_box(vec![1u8; 8]);
    });
    assert_eq!(probe.count_total, 1, "counting allocator not installed");
    // Every form, without and with the robust margin of the external-torque estimate.
    let cases = DynamicsForm::ALL
        .into_iter()
        .flat_map(|f| [(f, 0.0), (f, 0.5)]);
    for (form, delta) in cases {
        let settings = Settings {
            form,
            external_torque_error: PerJoint::All(delta),
            tank: TankSettings {
                initial_energy: 0.2,
                upper_bound: 0.5,
                lower_bound: 0.1,
            },
            ..Settings::default()
        };
        // Two spheres and one obstacle of every other shape near the start.
        let (p, _) = tool_pose(&model(), &q0());
        let at = |o: [f64; 3]| -> [f64; 3] { (p + nalgebra::Vector3::from(o)).into() };
        let obstacles = [
            egg([0.0, 0.06, 0.0]),
            egg([0.0, -0.3, 0.0]),
            Obstacle::Plane(Plane {
                point: at([0.0, 0.0, -0.1]),
                normal: [0.0, 0.0, 1.0],
            }),
            Obstacle::Capsule(Capsule {
                a: at([0.1, -0.1, -0.2]),
                b: at([0.1, -0.1, 0.2]),
                radius: 0.03,
            }),
            Obstacle::Cuboid(Cuboid {
                center: at([-0.15, 0.0, 0.0]),
                half_extents: [0.05, 0.05, 0.05],
                rotation: [0.1, 0.2, 0.3],
            }),
        ];
        let mut ctrl = Controller::new(model(), settings, &obstacles).unwrap();
        let mut g = Gen(3);
        let mut statuses = std::collections::HashSet::new();
        let mut inputs = Vec::new();
        for k in 0..400 {
            let q = q0() + g.vec6(0.2);
            let qd = g.vec6(1.0);
            let tau = g.vec6(20.0);
            inputs.push(input(k as f64 * 1e-3, q, qd, tau));
        }
        inputs.push(input(
            0.5,
            JointVec::repeat(f64::NAN),
            JointVec::zeros(),
            JointVec::zeros(),
        ));
        inputs.push(input(
            0.501,
            JointVec::zeros(),
            JointVec::zeros(),
            JointVec::zeros(),
        )); // singular J
        inputs.push(input(
            0.502,
            q0() * 10.0,
            JointVec::zeros(),
            JointVec::zeros(),
        ));
        // The first obstacle moves (`set_obstacle`, inside the measured region).
        let moving = egg([0.0, 0.06, 0.0]);
        for inp in &inputs {
            let mut cmd = None;
            let info = measure(|| {
                ctrl.set_obstacle(0, moving, [0.0, -0.05, 0.01]).unwrap();
                cmd = Some(ctrl.step(inp));
            });
            assert_eq!(
                info.count_total, 0,
                "{form:?}, δ = {delta}: the step allocated at t = {}",
                inp.time
            );
            statuses.insert(cmd.unwrap().record.status.as_str());
        }
        // The inputs jump between unrelated states from step to step, so the torque-rate rows
        // are active on every step after the first: constrained steps (with every kind of row
        // built) and faults, no nominal one.
        assert!(
            statuses.contains("constrained") && statuses.iter().any(|s| s.starts_with("fault")),
            "{statuses:?}"
        );
    }
}

/// The step benchmark's case with every limit row (`benches/step.rs`, `step/panda6/all_limits`
/// and `all_limits_rate`; `common::all_limits_case`) allocates nothing: the steady input
/// (obstacle and joint rows active, rate rows present) and the alternating one (rate rows
/// binding, safety rows relaxed by the bisection of `qp/priority.rs` every other step).
#[test]
fn the_all_limits_step_allocates_nothing() {
    let probe = measure(|| {
        std::hint::black_box(vec![1u8; 8]);
    });
    assert_eq!(probe.count_total, 1, "counting allocator not installed");
    for alternate in [false, true] {
        let (mut ctrl, steady, jump) = all_limits_case();
        let (mut binding, mut relaxed) = (0, 0);
        for k in 1..=200 {
            let mut inp = if alternate && k % 2 == 1 {
                jump
            } else {
                steady
            };
            inp.time = k as f64 * 1e-3;
            let mut cmd = None;
            let info = measure(|| {
                cmd = Some(ctrl.step(&inp));
            });
            assert_eq!(
                info.count_total, 0,
                "alternate {alternate}: step {k} allocated"
            );
            let r = cmd.unwrap().record;
            // 2 rows per joint for effort ∩ rate, the egg, 2 per joint for position ∩ velocity.
            assert_eq!(r.qp.rows, 4 * 6 + 1);
            // The egg's row and a joint row at work: active, or violated by a relaxed command.
            let joint = r.joint_rows_active > 0 || r.flags.contains(StepFlag::JointLimitRelaxed);
            assert!(r.row_active[0] && joint, "step {k}: {}", r.flags);
            binding += r.flags.contains(StepFlag::TorqueLimitActive) as usize;
            relaxed += r.flags.contains(StepFlag::QpInfeasible) as usize;
        }
        if alternate {
            assert!(
                binding == 200 && relaxed > 0,
                "{binding} binding, {relaxed} relaxed"
            );
        }
    }
}

fn poison(kind: u8) -> f64 {
    match kind % 5 {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => 1e300,
        _ => -1e300,
    }
}

proptest! {
    #![proptest_config(Config { cases: 256, rng_seed: RngSeed::Fixed(0xbad_1dea), failure_persistence: None, ..Config::default() })]
    /// One poisoned value in any field of the input: finite torque within the effort limits,
    /// a Fault status exactly when the joint state is poisoned.
    #[test]
    fn poisoned_input_gives_a_finite_command(field in 0usize..26, kind in 0u8..5, seed in 0u64..1000) {
        let mut ctrl = Controller::new(model(), Settings::default(), &[egg([0.0, 0.1, 0.0])]).unwrap();
        let mut g = Gen(seed);
        let mut inp = input(0.0, q0() + g.vec6(0.1), g.vec6(0.5), g.vec6(5.0));
        let v = poison(kind);
        match field {
            0..=5 => inp.q[field] = v,
            6..=11 => inp.qd[field - 6] = v,
            12..=17 => if let ExternalEstimate::JointTorque(t) = &mut inp.external { t[field - 12] = v },
            18..=20 => inp.reference.position[field - 18] = v,
            21..=23 => inp.reference.twist[field - 21] = v,
            24 => inp.time = v,
            _ => inp.reference.orientation = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(v, 0.0, 0.0, 0.0)),
        }
        let cmd = ctrl.step(&inp);
        prop_assert!(cmd.tau.iter().all(|x| x.is_finite()), "τ = {:?}", cmd.tau);
        prop_assert!(cmd.tau_without_gravity.iter().all(|x| x.is_finite()));
        let eff = ctrl.model().limits().effort;
        // The first step has no rate rows: the command is within the effort limits, fault or not.
        prop_assert!((0..6).all(|i| cmd.tau[i].abs() <= eff[i]), "command beyond effort limits: {:?}", cmd.tau);
        // Only the joint state can fault (every poison value is non-finite or beyond any arm's);
        // a poisoned estimate, reference or time is held, clamped or flagged.
        prop_assert_eq!(matches!(cmd.record.status, StepStatus::Fault(_)), field < 12, "status {:?}", cmd.record.status);
    }
}

#[test]
fn settings_errors_name_the_field_and_value() {
    let cases: Vec<(Settings, &str)> = vec![
        (
            Settings {
                gamma: 0.0,
                ..Default::default()
            },
            "gamma",
        ),
        (
            Settings {
                z: 2,
                ..Default::default()
            },
            "`z` = 2",
        ),
        (
            Settings {
                a_br: -1.0,
                ..Default::default()
            },
            "a_br",
        ),
        (
            Settings {
                dt: 0.0,
                ..Default::default()
            },
            "dt",
        ),
        (
            Settings {
                stiffness: [250.0, 250.0, -1.0, 10.0, 10.0, 10.0],
                ..Default::default()
            },
            "stiffness",
        ),
        (
            Settings {
                damping: [f64::NAN; 6],
                ..Default::default()
            },
            "damping",
        ),
        (
            Settings {
                tank: TankSettings {
                    initial_energy: 1.0,
                    upper_bound: 0.5,
                    lower_bound: 0.6,
                },
                ..Default::default()
            },
            "tank.lower_bound",
        ),
        (
            Settings {
                tank: TankSettings {
                    initial_energy: 0.01,
                    upper_bound: 5.0,
                    lower_bound: 0.1,
                },
                ..Default::default()
            },
            "tank.initial_energy",
        ),
        (
            Settings {
                alpha_fraction: 1.0,
                ..Default::default()
            },
            "alpha_fraction",
        ),
    ];
    for (s, needle) in cases {
        let e = s.validate().expect_err(needle).to_string();
        assert!(e.contains(needle), "`{e}` does not name {needle}");
    }
    assert!(Settings::default().validate().is_ok());
    let bad = Obstacle::Sphere(Sphere {
        center: [0.0, f64::NAN, 0.0],
        safety_distance: 0.05,
    });
    let e = Controller::new(model(), Settings::default(), &[bad])
        .unwrap_err()
        .to_string();
    assert!(e.contains("obstacle 0") && e.contains("center"), "{e}");
}

/// `beyond_strength` is set exactly when holding the arm against the estimate would take more
/// than the effort limits, `|G_j − τ̂_ext,j| > τ_max,j` on some joint (`G` recomputed here with
/// `safeteach_dynamics::gravity`): an estimate that leaves `G − τ̂_ext` at `(1 ± 10⁻³) τ_max,j`
/// on one joint, either sign, for every joint, flags the step only beyond the limit (the 10⁻³
/// is far above the rounding of `G`, ~10⁻¹⁴ Nm). The step stays a controlled one.
#[test]
fn beyond_strength_flags_an_estimate_that_the_effort_limits_cannot_hold() {
    let m = model();
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &q0());
    gravity(&m, &mut d);
    let eff = m.limits().effort;
    for j in 0..6 {
        for sign in [1.0, -1.0] {
            for (factor, expected) in [(1.0 - 1e-3, false), (1.0 + 1e-3, true)] {
                let mut c = Controller::new(m.clone(), Settings::default(), &[]).unwrap();
                let mut tau = d.gravity;
                tau[j] -= sign * factor * eff[j];
                let out = c.step(&input(0.0, q0(), JointVec::zeros(), tau));
                assert_eq!(
                    out.record.flags.contains(StepFlag::BeyondStrength),
                    expected,
                    "joint {}, G − τ̂ = {:+} τ_max",
                    j + 1,
                    sign * factor
                );
                assert!(!matches!(out.record.status, StepStatus::Fault(_)));
            }
        }
    }
}
