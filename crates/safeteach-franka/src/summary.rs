//! `summary.json` and `report.html` of a session on the robot: `simulate`'s
//! [`Summary`] (the same keys, the same safety and passivity verdicts, recomputed from the
//! logged cycles after the run) with the robot's own facts in the key `robot`, and
//! `simulate`'s report with Figs. 2–5 and a section on the robot.

use crate::error::{io_error, TeachError};
use crate::model_check::ModelComparison;
use crate::plan::TeachScenario;
use crate::session::TeachOptions;
use crate::writer::{FigureSeries, WriterStats};
use franka::FciVersion;
use nalgebra::Vector3;
use safeteach::barrier::shape::signed_distance;
use safeteach::{Obstacle, Settings, MAX_OBSTACLES};
use safeteach_sim::figures::{write_figures, FigureData};
use safeteach_sim::summary::{Percentiles as SimPercentiles, RunParts, Summary, Verdict};
use safeteach_sim::truth::StepAt;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
/// Why the motion ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The duration was reached.
    Duration,
    /// Ctrl-C.
    CtrlC,
    /// The robot aborted, or the connection was lost.
    Error,
}

/// Percentiles of the callback's wall time (ns).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: u32,
    /// 99th percentile.
    pub p99: u32,
    /// 99.9th percentile.
    pub p999: u32,
    /// Largest.
    pub max: u32,
}

impl Percentiles {
    /// Of a sample (nearest rank).
    pub fn of(xs: &[u32]) -> Self {
        if xs.is_empty() {
            return Self::default();
        }
        let mut v = xs.to_vec();
        v.sort_unstable();
        let at = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Self {
            p50: at(0.5),
            p99: at(0.99),
            p999: at(0.999),
            max: v[v.len() - 1],
        }
    }
}

/// The model comparison at the start.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelCheck {
    /// `‖M_robot − M‖_F / ‖M_robot‖_F`.
    pub mass_relative: f64,
    /// `max_j |G_robot,j − G_j|` (Nm).
    pub gravity_abs_nm: f64,
    /// Within the tolerances.
    pub agrees: bool,
}

/// What only a session on the robot has: the key `robot` of `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RobotSummary {
    /// Robot address.
    pub address: String,
    /// FCI version (`V10` FR3, `V5` Panda).
    pub fci: String,
    /// The law (`controller`, or the plumbing tests' `joint_damping` and `constant_torque`).
    pub law: String,
    /// Robot time from the first to the last logged cycle (s).
    pub duration_s: f64,
    /// Control cycles of the robot over that time (1 ms each).
    pub cycles: u64,
    /// Cycles logged.
    pub logged: u64,
    /// `logged / cycles`.
    pub logged_share: f64,
    /// Records dropped because the ring was full.
    pub dropped: u64,
    /// Smallest `control_command_success_rate` the robot reported.
    pub min_success_rate: Option<f64>,
    /// Steps where franka-rs's `limit_rate` changed the command.
    pub rate_limited_steps: usize,
    /// Their first times (s), at most 20.
    pub rate_limited_times_s: Vec<f64>,
    /// Callback wall time (ns).
    pub callback_ns: Percentiles,
    /// Model comparison at the start.
    pub model_check: Option<ModelCheck>,
    /// Warnings given at the start.
    pub warnings: Vec<String>,
    /// Why the motion ended.
    pub stop: StopReason,
    /// The error that ended it.
    pub error: Option<String>,
    /// The exit status of the command.
    pub exit_status: u8,
}

/// `summary.json`: `simulate`'s [`Summary`] (its keys at the top level; `unguided`, the twin a
/// robot does not have, holds nulls) and the robot's facts under `robot`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeachSummary {
    /// What `simulate`'s summary has.
    #[serde(flatten)]
    pub run: Summary,
    /// What only the robot has.
    pub robot: RobotSummary,
}

/// `Some(x)` for a finite `x`.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// What [`TeachSummary::new`] is made of besides the writer's statistics.
pub struct SessionFacts<'a> {
    /// The scenario.
    pub scenario: &'a TeachScenario,
    /// The options.
    pub opts: &'a TeachOptions,
    /// The FCI version.
    pub version: FciVersion,
    /// The model comparison at the start.
    pub comparison: Option<ModelComparison>,
    /// Warnings given at the start.
    pub warnings: Vec<String>,
    /// The obstacles as anchored at the start, and their velocities (m/s).
    pub obstacles: &'a [Obstacle],
    /// `k_C` of (54) (`None` for the plumbing law).
    pub k_c: Option<f64>,
    /// Records dropped because the ring was full.
    pub dropped: u64,
    /// Why the motion ended.
    pub stop: StopReason,
    /// The error that ended it.
    pub error: Option<&'a TeachError>,
    /// Wall time of the session's torque loop (s).
    pub wall_s: f64,
}

