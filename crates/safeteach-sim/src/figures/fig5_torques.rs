//! Fig. 5: one panel per joint with the commanded torque τ_j (solid) and the unmodified τ_un,j
//! (dashed).

use super::prepared::Prepared;
use crate::plot::axes::range_with_margin;
use crate::plot::colors::{C_TAU, C_TAU_UN};
use crate::plot::font::{text_style, TITLE_PX};
use crate::plot::legend::{dashed, legend_row, Glyph};
use crate::plot::render::Plot;
use crate::plot::time::TimePanel;
use crate::plot::DrawResult;
use plotters::coord::Shift;
use plotters::prelude::*;

/// File stem of Fig. 5.
pub(super) const STEM: &str = "fig5_torques";

/// Fig. 5 of the prepared data.
pub(super) struct Fig5<'a>(pub(super) &'a Prepared<'a>);

impl Plot for Fig5<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let p = self.0;
        let d = p.d;
        let area = root.titled(
            "Fig. 5 — joint torques τ_j and unmodified torques τ_un,j (constant stiffness)",
            text_style(TITLE_PX),
        )?;
        let (legend, grid) = area.split_vertically(32);
        let mut items = vec![
            (Glyph::Line(C_TAU, 2), "τ_j commanded".to_string()),
            (
                Glyph::Dashed(C_TAU_UN, 2),
                "τ_un,j unmodified (K' = K)".to_string(),
            ),
        ];
        if !p.intervals.is_empty() {
            items.push((Glyph::Band, "constraint active".into()));
        }
        legend_row(&legend, &items)?;
        let nj = d.tau.len();
        let cols = if nj <= 3 {
            nj
        } else if nj <= 8 {
            2
        } else {
            3
        };
        let rows = nj.div_ceil(cols);
        let panels = grid.split_evenly((rows, cols));
        let (t0, t1) = p.t_range;
        for (j, panel) in panels.iter().enumerate().take(nj) {
            let tau = p.series(|i| d.tau[j][i]);
            let tau_un = p.series(|i| d.tau_un[j][i]);
            let (y0, y1) = range_with_margin(tau.iter().chain(&tau_un).map(|q| q.1), 0.1);
            let last_row = j + cols >= nj;
            let caption = format!("joint {}", j + 1);
            let y_desc = format!("τ_{} (Nm)", j + 1);
            let time = TimePanel {
                margin: 8,
                margin_right: 20,
                x_label_area: if last_row { 48 } else { 28 },
                y_label_area: 75,
                caption: Some(&caption),
                x_desc: last_row.then_some("t (s)"),
                y_desc: &y_desc,
                y_labels: 5,
            };
            let mut chart = time.chart(panel, (t0, t1), (y0, y1), &p.intervals)?;
            chart.draw_series(dashed(tau_un, C_TAU_UN, 2))?;
            chart.draw_series(LineSeries::new(tau, C_TAU.stroke_width(2)))?;
        }
        Ok(())
    }
}
