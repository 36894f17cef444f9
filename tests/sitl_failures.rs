//! What each process does when the other dies or hangs mid-flight: it notices, says why,
//! and ends with a non-zero code within 2 s of wall time. Nothing hangs.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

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

#[test]
fn autopilot_reports_a_killed_simulator_and_exits_with_code_3_within_2_s() {
    let (mut sitl, dir, mut gcs) = airborne("kill-simulator");
    sitl.simulator.kill().unwrap();
    let killed = Instant::now();
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", Duration::from_secs(5))
        .unwrap()
        .expect("the autopilot kept running after the simulator died");
    let took = killed.elapsed();
    println!("autopilot ended {took:?} after the kill with {status}");
    assert!(took <= Duration::from_secs(2), "took {took:?}");
    assert_eq!(status.code(), Some(3));
    assert!(
        stderr_of(&dir, "autopilot").contains("simulator closed the connection"),
        "stderr: {}",
        stderr_of(&dir, "autopilot")
    );
    told_simulator_lost(&mut gcs);
}

#[test]
fn simulator_reports_a_killed_autopilot_and_exits_with_code_3_within_2_s() {
    let (mut sitl, dir, _gcs) = airborne("kill-autopilot");
    sitl.autopilot.kill().unwrap();
    let killed = Instant::now();
    let status = wait_timeout(&mut sitl.simulator, "simulator", Duration::from_secs(5))
        .unwrap()
        .expect("the simulator kept running after the autopilot died");
    let took = killed.elapsed();
    println!("simulator ended {took:?} after the kill with {status}");
    assert!(took <= Duration::from_secs(2), "took {took:?}");
    assert_eq!(status.code(), Some(3));
    assert!(!stderr_of(&dir, "simulator").is_empty());
}

#[test]
fn autopilot_detects_a_hung_simulator_within_its_1_s_stall_timeout() {
    let (mut sitl, dir, mut gcs) = airborne("hang-simulator");
    pause(&sitl.simulator, true);
    let hung = Instant::now();
    let status = wait_timeout(&mut sitl.autopilot, "autopilot", Duration::from_secs(5))
        .unwrap()
        .expect("the autopilot kept waiting for a hung simulator");
    let took = hung.elapsed();
    pause(&sitl.simulator, false);
    println!("autopilot ended {took:?} after the hang with {status}");
    assert!(took <= Duration::from_secs(2), "took {took:?}");
    assert_eq!(status.code(), Some(3));
    assert!(stderr_of(&dir, "autopilot").contains("sent nothing"));
    told_simulator_lost(&mut gcs);
}

#[test]
fn simulator_detects_a_hung_autopilot_within_2_s() {
    let (mut sitl, _dir, _gcs) = airborne("hang-autopilot");
    pause(&sitl.autopilot, true);
    let hung = Instant::now();
    let status = wait_timeout(&mut sitl.simulator, "simulator", Duration::from_secs(5))
        .unwrap()
        .expect("the simulator kept waiting for a hung autopilot");
    let took = hung.elapsed();
    pause(&sitl.autopilot, false);
    println!("simulator ended {took:?} after the hang with {status}");
    assert!(took <= Duration::from_secs(2), "took {took:?}");
    assert_eq!(status.code(), Some(3));
}

#[test]
fn ctrl_c_stops_both_processes_cleanly_with_their_logs_written() {
    let (sitl, dir, _gcs) = airborne("ctrl-c");
    let asked = Instant::now();
    let (a, s) = sitl.stop().unwrap();
    let took = asked.elapsed();
    println!("stopped in {took:?}: autopilot {a:?}, simulator {s:?}");
    assert!(took <= Duration::from_secs(2), "took {took:?}");
    assert_eq!(a.and_then(|s| s.code()), Some(0), "autopilot");
    assert_eq!(s.and_then(|s| s.code()), Some(0), "simulator");
    for log in ["autopilot.csv", "simulator.csv"] {
        let rows = std::fs::read_to_string(dir.join(log))
            .unwrap()
            .lines()
            .count();
        assert!(rows > 100, "{log}: {rows} rows");
    }
}
