//! MAV_CMD_PREFLIGHT_CALIBRATION, simulated: the SITL vehicle has no sensor to calibrate,
//! so a calibration is a script of STATUSTEXTs in PX4's `[cal]` protocol, said over a few
//! seconds of wall-clock time, which MAVSDK's Calibration plugin and QGroundControl follow to
//! the end. Nothing in the flight stack changes.
//!
//! The protocol (PX4 `src/modules/commander/calibration_messages.h`, parsed by MAVSDK's
//! `calibration_statustext_parser.cpp` and QGC's sensors page): `[cal] calibration started:
//! 2 <sensor>` (2 is the protocol version), then `[cal] progress <N>` (N in 0..100), for the
//! six-sided calibrations `[cal] <side> orientation detected` and `[cal] <side> side done,
//! rotate to a different side` (the magnetometer's progress as `[cal] <side> side
//! calibration: progress <N>`), and at the end `[cal] calibration done: <sensor>`. A
//! cancel is answered `[cal] calibration cancelled`. Every other `[cal]` text is an
//! instruction a client only shows.
//!
//! Gyroscope and level horizon: ten progress steps, then done. Accelerometer and
//! magnetometer: the vehicle cannot be turned over in SITL, so each of the six sides is
//! "detected" in turn, [`SIDE_MS`] apart, down first (the pose it really has on the
//! ground), then the others in PX4's order (back, front, left, right, up); each side is
//! measured (accelerometer) or rotated about (magnetometer) and done before the next.

use std::collections::VecDeque;

use crate::flight::navigator::Severity;

/// One progress step of the gyroscope and level calibrations, ms (ten steps).
pub const STEP_MS: f64 = 150.0;

/// One side of the accelerometer and magnetometer calibrations, ms (six sides).
pub const SIDE_MS: f64 = 400.0;

/// The `[cal]` protocol version PX4 speaks (the number in "calibration started: 2 ...").
const PROTOCOL_VERSION: u32 = 2;

/// A sensor calibration this vehicle simulates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// param1 = 1.
    Gyro,
    /// param2 = 1.
    Mag,
    /// param5 = 1.
    Accel,
    /// param5 = 2 (board level, "level horizon").
    Level,
}

impl Sensor {
    /// The protocol's name of the sensor.
    pub fn name(self) -> &'static str {
        match self {
            Sensor::Gyro => "gyro",
            Sensor::Mag => "mag",
            Sensor::Accel => "accel",
            Sensor::Level => "level",
        }
    }
}

/// What a PREFLIGHT_CALIBRATION asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Request {
    /// Calibrate a sensor.
    Start(Sensor),
    /// Every parameter 0: cancel the calibration running, if any (PX4's cancel).
    Cancel,
}

/// The request in PREFLIGHT_CALIBRATION's param1..param7 (NaN read as 0), checked in PX4's
/// order (its commander's), or why this vehicle does not take it.
pub fn request(p: [f32; 7]) -> Result<Request, &'static str> {
    let n = p.map(|v| if v.is_finite() { v.trunc() as i64 } else { 0 });
    // PX4: 3 in param1, param5 or param7 is a temperature calibration.
    if n[0] == 3 || n[4] == 3 || n[6] == 3 {
        return Err("temperature not simulated");
    }
    match n {
        [1, ..] => Ok(Request::Start(Sensor::Gyro)),
        [_, 1, ..] => Ok(Request::Start(Sensor::Mag)),
        [_, _, 1, ..] => Err("baro not simulated"),
        [_, _, _, 1 | 2, ..] => Err("the Mambo has no RC"),
        [_, _, _, _, 1, ..] => Ok(Request::Start(Sensor::Accel)),
        [_, _, _, _, 2, ..] => Ok(Request::Start(Sensor::Level)),
        [_, _, _, _, 4, ..] => Err("quick accel not simulated"),
        [_, _, _, _, _, 1 | 2, _] => Err("the Mambo has no airspeed"),
        [_, _, _, _, _, _, 1] => Err("the Mambo has no ESC"),
        [0, 0, 0, 0, 0, 0, _] => Ok(Request::Cancel),
        _ => Err("unknown parameters"),
    }
}

/// A side of the vehicle, as PX4's orientation detection names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Back,
    Front,
    Left,
    Right,
    Up,
    Down,
}

/// PX4's order of the sides in "[cal] pending: ...".
const PX4_ORDER: [Side; 6] = [
    Side::Back,
    Side::Front,
    Side::Left,
    Side::Right,
    Side::Up,
    Side::Down,
];

/// The order the simulated sides are "detected" in: down first (the vehicle's real pose).
const DETECTION_ORDER: [Side; 6] = [
    Side::Down,
    Side::Back,
    Side::Front,
    Side::Left,
    Side::Right,
    Side::Up,
];

impl Side {
    fn name(self) -> &'static str {
        match self {
            Side::Back => "back",
            Side::Front => "front",
            Side::Left => "left",
            Side::Right => "right",
            Side::Up => "up",
            Side::Down => "down",
        }
    }
}

