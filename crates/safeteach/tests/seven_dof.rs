//! The 7-DoF controller (`Controller<7>`, the Panda with joint 7 free): the null-space posture
//! impedance against an independent computation of the dynamically consistent projection, its
//! tank booking, the egg experiment in closed loop (safe and passive), the elbow moved by the
//! operator while the tool holds, and a step that allocates nothing.

mod common;
use allocation_counter::measure;
use common::*;
use nalgebra::SMatrix;
use safeteach::*;
use safeteach_dynamics::*;

/// The Panda with all seven joints and the reflected rotor inertia of its joints, 0.1 kg m²
/// each (MuJoCo Menagerie's Panda carries the same armature). Without it the URDF's links
/// alone give joint 7 0.003 kg m², and the paper's rotational damping 2√10 N m s/rad acting
/// on it through the tool's z axis exceeds the 1 ms explicit-damping bound `D dt < 2 I`: the
/// arm at rest oscillates with a period of two steps (`docs/math.md`, "Seven joints").
fn model7() -> Model<7> {
    static MODEL: std::sync::OnceLock<Model<7>> = std::sync::OnceLock::new();
    MODEL
        .get_or_init(|| {
            panda::panda7()
                .expect("panda7")
                .with_armature(JointVec::<7>::repeat(0.1))
                .expect("armature")
        })
        .clone()
}

/// The paper's start pose with joint 7 at the angle the 6-DoF model locks it at (−π/2): the
/// tool starts where the paper's does.
fn q0_7() -> JointVec<7> {
    let q = q0();
    JointVec::<7>::from_fn(|i, _| {
        if i < 6 {
            q[i]
        } else {
            -std::f64::consts::FRAC_PI_2
        }
    })
}

fn hold(m: &Model<7>, q: &JointVec<7>) -> Reference {
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, q);
    Reference {
        position: d.o_t_ee.translation.vector,
        orientation: nalgebra::UnitQuaternion::from_rotation_matrix(&d.o_t_ee.rotation),
        twist: Vec6::zeros(),
    }
}

fn nullspace(stiffness: f64, damping: f64, posture: &JointVec<7>) -> NullspaceSettings {
    NullspaceSettings {
        stiffness,
        damping: Some(damping),
        posture: Some(posture.iter().copied().collect()),
        ..NullspaceSettings::default()
    }
}

/// The tool starts where the 6-DoF model's does: the 7-DoF model with joint 7 at −π/2 is the
/// paper's arm.
#[test]
fn the_seven_joint_start_is_the_papers() {
    let (p6, r6) = tool_pose(&model(), &q0());
    let r = hold(&model7(), &q0_7());
    assert!((r.position - p6).norm() < 1e-12);
    assert!(r.orientation.angle_to(&r6) < 1e-12);
}

