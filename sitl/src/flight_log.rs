//! Reading the two SITL logs back: the autopilot's flight log (estimate, reference, phase,
//! motors, truth as received) and the simulator's truth log (exact truth, motor commands
//! received). Columns are found by their header names.
//!
//! Both logs are read while they are written, or after a `kill -9`: a final line without
//! its newline is a row cut off mid-write (the writers write whole rows, but a full disk or a
//! power cut can still cut one) and is skipped, not read as a short row.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Why a log could not be read.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A column is missing or a value does not parse.
    #[error("{path}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

/// A CSV table with named columns of numbers (non-numeric cells read as NaN) and the raw
/// text of each cell.
#[derive(Debug, Clone)]
pub struct Table {
    columns: HashMap<String, usize>,
    rows: Vec<Vec<String>>,
    path: PathBuf,
}

impl Table {
    /// Read `path`, skipping a final line without its newline (module doc).
    pub fn read(path: &Path) -> Result<Self, LogError> {
        let bytes = std::fs::read(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&bytes, path)
    }

    /// Parse the bytes of a log read from `path` (named in errors), as [`Table::read`].
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self, LogError> {
        let format = |what: &str| LogError::Format {
            path: path.to_path_buf(),
            what: what.into(),
        };
        // Everything up to the last newline; a torn row cannot split a UTF-8 sequence
        // before it.
        let complete = match bytes.iter().rposition(|b| *b == b'\n') {
            Some(end) => &bytes[..=end],
            None if bytes.is_empty() => return Err(format("empty file")),
            None => return Err(format("no complete header line")),
        };
        let text = std::str::from_utf8(complete).map_err(|e| format(&format!("not UTF-8: {e}")))?;
        let mut lines = text.lines();
        let header = lines.next().ok_or_else(|| format("empty file"))?;
        let columns = header
            .split(',')
            .enumerate()
            .map(|(i, c)| (c.trim().to_string(), i))
            .collect();
        let rows = lines
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split(',').map(|c| c.trim().to_string()).collect())
            .collect();
        Ok(Self {
            columns,
            rows,
            path: path.to_path_buf(),
        })
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// True when there are no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    fn index(&self, name: &str) -> Result<usize, LogError> {
        self.columns
            .get(name)
            .copied()
            .ok_or_else(|| LogError::Format {
                path: self.path.clone(),
                what: format!("no column `{name}`"),
            })
    }

    /// True if the column exists.
    pub fn has(&self, name: &str) -> bool {
        self.columns.contains_key(name)
    }

    /// A column as numbers (NaN where a cell is not a number).
    pub fn numbers(&self, name: &str) -> Result<Vec<f64>, LogError> {
        let i = self.index(name)?;
        Ok(self
            .rows
            .iter()
            .map(|r| r.get(i).and_then(|c| c.parse().ok()).unwrap_or(f64::NAN))
            .collect())
    }

    /// A column as integers (time stamps).
    pub fn integers(&self, name: &str) -> Result<Vec<u64>, LogError> {
        let i = self.index(name)?;
        self.rows
            .iter()
            .enumerate()
            .map(|(k, r)| {
                r.get(i)
                    .and_then(|c| c.parse().ok())
                    .ok_or_else(|| LogError::Format {
                        path: self.path.clone(),
                        what: format!("row {}: `{name}` is not an integer", k + 2),
                    })
            })
            .collect()
    }

    /// A column as text.
    pub fn text(&self, name: &str) -> Result<Vec<String>, LogError> {
        let i = self.index(name)?;
        Ok(self
            .rows
            .iter()
            .map(|r| r.get(i).cloned().unwrap_or_default())
            .collect())
    }
}

/// Figures of a take-off / hold / land flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverFigures {
    /// Start and end of the Hold phase, simulated s.
    pub hold_window_s: (f64, f64),
    /// Largest |altitude − target| of the truth during the hold, m.
    pub hold_max_alt_error_m: f64,
    /// RMS of altitude − target of the truth during the hold, m.
    pub hold_rms_alt_error_m: f64,
    /// RMS of the 3-D estimator position error against truth while armed, m.
    pub estimator_rms_m: f64,
    /// Largest 3-D estimator position error while armed, m.
    pub estimator_max_m: f64,
    /// Steps while armed.
    pub armed_steps: usize,
    /// From the start of the landing to the disarm, simulated s (NaN if either is missing).
    pub landing_s: f64,
    /// Simulated time at the last row, s.
    pub end_s: f64,
}

