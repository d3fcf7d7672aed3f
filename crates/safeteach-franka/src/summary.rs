//! `summary.json` and `report.html` of a session on the robot: `simulate`'s
//! [`Summary`] (the same keys, the same safety and passivity verdicts, recomputed from the
//! logged cycles after the run) with the robot's own facts in the key `robot`, and
//! `simulate`'s report with Figs. 2–5 and a section on the robot.

use crate::error::{io_error, TeachError};
use crate::model_check::ModelComparison;
use crate::plan::TeachScenario;
use crate::session::TeachOptions;
use crate::writer::WriterStats;
use franka::FciVersion;
use safeteach::{Obstacle, Settings, StepFlag, StepFlags, StepStatus, MAX_OBSTACLES};
use safeteach_sim::figures::{write_figures, FigureData};
use safeteach_sim::summary::{
    active_intervals, obstacle_summaries, passivity, Interval, MinMargin,
    Percentiles as SimPercentiles, ScenarioInfo, StiffnessRange, Summary, TwinSummary, Verdict,
};
use safeteach_sim::truth::RunTruth;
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
    /// The law (`controller`, or the plumbing tests' `joint_damping`).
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
/// definitions): the safety verdict is [`RunTruth::safety`] of the tool states recomputed from
/// the logged `q`, `q̇` with the controller's model; a motion that a robot error ended counts
/// as the simulator's plant failure (at the last logged cycle).
pub fn run_summary(stats: &WriterStats, f: &SessionFacts<'_>) -> Summary {
    let s = &stats.samples;
    let settings: &Settings = &f.scenario.file.controller;
    let dt = settings.dt;
    let n = s.len();
    let bodies = vec!["tool".to_string()];
    let failure = f.error.map(|_| n.saturating_sub(1)).filter(|_| n > 0);
    let truth = RunTruth::from_tools(&stats.tools, s, f.obstacles, &bodies, failure, n);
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
        let name = if stats.controller {
            x.record.status.as_str().to_string()
        } else {
            "joint_damping".to_string()
        };
        *statuses_seen.entry(name).or_default() += 1;
    }
    let obstacles = obstacle_summaries(f.obstacles, &truth);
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
        obstacles,
        min_h: truth.min_h.and_then(|b| finite(b.h)),
        min_h_time_s: truth.min_h.and_then(|b| finite(b.time_s)),
        closest: MinMargin::of(truth.closest, &bodies),
        active_intervals: active_intervals(s, dt)
            .into_iter()
            .map(|[a, b]| Interval(a, b))
            .collect(),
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
        delta: settings.tank.lower_bound,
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
            reason: safety.reason(),
        },
        passive: if stats.controller {
            passivity(s, settings.tank.lower_bound)
        } else {
            Verdict {
                value: false,
                reason: "the plumbing law (joint damping) has no energy tank".into(),
            }
        },
    }
}

/// The data of Figs. 2–5 from the logged cycles. No twin runs on a robot: `ρ_un` of Fig. 2 is
/// the reference path `ρ_d`; the wrench of Fig. 4 is the estimate `F̂_ext` (a robot does not
/// know the true one); `τ_un` of Fig. 5 is the nominal impedance's torque, as in `simulate`.
pub fn figure_data(
    stats: &WriterStats,
    obstacles: &[Obstacle],
    velocities: &[[f64; 3]],
    dt: f64,
) -> FigureData {
    let s = &stats.samples;
    let m = obstacles.len().min(MAX_OBSTACLES);
    FigureData {
        t: s.iter().map(|x| x.record.time).collect(),
        rho: stats
            .tools
            .iter()
            .map(|t| [t.rho.x, t.rho.y, t.rho.z])
            .collect(),
        rho_un: stats.reference.clone(),
        obstacles: obstacles.iter().take(m).copied().collect(),
        obstacle_velocities: velocities.iter().take(m).copied().collect(),
        h: (0..m)
            .map(|i| stats.tools.iter().map(|t| t.h[i]).collect())
            .collect(),
        fext: s
            .iter()
            .map(|x| std::array::from_fn(|i| x.record.fext_hat[i]))
            .collect(),
        k_diag: s
            .iter()
            .map(|x| std::array::from_fn(|i| x.record.k_prime[(i, i)]))
            .collect(),
        tau: (0..7)
            .map(|j| s.iter().map(|x| x.tau[j]).collect())
            .collect(),
        tau_un: (0..7)
            .map(|j| s.iter().map(|x| x.tau_nominal[j]).collect())
            .collect(),
        active_intervals: active_intervals(s, dt),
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
            law: match f.opts.law {
                crate::law::LawChoice::Controller => "controller".into(),
                crate::law::LawChoice::JointDamping(_) => "joint_damping".into(),
            },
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
            rate_limited_steps: stats.rate_limited.len(),
            rate_limited_times_s: stats.rate_limited.iter().take(20).copied().collect(),
            callback_ns: Percentiles::of(&stats.callback_ns),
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
        let (figures, why): (Vec<PathBuf>, Option<String>) =
            if !stats.controller || obstacles.is_empty() || stats.samples.is_empty() {
                (
                    Vec::new(),
                    Some("the session had no obstacle or no controller step".into()),
                )
            } else {
                let d = figure_data(stats, obstacles, velocities, self.run.dt_s);
                match write_figures(&d, out) {
                    Ok(f) => (f, None),
                    Err(e) => (Vec::new(), Some(format!("they could not be drawn: {e}"))),
                }
            };
        let html = out.join("report.html");
        let text = self
            .report_html(&figures, why.as_deref())
            .map_err(|e| TeachError::Io {
                file: html.display().to_string(),
                source: std::io::Error::other(e.to_string()),
            })?;
        std::fs::write(&html, text).map_err(io_error(&html))
    }

    /// `simulate`'s report of [`TeachSummary::run`] with the figures, retitled for the robot,
    /// with a section on the robot before "What was run".
    /// `no_figures` says why there are none.
    pub fn report_html(
        &self,
        figures: &[PathBuf],
        no_figures: Option<&str>,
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
            &(self.robot_section(no_figures) + "<h2>What was run</h2>"),
            1,
        ))
    }

    /// The report's section on the robot.
    fn robot_section(&self, no_figures: Option<&str>) -> String {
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
            None => "<p id=\"robot-figures\">On the robot there is no unguided twin: in Fig. 2 \
                     the dashed path labelled ρ<sub>un</sub> is the reference path \
                     ρ<sub>d</sub>; Fig. 4 shows the estimated wrench F̂<sub>ext</sub> (the true \
                     one is not known); τ<sub>un</sub> of Fig. 5 is the nominal impedance’s \
                     torque at the measured state, as in a simulation. The tool’s path, \
                     distances and h are recomputed from the logged q, q̇ with the controller’s \
                     model. The twin’s row of the headline numbers is empty.</p>\n"
                .to_string(),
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
    use super::Percentiles;

    #[test]
    fn percentiles_by_nearest_rank() {
        let v: Vec<u32> = (1..=1000).rev().collect();
        let p = Percentiles::of(&v);
        assert_eq!((p.p50, p.p99, p.p999, p.max), (500, 990, 999, 1000));
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
    }
}
