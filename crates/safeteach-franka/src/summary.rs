//! `summary.json` and `report.html` of a session on the robot.

use crate::error::{io_error, TeachError};
use crate::model_check::ModelComparison;
use crate::plan::TeachScenario;
use crate::session::TeachOptions;
use crate::writer::WriterStats;
use franka::FciVersion;
use serde::{Deserialize, Serialize};
use std::path::Path;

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

/// `summary.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeachSummary {
    /// Scenario name.
    pub scenario: String,
    /// Scenario file.
    pub source: String,
    /// Robot address.
    pub robot: String,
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
    /// Smallest margin to an obstacle (m; the controller's, from the measured `q`).
    pub min_margin_m: Option<f64>,
    /// Its time (s).
    pub min_margin_time_s: Option<f64>,
    /// Steps where the constraint changed the command.
    pub active_steps: usize,
    /// Intervals in which it did (s).
    pub active_intervals: Vec<(f64, f64)>,
    /// Steps by status.
    pub statuses: std::collections::BTreeMap<String, usize>,
    /// Smallest tank energy (J).
    pub min_tank_energy: Option<f64>,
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

impl TeachSummary {
    /// From the writer's statistics.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scenario: &TeachScenario,
        opts: &TeachOptions,
        version: FciVersion,
        comparison: Option<ModelComparison>,
        warnings: Vec<String>,
        stats: &WriterStats,
        dropped: u64,
        stop: StopReason,
        error: Option<&TeachError>,
    ) -> Self {
        let (cycles, duration_s) = match (stats.first_ms, stats.last_ms) {
            (Some(a), Some(b)) => (b - a + 1, (b - a) as f64 * 1e-3),
            _ => (0, 0.0),
        };
        let logged = stats.rows as u64;
        Self {
            scenario: scenario.file.name.clone(),
            source: scenario.source.clone(),
            robot: opts.address.clone(),
            fci: format!("{version:?}"),
            law: match opts.law {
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
            dropped,
            min_success_rate: stats.min_success_rate,
            rate_limited_steps: stats.rate_limited.len(),
            rate_limited_times_s: stats.rate_limited.iter().take(20).copied().collect(),
            min_margin_m: stats.min_margin.map(|m| m.0),
            min_margin_time_s: stats.min_margin.map(|m| m.1),
            active_steps: stats.active_steps,
            active_intervals: stats.active_intervals.clone(),
            statuses: stats.statuses.clone(),
            min_tank_energy: stats.min_tank,
            callback_ns: Percentiles::of(&stats.callback_ns),
            model_check: comparison.map(|c| ModelCheck {
                mass_relative: c.mass_relative,
                gravity_abs_nm: c.gravity_abs,
                agrees: c.agrees(),
            }),
            warnings,
            stop,
            error: error.map(|e| e.to_string()),
            exit_status: error.map_or(crate::error::exit::OK, TeachError::exit_status),
        }
    }

    /// Writes `summary.json` and `report.html` into `out`.
    pub fn write(&self, out: &Path) -> Result<(), TeachError> {
        let json = out.join("summary.json");
        let text = serde_json::to_string_pretty(self).map_err(|e| TeachError::Io {
            file: json.display().to_string(),
            source: std::io::Error::other(e),
        })?;
        std::fs::write(&json, text + "\n").map_err(io_error(&json))?;
        let html = out.join("report.html");
        std::fs::write(&html, self.report_html()).map_err(io_error(&html))
    }

    /// A self-contained HTML page with the summary.
    pub fn report_html(&self) -> String {
        let esc = |s: &str| {
            s.replace('&', "&amp;")
                .replace('<', "&lt;")
                .replace('>', "&gt;")
        };
        let mm = |x: Option<f64>| x.map_or("—".into(), |m| format!("{:+.2} mm", m * 1e3));
        let rows = [
            ("scenario", format!("{} ({})", self.scenario, self.source)),
            (
                "robot",
                format!("{} (FCI {}), law {}", self.robot, self.fci, self.law),
            ),
            (
                "cycles",
                format!(
                    "{} logged of {} ({:.2} %), {} dropped; {:.3} s",
                    self.logged,
                    self.cycles,
                    self.logged_share * 100.0,
                    self.dropped,
                    self.duration_s
                ),
            ),
            (
                "min margin",
                format!(
                    "{} (at t = {:?} s)",
                    mm(self.min_margin_m),
                    self.min_margin_time_s
                ),
            ),
            (
                "active",
                format!(
                    "{} steps in {} intervals",
                    self.active_steps,
                    self.active_intervals.len()
                ),
            ),
            (
                "limit_rate",
                format!("changed the command in {} steps", self.rate_limited_steps),
            ),
            (
                "callback",
                format!(
                    "p50 {} ns, p99 {} ns, p99.9 {} ns, max {} ns",
                    self.callback_ns.p50,
                    self.callback_ns.p99,
                    self.callback_ns.p999,
                    self.callback_ns.max
                ),
            ),
            (
                "stop",
                format!(
                    "{:?}{} (exit status {})",
                    self.stop,
                    self.error
                        .as_ref()
                        .map_or(String::new(), |e| format!(": {e}")),
                    self.exit_status
                ),
            ),
            ("warnings", self.warnings.join("; ")),
        ];
        let body: String = rows
            .iter()
            .map(|(k, v)| format!("<tr><th>{}</th><td>{}</td></tr>\n", esc(k), esc(v)))
            .collect();
        format!(
            "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\
             <title>safeteach teach: {}</title><style>body{{font-family:sans-serif;margin:2em}}\
             th{{text-align:left;padding-right:1em;vertical-align:top}}</style></head><body>\n\
             <h1>safeteach teach: {}</h1>\n<table>\n{body}</table>\n\
             <p>log.csv has one row per control cycle (columns in docs/franka.md).</p>\n\
             </body></html>\n",
            esc(&self.scenario),
            esc(&self.scenario)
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
