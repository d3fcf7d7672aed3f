//! Plots of a sweep ([`crate::sweep`]), as PNG and SVG, drawn with the toolkit of the figures
//! (`crate::plot`: pure-Rust `plotters`, the bundled DejaVu Sans).
//!
//! | file | shows |
//! |---|---|
//! | `margin_histogram.{png,svg}` | histogram of the runs' min margin `min_t ‖Δρ‖ − D_s` (mm), one outline per form, overlaid, with the violation threshold −1 mm |
//! | `margin_vs_parameters.{png,svg}` | min margin against the three drawn parameters with the largest absolute Spearman rank correlation with it (over the runs of the first form), one colour per form |

use super::SweepResult;
use crate::plot::axes::{grid, trimmed};
use crate::plot::colors::{C_FORMS, C_THRESHOLD};
use crate::plot::font::{ensure_font, text_style as style};
use crate::plot::render::{create_dir, render, Plot};
use crate::plot::{DrawResult, FigureError};
use crate::truth::SAFE_TOLERANCE_M;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Pixel size of the histogram.
pub const HISTOGRAM_SIZE: (u32, u32) = (1200, 750);
/// Pixel size of the scatter plots.
pub const SCATTER_SIZE: (u32, u32) = (1500, 600);
/// Bins of the histogram.
pub const BINS: usize = 60;

/// Writes the plots into `dir` (created if missing); returns the paths written.
pub fn write_plots(res: &SweepResult, dir: &Path) -> Result<Vec<PathBuf>, FigureError> {
    ensure_font()?;
    create_dir(dir)?;
    let data = PlotData::new(res);
    let mut out = Vec::new();
    out.extend(render(
        dir,
        "margin_histogram",
        HISTOGRAM_SIZE,
        &Histogram(&data),
    )?);
    out.extend(render(
        dir,
        "margin_vs_parameters",
        SCATTER_SIZE,
        &Scatter(&data),
    )?);
    Ok(out)
}

/// The histogram of the min margins.
struct Histogram<'a>(&'a PlotData);

/// The min margin against the most correlated parameters.
struct Scatter<'a>(&'a PlotData);

impl Plot for Histogram<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        histogram(root, self.0)
    }
}

impl Plot for Scatter<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        scatter(root, self.0)
    }
}

/// One scatter panel: parameter name, Spearman ρ, and per form the (value, margin mm) pairs.
type ParamPanel = (String, f64, Vec<Vec<(f64, f64)>>);

/// What the plots need, in mm.
struct PlotData {
    scenario: String,
    /// Per form: name and the runs' min margins (mm), finite only.
    forms: Vec<(String, Vec<f64>)>,
    /// The three parameters: name, Spearman ρ (first form), and per form the (x, margin mm) pairs.
    params: Vec<ParamPanel>,
    first_form: String,
    runs: usize,
}

impl PlotData {
    fn new(res: &SweepResult) -> Self {
        let forms: Vec<(String, Vec<f64>)> = res
            .options
            .forms
            .iter()
            .map(|&f| {
                let m = res
                    .rows
                    .iter()
                    .filter(|r| r.form == f)
                    .map(|r| r.min_margin * 1e3)
                    .filter(|x| x.is_finite())
                    .collect();
                (f.as_str().to_string(), m)
            })
            .collect();
        let first = res.options.forms[0];
        let params = res
            .correlations(first)
            .into_iter()
            .take(3)
            .map(|(name, rho)| {
                let k = res
                    .parameter_names
                    .iter()
                    .position(|n| *n == name)
                    .unwrap_or(0);
                let per_form = res
                    .options
                    .forms
                    .iter()
                    .map(|&f| {
                        res.rows
                            .iter()
                            .filter(|r| r.form == f)
                            .map(|r| (r.params[k], r.min_margin * 1e3))
                            .filter(|(x, y)| x.is_finite() && y.is_finite())
                            .collect()
                    })
                    .collect();
                (name, rho, per_form)
            })
            .collect();
        Self {
            scenario: res.scenario.clone(),
            forms,
            params,
            first_form: first.as_str().to_string(),
            runs: res.options.runs,
        }
    }

    fn margin_range(&self) -> (f64, f64) {
        let all = self.forms.iter().flat_map(|(_, m)| m.iter().copied());
        let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        let lo = lo.min(-SAFE_TOLERANCE_M * 1e3 - 0.5);
        if !(lo.is_finite() && hi.is_finite()) {
            return (-2.0, 10.0);
        }
        let pad = ((hi - lo) * 0.04).max(0.1);
        (lo - pad, hi + pad)
    }
}

/// Tick labels with at most 4 decimals.
fn tick(v: &f64) -> String {
    trimmed(*v, 4)
}

