//! Time-series panels: the chart over the run's time range with its mesh (light grid, trimmed
//! ticks, axis descriptions) and the active intervals shaded, as Figs. 2–5 draw them.

use super::axes::{grid, tick_trim};
use super::colors::C_ACTIVE;
use super::font::{text_style, DESC_PX, PANEL_TITLE_PX, TICK_PX};
use super::{Chart2d, DrawError, DrawResult};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Draws the intervals `[a, b]` (s) as shaded bands over `[ylo, yhi]`.
pub(crate) fn shade_intervals<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    intervals: &[(f64, f64)],
    (ylo, yhi): (f64, f64),
) -> DrawResult<DB> {
    let style = C_ACTIVE.mix(0.28).filled();
    chart.draw_series(
        intervals
            .iter()
            .map(|&(a, b)| Rectangle::new([(a, ylo), (b, yhi)], style)),
    )?;
    Ok(())
}

/// Light grid, trimmed tick labels, axis descriptions: the common look of the time-series panels.
pub(crate) fn time_mesh<DB: DrawingBackend>(
    chart: &mut Chart2d<'_, DB>,
    x_desc: Option<&str>,
    y_desc: &str,
    y_labels: usize,
) -> DrawResult<DB> {
    let mut mesh = chart.configure_mesh();
    grid(
        mesh.y_desc(y_desc)
            .axis_desc_style(text_style(DESC_PX))
            .label_style(text_style(TICK_PX))
            .x_labels(10)
            .y_labels(y_labels)
            .x_label_formatter(&tick_trim)
            .y_label_formatter(&tick_trim),
    );
    if let Some(x) = x_desc {
        mesh.x_desc(x);
    }
    mesh.draw()
}

/// Layout and labels of a time-series panel.
pub(crate) struct TimePanel<'s> {
    /// Margin on the top, left and bottom (px).
    pub margin: u32,
    /// Margin on the right (px).
    pub margin_right: u32,
    /// Height of the x label area (px).
    pub x_label_area: u32,
    /// Width of the y label area (px).
    pub y_label_area: u32,
    /// Panel title, if any.
    pub caption: Option<&'s str>,
    /// Description of the time axis (`None`: ticks only, e.g. above another panel).
    pub x_desc: Option<&'s str>,
    /// Description of the value axis.
    pub y_desc: &'s str,
    /// About how many value ticks.
    pub y_labels: usize,
}

impl TimePanel<'_> {
    /// The chart of `t_range` × `y_range` on `area`, with its mesh drawn and `intervals` shaded.
    pub(crate) fn chart<'a, DB: DrawingBackend>(
        &self,
        area: &'a DrawingArea<DB, Shift>,
        (t0, t1): (f64, f64),
        (y0, y1): (f64, f64),
        intervals: &[(f64, f64)],
    ) -> Result<Chart2d<'a, DB>, DrawError<DB>> {
        let mut b = ChartBuilder::on(area);
        b.margin(self.margin)
            .margin_right(self.margin_right)
            .x_label_area_size(self.x_label_area)
            .y_label_area_size(self.y_label_area);
        if let Some(c) = self.caption {
            b.caption(c, text_style(PANEL_TITLE_PX));
        }
        let mut chart = b.build_cartesian_2d(t0..t1, y0..y1)?;
        time_mesh(&mut chart, self.x_desc, self.y_desc, self.y_labels)?;
        shade_intervals(&mut chart, intervals, (y0, y1))?;
        Ok(chart)
    }
}
