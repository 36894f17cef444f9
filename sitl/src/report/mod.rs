//! Reports of runs: text tables, JSON, CSV traces and SVG figures.

pub mod csv;
pub mod plots;

use std::path::{Path, PathBuf};

use crate::trace::RunTrace;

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

/// Write one CSV trace per run and the figures of [`plots::write_figures`] into the existing
/// folder `dir`; returns the files written, in that order.
pub fn write_traces_and_figures(
    dir: &Path,
    traces: &[RunTrace],
) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    for t in traces {
        let p = dir.join(csv::trace_file_name(t));
        csv::write_trace_csv(&p, t)?;
        written.push(p);
    }
    written.extend(plots::write_figures(dir, traces)?);
    Ok(written)
}
