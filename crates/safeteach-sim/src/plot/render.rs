//! Rendering one drawing to `<stem>.png` and `<stem>.svg`, each written completely or not at all.

use super::{draw_error, DrawResult, FigureError};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// A drawing for any backend (the same routine draws the PNG and the SVG).
pub(crate) trait Plot {
    /// Draws on `root` (already filled white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Creates `dir` (and its parents) if missing.
pub(crate) fn create_dir(dir: &Path) -> Result<(), FigureError> {
    std::fs::create_dir_all(dir).map_err(|source| FigureError::CreateDir {
        path: dir.to_path_buf(),
        source,
    })
}

/// Renders `plot` at `size` pixels as `<stem>.png` and `<stem>.svg` in `dir`; returns both paths.
pub(crate) fn render(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    plot: &impl Plot,
) -> Result<[PathBuf; 2], FigureError> {
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));

    // PNG: the bitmap backend saves on `present` (and, on failure, on drop), so draw into a temporary
    // file with a `.png` extension (the encoder picks the format from it) and rename on success.
    let tmp = dir.join(format!(".{stem}.tmp.png"));
    let result = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(&png, e))?;
        plot.draw(&root).map_err(|e| draw_error(&png, e))?;
        root.present().map_err(|e| draw_error(&png, e))
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, &png).map_err(|source| {
        let _ = std::fs::remove_file(&tmp);
        FigureError::Write {
            path: png.clone(),
            source,
        }
    })?;

    let mut text = String::new();
    {
        let root = SVGBackend::with_string(&mut text, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(&svg, e))?;
        plot.draw(&root).map_err(|e| draw_error(&svg, e))?;
        root.present().map_err(|e| draw_error(&svg, e))?;
    }
    std::fs::write(&svg, text).map_err(|source| FigureError::Write {
        path: svg.clone(),
        source,
    })?;
    Ok([png, svg])
}
