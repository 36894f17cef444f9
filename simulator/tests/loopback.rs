//! End-to-end tests of `simulator serve`: start the real binary on a free 127.0.0.1 port and
//! play a small fixed-command autopilot against it over TCP. Every wait is bounded.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{ErrorKind, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_SENSOR_DATA,
    HilActuatorControlsFlags, MavCmd, MavMessage, MavModeFlag, MavResult,
};
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader};

const WORLD: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/world/mambo.toml");
const STEP_US: u64 = 5000;

/// The simulator process, on a port the OS chose (`--port 0`), read back from its log line
/// "waiting for the autopilot addr=tcp:127.0.0.1:PORT"; killed if a test ends early.
struct Sim {
    child: Option<Child>,
    port: u16,
    /// The stderr lines, read by a thread of their own (so that the pipe never fills).
    lines: std::sync::mpsc::Receiver<String>,
}

/// A deadline far above any wait here: only a hang gets near it, and fails instead of
/// waiting forever. Not a measurement.
const DEADLINE: Duration = Duration::from_secs(60);

impl Sim {
    fn start(extra: &[&str]) -> Sim {
        let mut child = Command::new(env!("CARGO_BIN_EXE_simulator"))
            .arg("serve")
            .args(["--config", WORLD, "--port", "0"])
            .args(["--connect-timeout", "10"])
            .args(extra)
            // The info line that names the bound address.
            .env("RUST_LOG", "warn,simulator::bridge::server=info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("simulator starts");
        let stderr = child.stderr.take().expect("piped stderr");
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let mut said = String::new();
        let port = loop {
            match lines.recv_timeout(DEADLINE) {
                Ok(line) => {
                    said.push_str(&line);
                    said.push('\n');
                    if let Some(port) = line
                        .split("waiting for the autopilot addr=tcp:")
                        .nth(1)
                        .and_then(|a| a.trim().rsplit(':').next())
                        .and_then(|p| p.parse::<u16>().ok())
                    {
                        break port;
                    }
                }
                Err(_) => {
                    let _ = child.kill();
                    let _ = child.wait();
                    panic!("the simulator never said where it listens; its stderr: {said}");
                }
            }
        };
        Sim {
            child: Some(child),
            port,
            lines,
        }
    }

    /// Wait at most `limit` for the exit; the status and the stderr text.
    fn wait_exit(&mut self, limit: Duration) -> (ExitStatus, String) {
        let t0 = Instant::now();
        let mut child = self.child.take().expect("running");
        loop {
            if let Some(status) = child.try_wait().unwrap() {
                // The reader thread ends at the pipe's end of file.
                let err: Vec<String> = self.lines.iter().collect();
                return (status, err.join("\n"));
            }
            if t0.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                // What it said before it was killed, to diagnose a hang.
                let err: Vec<String> = self.lines.try_iter().collect();
                panic!(
                    "simulator still running after {limit:?}; its stderr: {}",
                    err.join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// A fixed-command autopilot.
struct Autopilot {
    reader: MavlinkReader<TcpStream>,
    writer: TcpStream,
    sequence: u8,
}

/// One lockstep frame: the messages before the HIL_SENSOR, and the HIL_SENSOR.
struct Frame {
    before: Vec<MavMessage>,
    sensor: HIL_SENSOR_DATA,
}

impl Autopilot {
    fn connect(port: u16) -> Autopilot {
        let t0 = Instant::now();
        let stream = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(_) if t0.elapsed() < Duration::from_secs(10) => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => panic!("no simulator on port {port}: {e}"),
            }
        };
        stream.set_nodelay(true).unwrap();
        let writer = stream.try_clone().unwrap();
        let mut ap = Autopilot {
            reader: MavlinkReader::new(stream),
            writer,
            sequence: 0,
        };
        ap.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        ap
    }

    fn send(&mut self, msg: &MavMessage) {
        let header = MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut buf = Vec::new();
        mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
        self.writer.write_all(&buf).unwrap();
    }

    fn answer(&mut self, time_us: u64, cmd: f32) {
        let mut controls = [0.0f32; 16];
        controls[..4].fill(cmd);
        self.send(&MavMessage::HIL_ACTUATOR_CONTROLS(
            HIL_ACTUATOR_CONTROLS_DATA {
                time_usec: time_us,
                flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
                controls,
                mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
            },
        ));
    }

    /// The next message within `timeout`, or `None` (also when the simulator has gone).
    fn next_message(&mut self, timeout: Duration) -> Option<MavMessage> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.checked_duration_since(Instant::now())?;
            self.reader
                .get_ref()
                .set_read_timeout(Some(left.max(Duration::from_millis(1))))
                .unwrap();
            match self.reader.read_any_message::<MavMessage>() {
                Ok((_, m)) => return Some(m),
                Err(MessageReadError::Io(e))
                    if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                Err(MessageReadError::Io(e))
                    if matches!(
                        e.kind(),
                        ErrorKind::UnexpectedEof | ErrorKind::ConnectionReset
                    ) =>
                {
                    return None;
                }
                Err(MessageReadError::Io(e)) => panic!("link: {e}"),
                Err(MessageReadError::Parse(e)) => panic!("undecodable frame: {e:?}"),
            }
        }
    }

    /// Messages up to and including the next HIL_SENSOR, within `timeout`.
    fn next_frame(&mut self, timeout: Duration) -> Option<Frame> {
        let deadline = Instant::now() + timeout;
        let mut before = Vec::new();
        loop {
            let left = deadline.checked_duration_since(Instant::now())?;
            match self.next_message(left)? {
                MavMessage::HIL_SENSOR(sensor) => return Some(Frame { before, sensor }),
                m => before.push(m),
            }
        }
    }
}

fn count(frame: &Frame, pred: fn(&MavMessage) -> bool) -> usize {
    frame.before.iter().filter(|m| pred(m)).count()
}

fn temp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("simulator-loopback-{}-{name}", std::process::id()))
}

