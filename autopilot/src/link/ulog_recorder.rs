//! The ULog flight logs: one file per flight, from arming to disarming (PX4's default
//! `SDLOG_MODE` 0), at `<dir>/YYYY-MM-DD/HH_MM_SS.ulg` (PX4's names), the date and time
//! being the log epoch (`--log-epoch`, Unix s) plus the simulated time of arming.
//!
//! Each file has the definitions (formats of [`crate::ulog::topics`], info messages, every
//! parameter's value at arming) and then the data: the periodic topics at their rates of
//! simulated time ([`PERIODIC`]), `vehicle_status`, `vehicle_land_detected` and
//! `mission_result` also when they change, and from the stack's journal the commands and
//! their answers, parameter changes, sticks and every STATUSTEXT as a logged string.
//!
//! # Crash safety
//! As the CSV log ([`row_file::RowFile`]): whole messages reach the OS in one `write(2)` at
//! least once per simulated second and once per wall second. A `kill -9` loses at most the
//! last second and leaves no partial message, so the file parses up to there. A sync
//! message starts every simulated second.

use std::path::PathBuf;

use row_file::RowFile;

use super::sim::Truth;
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::journal::Record;
use crate::flight::stack::{FlightStack, StackOutput};
use crate::params::table::{ParamTable, ParamValue as TableValue};
use crate::ulog::topics::{self, MissionView, Step, TruthNed};
use crate::ulog::{self, Format, ParamValue, Sample};

/// A periodic topic: its format, its interval of simulated time (µs) and its sample.
type Periodic = (&'static Format, u64, fn(&Step) -> Option<Sample>);

/// The periodic topics and their intervals: 50 Hz for the estimate, the references, the
/// motors, the law's state and the truth (the same steps: `sim_truth` and
/// `vehicle_local_position` pair sample for sample), the IMU at 100 Hz, the rest slower.
pub const PERIODIC: [Periodic; 13] = [
    (&topics::VEHICLE_ATTITUDE, 20_000, |s| {
        Some(topics::vehicle_attitude(s))
    }),
    (&topics::VEHICLE_LOCAL_POSITION, 20_000, |s| {
        Some(topics::vehicle_local_position(s))
    }),
    (&topics::VEHICLE_GLOBAL_POSITION, 100_000, |s| {
        Some(topics::vehicle_global_position(s))
    }),
    (&topics::VEHICLE_STATUS, 200_000, |s| {
        Some(topics::vehicle_status(s))
    }),
    (&topics::VEHICLE_LAND_DETECTED, 1_000_000, |s| {
        Some(topics::vehicle_land_detected(s))
    }),
    (&topics::SENSOR_COMBINED, 10_000, topics::sensor_combined),
    (&topics::VEHICLE_ATTITUDE_SETPOINT, 20_000, |s| {
        Some(topics::vehicle_attitude_setpoint(s))
    }),
    (&topics::VEHICLE_LOCAL_POSITION_SETPOINT, 20_000, |s| {
        Some(topics::vehicle_local_position_setpoint(s))
    }),
    (&topics::ACTUATOR_MOTORS, 20_000, |s| {
        Some(topics::actuator_motors(s))
    }),
    (&topics::BATTERY_STATUS, 200_000, |s| {
        Some(topics::battery_status(s))
    }),
    (&topics::ESTIMATOR_STATUS, 200_000, |s| {
        Some(topics::estimator_status(s))
    }),
    (&topics::APID_GAINS, 20_000, |s| Some(topics::apid_gains(s))),
    (&topics::SIM_TRUTH, 20_000, topics::sim_truth),
];

/// Journal records of the last this long before arming go into the flight's log, µs.
const PRE_ARM_US: u64 = 2_000_000;

/// At most this many of them.
const PRE_ARM_RECORDS: usize = 256;

/// A gap between steps longer than this is marked as a dropout, µs.
const GAP_US: u64 = 50_000;

/// The recorder's settings.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// The log folder.
    pub dir: PathBuf,
    /// Unix time of simulated time 0, s.
    pub epoch_unix_s: u64,
    /// Our system id (vehicle_status, sys_uuid).
    pub system_id: u8,
}

