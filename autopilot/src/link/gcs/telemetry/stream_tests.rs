//! The sensor, estimator and actuator streams of a stack resting on the ground at home
//! (exact, noise-free frames: `flight::sensors::resting_frame`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use mavlink::dialects::common::{
    EstimatorStatusFlags as Flags, GpsFixType, HighresImuUpdatedFlags as Updated, MavFrame,
    MavMessage,
};

use super::*;
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::sensors::resting_frame;
use crate::flight::stack::{FlightStack, StackConfig};

/// Home's altitude in the shipped configuration, m AMSL.
const HOME_ALT_M: f64 = 488.0;

fn stack() -> FlightStack {
    let path = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/autopilot/mambo.toml"
    ));
    FlightStack::new(StackConfig::load(path).unwrap())
}

/// Steps `from..to` (5 ms each) of the resting frames.
fn rest(st: &mut FlightStack, from: u64, to: u64, gps: bool) {
    for k in from..to {
        st.step(&resting_frame(k, gps), k * 5000);
    }
}

/// A stack that rested `steps` steps (without GNSS unless `gps`), and home's frame.
fn rested(steps: u64, gps: bool) -> (FlightStack, LocalFrame) {
    let mut st = stack();
    rest(&mut st, 0, steps, gps);
    let frame = LocalFrame::new(GeoPoint::from(st.config().home));
    (st, frame)
}

#[test]
fn gps_raw_int_says_no_gps_without_a_receiver_a_3d_fix_with_one_and_no_gps_once_it_stops() {
    // GIVEN a stack that never received a fix
    let (st, _) = rested(400, false);
    let MavMessage::GPS_RAW_INT(g) = gps_raw_int(&Snapshot::take(&st)) else {
        panic!("not GPS_RAW_INT")
    };
    assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_NO_GPS);
    assert_eq!(
        (g.satellites_visible, g.eph, g.epv),
        (0, u16::MAX, u16::MAX)
    );
    // WHEN fixes of 10 satellites come at 10 Hz
    let (mut st, _) = rested(400, true);
    let MavMessage::GPS_RAW_INT(g) = gps_raw_int(&Snapshot::take(&st)) else {
        panic!("not GPS_RAW_INT")
    };
    // THEN a 3-D fix with them, the position at home and the accuracies in cm and mm
    assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
    assert_eq!(g.satellites_visible, 10);
    assert_eq!((g.lat, g.lon, g.alt), (473_977_420, 85_455_940, 488_000));
    assert_eq!((g.eph, g.epv, g.h_acc, g.v_acc), (30, 50, 300, 500));
    assert_eq!((g.vel, g.cog), (0, u16::MAX));
    assert_eq!(g.time_usec, 380 * 5000);
    // WHEN the fixes stop for more than a second of simulated time: NO_GPS again
    rest(&mut st, 400, 600, false);
    let MavMessage::GPS_RAW_INT(g) = gps_raw_int(&Snapshot::take(&st)) else {
        panic!("not GPS_RAW_INT")
    };
    assert_eq!(g.fix_type, GpsFixType::GPS_FIX_TYPE_NO_GPS);
}

#[test]
fn highres_imu_at_rest_reads_gravity_along_minus_body_z_and_flags_only_new_samples() {
    let (st, _) = rested(402, false);
    let snap = Snapshot::take(&st);
    let Some(MavMessage::HIGHRES_IMU(m)) = highres_imu(&snap, None) else {
        panic!("no HIGHRES_IMU")
    };
    assert!((m.zacc - -9.81).abs() < 1e-5 && m.xacc == 0.0 && m.yacc == 0.0);
    assert_eq!([m.xgyro, m.ygyro, m.zgyro], [0.0; 3]);
    assert!((m.xmag - 0.21).abs() < 1e-6 && (m.zmag - 0.43).abs() < 1e-6);
    assert!(
        (m.abs_pressure - 955.98).abs() < 1e-3,
        "{} hPa",
        m.abs_pressure
    );
    assert!((m.pressure_alt - 488.0).abs() < 1e-4 && (m.temperature - 15.0).abs() < 1e-6);
    assert_eq!(m.time_usec, 401 * 5000);
    // Every group but the (absent) airspeed sensor's.
    assert_eq!(
        m.fields_updated,
        Updated::all() - Updated::HIGHRES_IMU_UPDATED_DIFF_PRESSURE
    );
    // Step 400 brought IMU, mag and baro; step 401 (the last) the IMU only: since 400,
    // only the IMU is new; since 401 nothing is.
    let Some(MavMessage::HIGHRES_IMU(m)) = highres_imu(&snap, Some(400 * 5000)) else {
        panic!("no HIGHRES_IMU")
    };
    assert_eq!(m.fields_updated.bits(), 0b11_1111);
    let Some(MavMessage::HIGHRES_IMU(m)) = highres_imu(&snap, Some(401 * 5000)) else {
        panic!("no HIGHRES_IMU")
    };
    assert_eq!(m.fields_updated, Updated::empty());
}

