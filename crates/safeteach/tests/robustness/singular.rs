//! Singular and near-singular Jacobians.

use super::helpers::*;

/// One state sweep `q(t) = q_a + (q_b − q_a) t/T` (q̇ consistent) through a singularity of
/// panda6: every command safe, the status and flags follow the condition number of J, and the
/// status is normal again once past it.
fn sweep_through(name: &str, qa: JointVec<6>, qb: JointVec<6>, exact: Option<JointVec<6>>) {
    let s = Settings::default();
    let (damped_above, flag_above) = (
        s.max_jacobian_condition,
        s.max_jacobian_condition.min(1e4) * 0.1,
    );
    let mut ctrl = Controller::new(model(), s, &[egg([0.0, 0.1, 0.0])]).unwrap();
    let steps = 1000;
    let qd = (qb - qa) / (steps as f64 * DT);
    let (mut damped, mut ill, mut worst) = (0, 0, 0.0f64);
    let mut inputs: Vec<JointVec<6>> = (0..=steps)
        .map(|k| qa + (qb - qa) * (k as f64 / steps as f64))
        .collect();
    if let Some(q) = exact {
        inputs.insert(steps / 2, q);
    }
    for (k, q) in inputs.iter().enumerate() {
        let inp = StepInput {
            time: k as f64 * DT,
            q: *q,
            qd,
            external: ExternalEstimate::JointTorque(JointVec::repeat(0.5)),
            reference: hold_start(),
        };
        let cmd = ctrl.step(&inp);
        let what = format!("{name}: step {k}, q = {:?}", q.as_slice());
        check_command(&ctrl, &cmd, &what);
        let r = &cmd.record;
        let cond = ctrl.data().jacobian_condition;
        worst = worst.max(cond);
        if cond > damped_above {
            // Beyond max_jacobian_condition: the damped inverse, the rows kept, no fault.
            assert!(
                !is_fault(r.status),
                "{what}: {} at cond {cond:e}",
                r.status.as_str()
            );
            assert!(
                r.flags.contains(StepFlag::SingularJacobian),
                "{what}: cond {cond:e}"
            );
            assert!(r.h[0].is_finite() && r.kd.iter().all(|x| x.is_finite()));
            damped += 1;
        } else {
            assert!(
                !is_fault(r.status),
                "{what}: {} at cond {cond:e}",
                r.status.as_str()
            );
            assert_eq!(
                r.flags.contains(StepFlag::IllConditioned),
                cond > flag_above,
                "{what}: cond {cond:e}, flags {}",
                r.flags
            );
            if cond > flag_above {
                ill += 1;
            }
            assert!(r.h[0].is_finite() && r.kd.iter().all(|x| x.is_finite()));
        }
    }
    println!("{name}: max cond {worst:.2e}, {damped} damped steps, {ill} ill-conditioned steps");
    assert!(
        damped > 0 && ill > 0,
        "{name}: the sweep missed the singularity"
    );
    // Past the singularity: normal again, and back at the start pose too.
    let back = ctrl.step(&StepInput {
        time: (inputs.len() + 1) as f64 * DT,
        q: q0(),
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: hold_start(),
    });
    assert!(!is_fault(back.record.status), "{name}: no recovery");
}

