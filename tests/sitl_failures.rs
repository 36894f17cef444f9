//! What each process does when the other dies or hangs mid-flight: it notices, says why
//! (with the simulated time it got to), and ends with exit code 3. Nothing hangs: a wall-clock
//! deadline, far above the 1 s stall timeouts, turns a process that never notices into a
//! failure instead of a wait; it is not what the tests measure.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use std::net::{TcpListener, UdpSocket};
use std::path::Path;

use e2e::{gcs_for, options, out_dir, start};
use mavlink::dialects::common::{MavMessage, MavState};
use sitl::gcs::{Gcs, MavCmd, arm_params, takeoff_params};
use sitl::launcher::{Sitl, pause, wait_timeout};

/// Start a pair and fly it up to 0.5 m over MAVLink; returns it in flight.
fn airborne(test: &str) -> (Sitl, std::path::PathBuf, Gcs) {
    let dir = out_dir(test);
    let mut o = options(3, &dir);
    o.autopilot_stderr = Some(dir.join("autopilot-stderr.txt"));
    o.simulator_stderr = Some(dir.join("simulator-stderr.txt"));
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    let cap = Duration::from_secs(60);
    gcs.heartbeat().unwrap();
    gcs.wait_until("telemetry", cap, |t| {
        t.time_boot_ms.is_some_and(|ms| ms >= 500)
    })
    .unwrap();
    gcs.command_accepted(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm_params(true))
        .unwrap();
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff_params(f32::NAN))
        .unwrap();
    gcs.wait_until("0.5 m", cap, |t| t.pos_ned_m.is_some_and(|p| p[2] < -0.5))
        .unwrap();
    (sitl, dir, gcs)
}

/// The ground station heard "simulator lost" and an EMERGENCY heartbeat before the
/// autopilot went (the datagrams wait in its socket).
fn told_simulator_lost(gcs: &mut Gcs) {
    let (mut text, mut emergency) = (false, false);
    for m in gcs.poll(Duration::from_millis(300)).unwrap() {
        match m {
            MavMessage::STATUSTEXT(s) => {
                text |= String::from_utf8_lossy(&s.text.to_vec()).contains("simulator lost");
            }
            MavMessage::HEARTBEAT(h) => {
                emergency |= h.system_status == MavState::MAV_STATE_EMERGENCY;
            }
            _ => {}
        }
    }
    assert!(text && emergency, "text {text}, emergency {emergency}");
}

fn stderr_of(dir: &std::path::Path, who: &str) -> String {
    std::fs::read_to_string(dir.join(format!("{who}-stderr.txt"))).unwrap_or_default()
}

/// Far above what any reaction takes (a closed socket is seen at once, a hung peer after the
/// 1 s stall timeout): only a process that never notices gets near it.
const DEADLINE: Duration = Duration::from_secs(60);

/// The simulated time a process's last words report, "... at t = 12.345 s ...", in s.
fn reported_time_s(stderr: &str) -> f64 {
    stderr
        .rsplit("at t = ")
        .next()
        .filter(|_| stderr.contains("at t = "))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no simulated time in: {stderr}"))
}

/// The vehicle's simulated time seen by the ground station, s.
fn seen_time_s(gcs: &Gcs) -> f64 {
    f64::from(gcs.telemetry().time_boot_ms.unwrap_or(0)) * 1e-3
}

/// The process left to notice its peer's failure.
#[derive(Debug, Clone, Copy)]
enum Survivor {
    Autopilot,
    Simulator,
}

