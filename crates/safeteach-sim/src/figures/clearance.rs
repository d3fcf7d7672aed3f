//! The clearance of every (body, obstacle) pair over time, drawn when the arm has protected
//! spheres: the signed distance (mm) from each body's surface (the tool is a point) to each
//! obstacle, recomputed from the plant's state, with 0 (contact) and the safety tolerance
//! marked, the active intervals shaded and each pair's minimum printed.

use super::prepared::Prepared;
use crate::plot::axes::range_with_margin;
use crate::plot::colors::{C_OBSTACLES, C_SPHERE};
use crate::plot::font::{text_style, NOTE_PX, TITLE_PX};
use crate::plot::legend::{dashed, legend_row, Glyph};
use crate::plot::render::Plot;
use crate::plot::time::TimePanel;
use crate::plot::DrawResult;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// File stem of the clearance figure.
pub(super) const STEM: &str = "clearance";

/// The clearance figure of the prepared data.
pub(super) struct Clearance<'a>(pub(super) &'a Prepared<'a>);

/// Line styles alternate over the bodies (solid, dashed), colours cycle over the obstacles.
fn is_dashed(body: usize) -> bool {
    body % 2 == 1
}

impl Plot for Clearance<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let p = self.0;
        let d = p.d;
        let area = root.titled(
            "clearance of each protected body to each obstacle (its surface; the tool is a point)",
            text_style(TITLE_PX),
        )?;
        let (legend, rest) = area.split_vertically(60);
        let (notes_area, plot) = rest.split_vertically(26);
        let lines: Vec<Vec<(f64, f64)>> = d
            .clearance
            .iter()
            .map(|c| p.series(|i| c.margin_m[i] * 1e3))
            .collect();
        let mut items = Vec::new();
        for c in &d.clearance {
            let color = C_OBSTACLES[c.obstacle % C_OBSTACLES.len()];
            let glyph = if is_dashed(c.body) {
                Glyph::Dashed(color, 2)
            } else {
                Glyph::Line(color, 2)
            };
            items.push((glyph, format!("{} – obstacle {}", c.label, c.obstacle)));
        }
        let (half, rest_items) = items.split_at(items.len().div_ceil(2));
        let (l1, l2) = legend.split_vertically(30);
        legend_row(&l1, half)?;
        legend_row(&l2, rest_items)?;
        // The smallest clearance of all pairs, and which.
        let worst =
            d.clearance
                .iter()
                .filter_map(|c| {
                    let (k, m) = c.margin_m.iter().copied().enumerate().fold(
                        (0, f64::INFINITY),
                        |b, (k, x)| if x < b.1 { (k, x) } else { b },
                    );
                    m.is_finite().then_some((c, k, m))
                })
                .min_by(|a, b| a.2.total_cmp(&b.2));
        if let Some((c, k, m)) = worst {
            let (nw, nh) = notes_area.dim_in_pixel();
            notes_area.draw(&Text::new(
                format!(
                    "smallest clearance {:.1} mm: {} to obstacle {} at t = {:.3} s",
                    m * 1e3,
                    c.label,
                    c.obstacle,
                    d.t[k]
                ),
                (nw as i32 / 2, nh as i32 / 2),
                text_style(NOTE_PX).pos(Pos::new(HPos::Center, VPos::Center)),
            ))?;
        }
        let (y0, y1) = range_with_margin(lines.iter().flatten().map(|q| q.1).chain([0.0]), 0.05);
        let (t0, t1) = p.t_range;
        let panel = TimePanel {
            margin: 12,
            margin_right: 30,
            x_label_area: 55,
            y_label_area: 80,
            caption: None,
            x_desc: Some("t (s)"),
            y_desc: "clearance (mm)",
            y_labels: 10,
        };
        let mut chart = panel.chart(&plot, (t0, t1), (y0, y1), &p.intervals)?;
        chart.draw_series(LineSeries::new(
            [(t0, 0.0), (t1, 0.0)],
            C_SPHERE.stroke_width(2),
        ))?;
        for (c, line) in d.clearance.iter().zip(&lines) {
            let color = C_OBSTACLES[c.obstacle % C_OBSTACLES.len()];
            if is_dashed(c.body) {
                chart.draw_series(dashed(line.iter().copied(), color, 2))?;
            } else {
                chart.draw_series(LineSeries::new(line.iter().copied(), color.stroke_width(2)))?;
            }
        }
        Ok(())
    }
}
