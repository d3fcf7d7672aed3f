//! The 1 ms step on the paper's 6-DoF Panda, exact form, one obstacle, and its stages.
//! Groups: `step/panda6/{free,constrained}` (the whole `Controller::step`, default settings:
//! every limit row built, none of them binding), `step/panda6/all_limits` (one obstacle and the
//! position, velocity, torque and rate rows of every joint, with the obstacle and a joint's
//! position row active; `tests/common`'s `all_limits_case`), `step/panda6/all_limits_rate`
//! (the same with the estimate alternating by 20 N, so that the torque-rate rows bind and the
//! safety rows are relaxed every other step), then the stages of a constrained step:
//! `stage/dynamics` (`compute_control_terms`), `stage/barrier` (`sphere_row`), `stage/qp`
//! (1 row), `stage/variation` (ΔK, α, tank prediction). `step/panda6/four_shapes`: a sphere
//! (active), a plane, a capsule and a box, one row each. `step/panda7/four_by_four`: seven
//! joints, the same four shapes against four bodies (the tool, the elbow, the wrist and the
//! hand of the recommended set), 16 barrier rows and every limit row (44 in all).
//!
//! Every case steps once before it is timed, so the torque-rate rows (which need a previous
//! command) are in every timed step. With `SAFETEACH_BENCH_BATCHES=1` the same bodies are
//! timed in short batches instead of by criterion (`safeteach-dynamics/benches/batches`).

#![allow(missing_docs)] // criterion's macros generate undocumented items

#[path = "../../safeteach-dynamics/benches/batches/mod.rs"]
mod batches;
#[path = "../tests/common/mod.rs"]
mod common;

use batches::{batches_mode, run};
use common::{all_limits_case, elbow_wrist_hand, four_shapes, hold, model7, q0_7};
use criterion::Criterion;
use nalgebra::{UnitQuaternion, Vector3};
use safeteach::barrier::sphere::sphere_row;
use safeteach::barrier::BarrierState;
use safeteach::internal::{
    choose_alpha, dissipated_power, stiffness_power, stiffness_variation, Tank,
};
use safeteach::qp::QpWorkspace;
use safeteach::*;
use safeteach_dynamics::*;
use std::hint::black_box;

fn setup() -> (Model<6>, JointVec<6>, Reference, Vector3<f64>) {
    use std::f64::consts::PI;
    let m = panda::panda6().unwrap();
    let q = JointVec::<6>::new(0.0, -PI / 4.0, 0.0, -3.0 * PI / 4.0, 0.0, PI / 2.0);
    let mut d = Data::new(&m);
    forward_kinematics(&m, &mut d, &q);
    let p = d.o_t_ee.translation.vector;
    let r = Reference {
        position: p,
        orientation: UnitQuaternion::from_rotation_matrix(&d.o_t_ee.rotation),
        twist: Vec6::zeros(),
    };
    (m, q, r, p)
}

