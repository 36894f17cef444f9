//! The figures of one `sitl bench` run, as one text table or one JSON object, and the
//! RotorPy peer run they are compared with.

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::bench::{TimedRun, UploadRun};
use crate::bench_swarm::SwarmRun;
use crate::hover_circle::HoverCircleRun;

/// A row that was measured, skipped on request or for a missing prerequisite, or failed.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome<T> {
    /// Measured.
    Done(T),
    /// Not measured, and why (not an error: a flag, or a missing peer).
    Skipped(String),
    /// The measurement failed, and why.
    Failed(String),
}

impl<T> Outcome<T> {
    /// The value when measured.
    pub fn done(&self) -> Option<&T> {
        match self {
            Outcome::Done(v) => Some(v),
            _ => None,
        }
    }

    /// True for a failed measurement.
    pub fn failed(&self) -> bool {
        matches!(self, Outcome::Failed(_))
    }

    fn json(&self, f: impl FnOnce(&T) -> Value) -> Value {
        match self {
            Outcome::Done(v) => f(v),
            Outcome::Skipped(why) => json!({ "skipped": why }),
            Outcome::Failed(why) => json!({ "failed": why }),
        }
    }

    fn text(&self, f: impl FnOnce(&T) -> String) -> String {
        match self {
            Outcome::Done(v) => f(v),
            Outcome::Skipped(why) => format!("skipped: {why}"),
            Outcome::Failed(why) => format!("FAILED: {why}"),
        }
    }
}

/// One round of the three timed flights at --speed max, each as its real-time factor
/// (None: skipped or failed in that round).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Round {
    /// The in-process hover-and-circle flight.
    pub inprocess: Option<f64>,
    /// The two-process flight over PX4's TCP.
    pub tcp: Option<f64>,
    /// The two-process flight over a Unix-domain socket.
    pub unix: Option<f64>,
}

impl Round {
    /// The real-time factors of one round's flights.
    pub fn of(
        inprocess: &Outcome<HoverCircleRun>,
        tcp: &Outcome<TimedRun>,
        unix: &Outcome<TimedRun>,
    ) -> Self {
        Self {
            inprocess: inprocess.done().map(HoverCircleRun::real_time_factor),
            tcp: tcp.done().map(TimedRun::real_time_factor),
            unix: unix.done().map(TimedRun::real_time_factor),
        }
    }

    /// Two processes over TCP as a fraction of one process (1: as fast).
    pub fn tcp_ratio(&self) -> Option<f64> {
        Some(self.tcp? / self.inprocess?)
    }

    /// Two processes over the Unix socket as a fraction of one process.
    pub fn unix_ratio(&self) -> Option<f64> {
        Some(self.unix? / self.inprocess?)
    }
}

/// The median of `values` (the mean of the middle two for an even count); None if empty.
pub fn median(mut values: Vec<f64>) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => values.get(n / 2).copied(),
        _ => Some((values[n / 2 - 1] + values[n / 2]) / 2.0),
    }
}

/// The 1-, 5- and 15-minute load averages of the machine now (Linux `/proc/loadavg`).
pub fn load_average() -> Option<[f64; 3]> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut w = text.split_whitespace().map(|x| x.parse::<f64>().ok());
    Some([w.next()??, w.next()??, w.next()??])
}

/// What the RotorPy script printed.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
pub struct RotorPyRun {
    /// Wall time of the simulation, s.
    pub wall_s: f64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall seconds per simulated second.
    pub wall_s_per_sim_s: f64,
    /// RMS distance from the reference trajectory, m.
    pub rms_tracking_error_m: f64,
    /// The RotorPy package version.
    pub rotorpy_version: String,
}

/// Parse the script's output: the last line of stdout that is a JSON object.
pub fn parse_rotorpy(stdout: &str) -> Result<RotorPyRun, String> {
    let line = stdout
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('{'))
        .ok_or_else(|| "no JSON object on the script's stdout".to_string())?;
    let r: RotorPyRun =
        serde_json::from_str(line).map_err(|e| format!("the script's JSON: {e}"))?;
    if !(r.wall_s_per_sim_s.is_finite() && r.wall_s_per_sim_s > 0.0) {
        return Err(format!(
            "the script's wall_s_per_sim_s is {}",
            r.wall_s_per_sim_s
        ));
    }
    Ok(r)
}