#[test]
fn lockstep_advances_5000_us_per_actuator_message_and_never_without_one() {
    let mut sim = Sim::start(&["--speed", "max", "--stall-timeout", "3"]);
    let mut ap = Autopilot::connect(sim.port);
    let hover = 0.4733f32;
    let mut gps_frames = 0;
    for k in 0..200u64 {
        let f = ap
            .next_frame(Duration::from_secs(5))
            .expect("a frame per step");
        assert_eq!(f.sensor.time_usec, k * STEP_US, "step {k}");
        let mask = f.sensor.fields_updated.bits();
        assert_eq!(mask & 0x3F, 0x3F);
        assert_eq!(mask & 0x1C0 != 0, k % 2 == 0, "mag at step {k}: {mask:#x}");
        assert_eq!(
            mask & 0x1A00 != 0,
            k % 4 == 0,
            "baro at step {k}: {mask:#x}"
        );
        assert_eq!(
            count(&f, |m| matches!(m, MavMessage::HIL_STATE_QUATERNION(_))),
            1
        );
        gps_frames += count(&f, |m| matches!(m, MavMessage::HIL_GPS(_)));
        // On the ground, at rest: the accelerometer reads about −g.
        assert!((f.sensor.zacc + 9.81).abs() < 1.0, "zacc {}", f.sensor.zacc);
        ap.answer(f.sensor.time_usec, hover);
    }
    assert_eq!(gps_frames, 10);
    // The reply to step 199 brings the frame of step 200; then nothing without an answer.
    let f = ap.next_frame(Duration::from_secs(5)).expect("frame 200");
    assert_eq!(f.sensor.time_usec, 200 * STEP_US);
    assert!(
        ap.next_frame(Duration::from_millis(300)).is_none(),
        "the world advanced without an actuator message"
    );
    // Ask for the truth at 50 Hz: acknowledged, then one HIL_STATE_QUATERNION per 4 steps.
    ap.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        param1: 115.0,
        param2: 20_000.0,
        ..Default::default()
    }));
    match ap.next_message(Duration::from_secs(5)) {
        Some(MavMessage::COMMAND_ACK(a)) => {
            assert_eq!(a.command, MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL);
            assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
        }
        other => panic!("expected COMMAND_ACK, got {other:?}"),
    }
    let mut truths = 0;
    let mut t = f.sensor.time_usec;
    for _ in 0..8 {
        ap.answer(t, hover);
        let f = ap.next_frame(Duration::from_secs(5)).expect("frame");
        assert_eq!(f.sensor.time_usec, t + STEP_US);
        t = f.sensor.time_usec;
        truths += count(&f, |m| matches!(m, MavMessage::HIL_STATE_QUATERNION(_)));
    }
    assert_eq!(truths, 2);
    // The autopilot goes away: the simulator says so, with the simulated time it got to
    // (the last frame answered), and exits with 3.
    drop(ap);
    let (status, err) = sim.wait_exit(DEADLINE);
    assert_eq!(status.code(), Some(3), "stderr: {err}");
    eprintln!("simulator stderr: {err}");
    assert!(err.contains("closed the connection"), "stderr: {err}");
    let at_s: f64 = err
        .split("at t = ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no simulated time in: {err}"));
    let last_s = t as f64 * 1e-6;
    assert!(
        at_s >= last_s,
        "ended at t = {at_s} s, the last frame was at {last_s} s"
    );
    assert!(err.contains("real-time factor"), "stderr: {err}");
}

#[test]
fn a_silent_autopilot_makes_the_simulator_exit_3_within_the_stall_timeout() {
    let mut sim = Sim::start(&["--speed", "max", "--stall-timeout", "0.5"]);
    let mut ap = Autopilot::connect(sim.port);
    for k in 0..5u64 {
        let f = ap.next_frame(Duration::from_secs(5)).expect("frame");
        assert_eq!(f.sensor.time_usec, k * STEP_US);
        ap.answer(f.sensor.time_usec, 0.0);
    }
    assert!(ap.next_frame(Duration::from_secs(5)).is_some());
    // Stop answering but keep the connection open: the stall timeout (wall-clock by nature)
    // ends the run, and the simulator names it.
    let (status, err) = sim.wait_exit(DEADLINE);
    assert_eq!(status.code(), Some(3), "stderr: {err}");
    eprintln!("simulator stderr: {err}");
    assert!(
        err.contains("stalled: no HIL_ACTUATOR_CONTROLS within 0.5 s"),
        "stderr: {err}"
    );
    drop(ap);
}