#[test]
fn scaled_imu_reports_milli_g_milli_rad_per_s_and_milligauss() {
    let (st, _) = rested(10, false);
    let Some(MavMessage::SCALED_IMU(m)) = scaled_imu(&Snapshot::take(&st)) else {
        panic!("no SCALED_IMU")
    };
    // −9.81 m/s² is −1000.3 mg; the field 0.21, 0, 0.43 gauss.
    assert_eq!((m.xacc, m.yacc, m.zacc), (0, 0, -1000));
    assert_eq!((m.xgyro, m.ygyro, m.zgyro), (0, 0, 0));
    assert_eq!((m.xmag, m.ymag, m.zmag), (210, 0, 430));
    assert_eq!((m.time_boot_ms, m.temperature), (45, 0));
}

#[test]
fn a_resting_stack_reports_no_speed_no_climb_home_altitude_and_no_throttle() {
    let (st, frame) = rested(2000, false);
    let snap = Snapshot::take(&st);
    let Some(MavMessage::VFR_HUD(h)) = vfr_hud(&snap, &frame) else {
        panic!("no VFR_HUD")
    };
    assert!(h.climb.abs() < 0.01 && h.groundspeed < 0.01, "{h:?}");
    assert_eq!(h.airspeed, h.groundspeed);
    assert!((f64::from(h.alt) - HOME_ALT_M).abs() < 0.05, "{h:?}");
    assert!(h.heading == 0 || h.heading == 359, "{h:?}");
    assert_eq!(h.throttle, 0);
    let Some(MavMessage::ALTITUDE(a)) = altitude(&snap, &frame) else {
        panic!("no ALTITUDE")
    };
    assert!(
        (f64::from(a.altitude_amsl) - HOME_ALT_M).abs() < 0.05,
        "{a:?}"
    );
    assert!(
        a.altitude_relative.abs() < 0.05 && a.altitude_local.abs() < 0.05,
        "{a:?}"
    );
    assert_eq!(a.altitude_monotonic, 488.0);
    // The 5 cm sonar reading, level; landed, the height above the ground is known.
    assert!((a.bottom_clearance - 0.05).abs() < 1e-4, "{a:?}");
    assert!(
        a.altitude_terrain.is_finite() && a.altitude_terrain.abs() < 0.05,
        "{a:?}"
    );
}

#[test]
fn altitude_has_no_clearance_once_the_sonar_is_silent_and_no_baro_before_a_sample() {
    let mut st = stack();
    let mut f = resting_frame(1, false);
    st.step(&f, 5000);
    let frame = LocalFrame::new(GeoPoint::from(st.config().home));
    let Some(MavMessage::ALTITUDE(a)) = altitude(&Snapshot::take(&st), &frame) else {
        panic!("no ALTITUDE")
    };
    assert!(
        a.altitude_monotonic.is_nan() && a.bottom_clearance.is_nan(),
        "{a:?}"
    );
    // A sonar sample, then 0.6 s of silence: stale.
    f = resting_frame(10, false);
    st.step(&f, 10 * 5000);
    let mut quiet = resting_frame(11, false);
    quiet.range = None;
    for k in 11..131 {
        quiet.time_us = k * 5000;
        st.step(&quiet, k * 5000);
    }
    let Some(MavMessage::ALTITUDE(a)) = altitude(&Snapshot::take(&st), &frame) else {
        panic!("no ALTITUDE")
    };
    assert!(a.bottom_clearance.is_nan(), "{a:?}");
}

#[test]
fn estimator_status_reports_the_valid_outputs_and_the_covariance_accuracy() {
    let (st, _) = rested(2000, false);
    let snap = Snapshot::take(&st);
    let e = st.estimate();
    assert!(
        e.is_valid(),
        "the resting stack's estimate must be valid: {:?}",
        e.status
    );
    let Some(MavMessage::ESTIMATOR_STATUS(m)) = estimator_status(&snap) else {
        panic!("no ESTIMATOR_STATUS")
    };
    let want = Flags::ESTIMATOR_ATTITUDE
        | Flags::ESTIMATOR_VELOCITY_HORIZ
        | Flags::ESTIMATOR_VELOCITY_VERT
        | Flags::ESTIMATOR_POS_HORIZ_REL
        | Flags::ESTIMATOR_PRED_POS_HORIZ_REL
        | Flags::ESTIMATOR_POS_VERT_ABS
        | Flags::ESTIMATOR_POS_VERT_AGL
        | Flags::ESTIMATOR_CONST_POS_MODE;
    assert_eq!(m.flags, want);
    let [sn, se, sd] = e.pos_std_ned_m;
    assert!((f64::from(m.pos_horiz_accuracy) - sn.hypot(se)).abs() < 1e-6);
    assert!((f64::from(m.pos_vert_accuracy) - sd).abs() < 1e-6);
    // Exact samples: the baro and heading innovations are tiny, tested and passed; no GNSS,
    // no flow, no airspeed.
    for r in [m.pos_vert_ratio, m.mag_ratio] {
        assert!((0.0..0.01).contains(&r), "{m:?}");
    }
    assert_eq!(
        (m.vel_ratio, m.pos_horiz_ratio, m.tas_ratio),
        (0.0, 0.0, 0.0)
    );
}

