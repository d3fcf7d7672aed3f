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
use safeteach::{Obstacle, StepStatus};
use safeteach_dynamics::{forward_kinematics, gravity, Data};
mod common;
use common::egg_edited_run;
use safeteach_sim::run::RunResult;
use safeteach_sim::scenario::Scenario;
use safeteach_sim::summary::passivity;
use safeteach_sim::truth::SAFE_TOLERANCE_M;

/// The acceptance checks of this file's documentation (the passive verdict only with `passive`);
/// returns the closest approach (m) and the
/// largest torque rate (Nm/s) for the report.
fn assert_acceptance(name: &str, sc: &Scenario, r: &RunResult, passive: bool) -> (f64, f64) {
    let m = &sc.model;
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
        forward_kinematics(m, &mut d, &s.q);
        gravity(m, &mut d);
        let ng = s.tau - d.gravity;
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
            let Obstacle::Sphere(sp) = o;
            let margin = (rho - Vector3::from(sp.center)).norm() - sp.safety_distance;
            closest = closest.min(margin);
            assert!(
                margin >= -SAFE_TOLERANCE_M,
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
    let (_, rate) = assert_acceptance("abrupt push", &sc, &r, true);
    // The rate rows did work: the grasp needs more than the rate limit allows in one step.
    assert!(
        rate > 900.0,
        "the push never reached the rate limit ({rate} Nm/s)"
    );
}

/// A stiffer, stronger and faster hand: 120 N through a 1500 N/m spring, rising within 1 ms.
/// BUG (open, docs/findings.md "Force steps faster than the torque rate"): the tool ends
/// 1.84 mm inside D_s at t = 2.557 s: no command within 1000 Nm/s can build the counter-torque
/// of such a step in time, and the barrier (31) has no margin for a force it cannot foresee.
#[test]
#[ignore = "open: a 120 N force step within 1 ms ends 1.84 mm inside D_s"]
fn a_stiff_abrupt_hand_keeps_every_limit() {
    let (sc, r) = egg_edited_run(
        &[
            ("ramp = 0.2", "ramp = 0.001"),
            ("stiffness = 400.0", "stiffness = 1500.0"),
            ("force_limit = 80.0", "force_limit = 120.0"),
        ],
        "stiff-hand",
    );
    assert_acceptance("stiff abrupt hand", &sc, &r, true);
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
        assert_acceptance(name, &sc, &r, true);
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

/// A reference that drives the arm far beyond its reach, into the stretched-arm singularity and
/// the elbow toward its limit: 0.6 m forward and 0.4 m up over 3 s, turned by 2.5 rad about z.
/// Safe and within every limit.
#[test]
fn a_reference_beyond_reach_keeps_every_limit() {
    let (sc, r) = beyond_reach();
    assert_acceptance("reference beyond reach", &sc, &r, false);
    assert!(
        r.samples.iter().any(|s| s.record.joint_rows_active > 0),
        "no joint-limit row was ever active"
    );
}

/// BUG (open, docs/findings.md "Saturation at the stretched-arm singularity"): the same run is
/// not passive: at the singularity, with the operator pushing, the torque rows clip the command
/// and the clipped torque does positive work on the arm (`q̇ᵀΔτ > 0`) while the tank is full and
/// credits nothing; 292 `tank_limit` steps from t = 2.764 s.
#[test]
#[ignore = "open: torque saturation at the stretched-arm singularity drains the tank"]
fn a_reference_beyond_reach_stays_passive() {
    let (sc, r) = beyond_reach();
    assert_acceptance("reference beyond reach", &sc, &r, true);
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
    assert_acceptance("estimate error", &sc, &r, false);
}

/// BUG (open, docs/findings.md "The robust margin and the tank"): the same run is not passive:
/// the tightened rows correct the command from the start and push the arm away against the
/// operator, and the 5 J tank runs dry at t = 2.679 s (896 `tank_limit` steps). Without the
/// declared bound the run is passive (min tank 0.28 J).
#[test]
#[ignore = "open: the robust margin's corrections drain the 5 J tank"]
fn an_estimate_error_inside_the_declared_bound_stays_passive() {
    let (sc, r) = estimate_error();
    assert_acceptance("estimate error", &sc, &r, true);
}