/// `simulate`'s summary of the logged cycles ([`safeteach_sim::summary::summary`]'s
/// definitions, by the same accumulators, fed every cycle by the writer): the safety verdict
/// is [`safeteach_sim::truth::RunTruth::safety`] of the tool states recomputed from the logged
/// `q`, `q̇` with the controller's model; a motion that a robot error ended counts as the
/// simulator's plant failure (at the last logged cycle).
pub fn run_summary(stats: &WriterStats, f: &SessionFacts<'_>) -> Summary {
    let settings: &Settings = &f.scenario.file.controller;
    let n = stats.rows;
    let failure = match (f.error, stats.last_time) {
        (Some(_), Some(time_s)) if n > 0 => Some(StepAt {
            step: n - 1,
            time_s,
        }),
        _ => None,
    };
    let truth = stats.truth.clone().finish(failure, n);
    let rs = &stats.records;
    let mut summary = Summary::of_run(RunParts {
        file: &f.scenario.file,
        source: &f.scenario.source,
        settings,
        obstacles: f.obstacles,
        truth: &truth,
        records: rs,
        limits: &stats.limits,
        steps: n,
        qp_time_ns: SimPercentiles::of(stats.qp_ns.iter().copied().collect()),
        step_time_ns: SimPercentiles::of(stats.callback_ns.iter().copied().collect()),
        k_c: f.k_c.and_then(finite),
        wall_s: f.wall_s,
    });
    if !stats.controller {
        // The plumbing law has no controller records: its steps are one status, and no tank.
        summary.statuses_seen = [("joint_damping".to_string(), n)]
            .into_iter()
            .filter(|_| n > 0)
            .collect();
        summary.passive = Verdict {
            value: false,
            reason: "the plumbing law (joint damping) has no energy tank".into(),
        };
    }
    summary
}

/// At most this many buckets of consecutive cycles make the figures' data
/// ([`figure_cycles`]).
pub const FIGURE_BUCKETS: usize = 2048;

/// The cycles the figures are drawn from: all of them up to [`FIGURE_BUCKETS`] cycles; beyond,
/// the cycles are cut into [`FIGURE_BUCKETS`] buckets of equal length and each keeps its first
/// and last cycle and, for every series a figure draws (each coordinate of `ρ` and `ρ_d`, `h`
/// and the distance of `ρ` and of `ρ_d` to each obstacle, `F̂_ext` and `K'` x, y, z, and each
/// joint's `τ` and `τ_un`), the cycle of its minimum and of its maximum. So every peak and dip
/// a figure shows, and the closest approaches it marks, are drawn at their cycle and value;
/// the figures' own decimation ([`safeteach_sim::figures`]) then works on these cycles. The
/// number of cycles is bounded (at most `2 + 2·(26 + 3·obstacles)` per bucket, in practice far
/// fewer: extremes coincide), however long the session.
pub fn figure_cycles(
    fs: &FigureSeries,
    obstacles: &[Obstacle],
    velocities: &[[f64; 3]],
) -> Vec<usize> {
    let n = fs.rows.len();
    if n <= FIGURE_BUCKETS {
        return (0..n).collect();
    }
    let m = fs.obstacles.min(obstacles.len());
    let at = |i: usize, t: f64| {
        let v = velocities.get(i).copied().unwrap_or([0.0; 3]);
        obstacles[i].translated(&(Vector3::from(v) * t))
    };
    let gap = |i: usize, t: f64, p: [f64; 3]| signed_distance(&at(i, t), &Vector3::from(p)).phi;
    let mut keep = Vec::new();
    let mut series = Vec::new();
    for b in 0..FIGURE_BUCKETS {
        let lo = b * n / FIGURE_BUCKETS;
        let hi = (b + 1) * n / FIGURE_BUCKETS;
        // (smallest, its cycle, largest, its cycle) of each series.
        series.clear();
        for k in lo..hi {
            let r = fs.rows.get(k);
            let rho_d = r.rho_d.map(f64::from);
            let values = r
                .rho
                .iter()
                .copied()
                .chain(rho_d)
                .chain(
                    r.fext
                        .iter()
                        .chain(&r.k)
                        .chain(&r.tau)
                        .chain(&r.tau_nominal)
                        .map(|x| f64::from(*x)),
                )
                .chain((0..m).map(|i| fs.h(k, i)))
                .chain((0..m).map(|i| gap(i, r.t, r.rho)))
                .chain((0..m).map(|i| gap(i, r.t, rho_d)));
            if k == lo {
                series.extend(values.map(|v| (v, k, v, k)));
            } else {
                for (s, v) in series.iter_mut().zip(values) {
                    if v < s.0 {
                        (s.0, s.1) = (v, k);
                    }
                    if v > s.2 {
                        (s.2, s.3) = (v, k);
                    }
                }
            }
        }
        keep.push(lo);
        keep.extend(series.iter().flat_map(|s| [s.1, s.3]));
        keep.push(hi - 1);
    }
    keep.sort_unstable();
    keep.dedup();
    keep
}

/// The data of Figs. 2–5 from the cycles [`figure_cycles`] selects. No twin runs on a robot:
/// `ρ_un` of Fig. 2 is the reference path `ρ_d`; the wrench of Fig. 4 is the estimate `F̂_ext`
/// (a robot does not know the true one); `τ_un` of Fig. 5 is the nominal impedance's torque,
/// as in `simulate`.
pub fn figure_data(
    stats: &WriterStats,
    obstacles: &[Obstacle],
    velocities: &[[f64; 3]],
) -> FigureData {
    let fs = &stats.figures;
    let m = obstacles.len().min(MAX_OBSTACLES).min(fs.obstacles);
    let ks = figure_cycles(fs, &obstacles[..m], velocities);
    let rows: Vec<_> = ks.iter().map(|&k| fs.rows.get(k)).collect();
    let six = |v: &[f32; 3]| std::array::from_fn(|i| if i < 3 { f64::from(v[i]) } else { 0.0 });
    FigureData {
        t: rows.iter().map(|r| r.t).collect(),
        rho: rows.iter().map(|r| r.rho).collect(),
        rho_un: rows.iter().map(|r| r.rho_d.map(f64::from)).collect(),
        obstacles: obstacles.iter().take(m).copied().collect(),
        obstacle_velocities: velocities.iter().take(m).copied().collect(),
        h: (0..m)
            .map(|i| ks.iter().map(|&k| fs.h(k, i)).collect())
            .collect(),
        fext: rows.iter().map(|r| six(&r.fext)).collect(),
        k_diag: rows.iter().map(|r| six(&r.k)).collect(),
        tau: (0..7)
            .map(|j| rows.iter().map(|r| f64::from(r.tau[j])).collect())
            .collect(),
        tau_un: (0..7)
            .map(|j| rows.iter().map(|r| f64::from(r.tau_nominal[j])).collect())
            .collect(),
        active_intervals: stats.records.intervals.intervals.clone(),
        clearance: Vec::new(),
    }
}