/// The civil date and time (UTC) of `unix_s`: (year, month, day, hour, minute, second).
pub fn civil_time(unix_s: u64) -> (i64, u32, u32, u32, u32, u32) {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    // Days since 1970-01-01 to a proleptic Gregorian date (eras of 400 years).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (
        year,
        month,
        day,
        (secs / 3600) as u32,
        (secs / 60 % 60) as u32,
        (secs % 60) as u32,
    )
}

/// The log file's path relative to the log folder for a flight armed at `unix_s`:
/// `YYYY-MM-DD/HH_MM_SS.ulg`.
pub fn log_name(unix_s: u64) -> PathBuf {
    let (y, mo, d, h, mi, s) = civil_time(unix_s);
    PathBuf::from(format!("{y:04}-{mo:02}-{d:02}")).join(format!("{h:02}_{mi:02}_{s:02}.ulg"))
}

/// One flight's open file.
struct OpenLog {
    path: PathBuf,
    out: RowFile,
    /// The last slot (time / interval) each periodic topic was written in.
    slots: [Option<u64>; PERIODIC.len()],
    last_status: Option<Vec<u8>>,
    last_land: Option<Vec<u8>>,
    last_mission: Option<MissionView>,
    reached: Option<u16>,
    last_step_us: u64,
    last_sync_s: u64,
}

/// The ULog recorder (module doc).
pub struct UlogRecorder {
    config: RecorderConfig,
    open: Option<OpenLog>,
    /// The first truth sample: `sim_truth`'s NED origin, as the estimator's.
    origin: Option<Truth>,
    written: Vec<PathBuf>,
    /// The journal of the last [`PRE_ARM_US`] on the ground.
    before_arming: Vec<(u64, Record)>,
}

fn io_error(e: ulog::UlogError) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, e)
}

fn param_value(v: TableValue) -> ParamValue {
    match v {
        TableValue::Int32(i) => ParamValue::Int32(i),
        TableValue::Real32(f) => ParamValue::Float(f),
    }
}

impl UlogRecorder {
    /// A recorder writing into `config.dir` (created when the first flight starts).
    pub fn new(config: RecorderConfig) -> Self {
        Self {
            config,
            open: None,
            origin: None,
            written: Vec::new(),
            before_arming: Vec::new(),
        }
    }

    /// The files started so far, in order (the last one may still be open).
    pub fn files(&self) -> &[PathBuf] {
        &self.written
    }

