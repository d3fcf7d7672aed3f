//! `safeteach.simulate` and `safeteach.sweep`: the simulator of `safeteach-sim` on a scenario
//! file, with the interpreter released while it runs; the results as plain Python data.

use crate::convert::{from_json, value_error};
use pyo3::prelude::*;
use safeteach::DynamicsForm;
use safeteach_sim::log::write_log_csv;
use safeteach_sim::output::write_figures_and_report;
use safeteach_sim::scenario::Scenario;
use safeteach_sim::summary::{summary, write_summary_json};
use safeteach_sim::sweep::{sweep as run_sweep, SweepOptions};
use std::path::{Path, PathBuf};

/// The scenario at `path`, or the built-in egg experiment.
fn scenario(path: Option<&Path>) -> Result<Scenario, String> {
    match path {
        Some(p) => Scenario::from_path(p),
        None => Scenario::egg(),
    }
    .map_err(|e| e.to_string())
}

/// Runs a scenario file (`None`: the built-in egg experiment) with the operator and its
/// unperturbed twin, as `safeteach simulate` does; returns the summary (`summary.json`) as a
/// dict. With `out`, writes `log.csv`, `summary.json`, the figures and `report.html` there.
#[pyfunction]
#[pyo3(signature = (path, out = None))]
pub fn simulate<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    out: Option<PathBuf>,
) -> PyResult<Bound<'py, PyAny>> {
    let json = py
        .detach(|| -> Result<serde_json::Value, String> {
            let sc = scenario(path.as_deref())?;
            let sim = safeteach_sim::simulate::simulate(&sc, |_| {}).map_err(|e| e.to_string())?;
            let s = summary(&sim, &sc);
            if let Some(dir) = &out {
                std::fs::create_dir_all(dir).map_err(|e| {
                    format!("cannot create the output directory {}: {e}", dir.display())
                })?;
                write_log_csv(&dir.join("log.csv"), &sim).map_err(|e| e.to_string())?;
                write_summary_json(&dir.join("summary.json"), &s).map_err(|e| e.to_string())?;
                write_figures_and_report(dir, &sim, &s, true).map_err(|e| e.to_string())?;
            }
            s.to_json().map_err(|e| e.to_string())
        })
        .map_err(value_error)?;
    from_json(py, &json)
}

/// Runs `runs` draws of the scenario's `[sweep]` table (`path` `None`: the built-in egg
/// experiment) from base seed `seed`, each in every dynamics form of `forms` (default
/// `["exact"]`), in parallel, as `safeteach sweep` does; returns the content of `sweep.json`
/// as a dict. `duration` overrides the scenario's (s).
#[pyfunction]
#[pyo3(signature = (path, runs, seed, forms = None, duration = None))]
pub fn sweep<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    runs: usize,
    seed: u64,
    forms: Option<Vec<String>>,
    duration: Option<f64>,
) -> PyResult<Bound<'py, PyAny>> {
    if runs == 0 {
        return Err(value_error("runs = 0: a sweep needs at least one run"));
    }
    let mut parsed: Vec<DynamicsForm> = Vec::new();
    for name in forms.unwrap_or_else(|| vec!["exact".into()]) {
        let f: DynamicsForm = name
            .parse()
            .map_err(|e| value_error(format!("forms: {e}")))?;
        if !parsed.contains(&f) {
            parsed.push(f);
        }
    }
    let command_line = format!(
        "safeteach.sweep({}, runs={runs}, seed={seed}, forms={:?}, duration={duration:?})",
        path.as_ref().map_or_else(
            || "None".into(),
            |p| format!("{:?}", p.display().to_string())
        ),
        parsed.iter().map(|f| f.as_str()).collect::<Vec<_>>()
    );
    let json = py
        .detach(|| -> Result<serde_json::Value, String> {
            let sc = scenario(path.as_deref())?;
            let base = path.as_deref().and_then(Path::parent);
            let opt = SweepOptions {
                runs,
                seed,
                forms: parsed,
                duration,
            };
            let res =
                run_sweep(&sc.file, &sc.source, base, &opt, &|| {}).map_err(|e| e.to_string())?;
            Ok(res.summary_json(&command_line))
        })
        .map_err(value_error)?;
    from_json(py, &json)
}
