//! Why figures, plots or the report could not be written.

use std::fmt::Display;
use std::path::{Path, PathBuf};

/// Why figures or the report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// A field that must hold data holds none.
    #[error("figure data: `{field}` is empty")]
    Empty {
        /// The field, e.g. `t` or `tau`.
        field: String,
    },
    /// A field's length does not match the field it must match.
    #[error(
        "figure data: `{field}` has {found} entries but `{reference}` has {expected} \
         (they must have one entry each)"
    )]
    LengthMismatch {
        /// The field whose length is wrong, e.g. `rho_un` or `h[1]`.
        field: String,
        /// The field it is compared with, e.g. `t` or `obstacles`.
        reference: String,
        /// The length of `reference`.
        expected: usize,
        /// The length of `field`.
        found: usize,
    },
    /// A value is NaN or infinite.
    #[error("figure data: `{field}` has a non-finite value at index {index}")]
    NonFinite {
        /// The field, e.g. `h[0]`.
        field: String,
        /// The step (or entry) index.
        index: usize,
    },
    /// A value is finite but not acceptable.
    #[error("figure data: `{field}`: {reason}")]
    Invalid {
        /// The field, e.g. `active_intervals[2]`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The bundled font could not be registered with the renderer.
    #[error("the bundled font DejaVuSans.ttf could not be loaded: {0}")]
    Font(String),
    /// A directory could not be created.
    #[error("could not create directory {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A figure could not be drawn or encoded.
    #[error("could not draw {}: {reason}", path.display())]
    Draw {
        /// The file being drawn.
        path: PathBuf,
        /// The renderer's message.
        reason: String,
    },
    /// A file could not be written.
    #[error("could not write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file could not be read (a figure to embed in the report).
    #[error("could not read {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A [`FigureError::Draw`] of `path` with the renderer's message.
pub(crate) fn draw_error(path: &Path, e: impl Display) -> FigureError {
    FigureError::Draw {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}
