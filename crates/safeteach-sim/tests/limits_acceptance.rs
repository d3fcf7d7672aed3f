//! The robot's limits in closed loop: abrupt and strong pushes, references that lead toward the
//! joint limits, and errors of τ̂_ext inside the declared bound. Every run is checked from what
//! the plant did, recomputed here from the logged joint states (not from the controller's record):
//!
//! - no step faulted and the plant never failed;
//! - `|Δ(τ − G)|/dt ≤ 1000 Nm/s` on every step, `G` computed at the logged `q`;
//! - `|τ_j| ≤ τ_max,j` on every step;
//! - `q` within the position limits on every step;
//! - the tool at least `D_s − 1 mm` from every obstacle centre, by forward kinematics of the
//!   logged `q` (1 mm: `truth::SAFE_TOLERANCE_M`, the one definition of safe);
//! - the passive verdict (`summary::passivity`: the tank never below `δ`, no `tank_limit`).

use nalgebra::Vector3;
use safeteach::barrier::shape::signed_distance;
use safeteach::{Obstacle, StepFlag, StepStatus};
use safeteach_dynamics::{forward_kinematics, gravity, tool_jacobian, Data};
mod common;
use common::egg_edited_run;
use safeteach_sim::run::{joint_vec, RunResult, Sample};
use safeteach_sim::scenario::Scenario;
use safeteach_sim::summary::{passivity, RecordStats};
use safeteach_sim::truth::SAFE_TOLERANCE_M;

/// The acceptance checks of this file's documentation (the distance only with `safe`, the
/// passive verdict only with `passive`); returns the closest approach (m) and the largest
/// torque rate (Nm/s) for the report.
fn assert_acceptance(
    name: &str,
    sc: &Scenario,
    r: &RunResult,
    safe: bool,
    passive: bool,
) -> (f64, f64) {
    let m = &sc.arm.six().expect("six joints").model;
    let lim = m.limits();
    let mut d = Data::new(m);
    assert!(r.plant_failure.is_none(), "{name}: plant failure");
    assert_eq!(
        r.samples.len(),
        (sc.file.duration / 1e-3).round() as usize,
        "{name}"
    );
    let mut prev_ng: Option<nalgebra::SVector<f64, 6>> = None;
    let (mut closest, mut max_rate) = (f64::INFINITY, 0.0f64);
    for s in &r.samples {
        let t = s.record.time;
        assert!(
            !matches!(s.record.status, StepStatus::Fault(_)),
            "{name}: {} at t = {t}",
            s.record.status
        );
        forward_kinematics(m, &mut d, &joint_vec::<6>(&s.q));
        gravity(m, &mut d);
        let ng = joint_vec::<6>(&s.tau) - d.gravity;
        if let Some(p) = prev_ng {
            let rate = (ng - p).amax() / 1e-3;
            max_rate = max_rate.max(rate);
            assert!(
                rate <= 1000.0,
                "{name}: |d(τ−G)/dt| = {rate} Nm/s at t = {t}"
            );
        }
        prev_ng = Some(ng);
        for j in 0..6 {
            assert!(
                s.tau[j].abs() <= lim.effort[j],
                "{name}: |τ{}| = {} > {} at t = {t}",
                j + 1,
                s.tau[j].abs(),
                lim.effort[j]
            );
            assert!(
                s.q[j] >= lim.lower[j] && s.q[j] <= lim.upper[j],
                "{name}: q{} = {} outside [{}, {}] at t = {t}",
                j + 1,
                s.q[j],
                lim.lower[j],
                lim.upper[j]
            );
        }
        let rho = d.o_t_ee.translation.vector;
        for o in &sc.obstacles {
            // The signed distance to the region: ‖ρ − ρ_o‖ − D_s for a sphere.
            let margin = signed_distance(o, &rho).phi;
            closest = closest.min(margin);
            assert!(
                !safe || margin >= -SAFE_TOLERANCE_M,
                "{name}: tool {:.2} mm inside D_s at t = {t}",
                -margin * 1e3
            );
        }
    }
    let verdict = passivity(&r.samples, sc.file.controller.tank.lower_bound);
    println!("{name}: passive {}: {}", verdict.value, verdict.reason);
    if passive {
        assert!(verdict.value, "{name}: not passive: {}", verdict.reason);
    }
    println!(
        "{name}: closest approach {:+.2} mm, max |d(τ−G)/dt| {max_rate:.1} Nm/s",
        closest * 1e3
    );
    (closest, max_rate)
}