/// The end of the simulator's caption of Figs. 2, 4 and 5, and what the figure shows on the
/// robot instead of the twin's and the simulated operator's data.
const CAPTION_NOTES: [(&str, &str); 3] = [
    (
        "the black ring marks the closest approach.",
        "On the robot no unguided twin runs: the dashed path labelled ρ<sub>un</sub> is the \
         reference path ρ<sub>d</sub>.",
    ),
    (
        "outside these intervals K′ = K.",
        "On the robot the force is the estimate F̂<sub>ext</sub> from τ̂<sub>ext</sub> (the true \
         one is not known).",
    ),
    (
        "for each joint j, throughout the experiment.",
        "On the robot τ<sub>un</sub> is the nominal impedance’s torque at the measured state.",
    ),
];

impl TeachSummary {
    /// From the writer's statistics and the session's facts.
    pub fn new(stats: &WriterStats, f: &SessionFacts<'_>) -> Self {
        let (cycles, duration_s) = match (stats.first_ms, stats.last_ms) {
            (Some(a), Some(b)) => (b - a + 1, (b - a) as f64 * 1e-3),
            _ => (0, 0.0),
        };
        let logged = stats.rows as u64;
        let robot = RobotSummary {
            address: f.opts.address.clone(),
            fci: format!("{:?}", f.version),
            law: f.opts.law.name().into(),
            duration_s,
            cycles,
            logged,
            logged_share: if cycles == 0 {
                0.0
            } else {
                logged as f64 / cycles as f64
            },
            dropped: f.dropped,
            min_success_rate: stats.min_success_rate,
            rate_limited_steps: stats.rate_limited_steps,
            rate_limited_times_s: stats.rate_limited_times.clone(),
            callback_ns: Percentiles::of(&stats.callback_ns.iter().copied().collect::<Vec<_>>()),
            model_check: f.comparison.map(|c| ModelCheck {
                mass_relative: c.mass_relative,
                gravity_abs_nm: c.gravity_abs,
                agrees: c.agrees(),
            }),
            warnings: f.warnings.clone(),
            stop: f.stop,
            error: f.error.map(|e| e.to_string()),
            exit_status: f
                .error
                .map_or(crate::error::exit::OK, TeachError::exit_status),
        };
        Self {
            run: run_summary(stats, f),
            robot,
        }
    }

    /// Writes `summary.json`, Figs. 2–5 (when there is an obstacle and a controller step to
    /// draw) and `report.html` into `out`.
    pub fn write(
        &self,
        out: &Path,
        stats: &WriterStats,
        obstacles: &[Obstacle],
        velocities: &[[f64; 3]],
    ) -> Result<(), TeachError> {
        let json = out.join("summary.json");
        let text = serde_json::to_value(self)
            .and_then(|v| serde_json::to_string_pretty(&v))
            .map_err(|e| TeachError::Io {
                file: json.display().to_string(),
                source: std::io::Error::other(e),
            })?;
        std::fs::write(&json, text + "\n").map_err(io_error(&json))?;
        // A figure that cannot be drawn leaves the report without it (and says why); the
        // summary and the log are written all the same.
        let mut drawn = 0;
        let (figures, why): (Vec<PathBuf>, Option<String>) =
            if !stats.controller || obstacles.is_empty() || stats.rows == 0 {
                (
                    Vec::new(),
                    Some("the session had no obstacle or no controller step".into()),
                )
            } else {
                let d = figure_data(stats, obstacles, velocities);
                drawn = d.len();
                match write_figures(&d, out) {
                    Ok(f) => (f, None),
                    Err(e) => (Vec::new(), Some(format!("they could not be drawn: {e}"))),
                }
            };
        let html = out.join("report.html");
        let text = self
            .report_html(&figures, why.as_deref(), drawn)
            .map_err(|e| TeachError::Io {
                file: html.display().to_string(),
                source: std::io::Error::other(e.to_string()),
            })?;
        std::fs::write(&html, text).map_err(io_error(&html))
    }

    /// `simulate`'s report of [`TeachSummary::run`] with the figures, retitled for the robot,
    /// with a section on the robot before "What was run".
    /// `no_figures` says why there are none; `drawn` is the number of cycles they are drawn
    /// from ([`figure_cycles`]).
    pub fn report_html(
        &self,
        figures: &[PathBuf],
        no_figures: Option<&str>,
        drawn: usize,
    ) -> Result<String, safeteach_sim::figures::FigureError> {
        let page = safeteach_sim::report::render_html(
            &self.run,
            figures,
            &safeteach_sim::report::utc_now(),
        )?;
        let mut page = page
            .replacen("safeteach simulation report", "safeteach robot report", 1)
            .replacen("<h1>Simulation report: ", "<h1>Robot report: ", 1)
            .replacen(" s simulated.", " s on the robot.", 1);
        // What the figures show on the robot, at the end of the captions of Figs. 2, 4 and 5.
        for (end, note) in CAPTION_NOTES {
            page = page.replacen(end, &format!("{end} <i class=\"robot-note\">{note}</i>"), 1);
        }
        Ok(page.replacen(
            "<h2>What was run</h2>",
            &(self.robot_section(no_figures, drawn) + "<h2>What was run</h2>"),
            1,
        ))
    }

