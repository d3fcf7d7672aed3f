//! Cost of the simulation work of `safeteach simulate`, without I/O:
//!
//! * `egg_run_6s`: one 6 s run of the built-in egg experiment ([`run`] with the operator and the
//!   filter, `time_steps: false`): 6000 controller steps and 6000 plant steps, plus building the
//!   controller. Real-time factor = 6 s / median.
//! * `plant_step_1ms`: one [`Plant::step`] of 1 ms with the scenario's 10 RK4 sub-steps (40
//!   forward-dynamics evaluations, ABA), from a moving state near the egg's start pose, under
//!   gravity compensation (the state is reset before every step so it stays representative).

use criterion::{criterion_group, criterion_main, Criterion};
use safeteach_dynamics::{forward_kinematics, gravity, Data, JointVec};
use safeteach_sim::plant::Plant;
use safeteach_sim::run::{run, RunOptions};
use safeteach_sim::scenario::Scenario;
use std::hint::black_box;
use std::time::Duration;

fn egg_run(c: &mut Criterion) {
    let sc = Scenario::egg().expect("egg scenario");
    let opt = RunOptions {
        time_steps: false,
        ..RunOptions::default()
    };
    let mut g = c.benchmark_group("simulate");
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(15));
    g.bench_function("egg_run_6s", |b| {
        b.iter(|| {
            let r = run(black_box(&sc), &opt).expect("run");
            assert_eq!(r.samples.len(), 6000);
            r
        })
    });
    g.finish();
}

fn plant_step(c: &mut Criterion) {
    let sc = Scenario::egg().expect("egg scenario");
    let arm = sc.arm.six().expect("the egg has six joints");
    let model = arm.plant_model.clone();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &arm.q0);
    gravity(&model, &mut data);
    let tau = data.gravity;
    let qd0 = JointVec::<6>::from_fn(|i, _| 0.3 - 0.1 * i as f64);
    let substeps = sc.file.plant.substeps;
    let mut plant = Plant::new(model, arm.q0, substeps);
    c.bench_function("plant_step_1ms", |b| {
        b.iter(|| {
            plant.q = arm.q0;
            plant.qd = qd0;
            plant.step(black_box(&tau), 1e-3).expect("plant step");
            black_box(plant.qd)
        })
    });
}

criterion_group!(benches, egg_run, plant_step);
criterion_main!(benches);