#[test]
fn a_disarmed_stack_outputs_1000_us_on_its_four_motors_and_nothing_else() {
    let (st, _) = rested(10, false);
    let snap = Snapshot::take(&st);
    let MavMessage::SERVO_OUTPUT_RAW(m) = servo_output_raw(&snap) else {
        panic!("not SERVO_OUTPUT_RAW")
    };
    assert_eq!(
        [m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw],
        [1000; 4]
    );
    assert_eq!(
        [m.servo5_raw, m.servo8_raw, m.servo16_raw, u16::from(m.port)],
        [0; 4]
    );
    let MavMessage::ACTUATOR_OUTPUT_STATUS(a) = actuator_output_status(&snap) else {
        panic!("not ACTUATOR_OUTPUT_STATUS")
    };
    assert_eq!(a.active, 4);
    assert_eq!(a.actuator[..5], [1000.0, 1000.0, 1000.0, 1000.0, 0.0]);
    // Half thrust on every motor is 1500 µs.
    let mut half = snap.clone();
    half.readings.motor_cmd = [0.5; 4];
    let MavMessage::SERVO_OUTPUT_RAW(m) = servo_output_raw(&half) else {
        panic!("not SERVO_OUTPUT_RAW")
    };
    assert_eq!(m.servo3_raw, 1500);
}

#[test]
fn vibration_of_noise_free_samples_is_zero_and_nothing_clips() {
    let (st, _) = rested(400, false);
    let Some(MavMessage::VIBRATION(v)) = vibration(&Snapshot::take(&st)) else {
        panic!("no VIBRATION")
    };
    assert!(
        v.vibration_x.abs() < 1e-6 && v.vibration_z.abs() < 1e-6,
        "{v:?}"
    );
    assert_eq!((v.clipping_0, v.clipping_1, v.clipping_2), (0, 0, 0));
}

#[test]
fn odometry_is_the_estimate_in_local_ned_with_body_frd_twist_and_its_variances() {
    let (st, _) = rested(2000, false);
    let e = st.estimate();
    let Some(MavMessage::ODOMETRY(o)) = odometry(&Snapshot::take(&st)) else {
        panic!("no ODOMETRY")
    };
    assert_eq!(o.frame_id, MavFrame::MAV_FRAME_LOCAL_NED);
    assert_eq!(o.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
    assert!((o.q[0] - 1.0).abs() < 1e-3, "{:?}", o.q);
    assert!(o.vx.abs() < 0.01 && o.vz.abs() < 0.01 && o.yawspeed.abs() < 1e-3);
    assert_eq!(o.quality, 0);
    // Variances on the diagonals (row starts 0, 6, 11, 15, 18, 20), NaN elsewhere.
    let var = |s: f64| (s * s) as f32;
    assert_eq!(o.pose_covariance[0], var(e.pos_std_ned_m[0]));
    assert_eq!(o.pose_covariance[20], var(e.att_std_ned_rad[2]));
    assert!(o.pose_covariance[1].is_nan() && o.velocity_covariance[15].is_nan());
    assert!((o.velocity_covariance[11] - var(e.vel_std_ned_m_s[2])).abs() < 1e-6);
}

#[test]
fn utm_global_position_on_the_ground_is_home_with_its_accuracy_and_no_time_or_next_point() {
    let (st, frame) = rested(400, false);
    let snap = Snapshot::take(&st);
    let Some(MavMessage::UTM_GLOBAL_POSITION(u)) = utm_global_position(&snap, &frame) else {
        panic!("no UTM_GLOBAL_POSITION")
    };
    let home = st.config().home;
    assert!((f64::from(u.lat) * 1e-7 - home.lat_deg).abs() < 1e-6);
    assert!((f64::from(u.lon) * 1e-7 - home.lon_deg).abs() < 1e-6);
    assert!(
        (f64::from(u.alt) * 1e-3 - HOME_ALT_M).abs() < 0.05,
        "{}",
        u.alt
    );
    assert!(u.relative_alt.abs() < 50, "{}", u.relative_alt);
    assert_eq!((u.vx, u.vy), (0, 0));
    let e = st.estimate();
    let h_acc_mm = e.pos_std_ned_m[0].hypot(e.pos_std_ned_m[1]) * 1000.0;
    assert!((f64::from(u.h_acc) - h_acc_mm).abs() <= 1.0);
    assert_eq!(u.flight_state, UtmFlightState::UTM_FLIGHT_STATE_GROUND);
    use UtmDataAvailFlags as F;
    assert!(u.flags.contains(F::UTM_DATA_AVAIL_FLAGS_POSITION_AVAILABLE));
    assert!(!u.flags.contains(F::UTM_DATA_AVAIL_FLAGS_TIME_VALID));
    assert!(!u.flags.contains(F::UTM_DATA_AVAIL_FLAGS_UAS_ID_AVAILABLE));
    assert!(
        !u.flags
            .contains(F::UTM_DATA_AVAIL_FLAGS_NEXT_WAYPOINT_AVAILABLE)
    );
}
