//! Legends: a one-line legend row outside the plotting area, legend glyphs for chart series, and
//! dashed series.

use super::colors::C_ACTIVE;
use super::font::{text_style, LEGEND_PX};
use super::DrawResult;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A legend sample.
#[derive(Clone, Copy)]
pub(crate) enum Glyph {
    /// A solid line of a colour and width.
    Line(RGBColor, u32),
    /// A dashed line of a colour and width.
    Dashed(RGBColor, u32),
    /// The shading of an active interval.
    Band,
    /// A black ring (a marked point).
    Ring,
}

/// A one-line legend centred in `area` (which should be about 30 px high), outside any plotting area
/// so that it can never hide data.
pub(crate) fn legend_row<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    items: &[(Glyph, String)],
) -> DrawResult<DB> {
    let style = text_style(LEGEND_PX);
    let (w, h) = area.dim_in_pixel();
    let (sample, pad, gap) = (30i32, 8i32, 28i32);
    let mut widths = Vec::with_capacity(items.len());
    for (_, label) in items {
        widths.push(area.estimate_text_size(label, &style)?.0 as i32);
    }
    let total: i32 = widths.iter().map(|tw| sample + pad + tw).sum::<i32>()
        + gap * (items.len() as i32 - 1).max(0);
    let mut x = ((w as i32 - total) / 2).max(4);
    let y = h as i32 / 2;
    for ((glyph, label), tw) in items.iter().zip(widths) {
        match *glyph {
            Glyph::Line(c, sw) => area.draw(&PathElement::new(
                vec![(x, y), (x + sample, y)],
                c.stroke_width(sw),
            ))?,
            Glyph::Dashed(c, sw) => {
                for k in 0..3 {
                    let x0 = x + k * 12;
                    area.draw(&PathElement::new(
                        vec![(x0, y), (x0 + 7, y)],
                        c.stroke_width(sw),
                    ))?;
                }
            }
            Glyph::Band => area.draw(&Rectangle::new(
                [(x, y - 8), (x + sample, y + 8)],
                C_ACTIVE.mix(0.45).filled(),
            ))?,
            Glyph::Ring => {
                area.draw(&Circle::new((x + sample / 2, y), 6, BLACK.stroke_width(2)))?
            }
        }
        area.draw(&Text::new(
            label.clone(),
            (x + sample + pad, y),
            style.pos(Pos::new(HPos::Left, VPos::Center)),
        ))?;
        x += sample + pad + tw + gap;
    }
    Ok(())
}

/// Legend glyph of a solid line (a closure for `SeriesAnno::legend`).
macro_rules! solid_legend {
    ($color:expr, $width:expr) => {{
        let (color, width): (RGBColor, u32) = ($color, $width);
        move |(x, y): (i32, i32)| {
            PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(width))
        }
    }};
}
pub(crate) use solid_legend;

/// Legend glyph of a dashed line (a closure for `SeriesAnno::legend`).
macro_rules! dashed_legend {
    ($color:expr, $width:expr) => {{
        let (color, width): (RGBColor, u32) = ($color, $width);
        move |(x, y): (i32, i32)| {
            EmptyElement::at((x, y))
                + PathElement::new(vec![(0, 0), (7, 0)], color.stroke_width(width))
                + PathElement::new(vec![(12, 0), (19, 0)], color.stroke_width(width))
                + PathElement::new(vec![(24, 0), (26, 0)], color.stroke_width(width))
        }
    }};
}
pub(crate) use dashed_legend;

/// A dashed line series (8 px dashes, 6 px gaps) of a colour and width.
pub(crate) fn dashed<I>(
    points: I,
    color: RGBColor,
    width: u32,
) -> DashedLineSeries<I::IntoIter, u32>
where
    I: IntoIterator,
    I::IntoIter: Clone,
{
    DashedLineSeries::new(points, 8, 6, color.stroke_width(width))
}
