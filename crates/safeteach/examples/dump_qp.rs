//! The QP instances of the `step/panda7/four_by_four` case, dumped and timed.
//!
//! The case of `benches/step.rs`: the Panda with seven joints (`model7()`, armature 0.1 kg m²)
//! at `q0_7()`, four obstacles (a sphere 7 cm beside the tool, a table 15 cm below, a pole and a
//! box) against four bodies (the tool and three protected spheres: elbow, wrist, hand), every
//! limit row. Here it runs in a closed loop on the RK4 plant of `tests/common` for `STEPS`
//! periods, starting with the benchmark's joint velocities, while an operator pushes the tool
//! with 30–90 N toward each obstacle in turn (the direction changes every 100 ms, so that the
//! torque-rate rows bind as well). After every step the QPs that the step solved
//! ([`Controller::last_qp`]) are kept: stage A (the paper's projection in `u`, 6 variables) at
//! every step, stage B (the limits' projection in `y = L⁻¹Δτ`, 7 variables, `k = 0`) at the
//! steps that needed it.
//!
//! Each instance is then solved again with [`QpWorkspace::solve`] from a cold start and timed
//! in two ways: `hot`, the same instance `REPS` times in a row, `BATCHES` batches, the median
//! batch mean (what a micro-benchmark measures: branch predictors and caches trained on that
//! instance); `sweep`, every instance once per pass in the order the loop met them, each solve
//! timed alone (`Instant` around it, its ~20 ns overhead included), the median over `PASSES`
//! passes. Printed: the median and p99 over the instances of each stage, and (for reference,
//! not compared with DAQP) `solve_warm` in the same sweep, started from the active set of the
//! previous step's instance as the controller's workspace is.
//!
//! The instances, our solutions (cold `solve`) and our times are written as JSON to the path
//! given, for `tools/bench/daqp_compare.py`:
//!
//! ```text
//! cargo run --release -p safeteach --example dump_qp -- out/qp_four_by_four.json
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use common::{elbow_wrist_hand, four_shapes, hold, model7, operator_torque, q0_7, rk4};
use nalgebra::{SVector, Vector3};
use safeteach::qp::{QpStatus, QpWorkspace};
use safeteach::*;
use safeteach_dynamics::*;
use serde_json::{json, Value};
use std::error::Error;
use std::hint::black_box;
use std::time::Instant;

const STEPS: usize = 400;
const REPS: usize = 200;
const BATCHES: usize = 15;
const PASSES: usize = 101;

/// One QP instance: `min ½‖u − k‖²` s.t. `a[i]·u ≤ b[i]`, rows `[0, n_hard)` hard.
struct Instance<const NV: usize> {
    step: usize,
    k: SVector<f64, NV>,
    a: Vec<SVector<f64, NV>>,
    b: Vec<f64>,
    n_hard: usize,
    /// Whether the controller's `solve_prioritized` relaxed a level (the rows contradict).
    relaxed: bool,
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * p).round() as usize;
    v[i]
}

/// Per-instance times (ns): cold `solve` hot and in the sweep, `solve_warm` in the sweep; and
/// the JSON records with our solutions.
type Timed = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<Value>);

