//! Fig. 3: the barrier h(t) of eq. (31) per obstacle, the boundary h = 0, the active intervals
//! shaded, the minimum of h marked.

use super::prepared::Prepared;
use crate::plot::axes::range_with_margin;
use crate::plot::colors::{C_OBSTACLES, C_SPHERE};
use crate::plot::font::{text_style, NOTE_PX, TITLE_PX};
use crate::plot::legend::{legend_row, Glyph};
use crate::plot::render::Plot;
use crate::plot::time::TimePanel;
use crate::plot::DrawResult;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// File stem of Fig. 3.
pub(super) const STEM: &str = "fig3_barrier";

/// Fig. 3 of the prepared data.
pub(super) struct Fig3<'a>(pub(super) &'a Prepared<'a>);

impl Plot for Fig3<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let p = self.0;
        let d = p.d;
        let area = root.titled(
            "Fig. 3 — safety control barrier function h(x), eq. (31)",
            text_style(TITLE_PX),
        )?;
        let (legend, rest) = area.split_vertically(32);
        let (notes_area, plot) = rest.split_vertically(26);
        let multi = d.h.len() > 1;
        let lines: Vec<Vec<(f64, f64)>> = d.h.iter().map(|row| p.series(|i| row[i])).collect();
        let mut items = Vec::new();
        let mut notes = Vec::new();
        for (i, row) in d.h.iter().enumerate() {
            let color = C_OBSTACLES[i % C_OBSTACLES.len()];
            items.push((
                Glyph::Line(color, 2),
                if multi {
                    format!("h, obstacle {}", i)
                } else {
                    "h(t)".to_string()
                },
            ));
            let (imin, hmin) = argmin(row);
            notes.push((i, imin, hmin));
        }
        items.push((
            Glyph::Line(C_SPHERE, 2),
            "h = 0 (boundary of the safe set)".into(),
        ));
        if !p.intervals.is_empty() {
            items.push((Glyph::Band, "constraint active".into()));
        }
        items.push((Glyph::Ring, "minimum".into()));
        legend_row(&legend, &items)?;
        let text: Vec<String> = notes
            .iter()
            .map(|&(i, imin, hmin)| {
                let which = if multi {
                    format!(" (obstacle {})", i)
                } else {
                    String::new()
                };
                format!("min h{which} = {} m/s at t = {:.3} s", sci(hmin), d.t[imin])
            })
            .collect();
        let (nw, nh) = notes_area.dim_in_pixel();
        notes_area.draw(&Text::new(
            text.join("     "),
            (nw as i32 / 2, nh as i32 / 2),
            text_style(NOTE_PX).pos(Pos::new(HPos::Center, VPos::Center)),
        ))?;

        let (y0, y1) = range_with_margin(lines.iter().flatten().map(|q| q.1).chain([0.0]), 0.05);
        let (t0, t1) = p.t_range;
        let panel = TimePanel {
            margin: 12,
            margin_right: 30,
            x_label_area: 55,
            y_label_area: 80,
            caption: None,
            x_desc: Some("t (s)"),
            y_desc: "h (m/s)",
            y_labels: 10,
        };
        let mut chart = panel.chart(&plot, (t0, t1), (y0, y1), &p.intervals)?;
        chart.draw_series(LineSeries::new(
            [(t0, 0.0), (t1, 0.0)],
            C_SPHERE.stroke_width(2),
        ))?;
        for (i, line) in lines.iter().enumerate() {
            let color = C_OBSTACLES[i % C_OBSTACLES.len()];
            chart.draw_series(LineSeries::new(line.iter().copied(), color.stroke_width(2)))?;
        }
        for &(_, imin, hmin) in &notes {
            chart.draw_series(std::iter::once(Circle::new(
                (d.t[imin], hmin),
                6,
                BLACK.stroke_width(2),
            )))?;
        }
        Ok(())
    }
}

/// Index and value of the smallest entry (the first, if several).
fn argmin(v: &[f64]) -> (usize, f64) {
    v.iter().copied().enumerate().fold(
        (0, f64::INFINITY),
        |b, (k, x)| if x < b.1 { (k, x) } else { b },
    )
}

/// A compact number: fixed for moderate magnitudes, scientific otherwise.
fn sci(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-2..1e4).contains(&a) {
        format!("{v:.4}")
    } else {
        format!("{v:.3e}")
    }
}