fn histogram<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &PlotData) -> DrawResult<DB> {
    let (lo, hi) = d.margin_range();
    let width = (hi - lo) / BINS as f64;
    let counts: Vec<Vec<usize>> = d
        .forms
        .iter()
        .map(|(_, m)| {
            let mut c = vec![0usize; BINS];
            for x in m {
                let b = (((x - lo) / width).floor() as isize).clamp(0, BINS as isize - 1) as usize;
                c[b] += 1;
            }
            c
        })
        .collect();
    let ymax = counts.iter().flatten().copied().max().unwrap_or(1).max(1) as f64 * 1.08;
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!(
                "Sweep of `{}`: min margin min_t ‖Δρ‖ − D_s per run ({} draws per form)",
                d.scenario, d.runs
            ),
            style(24),
        )
        .margin(20)
        .x_label_area_size(60)
        .y_label_area_size(80)
        .build_cartesian_2d(lo..hi, 0.0..ymax)?;
    grid(
        chart
            .configure_mesh()
            .x_desc("min margin (mm); violation below −1 mm")
            .y_desc("runs per bin")
            .axis_desc_style(style(19))
            .label_style(style(16))
            .x_label_formatter(&tick)
            .y_label_formatter(&|v: &f64| format!("{v:.0}")),
    )
    .draw()?;
    let thr = -SAFE_TOLERANCE_M * 1e3;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(lo, 0.0), (thr, ymax)],
        C_THRESHOLD.mix(0.08).filled(),
    )))?;
    chart.draw_series(std::iter::once(PathElement::new(
        vec![(thr, 0.0), (thr, ymax)],
        C_THRESHOLD.stroke_width(2),
    )))?;
    for (k, ((name, m), c)) in d.forms.iter().zip(&counts).enumerate() {
        let color = C_FORMS[k % C_FORMS.len()];
        let mut pts = vec![(lo, 0.0)];
        for (b, n) in c.iter().enumerate() {
            let x0 = lo + b as f64 * width;
            pts.push((x0, *n as f64));
            pts.push((x0 + width, *n as f64));
        }
        pts.push((hi, 0.0));
        chart.draw_series(std::iter::once(Polygon::new(
            pts.clone(),
            color.mix(0.12).filled(),
        )))?;
        let min = m.iter().copied().fold(f64::INFINITY, f64::min);
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts,
                color.stroke_width(2),
            )))?
            .label(format!("{name} ({} runs, min {:.2} mm)", m.len(), min))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font(style(17))
        .border_style(BLACK.mix(0.3))
        .background_style(WHITE.mix(0.9))
        .draw()?;
    Ok(())
}

fn scatter<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, d: &PlotData) -> DrawResult<DB> {
    let (title, body) = root.split_vertically(50);
    title.draw(&Text::new(
        format!(
            "min margin against the 3 drawn parameters with the largest |Spearman ρ| (form {})",
            d.first_form
        ),
        (20, 14),
        style(22),
    ))?;
    if d.params.is_empty() {
        body.draw(&Text::new("no drawn parameter varies", (40, 40), style(20)))?;
        return Ok(());
    }
    let (ylo, yhi) = d.margin_range();
    let panels = body.split_evenly((1, d.params.len()));
    for (panel, (name, rho, per_form)) in panels.iter().zip(&d.params) {
        let xs = per_form.iter().flatten().map(|p| p.0);
        let (xlo, xhi) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        let (xlo, xhi) = if xlo.is_finite() && xhi > xlo {
            let pad = (xhi - xlo) * 0.03;
            (xlo - pad, xhi + pad)
        } else {
            (xlo - 1.0, xlo + 1.0)
        };
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("{name}  (ρ = {rho:+.2})"), style(19))
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(xlo..xhi, ylo..yhi)?;
        grid(
            chart
                .configure_mesh()
                .x_desc(name.as_str())
                .y_desc("min margin (mm)")
                .axis_desc_style(style(17))
                .label_style(style(14))
                .x_labels(6)
                .x_label_formatter(&tick)
                .y_label_formatter(&tick),
        )
        .draw()?;
        let thr = -SAFE_TOLERANCE_M * 1e3;
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(xlo, thr), (xhi, thr)],
            C_THRESHOLD.stroke_width(2),
        )))?;
        for (k, pts) in per_form.iter().enumerate() {
            let color = C_FORMS[k % C_FORMS.len()];
            let s = chart.draw_series(
                pts.iter()
                    .map(|&p| Circle::new(p, 2, color.mix(0.35).filled())),
            )?;
            s.label(d.forms[k].0.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(style(14))
            .border_style(BLACK.mix(0.3))
            .background_style(WHITE.mix(0.85))
            .draw()?;
    }
    Ok(())
}
