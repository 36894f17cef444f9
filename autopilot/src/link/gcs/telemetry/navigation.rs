//! Telemetry of the estimate and the estimator's health: VFR_HUD, ALTITUDE,
//! ESTIMATOR_STATUS and ODOMETRY. Positions are NED about the local origin (home's
//! projection, [`LocalFrame`]), altitudes AMSL through that projection, the body frame FRD.

use mavlink::dialects::common::{
    ALTITUDE_DATA, ESTIMATOR_STATUS_DATA, EstimatorStatusFlags as Flags, MavEstimatorType,
    MavFrame, MavMessage, ODOMETRY_DATA, VFR_HUD_DATA,
};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use super::Snapshot;
use crate::flight::guidance::geo::LocalFrame;

/// A range sample older than this is no clearance any more, µs of simulated time (ten
/// periods of the simulated 20 Hz sonar).
pub const RANGE_STALE_AFTER_US: u64 = 500_000;

/// VFR_HUD: ground speed, and the same as airspeed (there is no air-data sensor, and the
/// estimate knows no wind), heading 0..359 degrees, throttle = collective thrust U1 as a
/// percentage of full thrust, altitude AMSL and climb rate (−v_down), m/s.
pub fn vfr_hud(s: &Snapshot, frame: &LocalFrame) -> Option<MavMessage> {
    let st = s.status?;
    let e = st.estimate.state;
    let [vn, ve, vd] = e.vel_ned_m_s;
    let groundspeed = vn.hypot(ve) as f32;
    let heading_deg = e.euler_rad[2].to_degrees().rem_euclid(360.0).round() as i16 % 360;
    Some(MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: groundspeed,
        groundspeed,
        alt: frame.to_geo(e.pos_ned_m).alt_amsl_m as f32,
        climb: -vd as f32,
        heading: heading_deg,
        throttle: (s.thrust_fraction() * 100.0).round() as u16,
    }))
}

/// ALTITUDE, m: `monotonic` the barometer's pressure altitude (never reset; NaN before a
/// sample), `amsl` the estimate's altitude AMSL, `local` −z of the local NED frame,
/// `relative` the height above home, `terrain` the estimated height above the ground (sonar
/// referenced or landed; NaN when the estimate has none), `bottom_clearance` the last valid
/// sonar reading within [`RANGE_STALE_AFTER_US`], tilt-corrected to the vertical (NaN
/// otherwise).
pub fn altitude(s: &Snapshot, frame: &LocalFrame) -> Option<MavMessage> {
    let st = s.status?;
    let e = st.estimate;
    let [roll, pitch, _] = e.state.euler_rad;
    let monotonic = s.readings.baro.map_or(f64::NAN, |b| b.value.pressure_alt_m);
    let clearance = s
        .readings
        .range
        .filter(|r| st.time_us.saturating_sub(r.time_us) <= RANGE_STALE_AFTER_US)
        .filter(|r| r.value.is_valid())
        .map_or(f64::NAN, |r| r.value.distance_m * roll.cos() * pitch.cos());
    let down_m = e.state.pos_ned_m[2];
    Some(MavMessage::ALTITUDE(ALTITUDE_DATA {
        time_usec: st.time_us,
        altitude_monotonic: monotonic as f32,
        altitude_amsl: frame.to_geo(e.state.pos_ned_m).alt_amsl_m as f32,
        altitude_local: -down_m as f32,
        altitude_relative: (s.home_ned_m[2] - down_m) as f32,
        altitude_terrain: e.height_above_ground_m.map_or(f32::NAN, |h| h as f32),
        bottom_clearance: clearance as f32,
    }))
}