/// An abrupt grasp: the operator's force toward the egg rises within 2 ms (instead of 200 ms)
/// to 80 N and is held for 1.1 s. Without the rate rows this gave `|dτ/dt|` of 7 600–22 300 Nm/s.
#[test]
fn an_abrupt_strong_push_keeps_every_limit() {
    let (sc, r) = egg_edited_run(&[("ramp = 0.2", "ramp = 0.002")], "abrupt-push");
    let (_, rate) = assert_acceptance("abrupt push", &sc, &r, true, true);
    // The rate rows did work: the grasp needs more than the rate limit allows in one step.
    assert!(
        rate > 900.0,
        "the push never reached the rate limit ({rate} Nm/s)"
    );
}

/// The largest force (N) toward the centre of obstacle 0 that the arm can hold statically at
/// `q` within its effort limits: the hand's force `F = −f n` (n from the centre to the tool) is
/// held by `τ = G(q) + f J_linᵀ n`, so `f ≤ (τ_max,j − sign(c_j) G_j) / |c_j|` for every joint
/// with `c = J_linᵀ n`. Dynamics only add to what the joints must deliver.
fn holding_capacity(sc: &Scenario, q: &nalgebra::SVector<f64, 6>) -> f64 {
    let m = &sc.arm.six().expect("six joints").model;
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, q);
    gravity(m, &mut d);
    tool_jacobian(m, &mut d);
    let Obstacle::Sphere(sp) = &sc.obstacles[0] else {
        panic!("the egg is a sphere")
    };
    let n = (d.o_t_ee.translation.vector - Vector3::from(sp.center)).normalize();
    let c = d.jacobian.fixed_rows::<3>(0).transpose() * n;
    (0..6)
        .filter(|&j| c[j].abs() > 1e-9)
        .map(|j| (m.limits().effort[j] - c[j].signum() * d.gravity[j]) / c[j].abs())
        .fold(f64::INFINITY, f64::min)
}

/// A stiffer and faster hand: 1500 N/m (instead of 400), its force rising within 1 ms, up to
/// 55 N, below the 69 N that the arm can hold toward the egg at the start pose (the 12 Nm of
/// joint 5 on a 0.21 m lever, helped by gravity; `holding_capacity`). Every check holds,
/// passivity included.
#[test]
fn a_stiff_abrupt_hand_within_the_arms_strength_keeps_every_limit() {
    let (sc, r) = egg_edited_run(
        &[
            ("ramp = 0.2", "ramp = 0.001"),
            ("stiffness = 400.0", "stiffness = 1500.0"),
            ("force_limit = 80.0", "force_limit = 55.0"),
        ],
        "stiff-hand",
    );
    let cap = holding_capacity(&sc, &sc.arm.six().expect("six joints").q0);
    assert!(cap > 55.0, "the premise: the arm holds {cap:.1} N");
    let (_, rate) = assert_acceptance("stiff abrupt hand", &sc, &r, true, true);
    assert!(
        rate > 900.0,
        "the step never reached the rate limit ({rate} Nm/s)"
    );
}

/// The same hand at 120 N, more than the arm can hold toward the egg where the push begins
/// (`holding_capacity` at the grasp, 67 N) and through most of the push (59–118 N, sampled every
/// 100 ms): no command within the effort limits resists it, so nothing guarantees the distance,
/// and none is asserted (the tool reaches 21.3 mm inside `D_s`; docs/findings.md "Forces beyond
/// the arm's strength"). Every limit of the robot still holds and nothing faults.
#[test]
fn a_push_beyond_the_arms_strength_keeps_every_limit_of_the_robot() {
    let (sc, r) = egg_edited_run(
        &[
            ("ramp = 0.2", "ramp = 0.001"),
            ("stiffness = 400.0", "stiffness = 1500.0"),
            ("force_limit = 80.0", "force_limit = 120.0"),
        ],
        "strong-hand",
    );
    let grasp = sc.file.operator.hand.as_ref().expect("a hand").grasp;
    let at_grasp = r
        .samples
        .iter()
        .find(|s| s.record.time >= grasp)
        .expect("the run reaches the grasp");
    let cap = holding_capacity(&sc, &joint_vec::<6>(&at_grasp.q));
    println!("the arm can hold {cap:.1} N toward the egg at the grasp");
    assert!(
        cap < 120.0,
        "the premise: the arm holds {cap:.1} N at the grasp"
    );
    assert_acceptance("push beyond the arm's strength", &sc, &r, false, false);
    let flagged = assert_beyond_strength_flagged_exactly("push beyond the arm's strength", &sc, &r);
    assert!(flagged > 0, "the push was never flagged beyond_strength");
    let stats = RecordStats::of(&r.samples, 1e-3, sc.file.controller.tank.lower_bound);
    let truth = safeteach_sim::truth::RunTruth::measure(&sc, &r);
    let verdict = stats.safety_verdict(&truth.safety());
    assert!(!verdict.value);
    assert!(
        verdict.reason.contains("beyond_strength"),
        "{}",
        verdict.reason
    );
}