/// Times every instance, see [`Timed`].
fn time_stage<const NV: usize>(insts: &[Instance<NV>]) -> Timed {
    let mut ws = QpWorkspace::<NV, QP_CAPACITY>::new();
    let mut hot = Vec::with_capacity(insts.len());
    let mut records = Vec::with_capacity(insts.len());
    for inst in insts {
        let mut batch = [0.0; BATCHES];
        for t in batch.iter_mut() {
            let clock = Instant::now();
            for _ in 0..REPS {
                black_box(ws.solve(black_box(&inst.k), black_box(&inst.a), black_box(&inst.b)));
            }
            *t = clock.elapsed().as_nanos() as f64 / REPS as f64;
        }
        hot.push(percentile(&mut batch, 0.5));
        let sol = ws.solve(&inst.k, &inst.a, &inst.b);
        records.push(json!({
            "step": inst.step,
            "k": inst.k.as_slice(),
            "A": inst.a.iter().map(|r| r.as_slice().to_vec()).collect::<Vec<_>>(),
            "b": inst.b,
            "n_hard": inst.n_hard,
            "relaxed": inst.relaxed,
            "status": format!("{:?}", sol.status),
            "u": sol.u.as_slice(),
            "active": sol.active.as_slice(),
            "iterations": sol.iterations,
        }));
    }
    let mut per = vec![Vec::with_capacity(PASSES); insts.len()];
    let mut per_warm = vec![Vec::with_capacity(PASSES); insts.len()];
    let mut ws_warm = QpWorkspace::<NV, QP_CAPACITY>::new();
    for _ in 0..PASSES {
        for ((inst, p), w) in insts.iter().zip(per.iter_mut()).zip(per_warm.iter_mut()) {
            let clock = Instant::now();
            black_box(ws.solve(black_box(&inst.k), black_box(&inst.a), black_box(&inst.b)));
            p.push(clock.elapsed().as_nanos() as f64);
            let clock = Instant::now();
            black_box(ws_warm.solve_warm(
                black_box(&inst.k),
                black_box(&inst.a),
                black_box(&inst.b),
            ));
            w.push(clock.elapsed().as_nanos() as f64);
        }
    }
    let sweep: Vec<f64> = per.iter_mut().map(|p| percentile(p, 0.5)).collect();
    let warm: Vec<f64> = per_warm.iter_mut().map(|p| percentile(p, 0.5)).collect();
    for (((r, h), s), w) in records.iter_mut().zip(&hot).zip(&sweep).zip(&warm) {
        r["ours_hot_ns"] = json!(h);
        r["ours_sweep_ns"] = json!(s);
        r["ours_warm_sweep_ns"] = json!(w);
    }
    (hot, sweep, warm, records)
}

fn summary(name: &str, rows: &str, hot: &[f64], sweep: &[f64], warm: &[f64]) -> Value {
    let (mut h, mut s, mut w) = (hot.to_vec(), sweep.to_vec(), warm.to_vec());
    let (hm, hp) = (percentile(&mut h, 0.5), percentile(&mut h, 0.99));
    let (sm, sp) = (percentile(&mut s, 0.5), percentile(&mut s, 0.99));
    let (wm, wp) = (percentile(&mut w, 0.5), percentile(&mut w, 0.99));
    println!(
        "{name}: {} instances ({rows} rows)\n  cold solve, hot loop: median {hm:.0} ns, p99 \
         {hp:.0} ns\n  cold solve, sweep:    median {sm:.0} ns, p99 {sp:.0} ns\n  solve_warm, \
         sweep:    median {wm:.0} ns, p99 {wp:.0} ns",
        hot.len(),
    );
    json!({
        "instances": hot.len(),
        "rows": rows,
        "hot_median_ns": hm,
        "hot_p99_ns": hp,
        "sweep_median_ns": sm,
        "sweep_p99_ns": sp,
        "warm_sweep_median_ns": wm,
        "warm_sweep_p99_ns": wp,
    })
}