/// ESTIMATOR_STATUS from the EKF's validity and covariance.
///
/// Flags: ATTITUDE when aligned and the attitude is valid; VELOCITY_HORIZ, POS_HORIZ_REL and
/// PRED_POS_HORIZ_REL when the horizontal estimate is valid; VELOCITY_VERT when the
/// altitude is; POS_VERT_ABS with a valid altitude and the barometer fused; POS_VERT_AGL
/// with a height above the ground (sonar or landed); POS_HORIZ_ABS and PRED_POS_HORIZ_ABS
/// only while a GNSS fix is fused (the Mambo flies without); CONST_POS_MODE while the landed
/// constraints hold the position. No GPS_GLITCH or ACCEL_ERROR detection.
///
/// Test ratios (innovation² / (gate²·S), 0 when the sensor was not tested lately): velocity
/// = GNSS velocity, else the optical flow; horizontal position = GNSS; vertical position =
/// barometer; magnetometer = heading; height above terrain = sonar; airspeed 0 (none).
/// Accuracies (1σ, m): horizontal √(σn² + σe²), vertical σd.
pub fn estimator_status(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?;
    let e = st.estimate;
    let v = e.status;
    let mut flags = Flags::empty();
    let mut set = |on: bool, f: Flags| {
        if on {
            flags |= f;
        }
    };
    let horizontal = v.initialised && v.horizontal_valid;
    let absolute = horizontal && v.gps_active;
    set(v.initialised && v.attitude_valid, Flags::ESTIMATOR_ATTITUDE);
    set(horizontal, Flags::ESTIMATOR_VELOCITY_HORIZ);
    set(horizontal, Flags::ESTIMATOR_POS_HORIZ_REL);
    set(horizontal, Flags::ESTIMATOR_PRED_POS_HORIZ_REL);
    set(absolute, Flags::ESTIMATOR_POS_HORIZ_ABS);
    set(absolute, Flags::ESTIMATOR_PRED_POS_HORIZ_ABS);
    set(
        v.initialised && v.altitude_valid,
        Flags::ESTIMATOR_VELOCITY_VERT,
    );
    set(
        v.initialised && v.altitude_valid && v.baro_active,
        Flags::ESTIMATOR_POS_VERT_ABS,
    );
    set(
        e.height_above_ground_m.is_some(),
        Flags::ESTIMATOR_POS_VERT_AGL,
    );
    set(v.landed_constraints, Flags::ESTIMATOR_CONST_POS_MODE);
    let t = e.test_ratios;
    let ratio = |r: Option<f64>| r.unwrap_or(0.0) as f32;
    let [sn, se, sd] = e.pos_std_ned_m;
    Some(MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
        time_usec: st.time_us,
        vel_ratio: ratio(t.gps_vel.or(t.flow)),
        pos_horiz_ratio: ratio(t.gps_pos),
        pos_vert_ratio: ratio(t.baro),
        mag_ratio: ratio(t.heading),
        hagl_ratio: ratio(t.sonar),
        tas_ratio: 0.0,
        pos_horiz_accuracy: sn.hypot(se) as f32,
        pos_vert_accuracy: sd as f32,
        flags,
    }))
}

/// The upper-right triangle, row by row, of a 6×6 covariance with the variances `diag` on
/// its diagonal; a variance that is None or not finite, and every off-diagonal entry (the
/// estimate does not keep them), NaN.
fn covariance_triangle(diag: [Option<f64>; 6]) -> [f32; 21] {
    let mut out = [f32::NAN; 21];
    // Row i of the triangle starts at Σ_{r<i} (6 − r) = i·(13 − i)/2; its first entry is
    // the diagonal.
    for (i, v) in diag.into_iter().enumerate() {
        if let (Some(v), Some(slot)) = (v.filter(|v| v.is_finite()), out.get_mut(i * (13 - i) / 2))
        {
            *slot = v as f32;
        }
    }
    out
}

/// ODOMETRY, as PX4 sends it: pose in MAV_FRAME_LOCAL_NED (position m, the body-to-NED
/// quaternion w, x, y, z), velocity and rates in MAV_FRAME_BODY_FRD (m/s; rad/s = the gyro
/// minus the estimated bias). Covariances: the estimate's position and attitude variances
/// (the attitude error about NED x, y, z standing for roll, pitch, yaw), the NED velocity
/// variances turned into the body frame (the diagonal of R̂ᵀ Σ R̂); the angular-rate
/// variances and every cross-covariance NaN (not kept). `quality` 0 (unknown) while the estimate is valid, −1
/// (failed) while not. Estimator type AUTOPILOT; no resets counted (0). None before the
/// first step.
pub fn odometry(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?;
    let e = st.estimate;
    let [roll, pitch, yaw] = e.state.euler_rad;
    let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let r_body_to_ned = q.to_rotation_matrix().into_inner();
    let v_body = r_body_to_ned.transpose() * Vector3::from(e.state.vel_ned_m_s);
    let rate_body = s
        .readings
        .imu
        .map_or(Vector3::from(e.state.euler_rate_rad_s), |imu| {
            Vector3::from(imu.value.gyro_frd_rad_s) - Vector3::from(e.gyro_bias_frd_rad_s)
        });
    let sq = |std: [f64; 3]| std.map(|x| Some(x * x));
    let [pn, pe, pd] = sq(e.pos_std_ned_m);
    let [ar, ap, ay] = sq(e.att_std_ned_rad);
    let pose = covariance_triangle([pn, pe, pd, ar, ap, ay]);
    let vel_var_ned = Matrix3::from_diagonal(&Vector3::from(e.vel_std_ned_m_s.map(|x| x * x)));
    let vel_var_body = r_body_to_ned.transpose() * vel_var_ned * r_body_to_ned;
    let [vx, vy, vz] = [0, 1, 2].map(|i| Some(vel_var_body[(i, i)]));
    let twist = covariance_triangle([vx, vy, vz, None, None, None]);
    let [x, y, z] = e.state.pos_ned_m.map(|v| v as f32);
    Some(MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: st.time_us,
        x,
        y,
        z,
        q: [q.w, q.i, q.j, q.k].map(|v| v as f32),
        vx: v_body.x as f32,
        vy: v_body.y as f32,
        vz: v_body.z as f32,
        rollspeed: rate_body.x as f32,
        pitchspeed: rate_body.y as f32,
        yawspeed: rate_body.z as f32,
        pose_covariance: pose,
        velocity_covariance: twist,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
        quality: if e.is_valid() { 0 } else { -1 },
    }))
}
