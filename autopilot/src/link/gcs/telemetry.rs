//! Telemetry: the messages the autopilot streams, built from one snapshot of the flight
//! stack, and the per-link schedule that sends them at wall-clock rates (a simulation at
//! 200× real time must not flood a client). Default rates are PX4's: "normal" mode on the
//! GCS link, "onboard" mode on the API link (`spec/reliability.md` §5).

mod navigation;
mod raw;
#[cfg(test)]
mod stream_tests;

use std::collections::BTreeMap;

use mavlink::MessageData as _;

use mavlink::dialects::common::{
    ACTUATOR_OUTPUT_STATUS_DATA, ALTITUDE_DATA, ESTIMATOR_STATUS_DATA, GPS_RAW_INT_DATA,
    HIGHRES_IMU_DATA, ODOMETRY_DATA, SCALED_IMU_DATA, SERVO_OUTPUT_RAW_DATA,
    UTM_GLOBAL_POSITION_DATA, UtmDataAvailFlags, UtmFlightState, VFR_HUD_DATA, VIBRATION_DATA,
};
use mavlink::dialects::common::{
    ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, ATTITUDE_TARGET_DATA, AUTOPILOT_VERSION_DATA,
    AttitudeTargetTypemask, BATTERY_STATUS_DATA, EXTENDED_SYS_STATE_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA,
    MISSION_ITEM_REACHED_DATA, MavAutopilot, MavBatteryChargeState, MavBatteryFault,
    MavBatteryFunction, MavBatteryMode, MavBatteryType, MavFrame, MavLandedState, MavMessage,
    MavModeFlag, MavProtocolCapability, MavSeverity, MavState, MavSysStatusSensor,
    MavSysStatusSensorExtended, MavType, MavVtolState, MissionState as MavMissionState,
    NAMED_VALUE_FLOAT_DATA, POSITION_TARGET_GLOBAL_INT_DATA, POSITION_TARGET_LOCAL_NED_DATA,
    PositionTargetTypemask, STATUSTEXT_DATA, SYS_STATUS_DATA,
};

pub use self::navigation::{RANGE_STALE_AFTER_US, altitude, estimator_status, odometry, vfr_hud};
pub use self::raw::{
    GPS_LOST_AFTER_US, actuator_output_status, gps_raw_int, highres_imu, scaled_imu,
    servo_output_raw, vibration,
};

use crate::flight::commander::Phase;
use crate::flight::control::Axis;
use crate::flight::failsafe;
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::navigator::{MissionState, Mode, Severity};
use crate::flight::readings::Readings;
use crate::flight::stack::{FlightStack, Status};

/// Everything the streams need, copied out of the flight stack under its lock.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The last step's status (None before the first sensor frame).
    pub status: Option<Status>,
    /// Commander phase.
    pub phase: Phase,
    /// Navigator mode.
    pub mode: Mode,
    /// Mission progress.
    pub mission_state: MissionState,
    /// Current mission item.
    pub mission_current: u16,
    /// Home, NED, m.
    pub home_ned_m: [f64; 3],
    /// The APID's adapted gains per channel: (k̂p, k̂i, k̂d, r̂); empty for the SMC laws.
    pub gains: Vec<(Axis, [f64; 4])>,
    /// The failsafes whose condition holds.
    pub failsafes: failsafe::Active,
    /// The most severe failsafe action taken since arming.
    pub failsafe_action: Option<failsafe::Action>,
    /// Full collective thrust, N (ATTITUDE_TARGET's thrust is U1 over it).
    pub full_thrust_n: f64,
    /// The raw sensor samples, vibration levels and motor commands of the last steps.
    pub readings: Readings,
}

impl Snapshot {
    /// Copy what the streams need.
    pub fn take(stack: &FlightStack) -> Self {
        let controller = stack.controller();
        let gains = Axis::ALL
            .iter()
            .filter_map(|&a| {
                controller.apid_channel(a).map(|c| {
                    let g = c.gains();
                    (a, [g.kp, g.ki, g.kd, c.r_hat()])
                })
            })
            .collect();
        Self {
            status: stack.status(),
            phase: stack.phase(),
            mode: stack.mode(),
            mission_state: stack.mission_state(),
            mission_current: stack.mission_current(),
            home_ned_m: stack.home_ned_m(),
            gains,
            failsafes: stack.failsafes(),
            failsafe_action: stack.failsafe_action(),
            full_thrust_n: stack.config().nominal.full_thrust_n(),
            readings: stack.readings(),
        }
    }

    /// The last step's collective thrust U1 as a fraction of full thrust, 0..1 (0 before the
    /// first step and on the ground).
    fn thrust_fraction(&self) -> f64 {
        match self.status {
            Some(st) if self.full_thrust_n > 0.0 => (st.u[0] / self.full_thrust_n).clamp(0.0, 1.0),
            _ => 0.0,
        }
    }