fn main() -> Result<(), Box<dyn Error>> {
    let path = std::env::args().nth(1).ok_or("usage: dump_qp <out.json>")?;
    let m7 = model7();
    let q7 = q0_7();
    let mut d = Data::new(&m7);
    forward_kinematics(&m7, &mut d, &q7);
    let p = d.o_t_ee.translation.vector;
    // The four shapes of `benches/step.rs`, placed around the tool of q0_7 (which is where the
    // 6-DoF case's tool is).
    let shapes = four_shapes(&p);
    let mut ctrl =
        Controller::new(m7.clone(), Settings::default(), &shapes)?.protect(&elbow_wrist_hand())?;
    let reference = hold(&m7, &q7);
    let dt = ctrl.settings().dt;
    let qd_bench = [0.1, -0.2, 0.15, 0.3, -0.1, 0.2, 0.1];
    let (mut q, mut qd) = (q7, JointVec::<7>::from_fn(|i, _| qd_bench[i]));
    // Toward the sphere, the table, the pole and the box, 100 ms each, repeated.
    let dirs = [
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(1.0, 0.0, 0.0),
    ];
    let (mut stage_a, mut stage_b) = (Vec::new(), Vec::new());
    let (mut constrained, mut rows_seen) = (0, 0);
    for k in 0..STEPS {
        let t = k as f64 * dt;
        let f = dirs[(k / 100) % dirs.len()]
            * (60.0 + 30.0 * (2.0 * std::f64::consts::PI * 7.0 * t).sin());
        let tau_ext = operator_torque(&m7, &mut d, &q, &qd, |_, _| f);
        let input = StepInput {
            time: t,
            q,
            qd,
            external: ExternalEstimate::JointTorque(tau_ext),
            reference,
        };
        let cmd = ctrl.step(&input);
        let rec = &cmd.record;
        if rec.status == StepStatus::Constrained {
            constrained += 1;
        }
        rows_seen = rows_seen.max(rec.qp.rows);
        let relaxed = rec.hard_relaxation > 0.0 || rec.safety_relaxation > 0.0;
        let qp = ctrl.last_qp();
        if !qp.force_a.is_empty() {
            stage_a.push(Instance::<6> {
                step: k,
                k: qp.kd,
                a: qp.force_a.to_vec(),
                b: qp.force_b.to_vec(),
                n_hard: 0,
                relaxed: relaxed && qp.limit_a.is_empty(),
            });
        }
        if !qp.limit_a.is_empty() {
            stage_b.push(Instance::<7> {
                step: k,
                k: JointVec::<7>::zeros(),
                a: qp.limit_a.to_vec(),
                b: qp.limit_b.to_vec(),
                n_hard: qp.n_hard,
                relaxed,
            });
        }
        rk4(&m7, &mut d, &mut q, &mut qd, &(cmd.tau + tau_ext), dt, 4);
        if !q.iter().chain(qd.iter()).all(|x| x.is_finite()) {
            return Err(format!("plant diverged at t = {t}").into());
        }
    }
    let count =
        |v: &[Instance<7>], f: &dyn Fn(&Instance<7>) -> bool| v.iter().filter(|i| f(i)).count();
    println!(
        "{STEPS} steps: {constrained} constrained, up to {rows_seen} rows; stage A at {} steps, \
         stage B at {} ({} relaxed)",
        stage_a.len(),
        stage_b.len(),
        count(&stage_b, &|i| i.relaxed),
    );
    let (a_hot, a_sweep, a_warm, a_rec) = time_stage(&stage_a);
    let (b_hot, b_sweep, b_warm, b_rec) = time_stage(&stage_b);
    let solved = |r: &[Value]| {
        r.iter()
            .filter(|x| x["status"] == format!("{:?}", QpStatus::Solved))
            .count()
    };
    println!(
        "cold solve: stage A {} of {} solved, stage B {} of {} solved",
        solved(&a_rec),
        a_rec.len(),
        solved(&b_rec),
        b_rec.len()
    );
    let rows = |v: &[Value]| {
        let n: Vec<usize> = v
            .iter()
            .filter_map(|x| x["A"].as_array().map(|a| a.len()))
            .collect();
        format!(
            "{}–{}",
            n.iter().min().copied().unwrap_or(0),
            n.iter().max().copied().unwrap_or(0)
        )
    };
    let sa = summary(
        "stage A (6 variables)",
        &rows(&a_rec),
        &a_hot,
        &a_sweep,
        &a_warm,
    );
    let sb = summary(
        "stage B (7 variables)",
        &rows(&b_rec),
        &b_hot,
        &b_sweep,
        &b_warm,
    );
    let out = json!({
        "case": "step/panda7/four_by_four in a closed loop (examples/dump_qp.rs)",
        "steps": STEPS,
        "timing": {
            "method": "QpWorkspace::solve from a cold start; hot: median over batches of the mean of \
                       REPS solves of the same instance; sweep: median over passes of one timed solve",
            "reps": REPS,
            "batches": BATCHES,
            "passes": PASSES,
        },
        "summary": {"A": sa, "B": sb},
        "A": a_rec,
        "B": b_rec,
    });
    if let Some(dir) = std::path::Path::new(&path).parent() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir)?;
        }
    }
    std::fs::write(&path, serde_json::to_string(&out)?)?;
    println!("wrote {path}");
    Ok(())
}
