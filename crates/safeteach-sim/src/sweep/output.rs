//! What a sweep writes: `runs.csv`, `sweep.json`, the replay scenarios under `replay/` and the
//! plots ([`super::plots`]).

use super::draw::drawn_file;
use super::statuses::{status_names, NON_FAULT_BITS};
use super::{RunRow, SweepError, SweepResult};
use crate::scenario::ScenarioFile;
use crate::truth::SAFE_TOLERANCE_M;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

impl SweepResult {
    /// The content of `sweep.json`.
    pub fn summary_json(&self, command_line: &str) -> Value {
        let stats = self.stats();
        let forms: Vec<Value> = stats
            .iter()
            .map(|s| {
                let worst: Vec<Value> = s
                    .worst
                    .iter()
                    .map(|&i| {
                        let r = &self.rows[i];
                        json!({
                            "index": r.index,
                            "seed": r.seed,
                            "min_margin_m": fin(r.min_margin),
                            "min_margin_time_s": fin(r.min_margin_time),
                            "min_h": fin(r.min_h),
                            "violation": r.violation,
                            "max_abs_tau_nm": fin(r.max_tau),
                            "flags": r.flags.to_string(),
                            "replay": replay_name(r),
                        })
                    })
                    .collect();
                json!({
                    "form": s.form.as_str(),
                    "runs": s.runs,
                    "violations": s.violations,
                    "violation_rate": fin(s.rate),
                    "violation_rate_upper_95": fin(s.rate_upper),
                    "min_margin_m": { "min": fin(s.min_margin), "p5": fin(s.p5_margin), "median": fin(s.median_margin) },
                    "max_abs_tau_nm": fin(s.max_tau),
                    "max_effort_ratio": fin(s.max_effort_ratio),
                    "effort_limit_runs": s.effort_limit_runs,
                    "max_abs_tau_rate_nm_s": fin(s.max_torque_rate),
                    "torque_rate_limit_runs": s.torque_rate_runs,
                    "fault_runs": s.fault_runs,
                    "min_joint_margin_rad": fin(s.min_joint_margin),
                    "position_limit_runs": s.position_limit_runs,
                    "max_joint_speed_ratio": fin(s.max_speed_ratio),
                    "velocity_limit_runs": s.velocity_limit_runs,
                    "not_passive_runs": s.not_passive_runs,
                    "flags_seen": s.flags.to_string(),
                    "worst": worst,
                })
            })
            .collect();
        let first = self.options.forms[0];
        let corr: Vec<Value> = self
            .correlations(first)
            .into_iter()
            .map(|(n, r)| json!({ "parameter": n, "spearman": r }))
            .collect();
        json!({
            "scenario": self.scenario,
            "source": self.source,
            "command_line": command_line,
            "runs": self.options.runs,
            "base_seed": self.options.seed,
            "seed_rule": "seed_i = splitmix64(splitmix64(base_seed) ^ i); `safeteach simulate SCENARIO --seed seed_i` replays draw i",
            "duration_s": self.options.duration,
            "forms": forms,
            "invalid_draws": self.invalid.iter().map(|d| json!({"index": d.index, "seed": d.seed, "reason": d.reason})).collect::<Vec<_>>(),
            "violation_definition": format!("a step with ‖Δρ‖ < D_s − {} mm (true plant state), a non-finite state or command, a fault, a plant failure, or a run that stopped early", SAFE_TOLERANCE_M * 1e3),
            "spearman_with_min_margin": { "form": first.as_str(), "parameters": corr },
            "throughput_runs_per_s": self.throughput(),
            "wall_s": self.wall_s,
            "threads": self.threads,
            "sweep_spec": serde_json::to_value(&self.spec).unwrap_or(Value::Null),
        })
    }
}

fn fin(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// File name of the replay scenario of a run (under `replay/` of the output directory).
pub fn replay_name(r: &RunRow) -> String {
    format!("replay/{}-seed-{}.toml", r.form.as_str(), r.seed)
}

/// Writes `runs.csv`, `sweep.json`, the replay scenarios ([`write_rows_and_replays`]) and the
/// plots ([`super::plots`]) into `dir`. Returns the paths written.
pub fn write_outputs(
    res: &SweepResult,
    file: &ScenarioFile,
    dir: &Path,
    command_line: &str,
    plots: bool,
) -> Result<Vec<PathBuf>, SweepError> {
    let mut out = write_rows_and_replays(res, file, dir)?;
    let json_path = dir.join("sweep.json");
    let text = serde_json::to_string_pretty(&res.summary_json(command_line)).unwrap_or_default();
    std::fs::write(&json_path, text + "\n").map_err(|e| SweepError::Write {
        path: json_path.clone(),
        reason: e.to_string(),
    })?;
    out.push(json_path);
    if plots {
        let paths = super::plots::write_plots(res, dir).map_err(|e| SweepError::Write {
            path: dir.to_path_buf(),
            reason: e.to_string(),
        })?;
        out.extend(paths);
    }
    Ok(out)
}

/// Writes `runs.csv` and, under `replay/`, the scenarios of the worst runs, of the violating runs
/// and of the runs with a fault status (at most 100 of each) into `dir`. Returns the paths written.
pub fn write_rows_and_replays(
    res: &SweepResult,
    file: &ScenarioFile,
    dir: &Path,
) -> Result<Vec<PathBuf>, SweepError> {
    let werr = |p: &Path| {
        let p = p.to_path_buf();
        move |e: std::io::Error| SweepError::Write {
            path: p,
            reason: e.to_string(),
        }
    };
    std::fs::create_dir_all(dir.join("replay")).map_err(werr(dir))?;
    let mut out = Vec::new();
    let csv = dir.join("runs.csv");
    res.write_csv(&csv)?;
    out.push(csv);
    let mut replay: Vec<usize> = res.stats().iter().flat_map(|s| s.worst.clone()).collect();
    replay.extend(
        (0..res.rows.len())
            .filter(|&i| res.rows[i].violation)
            .take(100),
    );
    replay.extend(
        (0..res.rows.len())
            .filter(|&i| res.rows[i].statuses & !NON_FAULT_BITS != 0)
            .take(100),
    );
    replay.sort_unstable();
    replay.dedup();
    for i in replay {
        let r = &res.rows[i];
        let (f, _) = drawn_file(
            file,
            &res.spec,
            &res.source,
            r.seed,
            res.options.duration,
            Some(r.form),
        )?;
        let body = toml::to_string(&f).map_err(|e| SweepError::Write {
            path: dir.join(replay_name(r)),
            reason: e.to_string(),
        })?;
        let p = dir.join(replay_name(r));
        let head = format!(
            "# Draw {} (seed {}) of the sweep of `{}`, form {}: min margin {:.5} m at t = {:.3} s{}{}.\n\
             # Replay: safeteach simulate {}\n",
            r.index,
            r.seed,
            res.scenario,
            r.form.as_str(),
            r.min_margin,
            r.min_margin_time,
            if r.violation { ", VIOLATION" } else { "" },
            if r.statuses & !NON_FAULT_BITS != 0 { format!(", statuses {}", status_names(r.statuses)) } else { String::new() },
            p.display()
        );
        std::fs::write(&p, head + &body).map_err(werr(&p))?;
        out.push(p);
    }
    Ok(out)
}
