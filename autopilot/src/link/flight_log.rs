//! The autopilot's CSV flight log (`autopilot run --log FILE`), one row per lockstep step:
//! estimate, setpoints, inputs (U1..U4, motor commands), the truth as received, the mode,
//! and every channel's adaptive state (the APID's k̂p, k̂i, k̂d, r̂ and s; the SMC-STA's v).
//!
//! # Crash safety
//! Rows collect in memory and reach the operating system in whole rows, by one `write(2)`,
//! at least once per simulated second and once per wall second in which rows were written
//! ([`row_file::RowFile`]). A `kill -9` of the process loses at most the rows of the last second: what
//! was written is in the kernel's page cache, which outlives the process (only a power cut
//! or a kernel crash before the kernel writes it back loses more; the log is not fsynced).
//! Because writes end on a row boundary, a killed process leaves no partial row either; the
//! reader (`sitl::flight_log::Table`) still skips a final line without its newline, which a
//! full disk or a power cut can leave.

use std::io::Write;
use std::path::Path;

use row_file::RowFile;

use super::sim::Truth;
use crate::flight::control::LawState;
use crate::flight::stack::StackOutput;

/// The log's header line. Units are in the names; the APID gains and r̂ are in the units of
/// the channel's output mapping (`docs/sitl.md`, Logs).
pub const LOG_HEADER: &str = "time_us,phase,est_n_m,est_e_m,est_d_m,est_vn_m_s,est_ve_m_s,est_vd_m_s,\
est_roll_rad,est_pitch_rad,est_yaw_rad,ref_n_m,ref_e_m,ref_d_m,u1_n,u2_n,u3_n,u4_n_m,\
m1,m2,m3,m4,truth_n_m,truth_e_m,truth_d_m,truth_roll_rad,truth_pitch_rad,truth_yaw_rad,\
est_pos_err_m,ref_roll_rad,ref_pitch_rad,ref_yaw_rad,mode,ref_vn_m_s,ref_ve_m_s,ref_vd_m_s,\
kp_x,ki_x,kd_x,r_hat_x,s_x_m_s,sta_v_x_m_s2,\
kp_y,ki_y,kd_y,r_hat_y,s_y_m_s,sta_v_y_m_s2,\
kp_z,ki_z,kd_z,r_hat_z,s_z_m_s,sta_v_z_m_s2,\
kp_roll,ki_roll,kd_roll,r_hat_roll,s_roll_rad_s,sta_v_roll_rad_s2,\
kp_pitch,ki_pitch,kd_pitch,r_hat_pitch,s_pitch_rad_s,sta_v_pitch_rad_s2,\
kp_yaw,ki_yaw,kd_yaw,r_hat_yaw,s_yaw_rad_s,sta_v_yaw_rad_s2";

/// The six per-channel columns of a [`LawState`]: k̂p, k̂i, k̂d, r̂, s, v (NaN where the law
/// has no such state).
fn law_columns(s: &LawState) -> [f64; 6] {
    let nan = f64::NAN;
    match *s {
        LawState::Apid { gains, r_hat, s } => [gains.kp, gains.ki, gains.kd, r_hat, s, nan],
        LawState::Sta { v } => [nan, nan, nan, nan, nan, v],
        LawState::Tanh => [nan; 6],
    }
}

/// The CSV flight log (module doc).
pub struct FlightLog {
    out: RowFile,
    origin: Option<Truth>,
}

