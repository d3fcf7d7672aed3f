//! Timings of every algorithm of safeteach-dynamics and of the two bundles, on the paper's 6-DoF
//! Panda and the 7-DoF Panda (both with the Franka Hand).
//!
//! Benchmark ids are `algorithm/model`. Each algorithm is timed alone: its prerequisites (as
//! documented on the function, e.g. `forward_kinematics` before `mass_matrix`) are computed once,
//! before the timing loop, at a state drawn from a seeded RNG within the joint limits (q within
//! the position limits, q̇ and τ within the velocity and effort limits); inputs pass through
//! `black_box`. Functions that take `q` themselves (`forward_kinematics*`, `inverse_dynamics`,
//! `forward_dynamics`, the bundles) include their own kinematics pass. `with_kinematics/*` times
//! the others together with the kinematics pass they need, which is the scope of the
//! corresponding Pinocchio functions.
//!
//! Run: `cargo bench -p safeteach-dynamics --bench dynamics -- --warm-up-time 1 --measurement-time 3`
//!
//! On a shared machine, criterion's samples (milliseconds each) include the time other processes
//! hold the core. With `SAFETEACH_BENCH_BATCHES=1` the same bodies are instead timed in 3000
//! batches of 50 calls (≈ 50 µs each, shorter than a scheduler time slice) and the median, 10th
//! percentile and minimum per call are printed; criterion does not run.

use criterion::Criterion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use safeteach_dynamics::algorithm::operational_space::operational_space;
use safeteach_dynamics::*;
use std::hint::black_box;

mod batches;
use batches::{batches_mode, run};

/// A model, a state within its limits and a `Data` with every prerequisite computed.
struct Fixture<const N: usize> {
    name: &'static str,
    model: Model<N>,
    q: JointVec<N>,
    qd: JointVec<N>,
    tau: JointVec<N>,
    /// `compute_all_terms` at `(q, qd)`: every field an algorithm may require is filled.
    data: Data<N>,
}

fn fixture<const N: usize>(name: &'static str, model: Model<N>, seed: u64) -> Fixture<N> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let l = *model.limits();
    let mut draw = |lo: f64, hi: f64| lo + rng.random::<f64>() * (hi - lo);
    let q = JointVec::<N>::from_fn(|i, _| draw(l.lower[i], l.upper[i]));
    let qd = JointVec::<N>::from_fn(|i, _| draw(-l.velocity[i], l.velocity[i]));
    let tau = JointVec::<N>::from_fn(|i, _| draw(-l.effort[i], l.effort[i]));
    let mut data = Data::new(&model);
    let status = compute_all_terms(&model, &mut data, &q, &qd);
    assert!(status.is_valid(), "{name}: benchmark state is singular");
    Fixture {
        name,
        model,
        q,
        qd,
        tau,
        data,
    }
}

/// Times `body` on one fixture, on a copy of its prepared `Data`.
fn bench<const N: usize, R>(
    c: &mut Criterion,
    group: &str,
    f: &Fixture<N>,
    body: impl Fn(&Model<N>, &mut Data<N>, &Fixture<N>) -> R,
) {
    let mut data = f.data.clone();
    run(c, group, f.name, || {
        body(black_box(&f.model), black_box(&mut data), black_box(f))
    });
}

/// One group, the same body on panda6 and panda7 (the macro instantiates it for each N).
macro_rules! group {
    ($c:expr, $name:literal, $p6:expr, $p7:expr, |$m:ident, $d:ident, $s:ident| $body:expr) => {{
        bench($c, $name, $p6, |$m, $d, $s| $body);
        bench($c, $name, $p7, |$m, $d, $s| $body);
    }};
}