    /// After each step: open a file at arming, write what is due, take the stack's journal,
    /// close the file at disarming. `truth` is the simulator's truth of the step.
    pub fn record(
        &mut self,
        stack: &mut FlightStack,
        output: &StackOutput,
        truth: Option<Truth>,
    ) -> std::io::Result<()> {
        if self.origin.is_none() {
            self.origin = truth;
        }
        let (mut journal, lost) = stack.take_journal();
        let armed = output.status.phase.is_armed();
        let t = output.status.time_us;
        if self.open.is_none() {
            // On the ground the last seconds are kept: the arming command (answered between
            // two steps) and the texts just before it go into the flight's log.
            self.before_arming.append(&mut journal);
            self.before_arming
                .retain(|(at, _)| at.saturating_add(PRE_ARM_US) >= t);
            let excess = self.before_arming.len().saturating_sub(PRE_ARM_RECORDS);
            self.before_arming.drain(..excess);
            if !armed {
                return Ok(());
            }
            let name = self.start(stack, t)?;
            stack.set_flight_log(Some(name));
            journal = std::mem::take(&mut self.before_arming);
        }
        let Some(log) = self.open.as_mut() else {
            return Ok(());
        };
        let home = stack.config().home;
        let frame = LocalFrame::new(GeoPoint::from(home));
        let readings = stack.readings();
        let laws = stack.controller().law_states();
        let truth_ned = match (truth, self.origin) {
            (Some(tr), Some(o)) => Some(TruthNed {
                time_us: tr.time_us,
                pos_ned_m: tr.pos_ned_from(&o),
                vel_ned_m_s: tr.vel_ned_m_s,
                euler_rad: tr.euler_rad,
                geo: [tr.lat_deg, tr.lon_deg, tr.alt_amsl_m],
            }),
            _ => None,
        };
        let step = Step {
            output,
            readings: &readings,
            laws: &laws,
            truth: truth_ned,
            frame: &frame,
            full_thrust_n: stack.config().nominal.full_thrust_n(),
            system_id: self.config.system_id,
        };
        let mission = MissionView {
            current: stack.mission_current(),
            total: u16::try_from(stack.mission_len()).unwrap_or(u16::MAX),
            state: stack.mission_state(),
            reached: log.reached,
        };
        log.write_step(&step, &journal, lost, mission)?;
        if !armed {
            // The flight is over: the last samples are in, write them out and close.
            if let Some(mut log) = self.open.take() {
                stack.set_flight_log(None);
                log.out.flush()?;
                tracing::info!(file = %log.path.display(), "flight log closed");
            }
        }
        Ok(())
    }

    /// Write everything buffered to the OS now.
    pub fn flush(&mut self) -> std::io::Result<()> {
        match self.open.as_mut() {
            Some(l) => l.out.flush(),
            None => Ok(()),
        }
    }

    /// Create the file of a flight armed at simulated time `t_us` and write its definitions;
    /// its name relative to the log folder.
    fn start(&mut self, stack: &FlightStack, t_us: u64) -> std::io::Result<String> {
        let mut unix_s = self.config.epoch_unix_s + t_us / 1_000_000;
        // A name already taken (a second flight in the same simulated second, or an old
        // file) moves on by a second: a log is never overwritten.
        let (name, path) = loop {
            let name = log_name(unix_s);
            let p = self.config.dir.join(&name);
            if !p.exists() {
                break (name, p);
            }
            unix_s += 1;
        };
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        let defs = definitions(stack, t_us, self.config.system_id).map_err(io_error)?;
        let out = RowFile::create_new(&path, &defs)?;
        tracing::info!(file = %path.display(), "flight log started");
        self.written.push(path.clone());
        self.open = Some(OpenLog {
            path,
            out,
            slots: [None; PERIODIC.len()],
            last_status: None,
            last_land: None,
            last_mission: None,
            reached: None,
            last_step_us: t_us,
            last_sync_s: t_us / 1_000_000,
        });
        Ok(name.to_string_lossy().into_owned())
    }
}

/// Header, flag bits, formats, info, the parameters' values, and the subscriptions.
fn definitions(stack: &FlightStack, t_us: u64, system_id: u8) -> Result<Vec<u8>, ulog::UlogError> {
    let mut out = Vec::with_capacity(16 * 1024);
    ulog::header(&mut out, t_us);
    ulog::flag_bits(&mut out);
    for f in topics::ALL {
        ulog::format(&mut out, f)?;
    }
    ulog::info_str(&mut out, "sys_name", "Mambo APID SITL")?;
    ulog::info_str(&mut out, "ver_hw", "MAMBO_SITL")?;
    ulog::info_str(&mut out, "ver_sw", env!("CARGO_PKG_VERSION"))?;
    ulog::info_str(&mut out, "sys_os_name", std::env::consts::OS)?;
    ulog::info_str(&mut out, "sys_toolchain", "rustc")?;
    ulog::info_str(&mut out, "sys_uuid", &format!("MAMBOSITL{system_id:03}"))?;
    ulog::info_str(
        &mut out,
        "sys_controller",
        &stack.config().controller.to_string(),
    )?;
    ulog::info_i32(&mut out, "time_ref_utc", 0)?;
    for i in 0..ParamTable::count() {
        if let (Some(name), Some(v)) = (ParamTable::name(i), ParamTable::get(stack.config(), i)) {
            ulog::parameter(&mut out, name, param_value(v))?;
        }
    }
    for f in topics::ALL {
        ulog::add_logged(&mut out, topics::id_of(f), f.name)?;
    }
    Ok(out)
}

