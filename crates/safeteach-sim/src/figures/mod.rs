//! Figures 2–5 of the paper (Sec. V) drawn from a simulated run, as PNG and SVG.
//!
//! | file | shows |
//! |---|---|
//! | `fig2_path.{png,svg}` | 3D path ρ(t) and the unperturbed ρ_un(t), the D_s sphere around each obstacle as a wireframe, plus x–y and x–z projections (equal aspect, the sphere's outline as a circle) and the distance ‖ρ − ρ_o‖ − D_s over time |
//! | `fig3_barrier.{png,svg}` | the barrier h(t) of eq. (31) per obstacle, the boundary h = 0, the active intervals shaded |
//! | `fig4_force_stiffness.{png,svg}` | F_ext (x, y, z) over time, and the translational diagonal of K' over time, active intervals shaded |
//! | `fig5_torques.{png,svg}` | one panel per joint: τ_j (solid) and τ_un,j (dashed) |
//! | `clearance.{png,svg}` | with protected spheres only: the clearance of every (body, obstacle) pair over time |
//!
//! Rendering is pure Rust (`plotters` without its fontconfig/freetype features): text uses the bundled
//! DejaVu Sans (`assets/DejaVuSans.ttf`, license beside it), so no system font is needed. The
//! toolkit (font, styles, colours, ticks, rendering, decimation, legends, time panels) is
//! `crate::plot`, shared with the sweep plots; each figure is one file here.
//!
//! **Decimation.** Every time series is reduced to at most [`MAX_LINE_POINTS`] points before drawing, by
//! min–max decimation (each bucket keeps its smallest and largest sample, in time order), so peaks and
//! dips, such as the minimum of h, survive exactly; the paths of Fig. 2 keep a step only once the tool has
//! moved 1/1000 of the plotted extent (below a pixel) since the last kept one (at most [`MAX_PATH_POINTS`] points), and
//! always keep the closest approach to each sphere. Numbers printed in
//! the figures (closest approach, minimum of h) are computed on the full data.

mod clearance;
mod fig2_path;
mod fig3_barrier;
mod fig4_force_stiffness;
mod fig5_torques;
mod outline;
mod prepared;

pub use crate::plot::FigureError;

use crate::plot::font::ensure_font;
use crate::plot::render::{create_dir, render};
use fig2_path::Fig2;
use fig3_barrier::Fig3;
use fig4_force_stiffness::Fig4;
use fig5_torques::Fig5;
use prepared::Prepared;
use std::path::{Path, PathBuf};

/// Results of one simulated run, as the figures need them. SI units; one entry per 1 ms control step
/// unless said otherwise.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FigureData {
    /// Time of each control step (s), non-decreasing.
    pub t: Vec<f64>,
    /// Tool (end-effector) position ρ (m), base frame, one per step.
    pub rho: Vec<[f64; 3]>,
    /// Tool position ρ_un of the unperturbed twin run (no operator) (m), base frame, one per step.
    pub rho_un: Vec<[f64; 3]>,
    /// Obstacles, as the controller has them at t = 0 (m, base frame).
    pub obstacles: Vec<safeteach::Obstacle>,
    /// Velocity of each obstacle (m/s); empty or shorter than `obstacles`: the rest are fixed.
    /// A moving obstacle is drawn where it starts and where it ends, and the distances are
    /// taken to where it is at each step.
    pub obstacle_velocities: Vec<[f64; 3]>,
    /// Barrier value h of eq. (31) per obstacle per step, `h[obstacle][step]` (m/s).
    pub h: Vec<Vec<f64>>,
    /// True external wrench at the tool, `[F_x, F_y, F_z` (N)`, M_x, M_y, M_z` (Nm)`]`, one per step.
    pub fext: Vec<[f64; 6]>,
    /// Diagonal of the varied stiffness K', `[x, y, z` (N/m)`, rx, ry, rz` (Nm/rad)`]`, one per step.
    pub k_diag: Vec<[f64; 6]>,
    /// Commanded joint torques τ, `tau[joint][step]` (Nm).
    pub tau: Vec<Vec<f64>>,
    /// Unmodified joint torques τ_un (constant stiffness K' = K), `tau_un[joint][step]` (Nm).
    pub tau_un: Vec<Vec<f64>>,
    /// Time intervals `[t0, t1]` (s) in which the safety constraint was active, `t0 ≤ t1`.
    pub active_intervals: Vec<[f64; 2]>,
    /// The clearance of each (body, obstacle) pair, when the arm has protected spheres (empty:
    /// the tool alone, no clearance figure).
    pub clearance: Vec<PairClearance>,
}

/// One body's clearance to one obstacle over the run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PairClearance {
    /// The body's name (`tool`, `elbow`…).
    pub label: String,
    /// The body's index (0 the tool).
    pub body: usize,
    /// The obstacle's index.
    pub obstacle: usize,
    /// Signed distance of the body's surface to the obstacle (m), one per step.
    pub margin_m: Vec<f64>,
}

/// At most this many points are drawn per time-series line (min–max decimation).
pub const MAX_LINE_POINTS: usize = 3000;
/// At most this many points are drawn per path of Fig. 2 (closest approaches always kept).
pub const MAX_PATH_POINTS: usize = 2500;

/// Pixel size of the PNG (and SVG) of Fig. 2.
pub const FIG2_SIZE: (u32, u32) = (1500, 1000);
/// Pixel size of the PNG (and SVG) of Figs. 3 and 4.
pub const FIG_SIZE: (u32, u32) = (1200, 800);
/// Pixel size of the PNG (and SVG) of Fig. 5.
pub const FIG5_SIZE: (u32, u32) = (1200, 900);