fn reference(end: &str, name: &str) -> (Scenario, RunResult) {
    egg_edited_run(
        &[(
            "{ time = 6.0, offset = [0.0, 0.3, 0.0], rotation = [0.0, 0.0, 1.5] }",
            end,
        )],
        name,
    )
}

/// References that turn the tool by ±3 rad about z within 3 s (joint 6, then joint 1 and 6,
/// run into their limits) or turn it about x while moving it (joints 4–6): the joint-limit rows
/// hold every joint inside its limits for most of the run, the egg's push is filtered as usual,
/// and every check holds, passivity included.
#[test]
fn references_toward_the_joint_limits_keep_every_limit() {
    for (end, name) in [
        (
            "{ time = 3.0, offset = [0.0, 0.0, 0.0], rotation = [0.0, 0.0, 3.0] }",
            "reference turning +3 rad about z",
        ),
        (
            "{ time = 3.0, offset = [0.0, 0.0, 0.0], rotation = [0.0, 0.0, -3.0] }",
            "reference turning −3 rad about z",
        ),
        (
            "{ time = 3.0, offset = [0.0, 0.3, -0.2], rotation = [1.5, 0.0, 0.0] }",
            "reference turning 1.5 rad about x",
        ),
    ] {
        let (sc, r) = reference(end, name);
        assert_acceptance(name, &sc, &r, true, true);
        // The limit rows were what held it: some joint came within its braking distance.
        let held = r
            .samples
            .iter()
            .filter(|s| s.record.joint_rows_active > 0)
            .count();
        assert!(
            held > 500,
            "{name}: a joint-limit row was active on {held} steps only"
        );
    }
}

fn beyond_reach() -> (Scenario, RunResult) {
    reference(
        "{ time = 3.0, offset = [0.6, 0.0, 0.4], rotation = [0.0, 0.0, 2.5] }",
        "reference-beyond-reach",
    )
}

/// Whether holding the arm still at the sample's `q` against its true push takes more than the
/// effort limits: `|G_j − (Jᵀ F_ext)_j| > τ_max,j` on some joint (recomputed from the log and the
/// plant's model, independently of the controller's flag `beyond_strength`).
fn needs_more_than_the_effort_limits(sc: &Scenario, s: &Sample) -> bool {
    let m = &sc.arm.six().expect("six joints").model;
    let mut d = Data::new(m);
    forward_kinematics(m, &mut d, &joint_vec::<6>(&s.q));
    gravity(m, &mut d);
    tool_jacobian(m, &mut d);
    let tau_ext = d.jacobian.tr_mul(&s.fext);
    (0..6).any(|j| (d.gravity[j] - tau_ext[j]).abs() > m.limits().effort[j])
}

/// The steps flagged `beyond_strength` are the steps whose logged state and push need more than
/// the effort limits (the simulator's estimate is exact), and how many there are.
fn assert_beyond_strength_flagged_exactly(name: &str, sc: &Scenario, r: &RunResult) -> usize {
    let mut n = 0;
    for s in &r.samples {
        let flagged = s.record.flags.contains(StepFlag::BeyondStrength);
        assert_eq!(
            flagged,
            needs_more_than_the_effort_limits(sc, s),
            "{name}: beyond_strength at t = {}",
            s.record.time
        );
        n += usize::from(flagged);
    }
    n
}