    fn time_boot_ms(&self) -> u32 {
        self.status
            .map_or(0, |s| (s.time_us / 1000).min(u64::from(u32::MAX)) as u32)
    }
}

/// PX4's `custom_mode` of a mode in a phase (main mode << 16 | sub mode << 24;
/// `spec/mavlink.md` §1.2): AUTO (4) with sub modes 2 takeoff, 3 loiter, 4 mission,
/// 5 RTL, 6 land; an orbit is POSCTL (3) sub mode 1 (ORBIT); OFFBOARD (6) has none (its
/// lift-off from the ground included, as PX4 shows it).
pub fn px4_custom_mode(mode: Mode, phase: Phase) -> u32 {
    let auto = |sub: u32| (4u32 << 16) | (sub << 24);
    match (mode, phase) {
        (Mode::Offboard, _) => 6u32 << 16,
        (Mode::Mission, _) => auto(4),
        (Mode::Return, _) => auto(5),
        (Mode::Orbit, _) => (3u32 << 16) | (1u32 << 24),
        (Mode::Follow, _) => auto(8),
        (Mode::Position, _) => 3u32 << 16,
        (Mode::Altitude, _) => 2u32 << 16,
        (Mode::Stabilized, _) => 7u32 << 16,
        (_, Phase::Takeoff) | (Mode::Takeoff, _) => auto(2),
        (_, Phase::Landing) | (Mode::Land, _) => auto(6),
        _ => auto(3),
    }
}

/// Decode a PX4 (main, sub) mode pair into ours (DO_SET_MODE param2, param3).
pub fn mode_from_px4(main: u32, sub: u32) -> Option<Mode> {
    match (main, sub) {
        (4, 2) => Some(Mode::Takeoff),
        (4, 3) => Some(Mode::Hold),
        (4, 4) => Some(Mode::Mission),
        (4, 5) => Some(Mode::Return),
        (4, 6) => Some(Mode::Land),
        (4, 8) => Some(Mode::Follow),
        (6, _) => Some(Mode::Offboard),
        (3, 0) => Some(Mode::Position),
        (2, _) => Some(Mode::Altitude),
        (7, _) => Some(Mode::Stabilized),
        _ => None,
    }
}

/// HEARTBEAT's system_status: EMERGENCY after the motors were stopped by a failsafe or
/// while the IMU or the whole sensor stream is lost, CRITICAL while another failsafe holds or its action is being
/// flown, else ACTIVE in flight and STANDBY on the ground (PX4's use of MAV_STATE).
pub fn system_status(s: &Snapshot) -> MavState {
    let terminated = s.failsafe_action == Some(failsafe::Action::Terminate);
    if terminated
        || s.failsafes.contains(failsafe::Kind::ImuLoss)
        || s.failsafes.contains(failsafe::Kind::SensorStreamLoss)
    {
        MavState::MAV_STATE_EMERGENCY
    } else if (s.phase.is_armed() && !s.failsafes.is_empty())
        || (s.phase.is_flying() && s.failsafe_action.is_some())
    {
        MavState::MAV_STATE_CRITICAL
    } else if s.phase.is_flying() {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    }
}

/// HEARTBEAT.
pub fn heartbeat(s: &Snapshot) -> MavMessage {
    // PX4's flags: the auto modes and Offboard are AUTO | GUIDED | STABILIZE; the manual
    // modes MANUAL_INPUT | STABILIZE, Position also GUIDED.
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED;
    base_mode |= match s.mode {
        Mode::Position => {
            MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED
        }
        Mode::Altitude | Mode::Stabilized => MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
        _ => MavModeFlag::MAV_MODE_FLAG_AUTO_ENABLED | MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
    };
    if s.phase.is_armed() {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: px4_custom_mode(s.mode, s.phase),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode,
        system_status: system_status(s),
        mavlink_version: 3,
    })
}

/// The sensors we have: gyro, accel, mag, baro, optical flow, range finder, the control
/// loops, AHRS, battery and the pre-arm check. GPS (bit 32) is reported too: the global
/// position is the local estimate projected from home, and scripts written for PX4 wait for
/// `is_global_position_ok`.
fn sensors() -> MavSysStatusSensor {
    MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_GYRO
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_3D_MAG
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_OPTICAL_FLOW
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_LASER_POSITION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_YAW_POSITION
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        | MavSysStatusSensor::MAV_SYS_STATUS_AHRS
        | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_BATTERY
        | MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK
}

/// SYS_STATUS: present = enabled = all our sensors; healthy when the estimate is valid
/// (the pre-arm check is the estimator's validity).
pub fn sys_status(s: &Snapshot) -> MavMessage {
    let present = sensors();
    let valid = s.status.is_some_and(|st| st.estimate.is_valid());
    let health = if valid {
        present
    } else {
        present
            & !(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK
                | MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_GPS
                | MavSysStatusSensor::MAV_SYS_STATUS_AHRS)
    };
    let b = s.status.map(|st| st.battery).unwrap_or_default();
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: present,
        onboard_control_sensors_enabled: present,
        onboard_control_sensors_health: health,
        load: 0,
        voltage_battery: (b.voltage_v * 1000.0).clamp(0.0, 65534.0) as u16,
        current_battery: (b.current_a * 100.0).clamp(0.0, 32767.0) as i16,
        battery_remaining: (b.remaining * 100.0).round().clamp(0.0, 100.0) as i8,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        // The dialect's Default sets the first flag of bitmasks: no extended sensors.
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    })
}

