//! What `safeteach simulate` produces from a scenario: the guided run and its unperturbed twin
//! ([`simulate`]), the per-step log ([`write_log_csv`], columns in `docs/log-columns.md`), the
//! summary with the two verdicts ([`summary`]), and Figs. 2–5 with the HTML report
//! ([`write_figures_and_report`]).
//!
//! **Ground truth.** The distances, margins and barrier values of the log and the summary are
//! recomputed from the plant's state `(q, q̇)` of every step (forward kinematics of the plant's
//! model and [`barrier_value`]), not read from the controller's record: a step that faulted before
//! evaluating the barrier still counts. For a regular step both agree to rounding (the controller
//! reads the same `q`, `q̇`; only the plant's inertias may differ, not its kinematics).

use crate::figures::{write_figures, FigureData, FigureError};
use crate::report::write_report;
use crate::run::{run, RunOptions, RunResult, Sample};
use crate::scenario::Scenario;
use nalgebra::Vector3;
use safeteach::barrier::sphere::barrier_value;
use safeteach::{
    ControllerError, DynamicsForm, Obstacle, Settings, StepFlag, StepFlags, StepStatus,
    MAX_OBSTACLES,
};
use safeteach_dynamics::{forward_kinematics_velocity, Data, Model};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Tolerance of the `safe` verdict: a step closer than `D_s − SAFE_TOLERANCE_M` is unsafe (m).
pub const SAFE_TOLERANCE_M: f64 = 1e-3;
/// Tolerance of the `passive` verdict on the tank's lower bound (J), for rounding only.
pub const TANK_TOLERANCE_J: f64 = 1e-9;

