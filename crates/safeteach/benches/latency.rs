//! Real-time evidence for the 1 ms step: the latency distribution of `Controller::step` over
//! ≥ 10⁶ steps of a realistic closed loop, separately for free and constrained steps, and the
//! allocations of the step (must be 0).
//!
//! The loop: the paper's 6-DoF Panda (`panda::panda6()`) at the paper's start pose, the egg of
//! `scenarios/egg.toml` (centre 0.1 m back, 0.2 m left and 0.05 m up from the start tool
//! position, `D_s` = 0.05 m), default settings (exact form), the RK4 plant of `tests/common`
//! (the controller's own model, 4 sub-steps) and a perfect torque sensor. The reference holds
//! the start pose; in every 5 s cycle an operator's hand (the scenario's: 400 N/m, 20 N s/m,
//! 80 N limit, 0.2 s ramps) pulls the tool from 1 s to 4 s toward a point beyond the egg (on
//! the line from the start through the centre, 1.6 times as far as the centre: with the
//! impedance holding the start, a pull toward the centre alone would stop short of the safety
//! sphere), so that the constraint is active a good share of the steps.
//!
//! Every call is timed with `std::time::Instant` (ns into a preallocated `Vec`) and runs inside
//! `allocation_counter::measure` (timed inside it: the counting is outside the timed window),
//! which counts its allocations. Run: `cargo bench -p safeteach --bench latency` (`-- --steps N` to change the
//! number of steps).

#[path = "../tests/common/mod.rs"]
mod common;

use allocation_counter::measure;
use common::{egg, hold_start, model, operator_torque, q0, rk4, tool_pose};
use nalgebra::Vector3;
use safeteach::*;
use safeteach_dynamics::*;
use std::hint::black_box;
use std::time::Instant;

const DT: f64 = 1e-3;
const CYCLE_S: f64 = 5.0;
/// Every how many steps the allocations are counted (1: all; the count is a thread-local
/// counter of the global allocator, cheap, and it is read outside the timed window).
const MEASURE_EVERY: usize = 1;

/// The operator's hand force on the tool (N) at time `t` of a cycle.
fn hand(t: f64, rho: &Vector3<f64>, v: &Vector3<f64>, target: &Vector3<f64>) -> Vector3<f64> {
    let tc = t % CYCLE_S;
    let (grasp, release, ramp) = (1.0, 4.0, 0.2);
    if !(grasp..release).contains(&tc) {
        return Vector3::zeros();
    }
    let fade = ((tc - grasp) / ramp)
        .min((release - tc) / ramp)
        .clamp(0.0, 1.0);
    let f = (target - rho) * 400.0 - v * 20.0;
    let n = f.norm();
    let f = if n > 80.0 { f * (80.0 / n) } else { f };
    f * fade
}

fn percentile(sorted: &[u32], p: f64) -> u32 {
    if sorted.is_empty() {
        return 0;
    }
    let i = ((p / 100.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn report(name: &str, mut ns: Vec<u32>, total: usize) {
    ns.sort_unstable();
    let n = ns.len();
    let mean = ns.iter().map(|&x| x as f64).sum::<f64>() / n.max(1) as f64;
    let above = |limit: u32| ns.len() - ns.partition_point(|&x| x <= limit);
    println!(
        "{name:<12} {n:>8} steps ({:>5.1} %)  p50 {:>6} ns  p99 {:>6} ns  p99.99 {:>8} ns  max {:>8} ns  mean {:>6.0} ns  \
         > 10 µs: {}, > 100 µs: {}, > 1 ms: {}",
        100.0 * n as f64 / total as f64,
        percentile(&ns, 50.0),
        percentile(&ns, 99.0),
        percentile(&ns, 99.99),
        ns.last().copied().unwrap_or(0),
        mean,
        above(10_000),
        above(100_000),
        above(1_000_000)
    );
}

fn main() {
    // `cargo bench` passes `--bench`; accept `--steps N`.
    let args: Vec<String> = std::env::args().collect();
    let steps: usize = args
        .iter()
        .position(|a| a == "--steps")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);

    let probe = measure(|| {
        black_box(vec![1u8; 8]);
    });
    assert_eq!(
        probe.count_total, 1,
        "the counting allocator is not installed"
    );

    let m = model();
    let obstacle = egg([-0.1, 0.2, 0.05]);
    let (p_start, _) = tool_pose(&m, &q0());
    let target = match obstacle {
        Obstacle::Sphere(s) => p_start + (Vector3::from(s.center) - p_start) * 1.6,
        other => unreachable!("the egg is a sphere, not {other:?}"),
    };
    let mut ctrl = Controller::new(m.clone(), Settings::default(), &[obstacle]).unwrap();
    let reference = hold_start();
    let (p0, _) = tool_pose(&m, &q0());
    let mut d = Data::new(&m);
    let (mut q, mut qd) = (q0(), JointVec::<6>::zeros());

    // Preallocated: (ns, status) of every step.
    let mut ns: Vec<u32> = Vec::with_capacity(steps);
    let mut kind: Vec<u8> = Vec::with_capacity(steps);
    let (mut measured, mut allocations, mut alloc_steps) = (0usize, 0u64, 0usize);
    let (mut min_margin, mut max_dist) = (f64::INFINITY, 0.0f64);
    let wall = Instant::now();
    for k in 0..steps {
        let t = k as f64 * DT;
        let tau_ext = operator_torque(&m, &mut d, &q, &qd, |rho, v| hand(t, rho, v, &target));
        let input = StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference,
        };
        let (cmd, elapsed) = if k.is_multiple_of(MEASURE_EVERY) {
            let mut out = None;
            let info = measure(|| {
                let t0 = Instant::now();
                let c = ctrl.step(black_box(&input));
                out = Some((c, t0.elapsed()));
            });
            measured += 1;
            allocations += info.count_total;
            if info.count_total > 0 {
                alloc_steps += 1;
            }
            out.unwrap()
        } else {
            let t0 = Instant::now();
            let c = ctrl.step(black_box(&input));
            (c, t0.elapsed())
        };
        ns.push(elapsed.as_nanos().min(u32::MAX as u128) as u32);
        let r = &cmd.record;
        kind.push(match r.status {
            StepStatus::Nominal => 0,
            StepStatus::Constrained => 1,
            StepStatus::Fault(_) => 2,
        });
        min_margin = min_margin.min(r.min_margin());
        max_dist = max_dist.max((r.rho - p0).norm());
        rk4(&m, &mut d, &mut q, &mut qd, &(cmd.tau + tau_ext), DT, 4);
    }
    let wall = wall.elapsed().as_secs_f64();

    let split = |which: u8| -> Vec<u32> {
        ns.iter()
            .zip(&kind)
            .filter(|(_, k)| **k == which)
            .map(|(n, _)| *n)
            .collect()
    };
    println!(
        "Controller::step latency, panda6 + egg, exact form, {steps} closed-loop steps \
         ({:.0} s simulated, {wall:.1} s wall)",
        steps as f64 * DT
    );
    report("free", split(0), steps);
    report("constrained", split(1), steps);
    let faults = split(2);
    if !faults.is_empty() {
        report("fault", faults, steps);
    }
    report("all", ns.clone(), steps);
    println!(
        "allocations: {allocations} in {measured} measured steps (every {MEASURE_EVERY}; \
         {alloc_steps} steps allocated)"
    );
    println!(
        "closed loop: min margin to the egg {:.4} m, tool up to {:.3} m from the start",
        min_margin, max_dist
    );
    assert_eq!(allocations, 0, "the step allocated");
}
