//! The paper's experiment (`scenarios/egg.toml`) in closed loop: each test is named after the
//! property it proves.
//!
//! Sampling tolerances: the barrier condition is enforced at the 1 kHz sample instants with the
//! command held in between, so between two samples the state can move by at most what one
//! period allows. With the Panda's Cartesian limits (1.7 m/s, 13 m/s², docs/sources.md) the tool moves at
//! most `ε_ρ = v dt + ½ a dt² ≈ 1.7 mm` in a period, and `h` (31) changes by at most
//! `ε_h = (a_br + a_max) dt = 0.023 m/s` (its derivative (40) is bounded below by `−a_br` plus the
//! acceleration term on the safe set).

mod common;
use common::egg_variant_run;
use nalgebra::Vector3;
use safeteach::{DynamicsForm, Obstacle, StepFlag, StepStatus};
use safeteach_sim::run::{run, RunOptions, RunResult};
use safeteach_sim::scenario::Scenario;

const EPS_RHO: f64 = 1.7 * 1e-3 + 0.5 * 13.0 * 1e-6;
const EPS_H: f64 = (10.0 + 13.0) * 1e-3;

fn sphere(sc: &Scenario) -> (Vector3<f64>, f64) {
    match sc.obstacles[0] {
        Obstacle::Sphere(s) => (Vector3::from(s.center), s.safety_distance),
        other => panic!("the egg is a sphere, not {other:?}"),
    }
}

fn egg_run(form: DynamicsForm) -> (Scenario, RunResult) {
    let sc = Scenario::egg().unwrap();
    let r = run(
        &sc,
        &RunOptions {
            form: Some(form),
            time_steps: false,
            ..Default::default()
        },
    )
    .unwrap();
    (sc, r)
}

#[test]
fn barrier_stays_nonnegative_under_push() {
    barrier_holds_without_fault(DynamicsForm::Exact);
}

/// With all six components free (`exact6`): the run used to fault (`fault:implausible_input` at
/// t = 2.898 s, q̇₃ = 4.36 rad/s) and the fault command let the tool 1.21 mm into the sphere; with
/// the joint-velocity rows in the QP it neither faults nor leaves the safe set. (It is not
/// passive: docs/findings.md, "exact6 and the tank".)
#[test]
fn barrier_stays_nonnegative_under_push_exact6() {
    barrier_holds_without_fault(DynamicsForm::Exact6);
}

/// The egg run in `form`: no step faults, and on every step the barrier (within `ε_h`), the
/// distance (within `ε_ρ`), `K' = K`, `D' = D` while inactive, and the active time.
fn barrier_holds_without_fault(form: DynamicsForm) {
    let (sc, r) = egg_run(form);
    let (c, ds) = sphere(&sc);
    assert_eq!(r.samples.len(), 6000);
    assert!(r.plant_failure.is_none());
    let k =
        nalgebra::Matrix6::from_diagonal(&nalgebra::Vector6::from(sc.file.controller.stiffness));
    let d = nalgebra::Matrix6::from_diagonal(&nalgebra::Vector6::from(sc.file.controller.damping));
    let mut active = 0usize;
    for s in &r.samples {
        let rec = &s.record;
        // A fault is unsafe by itself (its command has no barrier; `truth.rs`), whatever the
        // barrier values that its record keeps.
        assert!(
            !matches!(rec.status, StepStatus::Fault(_)),
            "{form:?}: {} at t = {}",
            rec.status.as_str(),
            rec.time
        );
        assert_eq!(rec.obstacles, 1, "{form:?}: t = {}", rec.time);
        assert!(
            rec.min_h() >= -EPS_H,
            "{form:?}: h = {} at t = {}",
            rec.min_h(),
            rec.time
        );
        let dist = (rec.rho - c).norm();
        assert!(
            dist >= ds - EPS_RHO,
            "{form:?}: ‖Δρ‖ = {dist} < D_s − ε at t = {}",
            rec.time
        );
        if rec.status == StepStatus::Constrained {
            active += 1;
        } else if rec.status == StepStatus::Nominal {
            assert_eq!(
                rec.k_prime, k,
                "{form:?}: K' ≠ K while inactive at t = {}",
                rec.time
            );
            assert_eq!(
                rec.d_prime, d,
                "{form:?}: D' ≠ D while inactive at t = {}",
                rec.time
            );
        }
    }
    // The paper's constraint was active for 0.917 s (2.658–3.575 s); the force-only forms' for
    // a comparable stretch while the operator pushes (2.5–3.6 s), and never before the push.
    // exact6's six-component correction spins the wrist and outlives the push (1.574 s, until
    // 4.12 s: docs/findings.md, "exact6 and the tank"); for it only the start is checked.
    let active_s = active as f64 * 1e-3;
    println!("{form:?}: active {active_s} s");
    if form != DynamicsForm::Exact6 {
        assert!(
            (0.5..=1.5).contains(&active_s),
            "{form:?}: active {active_s} s"
        );
    }
    let first = r
        .samples
        .iter()
        .find(|s| s.record.status == StepStatus::Constrained)
        .unwrap();
    assert!(
        first.record.time >= 2.5,
        "{form:?}: active before the push at {}",
        first.record.time
    );
}