impl OpenLog {
    fn data(&mut self, format: &Format, sample: &Sample) -> std::io::Result<()> {
        ulog::data(self.out.row(), topics::id_of(format), sample.bytes()).map_err(io_error)
    }

    fn write_step(
        &mut self,
        step: &Step,
        journal: &[(u64, Record)],
        lost: u64,
        mission: MissionView,
    ) -> std::io::Result<()> {
        let t = step.output.status.time_us;
        let second = t / 1_000_000;
        if second > self.last_sync_s {
            self.last_sync_s = second;
            ulog::sync(self.out.row());
        }
        let gap = t.saturating_sub(self.last_step_us);
        if gap > GAP_US {
            ulog::dropout(
                self.out.row(),
                u16::try_from(gap / 1000).unwrap_or(u16::MAX),
            );
        }
        self.last_step_us = t;
        if lost > 0 {
            let text = format!("flight log: {lost} journal records lost");
            ulog::logging(self.out.row(), 4, t, &text).map_err(io_error)?;
        }
        for (at, record) in journal {
            self.journal_record(*at, record)?;
        }
        for (i, (format, interval_us, sample)) in PERIODIC.iter().enumerate() {
            let slot = t / interval_us;
            if self.slots[i] == Some(slot) {
                continue;
            }
            if let Some(s) = sample(step) {
                self.slots[i] = Some(slot);
                self.data(format, &s)?;
            }
        }
        // On change too.
        let status = topics::vehicle_status(step);
        if self.last_status.as_deref() != Some(&status.bytes()[8..]) {
            self.last_status = Some(status.bytes()[8..].to_vec());
            self.data(&topics::VEHICLE_STATUS, &status)?;
        }
        let land = topics::vehicle_land_detected(step);
        if self.last_land.as_deref() != Some(&land.bytes()[8..]) {
            self.last_land = Some(land.bytes()[8..].to_vec());
            self.data(&topics::VEHICLE_LAND_DETECTED, &land)?;
        }
        let mission = MissionView {
            reached: self.reached,
            ..mission
        };
        if self.last_mission != Some(mission) {
            self.last_mission = Some(mission);
            self.data(&topics::MISSION_RESULT, &topics::mission_result(t, mission))?;
        }
        self.out.end_row(t)
    }

