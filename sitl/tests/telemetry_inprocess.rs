//! The sensor, estimator and actuator streams (GPS_RAW_INT, HIGHRES_IMU, VFR_HUD, ALTITUDE,
//! ESTIMATOR_STATUS, VIBRATION, SERVO_OUTPUT_RAW) of the shipped Mambo, on the ground and in
//! a hover at MIS_TAKEOFF_ALT, judged against the simulator's truth, in process (the
//! messages built from the stack exactly as the links build them).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use autopilot::flight::commander::{Command, Phase};
use autopilot::flight::guidance::geo::{GeoPoint, LocalFrame};
use autopilot::flight::stack::FlightStack;
use autopilot::link::gcs::telemetry::{self, Snapshot};
use mavlink::dialects::common::{EstimatorStatusFlags, GpsFixType, MavMessage};

/// The ground samples are taken from .. to, and the hover sample after this long in Hold, s.
const GROUND_S: (f64, f64) = (0.5, 0.9);
const HOVER_S: f64 = 5.0;

/// Rest on the ground, arm at 1 s and take off. Snapshots of every step in [`GROUND_S`];
/// one after [`HOVER_S`] s in Hold with the truth's height above the take-off point then, m.
fn fly() -> (Vec<Snapshot>, (Snapshot, f64), LocalFrame) {
    let (world, stack) = common::sitl_config();
    let frame = LocalFrame::new(GeoPoint::from(stack.home));
    let mut ground: Vec<Snapshot> = Vec::new();
    let mut hover: Option<(u64, Snapshot)> = None;
    let mut armed = false;
    let mut hold_since: Option<f64> = None;
    let records =
        sitl::inprocess::fly_with(world, stack, 30 * 200, |t, st: &mut FlightStack, status| {
            let Some(status) = status else {
                if !armed && t >= 1.0 && st.estimate().is_valid() {
                    st.command(Command::Arm).unwrap();
                    st.command(Command::Takeoff { altitude_m: None }).unwrap();
                    armed = true;
                }
                return true;
            };
            if (GROUND_S.0..GROUND_S.1).contains(&t) {
                ground.push(Snapshot::take(st));
            }
            if status.phase == Phase::Hold {
                let since = *hold_since.get_or_insert(t);
                if t - since >= HOVER_S {
                    hover = Some((status.time_us, Snapshot::take(st)));
                    return false;
                }
            }
            true
        })
        .unwrap();
    let (time_us, snap) = hover.expect("no hover reached");
    let z0 = records[0].pos_ned_m[2];
    let r = records.iter().find(|r| r.time_us == time_us).unwrap();
    (ground, (snap, z0 - r.pos_ned_m[2]), frame)
}