/// A reference that drives the arm far beyond its reach, into the stretched-arm singularity and
/// the elbow toward its limit: 0.6 m forward and 0.4 m up over 3 s, turned by 2.5 rad about z,
/// with the egg's hand (80 N). Safe and within every limit. Not passive: from t = 2.627 s the
/// hand pushes harder than the arm can hold at that pose (`holding_capacity` 54–70 N through
/// the push, against 80 N; flag `beyond_strength` on 290 steps, to t = 2.916 s), and from
/// t = 2.764 s the tank cannot pay what the limits take from the impedance (docs/findings.md,
/// "Forces beyond the arm's strength"). No `tank_limit` comes before the push exceeds the arm's
/// strength, and the verdict says so.
#[test]
fn a_reference_beyond_reach_keeps_every_limit() {
    let (sc, r) = beyond_reach();
    assert_acceptance("reference beyond reach", &sc, &r, true, false);
    assert!(
        r.samples.iter().any(|s| s.record.joint_rows_active > 0),
        "no joint-limit row was ever active"
    );
    let flagged = assert_beyond_strength_flagged_exactly("reference beyond reach", &sc, &r);
    assert!(
        flagged > 0,
        "the premise: the push exceeds the arm's strength"
    );
    let first = |f: StepFlag| r.samples.iter().find(|s| s.record.flags.contains(f));
    let beyond = first(StepFlag::BeyondStrength)
        .expect("flagged")
        .record
        .time;
    if let Some(t) = first(StepFlag::TankLimit) {
        assert!(
            t.record.time > beyond,
            "tank_limit at t = {} before the push exceeded the arm's strength ({beyond} s)",
            t.record.time
        );
        let verdict = passivity(&r.samples, sc.file.controller.tank.lower_bound);
        assert!(
            verdict.reason.contains("beyond_strength"),
            "{}",
            verdict.reason
        );
    }
}

/// The same reference beyond reach with the hand's force limited to 50 N, which the arm can
/// hold all along (no step needs more than the effort limits, recomputed from the log): every
/// check holds, passivity included, while the joint-limit rows hold the elbow off its limit at
/// the singularity. (70 N, above the arm's strength from t = 2.642 s on 445 steps, is passive as
/// well: a push beyond the arm's strength loses the guarantee, not always the property.)
#[test]
fn a_reference_beyond_reach_with_a_push_the_arm_can_hold_stays_passive() {
    let (sc, r) = egg_edited_run(
        &[
            (
                "{ time = 6.0, offset = [0.0, 0.3, 0.0], rotation = [0.0, 0.0, 1.5] }",
                "{ time = 3.0, offset = [0.6, 0.0, 0.4], rotation = [0.0, 0.0, 2.5] }",
            ),
            ("force_limit = 80.0", "force_limit = 50.0"),
        ],
        "reference-beyond-reach-50N",
    );
    assert_acceptance("reference beyond reach, 50 N", &sc, &r, true, true);
    let flagged = assert_beyond_strength_flagged_exactly("reference beyond reach, 50 N", &sc, &r);
    assert_eq!(flagged, 0, "the premise: the arm holds the push all along");
    assert!(
        r.samples.iter().any(|s| s.record.joint_rows_active > 0),
        "no joint-limit row was ever active"
    );
}

fn estimate_error() -> (Scenario, RunResult) {
    egg_edited_run(
        &[(
            "form = \"exact\"",
            "form = \"exact\"\nexternal_torque_error = 0.5\n\n[sensors]\nbias = 0.3\nnoise_std = 0.3\nnoise_bound = 0.2",
        )],
        "estimate-error",
    )
}

/// An error of τ̂_ext inside the declared bound: a bias of 0.3 Nm on every joint plus noise
/// clamped to 0.2 Nm, with `external_torque_error = 0.5` Nm declared, and the egg's push. Safe
/// and within every limit.
#[test]
fn an_estimate_error_inside_the_declared_bound_keeps_every_limit() {
    let (sc, r) = estimate_error();
    assert_acceptance("estimate error", &sc, &r, true, false);
}

/// The same run is passive: the margin is charged in full only near the boundary and fades
/// above it (`robust_gamma`, docs/math.md "Robust margin for the external-torque estimate");
/// charged everywhere (`robust_gamma = 0`), its corrections pushed the arm away against the
/// operator from the start and emptied the 5 J tank at t = 2.679 s (896 `tank_limit` steps).
#[test]
fn an_estimate_error_inside_the_declared_bound_stays_passive() {
    let (sc, r) = estimate_error();
    assert_acceptance("estimate error", &sc, &r, true, true);
}