/// What can go wrong while simulating or writing the outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The controller could not be built from the scenario's settings.
    #[error("the controller could not be built: {0}")]
    Controller(#[from] ControllerError),
    /// A simulation thread panicked (a bug).
    #[error("the {run} run panicked: {message}")]
    Panicked {
        /// `guided` or `unguided`.
        run: &'static str,
        /// The panic message.
        message: String,
    },
    /// A file or directory could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The figures or the report could not be written.
    #[error(transparent)]
    Figures(#[from] FigureError),
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The true tool state of one step, from the plant's `(q, q̇)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToolState {
    /// Tool position `ρ` (m, base frame).
    pub rho: Vector3<f64>,
    /// Tool linear velocity `v` (m/s, base frame).
    pub v: Vector3<f64>,
    /// `‖ρ − ρ_o‖` per obstacle (m); entries past the number of obstacles are 0.
    pub distance: [f64; MAX_OBSTACLES],
    /// `h` (31) per obstacle (m/s); entries past the number of obstacles are 0.
    pub h: [f64; MAX_OBSTACLES],
}

/// The guided run and its unperturbed twin, with the true tool states.
#[derive(Clone, Debug)]
pub struct Simulation {
    /// The run with the operator.
    pub guided: RunResult,
    /// The same scenario without the operator (`ρ_un` of Fig. 2).
    pub unguided: RunResult,
    /// True tool state of each guided step.
    pub guided_tool: Vec<ToolState>,
    /// True tool state of each unguided step.
    pub unguided_tool: Vec<ToolState>,
    /// The obstacles.
    pub obstacles: Vec<Obstacle>,
    /// The controller settings both runs used.
    pub settings: Settings,
    /// Wall time of [`simulate`] (both runs in parallel, plus the tool states) (s).
    pub wall_s: f64,
}

impl Simulation {
    /// The dynamics form both runs used.
    pub fn form(&self) -> DynamicsForm {
        self.settings.form
    }
}

fn sphere_of(o: &Obstacle) -> (Vector3<f64>, f64) {
    match o {
        Obstacle::Sphere(s) => (Vector3::from(s.center), s.safety_distance),
    }
}

fn tool_states(
    model: &Model<6>,
    samples: &[Sample],
    obstacles: &[Obstacle],
    a_br: f64,
) -> Vec<ToolState> {
    let mut data = Data::new(model);
    samples
        .iter()
        .map(|s| {
            forward_kinematics_velocity(model, &mut data, &s.q, &s.qd);
            let rho = data.o_t_ee.translation.vector;
            let tv = data.tool_velocity;
            let v = Vector3::new(tv[0], tv[1], tv[2]);
            let mut st = ToolState {
                rho,
                v,
                distance: [0.0; MAX_OBSTACLES],
                h: [0.0; MAX_OBSTACLES],
            };
            for (i, o) in obstacles.iter().enumerate().take(MAX_OBSTACLES) {
                let Obstacle::Sphere(sp) = o;
                st.distance[i] = (rho - Vector3::from(sp.center)).norm();
                st.h[i] = barrier_value(sp, a_br, &rho, &v);
            }
            st
        })
        .collect()
}

fn panic_message(p: Box<dyn std::any::Any + Send>) -> String {
    p.downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown cause".into())
}

/// Runs the guided experiment and its unperturbed twin (`with_operator: false`), on two threads.
///
/// `progress` is called on the calling thread with the fraction of the simulation done: 0 at the
/// start, ½ when the first run has finished, 1 when both have ([`run`] has no per-step hook, so
/// the steps in between are not reported).
pub fn simulate(
    scenario: &Scenario,
    mut progress: impl FnMut(f64),
) -> Result<Simulation, OutputError> {
    let start = Instant::now();
    progress(0.0);
    let guided_opt = RunOptions::default();
    let unguided_opt = RunOptions {
        with_operator: false,
        ..RunOptions::default()
    };
    let (guided, unguided) = std::thread::scope(|s| {
        let (tx, rx) = std::sync::mpsc::channel::<()>();
        let tx2 = tx.clone();
        let hg = s.spawn(move || {
            let r = run(scenario, &guided_opt);
            let _ = tx.send(());
            r
        });
        let hu = s.spawn(move || {
            let r = run(scenario, &unguided_opt);
            let _ = tx2.send(());
            r
        });
        // Ends when both have sent or both senders are gone (a panicking run drops its sender).
        let mut done = 0;
        while done < 2 && rx.recv().is_ok() {
            done += 1;
            progress(done as f64 / 2.0);
        }
        (hg.join(), hu.join())
    });
    let guided = guided.map_err(|p| OutputError::Panicked {
        run: "guided",
        message: panic_message(p),
    })??;
    let unguided = unguided.map_err(|p| OutputError::Panicked {
        run: "unguided",
        message: panic_message(p),
    })??;
    let settings = scenario.file.controller.clone();
    let obstacles = scenario.obstacles.clone();
    let guided_tool = tool_states(
        &scenario.plant_model,
        &guided.samples,
        &obstacles,
        settings.a_br,
    );
    let unguided_tool = tool_states(
        &scenario.plant_model,
        &unguided.samples,
        &obstacles,
        settings.a_br,
    );
    Ok(Simulation {
        guided,
        unguided,
        guided_tool,
        unguided_tool,
        obstacles,
        settings,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

/// The columns of `log.csv` for `obstacles` obstacles, in order (see `docs/log-columns.md`).
///
/// The per-obstacle columns carry the suffix `_i` (0-based, as `obstacles[i]` in the scenario)
/// only when there are several obstacles.
pub fn log_columns(obstacles: usize) -> Vec<String> {
    let mut c: Vec<String> = vec!["t".into()];
    let six = |c: &mut Vec<String>, p: &str| c.extend((1..=6).map(|j| format!("{p}{j}")));
    for p in ["q", "qd", "tau", "tau_un", "tau_nom"] {
        six(&mut c, p);
    }
    for p in ["rho", "rho_un", "v"] {
        c.extend(["x", "y", "z"].iter().map(|a| format!("{p}_{a}")));
    }
    for i in 0..obstacles {
        let sfx = if obstacles > 1 {
            format!("_{i}")
        } else {
            String::new()
        };
        for n in ["dist", "h", "b_cbf"] {
            c.push(format!("{n}{sfx}"));
        }
        c.extend((1..=6).map(|j| format!("a_cbf{j}{sfx}")));
    }
    for p in ["kd", "u", "du", "k", "d"] {
        six(&mut c, p);
    }
    for n in [
        "stiffness_share",
        "tank_energy",
        "p_d",
        "p_k",
        "alpha",
        "lyapunov_v",
        "lyapunov_h",
    ] {
        c.push(n.into());
    }
    six(&mut c, "fext");
    six(&mut c, "fext_hat");
    for n in ["active", "status", "flags", "qp_time_ns", "step_time_ns"] {
        c.push(n.into());
    }
    c
}

/// Writes `log.csv`: a header (see [`log_columns`]) and one row per guided control step. Numbers
/// are the shortest text that reads back to the same `f64` (`{}`, or `{:e}` below 1e-5 and from
/// 1e16 in magnitude); `NaN` where a value
/// does not exist (the twin's columns past its end, the barrier row of a step that faulted before
/// computing it).
pub fn write_log_csv(path: &Path, sim: &Simulation) -> Result<(), OutputError> {
    let file = std::fs::File::create(path).map_err(io_error(path))?;
    let mut w = BufWriter::with_capacity(1 << 20, file);
    write_log(&mut w, sim).map_err(io_error(path))?;
    w.flush().map_err(io_error(path))
}

/// Writes one number as the shortest text that reads back to the same `f64`: `{}` (plain
/// decimal) for `0` and magnitudes in `[1e-5, 1e16)`, `{:e}` (e.g. `8.6e-23`) outside, where the
/// plain form would spell out dozens of zeros.
fn number<W: Write>(w: &mut W, x: f64) -> std::io::Result<()> {
    let a = x.abs();
    if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
        write!(w, "{x}")
    } else {
        write!(w, "{x:e}")
    }
}

/// Writes `,x` for each number.
fn f<W: Write>(w: &mut W, xs: &[f64]) -> std::io::Result<()> {
    for x in xs {
        w.write_all(b",")?;
        number(w, *x)?;
    }
    Ok(())
}

fn write_log<W: Write>(w: &mut W, sim: &Simulation) -> std::io::Result<()> {
    let m = sim.obstacles.len().min(MAX_OBSTACLES);
    writeln!(w, "{}", log_columns(m).join(","))?;
    let nan3 = [f64::NAN; 3];
    let nan6 = [f64::NAN; 6];
    for (k, (s, tool)) in sim.guided.samples.iter().zip(&sim.guided_tool).enumerate() {
        let r = &s.record;
        let twin = sim.unguided.samples.get(k);
        let twin_tool = sim.unguided_tool.get(k);
        number(w, r.time)?;
        f(w, s.q.as_slice())?;
        f(w, s.qd.as_slice())?;
        f(w, s.tau.as_slice())?;
        f(w, twin.map_or(&nan6[..], |t| t.tau.as_slice()))?;
        f(w, s.tau_nominal.as_slice())?;
        f(w, tool.rho.as_slice())?;
        f(w, twin_tool.map_or(&nan3[..], |t| t.rho.as_slice()))?;
        f(w, tool.v.as_slice())?;
        for i in 0..m {
            f(w, &[tool.distance[i], tool.h[i]])?;
            if i < r.obstacles {
                f(w, &[r.b_cbf[i]])?;
                f(w, r.a_cbf[i].as_slice())?;
            } else {
                f(w, &[f64::NAN])?;
                f(w, &nan6)?;
            }
        }
        f(w, r.kd.as_slice())?;
        f(w, r.u.as_slice())?;
        f(w, r.du.as_slice())?;
        f(w, r.k_prime.diagonal().as_slice())?;
        f(w, r.d_prime.diagonal().as_slice())?;
        f(
            w,
            &[
                r.stiffness_share,
                r.tank_energy,
                r.p_d,
                r.p_k,
                r.alpha,
                r.lyapunov_v,
                r.lyapunov_h,
            ],
        )?;
        f(w, s.fext.as_slice())?;
        f(w, r.fext_hat.as_slice())?;
        writeln!(
            w,
            ",{},{},{},{},{}",
            u8::from(r.active()),
            r.status.as_str(),
            r.flags,
            s.timing.qp_ns,
            s.step_ns
        )?;
    }
    Ok(())
}

/// A finite number as JSON, anything else as `null`.
fn num(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// p50, p99 and max of a list of durations (nearest-rank percentiles), `null`s (and a note) if
/// empty or all zero (not measured).
fn percentiles(mut v: Vec<u32>) -> Value {
    if v.iter().all(|x| *x == 0) {
        return json!({"p50": null, "p99": null, "max": null, "note": "not measured"});
    }
    v.sort_unstable();
    let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    json!({"p50": rank(0.50), "p99": rank(0.99), "max": v[v.len() - 1]})
}

/// Merges the steps whose status is [`StepStatus::Constrained`] into intervals `[t0, t1]`: `t0` is
/// the time of the first step of a run of consecutive constrained steps, `t1` the time of its last
/// plus `dt` (its command holds until then), so the lengths add up to the active time.
pub fn active_intervals(samples: &[Sample], dt: f64) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    let mut prev_active = false;
    for s in samples {
        let a = s.record.active();
        let t = s.record.time;
        if a {
            match (prev_active, out.last_mut()) {
                (true, Some(iv)) => iv[1] = t + dt,
                _ => out.push([t, t + dt]),
            }
        }
        prev_active = a;
    }
    out
}

/// Smallest margin `‖Δρ‖ − D_s` over the obstacles and steps: (margin, step index, obstacle).
fn min_margin(tools: &[ToolState], obstacles: &[Obstacle]) -> Option<(f64, usize, usize)> {
    let mut best: Option<(f64, usize, usize)> = None;
    for (k, t) in tools.iter().enumerate() {
        for (i, o) in obstacles.iter().enumerate().take(MAX_OBSTACLES) {
            let m = t.distance[i] - sphere_of(o).1;
            if best.is_none_or(|b| m < b.0) {
                best = Some((m, k, i));
            }
        }
    }
    best
}

fn min_h(tools: &[ToolState], obstacles: usize) -> Option<(f64, usize)> {
    let m = obstacles.min(MAX_OBSTACLES);
    tools
        .iter()
        .enumerate()
        .flat_map(|(k, t)| t.h[..m].iter().map(move |h| (*h, k)))
        .fold(None, |b: Option<(f64, usize)>, (h, k)| match b {
            Some(b) if b.0 <= h => Some(b),
            _ => Some((h, k)),
        })
}

fn verdict(value: bool, reason: String) -> Value {
    json!({"value": value, "reason": reason})
}

fn mm(x: f64) -> String {
    format!("{:+.2} mm", x * 1e3)
}

/// The summary of a simulation as JSON (see the field list in `docs/log-columns.md`), with the
/// verdicts:
/// - `safe`: no step with `‖Δρ‖ < D_s − 1 mm` for any obstacle, every commanded torque finite, no
///   step in a fault status and the plant integrated to the end;
/// - `passive`: the tank never below `δ` and no step flagged `tank_limit` or
///   `decomposition_failed`.
///
/// Each verdict is `{value, reason}`; a failing reason names the first time it failed.
pub fn summary(sim: &Simulation, scenario: &Scenario) -> Value {
    let s = &sim.guided.samples;
    let dt = sim.settings.dt;
    let n = s.len();
    let m = sim.obstacles.len().min(MAX_OBSTACLES);
    let delta = sim.settings.tank.lower_bound;
    let expected_steps = (scenario.file.duration / dt).round() as usize;

    let margin = min_margin(&sim.guided_tool, &sim.obstacles);
    let margin_un = min_margin(&sim.unguided_tool, &sim.obstacles);
    let h = min_h(&sim.guided_tool, m);
    let h_un = min_h(&sim.unguided_tool, m);
    let intervals = active_intervals(s, dt);
    let active_steps = s.iter().filter(|x| x.record.active()).count();

    // K' and D' exist only for steps that did not fault (a fault's record holds zeros).
    let regular = || {
        s.iter()
            .filter(|x| !matches!(x.record.status, StepStatus::Fault(_)))
    };
    let k_trans = || regular().flat_map(|x| (0..3).map(move |i| x.record.k_prime[(i, i)]));
    let k_min = k_trans().fold(f64::INFINITY, f64::min);
    let k_max = k_trans().fold(f64::NEG_INFINITY, f64::max);
    let d_max = regular()
        .flat_map(|x| (0..3).map(move |i| x.record.d_prime[(i, i)]))
        .fold(f64::NEG_INFINITY, f64::max);
    let (tank_min, tank_min_k) = s
        .iter()
        .enumerate()
        .map(|(k, x)| (x.record.tank_energy, k))
        .fold((f64::INFINITY, 0), |b, c| if c.0 < b.0 { c } else { b });
    let max_abs_tau = s.iter().map(|x| x.tau.amax()).fold(0.0, f64::max);
    let max_rate = s
        .iter()
        .map(|x| x.record.max_torque_rate)
        .fold(0.0, f64::max);
    let effort_steps = s
        .iter()
        .filter(|x| x.record.flags.contains(StepFlag::EffortLimit))
        .count();
    let qp_ns = percentiles(s.iter().map(|x| x.timing.qp_ns).collect());
    let step_ns = percentiles(s.iter().map(|x| x.step_ns).collect());
    let flags = s
        .iter()
        .fold(StepFlags::default(), |a, x| a | x.record.flags);
    let flags_seen: Vec<String> = flags.iter().map(|f| f.as_str().to_string()).collect();
    let mut statuses: BTreeMap<&str, usize> = BTreeMap::new();
    for x in s {
        *statuses.entry(x.record.status.as_str()).or_default() += 1;
    }

    // Verdict `safe`.
    let time_of = |k: usize| s.get(k).map_or(k as f64 * dt, |x| x.record.time);
    let intrusion = sim.guided_tool.iter().enumerate().find_map(|(k, t)| {
        (0..m).find_map(|i| {
            let gap = t.distance[i] - sphere_of(&sim.obstacles[i]).1;
            (gap < -SAFE_TOLERANCE_M).then_some((k, i, gap))
        })
    });
    let non_finite = s.iter().position(|x| !x.tau.iter().all(|v| v.is_finite()));
    let fault = s
        .iter()
        .position(|x| matches!(x.record.status, StepStatus::Fault(_)));
    let mut unsafe_reasons = Vec::new();
    if let Some((k, i, gap)) = intrusion {
        unsafe_reasons.push(format!(
            "at t = {:.3} s the tool was {:.2} mm inside the D_s sphere of obstacle {i} (tolerance {} mm)",
            time_of(k),
            -gap * 1e3,
            SAFE_TOLERANCE_M * 1e3
        ));
    }
    if let Some(k) = non_finite {
        unsafe_reasons.push(format!(
            "non-finite torque commanded at t = {:.3} s",
            time_of(k)
        ));
    }
    if let Some(k) = fault {
        unsafe_reasons.push(format!(
            "step at t = {:.3} s ended in status {}",
            time_of(k),
            s[k].record.status.as_str()
        ));
    }
    if let Some(k) = sim.guided.plant_failure {
        unsafe_reasons.push(format!(
            "the plant integration failed at t = {:.3} s; the run stopped there",
            time_of(k)
        ));
    } else if n < expected_steps {
        unsafe_reasons.push(format!("only {n} of {expected_steps} steps were simulated"));
    }
    let safe = if unsafe_reasons.is_empty() {
        let closest = match margin {
            Some((g, k, i)) => format!(
                "closest approach {} from the D_s sphere{} at t = {:.3} s",
                mm(g),
                if m > 1 {
                    format!(" of obstacle {i}")
                } else {
                    String::new()
                },
                time_of(k)
            ),
            None => "no obstacles".into(),
        };
        verdict(
            true,
            format!(
                "{closest} (limit −{} mm); all {n} commands finite; no fault",
                SAFE_TOLERANCE_M * 1e3
            ),
        )
    } else {
        verdict(false, unsafe_reasons.join("; "))
    };

    // Verdict `passive`.
    let below = s
        .iter()
        .position(|x| x.record.tank_energy < delta - TANK_TOLERANCE_J);
    let flagged = |flag: StepFlag| {
        let first = s.iter().position(|x| x.record.flags.contains(flag));
        let count = s.iter().filter(|x| x.record.flags.contains(flag)).count();
        first.map(|k| (k, count))
    };
    let mut passive_reasons = Vec::new();
    if let Some(k) = below {
        passive_reasons.push(format!(
            "the tank fell below δ = {delta} J at t = {:.3} s ({} J)",
            time_of(k),
            s[k].record.tank_energy
        ));
    }
    for (flag, name, what) in [
        (
            StepFlag::TankLimit,
            "tank_limit",
            "the tank could not pay for the stiffness variation",
        ),
        (
            StepFlag::DecompositionFailed,
            "decomposition_failed",
            "no passive stiffness/damping variation explained the correction",
        ),
    ] {
        if let Some((k, count)) = flagged(flag) {
            passive_reasons.push(format!(
                "{what}: first {name} at t = {:.3} s ({count} steps)",
                time_of(k)
            ));
        }
    }
    let passive = if passive_reasons.is_empty() {
        verdict(
            true,
            format!(
                "tank ≥ δ = {delta} J throughout (min {tank_min:.4} J at t = {:.3} s); no step \
                 flagged tank_limit or decomposition_failed",
                time_of(tank_min_k)
            ),
        )
    } else {
        verdict(false, passive_reasons.join("; "))
    };

    let obstacles: Vec<Value> = sim
        .obstacles
        .iter()
        .map(|o| {
            let (c, ds) = sphere_of(o);
            json!({"shape": "sphere", "center_m": [c.x, c.y, c.z], "safety_distance_m": ds})
        })
        .collect();
    let mut out = Map::new();
    let mut put = |k: &str, v: Value| {
        out.insert(k.to_string(), v);
    };
    put("name", json!(scenario.file.name));
    put(
        "scenario",
        json!({"name": scenario.file.name, "source": scenario.source,
               "description": scenario.file.description}),
    );
    put("form", json!(sim.form()));
    put("seed", json!(scenario.file.seed));
    put("dt_s", num(dt));
    put("steps", json!(n));
    put("duration_s", num(n as f64 * dt));
    put("obstacles", json!(obstacles));
    put("min_h", num(h.map_or(f64::NAN, |x| x.0)));
    put("min_h_time_s", h.map_or(Value::Null, |x| num(time_of(x.1))));
    put("min_margin_m", margin.map_or(Value::Null, |x| num(x.0)));
    put(
        "min_margin_time_s",
        margin.map_or(Value::Null, |x| num(time_of(x.1))),
    );
    put(
        "active_intervals",
        json!(intervals
            .iter()
            .map(|iv| [num(iv[0]), num(iv[1])])
            .collect::<Vec<_>>()),
    );
    put("active_steps", json!(active_steps));
    put("active_time_s", num(active_steps as f64 * dt));
    put(
        "k_nominal",
        json!(sim.settings.stiffness[..3]
            .iter()
            .map(|k| num(*k))
            .collect::<Vec<_>>()),
    );
    put("k_min", num(k_min));
    put("k_max", num(k_max));
    put("d_max", num(d_max));
    put("min_tank_energy", num(tank_min));
    put("delta", num(delta));
    put("max_abs_tau", num(max_abs_tau));
    put("max_abs_tau_rate", num(max_rate));
    put("effort_limit_exceeded_steps", json!(effort_steps));
    put("qp_time_ns", qp_ns);
    put("step_time_ns", step_ns);
    put("flags_seen", json!(flags_seen));
    put("statuses_seen", json!(statuses));
    put("k_c", num(sim.guided.k_c));
    put("wall_s", num(sim.wall_s));
    put(
        "plant_failure_time_s",
        sim.guided
            .plant_failure
            .map_or(Value::Null, |k| num(time_of(k))),
    );
    put(
        "unguided",
        json!({
            "min_margin_m": margin_un.map_or(Value::Null, |x| num(x.0)),
            "min_margin_time_s": margin_un.map_or(Value::Null, |x| num(time_of(x.1))),
            "min_h": h_un.map_or(Value::Null, |x| num(x.0)),
            "active_time_s": num(sim.unguided.samples.iter().filter(|x| x.record.active()).count() as f64 * dt),
        }),
    );
    put("safe", safe);
    put("passive", passive);
    Value::Object(out)
}

/// Whether both verdicts of a [`summary`] hold.
pub fn verdicts_hold(summary: &Value) -> bool {
    ["safe", "passive"].iter().all(|k| {
        summary
            .get(k)
            .and_then(|v| v.get("value"))
            .and_then(Value::as_bool)
            == Some(true)
    })
}

/// Writes the summary as pretty JSON.
pub fn write_summary_json(path: &Path, summary: &Value) -> Result<(), OutputError> {
    let mut text = serde_json::to_string_pretty(summary).map_err(|e| OutputError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    text.push('\n');
    std::fs::write(path, text).map_err(io_error(path))
}

/// The data of Figs. 2–5. `τ_un` of Fig. 5 is the paper's "unmodified input torque", the nominal
/// impedance at the same state ([`Sample::tau_nominal`], `K' = K`); `ρ_un` of Fig. 2 is the twin's
/// path (held at its last value if the twin stopped early).
pub fn figure_data(sim: &Simulation) -> FigureData {
    let s = &sim.guided.samples;
    let m = sim.obstacles.len().min(MAX_OBSTACLES);
    let arr = |v: &Vector3<f64>| [v.x, v.y, v.z];
    let last_un = sim.unguided_tool.last().map_or([0.0; 3], |t| arr(&t.rho));
    FigureData {
        t: s.iter().map(|x| x.record.time).collect(),
        rho: sim.guided_tool.iter().map(|t| arr(&t.rho)).collect(),
        rho_un: (0..s.len())
            .map(|k| sim.unguided_tool.get(k).map_or(last_un, |t| arr(&t.rho)))
            .collect(),
        obstacles: sim
            .obstacles
            .iter()
            .take(m)
            .map(|o| {
                let (c, ds) = sphere_of(o);
                (arr(&c), ds)
            })
            .collect(),
        h: (0..m)
            .map(|i| sim.guided_tool.iter().map(|t| t.h[i]).collect())
            .collect(),
        fext: s
            .iter()
            .map(|x| std::array::from_fn(|i| x.fext[i]))
            .collect(),
        k_diag: s
            .iter()
            .map(|x| std::array::from_fn(|i| x.record.k_prime[(i, i)]))
            .collect(),
        tau: (0..6)
            .map(|j| s.iter().map(|x| x.tau[j]).collect())
            .collect(),
        tau_un: (0..6)
            .map(|j| s.iter().map(|x| x.tau_nominal[j]).collect())
            .collect(),
        active_intervals: active_intervals(s, sim.settings.dt),
    }
}

/// Writes Figs. 2–5 (when `figures` is true and there is an obstacle to draw) and `report.html`
/// into `dir`; returns the figure files and the report's path.
pub fn write_figures_and_report(
    dir: &Path,
    sim: &Simulation,
    summary: &Value,
    figures: bool,
) -> Result<(Vec<PathBuf>, PathBuf), OutputError> {
    let files = if figures && !sim.obstacles.is_empty() && !sim.guided.samples.is_empty() {
        write_figures(&figure_data(sim), dir)?
    } else {
        Vec::new()
    };
    let report = write_report(dir, summary, &files)?;
    Ok((files, report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 0.5 s: the hand grasps at once and pulls the tool toward a sphere 10 cm beside its start
    /// (5 cm margin).
    const SHORT: &str = r#"
name = "short"
duration = 0.5
[[obstacles]]
shape = "sphere"
center_from_start = [0.0, 0.1, 0.0]
safety_distance = 0.05
[operator.hand]
grasp = 0.0
release = 0.5
ramp = 0.1
target = { obstacle = 0 }
"#;

    #[test]
    fn header_has_the_documented_columns() {
        let c = log_columns(1);
        assert_eq!(c.len(), 103);
        let expected = "t,q1,q2,q3,q4,q5,q6,qd1,qd2,qd3,qd4,qd5,qd6,tau1,tau2,tau3,tau4,tau5,tau6,\
            tau_un1,tau_un2,tau_un3,tau_un4,tau_un5,tau_un6,tau_nom1,tau_nom2,tau_nom3,tau_nom4,\
            tau_nom5,tau_nom6,rho_x,rho_y,rho_z,rho_un_x,rho_un_y,rho_un_z,v_x,v_y,v_z,dist,h,b_cbf,\
            a_cbf1,a_cbf2,a_cbf3,a_cbf4,a_cbf5,a_cbf6,kd1,kd2,kd3,kd4,kd5,kd6,u1,u2,u3,u4,u5,u6,\
            du1,du2,du3,du4,du5,du6,k1,k2,k3,k4,k5,k6,d1,d2,d3,d4,d5,d6,stiffness_share,\
            tank_energy,p_d,p_k,alpha,lyapunov_v,lyapunov_h,fext1,fext2,fext3,fext4,fext5,fext6,\
            fext_hat1,fext_hat2,fext_hat3,fext_hat4,fext_hat5,fext_hat6,active,status,flags,\
            qp_time_ns,step_time_ns";
        assert_eq!(c.join(","), expected);
        let c2 = log_columns(2);
        assert_eq!(c2.len(), 103 + 9);
        assert_eq!(&c2[40..43], ["dist_0", "h_0", "b_cbf_0"]);
        assert_eq!(c2[48], "a_cbf6_0");
        assert_eq!(&c2[49..52], ["dist_1", "h_1", "b_cbf_1"]);
        assert_eq!(log_columns(0).len(), 103 - 9);
    }

    #[test]
    fn short_run_log_and_summary() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let mut seen = Vec::new();
        let sim = simulate(&sc, |p| seen.push(p)).unwrap();
        assert_eq!(seen, [0.0, 0.5, 1.0]);
        assert_eq!(sim.guided.samples.len(), 500);
        assert_eq!(sim.unguided.samples.len(), 500);

        let dir = std::env::temp_dir().join(format!("safeteach-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.csv");
        write_log_csv(&path, &sim).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 501);
        assert_eq!(lines[0], log_columns(1).join(","));
        for l in &lines[1..] {
            assert_eq!(l.split(',').count(), 103, "{l}");
        }
        // Numbers read back exactly.
        let row: Vec<&str> = lines[101].split(',').collect();
        let s = &sim.guided.samples[100];
        assert_eq!(row[0].parse::<f64>().unwrap(), s.record.time);
        assert_eq!(row[1].parse::<f64>().unwrap(), s.q[0]);
        assert_eq!(row[97].parse::<f64>().unwrap(), s.record.fext_hat[5]);
        assert_eq!(row[98], if s.record.active() { "1" } else { "0" });
        assert_eq!(row[99], s.record.status.as_str());
        assert_eq!(row[101].parse::<u32>().unwrap(), s.timing.qp_ns);
        let _ = std::fs::remove_dir_all(&dir);

        let v = summary(&sim, &sc);
        assert_eq!(v["steps"], 500);
        assert_eq!(v["form"], "exact");
        assert_eq!(v["scenario"]["name"], "short");
        assert!((v["duration_s"].as_f64().unwrap() - 0.5).abs() < 1e-12);
        // The push is stopped: constrained steps, a stiffened spring, and no intrusion.
        let active = v["active_time_s"].as_f64().unwrap();
        assert!(active > 0.0, "{v:#}");
        let total: f64 = v["active_intervals"]
            .as_array()
            .unwrap()
            .iter()
            .map(|iv| iv[1].as_f64().unwrap() - iv[0].as_f64().unwrap())
            .sum();
        assert!((total - active).abs() < 1e-9);
        assert!(v["min_margin_m"].as_f64().unwrap() > -SAFE_TOLERANCE_M);
        assert!(v["k_max"].as_f64().unwrap() > 250.0);
        // K' stays positive definite (it may soften an axis as well as stiffen one).
        let k_min = v["k_min"].as_f64().unwrap();
        assert!(k_min > 0.0 && k_min <= 250.0);
        assert_eq!(v["safe"]["value"], true, "{v:#}");
        assert_eq!(v["passive"]["value"], true, "{v:#}");
        assert!(verdicts_hold(&v));
        // Without the push the tool stays farther away.
        assert!(
            v["unguided"]["min_margin_m"].as_f64().unwrap() > v["min_margin_m"].as_f64().unwrap()
        );
        assert_eq!(v["statuses_seen"]["constrained"], v["active_steps"]);
        let st = &v["step_time_ns"];
        assert!(st["p50"].as_u64().unwrap() <= st["p99"].as_u64().unwrap());
        assert!(st["p99"].as_u64().unwrap() <= st["max"].as_u64().unwrap());

        let fd = figure_data(&sim);
        fd.validate().unwrap();
        assert_eq!(fd.tau_un[2][100], s.tau_nominal[2]);
    }

    #[test]
    fn numbers_read_back_exactly() {
        for x in [
            0.0,
            -0.0,
            1.0,
            0.1,
            -2.356194490192345,
            8.625116388603422e-23,
            1e-5,
            9.99e-6,
            1e16,
            1.0762711900580677e17,
            f64::MIN_POSITIVE,
            f64::MAX,
        ] {
            let mut v = Vec::new();
            number(&mut v, x).unwrap();
            let t = String::from_utf8(v).unwrap();
            assert_eq!(t.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{t}");
            assert!(t.len() <= 24, "{t}");
        }
        let mut v = Vec::new();
        number(&mut v, f64::NAN).unwrap();
        assert_eq!(v, b"NaN");
    }

    #[test]
    fn intervals_merge_consecutive_steps() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let sim = simulate(&sc, |_| {}).unwrap();
        let mut samples: Vec<Sample> = sim.guided.samples[..6].to_vec();
        for (k, s) in samples.iter_mut().enumerate() {
            s.record.time = k as f64 * 0.001;
            s.record.status = if [1, 2, 4].contains(&k) {
                StepStatus::Constrained
            } else {
                StepStatus::Nominal
            };
        }
        let iv = active_intervals(&samples, 0.001);
        assert_eq!(iv.len(), 2);
        assert!((iv[0][0] - 0.001).abs() < 1e-15 && (iv[0][1] - 0.003).abs() < 1e-15);
        assert!((iv[1][0] - 0.004).abs() < 1e-15 && (iv[1][1] - 0.005).abs() < 1e-15);
    }

    #[test]
    fn verdicts_fail_with_reasons() {
        let sc = Scenario::from_str(SHORT, "short.toml", None).unwrap();
        let mut sim = simulate(&sc, |_| {}).unwrap();
        // An intrusion of 2 mm at step 300 and a tank_limit flag at step 200.
        let Obstacle::Sphere(sp) = sim.obstacles[0];
        sim.guided_tool[300].distance[0] = sp.safety_distance - 0.002;
        sim.guided.samples[200]
            .record
            .flags
            .insert(StepFlag::TankLimit);
        let v = summary(&sim, &sc);
        assert_eq!(v["safe"]["value"], false);
        let r = v["safe"]["reason"].as_str().unwrap();
        assert!(
            r.contains("t = 0.300 s") && r.contains("2.00 mm inside"),
            "{r}"
        );
        assert_eq!(v["passive"]["value"], false);
        let r = v["passive"]["reason"].as_str().unwrap();
        assert!(r.contains("tank_limit at t = 0.200 s"), "{r}");
        assert!(!verdicts_hold(&v));
    }
}