/// panda6's singularities within its joint limits (cond(J) found by sweeping each joint from
/// the start pose): q2 = 0 (joints 1 and 3 aligned: rank 5, cond = ∞ exactly at 0), q5 = ±π/2
/// (the wrist, cond 6·10⁸: with joint 7 locked, joint 6's axis then lines up with joint 4's
/// offset) and q4 ≈ −0.468 (the elbow stretched to where the wrist centre lines up with the
/// shoulder, cond 3.4·10⁴). q5 = 0 is *not* singular for panda6 (cond 15).
#[test]
fn state_sweeps_through_the_singularities_damp_or_flag_and_recover() {
    let q = q0();
    let with = |i: usize, v: f64| {
        let mut x = q;
        x[i] = v;
        x
    };
    sweep_through(
        "q2 through 0 (joints 1 and 3 aligned)",
        with(1, -0.3),
        with(1, 0.3),
        Some(with(1, 0.0)),
    );
    sweep_through(
        "q5 through π/2 (wrist)",
        with(4, std::f64::consts::FRAC_PI_2 - 0.3),
        with(4, std::f64::consts::FRAC_PI_2 + 0.3),
        Some(with(4, std::f64::consts::FRAC_PI_2)),
    );
    sweep_through(
        "q4 through −0.468 (stretched elbow)",
        with(3, -0.9),
        with(3, -0.2),
        None,
    );
    // q5 = 0 is regular on panda6.
    let mut ctrl = Controller::new(model(), Settings::default(), &[]).unwrap();
    let mut x = q;
    x[4] = 0.0;
    let c = ctrl.step(&StepInput {
        time: 0.0,
        q: x,
        qd: JointVec::zeros(),
        external: ExternalEstimate::JointTorque(JointVec::zeros()),
        reference: hold_start(),
    });
    assert!(!is_fault(c.record.status) && !c.record.flags.contains(StepFlag::IllConditioned));
}

/// Closed loop: the reference is driven 0.8 m up, out of reach, over 2 s; the impedance
/// stretches the arm into the elbow singularity: ill-conditioned, then beyond
/// `max_jacobian_condition`, where the damped inverse keeps the filter on: no step faults, every
/// command is safe; when the reference comes back (4–6 s) the arm follows it out of the
/// singularity by itself, and after an operator's pull (7–9 s) it holds the start again.
#[test]
fn closed_loop_into_the_stretched_arm_singularity_keeps_the_filter_and_comes_back() {
    let m = model();
    let (p0, r0) = tool_pose(&m, &q0());
    let mut ctrl = Controller::new(m, Settings::default(), &[]).unwrap();
    let up = Vector3::new(0.0, 0.0, 0.8);
    let reference = move |t: f64| {
        let s = if t < 2.0 {
            t / 2.0
        } else if t < 4.0 {
            1.0
        } else if t < 6.0 {
            (6.0 - t) / 2.0
        } else {
            0.0
        };
        Reference {
            position: p0 + up * s,
            orientation: r0,
            twist: Vec6::zeros(),
        }
    };
    let hand = move |t: f64, rho: &Vector3<f64>, v: &Vector3<f64>| {
        if (7.0..9.0).contains(&t) {
            let f = (p0 - rho) * 150.0 - v * 30.0;
            f * (40.0 / f.norm().max(40.0))
        } else {
            Vector3::zeros()
        }
    };
    let (mut first_ill, mut worst_cond) = (None, 0.0f64);
    let mut statuses = Vec::new();
    let mut last = None;
    closed_loop(
        &mut ctrl,
        q0(),
        12000,
        reference,
        hand,
        |_, _| {},
        |k, cmd, ctrl| {
            check_command(ctrl, cmd, &format!("step {k}"));
            let r = &cmd.record;
            if r.flags.contains(StepFlag::IllConditioned) && first_ill.is_none() {
                first_ill = Some(k);
            }
            worst_cond = worst_cond.max(r.jacobian_condition);
            statuses.push(r.status);
            last = Some(*r);
        },
    );
    let ill = first_ill.expect("never ill-conditioned");
    println!("ill-conditioned from step {ill}, worst condition {worst_cond:e}");
    assert!(statuses.iter().all(|s| !is_fault(*s)), "a step faulted");
    // It went beyond max_jacobian_condition (the damped inverse) and came back by itself: at the
    // start again at the end (the impedance's steady state; 1 cm is far above its residual).
    assert!(
        worst_cond > Settings::default().max_jacobian_condition,
        "worst condition {worst_cond:e}"
    );
    let last = last.unwrap();
    let err = (last.rho - p0).norm();
    println!("tool {err:e} m from the start at the end");
    assert!(err < 0.01, "tool {err} m from the start at the end");
}

// ---------------------------------------------------------------------------------------------