/// Analyse an autopilot flight log, with exact truth from the simulator log when given
/// (joined on `time_us`); else the truth the autopilot logged from HIL_STATE_QUATERNION.
pub fn hover_figures(
    autopilot_log: &Path,
    simulator_log: Option<&Path>,
    target_alt_m: f64,
) -> Result<HoverFigures, LogError> {
    let ap = Table::read(autopilot_log)?;
    let t = ap.integers("time_us")?;
    let phase = ap.text("phase")?;
    let est: Vec<Vec<f64>> = ["est_n_m", "est_e_m", "est_d_m"]
        .iter()
        .map(|c| ap.numbers(c))
        .collect::<Result<_, _>>()?;
    let mut truth: Vec<Vec<f64>> = ["truth_n_m", "truth_e_m", "truth_d_m"]
        .iter()
        .map(|c| ap.numbers(c))
        .collect::<Result<_, _>>()?;
    if let Some(p) = simulator_log {
        let sim = Table::read(p)?;
        let st = sim.integers("time_us")?;
        let cols: Vec<Vec<f64>> = ["pos_n_m", "pos_e_m", "pos_d_m"]
            .iter()
            .map(|c| sim.numbers(c))
            .collect::<Result<_, _>>()?;
        let by_time: HashMap<u64, usize> = st.iter().enumerate().map(|(i, t)| (*t, i)).collect();
        // The estimator's frame starts where the vehicle rests at power-on; the simulator's
        // log starts one step later (row k is the world after the k-th answer), still at rest.
        let origin = (!st.is_empty()).then_some(0);
        for (k, tk) in t.iter().enumerate() {
            for axis in 0..3 {
                truth[axis][k] = match (by_time.get(tk), origin) {
                    (Some(&i), Some(o)) => cols[axis][i] - cols[axis][o],
                    _ => f64::NAN,
                };
            }
        }
    }
    let mut hold = (f64::NAN, f64::NAN);
    let (mut max_alt, mut sum_alt, mut n_alt) = (0.0f64, 0.0, 0usize);
    let (mut max_est, mut sum_est, mut n_est) = (0.0f64, 0.0, 0usize);
    let (mut landing_from, mut disarmed_at) = (f64::NAN, f64::NAN);
    for k in 0..t.len() {
        let ts = t[k] as f64 * 1e-6;
        let p = phase[k].as_str();
        if p == "Landing" && landing_from.is_nan() {
            landing_from = ts;
        }
        if p == "Disarmed" && landing_from.is_finite() && disarmed_at.is_nan() {
            disarmed_at = ts;
        }
        if p == "Hold" {
            if hold.0.is_nan() {
                hold.0 = ts;
            }
            hold.1 = ts;
            let e = -truth[2][k] - target_alt_m;
            if e.is_finite() {
                max_alt = max_alt.max(e.abs());
                sum_alt += e * e;
                n_alt += 1;
            }
        }
        if p != "Disarmed" {
            let e = (0..3)
                .map(|a| (est[a][k] - truth[a][k]).powi(2))
                .sum::<f64>()
                .sqrt();
            if e.is_finite() {
                max_est = max_est.max(e);
                sum_est += e * e;
                n_est += 1;
            }
        }
    }
    let rms = |s: f64, n: usize| {
        if n > 0 {
            (s / n as f64).sqrt()
        } else {
            f64::NAN
        }
    };
    Ok(HoverFigures {
        hold_window_s: hold,
        hold_max_alt_error_m: if n_alt > 0 { max_alt } else { f64::NAN },
        hold_rms_alt_error_m: rms(sum_alt, n_alt),
        estimator_rms_m: rms(sum_est, n_est),
        estimator_max_m: if n_est > 0 { max_est } else { f64::NAN },
        armed_steps: n_est,
        landing_s: disarmed_at - landing_from,
        end_s: t.last().map_or(0.0, |v| *v as f64 * 1e-6),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn parse(text: &str) -> Result<Table, LogError> {
        Table::parse(text.as_bytes(), Path::new("log.csv"))
    }

    #[test]
    fn a_final_row_cut_off_mid_write_is_skipped() {
        // A kill or a full disk in the middle of the third row: "2000,0.2" of "2000,0.25,Hold".
        let t = parse("time_us,x,phase\n0,0.5,Idle\n1000,-1e-7,Hold\n2000,0.2").unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.integers("time_us").unwrap(), vec![0, 1000]);
        assert_eq!(t.numbers("x").unwrap(), vec![0.5, -1e-7]);
        assert_eq!(t.text("phase").unwrap(), vec!["Idle", "Hold"]);
    }

    #[test]
    fn a_cut_inside_the_time_stamp_does_not_give_a_wrong_time() {
        // "20" is what is left of "2000,…": read as a row it would be t = 20 µs.
        let t = parse("time_us,x\n0,1.0\n1000,2.0\n20").unwrap();
        assert_eq!(t.integers("time_us").unwrap(), vec![0, 1000]);
    }

    #[test]
    fn complete_files_read_every_row_and_a_torn_header_is_an_error() {
        let t = parse("time_us,x\n0,1.0\n1000,NaN\n").unwrap();
        assert_eq!(t.len(), 2);
        assert!(t.numbers("x").unwrap()[1].is_nan());
        assert_eq!(parse("time_us,x\n").unwrap().len(), 0);
        for (text, what) in [("", "empty file"), ("time_us,x", "no complete header line")] {
            match parse(text) {
                Err(LogError::Format { what: w, .. }) => assert_eq!(w, what),
                other => panic!("{text:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn a_torn_multibyte_character_at_the_end_is_skipped_with_its_row() {
        let mut bytes = b"time_us,mode\n0,Hold\n5000,\xc3".to_vec();
        let t = Table::parse(&bytes, Path::new("log.csv")).unwrap();
        assert_eq!(t.len(), 1);
        bytes.extend_from_slice(b"\xa9\n");
        let t = Table::parse(&bytes, Path::new("log.csv")).unwrap();
        assert_eq!(t.text("mode").unwrap(), vec!["Hold", "\u{e9}"]);
    }
}