/// The robustness sweep's draw 12239719193976575185 (a per-joint bias inside the declared
/// 0.5 Nm): as drawn, the barrier brakes against the bias's phantom push from 13 cm out and the
/// directly booked correction empties the tank (docs/findings.md, "A bias of the estimate and the
/// tank"); with the estimate tared over the first 0.5 s (`scenarios/egg_robustness_tare.toml`)
/// the same draw is safe, within every limit and passive, and the tool comes as close as with
/// an exact estimate (within 2 mm of the untared draw without its bias and noise).
#[test]
fn a_tared_estimate_error_inside_the_declared_bound_stays_passive() {
    use safeteach_sim::scenario::ScenarioFile;
    use safeteach_sim::sweep::draw;
    let seed = 12_239_719_193_976_575_185;
    let drawn = |text: &str, name: &str| {
        let file: ScenarioFile = toml::from_str(text).unwrap();
        let sc = Scenario::resolve(draw(&file, seed).unwrap(), name, None).unwrap();
        let r = common::run_untimed(&sc);
        (sc, r)
    };
    let robust = include_str!("../../../scenarios/egg_robustness.toml");
    let tared = include_str!("../../../scenarios/egg_robustness_tare.toml");
    let (sc0, r0) = drawn(robust, "untared");
    let v0 = passivity(&r0.samples, sc0.file.controller.tank.lower_bound);
    assert!(
        !v0.value,
        "the untared draw no longer shows the problem: {}",
        v0.reason
    );
    let (sc, r) = drawn(tared, "tared");
    let (closest, _) = assert_acceptance("tared estimate error", &sc, &r, true, true);
    assert!(
        r.samples
            .iter()
            .filter(|s| s.record.flags.contains(safeteach::StepFlag::TareApplied))
            .count()
            == 1,
        "the tare was not applied exactly once"
    );
    // The same draw with an exact estimate (its bias and noise removed).
    let exact = robust
        .replace(
            "bias = { uniform = [-0.3, 0.3] }",
            "bias = { uniform = [0.0, 0.0] }",
        )
        .replace(
            "noise_std = { uniform = [0.0, 0.5] }",
            "noise_std = { uniform = [0.0, 0.0] }",
        );
    let (sce, re) = drawn(&exact, "exact");
    let (closest_exact, _) = assert_acceptance("exact estimate", &sce, &re, true, true);
    // 2 mm: the tare leaves the noise (clamped to ±0.2 Nm) and the median's own error, which
    // the robust margin still answers; measured 15.6 against 15.9 mm.
    assert!(
        (closest - closest_exact).abs() < 2e-3,
        "tared {closest} m against exact {closest_exact} m"
    );
}

/// A reference that asks joint 1 for more than its velocity limit (3 rad about z in 2.5 s, then
/// steps and pushes of 20–30 N) with an exact estimate: the velocity rows hold the joint at their
/// target, `1 − velocity_margin` of the limit, and the plant stays below the model's limit
/// (without the margin it settled 0.03 % above it on 661 steps: the rows bound the acceleration
/// predicted at the sample, not the plant's over the period). Every other check of this file
/// holds too.
#[test]
fn a_reference_faster_than_a_joint_can_go_stays_within_its_velocity_limit() {
    let text = r#"
name = "fast_yaw"
duration = 6.0
[[obstacles]]
shape = "sphere"
center_from_start = [0.25, -0.25, 0.1]
radius = 0.04
[trajectory]
waypoints = [
  { time = 0.0 },
  { time = 2.5, offset = [0.15, 0.1, -0.15], rotation = [0.0, 0.0, 3.0] },
  { time = 6.0, offset = [0.15, 0.1, -0.15], rotation = [0.0, 0.0, 3.0] },
]
[[operator.forces]]
kind = "ramp"
start = 3.0
duration = 0.01
force = [0.0, 0.0, -30.0]
[[operator.forces]]
kind = "ramp"
start = 3.51
duration = 0.01
force = [0.0, 0.0, 30.0]
[[operator.forces]]
kind = "step"
start = 4.0
duration = 0.3
force = [20.0, 20.0, 0.0]
"#;
    let sc = Scenario::from_str(text, "fast_yaw.toml", None).unwrap();
    let r = safeteach_sim::run::run(&sc, &safeteach_sim::run::RunOptions::default()).unwrap();
    assert_acceptance("fast_yaw", &sc, &r, true, true);
    let m = &sc.arm.six().unwrap().plant_model;
    let vmax = m.limits().velocity;
    let margin = sc.file.controller.limits.velocity_margin;
    let ratio = r
        .samples
        .iter()
        .flat_map(|s| (0..6).map(move |j| s.qd[j].abs() / vmax[j]))
        .fold(0.0, f64::max);
    // The rows act: the joint reaches its target to within a tenth of the margin, and stays
    // below the model's limit.
    assert!(ratio > 1.0 - 1.1 * margin, "largest |q̇|/q̇_max {ratio}");
    assert!(ratio <= 1.0, "largest |q̇|/q̇_max {ratio}");
}
