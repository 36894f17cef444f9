//! Failsafes over MAVLink against the real binaries: the data-link-loss timer counts
//! simulated seconds; MAV_CMD_INJECT_FAILURE is refused unless SYS_FAILURE_EN is set, and a
//! lost IMU then stops the motors with an EMERGENCY heartbeat; the geofence refuses a
//! mission that leaves it, with the stored mission kept. (Each failsafe's timing, action and
//! off switch are tested in process in `sitl/tests/failsafes_inprocess.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use autopilot::flight::stack::StackConfig;
use e2e::{config_dir, gcs_for, options, out_dir, start};
use mavlink::dialects::common::{MavMessage, MavMissionResult, MavState};
use sitl::gcs::{Gcs, MavCmd, MavParamType, MavResult, takeoff_params};
use sitl::launcher::Speed;
use sitl::missions::{self as scenario, Mission as Scenario};

fn connected(gcs: &mut Gcs) {
    gcs.heartbeat().unwrap();
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.time_boot_ms.is_some_and(|ms| ms >= 500) && t.system_id.is_some()
    })
    .unwrap();
}

fn int(v: i32) -> f32 {
    f32::from_bits(v as u32)
}

/// Poll until a STATUSTEXT containing `text` arrives (at most `cap`); the wall time it took
/// and the worst HEARTBEAT system_status seen meanwhile.
fn wait_text(gcs: &mut Gcs, text: &str, cap: Duration) -> (Duration, MavState) {
    let start = Instant::now();
    let mut worst = MavState::MAV_STATE_STANDBY;
    if gcs.status_texts().iter().any(|t| t.contains(text)) {
        return (Duration::ZERO, worst);
    }
    while start.elapsed() < cap {
        let mut found = false;
        for m in gcs.poll(Duration::from_millis(20)).unwrap() {
            match m {
                MavMessage::HEARTBEAT(h) if (h.system_status as u8) > (worst as u8) => {
                    worst = h.system_status;
                }
                MavMessage::STATUSTEXT(s) => {
                    let t = String::from_utf8_lossy(&s.text.to_vec()).to_string();
                    found |= t.contains(text);
                }
                _ => {}
            }
        }
        if found {
            return (start.elapsed(), worst);
        }
    }
    panic!(
        "no STATUSTEXT {text:?} within {cap:?}: {:?}",
        gcs.status_texts()
    );
}

/// Arm, take off to 1 m, sending a heartbeat every 100 ms until there.
fn take_off(gcs: &mut Gcs) {
    gcs.arm_when_ready(Duration::from_secs(30)).unwrap();
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff_params(f32::NAN))
        .unwrap();
    let start = Instant::now();
    loop {
        gcs.heartbeat().unwrap();
        gcs.poll(Duration::from_millis(100)).unwrap();
        if gcs.telemetry().pos_ned_m.is_some_and(|p| p[2] < -0.9) {
            return;
        }
        assert!(start.elapsed() < Duration::from_secs(60), "no take-off");
    }
}

#[test]
fn the_link_loss_timer_counts_simulated_seconds_and_lands_the_vehicle() {
    let dir = out_dir("failsafe-link");
    let mut o = options(2, &dir);
    // At 4x, COM_DL_LOSS_T = 5 simulated seconds pass in 1.25 s of wall time.
    o.speed = Speed::Factor(4.0);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    let t = MavParamType::MAV_PARAM_TYPE_INT32;
    assert_eq!(gcs.param_set("COM_DL_LOSS_T", int(5), t).unwrap().int(), 5);
    assert_eq!(gcs.param_set("NAV_DLL_ACT", int(3), t).unwrap().int(), 3);
    take_off(&mut gcs);
    // No more heartbeats.
    let (after, worst) = wait_text(
        &mut gcs,
        "ground station lost: Land",
        Duration::from_secs(20),
    );
    assert!(
        after > Duration::from_millis(900) && after < Duration::from_millis(3000),
        "lost after {after:?} of wall time (5 s simulated at 4x is 1.25 s)"
    );
    eprintln!("link loss reported {after:?} (wall) after the last heartbeat at 4x");
    // The heartbeat sent at once on the change, just before the text.
    assert_eq!(worst, MavState::MAV_STATE_CRITICAL);
    gcs.wait_until("the failsafe landing", Duration::from_secs(30), |t| {
        t.armed == Some(false)
    })
    .unwrap();
    sitl.stop().unwrap();
}