/// A calibration in progress: its texts, each due at a wall-clock time (ms).
#[derive(Debug, Clone)]
pub struct Calibration {
    sensor: Sensor,
    script: VecDeque<(f64, String)>,
}

impl Calibration {
    /// A calibration of `sensor` started at `now_ms`; its first text is due at once.
    pub fn start(sensor: Sensor, now_ms: f64) -> Self {
        let mut s = Script {
            at_ms: now_ms,
            texts: VecDeque::new(),
        };
        s.say(
            0.0,
            format!(
                "[cal] calibration started: {PROTOCOL_VERSION} {}",
                sensor.name()
            ),
        );
        match sensor {
            Sensor::Gyro | Sensor::Level => {
                for step in 1..=10 {
                    s.say(STEP_MS, progress(10 * step));
                }
            }
            Sensor::Accel | Sensor::Mag => sides(&mut s, sensor),
        }
        s.say(
            STEP_MS / 2.0,
            format!("[cal] calibration done: {}", sensor.name()),
        );
        Self {
            sensor,
            script: s.texts,
        }
    }

    /// The sensor being calibrated.
    pub fn sensor(&self) -> Sensor {
        self.sensor
    }

    /// The texts due by `now_ms` (ms), in order, with their severity.
    pub fn poll(&mut self, now_ms: f64) -> Vec<(Severity, String)> {
        let mut due = Vec::new();
        while let Some((at, _)) = self.script.front()
            && *at <= now_ms
        {
            if let Some((_, text)) = self.script.pop_front() {
                due.push((Severity::Info, text));
            }
        }
        due
    }

    /// True once every text has been said (the calibration is done).
    pub fn is_done(&self) -> bool {
        self.script.is_empty()
    }

    /// Cancel it: the protocol's text (critical, as PX4 says it).
    pub fn cancel(self) -> (Severity, String) {
        (
            Severity::Critical,
            "[cal] calibration cancelled".to_string(),
        )
    }
}

/// Texts being laid out in time.
struct Script {
    at_ms: f64,
    texts: VecDeque<(f64, String)>,
}

impl Script {
    /// `text` due `after_ms` after the previous one.
    fn say(&mut self, after_ms: f64, text: String) {
        self.at_ms += after_ms;
        self.texts.push_back((self.at_ms, text));
    }
}

fn progress(percent: u32) -> String {
    format!("[cal] progress <{}>", percent.min(100))
}