/// EXTENDED_SYS_STATE: the landed state MAVSDK's `in_air()` reads.
pub fn extended_sys_state(s: &Snapshot) -> MavMessage {
    let landed_state = match s.phase {
        Phase::Disarmed | Phase::Idle | Phase::Landed => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
        Phase::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
        Phase::Hold | Phase::Track => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        Phase::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
    };
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_MC,
        landed_state,
    })
}

/// ATTITUDE from the estimate.
pub fn attitude(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?.estimate.state;
    let [roll, pitch, yaw] = st.euler_rad.map(|v| v as f32);
    let [rs, ps, ys] = st.euler_rate_rad_s.map(|v| v as f32);
    Some(MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: s.time_boot_ms(),
        roll,
        pitch,
        yaw,
        rollspeed: rs,
        pitchspeed: ps,
        yawspeed: ys,
    }))
}

/// ATTITUDE_QUATERNION (q1 = w), ZYX Euler angles to a body-to-NED quaternion.
pub fn attitude_quaternion(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?.estimate.state;
    let q = crate::flight::types::quaternion(st.euler_rad).map(|v| v as f32);
    let [rs, ps, ys] = st.euler_rate_rad_s.map(|v| v as f32);
    Some(MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: s.time_boot_ms(),
        q1: q[0],
        q2: q[1],
        q3: q[2],
        q4: q[3],
        rollspeed: rs,
        pitchspeed: ps,
        yawspeed: ys,
        repr_offset_q: [0.0; 4],
    }))
}

/// LOCAL_POSITION_NED from the estimate.
pub fn local_position(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?.estimate.state;
    let [x, y, z] = st.pos_ned_m.map(|v| v as f32);
    let [vx, vy, vz] = st.vel_ned_m_s.map(|v| v as f32);
    Some(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: s.time_boot_ms(),
        x,
        y,
        z,
        vx,
        vy,
        vz,
    }))
}

fn deg_e7(deg: f64) -> i32 {
    (deg * 1e7)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

fn mm(m: f64) -> i32 {
    (m * 1000.0)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

/// POSITION_TARGET_LOCAL_NED: the reference the position loop flies (Offboard's resolved
/// setpoint, a mission's carrot), every field used; None on the ground.
pub fn position_target(s: &Snapshot) -> Option<MavMessage> {
    let r = s.status?.reference?;
    let [x, y, z] = r.pos_ned_m.map(|v| v as f32);
    let [vx, vy, vz] = r.vel_ned_m_s.map(|v| v as f32);
    let [afx, afy, afz] = r.acc_ned_m_s2.map(|v| v as f32);
    Some(MavMessage::POSITION_TARGET_LOCAL_NED(
        POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: s.time_boot_ms(),
            x,
            y,
            z,
            vx,
            vy,
            vz,
            afx,
            afy,
            afz,
            yaw: r.yaw_rad as f32,
            yaw_rate: r.yaw_rate_rad_s as f32,
            type_mask: PositionTargetTypemask::empty(),
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        },
    ))
}

/// POSITION_TARGET_GLOBAL_INT: the same reference as [`position_target`], its position
/// projected from home (altitude AMSL, MAV_FRAME_GLOBAL_INT); None on the ground.
pub fn position_target_global(s: &Snapshot, frame: &LocalFrame) -> Option<MavMessage> {
    let r = s.status?.reference?;
    let g = frame.to_geo(r.pos_ned_m);
    let [vx, vy, vz] = r.vel_ned_m_s.map(|v| v as f32);
    let [afx, afy, afz] = r.acc_ned_m_s2.map(|v| v as f32);
    #[allow(deprecated)] // the _INT frame is what PX4 sends and clients read
    let coordinate_frame = MavFrame::MAV_FRAME_GLOBAL_INT;
    Some(MavMessage::POSITION_TARGET_GLOBAL_INT(
        POSITION_TARGET_GLOBAL_INT_DATA {
            time_boot_ms: s.time_boot_ms(),
            lat_int: deg_e7(g.lat_deg),
            lon_int: deg_e7(g.lon_deg),
            alt: g.alt_amsl_m as f32,
            vx,
            vy,
            vz,
            afx,
            afy,
            afz,
            yaw: r.yaw_rad as f32,
            yaw_rate: r.yaw_rate_rad_s as f32,
            type_mask: PositionTargetTypemask::empty(),
            coordinate_frame,
        },
    ))
}

/// ATTITUDE_TARGET: the attitude reference the attitude laws fly (Eq. 12's, or an Offboard
/// or manual one), the yaw-rate reference, and the thrust U1 as a fraction of full; the roll
/// and pitch rates are not references here (bits 0, 1 set). None on the ground.
pub fn attitude_target(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?;
    let r = st.reference?;
    let [roll, pitch, yaw] = st.att_ref_rad?;
    let q = nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let q = [q.w, q.i, q.j, q.k].map(|v| v as f32);
    let thrust = s.thrust_fraction();
    Some(MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA {
        time_boot_ms: s.time_boot_ms(),
        q,
        body_roll_rate: 0.0,
        body_pitch_rate: 0.0,
        body_yaw_rate: r.yaw_rate_rad_s as f32,
        thrust: thrust as f32,
        type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
    }))
}