    /// The report's section on the robot.
    fn robot_section(&self, no_figures: Option<&str>, drawn: usize) -> String {
        let esc = |s: &str| {
            s.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        };
        let r = &self.robot;
        let rows = [
            (
                "robot",
                format!("{} (FCI {}), law {}", r.address, r.fci, r.law),
            ),
            (
                "cycles",
                format!(
                    "{} logged of {} ({:.2} %), {} dropped; {:.3} s of robot time",
                    r.logged,
                    r.cycles,
                    r.logged_share * 100.0,
                    r.dropped,
                    r.duration_s
                ),
            ),
            (
                "command success rate",
                r.min_success_rate
                    .map_or("—".into(), |x| format!("at least {x:.3}")),
            ),
            (
                "limit_rate",
                format!("changed the command in {} steps", r.rate_limited_steps),
            ),
            (
                "callback",
                format!(
                    "p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
                    r.callback_ns.p50, r.callback_ns.p99, r.callback_ns.p999, r.callback_ns.max
                ),
            ),
            (
                "model check",
                r.model_check
                    .map_or("not done (no model from the robot)".into(), |m| {
                        format!(
                            "mass matrix {:.2e} relative, gravity {:.3} Nm: {}",
                            m.mass_relative,
                            m.gravity_abs_nm,
                            if m.agrees { "agrees" } else { "disagrees" }
                        )
                    }),
            ),
            (
                "stop",
                format!(
                    "{:?}{} (exit status {})",
                    r.stop,
                    r.error.as_ref().map_or(String::new(), |e| format!(": {e}")),
                    r.exit_status
                ),
            ),
            ("warnings", r.warnings.join("; ")),
        ];
        let body: String = rows
            .iter()
            .map(|(k, v)| format!("<tr><th>{}</th><td>{}</td></tr>\n", esc(k), esc(v)))
            .collect();
        let note = match no_figures {
            None => format!(
                "<p id=\"robot-figures\">On the robot there is no unguided twin: in Fig. 2 \
                     the dashed path labelled ρ<sub>un</sub> is the reference path \
                     ρ<sub>d</sub>; Fig. 4 shows the estimated wrench F̂<sub>ext</sub> (the true \
                     one is not known); τ<sub>un</sub> of Fig. 5 is the nominal impedance’s \
                     torque at the measured state, as in a simulation. The tool’s path, \
                     distances and h are recomputed from the logged q, q̇ with the controller’s \
                     model. The twin’s row of the headline numbers is empty. {}</p>\n",
                if drawn as u64 >= r.logged {
                    "The figures draw every logged cycle.".to_string()
                } else {
                    format!(
                        "The figures draw {drawn} of the {} logged cycles: the session is cut \
                         into {FIGURE_BUCKETS} buckets of consecutive cycles, each keeping its \
                         first and last cycle and those where a drawn series (ρ, ρ<sub>d</sub>, \
                         h, the distances, F̂<sub>ext</sub>, K′, τ, τ<sub>un</sub>) has its \
                         minimum or maximum, so every peak and dip is drawn at its value; the \
                         numbers of the summary are computed from every cycle.",
                        r.logged
                    )
                }
            ),
            Some(why) => format!("<p id=\"robot-figures\">No figures: {}.</p>\n", esc(why)),
        };
        format!(
            "<h2 id=\"robot\">Robot</h2>\n<table class=\"run\">\n<tbody>\n{body}</tbody>\n</table>\n{note}\
             <p>log.csv has one row per control cycle: simulate’s columns without the twin’s \
             and the operator’s, then the robot’s (docs/franka.md).</p>\n"
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::LawChoice;
    use crate::record::{CycleRecord, RING_CAPACITY};
    use crate::session::bench::{callback, states, NEAR, READY};
    use crate::writer::{FigureRow, Truth, Writer, CHUNK};
    use safeteach::{FaultReason, StepFlag, StepFlags, StepRecord, StepStatus, StepTiming};
    use safeteach_dynamics::{Data, JointVec};
    use safeteach_sim::limits::LimitSpec;
    use safeteach_sim::run::Sample;
    use safeteach_sim::summary::{
        obstacle_summaries, Interval, MinMargin, ScenarioInfo, StiffnessRange, TwinSummary,
    };
    use safeteach_sim::truth::{RunTruth, ToolState};

    #[test]
    fn percentiles_by_nearest_rank() {
        let v: Vec<u32> = (1..=1000).rev().collect();
        let p = Percentiles::of(&v);
        assert_eq!((p.p50, p.p99, p.p999, p.max), (500, 990, 999, 1000));
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
    }

    /// `n` cycles of the callback on the states of `bench` (toward the first sphere of `NEAR`,
    /// constrained for part of the way), with `law`.
    fn cycles(law: LawChoice, n: usize) -> Vec<CycleRecord> {
        let (mut cb, mut consumer) = callback(law);
        let mut last = [0.0; 7];
        states(n)
            .into_iter()
            .map(|mut s| {
                s.tau_J_d = last;
                last = cb.cycle(&s).tau_J;
                consumer.pop().unwrap()
            })
            .collect()
    }

    /// `NEAR` anchored where `bench` starts, and the writer's [`Truth`] of it.
    fn near() -> (TeachScenario, Vec<Obstacle>, Vec<[f64; 3]>, Truth) {
        let sc = TeachScenario::from_str(NEAR, "near.toml", None).unwrap();
        let a = sc.anchor(&JointVec::<7>::from(READY)).unwrap();
        let truth = Truth {
            model: sc.model.clone(),
            obstacles: a.obstacles.clone(),
            velocities: a.obstacle_velocities.clone(),
            a_br: sc.file.controller.a_br,
        };
        let v = a
            .obstacle_velocities
            .iter()
            .map(|v| [v.x, v.y, v.z])
            .collect();
        (sc, a.obstacles, v, truth)
    }

    /// The writer thread's statistics of `records`, with its log in `dir`.
    fn through_the_writer(
        records: &[CycleRecord],
        sc: &TeachScenario,
        truth: &Truth,
    ) -> WriterStats {
        let dir = std::env::temp_dir().join(format!("safeteach-kept-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (mut producer, consumer) = rtrb::RingBuffer::new(RING_CAPACITY);
        let writer = Writer {
            log: dir.join("log.csv"),
            record: None,
            obstacles: truth.obstacles.len(),
            truth: truth.clone(),
            dt: sc.file.controller.dt,
            tank_lower_bound: sc.file.controller.tank.lower_bound,
            torque_rate_limit: sc.file.controller.torque_rate_limit,
        }
        .start(consumer)
        .unwrap();
        for r in records {
            while producer.push(*r).is_err() {
                std::thread::yield_now();
            }
        }
        drop(producer);
        let stats = writer.join().unwrap().unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        stats
    }

    /// What the writer kept of a cycle before it kept a bounded amount: the cycle as
    /// `simulate`'s [`Sample`].
    fn full_sample(r: &CycleRecord) -> Sample {
        let record = r.step.unwrap_or_else(|| StepRecord::empty(r.time));
        let j = |v: &[f64; 7]| std::array::from_fn(|k| if k < 7 { v[k] } else { 0.0 });
        Sample {
            record,
            timing: StepTiming { qp_ns: r.qp_ns },
            q: j(&r.q),
            qd: j(&r.dq),
            tau: j(&r.tau),
            tau_nominal: j(&r.tau_nominal),
            fext: record.fext_hat,
            step_ns: r.callback_ns,
        }
    }

    /// The summary as it was computed before the writer stopped keeping every cycle (the
    /// oracle of the test below): `simulate`'s definitions written out as folds over the full
    /// [`Sample`]s and [`ToolState`]s, and [`RunTruth::from_tools`] over the slices.
    fn full_memory_summary(
        samples: &[Sample],
        tools: &[ToolState],
        controller: bool,
        f: &SessionFacts<'_>,
    ) -> Summary {
        let s = samples;
        let settings = &f.scenario.file.controller;
        let dt = settings.dt;
        let n = s.len();
        let bodies = vec!["tool".to_string()];
        let failure = f.error.map(|_| n.saturating_sub(1)).filter(|_| n > 0);
        let truth = RunTruth::from_tools(tools, s, f.obstacles, &bodies, failure, n);
        let safety = truth.safety();
        let active_steps = s.iter().filter(|x| x.record.active()).count();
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
        let tank_min = s
            .iter()
            .map(|x| x.record.tank_energy)
            .fold(f64::INFINITY, |b, c| if c < b { c } else { b });
        let max_abs_tau = s
            .iter()
            .flat_map(|x| x.tau.iter())
            .fold(0.0, |m: f64, x| m.max(x.abs()));
        let max_rate = s
            .iter()
            .map(|x| x.record.max_torque_rate)
            .fold(0.0, f64::max);
        let flags = s
            .iter()
            .fold(StepFlags::default(), |a, x| a | x.record.flags);
        let mut statuses_seen = std::collections::BTreeMap::new();
        for x in s {
            let name = if controller {
                x.record.status.as_str().to_string()
            } else {
                "joint_damping".to_string()
            };
            *statuses_seen.entry(name).or_default() += 1;
        }
        // Active intervals and the passivity verdict as folds over the samples.
        let mut intervals: Vec<[f64; 2]> = Vec::new();
        let mut prev = false;
        for x in s {
            let (a, t) = (x.record.active(), x.record.time);
            if a {
                match (prev, intervals.last_mut()) {
                    (true, Some(iv)) => iv[1] = t + dt,
                    _ => intervals.push([t, t + dt]),
                }
            }
            prev = a;
        }
        let delta = settings.tank.lower_bound;
        // The limits verdict by its accumulator over the full samples (what is tested is that
        // the writer feeds it the cycles' measured q, q̇, commanded τ and rate).
        let mut limits = safeteach_sim::limits::LimitsBuilder::new(LimitSpec::new(
            f.scenario.model.limits(),
            settings.torque_rate_limit,
        ));
        for x in s {
            limits.push(x.record.time, &x.q, &x.qd, &x.tau, x.record.max_torque_rate);
        }
        // The steps beyond the arm's strength, as a fold over the samples (both verdicts).
        let mut beyond = safeteach_sim::summary::BeyondStrength::default();
        for x in s {
            beyond.push(&x.record);
        }
        let passive = if !controller {
            Verdict {
                value: false,
                reason: "the plumbing law (joint damping) has no energy tank".into(),
            }
        } else {
            let tol = safeteach_sim::summary::TANK_TOLERANCE_J;
            let (tmin, tmin_k) = s
                .iter()
                .enumerate()
                .map(|(k, x)| (x.record.tank_energy, k))
                .fold((f64::INFINITY, 0), |b, c| if c.0 < b.0 { c } else { b });
            let below = s.iter().position(|x| x.record.tank_energy < delta - tol);
            let flagged = |flag: StepFlag| {
                let first = s.iter().position(|x| x.record.flags.contains(flag));
                let count = s.iter().filter(|x| x.record.flags.contains(flag)).count();
                first.map(|k| (k, count))
            };
            let mut reasons = Vec::new();
            if let Some(k) = below {
                reasons.push(format!(
                    "the tank fell below δ = {delta} J at t = {:.3} s ({} J)",
                    s[k].record.time, s[k].record.tank_energy
                ));
            }
            if let Some((k, count)) = flagged(StepFlag::TankLimit) {
                let held = s
                    .iter()
                    .filter(|x| {
                        x.record.flags.contains(StepFlag::TankLimit)
                            && x.record.flags.contains(StepFlag::TorqueLimitActive)
                    })
                    .count();
                reasons.push(safeteach_sim::summary::tank_limit_reason(
                    s[k].record.time,
                    count,
                    held,
                    &beyond,
                ));
            }
            if reasons.is_empty() {
                let direct = match flagged(StepFlag::DecompositionFailed) {
                    Some((_, count)) => format!(
                        " ({count} steps without a variation (51) booked the correction's \
                         power directly)"
                    ),
                    None => String::new(),
                };
                Verdict {
                    value: true,
                    reason: format!(
                        "tank ≥ δ = {delta} J throughout (min {tmin:.4} J at t = {:.3} s); no \
                         step flagged tank_limit{direct}",
                        s.get(tmin_k).map_or(0.0, |x| x.record.time)
                    ),
                }
            } else {
                Verdict {
                    value: false,
                    reason: reasons.join("; "),
                }
            }
        };
        let file = &f.scenario.file;
        Summary {
            name: file.name.clone(),
            scenario: ScenarioInfo {
                name: file.name.clone(),
                source: f.scenario.source.clone(),
                description: file.description.clone(),
            },
            form: settings.form,
            seed: file.seed,
            dt_s: dt,
            steps: n,
            duration_s: n as f64 * dt,
            obstacles: obstacle_summaries(f.obstacles, &truth),
            min_h: truth.min_h.and_then(|b| finite(b.h)),
            min_h_time_s: truth.min_h.and_then(|b| finite(b.time_s)),
            closest: MinMargin::of(truth.closest, &bodies),
            active_intervals: intervals.iter().map(|&[a, b]| Interval(a, b)).collect(),
            active_steps,
            active_time_s: active_steps as f64 * dt,
            stiffness: StiffnessRange {
                k_nominal: [
                    settings.stiffness[0],
                    settings.stiffness[1],
                    settings.stiffness[2],
                ],
                k_min: finite(k_min),
                k_max: finite(k_max),
                d_max: finite(d_max),
            },
            min_tank_energy: finite(tank_min),
            delta,
            max_abs_tau: finite(max_abs_tau),
            max_abs_tau_rate: finite(max_rate),
            effort_limit_exceeded_steps: s
                .iter()
                .filter(|x| x.record.flags.contains(StepFlag::EffortLimit))
                .count(),
            qp_time_ns: SimPercentiles::of(s.iter().map(|x| x.timing.qp_ns).collect()),
            step_time_ns: SimPercentiles::of(s.iter().map(|x| x.step_ns).collect()),
            flags_seen: flags.iter().map(|f| f.as_str().to_string()).collect(),
            statuses_seen,
            k_c: f.k_c.and_then(finite),
            wall_s: f.wall_s,
            plant_failure_time_s: truth.plant_failure.and_then(|p| finite(p.time_s)),
            unguided: TwinSummary {
                closest: MinMargin::default(),
                min_h: None,
                active_time_s: 0.0,
            },
            safe: Verdict {
                value: safety.is_safe(),
                reason: {
                    // The relaxed obstacle rows, as a fold over the samples.
                    let relaxed: Vec<f64> = s
                        .iter()
                        .filter(|x| x.record.flags.contains(StepFlag::ObstacleRelaxed))
                        .map(|x| x.record.time)
                        .collect();
                    let intrusion = safety
                        .failures
                        .iter()
                        .any(|u| matches!(u, safeteach_sim::truth::Unsafe::Intrusion(_)));
                    let mut reason = match (intrusion, relaxed.first()) {
                        (true, Some(t)) => format!(
                            "{}; the obstacle rows were relaxed on {} steps from t = {t:.3} s \
                             (obstacle_relaxed): no command within the effort and rate limits \
                             could meet them: what pushed the arm there exceeded what it can \
                             resist within those limits",
                            safety.reason(),
                            relaxed.len()
                        ),
                        _ => safety.reason(),
                    };
                    if intrusion {
                        reason += &beyond.reason();
                    }
                    reason
                },
            },
            passive,
            limits: Some(limits.verdict()),
            min_joint_margin_rad: limits.closest.and_then(|c| finite(c.0)),
            max_joint_speed_ratio: limits.max_speed_ratio.and_then(|c| finite(c.0)),
        }
    }

    /// summary.json from what the writer keeps is, key for key and to the bit, the summary the
    /// full-memory path computes from every cycle kept whole: for the controller's cycles as
    /// the callback made them (a motion toward a sphere, constrained part of the way), for the
    /// same cycles with a tank_limit, beyond_strength and effort_limit flags, a fault, a
    /// non-finite torque and rate-limited steps written in (both verdicts fail) and a robot
    /// error ending the motion, and for the plumbing law.
    #[test]
    fn summary_json_from_the_kept_cycles_is_the_full_memory_one() {
        let (sc, obstacles, _, truth) = near();
        let controller = cycles(LawChoice::Controller, 2500);
        let mut broken = controller.clone();
        for (k, r) in broken.iter_mut().enumerate() {
            let s = r.step.as_mut().unwrap();
            if k == 700 {
                s.flags.insert(StepFlag::TankLimit);
            }
            if (650..=710).contains(&k) {
                s.flags.insert(StepFlag::BeyondStrength);
            }
            if k % 97 == 0 {
                s.flags.insert(StepFlag::EffortLimit);
            }
            if k == 1200 {
                s.status = StepStatus::Fault(FaultReason::Qp);
            }
            if k == 1500 {
                r.tau[2] = f64::NAN;
            }
            r.rate_limited = k % 31 == 0;
        }
        let plumbing = cycles(LawChoice::JointDamping(2.0), 1500);
        let error = TeachError::Recording {
            file: "x".into(),
            reason: "a stand-in for the robot's error".into(),
        };
        for (name, records, err) in [
            ("controller", &controller, None),
            ("edited", &broken, Some(&error)),
            ("plumbing", &plumbing, None),
        ] {
            let stats = through_the_writer(records, &sc, &truth);
            assert_eq!(stats.rows, records.len(), "{name}");
            let mut opts = TeachOptions::new("loopback", std::env::temp_dir());
            if name == "plumbing" {
                opts.law = LawChoice::JointDamping(2.0);
            }
            let facts = SessionFacts {
                scenario: &sc,
                opts: &opts,
                version: FciVersion::V10,
                comparison: None,
                warnings: Vec::new(),
                obstacles: &obstacles,
                k_c: Some(3.0),
                dropped: 0,
                stop: StopReason::Duration,
                error: err,
                wall_s: 1.5,
            };
            let kept = TeachSummary::new(&stats, &facts);

            // The full-memory route: every cycle whole, its tool state recomputed.
            let mut data = Data::new(&truth.model);
            let samples: Vec<Sample> = records.iter().map(full_sample).collect();
            let tools: Vec<ToolState> = records
                .iter()
                .map(|r| truth.tool_state(&mut data, &r.q, &r.dq, r.time))
                .collect();
            let limited: Vec<f64> = records
                .iter()
                .filter(|r| r.rate_limited)
                .map(|r| r.time)
                .collect();
            let callback: Vec<u32> = records.iter().map(|r| r.callback_ns).collect();
            let want = TeachSummary {
                run: full_memory_summary(&samples, &tools, name != "plumbing", &facts),
                robot: RobotSummary {
                    min_success_rate: records.iter().map(|r| r.success_rate).reduce(f64::min),
                    rate_limited_steps: limited.len(),
                    rate_limited_times_s: limited.iter().take(20).copied().collect(),
                    callback_ns: Percentiles::of(&callback),
                    ..kept.robot.clone()
                },
            };
            let json = |t: &TeachSummary| {
                serde_json::to_string_pretty(&serde_json::to_value(t).unwrap()).unwrap()
            };
            assert_eq!(json(&kept), json(&want), "{name}");
            assert_eq!(kept, want, "{name}");
            // What the cases exercise.
            let run = &kept.run;
            match name {
                "controller" => {
                    // The states of `bench` are prescribed (they do not follow the commands):
                    // the tool enters the sphere, so the safety verdict fails on an intrusion.
                    assert!(run.active_steps > 100 && run.passive.value, "{run:#?}");
                    assert!(run.safe.reason.contains("inside"), "{}", run.safe.reason);
                }
                "edited" => {
                    assert!(!run.safe.value && !run.passive.value, "{run:#?}");
                    assert!(
                        run.safe.reason.contains("fault:qp")
                            && run.safe.reason.contains("non-finite torque")
                    );
                    // Both routes name the push beyond the arm's strength in the passivity
                    // verdict (61 flagged steps).
                    assert!(
                        run.passive.reason.contains("on 61 steps from")
                            && run.passive.reason.contains("(beyond_strength)"),
                        "{}",
                        run.passive.reason
                    );
                    assert!(run.plant_failure_time_s.is_some());
                    assert!(
                        kept.robot.rate_limited_steps > 20
                            && kept.robot.rate_limited_times_s.len() == 20
                    );
                }
                _ => assert_eq!(
                    run.statuses_seen.keys().collect::<Vec<_>>(),
                    ["joint_damping"]
                ),
            }
        }
    }

    /// What the writer keeps grows by [`WriterStats::BYTES_PER_CYCLE`] and 8 bytes per obstacle
    /// a cycle, and nothing else: a minute of cycles (60 000, the controller's records of a
    /// real run repeated with the time running on) holds less than 10 MB, by the stores'
    /// capacities and by a counting allocator.
    #[test]
    fn a_minute_of_cycles_keeps_less_than_10_mb() {
        assert_eq!(std::mem::size_of::<FigureRow>(), 128);
        assert_eq!(WriterStats::BYTES_PER_CYCLE, 136);
        let (sc, obstacles, _, truth) = near();
        let m = obstacles.len();
        let base = cycles(LawChoice::Controller, 3000);
        let n = 60_000;
        let minute: Vec<CycleRecord> = (0..n)
            .map(|k| {
                let mut r = base[k % base.len()];
                r.time = k as f64 * 1e-3;
                r.robot_time_ms = 1000 + k as u64;
                if let Some(s) = r.step.as_mut() {
                    s.time = r.time;
                }
                r
            })
            .collect();
        let mut data = Data::new(&truth.model);
        let tools: Vec<ToolState> = minute
            .iter()
            .map(|r| truth.tool_state(&mut data, &r.q, &r.dq, r.time))
            .collect();
        let c = &sc.file.controller;
        let limits = LimitSpec::new(truth.model.limits(), c.torque_rate_limit);
        let mut stats = WriterStats::new(&obstacles, c.dt, c.tank.lower_bound, limits);
        let info = allocation_counter::measure(|| {
            for (r, t) in minute.iter().zip(&tools) {
                stats.add(r, t);
            }
        });
        let per_cycle = WriterStats::BYTES_PER_CYCLE + 8 * m;
        // At most one partly filled chunk per store (four stores) beyond the cycles' bytes,
        // and the lists of chunks.
        let slack = 4 * CHUNK * 128 + 4096;
        let held = stats.heap_bytes();
        assert!(held <= n * per_cycle + slack, "{held} bytes held");
        // Everything still allocated after the minute: the stores, the active intervals, the
        // rate-limited times, the status map.
        let retained = info.bytes_current as usize;
        assert!(
            retained >= held && retained <= held + 65_536,
            "{retained} retained, {held} held"
        );
        let mb = retained as f64 / 1e6;
        // The same minute as the writer kept it before: a full Sample, ToolState, ρ_d and
        // callback time per cycle, each in a Vec.
        let mut old = None;
        let full = allocation_counter::measure(|| {
            let mut data = Data::new(&truth.model);
            let mut samples = Vec::new();
            let mut kept_tools = Vec::new();
            let mut reference = Vec::new();
            let mut callback = Vec::new();
            for r in &minute {
                samples.push(full_sample(r));
                kept_tools.push(truth.tool_state(&mut data, &r.q, &r.dq, r.time));
                reference.push(r.reference_position);
                callback.push(r.callback_ns);
            }
            old = Some((samples, kept_tools, reference, callback));
        });
        drop(old);
        println!(
            "a minute of cycles ({m} obstacles): {mb:.2} MB kept ({held} bytes in the stores); \
             the full cycles kept before: {:.1} MB",
            full.bytes_current as f64 / 1e6
        );
        assert!(mb < 10.0, "{mb} MB per minute");
    }

    /// The figures' cycles of a long series keep every drawn series' extremes: the minimum and
    /// the maximum of each, and the first and the last cycle, are among the selected cycles.
    #[test]
    fn the_figures_keep_every_extreme() {
        let (sc, obstacles, velocities, truth) = near();
        let base = cycles(LawChoice::Controller, 3000);
        let n = 3 * FIGURE_BUCKETS + 777;
        let records: Vec<CycleRecord> = (0..n)
            .map(|k| {
                let mut r = base[k % base.len()];
                r.time = k as f64 * 1e-3;
                if let Some(s) = r.step.as_mut() {
                    s.time = r.time;
                }
                r
            })
            .collect();
        let mut data = Data::new(&truth.model);
        let c = &sc.file.controller;
        let limits = LimitSpec::new(truth.model.limits(), c.torque_rate_limit);
        let mut stats = WriterStats::new(&obstacles, c.dt, c.tank.lower_bound, limits);
        for r in &records {
            stats.add(r, &truth.tool_state(&mut data, &r.q, &r.dq, r.time));
        }
        let d = figure_data(&stats, &obstacles, &velocities);
        d.validate().unwrap();
        assert!(d.len() < n, "{} of {n}", d.len());
        assert_eq!(d.t[0], 0.0);
        assert_eq!(*d.t.last().unwrap(), (n - 1) as f64 * 1e-3);
        let ext = |v: &mut dyn Iterator<Item = f64>| {
            v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(x), b.max(x))
            })
        };
        let fs = &stats.figures;
        let all = |f: &dyn Fn(&FigureRow) -> f64| ext(&mut fs.rows.iter().map(f));
        let drawn = |v: &[f64]| ext(&mut v.iter().copied());
        for j in 0..7 {
            assert_eq!(drawn(&d.tau[j]), all(&|r| f64::from(r.tau[j])), "tau {j}");
            assert_eq!(
                drawn(&d.tau_un[j]),
                all(&|r| f64::from(r.tau_nominal[j])),
                "tau_un {j}"
            );
        }
        for i in 0..3 {
            let rho: Vec<f64> = d.rho.iter().map(|p| p[i]).collect();
            assert_eq!(drawn(&rho), all(&|r| r.rho[i]), "rho {i}");
            let f: Vec<f64> = d.fext.iter().map(|p| p[i]).collect();
            assert_eq!(drawn(&f), all(&|r| f64::from(r.fext[i])), "fext {i}");
            let k: Vec<f64> = d.k_diag.iter().map(|p| p[i]).collect();
            assert_eq!(drawn(&k), all(&|r| f64::from(r.k[i])), "k {i}");
        }
        for i in 0..obstacles.len() {
            let h_all = ext(&mut (0..n).map(|k| fs.h(k, i)));
            assert_eq!(drawn(&d.h[i]), h_all, "h {i}");
        }
        // The closest approach the figure marks is the summary's (the tool's margin to the
        // first sphere, computed from every cycle).
        let truth = stats.truth.clone().finish(None, n);
        let c = truth.closest_per_obstacle[0];
        assert!(
            d.t.contains(&c.time_s),
            "closest approach at {} s not drawn",
            c.time_s
        );
    }
}