/// The six sides of an accelerometer or magnetometer calibration, one after the other.
fn sides(s: &mut Script, sensor: Sensor) {
    s.say(0.0, "[cal] SITL: each side is detected in turn".to_string());
    let mut done: Vec<Side> = Vec::new();
    for side in DETECTION_ORDER {
        let pending: Vec<&str> = PX4_ORDER
            .iter()
            .filter(|p| !done.contains(p))
            .map(|p| p.name())
            .collect();
        // A quarter of the side to "detect" it, the rest to measure it.
        let detect_ms = SIDE_MS / 4.0;
        let work_ms = SIDE_MS - detect_ms;
        s.say(0.0, format!("[cal] pending: {}", pending.join(" ")));
        s.say(
            detect_ms,
            format!("[cal] {} orientation detected", side.name()),
        );
        let n = done.len() as u32;
        match sensor {
            Sensor::Mag => {
                s.say(
                    0.0,
                    format!("[cal] rotating about the {} side", side.name()),
                );
                // PX4's mag progress: the sides done, plus this side's share so far.
                for k in 1..=4 {
                    let p = (n * 100 / 6 + (100 / 6) * k / 4).min(100);
                    s.say(
                        work_ms / 4.0,
                        format!("[cal] {} side calibration: progress <{p}>", side.name()),
                    );
                }
            }
            _ => {
                s.say(0.0, format!("[cal] measuring the {} side", side.name()));
                // PX4's accel progress: 17 per side done (capped at 100 here).
                s.say(work_ms, progress(17 * (n + 1)));
            }
        }
        s.say(
            0.0,
            format!(
                "[cal] {} side done, rotate to a different side",
                side.name()
            ),
        );
        done.push(side);
    }
    // The magnetometer's fit (PX4: its own last progress); the accelerometer's sixth side
    // said 100 already.
    if sensor == Sensor::Mag {
        s.say(STEP_MS / 2.0, progress(100));
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    /// Every text of a calibration started at 0 ms, with its due time.
    fn all(sensor: Sensor) -> Vec<(f64, String)> {
        Calibration::start(sensor, 0.0).script.into_iter().collect()
    }

    fn percent(text: &str) -> Option<u32> {
        let (_, rest) = text.split_once("progress <")?;
        rest.strip_suffix('>')?.parse().ok()
    }

    #[test]
    fn the_calibrations_are_requested_as_px4_reads_the_parameters() {
        let p = |i: usize, v: f32| {
            let mut p = [0.0; 7];
            p[i] = v;
            p
        };
        assert_eq!(request(p(0, 1.0)), Ok(Request::Start(Sensor::Gyro)));
        assert_eq!(request(p(1, 1.0)), Ok(Request::Start(Sensor::Mag)));
        assert_eq!(request(p(4, 1.0)), Ok(Request::Start(Sensor::Accel)));
        assert_eq!(request(p(4, 2.0)), Ok(Request::Start(Sensor::Level)));
        assert_eq!(request([0.0; 7]), Ok(Request::Cancel));
        assert_eq!(request([f32::NAN; 7]), Ok(Request::Cancel));
        assert_eq!(request(p(2, 1.0)), Err("baro not simulated"));
        assert_eq!(request(p(3, 1.0)), Err("the Mambo has no RC"));
        assert_eq!(request(p(4, 4.0)), Err("quick accel not simulated"));
        assert_eq!(request(p(5, 2.0)), Err("the Mambo has no airspeed"));
        assert_eq!(request(p(6, 1.0)), Err("the Mambo has no ESC"));
        assert_eq!(request(p(0, 3.0)), Err("temperature not simulated"));
        assert_eq!(request(p(0, 2.0)), Err("unknown parameters"));
    }

    #[test]
    fn a_gyro_calibration_starts_progresses_to_100_and_is_done_in_under_2_s() {
        let texts = all(Sensor::Gyro);
        assert_eq!(texts[0], (0.0, "[cal] calibration started: 2 gyro".into()));
        let (end, last) = texts.last().unwrap();
        assert_eq!(last, "[cal] calibration done: gyro");
        assert!(*end < 2000.0, "{end} ms");
        let p: Vec<u32> = texts.iter().filter_map(|(_, t)| percent(t)).collect();
        assert_eq!(p, (1..=10).map(|k| 10 * k).collect::<Vec<_>>());
        let level = all(Sensor::Level);
        assert_eq!(level[0].1, "[cal] calibration started: 2 level");
        assert_eq!(level.last().unwrap().1, "[cal] calibration done: level");
    }

    #[test]
    fn an_accel_calibration_detects_and_finishes_all_six_sides_down_first() {
        let texts = all(Sensor::Accel);
        let t: Vec<&str> = texts.iter().map(|(_, t)| t.as_str()).collect();
        assert_eq!(t[0], "[cal] calibration started: 2 accel");
        assert!(t.contains(&"[cal] pending: back front left right up down"));
        let detected: Vec<&str> = t
            .iter()
            .filter_map(|t| {
                t.strip_prefix("[cal] ")?
                    .strip_suffix(" orientation detected")
            })
            .collect();
        assert_eq!(detected, ["down", "back", "front", "left", "right", "up"]);
        let done: Vec<&str> = t
            .iter()
            .filter_map(|t| {
                t.strip_prefix("[cal] ")?
                    .strip_suffix(" side done, rotate to a different side")
            })
            .collect();
        assert_eq!(done, detected);
        // The last pending list names the last side only.
        assert!(t.contains(&"[cal] pending: up"));
        let p: Vec<u32> = t.iter().filter_map(|t| percent(t)).collect();
        assert_eq!(p, [17, 34, 51, 68, 85, 100]);
        assert_eq!(t.last(), Some(&"[cal] calibration done: accel"));
        let end = texts.last().unwrap().0;
        assert!((2000.0..4000.0).contains(&end), "{end} ms");
        // Every text fits one STATUSTEXT.
        assert!(t.iter().all(|t| t.len() <= 50), "{t:?}");
    }

    #[test]
    fn a_mag_calibration_reports_side_progress_rising_to_100() {
        let texts = all(Sensor::Mag);
        let t: Vec<&str> = texts.iter().map(|(_, t)| t.as_str()).collect();
        assert_eq!(t[0], "[cal] calibration started: 2 mag");
        let side: Vec<u32> = t
            .iter()
            .filter(|t| t.contains("side calibration: progress"))
            .filter_map(|t| percent(t))
            .collect();
        assert_eq!(side.len(), 24);
        assert!(side.windows(2).all(|w| w[0] <= w[1]), "{side:?}");
        assert!(t.contains(&"[cal] down side calibration: progress <4>"));
        assert_eq!(t[t.len() - 2], "[cal] progress <100>");
        assert_eq!(t.last(), Some(&"[cal] calibration done: mag"));
        assert!(t.iter().all(|t| t.len() <= 50), "{t:?}");
    }

    #[test]
    fn texts_come_when_due_and_the_calibration_is_done_after_the_last() {
        let mut c = Calibration::start(Sensor::Gyro, 1000.0);
        assert!(c.poll(999.0).is_empty());
        let first = c.poll(1000.0);
        assert_eq!(
            first,
            vec![(Severity::Info, "[cal] calibration started: 2 gyro".into())]
        );
        let rest = c.poll(1000.0 + 11.0 * STEP_MS);
        assert_eq!(rest.len(), 11);
        assert!(c.is_done());
        assert_eq!(
            Calibration::start(Sensor::Mag, 0.0).cancel(),
            (Severity::Critical, "[cal] calibration cancelled".into())
        );
    }
}