/// GLOBAL_POSITION_INT: the estimate projected from home.
pub fn global_position(s: &Snapshot, frame: &LocalFrame) -> Option<MavMessage> {
    let st = s.status?.estimate.state;
    let g = frame.to_geo(st.pos_ned_m);
    let cms = |v: f64| (v * 100.0).round().clamp(-32767.0, 32767.0) as i16;
    let [vx, vy, vz] = st.vel_ned_m_s;
    let hdg = st.euler_rad[2].to_degrees().rem_euclid(360.0);
    Some(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: s.time_boot_ms(),
        lat: deg_e7(g.lat_deg),
        lon: deg_e7(g.lon_deg),
        alt: mm(g.alt_amsl_m),
        relative_alt: mm(s.home_ned_m[2] - st.pos_ned_m[2]),
        vx: cms(vx),
        vy: cms(vy),
        vz: cms(vz),
        hdg: ((hdg * 100.0).round() as u16).min(35999),
    }))
}

/// UTM_GLOBAL_POSITION (PX4 streams it at 0.5 Hz on a GCS link): the estimate's position,
/// velocity and accuracy, the reference flown as the next point (in flight), and the
/// flight state. No UTC clock and no UAS id here: their flags stay unset.
pub fn utm_global_position(s: &Snapshot, frame: &LocalFrame) -> Option<MavMessage> {
    use UtmDataAvailFlags as F;
    let st = s.status?;
    let e = st.estimate;
    let g = frame.to_geo(e.state.pos_ned_m);
    let cms = |v: f64| (v * 100.0).round().clamp(-32767.0, 32767.0) as i16;
    let u16_of = |v: f64| v.round().clamp(0.0, f64::from(u16::MAX)) as u16;
    let [vx, vy, vz] = e.state.vel_ned_m_s;
    let h_acc_m = e.pos_std_ned_m[0].hypot(e.pos_std_ned_m[1]);
    let vel_acc_m_s = e.vel_std_ned_m_s.iter().map(|v| v * v).sum::<f64>().sqrt();
    let mut flags = F::UTM_DATA_AVAIL_FLAGS_POSITION_AVAILABLE
        | F::UTM_DATA_AVAIL_FLAGS_ALTITUDE_AVAILABLE
        | F::UTM_DATA_AVAIL_FLAGS_RELATIVE_ALTITUDE_AVAILABLE
        | F::UTM_DATA_AVAIL_FLAGS_HORIZONTAL_VELO_AVAILABLE
        | F::UTM_DATA_AVAIL_FLAGS_VERTICAL_VELO_AVAILABLE;
    let next = st.reference.map(|r| frame.to_geo(r.pos_ned_m));
    if next.is_some() {
        flags |= F::UTM_DATA_AVAIL_FLAGS_NEXT_WAYPOINT_AVAILABLE;
    }
    let flight_state = if s.failsafe_action == Some(failsafe::Action::Terminate) {
        UtmFlightState::UTM_FLIGHT_STATE_EMERGENCY
    } else if s.phase.is_flying() {
        UtmFlightState::UTM_FLIGHT_STATE_AIRBORNE
    } else {
        UtmFlightState::UTM_FLIGHT_STATE_GROUND
    };
    Some(MavMessage::UTM_GLOBAL_POSITION(UTM_GLOBAL_POSITION_DATA {
        time: 0,
        uas_id: [0; 18],
        lat: deg_e7(g.lat_deg),
        lon: deg_e7(g.lon_deg),
        alt: mm(g.alt_amsl_m),
        relative_alt: mm(s.home_ned_m[2] - e.state.pos_ned_m[2]),
        vx: cms(vx),
        vy: cms(vy),
        vz: cms(vz),
        h_acc: u16_of(h_acc_m * 1000.0),
        v_acc: u16_of(e.pos_std_ned_m[2] * 1000.0),
        vel_acc: u16_of(vel_acc_m_s * 100.0),
        next_lat: next.map_or(0, |n| deg_e7(n.lat_deg)),
        next_lon: next.map_or(0, |n| deg_e7(n.lon_deg)),
        next_alt: next.map_or(0, |n| mm(n.alt_amsl_m)),
        update_rate: 0,
        flight_state,
        flags,
    }))
}