/// Run `python script --duration D --json` (at most `wall_cap`); a missing python or script
/// is a skip, a failing script a failure.
pub fn run_rotorpy(
    python: &Path,
    script: &Path,
    duration_s: f64,
    wall_cap: Duration,
) -> Outcome<RotorPyRun> {
    if !python.is_file() {
        return Outcome::Skipped(format!("no python at {}", python.display()));
    }
    if !script.is_file() {
        return Outcome::Skipped(format!("no script at {}", script.display()));
    }
    let child = Command::new(python)
        .arg(script)
        .args(["--duration", &format!("{duration_s}"), "--json"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let mut child = match child {
        Ok(c) => c,
        Err(e) => return Outcome::Failed(format!("starting {}: {e}", python.display())),
    };
    // The output is small (one JSON line and a few warnings): read it once it has exited.
    let deadline = Instant::now() + wall_cap;
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if Instant::now() >= deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return Outcome::Failed(format!(
                    "no answer within {:.0} s",
                    wall_cap.as_secs_f64()
                ));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Outcome::Failed(format!("waiting for the script: {e}")),
        }
    }
    let out = match child.wait_with_output() {
        Ok(o) => o,
        Err(e) => return Outcome::Failed(format!("reading the script's output: {e}")),
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        // A script that cannot import RotorPy is a missing prerequisite, not our failure.
        if err.contains("No module named") {
            return Outcome::Skipped(format!("the script cannot import its modules: {last}"));
        }
        return Outcome::Failed(format!("the script exited with {}: {last}", out.status));
    }
    match parse_rotorpy(&stdout) {
        Ok(r) => Outcome::Done(r),
        Err(e) => Outcome::Failed(e),
    }
}

/// Every figure of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// One control step per law (name, µs).
    pub control_us: Vec<(String, f64)>,
    /// One RK4 step of the rigid body, µs.
    pub physics_step_us: f64,
    /// RK4 sub-steps per world step.
    pub physics_substeps: u32,
    /// One world step (sub-steps, wind, sensors), µs.
    pub world_step_us: f64,
    /// The in-process hover-and-circle flight.
    pub inprocess: Outcome<HoverCircleRun>,
    /// The two-process flight at --speed max (PX4's TCP link).
    pub lockstep: Outcome<TimedRun>,
    /// The same over a Unix-domain socket.
    pub lockstep_unix: Outcome<TimedRun>,
    /// The mission upload over loopback.
    pub upload: Outcome<UploadRun>,
    /// The paced flight at --speed 1.
    pub pacing: Outcome<TimedRun>,
    /// The RotorPy peer on the same scenario.
    pub rotorpy: Outcome<RotorPyRun>,
    /// Every round of the three timed flights (the first is the rows above), for the
    /// two-process over one-process ratios (`--rounds`).
    pub rounds: Vec<Round>,
    /// The load averages before the first round and after the last.
    pub load: [Option<[f64; 3]>; 2],
    /// N vehicles at --speed 1: CPU per vehicle, and how many held 1×.
    pub swarm: Outcome<SwarmRun>,
}

impl BenchReport {
    /// The autopilot's peak resident set over the two-process runs, KiB.
    pub fn autopilot_peak_kib(&self) -> Option<u64> {
        let a = self.lockstep.done().and_then(|r| r.autopilot_peak_kib);
        let b = self.upload.done().and_then(|r| r.autopilot_peak_kib);
        let c = self.lockstep_unix.done().and_then(|r| r.autopilot_peak_kib);
        a.max(b).max(c)
    }

    /// RotorPy's wall time per simulated second over ours (> 1: we are faster).
    pub fn rotorpy_ratio(&self) -> Option<f64> {
        let ours = self.inprocess.done()?.wall_per_sim();
        let theirs = self.rotorpy.done()?.wall_s_per_sim_s;
        Some(theirs / ours)
    }