/// `τ_ns = (I − Jᵀ J̄ᵀ)(K_ns (q_ns − q) − D_ns q̇)`: the difference of two commands that differ
/// only in the null-space gains equals this torque with `J̄ = M⁻¹ Jᵀ (J M⁻¹ Jᵀ)⁻¹` from
/// nalgebra's general inverses; it changes the joint accelerations (ABA) but not the tool's;
/// the record books its power `q̇ᵀτ_ns`.
#[test]
fn the_nullspace_torque_is_dynamically_consistent() {
    let m = model7();
    let mut g = Gen(7);
    let mut checked = 0;
    for _ in 0..40 {
        let q = q0_7() + JointVec::<7>::from_fn(|_, _| 0.3 * g.next());
        let qd = JointVec::<7>::from_fn(|_, _| 0.2 * g.next());
        let posture = q + JointVec::<7>::from_fn(|_, _| 0.1 * g.next());
        let tau_ext = JointVec::<7>::from_fn(|_, _| 2.0 * g.next());
        let (k, dmp) = (10.0, 1.0);
        let mut on = Controller::new(
            m.clone(),
            Settings {
                nullspace: nullspace(k, dmp, &posture),
                ..Settings::default()
            },
            &[],
        )
        .unwrap();
        let mut off = Controller::new(
            m.clone(),
            Settings {
                nullspace: nullspace(0.0, 0.0, &posture),
                ..Settings::default()
            },
            &[],
        )
        .unwrap();
        let input = StepInput {
            time: 0.0,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference: hold(&m, &q),
        };
        let (a, b) = (on.step(&input), off.step(&input));
        if a.record.flags.contains(StepFlag::JointLimitActive)
            || b.record.flags.contains(StepFlag::JointLimitActive)
            || a.record.jacobian_condition > 1e3
        {
            continue; // the limits’ projection would differ between the two
        }
        assert_eq!(a.record.status, StepStatus::Nominal);
        // The independent projection.
        let mut d = Data::new(&m);
        compute_control_terms(&m, &mut d, &q, &qd);
        let minv = d.mass.try_inverse().unwrap();
        let j = d.jacobian;
        let lambda = (j * minv * j.transpose()).try_inverse().unwrap();
        let jbar = minv * j.transpose() * lambda;
        let proj = SMatrix::<f64, 7, 7>::identity() - j.transpose() * jbar.transpose();
        let tau_ns = proj * ((posture - q) * k - qd * dmp);
        let diff = a.tau - b.tau;
        // Two routes (Cholesky solves against general inverses) through M⁻¹ (cond ≲ 1e4):
        // agreement to ~1e-16 · 1e4 relative to |τ_0| ≲ 20 Nm.
        assert!((diff - tau_ns).amax() < 1e-9, "τ_ns {diff:?} vs {tau_ns:?}");
        let recorded = JointVec::<7>::from_fn(|i, _| a.record.tau_nullspace[i]);
        assert!((recorded - tau_ns).amax() < 1e-9);
        // The tool's acceleration is the same with and without it; the joints' is not.
        let acc = |tau: &JointVec<7>, d: &mut Data<7>| {
            let qdd = forward_dynamics(&m, d, &q, &qd, &(tau + tau_ext)).unwrap();
            forward_kinematics_velocity(&m, d, &q, &qd);
            tool_jacobian(&m, d);
            tool_jacobian_dot_qd(&m, d);
            (d.jacobian * qdd + d.jdot_qd, qdd)
        };
        let (xa, qa) = acc(&a.tau, &mut d);
        let (xb, qb) = acc(&b.tau, &mut d);
        // ABA's rounding, ~1e-16 · cond(M) · |q̈| with |q̈| ≲ 100 rad/s².
        assert!((xa - xb).amax() < 1e-9, "tool acceleration {xa} vs {xb}");
        if tau_ns.amax() > 0.1 {
            assert!((qa - qb).amax() > 1e-3, "τ_ns did not move the joints");
        }
        assert_eq!(a.record.nullspace_scale, 1.0);
        let p_ns = qd.dot(&tau_ns);
        assert!((a.record.p_nullspace - p_ns).abs() < 1e-9);
        assert_eq!(b.record.p_nullspace, 0.0);
        checked += 1;
    }
    assert!(checked >= 30, "only {checked} states checked");
}

/// Six joints have no null space: the record's null-space torque and power are 0, and a
/// posture of the wrong length is refused naming the field.
#[test]
fn six_joints_have_no_nullspace_and_the_posture_length_is_checked() {
    let mut c = Controller::new(model(), Settings::default(), &[]).unwrap();
    let cmd = c.step(&StepInput {
        time: 0.0,
        q: q0(),
        qd: JointVec::<6>::from_fn(|i, _| 0.1 * i as f64),
        external: ExternalEstimate::JointTorque(JointVec::<6>::zeros()),
        reference: hold_start(),
    });
    assert_eq!(cmd.record.tau_nullspace, [0.0; MAX_JOINTS]);
    assert_eq!(cmd.record.p_nullspace, 0.0);
    let bad = Settings {
        nullspace: nullspace(10.0, 1.0, &q0_7()),
        ..Settings::default()
    };
    let e = Controller::new(model(), bad, &[]).unwrap_err().to_string();
    assert!(
        e.contains("nullspace.posture") && e.contains("7 values"),
        "{e}"
    );
}