/// Fly `--duration 0.5` with a climbing command in Dryden turbulence; the CSV log.
fn logged_run(seed: &str, name: &str) -> String {
    let log = temp_path(name);
    let log_arg = log.to_str().unwrap().to_string();
    let mut sim = Sim::start(&[
        "--speed",
        "max",
        "--duration",
        "0.5",
        "--wind",
        "dryden",
        "--seed",
        seed,
        "--log",
        &log_arg,
    ]);
    let mut ap = Autopilot::connect(sim.port);
    let mut frames = 0;
    while let Some(f) = ap.next_frame(Duration::from_secs(3)) {
        frames += 1;
        ap.answer(f.sensor.time_usec, 0.6);
        if frames > 200 {
            break;
        }
    }
    eprintln!("{name}: {frames} frames, then the link ended");
    let (status, err) = sim.wait_exit(DEADLINE);
    assert_eq!(status.code(), Some(0), "stderr: {err}");
    assert!(err.contains("finished"), "stderr: {err}");
    assert_eq!(frames, 100, "t = 0 … 495 ms");
    let text = std::fs::read_to_string(&log).unwrap();
    let _ = std::fs::remove_file(&log);
    text
}

#[test]
fn a_timed_run_finishes_with_code_0_and_its_log_repeats_bit_for_bit() {
    let a = logged_run("7", "a.csv");
    let b = logged_run("7", "b.csv");
    let c = logged_run("8", "c.csv");
    let lines: Vec<&str> = a.lines().collect();
    assert_eq!(lines.len(), 101, "header + 100 steps");
    assert!(lines[0].starts_with("time_us,pos_n_m"));
    assert!(lines[1].starts_with("5000,"), "{}", lines[1]);
    assert!(lines[100].starts_with("500000,"), "{}", lines[100]);
    let last: Vec<f64> = lines[100].split(',').map(|x| x.parse().unwrap()).collect();
    assert_eq!(last.len(), 18);
    assert!(last[3] < -0.05, "climbed: z = {}", last[3]);
    assert_eq!(last[14], f64::from(0.6f32), "commands as received");
    assert_eq!(a, b, "same seed, same flight");
    assert_ne!(a, c, "another seed, other turbulence");
}

#[test]
fn bad_flags_and_config_values_exit_with_code_2_naming_them() {
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_simulator"))
            .arg("serve")
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (code, err) = run(&["--speed", "0"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--speed"), "{err}");
    let (code, err) = run(&["--wind", "hurricane"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--wind"), "{err}");

    // A world file with a negative noise σ, beside a copy of the airframes.
    let root = temp_path("config");
    std::fs::create_dir_all(root.join("world")).unwrap();
    std::fs::create_dir_all(root.join("airframes")).unwrap();
    let airframe = Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/airframes/mambo.toml");
    std::fs::copy(airframe, root.join("airframes/mambo.toml")).unwrap();
    let world = std::fs::read_to_string(WORLD).unwrap();
    let bad = world.replace("noise_sigma_m = 0.005", "noise_sigma_m = -0.005");
    assert_ne!(bad, world);
    let path = root.join("world/bad.toml");
    std::fs::write(&path, bad).unwrap();
    let (code, err) = run(&["--config", path.to_str().unwrap()]);
    assert_eq!(code, Some(2));
    assert!(err.contains("sensors.sonar.noise_sigma_m"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn no_autopilot_within_the_connect_timeout_exits_with_code_3() {
    let out = Command::new(env!("CARGO_BIN_EXE_simulator"))
        .args(["serve", "--config", WORLD, "--port", "0"])
        .args(["--connect-timeout", "0.3"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(3));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no autopilot connected"));
}

#[test]
fn speed_5_never_runs_a_simulated_second_in_less_than_a_fifth_of_a_wall_second() {
    let mut sim = Sim::start(&["--speed", "5", "--duration", "1"]);
    let mut ap = Autopilot::connect(sim.port);
    let t0 = Instant::now();
    let mut frames = 0;
    while let Some(f) = ap.next_frame(Duration::from_secs(3)) {
        frames += 1;
        ap.answer(f.sensor.time_usec, 0.0);
        if frames > 300 {
            break;
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let (status, err) = sim.wait_exit(DEADLINE);
    assert_eq!(status.code(), Some(0), "stderr: {err}");
    assert_eq!(frames, 200);
    // The last frame (t = 995 ms) is due 0.199 s after the first: never sooner. (How much
    // later depends on the machine's load, so it is not asserted; the pacer's deadlines
    // themselves are checked exactly in `bridge::pacer`'s unit tests.)
    assert!(wall >= 0.19, "wall {wall} s");
    let rtf: f64 = err
        .split("real-time factor ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no real-time factor in: {err}"));
    assert!(rtf <= 5.2, "real-time factor {rtf}");
    eprintln!("speed 5: {wall:.3} s of wall time, real-time factor {rtf}");
}