/// HOME_POSITION.
pub fn home_position(s: &Snapshot, frame: &LocalFrame) -> MavMessage {
    let h = s.home_ned_m;
    let g: GeoPoint = frame.to_geo(h);
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: deg_e7(g.lat_deg),
        longitude: deg_e7(g.lon_deg),
        altitude: mm(g.alt_amsl_m),
        x: h[0] as f32,
        y: h[1] as f32,
        z: h[2] as f32,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: s.status.map_or(0, |st| st.time_us),
    })
}

/// BATTERY_STATUS from the battery estimate (one cell).
pub fn battery_status(s: &Snapshot) -> MavMessage {
    let b = s.status.map(|st| st.battery).unwrap_or_default();
    let mut voltages = [u16::MAX; 10];
    voltages[0] = (b.voltage_v * 1000.0).clamp(0.0, 65534.0) as u16;
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: b.consumed_mah.round() as i32,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: (b.current_a * 100.0).clamp(0.0, 32767.0) as i16,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: (b.remaining * 100.0).round().clamp(0.0, 100.0) as i8,
        time_remaining: 0,
        charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        // The dialect's Default sets the first flag of bitmasks: say "no fault" explicitly.
        fault_bitmask: MavBatteryFault::empty(),
    })
}

/// MISSION_CURRENT with the extensions MAVSDK reads (`spec/mavlink.md` §1.4).
pub fn mission_current(s: &Snapshot, total: u16, mission_id: u32) -> MavMessage {
    let mission_state = match s.mission_state {
        MissionState::NoMission => MavMissionState::MISSION_STATE_NO_MISSION,
        MissionState::NotStarted => MavMissionState::MISSION_STATE_NOT_STARTED,
        MissionState::Active => MavMissionState::MISSION_STATE_ACTIVE,
        MissionState::Paused => MavMissionState::MISSION_STATE_PAUSED,
        MissionState::Complete => MavMissionState::MISSION_STATE_COMPLETE,
    };
    MavMessage::MISSION_CURRENT(MISSION_CURRENT_DATA {
        seq: s.mission_current,
        total,
        mission_state,
        mission_mode: u8::from(s.mode == Mode::Mission),
        mission_id,
        fence_id: 0,
        rally_points_id: 0,
    })
}

/// MISSION_ITEM_REACHED.
pub fn item_reached(seq: u16) -> MavMessage {
    MavMessage::MISSION_ITEM_REACHED(MISSION_ITEM_REACHED_DATA { seq })
}

/// STATUSTEXT (cut to 50 bytes).
pub fn status_text(severity: Severity, text: &str) -> MavMessage {
    let mut bytes = [0u8; 50];
    let t = text.as_bytes();
    let n = t.len().min(50);
    bytes[..n].copy_from_slice(&t[..n]);
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: match severity {
            Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
            Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
            Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
            Severity::Emergency => MavSeverity::MAV_SEVERITY_EMERGENCY,
        },
        text: bytes.into(),
        id: 0,
        chunk_seq: 0,
    })
}

/// Short channel names for NAMED_VALUE_FLOAT (10 characters at most).
fn axis_name(a: Axis) -> &'static str {
    match a {
        Axis::X => "x",
        Axis::Y => "y",
        Axis::Z => "z",
        Axis::Roll => "roll",
        Axis::Pitch => "pitch",
        Axis::Yaw => "yaw",
    }
}

/// The APID's adapted gains as NAMED_VALUE_FLOAT: `kp_x`, `ki_x`, `kd_x`, `r_x`, … per
/// channel (x, y, z, roll, pitch, yaw).
pub fn gains(s: &Snapshot) -> Vec<MavMessage> {
    let t = s.time_boot_ms();
    let mut out = Vec::with_capacity(s.gains.len() * 4);
    for (axis, values) in &s.gains {
        for (prefix, v) in ["kp", "ki", "kd", "r"].iter().zip(values) {
            let name = format!("{prefix}_{}", axis_name(*axis));
            let mut bytes = [0u8; 10];
            let n = name.len().min(10);
            bytes[..n].copy_from_slice(&name.as_bytes()[..n]);
            out.push(MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                time_boot_ms: t,
                value: *v as f32,
                name: bytes.into(),
            }));
        }
    }
    out
}

/// AUTOPILOT_VERSION with the capabilities MAVSDK checks (`spec/mavlink.md` §1.1).
pub fn autopilot_version(system_id: u8) -> MavMessage {
    let caps = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP;
    let version = env!("CARGO_PKG_VERSION")
        .split('.')
        .map(|p| p.parse::<u32>().unwrap_or(0))
        .chain(std::iter::repeat(0))
        .take(3)
        .fold(0u32, |acc, v| (acc << 8) | (v & 0xff));
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: caps,
        uid: 0x4d41_4d42_4f00_0000 | u64::from(system_id),
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: [0; 8],
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
        // PX4 packs major.minor.patch.type; type 255 = release.
        flight_sw_version: (version << 8) | 0xff,
    })
}