fn bench(c: &mut Criterion) {
    let (m, q, reference, p) = setup();
    let qd = JointVec::<6>::new(0.1, -0.2, 0.15, 0.3, -0.1, 0.2);
    let far = Obstacle::Sphere(Sphere {
        center: (p + Vector3::new(0.0, 0.5, 0.0)).into(),
        safety_distance: 0.05,
    });
    let near = Obstacle::Sphere(Sphere {
        center: (p + Vector3::new(0.0, 0.07, 0.0)).into(),
        safety_distance: 0.05,
    });
    // A push toward the near obstacle, as F̂_ext, makes the constraint active.
    let push = ExternalEstimate::Wrench(Vec6::new(0.0, 60.0, 0.0, 0.0, 0.0, 0.0));
    let none = ExternalEstimate::Wrench(Vec6::zeros());
    // The free case moves at a tenth of the speed: at `qd` itself the impedance's rotational
    // damping accelerates the light last joint by ~160 rad/s², beyond its velocity barrier's
    // bound γ_v (v_max + q̇) ≈ 28 rad/s², whose row would then be active.
    let cases = [("free", far, none, 0.1), ("constrained", near, push, 1.0)];
    for (name, obstacle, external, speed) in cases {
        let mut ctrl = Controller::new(m.clone(), Settings::default(), &[obstacle]).unwrap();
        let input = StepInput {
            time: 0.0,
            q,
            qd: qd * speed,
            external,
            reference,
        };
        let status = ctrl.step(&input).record.status;
        assert_eq!(
            status == StepStatus::Constrained,
            name == "constrained",
            "{name}: {status:?}"
        );
        let mut t = 0.0;
        run(c, "step/panda6", name, || {
            t += 1e-3;
            let mut inp = input;
            inp.time = t;
            black_box(ctrl.step(black_box(&inp)))
        });
    }
    // Four obstacles, one of each shape, around the tool: the pushed-toward sphere (active), a
    // table below, a pole beside and a box in front (rows built, inactive).
    let shapes = four_shapes(&p);
    let mut ctrl = Controller::new(m.clone(), Settings::default(), &shapes).unwrap();
    let input = StepInput {
        time: 0.0,
        q,
        qd,
        external: push,
        reference,
    };
    let r = ctrl.step(&input).record;
    assert_eq!(r.status, StepStatus::Constrained, "four_shapes");
    assert_eq!(r.obstacles, 4);
    let mut t = 0.0;
    run(c, "step/panda6", "four_shapes", || {
        t += 1e-3;
        let mut inp = input;
        inp.time = t;
        black_box(ctrl.step(black_box(&inp)))
    });
    // Seven joints, the four shapes × four bodies (the tool and three protected spheres) and
    // every limit row.
    let m7 = model7();
    let q7 = q0_7();
    let mut ctrl7 = Controller::new(m7.clone(), Settings::default(), &shapes)
        .unwrap()
        .protect(&elbow_wrist_hand())
        .unwrap();
    let input7 = StepInput {
        time: 0.0,
        q: q7,
        qd: JointVec::<7>::from_fn(|i, _| if i < 6 { qd[i] } else { 0.1 }),
        external: ExternalEstimate::Wrench(Vec6::new(0.0, 60.0, 0.0, 0.0, 0.0, 0.0)),
        reference: hold(&m7, &q7),
    };
    let r = ctrl7.step(&input7).record;
    assert_eq!(
        r.status,
        StepStatus::Constrained,
        "four_by_four: {}",
        r.flags
    );
    assert_eq!(r.qp.rows, 4 * 7 + 16, "four_by_four");
    let mut t = 0.0;
    run(c, "step/panda7", "four_by_four", || {
        t += 1e-3;
        let mut inp = input7;
        inp.time = t;
        black_box(ctrl7.step(black_box(&inp)))
    });
    // Every limit row: the rows of the QP are 2 per joint for effort ∩ rate, the obstacle, 2
    // per joint for position ∩ velocity; checked before timing.
    for (name, alternate) in [("all_limits", false), ("all_limits_rate", true)] {
        let (mut ctrl, steady, jump) = all_limits_case();
        let (mut t, mut flip) = (0.0, false);
        let mut next = |ctrl: &mut Controller<6>| {
            t += 1e-3;
            flip = alternate && !flip;
            let mut inp = if flip { jump } else { steady };
            inp.time = t;
            ctrl.step(black_box(&inp))
        };
        for _ in 0..4 {
            let r = next(&mut ctrl).record;
            assert_eq!(r.qp.rows, 4 * 6 + 1, "{name}");
            assert!(
                r.max_torque_rate.is_finite() && r.row_active[0],
                "{name}: {}",
                r.flags
            );
            // A joint row at work: active, or violated by a relaxed command.
            let joint = r.joint_rows_active > 0 || r.flags.contains(StepFlag::JointLimitRelaxed);
            assert!(joint, "{name}: {}", r.flags);
            if alternate {
                assert!(r.flags.contains(StepFlag::TorqueLimitActive), "{name}");
                assert!(r.max_torque_rate > 0.99 * Settings::default().torque_rate_limit);
            }
        }
        run(c, "step/panda6", name, || black_box(next(&mut ctrl)));
    }
    // Stages of a constrained step.
    let mut d = Data::new(&m);
    run(c, "stage", "dynamics", || {
        black_box(compute_control_terms(
            &m,
            &mut d,
            black_box(&q),
            black_box(&qd),
        ))
    });
    compute_control_terms(&m, &mut d, &q, &qd);
    let Obstacle::Sphere(sphere) = near else {
        unreachable!("the benchmark's obstacle is a sphere")
    };
    let kd = Vec6::new(0.0, 60.0, 0.0, 0.1, 0.0, 0.0);
    let st = BarrierState::new(
        DynamicsForm::Exact,
        2.0,
        &d,
        kd,
        &Vec6::zeros(),
        &Vec6::zeros(),
    );
    run(c, "stage", "barrier", || {
        black_box(sphere_row(
            black_box(&sphere),
            10.0,
            1.0,
            3,
            DynamicsForm::Exact,
            black_box(&st),
        ))
    });
    let row = sphere_row(&sphere, 10.0, 1.0, 3, DynamicsForm::Exact, &st);
    let mut qp = QpWorkspace::<6, QP_CAPACITY>::new();
    let (a, bb) = ([row.a], [row.b]);
    run(c, "stage", "qp", || {
        black_box(
            qp.solve_warm(black_box(&st.kd), black_box(&a), black_box(&bb))
                .u,
        )
    });
    let u = qp.solve(&st.kd, &a, &bb).u;
    let du = u - st.kd;
    let s = Settings::default();
    let k = Mat6::from_diagonal(&Vec6::from(s.stiffness));
    let dm = Mat6::from_diagonal(&Vec6::from(s.damping));
    let dxi = Vec6::new(0.0, -0.04, 0.0, 0.0, 0.0, 0.01);
    let tank = Tank::new(&s.tank);
    run(c, "stage", "variation", || {
        let (dk, _) = stiffness_variation(black_box(&du), black_box(&dxi), &k, true).unwrap();
        let kp = k + dk;
        let alpha = choose_alpha(&kp, &dm, &d.mxi, 5.0, dxi.norm(), 0.9);
        let pd = dissipated_power(&d.tool_velocity, &dm);
        let pk = stiffness_power(&dxi, &kp, &k, 1e-3);
        black_box((alpha, tank.predict(pd, pk, 0.0, 1e-3)))
    });
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    if !batches_mode() {
        c.final_summary();
    }
}