    fn journal_record(&mut self, at: u64, record: &Record) -> std::io::Result<()> {
        match record {
            Record::Text { level, text } => {
                ulog::logging(self.out.row(), *level, at, text).map_err(io_error)?;
            }
            Record::Command {
                command,
                params,
                target,
                source,
            } => {
                let c = topics::CommandRecord {
                    command: *command,
                    params: *params,
                    target: *target,
                    source: *source,
                };
                self.data(&topics::VEHICLE_COMMAND, &topics::vehicle_command(at, &c))?;
            }
            Record::Ack {
                command,
                result,
                target,
            } => {
                let s = topics::vehicle_command_ack(at, *command, *result, *target);
                self.data(&topics::VEHICLE_COMMAND_ACK, &s)?;
            }
            Record::Param {
                name,
                value,
                integer,
            } => {
                let v = if *integer {
                    ParamValue::Int32(*value as i32)
                } else {
                    ParamValue::Float(*value as f32)
                };
                ulog::parameter(self.out.row(), name, v).map_err(io_error)?;
            }
            Record::Sticks {
                roll,
                pitch,
                yaw,
                throttle,
            } => {
                let s = topics::manual_control_setpoint(at, *roll, *pitch, *yaw, *throttle);
                self.data(&topics::MANUAL_CONTROL_SETPOINT, &s)?;
            }
            Record::Reached(seq) => self.reached = Some(*seq),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::flight::commander::Command;
    use crate::flight::sensors::resting_frame;
    use crate::flight::stack::StackConfig;

    fn temp_dir(test: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ulog-rec-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// The messages of a ULog file after its header: (type, payload).
    fn messages(bytes: &[u8]) -> Vec<(u8, Vec<u8>)> {
        let mut out = Vec::new();
        let mut i = 16;
        while i + 3 <= bytes.len() {
            let size = usize::from(u16::from_le_bytes([bytes[i], bytes[i + 1]]));
            let kind = bytes[i + 2];
            assert!(
                i + 3 + size <= bytes.len(),
                "message at {i} runs past the end"
            );
            out.push((kind, bytes[i + 3..i + 3 + size].to_vec()));
            i += 3 + size;
        }
        assert_eq!(i, bytes.len(), "trailing bytes");
        out
    }

    #[test]
    fn a_flight_from_arming_to_disarming_is_one_parseable_file_with_its_texts_and_params() {
        let dir = temp_dir("flight");
        let config = StackConfig::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        )))
        .unwrap();
        let mut stack = FlightStack::new(config);
        let mut rec = UlogRecorder::new(RecorderConfig {
            dir: dir.clone(),
            epoch_unix_s: 1_798_137_203,
            system_id: 1,
        });
        let mut k = 1;
        let step = |stack: &mut FlightStack, rec: &mut UlogRecorder, k: &mut u64| {
            let out = stack.step(&resting_frame(*k, true), *k * 5000);
            rec.record(stack, &out, None).unwrap();
            *k += 1;
        };
        while !(k > 200 && stack.estimate().is_valid()) {
            step(&mut stack, &mut rec, &mut k);
            assert!(k < 8000, "no valid estimate");
        }
        assert!(
            rec.files().is_empty(),
            "nothing is logged on the ground, disarmed"
        );
        // Long before arming: not in the log; just before (the arming command): in it.
        stack.journal(Record::Reached(9));
        for _ in 0..600 {
            step(&mut stack, &mut rec, &mut k);
        }
        stack.journal(Record::Text {
            level: 6,
            text: "Armed by test".into(),
        });
        stack.command(Command::Arm).unwrap();
        for _ in 0..400 {
            step(&mut stack, &mut rec, &mut k);
        }
        stack.journal(Record::Text {
            level: 4,
            text: "Takeoff refused: test".into(),
        });
        stack.journal(Record::Param {
            name: "MPC_XY_CRUISE",
            value: 1.5,
            integer: false,
        });
        stack.journal(Record::Command {
            command: 22,
            params: [0.0, 0.0, 0.0, f64::NAN, 47.0, 8.0, 1.5],
            target: (1, 1),
            source: (255, 190),
        });
        stack.journal(Record::Ack {
            command: 22,
            result: 0,
            target: (255, 190),
        });
        stack.journal(Record::Sticks {
            roll: 0.25,
            pitch: -0.5,
            yaw: 0.0,
            throttle: 0.1,
        });
        step(&mut stack, &mut rec, &mut k);
        stack.command(Command::Disarm { force: false }).unwrap();
        for _ in 0..10 {
            step(&mut stack, &mut rec, &mut k);
        }
        assert_eq!(rec.files().len(), 1);
        assert_eq!(stack.flight_log(), None, "closed at disarming");
        let path = rec.files()[0].clone();
        // Armed after about 1 + k/200 s of simulated time.
        assert!(
            path.starts_with(dir.join("2026-12-24")),
            "{}",
            path.display()
        );
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..8], b"ULog\x01\x12\x35\x01");
        let msgs = messages(&bytes);
        assert_eq!(msgs[0].0, b'B', "flag bits first");
        let formats = msgs.iter().filter(|m| m.0 == b'F').count();
        assert_eq!(formats, topics::ALL.len());
        let params = msgs.iter().filter(|m| m.0 == b'P').count();
        assert_eq!(
            params,
            usize::from(ParamTable::count()) + 1,
            "all, and the change"
        );
        // Every data message has its format's size.
        let mut samples = [0usize; topics::ALL.len()];
        for (kind, payload) in &msgs {
            if *kind == b'D' {
                let id = usize::from(u16::from_le_bytes([payload[0], payload[1]]));
                assert_eq!(
                    payload.len() - 2,
                    topics::ALL[id].size(),
                    "{}",
                    topics::ALL[id].name
                );
                samples[id] += 1;
            }
        }
        // 2 s armed at 200 Hz: 50 Hz topics have about 100 samples, the IMU about 200.
        let n = |f: &Format| samples[usize::from(topics::id_of(f))];
        assert!(
            (99..=103).contains(&n(&topics::VEHICLE_LOCAL_POSITION)),
            "{samples:?}"
        );
        assert!(
            (199..=203).contains(&n(&topics::SENSOR_COMBINED)),
            "{samples:?}"
        );
        assert_eq!(n(&topics::SIM_TRUTH), 0, "no truth was given");
        for f in [
            &topics::VEHICLE_COMMAND,
            &topics::VEHICLE_COMMAND_ACK,
            &topics::MANUAL_CONTROL_SETPOINT,
        ] {
            assert_eq!(n(f), 1, "{}: one journal record, one sample", f.name);
        }
        let texts: Vec<&Vec<u8>> = msgs.iter().filter(|m| m.0 == b'L').map(|m| &m.1).collect();
        assert_eq!(
            texts.len(),
            2,
            "{:?}",
            texts
                .iter()
                .map(|t| String::from_utf8_lossy(&t[9..]).into_owned())
                .collect::<Vec<_>>()
        );
        assert_eq!(&texts[0][9..], b"Armed by test");
        assert_eq!(texts[1][0], b'4');
        assert_eq!(&texts[1][9..], b"Takeoff refused: test");
        let result = topics::id_of(&topics::MISSION_RESULT).to_le_bytes();
        let reached = msgs
            .iter()
            .filter(|m| m.0 == b'D' && m.1[..2] == result)
            .map(|m| i32::from_le_bytes(m.1[10..14].try_into().unwrap()))
            .collect::<Vec<_>>();
        assert_eq!(
            reached,
            [-1],
            "the item reached 3 s before arming is not this flight's"
        );
        let syncs = msgs.iter().filter(|m| m.0 == b'S').count();
        assert!((2..=3).contains(&syncs), "one a simulated second: {syncs}");

        // A second flight is a second file, named later; the first is untouched.
        stack.command(Command::Arm).unwrap();
        step(&mut stack, &mut rec, &mut k);
        rec.flush().unwrap();
        assert_eq!(rec.files().len(), 2);
        assert!(rec.files()[1] > rec.files()[0]);
        assert_eq!(std::fs::read(&path).unwrap(), bytes);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn civil_time_matches_known_dates_and_names_follow_px4() {
        assert_eq!(civil_time(0), (1970, 1, 1, 0, 0, 0));
        // 2000-02-29 12:34:56 UTC.
        assert_eq!(civil_time(951_827_696), (2000, 2, 29, 12, 34, 56));
        // 2026-12-24 18:33:23 UTC.
        assert_eq!(civil_time(1_798_137_203), (2026, 12, 24, 18, 33, 23));
        assert_eq!(
            log_name(1_798_137_203),
            PathBuf::from("2026-12-24/18_33_23.ulg")
        );
    }
}