/// A message that can be streamed, keyed by its MAVLink id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stream {
    /// SYS_STATUS (1).
    SysStatus,
    /// ATTITUDE (30).
    Attitude,
    /// ATTITUDE_QUATERNION (31).
    AttitudeQuaternion,
    /// LOCAL_POSITION_NED (32).
    LocalPosition,
    /// GLOBAL_POSITION_INT (33).
    GlobalPosition,
    /// MISSION_CURRENT (42).
    MissionCurrent,
    /// BATTERY_STATUS (147).
    Battery,
    /// HOME_POSITION (242).
    Home,
    /// EXTENDED_SYS_STATE (245).
    ExtendedSysState,
    /// NAMED_VALUE_FLOAT (251): the APID gains, all channels per period.
    Gains,
    /// POSITION_TARGET_LOCAL_NED (85): the position reference flown (in flight only).
    PositionTarget,
    /// POSITION_TARGET_GLOBAL_INT (87): the same, projected (in flight only).
    PositionTargetGlobal,
    /// ATTITUDE_TARGET (83): the attitude reference and thrust (in flight only).
    AttitudeTarget,
    /// GPS_RAW_INT (24): the last GNSS fix received (NO_GPS without one).
    GpsRaw,
    /// VFR_HUD (74): speeds, heading, throttle, altitude AMSL, climb rate.
    VfrHud,
    /// ALTITUDE (141): the altitudes of the estimate, the baro and the sonar.
    Altitude,
    /// HIGHRES_IMU (105): the raw IMU, magnetometer and barometer samples, SI units.
    HighresImu,
    /// SCALED_IMU (26): the raw IMU and magnetometer samples, milli-units.
    ScaledImu,
    /// ESTIMATOR_STATUS (230): the EKF's validity, test ratios and accuracy.
    EstimatorStatus,
    /// VIBRATION (241): the accelerometer's vibration levels.
    Vibration,
    /// SERVO_OUTPUT_RAW (36): the motor commands as PWM.
    ServoOutput,
    /// ACTUATOR_OUTPUT_STATUS (375): the same as an array.
    ActuatorOutput,
    /// ODOMETRY (331): the estimate as pose and body-frame twist with covariances.
    Odometry,
    /// UTM_GLOBAL_POSITION (340): the estimate for traffic management, with the target.
    UtmGlobalPosition,
}

impl Stream {
    /// Every stream.
    pub const ALL: [Stream; 24] = [
        Stream::SysStatus,
        Stream::Attitude,
        Stream::AttitudeQuaternion,
        Stream::LocalPosition,
        Stream::GlobalPosition,
        Stream::MissionCurrent,
        Stream::Battery,
        Stream::Home,
        Stream::ExtendedSysState,
        Stream::Gains,
        Stream::PositionTarget,
        Stream::PositionTargetGlobal,
        Stream::AttitudeTarget,
        Stream::GpsRaw,
        Stream::VfrHud,
        Stream::Altitude,
        Stream::HighresImu,
        Stream::ScaledImu,
        Stream::EstimatorStatus,
        Stream::Vibration,
        Stream::ServoOutput,
        Stream::ActuatorOutput,
        Stream::Odometry,
        Stream::UtmGlobalPosition,
    ];

    /// The MAVLink message id.
    pub fn message_id(self) -> u32 {
        match self {
            Stream::SysStatus => SYS_STATUS_DATA::ID,
            Stream::Attitude => ATTITUDE_DATA::ID,
            Stream::AttitudeQuaternion => ATTITUDE_QUATERNION_DATA::ID,
            Stream::LocalPosition => LOCAL_POSITION_NED_DATA::ID,
            Stream::GlobalPosition => GLOBAL_POSITION_INT_DATA::ID,
            Stream::MissionCurrent => MISSION_CURRENT_DATA::ID,
            Stream::Battery => BATTERY_STATUS_DATA::ID,
            Stream::Home => HOME_POSITION_DATA::ID,
            Stream::ExtendedSysState => EXTENDED_SYS_STATE_DATA::ID,
            Stream::Gains => NAMED_VALUE_FLOAT_DATA::ID,
            Stream::PositionTarget => POSITION_TARGET_LOCAL_NED_DATA::ID,
            Stream::PositionTargetGlobal => POSITION_TARGET_GLOBAL_INT_DATA::ID,
            Stream::AttitudeTarget => ATTITUDE_TARGET_DATA::ID,
            Stream::GpsRaw => GPS_RAW_INT_DATA::ID,
            Stream::VfrHud => VFR_HUD_DATA::ID,
            Stream::Altitude => ALTITUDE_DATA::ID,
            Stream::HighresImu => HIGHRES_IMU_DATA::ID,
            Stream::ScaledImu => SCALED_IMU_DATA::ID,
            Stream::EstimatorStatus => ESTIMATOR_STATUS_DATA::ID,
            Stream::Vibration => VIBRATION_DATA::ID,
            Stream::ServoOutput => SERVO_OUTPUT_RAW_DATA::ID,
            Stream::ActuatorOutput => ACTUATOR_OUTPUT_STATUS_DATA::ID,
            Stream::Odometry => ODOMETRY_DATA::ID,
            Stream::UtmGlobalPosition => UTM_GLOBAL_POSITION_DATA::ID,
        }
    }