impl FigureData {
    /// Number of control steps (entries of `t`).
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether there are no control steps.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Checks that every field is non-empty where it must be, that lengths agree (one entry per step
    /// of `t`, one `h` row per obstacle, one `tau_un` row per `tau` row), that every value is finite,
    /// that `t` is non-decreasing, every D_s positive and every active interval ordered.
    ///
    /// The error names the first offending field (e.g. `rho_un`, `h[1]`, `tau_un[3]`).
    pub fn validate(&self) -> Result<(), FigureError> {
        let n = self.t.len();
        if n == 0 {
            return Err(empty("t"));
        }
        finite_scalars("t", &self.t)?;
        if let Some(i) = self.t.windows(2).position(|w| w[1] < w[0]) {
            return Err(FigureError::Invalid {
                field: "t".into(),
                reason: format!("decreases from index {i} to {}", i + 1),
            });
        }
        same_len("rho", self.rho.len(), "t", n)?;
        finite_arrays("rho", &self.rho)?;
        same_len("rho_un", self.rho_un.len(), "t", n)?;
        finite_arrays("rho_un", &self.rho_un)?;
        same_len("fext", self.fext.len(), "t", n)?;
        finite_arrays("fext", &self.fext)?;
        same_len("k_diag", self.k_diag.len(), "t", n)?;
        finite_arrays("k_diag", &self.k_diag)?;

        if self.obstacles.is_empty() {
            return Err(empty("obstacles"));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            if let Err(e) = o.validate(i) {
                return Err(FigureError::Invalid {
                    field: format!("obstacles[{i}]"),
                    reason: e.to_string(),
                });
            }
        }
        same_len("h", self.h.len(), "obstacles", self.obstacles.len())?;
        for (i, row) in self.h.iter().enumerate() {
            let field = format!("h[{i}]");
            same_len(&field, row.len(), "t", n)?;
            finite_scalars(&field, row)?;
        }

        if self.tau.is_empty() {
            return Err(empty("tau"));
        }
        for (j, row) in self.tau.iter().enumerate() {
            let field = format!("tau[{j}]");
            same_len(&field, row.len(), "t", n)?;
            finite_scalars(&field, row)?;
        }
        same_len("tau_un", self.tau_un.len(), "tau", self.tau.len())?;
        for (j, row) in self.tau_un.iter().enumerate() {
            let field = format!("tau_un[{j}]");
            same_len(&field, row.len(), "t", n)?;
            finite_scalars(&field, row)?;
        }
        for (k, c) in self.clearance.iter().enumerate() {
            let field = format!("clearance[{k}]");
            same_len(&field, c.margin_m.len(), "t", n)?;
            finite_scalars(&field, &c.margin_m)?;
        }

        for (k, [a, b]) in self.active_intervals.iter().enumerate() {
            if !a.is_finite() || !b.is_finite() {
                return Err(FigureError::NonFinite {
                    field: "active_intervals".into(),
                    index: k,
                });
            }
            if b < a {
                return Err(FigureError::Invalid {
                    field: format!("active_intervals[{k}]"),
                    reason: format!("ends before it starts ([{a}, {b}] s)"),
                });
            }
        }
        Ok(())
    }
}

fn empty(field: &str) -> FigureError {
    FigureError::Empty {
        field: field.into(),
    }
}

fn same_len(
    field: &str,
    found: usize,
    reference: &str,
    expected: usize,
) -> Result<(), FigureError> {
    if found == expected {
        Ok(())
    } else {
        Err(FigureError::LengthMismatch {
            field: field.into(),
            reference: reference.into(),
            expected,
            found,
        })
    }
}

fn finite_scalars(field: &str, v: &[f64]) -> Result<(), FigureError> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(index) => Err(FigureError::NonFinite {
            field: field.into(),
            index,
        }),
    }
}

fn finite_arrays<const K: usize>(field: &str, v: &[[f64; K]]) -> Result<(), FigureError> {
    match v.iter().position(|x| !x.iter().all(|c| c.is_finite())) {
        None => Ok(()),
        Some(index) => Err(FigureError::NonFinite {
            field: field.into(),
            index,
        }),
    }
}

/// Writes Figs. 2–5 into `dir` (created if missing), each as PNG and SVG, and returns the paths written:
/// `fig2_path.png`, `fig2_path.svg`, `fig3_barrier.png`, `fig3_barrier.svg`,
/// `fig4_force_stiffness.png`, `fig4_force_stiffness.svg`, `fig5_torques.png`, `fig5_torques.svg`,
/// in that order.
///
/// The data is checked first ([`FigureData::validate`]); nothing is written if it is inconsistent.
/// Each file is written completely or not at all (PNGs are rendered to a temporary name and renamed;
/// SVGs are rendered in memory). Lines are decimated (see the module documentation), so 10,000 steps
/// render in a fraction of a second.
pub fn write_figures(data: &FigureData, dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    data.validate()?;
    ensure_font()?;
    create_dir(dir)?;
    let p = Prepared::new(data);
    let mut out = Vec::with_capacity(8);
    out.extend(render(dir, fig2_path::STEM, FIG2_SIZE, &Fig2(&p))?);
    out.extend(render(dir, fig3_barrier::STEM, FIG_SIZE, &Fig3(&p))?);
    out.extend(render(
        dir,
        fig4_force_stiffness::STEM,
        FIG_SIZE,
        &Fig4(&p),
    )?);
    out.extend(render(dir, fig5_torques::STEM, FIG5_SIZE, &Fig5(&p))?);
    if !data.clearance.is_empty() {
        out.extend(render(
            dir,
            clearance::STEM,
            FIG_SIZE,
            &clearance::Clearance(&p),
        )?);
    }
    Ok(out)
}