#[test]
fn failure_injection_is_refused_until_enabled_and_a_lost_imu_stops_the_motors() {
    let dir = out_dir("failsafe-imu");
    let mut o = options(3, &dir);
    o.speed = Speed::Factor(4.0);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    // FAILURE_UNIT_SENSOR_GYRO (0), FAILURE_TYPE_OFF (1).
    let gyro_off = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert_eq!(
        gcs.command(MavCmd::MAV_CMD_INJECT_FAILURE, gyro_off)
            .unwrap(),
        MavResult::MAV_RESULT_DENIED
    );
    let t = MavParamType::MAV_PARAM_TYPE_INT32;
    assert_eq!(gcs.param_set("SYS_FAILURE_EN", int(1), t).unwrap().int(), 1);
    // An airspeed sensor (8) this vehicle does not have; FAILURE_TYPE_STUCK (2).
    for unsupported in [
        [8.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ] {
        assert_eq!(
            gcs.command(MavCmd::MAV_CMD_INJECT_FAILURE, unsupported)
                .unwrap(),
            MavResult::MAV_RESULT_UNSUPPORTED
        );
    }
    take_off(&mut gcs);
    assert_eq!(
        gcs.command(MavCmd::MAV_CMD_INJECT_FAILURE, gyro_off)
            .unwrap(),
        MavResult::MAV_RESULT_ACCEPTED
    );
    // (The EMERGENCY heartbeat sent with the text may already have been read while waiting
    // for the COMMAND_ACK: the heartbeats after it are checked below.)
    wait_text(&mut gcs, "IMU lost", Duration::from_secs(10));
    gcs.wait_until("motors off", Duration::from_secs(10), |t| {
        t.armed == Some(false)
    })
    .unwrap();
    // Heartbeats say EMERGENCY from then on.
    let mut states = Vec::new();
    while states.len() < 2 {
        for m in gcs.poll(Duration::from_millis(100)).unwrap() {
            if let MavMessage::HEARTBEAT(h) = m {
                states.push(h.system_status);
            }
        }
        assert!(states.len() < 100);
    }
    assert!(
        states.iter().all(|s| *s == MavState::MAV_STATE_EMERGENCY),
        "{states:?}"
    );
    sitl.stop().unwrap();
}

#[test]
fn a_mission_leaving_the_geofence_is_refused_at_upload_and_the_stored_one_kept() {
    let dir = out_dir("failsafe-fence");
    let mut o = options(4, &dir);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    let home = StackConfig::load(&config_dir().join("autopilot/mambo.toml"))
        .unwrap()
        .home;
    let cap = Duration::from_secs(20);
    let real = MavParamType::MAV_PARAM_TYPE_REAL32;
    assert_eq!(
        gcs.param_set("GF_MAX_HOR_DIST", 5.0, real).unwrap().real(),
        5.0
    );
    assert_eq!(
        gcs.param_set("GF_MAX_VER_DIST", 3.0, real).unwrap().real(),
        3.0
    );
    let square = scenario::mission(Scenario::Square, &home);
    assert_eq!(
        gcs.upload_mission(&square, cap).unwrap(),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    let stored = gcs.download_mission(cap).unwrap();
    let wp = square
        .iter()
        .position(|i| i.command == MavCmd::MAV_CMD_NAV_WAYPOINT)
        .expect("a waypoint");
    // 10 m north of home, then 4 m high.
    let mut far = square.clone();
    far[wp].x = home.lat_deg + 10.0 / 111_195.0;
    far[wp].y = home.lon_deg;
    assert_eq!(
        gcs.upload_mission(&far, cap).unwrap(),
        MavMissionResult::MAV_MISSION_INVALID_PARAM5_X
    );
    let mut high = square.clone();
    high[wp].z = 4.0;
    assert_eq!(
        gcs.upload_mission(&high, cap).unwrap(),
        MavMissionResult::MAV_MISSION_INVALID_PARAM7
    );
    gcs.poll(Duration::from_millis(200)).unwrap();
    assert!(
        gcs.status_texts()
            .iter()
            .any(|t| t.contains("m from home, fence 5.0 m")),
        "{:?}",
        gcs.status_texts()
    );
    let now = gcs.download_mission(cap).unwrap();
    assert!(
        now.len() == stored.len() && now.iter().zip(&stored).all(|(a, b)| a.same_bits(b)),
        "the stored mission changed"
    );
    sitl.stop().unwrap();
}