    /// The stream of a MAVLink message id.
    pub fn from_message_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }
}

/// Which default rate table a link uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkProfile {
    /// PX4's "normal" mode (the GCS link, 14550).
    Normal,
    /// PX4's "onboard" mode (the API link for MAVSDK, 14540).
    Onboard,
}

impl LinkProfile {
    /// The default rate of a stream on this link, Hz (0 = off until a client asks with
    /// SET_MESSAGE_INTERVAL; REQUEST_MESSAGE answers any stream at any time).
    ///
    /// The rates of the messages added for issue 16 are PX4's, from the tables that
    /// `Mavlink::configure_streams_to_default` applies (`streams_mode_normal` for
    /// MAVLINK_MODE_NORMAL, `streams_mode_onboard` for MAVLINK_MODE_ONBOARD) in
    /// PX4-Autopilot `src/modules/mavlink/mavlink_main.cpp` @002d0ab4:
    ///
    /// | message | normal | onboard |
    /// |---|---|---|
    /// | GPS_RAW_INT | 5 | unlimited (every fix): 10 here, the simulated receiver's rate |
    /// | VFR_HUD | 4 | 10 |
    /// | ALTITUDE | 1 | 10 |
    /// | HIGHRES_IMU | – (off) | 50 |
    /// | SCALED_IMU | – (off) | – (off; PX4's "config" mode only) |
    /// | ESTIMATOR_STATUS | 0.5 | 1 |
    /// | VIBRATION | 0.1 | 0.5 |
    /// | SERVO_OUTPUT_RAW (`SERVO_OUTPUT_RAW_0`) | 1 | 10 |
    /// | ACTUATOR_OUTPUT_STATUS | – (off) | – (off; in no default table) |
    /// | ODOMETRY | – (off) | 30 |
    /// | UTM_GLOBAL_POSITION | 0.5 | – (off) |
    pub fn default_rate_hz(self, s: Stream) -> f64 {
        match (self, s) {
            (LinkProfile::Normal, Stream::SysStatus) => 1.0,
            (LinkProfile::Normal, Stream::Attitude) => 15.0,
            (LinkProfile::Normal, Stream::AttitudeQuaternion) => 10.0,
            (LinkProfile::Normal, Stream::LocalPosition) => 1.0,
            (LinkProfile::Normal, Stream::GlobalPosition) => 5.0,
            (LinkProfile::Normal, Stream::ExtendedSysState) => 1.0,
            (LinkProfile::Normal, Stream::Gains) => 2.0,
            // PX4's mavlink_main: 1.5 Hz normal, 10 Hz onboard.
            (LinkProfile::Normal, Stream::PositionTarget) => 1.5,
            (LinkProfile::Onboard, Stream::PositionTarget) => 10.0,
            (LinkProfile::Normal, Stream::PositionTargetGlobal) => 1.0,
            (LinkProfile::Onboard, Stream::PositionTargetGlobal) => 10.0,
            (LinkProfile::Normal, Stream::AttitudeTarget) => 2.0,
            (LinkProfile::Onboard, Stream::AttitudeTarget) => 10.0,
            (LinkProfile::Onboard, Stream::SysStatus) => 5.0,
            (LinkProfile::Onboard, Stream::Attitude) => 100.0,
            (LinkProfile::Onboard, Stream::AttitudeQuaternion) => 50.0,
            (LinkProfile::Onboard, Stream::LocalPosition) => 30.0,
            (LinkProfile::Onboard, Stream::GlobalPosition) => 50.0,
            (LinkProfile::Onboard, Stream::ExtendedSysState) => 5.0,
            (LinkProfile::Onboard, Stream::Gains) => 10.0,
            (_, Stream::MissionCurrent) => 1.0,
            (_, Stream::Battery) => 0.5,
            (_, Stream::Home) => 0.5,
            (LinkProfile::Normal, Stream::GpsRaw) => 5.0,
            (LinkProfile::Onboard, Stream::GpsRaw) => 10.0,
            (LinkProfile::Normal, Stream::VfrHud) => 4.0,
            (LinkProfile::Onboard, Stream::VfrHud) => 10.0,
            (LinkProfile::Normal, Stream::Altitude) => 1.0,
            (LinkProfile::Onboard, Stream::Altitude) => 10.0,
            (LinkProfile::Normal, Stream::HighresImu) => 0.0,
            (LinkProfile::Onboard, Stream::HighresImu) => 50.0,
            (LinkProfile::Normal, Stream::EstimatorStatus) => 0.5,
            (LinkProfile::Onboard, Stream::EstimatorStatus) => 1.0,
            (LinkProfile::Normal, Stream::Vibration) => 0.1,
            (LinkProfile::Onboard, Stream::Vibration) => 0.5,
            (LinkProfile::Normal, Stream::ServoOutput) => 1.0,
            (LinkProfile::Onboard, Stream::ServoOutput) => 10.0,
            (LinkProfile::Normal, Stream::Odometry) => 0.0,
            (LinkProfile::Onboard, Stream::Odometry) => 30.0,
            (LinkProfile::Normal, Stream::UtmGlobalPosition) => 0.5,
            (LinkProfile::Onboard, Stream::UtmGlobalPosition) => 0.0,
            (_, Stream::ScaledImu | Stream::ActuatorOutput) => 0.0,
        }
    }
}

