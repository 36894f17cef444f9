//! Reports of runs: text tables, JSON, CSV traces and SVG figures.

pub mod csv;
pub mod plots;

use std::path::PathBuf;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file or folder could not be written.
    #[error("cannot write {path}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The plotting library failed on a figure.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// The figure's file.
        path: PathBuf,
        /// The plotting library's message.
        message: String,
    },
}