fn algorithms(c: &mut Criterion) {
    let p6 = &fixture("panda6", panda::panda6().expect("panda6"), 6);
    let p7 = &fixture("panda7", panda::panda7().expect("panda7"), 7);

    group!(c, "forward_kinematics", p6, p7, |m, d, s| {
        forward_kinematics(m, d, &s.q)
    });
    group!(c, "forward_kinematics_velocity", p6, p7, |m, d, s| {
        forward_kinematics_velocity(m, d, &s.q, &s.qd)
    });
    group!(c, "tool_jacobian", p6, p7, |m, d, _s| tool_jacobian(m, d));
    group!(c, "jacobian_time_variation", p6, p7, |m, d, _s| {
        jacobian_time_variation(m, d)
    });
    group!(c, "mass_matrix", p6, p7, |m, d, _s| mass_matrix(m, d));
    group!(c, "cholesky", p6, p7, |_m, d, _s| cholesky_factor(d));
    group!(c, "inverse_dynamics", p6, p7, |m, d, s| {
        inverse_dynamics(m, d, &s.q, &s.qd, &s.tau)
    });
    group!(c, "nonlinear_effects", p6, p7, |m, d, _s| {
        nonlinear_effects(m, d)
    });
    group!(c, "gravity", p6, p7, |m, d, _s| gravity(m, d));
    group!(c, "coriolis_matrix", p6, p7, |m, d, _s| coriolis_matrix(
        m, d
    ));
    group!(c, "forward_dynamics", p6, p7, |m, d, s| {
        forward_dynamics(m, d, &s.q, &s.qd, &s.tau)
    });
    group!(c, "operational_space", p6, p7, |m, d, _s| {
        operational_space(m, d, false)
    });
    group!(c, "operational_space_full", p6, p7, |m, d, _s| {
        operational_space(m, d, true)
    });

    // The Pinocchio scope: each algorithm with the kinematics pass it needs (panda6).
    let (m, q, qd) = (&p6.model, &p6.q, &p6.qd);
    let mut d = p6.data.clone();
    run(c, "with_kinematics", "tool_jacobian", || {
        let d = black_box(&mut d);
        forward_kinematics(m, d, black_box(q));
        tool_jacobian(m, d)
    });
    run(c, "with_kinematics", "jacobian_time_variation", || {
        let d = black_box(&mut d);
        forward_kinematics_velocity(m, d, black_box(q), black_box(qd));
        jacobian_time_variation(m, d)
    });
    run(c, "with_kinematics", "mass_matrix", || {
        let d = black_box(&mut d);
        forward_kinematics(m, d, black_box(q));
        mass_matrix(m, d)
    });
    run(c, "with_kinematics", "gravity", || {
        let d = black_box(&mut d);
        forward_kinematics(m, d, black_box(q));
        gravity(m, d)
    });
    run(c, "with_kinematics", "coriolis_matrix", || {
        let d = black_box(&mut d);
        forward_kinematics_velocity(m, d, black_box(q), black_box(qd));
        coriolis_matrix(m, d)
    });
}

fn bundles(c: &mut Criterion) {
    let p6 = &fixture("panda6", panda::panda6().expect("panda6"), 6);
    let p7 = &fixture("panda7", panda::panda7().expect("panda7"), 7);
    let mut d6 = p6.data.clone();
    let mut d7 = p7.data.clone();
    run(c, "bundle", "control_terms", || {
        compute_control_terms(
            black_box(&p6.model),
            black_box(&mut d6),
            black_box(&p6.q),
            black_box(&p6.qd),
        )
    });
    run(c, "bundle", "pinocchio_equivalent", || {
        compute_all_terms(
            black_box(&p6.model),
            black_box(&mut d6),
            black_box(&p6.q),
            black_box(&p6.qd),
        )
    });
    run(c, "bundle", "control_terms_panda7", || {
        compute_control_terms(
            black_box(&p7.model),
            black_box(&mut d7),
            black_box(&p7.q),
            black_box(&p7.qd),
        )
    });
    run(c, "bundle", "pinocchio_equivalent_panda7", || {
        compute_all_terms(
            black_box(&p7.model),
            black_box(&mut d7),
            black_box(&p7.q),
            black_box(&p7.qd),
        )
    });
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    algorithms(&mut c);
    bundles(&mut c);
    if !batches_mode() {
        c.final_summary();
    }
}