/// The wall-clock schedule of one link's streams. Times are ms from the link's start.
#[derive(Debug, Clone)]
pub struct Schedule {
    profile: LinkProfile,
    /// Stream → (period ms, next due ms); a missing entry is off.
    due: BTreeMap<Stream, (f64, f64)>,
}

impl Schedule {
    /// The profile's default rates.
    pub fn new(profile: LinkProfile) -> Self {
        let mut s = Self {
            profile,
            due: BTreeMap::new(),
        };
        for stream in Stream::ALL {
            s.set_rate(stream, profile.default_rate_hz(stream), 0.0);
        }
        s
    }

    /// Set a stream's rate (Hz; 0 or less = off), starting at `now_ms`.
    pub fn set_rate(&mut self, stream: Stream, hz: f64, now_ms: f64) {
        if hz > 0.0 && hz.is_finite() {
            let period = 1000.0 / hz;
            self.due.insert(stream, (period, now_ms));
        } else {
            self.due.remove(&stream);
        }
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` −1 = off, 0 = the default rate, else the period.
    pub fn set_interval(&mut self, stream: Stream, interval_us: f32, now_ms: f64) {
        if interval_us < 0.0 {
            self.set_rate(stream, 0.0, now_ms);
        } else if interval_us == 0.0 {
            self.set_rate(stream, self.profile.default_rate_hz(stream), now_ms);
        } else {
            self.set_rate(stream, 1e6 / f64::from(interval_us), now_ms);
        }
    }

    /// The configured rate of a stream, Hz (0 = off).
    pub fn rate_hz(&self, stream: Stream) -> f64 {
        self.due.get(&stream).map_or(0.0, |(p, _)| 1000.0 / p)
    }

    /// When the next stream is due, ms (None: every stream is off).
    pub fn next_due_ms(&self) -> Option<f64> {
        self.due.values().map(|&(_, next)| next).reduce(f64::min)
    }

    /// The streams due at `now_ms`; each one's next time moves on by its period (if the link
    /// fell more than a period behind, it restarts from now instead of sending a burst).
    pub fn due(&mut self, now_ms: f64) -> Vec<Stream> {
        let mut out = Vec::new();
        for (stream, (period, next)) in self.due.iter_mut() {
            if now_ms >= *next {
                out.push(*stream);
                *next += *period;
                if *next < now_ms {
                    *next = now_ms + *period;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_follow_the_px4_encoding() {
        assert_eq!(px4_custom_mode(Mode::Hold, Phase::Takeoff), 0x0204_0000);
        assert_eq!(px4_custom_mode(Mode::Hold, Phase::Hold), 0x0304_0000);
        assert_eq!(px4_custom_mode(Mode::Mission, Phase::Track), 0x0404_0000);
        assert_eq!(px4_custom_mode(Mode::Return, Phase::Landing), 0x0504_0000);
        assert_eq!(px4_custom_mode(Mode::Land, Phase::Landing), 0x0604_0000);
        assert_eq!(mode_from_px4(4, 4), Some(Mode::Mission));
        assert_eq!(mode_from_px4(1, 0), None);
    }

    #[test]
    fn a_schedule_sends_each_stream_at_its_rate_without_bursts_after_a_stall() {
        let mut s = Schedule::new(LinkProfile::Onboard);
        let mut count = 0;
        let mut t = 0.0;
        while t < 1000.0 {
            count += s.due(t).iter().filter(|&&x| x == Stream::Attitude).count();
            t += 2.0;
        }
        assert_eq!(count, 100);
        // A 500 ms stall gives one message, not fifty.
        let n = s
            .due(1500.0)
            .iter()
            .filter(|&&x| x == Stream::Attitude)
            .count();
        assert_eq!(n, 1);
        s.set_interval(Stream::Attitude, -1.0, 1500.0);
        assert_eq!(s.rate_hz(Stream::Attitude), 0.0);
        s.set_interval(Stream::Attitude, 0.0, 1500.0);
        assert_eq!(s.rate_hz(Stream::Attitude), 100.0);
        s.set_interval(Stream::Attitude, 200_000.0, 1500.0);
        assert!((s.rate_hz(Stream::Attitude) - 5.0).abs() < 1e-9);
    }
}