    /// The median over the rounds of the TCP and the Unix ratio.
    pub fn median_ratios(&self) -> (Option<f64>, Option<f64>) {
        let tcp = self.rounds.iter().filter_map(Round::tcp_ratio).collect();
        let unix = self.rounds.iter().filter_map(Round::unix_ratio).collect();
        (median(tcp), median(unix))
    }

    fn ratios_json(&self) -> Value {
        let (tcp, unix) = self.median_ratios();
        let rounds: Vec<Value> = self
            .rounds
            .iter()
            .map(|r| {
                json!({
                    "inprocess_real_time_factor": r.inprocess,
                    "tcp_real_time_factor": r.tcp,
                    "unix_real_time_factor": r.unix,
                    "tcp_over_inprocess": r.tcp_ratio(),
                    "unix_over_inprocess": r.unix_ratio(),
                })
            })
            .collect();
        json!({
            "rounds": rounds,
            "median_tcp_over_inprocess": tcp,
            "median_unix_over_inprocess": unix,
            "load_average_before": self.load[0],
            "load_average_after": self.load[1],
        })
    }

    /// True when a measurement failed (a skip is not a failure).
    pub fn any_failed(&self) -> bool {
        self.inprocess.failed()
            || self.lockstep.failed()
            || self.lockstep_unix.failed()
            || self.upload.failed()
            || self.pacing.failed()
            || self.rotorpy.failed()
            || self.swarm.failed()
    }

    /// One JSON object.
    pub fn to_json(&self) -> Value {
        let lockstep_json = |r: &TimedRun| {
            json!({
                "steps": r.steps,
                "sim_s": r.sim_s,
                "wall_s": r.wall_s,
                "step_us": r.step_us(),
                "real_time_factor": r.real_time_factor(),
            })
        };
        let control: serde_json::Map<String, Value> = self
            .control_us
            .iter()
            .map(|(k, v)| (k.clone(), json!(v)))
            .collect();
        json!({
            "control_step_us": control,
            "physics_step_us": self.physics_step_us,
            "physics_substeps": self.physics_substeps,
            "world_step_us": self.world_step_us,
            "inprocess_hover_circle": self.inprocess.json(|r| json!({
                "steps": r.steps,
                "sim_s": r.sim_s,
                "wall_s": r.wall_s,
                "step_us": r.step_us(),
                "real_time_factor": r.real_time_factor(),
                "wall_s_per_sim_s": r.wall_per_sim(),
                "radius_rms_m": r.radius_rms_m,
                "altitude_rms_m": r.altitude_rms_m,
            })),
            "lockstep_max": self.lockstep.json(lockstep_json),
            "lockstep_max_unix": self.lockstep_unix.json(lockstep_json),
            "mission_upload": self.upload.json(|r| json!({
                "items": r.items,
                "wall_s": r.wall_s,
            })),
            "autopilot_peak_kib": self.autopilot_peak_kib(),
            "pacing_1x": self.pacing.json(|r| json!({
                "sim_s": r.sim_s,
                "wall_s": r.wall_s,
                "error_percent": (r.wall_s / r.sim_s - 1.0) * 100.0,
            })),
            "rotorpy": self.rotorpy.json(|r| json!({
                "wall_s": r.wall_s,
                "sim_s": r.sim_s,
                "wall_s_per_sim_s": r.wall_s_per_sim_s,
                "rms_tracking_error_m": r.rms_tracking_error_m,
                "rotorpy_version": r.rotorpy_version,
            })),
            "rotorpy_over_ours": self.rotorpy_ratio(),
            "lockstep_over_inprocess": self.ratios_json(),
            "swarm_1x": self.swarm.json(|r| json!({
                "vehicles": r.vehicles,
                "sim_s": r.sim_s,
                "wall_s": r.wall_s,
                "cpu_s": r.cpu_s,
                "cpu_per_vehicle_percent": r.cpu_per_vehicle_pct(),
                "held_1x": r.held(),
                "min_real_time_factor": r.min_real_time_factor(),
                "load_avg_1min": [r.load_avg.0, r.load_avg.1],
            })),
        })
    }