/// The paper's experiment on the arm with all seven joints: the operator pushes the tool toward
/// the egg with 60 N for 3 s (250 N/m alone would let it 24 cm far, past `D_s` 18 cm away). The barrier holds the tool outside `D_s`, no step faults, and
/// the tank never hits its bound (passive) although the null-space impedance books its power.
#[test]
fn the_egg_experiment_on_seven_joints_is_safe_and_passive() {
    let m = model7();
    let egg = egg([-0.1, 0.2, 0.05]);
    let c = center(&egg);
    let mut ctrl = Controller::new(m.clone(), Settings::default(), &[egg]).unwrap();
    let start = hold(&m, &q0_7());
    let mut min_margin = f64::INFINITY;
    let mut nullspace_power = 0.0;
    let mut constrained = 0;
    let (q, _) = closed_loop(
        &mut ctrl,
        q0_7(),
        3000,
        |_| start,
        |_, rho, _| (c - rho).normalize() * 60.0,
        |_, _| {},
        |k, cmd, _| {
            let r = &cmd.record;
            assert!(
                !matches!(r.status, StepStatus::Fault(_)),
                "fault at step {k}"
            );
            assert!(!r.flags.contains(StepFlag::TankLimit), "tank limit at {k}");
            min_margin = min_margin.min(r.min_margin());
            constrained += usize::from(r.row_active[0]);
            nullspace_power += r.p_nullspace.abs();
        },
    );
    // The discrete-time barrier holds the sampled margin to within what one 1 ms step at
    // ≤ 0.1 m/s can overshoot: a few µm.
    assert!(min_margin > -1e-5, "intrusion {min_margin}");
    // The push brought the tool close and the barrier row acted (the braking barrier slows
    // the approach as γ h³: within 3 s the tool is ~1 cm from D_s).
    assert!(min_margin < 0.02, "never near the egg: {min_margin}");
    assert!(
        constrained > 100,
        "the barrier acted in {constrained} steps only"
    );
    assert!(
        nullspace_power > 0.0,
        "the null-space impedance never acted"
    );
    assert!(q.iter().all(|x| x.is_finite()));
}

/// A push on the elbow, the null-space part of 5 Nm about joint 3, moves the elbow while the
/// tool holds its pose; after the push ends the posture impedance brings the elbow back. The
/// wrist's joint rows may act (the light wrist would otherwise accelerate beyond its velocity
/// barrier): the status may be `Constrained`, never a fault, and the tank holds.
#[test]
fn the_operator_moves_the_elbow_and_the_posture_returns() {
    let m = model7();
    let mut ctrl = Controller::new(m.clone(), Settings::default(), &[]).unwrap();
    let start = hold(&m, &q0_7());
    let mut d = Data::new(&m);
    let mut peak = 0.0f64;
    let mut tool_dev = 0.0f64;
    let dt = ctrl.settings().dt;
    let (mut q, mut qd) = (q0_7(), JointVec::<7>::zeros());
    for k in 0..5000 {
        let t = k as f64 * dt;
        compute_control_terms(&m, &mut d, &q, &qd);
        // Its null-space part: what the tool's impedance does not resist.
        let push = if t < 1.0 {
            d.nullspace * JointVec::<7>::from_fn(|i, _| if i == 2 { 5.0 } else { 0.0 })
        } else {
            JointVec::<7>::zeros()
        };
        let cmd = ctrl.step(&StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(push),
            reference: start,
        });
        let r = &cmd.record;
        assert!(!matches!(r.status, StepStatus::Fault(_)), "fault at {t}");
        assert!(!r.flags.contains(StepFlag::TankLimit), "tank limit at {t}");
        rk4(&m, &mut d, &mut q, &mut qd, &(cmd.tau + push), dt, 4);
        forward_kinematics(&m, &mut d, &q);
        tool_dev = tool_dev.max((d.o_t_ee.translation.vector - start.position).norm());
        peak = peak.max((q - q0_7()).norm());
    }
    assert!(peak > 0.05, "the elbow did not move: {peak} rad");
    // The tool's impedance sees the null-space motion only through the coupling that the
    // linearisation leaves (second order in the joint motion): a few mm.
    assert!(tool_dev < 5e-3, "the tool moved {tool_dev} m");
    assert!(
        (q - q0_7()).norm() < 0.1 * peak,
        "posture did not return: {} rad after a peak of {peak}",
        (q - q0_7()).norm()
    );
}

/// The 7-DoF step with the egg near, the limits and the robust margin allocates nothing.
#[test]
fn the_seven_joint_step_allocates_nothing() {
    let probe = measure(|| {
        std::hint::black_box(vec![1u8; 8]);
    });
    assert_eq!(probe.count_total, 1, "counting allocator not installed");
    let m = model7();
    let settings = Settings {
        external_torque_error: PerJoint::All(0.5),
        ..Settings::default()
    };
    let mut ctrl = Controller::new(m.clone(), settings, &[egg([0.0, 0.06, 0.0])]).unwrap();
    let reference = hold(&m, &q0_7());
    let mut q = q0_7();
    for k in 0..50 {
        q[2] += 1e-3;
        let input = StepInput {
            time: k as f64 * 1e-3,
            q,
            qd: JointVec::<7>::from_fn(|i, _| 0.1 * (i as f64 - 3.0)),
            external: ExternalEstimate::Wrench(Vec6::new(0.0, 40.0, 0.0, 0.0, 0.0, 0.0)),
            reference,
        };
        let counts = measure(|| {
            std::hint::black_box(ctrl.step(&input));
        });
        assert_eq!(counts.count_total, 0, "step {k} allocated");
    }
}
