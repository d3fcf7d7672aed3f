//! What `safeteach simulate` produces from a scenario, and where each part lives:
//! - the guided run and its unperturbed twin: [`crate::simulate`] ([`simulate`], [`Simulation`]);
//! - the ground truth (true distances, barrier values, the safety verdict): [`crate::truth`];
//! - the per-step log `log.csv`: [`crate::log`] ([`write_log_csv`], columns in
//!   `docs/log-columns.md`);
//! - the summary with its three verdicts: [`crate::summary`] ([`summary`], [`Summary`], keys in
//!   `docs/summary-keys.md`);
//! - Figs. 2–5 and the HTML report: here ([`figure_data`], [`write_figures_and_report`]).
//!
//! The names are re-exported here, so `safeteach_sim::output::…` keeps working.

use crate::figures::{write_figures, FigureData, FigureError};
use crate::report::write_report;
use nalgebra::Vector3;
use safeteach::{ControllerError, MAX_OBSTACLES};
use std::path::{Path, PathBuf};

pub use crate::log::{log_columns, write_log_csv};
pub use crate::simulate::{simulate, Simulation};
pub use crate::summary::{
    active_intervals, summary, write_summary_json, Summary, TANK_TOLERANCE_J,
};
pub use crate::truth::{ToolState, SAFE_TOLERANCE_M};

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

pub(crate) fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    }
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
        obstacles: sim.obstacles.iter().take(m).copied().collect(),
        obstacle_velocities: sim
            .obstacle_velocities
            .iter()
            .take(m)
            .map(|v| [v.x, v.y, v.z])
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
        tau: (0..sim.guided.dof)
            .map(|j| s.iter().map(|x| x.tau[j]).collect())
            .collect(),
        tau_un: (0..sim.guided.dof)
            .map(|j| s.iter().map(|x| x.tau_nominal[j]).collect())
            .collect(),
        active_intervals: active_intervals(s, sim.settings.dt),
        clearance: if sim.bodies.len() > 1 {
            (0..sim.bodies.len())
                .flat_map(|b| (0..m).map(move |i| (b, i)))
                .map(|(b, i)| crate::figures::PairClearance {
                    label: sim.bodies[b].clone(),
                    body: b,
                    obstacle: i,
                    margin_m: sim
                        .guided_tool
                        .iter()
                        .map(|t| t.body_margin[b][i])
                        .collect(),
                })
                .collect()
        } else {
            Vec::new()
        },
    }
}

/// Writes Figs. 2–5 (when `figures` is true and there is an obstacle to draw) and `report.html`
/// into `dir`; returns the figure files and the report's path.
pub fn write_figures_and_report(
    dir: &Path,
    sim: &Simulation,
    summary: &Summary,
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
