//! CSV export of a run's time series, one row per control step.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use super::ReportError;
use crate::trace::{RunTrace, TraceSample};

/// Header line of the files written by [`write_trace_csv`], without the line end.
pub const TRACE_CSV_HEADER: &str = "t_s,x_m,y_m,z_m,x_ref_m,y_ref_m,z_ref_m,\
roll_rad,pitch_rad,yaw_rad,roll_ref_rad,pitch_ref_rad,yaw_ref_rad,u1_n,u2_n,u3_n,u4_n_m";

/// Writes `run` to `path` as CSV: one header line ([`TRACE_CSV_HEADER`]) and then one row
/// per sample, in time order.
///
/// Columns: time (s); measured position x, y, z and its reference (m); measured roll,
/// pitch, yaw and their reference (rad, ZYX Euler of the FRD body); control inputs U1, U2,
/// U3 (N) and U4 (N·m). Positions are in the NED world frame, so **z points down**: hovering
/// 1 m above the ground is `z_m = -1`. Numbers are written with Rust's shortest round-trip
/// formatting, so parsing a field gives back the exact `f64` (non-finite values appear as
/// `NaN`, `inf` or `-inf`).
///
/// The parent folder must already exist; creating it is the caller's job. Any failure to
/// create or write the file is returned as [`ReportError::Io`] naming `path`.
pub fn write_trace_csv(path: &Path, run: &RunTrace) -> Result<(), ReportError> {
    let io_err = |source: std::io::Error| ReportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create(path).map_err(io_err)?;
    let mut out = BufWriter::new(file);
    writeln!(out, "{TRACE_CSV_HEADER}").map_err(io_err)?;
    for sample in &run.samples {
        write_row(&mut out, sample).map_err(io_err)?;
    }
    out.flush().map_err(io_err)
}

/// Writes one sample as a CSV row, fields in [`TRACE_CSV_HEADER`] order.
fn write_row(out: &mut impl Write, s: &TraceSample) -> std::io::Result<()> {
    let fields = std::iter::once(s.t_s)
        .chain(s.pos_ned_m)
        .chain(s.pos_ref_ned_m)
        .chain(s.att_rad)
        .chain(s.att_ref_rad)
        .chain(s.u);
    for (i, value) in fields.enumerate() {
        if i > 0 {
            out.write_all(b",")?;
        }
        write!(out, "{value}")?;
    }
    out.write_all(b"\n")
}

/// File name for the CSV trace of `run`: `<controller>_<unperturbed|perturbed>.csv`, e.g.
/// `apid_unperturbed.csv` or `sta_perturbed.csv`.
///
/// Characters of the controller name other than ASCII letters, digits, `-` and `_` are
/// replaced by `_` so that the name is always a plain file name.
pub fn trace_file_name(run: &RunTrace) -> String {
    let controller: String = run
        .controller
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    let state = if run.perturbed {
        "perturbed"
    } else {
        "unperturbed"
    };
    format!("{controller}_{state}.csv")
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn unique_dir(tag: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        std::env::temp_dir().join(format!("sitl-csv-{tag}-{}-{nanos}", std::process::id()))
    }

    fn sample(k: usize) -> TraceSample {
        let t = k as f64 * 0.005;
        TraceSample {
            t_s: t,
            pos_ned_m: [t.cos() / 3.0, t.sin() * 1e-17, -1.0 - t / 7.0],
            pos_ref_ned_m: [t.cos(), t.sin(), -1.0],
            att_rad: [0.1 * t, -0.2 * t, std::f64::consts::PI / 3.0],
            att_ref_rad: [0.0, -0.0, 1.0 / 3.0],
            u: [0.63 + t * 1e-9, 1e-300, -2.5e-5, 1.0 / 7.0],
        }
    }

    fn run(controller: &str, perturbed: bool, n: usize) -> RunTrace {
        RunTrace {
            controller: controller.to_owned(),
            perturbed,
            samples: (0..n).map(sample).collect(),
        }
    }

    #[test]
    fn written_file_parses_back_exactly() -> Result<(), Box<dyn std::error::Error>> {
        let dir = unique_dir("roundtrip");
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("apid_unperturbed.csv");
        let r = run("apid", false, 250);
        write_trace_csv(&path, &r)?;

        let text = std::fs::read_to_string(&path)?;
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(TRACE_CSV_HEADER));
        assert_eq!(TRACE_CSV_HEADER.split(',').count(), 17);
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), r.samples.len());
        for (row, s) in rows.iter().zip(&r.samples) {
            let values = row
                .split(',')
                .map(str::parse::<f64>)
                .collect::<Result<Vec<f64>, _>>()?;
            let expected: Vec<f64> = std::iter::once(s.t_s)
                .chain(s.pos_ned_m)
                .chain(s.pos_ref_ned_m)
                .chain(s.att_rad)
                .chain(s.att_ref_rad)
                .chain(s.u)
                .collect();
            assert_eq!(values.len(), 17);
            for (got, want) in values.iter().zip(&expected) {
                assert_eq!(got.to_bits(), want.to_bits(), "row {row}");
            }
        }
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn empty_run_writes_header_only() -> Result<(), Box<dyn std::error::Error>> {
        let dir = unique_dir("empty");
        std::fs::create_dir_all(&dir)?;
        let path = dir.join("x.csv");
        write_trace_csv(&path, &run("sta", true, 0))?;
        assert_eq!(
            std::fs::read_to_string(&path)?,
            format!("{TRACE_CSV_HEADER}\n")
        );
        std::fs::remove_dir_all(&dir)?;
        Ok(())
    }

    #[test]
    fn missing_directory_is_io_error_naming_path() {
        let path = unique_dir("missing").join("sub").join("sta_perturbed.csv");
        match write_trace_csv(&path, &run("sta", true, 3)) {
            Err(ReportError::Io { path: p, .. }) => assert_eq!(p, path),
            other => panic!("expected ReportError::Io, got {other:?}"),
        }
    }

    #[test]
    fn file_names() {
        assert_eq!(
            trace_file_name(&run("apid", false, 0)),
            "apid_unperturbed.csv"
        );
        assert_eq!(trace_file_name(&run("sta", true, 0)), "sta_perturbed.csv");
        assert_eq!(trace_file_name(&run("tanh", true, 0)), "tanh_perturbed.csv");
        assert_eq!(
            trace_file_name(&run("a/b c", false, 0)),
            "a_b_c_unperturbed.csv"
        );
    }
}