impl FlightLog {
    /// Create (truncate) the log at `path` and write its header.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        use anyhow::Context as _;
        let out = RowFile::create(path, LOG_HEADER)
            .with_context(|| format!("cannot create flight log {}", path.display()))?;
        Ok(Self { out, origin: None })
    }

    /// One row: the step's output, the truth last received, and the control law's states
    /// (in `Axis::ALL` order). Truth positions are relative to the first truth sample (where
    /// the estimator's frame starts). Written to the file within a second (module doc).
    pub fn row(
        &mut self,
        o: &StackOutput,
        truth: Option<Truth>,
        laws: &[LawState; 6],
    ) -> std::io::Result<()> {
        let s = &o.status;
        let e = s.estimate.state;
        let r = s.reference.map(|r| r.pos_ned_m).unwrap_or([f64::NAN; 3]);
        let rv = s.reference.map(|r| r.vel_ned_m_s).unwrap_or([f64::NAN; 3]);
        if self.origin.is_none() {
            self.origin = truth;
        }
        let (tp, ta) = match (truth, self.origin) {
            (Some(t), Some(origin)) => (t.pos_ned_from(&origin), t.euler_rad),
            _ => ([f64::NAN; 3], [f64::NAN; 3]),
        };
        let err = (0..3)
            .map(|i| (e.pos_ned_m[i] - tp[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let line = self.out.row();
        // Shortest round-trip text, as `{:?}` but several times faster (zmij).
        let mut num = zmij::Buffer::new();
        let mut cell = |line: &mut Vec<u8>, v: f64| {
            line.push(b',');
            line.extend_from_slice(num.format(v).as_bytes());
        };
        // Writing into a Vec cannot fail.
        let _ = write!(line, "{},{:?}", s.time_us, s.phase);
        for v in e
            .pos_ned_m
            .iter()
            .chain(&e.vel_ned_m_s)
            .chain(&e.euler_rad)
            .chain(&r)
            .chain(&s.u)
            .chain(&o.motor_cmd)
            .chain(&tp)
            .chain(&ta)
            .chain(std::iter::once(&err))
            .chain(&s.att_ref_rad.unwrap_or([f64::NAN; 3]))
        {
            cell(line, *v);
        }
        let _ = write!(line, ",{:?}", s.mode);
        for v in rv.into_iter().chain(laws.iter().flat_map(law_columns)) {
            cell(line, v);
        }
        line.push(b'\n');
        self.out.end_row(s.time_us)
    }

    /// Write every buffered row to the OS now.
    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::flight::control::apid::PidGains;
    use crate::flight::sensors::SensorFrame;
    use crate::flight::stack::{FlightStack, StackConfig};

    fn temp_file(test: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("autopilot-log-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir.join("log.csv")
    }

    #[test]
    fn logged_numbers_read_back_bit_for_bit() {
        let mut num = zmij::Buffer::new();
        for v in [
            0.0,
            -0.0,
            1.0,
            -0.25,
            0.1 + 0.2,
            1e-7,
            -3.0e-310,
            1e16,
            f64::MAX,
            f64::MIN_POSITIVE,
            std::f64::consts::PI,
        ] {
            let text = num.format(v);
            let back: f64 = text.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v:?} written as {text}");
        }
        assert_eq!(num.format(f64::NAN), "NaN");
        assert_eq!(num.format(f64::NEG_INFINITY), "-inf");
    }

    #[test]
    fn each_row_has_a_value_for_every_header_column_and_the_law_states_in_axis_order() {
        let path = temp_file("columns");
        let config = StackConfig::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        )))
        .unwrap();
        let mut stack = FlightStack::new(config);
        let out = stack.step(&SensorFrame::default(), 5000);
        let apid = LawState::Apid {
            gains: PidGains {
                kp: 0.8,
                ki: 0.0,
                kd: 0.3,
            },
            r_hat: -0.25,
            s: 1e-3,
        };
        let laws = [
            LawState::Sta { v: 0.125 },
            LawState::Tanh,
            apid,
            apid,
            apid,
            apid,
        ];
        let mut log = FlightLog::create(&path).unwrap();
        log.row(&out, None, &laws).unwrap();
        log.flush().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let row: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(header.len(), 36 + 36);
        assert_eq!(row.len(), header.len());
        let cell = |name: &str| row[header.iter().position(|h| *h == name).unwrap()];
        assert_eq!(cell("time_us"), "5000");
        assert_eq!(cell("phase"), "Disarmed");
        assert_eq!(cell("sta_v_x_m_s2"), "0.125");
        assert_eq!(cell("kp_x"), "NaN");
        assert_eq!(cell("kp_y"), "NaN");
        assert_eq!(cell("sta_v_y_m_s2"), "NaN");
        assert_eq!(
            ["kp_z", "ki_z", "kd_z", "r_hat_z", "s_z_m_s", "sta_v_z_m_s2"].map(cell),
            ["0.8", "0.0", "0.3", "-0.25", "0.001", "NaN"]
        );
        assert_eq!(cell("s_yaw_rad_s"), "0.001");
        // On the ground there is no reference.
        assert_eq!(cell("ref_vd_m_s"), "NaN");
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }
}
