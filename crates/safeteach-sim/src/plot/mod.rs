//! The plotting toolkit shared by the figures ([`crate::figures`]) and the sweep plots
//! ([`crate::sweep::plots`]): pure-Rust `plotters` without its fontconfig/freetype features, text in
//! the bundled DejaVu Sans, so no system font is needed.
//!
//! | file | holds |
//! |---|---|
//! | `error.rs` | [`FigureError`] |
//! | `font.rs` | the bundled font, its registration, text sizes and styles |
//! | `colors.rs` | the colours |
//! | `axes.rs` | axis ranges, tick labels, the grid |
//! | `render.rs` | one drawing rendered to PNG and SVG |
//! | `decimate.rs` | min–max decimation of time series, thinning of paths |
//! | `legend.rs` | legend rows and glyphs, dashed series |
//! | `time.rs` | time-series panels: mesh, shaded intervals |

pub(crate) mod axes;
pub(crate) mod colors;
pub(crate) mod decimate;
mod error;
pub(crate) mod font;
pub(crate) mod legend;
pub(crate) mod render;
pub(crate) mod time;

pub(crate) use error::draw_error;
pub use error::FigureError;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// The error of a drawing operation on backend `DB`.
pub(crate) type DrawError<DB> = DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>;
/// The result of a drawing operation on backend `DB`.
pub(crate) type DrawResult<DB> = Result<(), DrawError<DB>>;
/// A 2D chart with `f64` axes.
pub(crate) type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;