/// The survivor ends by itself with exit code 3, its last words name `cause`, and the
/// simulated time they report is not before `seen_s` (the flight went on until the failure).
fn ends_with_code_3(sitl: &mut Sitl, dir: &Path, survivor: Survivor, cause: &str, seen_s: f64) {
    let (child, name) = match survivor {
        Survivor::Autopilot => (&mut sitl.autopilot, "autopilot"),
        Survivor::Simulator => (&mut sitl.simulator, "simulator"),
    };
    let status = wait_timeout(child, name, DEADLINE)
        .unwrap()
        .unwrap_or_else(|| panic!("the {name} kept running after its peer failed"));
    assert_eq!(status.code(), Some(3), "{name}: {status}");
    let err = stderr_of(dir, name);
    assert!(err.contains(cause), "stderr: {err}");
    let at_s = reported_time_s(&err);
    assert!(
        at_s >= seen_s,
        "ended at t = {at_s} s, telemetry had {seen_s} s"
    );
}

#[test]
fn autopilot_reports_a_killed_simulator_and_exits_with_code_3() {
    let (mut sitl, dir, mut gcs) = airborne("kill-simulator");
    let seen_s = seen_time_s(&gcs);
    sitl.simulator.kill().unwrap();
    let cause = "simulator closed the connection";
    ends_with_code_3(&mut sitl, &dir, Survivor::Autopilot, cause, seen_s);
    told_simulator_lost(&mut gcs);
}

#[test]
fn simulator_reports_a_killed_autopilot_and_exits_with_code_3() {
    let (mut sitl, dir, gcs) = airborne("kill-autopilot");
    let seen_s = seen_time_s(&gcs);
    sitl.autopilot.kill().unwrap();
    let cause = "the autopilot closed the connection";
    ends_with_code_3(&mut sitl, &dir, Survivor::Simulator, cause, seen_s);
}

#[test]
fn autopilot_reports_a_hung_simulator_after_its_1_s_stall_timeout() {
    let (mut sitl, dir, mut gcs) = airborne("hang-simulator");
    let seen_s = seen_time_s(&gcs);
    pause(&sitl.simulator, true);
    let cause = "simulator sent nothing for 1.0 s of wall time";
    ends_with_code_3(&mut sitl, &dir, Survivor::Autopilot, cause, seen_s);
    pause(&sitl.simulator, false);
    told_simulator_lost(&mut gcs);
}

#[test]
fn simulator_reports_a_hung_autopilot_after_its_1_s_stall_timeout() {
    let (mut sitl, dir, gcs) = airborne("hang-autopilot");
    let seen_s = seen_time_s(&gcs);
    pause(&sitl.autopilot, true);
    let cause = "the autopilot stalled: no HIL_ACTUATOR_CONTROLS within 1 s";
    ends_with_code_3(&mut sitl, &dir, Survivor::Simulator, cause, seen_s);
    pause(&sitl.autopilot, false);
}

#[test]
fn ctrl_c_stops_both_processes_cleanly_with_their_logs_written() {
    let (sitl, dir, gcs) = airborne("ctrl-c");
    let seen_ms = gcs.telemetry().time_boot_ms.unwrap_or(0);
    // SIGINT to both; only a process that ignores it is killed, after the deadline.
    let (a, s) = sitl.stop_within(DEADLINE).unwrap();
    assert_eq!(a.and_then(|s| s.code()), Some(0), "autopilot");
    assert_eq!(s.and_then(|s| s.code()), Some(0), "simulator");
    // Both logs reach at least as far as the flight the ground station saw.
    for log in ["autopilot.csv", "simulator.csv"] {
        let text = std::fs::read_to_string(dir.join(log)).unwrap();
        let rows = text.lines().count();
        let last_us: u64 = text
            .lines()
            .last()
            .and_then(|l| l.split(',').next())
            .and_then(|t| t.parse().ok())
            .unwrap_or_else(|| panic!("{log}: no time in the last row"));
        assert!(rows > 100, "{log}: {rows} rows");
        assert!(
            last_us >= u64::from(seen_ms) * 1000,
            "{log}: ends at {last_us} us, telemetry had {seen_ms} ms"
        );
    }
}