#[test]
fn operator_pushes_inside_without_the_filter() {
    // The test above is not vacuous: the same operator does push the tool into the sphere.
    let sc = Scenario::egg().unwrap();
    let r = run(
        &sc,
        &RunOptions {
            with_filter: false,
            time_steps: false,
            ..Default::default()
        },
    )
    .unwrap();
    let (c, ds) = sphere(&sc);
    let min = r
        .samples
        .iter()
        .map(|s| (s.record.rho - c).norm() - ds)
        .fold(f64::INFINITY, f64::min);
    assert!(
        min < -5e-3,
        "without the filter the tool only came to {min} m of the sphere"
    );
}

/// The tank pays every step of the egg run without its clamp: the unclamped balance
/// `T_prev + dt (φ P_D − σ (P_K + P_u))` stays ≥ δ and no step is flagged `tank_limit` (the
/// tank's energy is clamped at δ, so `T ≥ δ` alone would assert nothing).
#[test]
fn tank_pays_every_step_without_its_clamp() {
    let (sc, r) = egg_run(DynamicsForm::Exact);
    let delta = sc.file.controller.tank.lower_bound;
    let mut drew = false;
    for s in &r.samples {
        let rec = &s.record;
        assert!(
            rec.tank_balance >= delta && !rec.flags.contains(StepFlag::TankLimit),
            "balance {} J ({}) at t = {}",
            rec.tank_balance,
            rec.flags,
            rec.time
        );
        drew |= rec.p_k > 0.0;
    }
    assert!(drew, "the stiffness variation never drew from the tank");
}

#[test]
fn passive_when_operator_releases() {
    // The egg experiment with a fixed reference (a set-point), so that V (52) is a Lyapunov
    // function: after the hand lets go (3.6 s, fully released after its 0.2 s fade) no energy
    // enters and V decreases, up to the integration error of one period.
    let (sc, r) = egg_variant_run(
        "{ time = 6.0, offset = [0.0, 0.3, 0.0], rotation = [0.0, 0.0, 1.5] },",
        "",
        "egg (set-point)",
    );
    let release = sc.file.operator.hand.as_ref().unwrap().release;
    let mut prev = f64::INFINITY;
    let mut checked = 0;
    for s in r.samples.iter().filter(|s| s.record.time >= release) {
        let v = s.record.lyapunov_v;
        assert!(
            v <= prev + 1e-9,
            "V rose from {prev} to {v} at t = {}",
            s.record.time
        );
        prev = v;
        checked += 1;
    }
    assert!(checked > 2000);
    let v_release = r
        .samples
        .iter()
        .find(|s| s.record.time >= release)
        .unwrap()
        .record
        .lyapunov_v;
    assert!(
        prev < 0.1 * v_release,
        "V did not decay after release: {v_release} → {prev}"
    );
}

#[test]
fn every_shipped_scenario_parses() {
    let dir = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios"));
    let mut n = 0;
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            Scenario::from_path(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 1);
}