#[test]
fn ground_and_hover_telemetry_matches_the_truth() {
    let (ground, (hover, h), frame) = fly();
    let last_ground = ground.last().expect("ground samples");

    // The simulated receiver: a 3-D fix of 10 satellites (config/world/mambo.toml), whatever
    // the estimator does with it (the Mambo flies without).
    let MavMessage::GPS_RAW_INT(g) = telemetry::gps_raw_int(last_ground) else {
        panic!("not GPS_RAW_INT")
    };
    assert_eq!(
        (g.fix_type, g.satellites_visible),
        (GpsFixType::GPS_FIX_TYPE_3D_FIX, 10)
    );
    assert_eq!((g.eph, g.epv), (30, 50));

    // At rest the accelerometer reads −g along body z: the mean of 80 samples (0.09 m/s² of
    // noise each, a turn-on bias of 0.02) within 0.05 m/s².
    let mut mean = [0.0f64; 3];
    for snap in &ground {
        let Some(MavMessage::HIGHRES_IMU(imu)) = telemetry::highres_imu(snap, None) else {
            panic!("no HIGHRES_IMU")
        };
        for (m, a) in mean.iter_mut().zip([imu.xacc, imu.yacc, imu.zacc]) {
            *m += f64::from(a) / ground.len() as f64;
        }
    }
    assert!(ground.len() >= 70, "{} ground samples", ground.len());
    assert!((mean[2] - -9.81).abs() < 0.05, "ground mean accel {mean:?}");
    assert!(
        mean[0].abs() < 0.05 && mean[1].abs() < 0.05,
        "ground mean accel {mean:?}"
    );
    // Its vibration level is its noise: about 0.09 m/s² on each axis.
    let Some(MavMessage::VIBRATION(v)) = telemetry::vibration(last_ground) else {
        panic!("no VIBRATION")
    };
    eprintln!("ground: mean accel {mean:?}, {v:?}");
    for level in [v.vibration_x, v.vibration_y, v.vibration_z] {
        assert!((0.04..0.15).contains(&level), "ground vibration {v:?}");
    }

    // In the hover: no climb, the altitude AMSL, above home and of the sonar are the truth's.
    assert!(h > 0.5, "hover height {h}");
    let Some(MavMessage::VFR_HUD(hud)) = telemetry::vfr_hud(&hover, &frame) else {
        panic!("no VFR_HUD")
    };
    eprintln!("hover at {h:.3} m: {hud:?}");
    assert!(hud.climb.abs() < 0.1, "climb {}", hud.climb);
    assert!(hud.groundspeed < 0.2, "groundspeed {}", hud.groundspeed);
    let home_alt = frame.origin().alt_amsl_m;
    assert!(
        (f64::from(hud.alt) - (home_alt + h)).abs() < 0.1,
        "alt {} vs truth {}",
        hud.alt,
        home_alt + h
    );
    assert!(
        (20..=80).contains(&hud.throttle),
        "throttle {}",
        hud.throttle
    );
    let Some(MavMessage::ALTITUDE(a)) = telemetry::altitude(&hover, &frame) else {
        panic!("no ALTITUDE")
    };
    assert!(
        (f64::from(a.altitude_relative) - h).abs() < 0.1,
        "{a:?} vs {h}"
    );
    assert!(
        (f64::from(a.bottom_clearance) - h).abs() < 0.05,
        "{a:?} vs {h}"
    );
    assert!(
        (f64::from(a.altitude_terrain) - h).abs() < 0.1,
        "{a:?} vs {h}"
    );

    // Thrust ≈ weight: the accelerometer still reads about −g; the motors turn between idle
    // and full.
    let Some(MavMessage::HIGHRES_IMU(imu)) = telemetry::highres_imu(&hover, None) else {
        panic!("no HIGHRES_IMU")
    };
    assert!((imu.zacc - -9.81).abs() < 1.0, "hover zacc {}", imu.zacc);
    let MavMessage::SERVO_OUTPUT_RAW(s) = telemetry::servo_output_raw(&hover) else {
        panic!("not SERVO_OUTPUT_RAW")
    };
    for pwm in [s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw] {
        assert!((1200..=1900).contains(&pwm), "hover PWM {s:?}");
    }

    // The EKF flies on flow and sonar: relative position valid, the flow and the sonar
    // tested and passing.
    let Some(MavMessage::ESTIMATOR_STATUS(e)) = telemetry::estimator_status(&hover) else {
        panic!("no ESTIMATOR_STATUS")
    };
    let want = EstimatorStatusFlags::ESTIMATOR_ATTITUDE
        | EstimatorStatusFlags::ESTIMATOR_VELOCITY_HORIZ
        | EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_REL
        | EstimatorStatusFlags::ESTIMATOR_POS_VERT_AGL;
    eprintln!("hover: {a:?}\n{s:?}\n{e:?}");
    assert!(e.flags.contains(want), "{:?}", e.flags);
    assert!(
        !e.flags
            .contains(EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_ABS)
    );
    assert!(e.vel_ratio > 0.0 && e.vel_ratio < 1.0, "{e:?}");
    assert!(e.hagl_ratio > 0.0 && e.hagl_ratio < 1.0, "{e:?}");
    assert!(
        e.pos_vert_accuracy > 0.0 && e.pos_vert_accuracy < 0.1,
        "{e:?}"
    );
}
