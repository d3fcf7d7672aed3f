//! The 1 ms step on the paper's 6-DoF Panda, exact form, one obstacle, and its stages.
//! Groups: `step/panda6/{free,constrained}` (the whole `Controller::step`), then the stages of
//! a constrained step: `stage/dynamics` (`compute_control_terms`), `stage/barrier`
//! (`sphere_row`), `stage/qp` (1 row), `stage/variation` (ΔK, α, tank prediction).

#![allow(missing_docs)] // criterion's macros generate undocumented items

use criterion::{criterion_group, criterion_main, Criterion};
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
    for (name, obstacle, external) in [("free", far, none), ("constrained", near, push)] {
        let mut ctrl = Controller::new(m.clone(), Settings::default(), &[obstacle]).unwrap();
        let input = StepInput {
            time: 0.0,
            q,
            qd,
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
        c.bench_function(&format!("step/panda6/{name}"), |b| {
            b.iter(|| {
                t += 1e-3;
                let mut inp = input;
                inp.time = t;
                black_box(ctrl.step(black_box(&inp)))
            })
        });
    }
    // Stages of a constrained step.
    let mut d = Data::new(&m);
    c.bench_function("stage/dynamics", |b| {
        b.iter(|| {
            black_box(compute_control_terms(
                &m,
                &mut d,
                black_box(&q),
                black_box(&qd),
            ))
        })
    });
    compute_control_terms(&m, &mut d, &q, &qd);
    let Obstacle::Sphere(sphere) = near;
    let kd = Vec6::new(0.0, 60.0, 0.0, 0.1, 0.0, 0.0);
    let st = BarrierState::new(
        DynamicsForm::Exact,
        2.0,
        &d,
        kd,
        &Vec6::zeros(),
        &Vec6::zeros(),
    );
    c.bench_function("stage/barrier", |b| {
        b.iter(|| {
            black_box(sphere_row(
                black_box(&sphere),
                10.0,
                1.0,
                3,
                DynamicsForm::Exact,
                black_box(&st),
            ))
        })
    });
    let row = sphere_row(&sphere, 10.0, 1.0, 3, DynamicsForm::Exact, &st);
    let mut qp = QpWorkspace::<6, QP_CAPACITY>::new();
    let (a, bb) = ([row.a], [row.b]);
    c.bench_function("stage/qp", |b| {
        b.iter(|| {
            black_box(
                qp.solve_warm(black_box(&st.kd), black_box(&a), black_box(&bb))
                    .u,
            )
        })
    });
    let u = qp.solve(&st.kd, &a, &bb).u;
    let du = u - st.kd;
    let s = Settings::default();
    let k = Mat6::from_diagonal(&Vec6::from(s.stiffness));
    let dm = Mat6::from_diagonal(&Vec6::from(s.damping));
    let dxi = Vec6::new(0.0, -0.04, 0.0, 0.0, 0.0, 0.01);
    let tank = Tank::new(&s.tank);
    c.bench_function("stage/variation", |b| {
        b.iter(|| {
            let (dk, _) = stiffness_variation(black_box(&du), black_box(&dxi), &k, true).unwrap();
            let kp = k + dk;
            let alpha = choose_alpha(&kp, &dm, &d.mxi, 5.0, dxi.norm(), 0.9);
            let pd = dissipated_power(&d.tool_velocity, &dm);
            let pk = stiffness_power(&dxi, &kp, &k, 1e-3);
            black_box((alpha, tank.predict(pd, pk, 0.0, 1e-3)))
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