#[test]
fn an_autopilot_whose_gcs_port_is_taken_exits_at_start_naming_the_address() {
    let dir = out_dir("gcs-port-taken");
    let mut o = options(3, &dir);
    o.autopilot_stderr = Some(dir.join("autopilot-stderr.txt"));
    // The instance is locked by this process: only this socket can be in the way.
    let taken = UdpSocket::bind(o.gcs_addr()).unwrap();
    let addr = o.gcs_addr();
    let mut sitl = start(o);
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", DEADLINE)
        .unwrap()
        .expect("the autopilot flew on without its GCS link");
    assert_eq!(status.code(), Some(1));
    let reason = format!("gcs link: cannot bind {addr}");
    let err = stderr_of(&dir, "autopilot");
    assert!(err.contains(&reason), "stderr: {err}");
    let report = sitl.ended().unwrap().expect("an ended process");
    assert!(report.contains(&reason), "{report}");
    drop(taken);
}

#[test]
fn a_simulator_whose_port_is_taken_exits_at_start_naming_the_address() {
    let dir = out_dir("sim-port-taken");
    let mut o = options(3, &dir);
    o.simulator_stderr = Some(dir.join("simulator-stderr.txt"));
    let taken = TcpListener::bind(o.sim_addr()).unwrap();
    let addr = o.sim_addr();
    let mut sitl = start(o);
    let status = wait_timeout(&mut sitl.simulator, "simulator", DEADLINE)
        .unwrap()
        .expect("the simulator ran without its port");
    assert_eq!(status.code(), Some(1));
    let err = stderr_of(&dir, "simulator");
    let reason = format!("cannot listen on tcp:{addr}");
    assert!(err.contains(&reason), "stderr: {err}");
    let report = sitl.ended().unwrap().expect("an ended process");
    assert!(report.contains(&reason), "{report}");
    drop(taken);
}

#[test]
fn an_autopilot_whose_api_port_is_taken_exits_at_start_naming_the_address() {
    let dir = out_dir("api-port-taken");
    let mut o = options(3, &dir);
    o.autopilot_stderr = Some(dir.join("autopilot-stderr.txt"));
    // The API link's bind port (16500 + instance for the test instances, gcs::ports); the
    // instance is locked by this process, so only this socket can be in the way.
    let (api_bind, _) = autopilot::link::gcs::ports::api_ports(o.instance).unwrap();
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], api_bind));
    let taken = UdpSocket::bind(addr).unwrap();
    let mut sitl = start(o);
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", DEADLINE)
        .unwrap()
        .expect("the autopilot flew on without its API link");
    assert_eq!(status.code(), Some(1));
    let reason = format!("api link: cannot bind {addr}");
    let err = stderr_of(&dir, "autopilot");
    assert!(err.contains(&reason), "stderr: {err}");
    drop(taken);
}

#[test]
fn sitl_fly_hover_with_the_gcs_port_taken_fails_at_once_naming_the_address() {
    let dir = out_dir("fly-port-taken");
    let instance = sitl::launcher::free_instance().unwrap();
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], 18570 + instance));
    let taken = UdpSocket::bind(addr).unwrap();
    let out = dir.join("fly-stderr.txt");
    let mut child = std::process::Command::new(sitl::launcher::binary("sitl").unwrap())
        .args(["--config-dir", &e2e::config_dir().display().to_string()])
        .args(["fly", "hover", "--instance", &instance.to_string(), "--out"])
        .arg(&dir)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&out).unwrap())
        .spawn()
        .unwrap();
    let status = wait_timeout(&mut child, "sitl fly", DEADLINE).unwrap();
    if status.is_none() {
        let _ = child.kill();
        let _ = child.wait();
    }
    let status = status.expect("sitl fly waited on an autopilot that had exited");
    assert!(!status.success(), "sitl fly: {status}");
    let err = std::fs::read_to_string(&out).unwrap();
    assert!(
        err.contains(&format!("gcs link: cannot bind {addr}")),
        "stderr: {err}"
    );
    drop(taken);
}