    /// The text table: one row per figure.
    pub fn table(&self) -> String {
        let mut rows: Vec<(String, String)> = Vec::new();
        for (law, us) in &self.control_us {
            rows.push((format!("control step, {law}"), format!("{us:.3} us")));
        }
        rows.push(("physics step (one RK4)".into(), {
            format!("{:.3} us", self.physics_step_us)
        }));
        rows.push((
            format!(
                "world step ({} RK4 + wind + sensors)",
                self.physics_substeps
            ),
            format!("{:.3} us", self.world_step_us),
        ));
        rows.push((
            "in-process hover-and-circle".into(),
            self.inprocess.text(|r| {
                format!(
                    "{:.1} s simulated in {:.3} s wall: {:.2} us/step, {:.0}x real time, radius error RMS {:.1} mm",
                    r.sim_s,
                    r.wall_s,
                    r.step_us(),
                    r.real_time_factor(),
                    r.radius_rms_m * 1e3
                )
            }),
        ));
        let lockstep_text = |r: &TimedRun| {
            format!(
                "{:.1} s simulated in {:.3} s wall: {:.0}x real time, {:.2} us/step",
                r.sim_s,
                r.wall_s,
                r.real_time_factor(),
                r.step_us()
            )
        };
        rows.push((
            "lockstep two-process, --speed max".into(),
            self.lockstep.text(lockstep_text),
        ));
        rows.push((
            "lockstep, Unix socket, --speed max".into(),
            self.lockstep_unix.text(lockstep_text),
        ));
        let (tcp, unix) = self.median_ratios();
        let fmt = |x: Option<f64>| x.map_or_else(|| "not measured".into(), |x| format!("{x:.2}"));
        let per_round = |f: fn(&Round) -> Option<f64>| {
            self.rounds
                .iter()
                .map(|r| fmt(f(r)))
                .collect::<Vec<String>>()
                .join(", ")
        };
        rows.push((
            format!("two-process / in-process, median of {}", self.rounds.len()),
            format!(
                "TCP {} ({}), Unix {} ({}); load {}",
                fmt(tcp),
                per_round(Round::tcp_ratio),
                fmt(unix),
                per_round(Round::unix_ratio),
                self.load
                    .iter()
                    .map(|l| l.map_or_else(|| "?".into(), |l| format!("{:.2}", l[0])))
                    .collect::<Vec<String>>()
                    .join(" -> ")
            ),
        ));
        rows.push((
            "mission upload over loopback".into(),
            self.upload
                .text(|r| format!("{} items in {:.3} s wall", r.items, r.wall_s)),
        ));
        rows.push((
            "autopilot peak memory (VmHWM)".into(),
            match self.autopilot_peak_kib() {
                Some(k) => format!("{:.1} MiB", k as f64 / 1024.0),
                None => "skipped: no two-process run read it".into(),
            },
        ));
        rows.push((
            "pacing at --speed 1".into(),
            self.pacing.text(|r| {
                format!(
                    "{:.3} s simulated in {:.3} s wall: error {:+.2} %",
                    r.sim_s,
                    r.wall_s,
                    (r.wall_s / r.sim_s - 1.0) * 100.0
                )
            }),
        ));
        rows.push((
            "RotorPy, same scenario".into(),
            self.rotorpy.text(|r| {
                format!(
                    "{:.1} s simulated in {:.3} s wall (RotorPy {}), tracking error RMS {:.1} mm",
                    r.sim_s,
                    r.wall_s,
                    r.rotorpy_version,
                    r.rms_tracking_error_m * 1e3
                )
            }),
        ));
        rows.push((
            "vehicles at --speed 1 (swarm)".into(),
            self.swarm.text(|r| {
                let load = |l: Option<f64>| l.map_or("?".into(), |l| format!("{l:.2}"));
                format!(
                    "{} vehicles, {:.0} s: {:.2} % of a core per vehicle, {}/{} held 1x (slowest {}), load {} -> {}",
                    r.vehicles,
                    r.sim_s,
                    r.cpu_per_vehicle_pct(),
                    r.held(),
                    r.vehicles,
                    r.min_real_time_factor()
                        .map_or("?".into(), |f| format!("{f:.3}x")),
                    load(r.load_avg.0),
                    load(r.load_avg.1),
                )
            }),
        ));
        let ours = self.inprocess.done().map(HoverCircleRun::wall_per_sim);
        let theirs = self.rotorpy.done().map(|r| r.wall_s_per_sim_s);
        rows.push((
            "wall s per simulated s".into(),
            match (ours, theirs) {
                (Some(o), Some(t)) => format!(
                    "ours {:.6}, RotorPy {:.6}: RotorPy/ours = {:.1}",
                    o,
                    t,
                    t / o
                ),
                (Some(o), None) => format!("ours {o:.6}, RotorPy not measured"),
                _ => "not measured".into(),
            },
        ));
        let width = rows
            .iter()
            .map(|(k, _)| k.chars().count())
            .max()
            .unwrap_or(0);
        let mut out = String::new();
        let _ = writeln!(out, "{:<width$}  figure", "benchmark");
        let _ = writeln!(out, "{}  {}", "-".repeat(width), "-".repeat(40));
        for (k, v) in rows {
            let _ = writeln!(out, "{k:<width$}  {v}");
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn near(x: &Value, want: f64) {
        let got = x.as_f64().unwrap_or(f64::NAN);
        assert!((got - want).abs() < 1e-9 * want, "{got} != {want}");
    }

    fn report() -> BenchReport {
        BenchReport {
            control_us: vec![
                ("apid".into(), 0.1),
                ("sta".into(), 0.2),
                ("tanh".into(), 0.3),
            ],
            physics_step_us: 0.5,
            physics_substeps: 4,
            world_step_us: 3.0,
            inprocess: Outcome::Done(HoverCircleRun {
                steps: 12000,
                sim_s: 60.0,
                wall_s: 0.12,
                radius_rms_m: 0.01,
                altitude_rms_m: 0.005,
            }),
            lockstep: Outcome::Done(TimedRun {
                steps: 12000,
                sim_s: 60.0,
                wall_s: 0.2,
                autopilot_peak_kib: Some(8192),
            }),
            lockstep_unix: Outcome::Done(TimedRun {
                steps: 12000,
                sim_s: 60.0,
                wall_s: 0.15,
                autopilot_peak_kib: Some(8000),
            }),
            upload: Outcome::Done(UploadRun {
                items: 500,
                wall_s: 0.4,
                autopilot_peak_kib: Some(10240),
            }),
            pacing: Outcome::Skipped("--pace-duration 0".into()),
            rotorpy: Outcome::Done(RotorPyRun {
                wall_s: 30.0,
                sim_s: 60.0,
                wall_s_per_sim_s: 0.5,
                rms_tracking_error_m: 0.02,
                rotorpy_version: "2.0.0".into(),
            }),
            rounds: vec![
                Round {
                    inprocess: Some(500.0),
                    tcp: Some(300.0),
                    unix: Some(400.0),
                },
                Round {
                    inprocess: Some(400.0),
                    tcp: Some(100.0),
                    unix: None,
                },
                Round {
                    inprocess: Some(600.0),
                    tcp: Some(240.0),
                    unix: Some(420.0),
                },
            ],
            load: [Some([1.0, 0.5, 0.25]), None],
            swarm: Outcome::Done(SwarmRun {
                vehicles: 10,
                sim_s: 10.0,
                wall_s: 10.5,
                cpu_s: 0.84,
                real_time_factors: vec![Some(1.0); 10],
                load_avg: (Some(0.5), Some(0.7)),
            }),
        }
    }

    #[test]
    fn the_ratios_are_per_round_and_their_median_skips_a_missing_flight() {
        let v = report().to_json();
        let r = &v["lockstep_over_inprocess"];
        near(&r["rounds"][0]["tcp_over_inprocess"], 0.6);
        near(&r["rounds"][1]["tcp_over_inprocess"], 0.25);
        assert!(r["rounds"][1]["unix_over_inprocess"].is_null());
        // TCP: 0.6, 0.25, 0.4 -> 0.4; Unix: 0.8, 0.7 -> 0.75.
        near(&r["median_tcp_over_inprocess"], 0.4);
        near(&r["median_unix_over_inprocess"], 0.75);
        near(&r["load_average_before"][0], 1.0);
        assert!(r["load_average_after"].is_null());
        let t = report().table();
        assert!(
            t.contains(
                "TCP 0.40 (0.60, 0.25, 0.40), Unix 0.75 (0.80, not measured, 0.70); load 1.00 -> ?"
            ),
            "{t}"
        );
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0]), Some(3.0));
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), Some(2.5));
    }

    #[test]
    fn the_json_object_carries_every_row_and_the_rotorpy_ratio() {
        let v = report().to_json();
        assert_eq!(v["control_step_us"]["sta"], 0.2);
        near(&v["inprocess_hover_circle"]["step_us"], 10.0);
        near(&v["inprocess_hover_circle"]["real_time_factor"], 500.0);
        near(&v["lockstep_max"]["real_time_factor"], 300.0);
        near(&v["lockstep_max_unix"]["real_time_factor"], 400.0);
        assert_eq!(v["mission_upload"]["items"], 500);
        // The larger of the two runs' peaks.
        assert_eq!(v["autopilot_peak_kib"], 10240);
        assert_eq!(v["pacing_1x"]["skipped"], "--pace-duration 0");
        // RotorPy: 0.5 wall s per simulated s, ours 0.002: 250 times as long.
        let ratio = v["rotorpy_over_ours"].as_f64().unwrap();
        assert!((ratio - 250.0).abs() < 1e-9, "{ratio}");
        // 0.84 s of CPU over 10.5 s for 10 vehicles: 0.8 % of a core each.
        near(&v["swarm_1x"]["cpu_per_vehicle_percent"], 0.8);
        assert_eq!(v["swarm_1x"]["held_1x"], 10);
    }

    #[test]
    fn the_table_has_one_line_per_row_and_says_what_was_skipped() {
        let t = report().table();
        // Header, rule, 3 laws, physics, world, in-process, lockstep (TCP, Unix), their
        // ratios, upload, memory, pacing, RotorPy, swarm, RotorPy's ratio.
        assert_eq!(t.lines().count(), 17, "{t}");
        assert!(
            t.contains("0.80 % of a core per vehicle, 10/10 held 1x"),
            "{t}"
        );
        assert!(t.contains("400x real time"));
        assert!(t.contains("control step, tanh"));
        assert!(t.contains("300x real time"));
        assert!(t.contains("500 items in 0.400 s"));
        assert!(t.contains("10.0 MiB"));
        assert!(t.contains("skipped: --pace-duration 0"));
        assert!(t.contains("RotorPy/ours = 250.0"));
    }

    #[test]
    fn a_missing_peer_is_a_skip_not_a_failure() {
        let mut r = report();
        r.rotorpy = run_rotorpy(
            Path::new("/nonexistent/python"),
            Path::new("x.py"),
            60.0,
            Duration::from_secs(1),
        );
        assert!(matches!(r.rotorpy, Outcome::Skipped(_)));
        assert!(!r.any_failed());
        assert_eq!(r.rotorpy_ratio(), None);
        assert_eq!(r.to_json()["rotorpy_over_ours"], Value::Null);
    }

    #[test]
    fn the_rotorpy_line_is_the_last_json_object_on_stdout() {
        let out = "warning: something\n{\"wall_s\": 12.0, \"sim_s\": 60.0, \"wall_s_per_sim_s\": 0.2, \"rms_tracking_error_m\": 0.01, \"rotorpy_version\": \"1.1\"}\n";
        let r = parse_rotorpy(out).unwrap();
        assert_eq!(r.wall_s_per_sim_s, 0.2);
        assert_eq!(r.rotorpy_version, "1.1");
        assert!(parse_rotorpy("no json").is_err());
        assert!(parse_rotorpy("{\"wall_s\": 1}").is_err());
    }
}
