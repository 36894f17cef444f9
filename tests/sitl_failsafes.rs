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

/// The vehicle's simulated time stamped on a message (LOCAL_POSITION_NED, ATTITUDE), ms.
fn stamp_ms(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        _ => None,
    }
}

/// When a STATUSTEXT arrived, in the vehicle's simulated time.
struct TextSeen {
    /// The newest time stamp received before the text, ms (at most the text's time).
    before_ms: u32,
    /// The first time stamp received after the text, ms (at least the text's time).
    after_ms: u32,
    /// The worst HEARTBEAT system_status seen up to the text.
    worst: MavState,
}

/// Poll until a STATUSTEXT containing `text` arrives and a time-stamped message follows it.
/// `wall_cap` only keeps a broken run from waiting forever; it measures nothing.
fn wait_text(gcs: &mut Gcs, text: &str, wall_cap: Duration) -> TextSeen {
    let deadline = Instant::now() + wall_cap;
    let mut worst = MavState::MAV_STATE_STANDBY;
    let mut latest_ms = gcs.telemetry().time_boot_ms.unwrap_or(0);
    let mut before_ms = None;
    while Instant::now() < deadline {
        for m in gcs.poll(Duration::from_millis(20)).unwrap() {
            if let Some(ms) = stamp_ms(&m) {
                if let Some(before_ms) = before_ms {
                    return TextSeen {
                        before_ms,
                        after_ms: ms,
                        worst,
                    };
                }
                latest_ms = latest_ms.max(ms);
            }
            match m {
                MavMessage::HEARTBEAT(h)
                    if before_ms.is_none() && (h.system_status as u8) > (worst as u8) =>
                {
                    worst = h.system_status;
                }
                MavMessage::STATUSTEXT(s)
                    if before_ms.is_none()
                        && String::from_utf8_lossy(&s.text.to_vec()).contains(text) =>
                {
                    before_ms = Some(latest_ms);
                }
                _ => {}
            }
        }
    }
    panic!(
        "no STATUSTEXT {text:?} followed by telemetry within {wall_cap:?} of wall time: {:?}",
        gcs.status_texts()
    );
}

/// Arm, take off to 1 m, sending a heartbeat every 100 ms until there; returns the vehicle's
/// simulated time seen just before the last heartbeat was sent, ms (at most the time the
/// vehicle received it).
fn take_off(gcs: &mut Gcs) -> u32 {
    gcs.arm_when_ready(Duration::from_secs(30)).unwrap();
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff_params(f32::NAN))
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let sent_at_ms = gcs.telemetry().time_boot_ms.unwrap_or(0);
        gcs.heartbeat().unwrap();
        gcs.poll(Duration::from_millis(100)).unwrap();
        if gcs.telemetry().pos_ned_m.is_some_and(|p| p[2] < -0.9) {
            return sent_at_ms;
        }
        assert!(Instant::now() < deadline, "no take-off");
    }
}

#[test]
fn the_link_loss_timer_counts_simulated_seconds_and_lands_the_vehicle() {
    let dir = out_dir("failsafe-link");
    let mut o = options(2, &dir);
    // At 4x the GCS's heartbeats, 100 ms of wall time apart, are 0.4 s simulated apart:
    // well inside COM_DL_LOSS_T = 5 simulated seconds.
    o.speed = Speed::Factor(4.0);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    connected(&mut gcs);
    let t = MavParamType::MAV_PARAM_TYPE_INT32;
    assert_eq!(gcs.param_set("COM_DL_LOSS_T", int(5), t).unwrap().int(), 5);
    assert_eq!(gcs.param_set("NAV_DLL_ACT", int(3), t).unwrap().int(), 3);
    let last_heartbeat_ms = take_off(&mut gcs);
    // No more heartbeats.
    let lost = wait_text(
        &mut gcs,
        "ground station lost: Land",
        Duration::from_secs(60),
    );
    let (earliest_s, latest_s) = (
        f64::from(lost.before_ms - last_heartbeat_ms) * 1e-3,
        f64::from(lost.after_ms - last_heartbeat_ms) * 1e-3,
    );
    eprintln!(
        "link loss reported between {earliest_s:.3} and {latest_s:.3} s (simulated) after the last heartbeat"
    );
    // The text cannot come before 5 s have passed on the vehicle's clock since the heartbeat
    // arrived (no earlier than `last_heartbeat_ms`), nor much later: the newest time stamp
    // before it trails it by one telemetry period (about 0.13 s simulated at 4x).
    assert!(
        latest_s >= 5.0,
        "lost {latest_s} s (simulated) after the heartbeat"
    );
    assert!(
        earliest_s <= 5.6,
        "lost {earliest_s} s (simulated) after the heartbeat, COM_DL_LOSS_T = 5"
    );
    // The heartbeat sent at once on the change, just before the text.
    assert_eq!(lost.worst, MavState::MAV_STATE_CRITICAL);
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
    if !gcs.status_texts().iter().any(|t| t.contains("IMU lost")) {
        wait_text(&mut gcs, "IMU lost", Duration::from_secs(60));
    }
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
            .any(|t| t.contains("m out, GF_MAX_HOR_DIST 5.0")),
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
