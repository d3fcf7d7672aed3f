//! Fig. 4: the external force F_ext (x, y, z) and the translational diagonal of the varied
//! stiffness K' over time, active intervals shaded.

use super::prepared::Prepared;
use crate::plot::axes::range_with_margin;
use crate::plot::colors::C_AXES;
use crate::plot::font::{text_style, TITLE_PX};
use crate::plot::legend::{legend_row, Glyph};
use crate::plot::render::Plot;
use crate::plot::time::TimePanel;
use crate::plot::DrawResult;
use plotters::coord::Shift;
use plotters::prelude::*;

/// File stem of Fig. 4.
pub(super) const STEM: &str = "fig4_force_stiffness";

/// Fig. 4 of the prepared data.
pub(super) struct Fig4<'a>(pub(super) &'a Prepared<'a>);

impl Plot for Fig4<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let p = self.0;
        let d = p.d;
        let area = root.titled(
            "Fig. 4 — external force F_ext and virtual stiffness K' (translational diagonal)",
            text_style(TITLE_PX),
        )?;
        let (_, h) = area.dim_in_pixel();
        let (top, bottom) = area.split_vertically(h * 48 / 100);
        let (t0, t1) = p.t_range;
        let forces: Vec<Vec<(f64, f64)>> = (0..3).map(|k| p.series(|i| d.fext[i][k])).collect();
        let stiff: Vec<Vec<(f64, f64)>> = (0..3).map(|k| p.series(|i| d.k_diag[i][k])).collect();
        for (panel, lines, ydesc, labels, bottom_axis) in [
            (
                &top,
                &forces,
                "F_ext (N)",
                ["F_ext,x", "F_ext,y", "F_ext,z"],
                false,
            ),
            (
                &bottom,
                &stiff,
                "K' (N/m)",
                ["K'_xx", "K'_yy", "K'_zz"],
                true,
            ),
        ] {
            let (legend, plot) = panel.split_vertically(32);
            let mut items: Vec<(Glyph, String)> = (0..3)
                .map(|k| (Glyph::Line(C_AXES[k], 2), labels[k].to_string()))
                .collect();
            if !p.intervals.is_empty() {
                items.push((Glyph::Band, "constraint active".into()));
            }
            legend_row(&legend, &items)?;
            let (y0, y1) = range_with_margin(lines.iter().flatten().map(|q| q.1), 0.08);
            let time = TimePanel {
                margin: 8,
                margin_right: 30,
                x_label_area: if bottom_axis { 55 } else { 30 },
                y_label_area: 80,
                caption: None,
                x_desc: bottom_axis.then_some("t (s)"),
                y_desc: ydesc,
                y_labels: 6,
            };
            let mut chart = time.chart(&plot, (t0, t1), (y0, y1), &p.intervals)?;
            for (k, line) in lines.iter().enumerate() {
                chart.draw_series(LineSeries::new(
                    line.iter().copied(),
                    C_AXES[k].stroke_width(2),
                ))?;
            }
        }
        Ok(())
    }
}
