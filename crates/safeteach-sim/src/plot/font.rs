//! The bundled font (DejaVu Sans, `assets/DejaVuSans.ttf`, licence beside it) and the text styles
//! of every figure and plot, so that no system font is needed.

use super::FigureError;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::sync::OnceLock;

const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
/// The family name the bundled font is registered under.
pub(crate) const FONT: &str = "sans-serif";

/// Figure titles (px).
pub(crate) const TITLE_PX: u32 = 26;
/// Panel titles (px).
pub(crate) const PANEL_TITLE_PX: u32 = 20;
/// Axis descriptions (px).
pub(crate) const DESC_PX: u32 = 19;
/// Tick labels (px).
pub(crate) const TICK_PX: u32 = 16;
/// Legend entries (px).
pub(crate) const LEGEND_PX: u32 = 17;
/// Notes printed above a panel (px).
pub(crate) const NOTE_PX: u32 = 16;

/// Registers the bundled DejaVu Sans as the renderer's `sans-serif` font (once per process).
pub(crate) fn ensure_font() -> Result<(), FigureError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            register_font(FONT, FontStyle::Normal, FONT_BYTES)
                .map_err(|_| "not a valid OpenType font".to_string())
        })
        .clone()
        .map_err(FigureError::Font)
}

/// Black text of `px` pixels in the bundled font.
pub(crate) fn text_style(px: u32) -> TextStyle<'static> {
    (FONT, px).into_font().color(&BLACK)
}
