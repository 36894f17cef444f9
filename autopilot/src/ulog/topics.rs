//! The topics of our ULog files: PX4's uORB topic names, and PX4's field names and types
//! for the fields we have (a subset of each PX4 message: a reader that looks a field up by
//! name, as Flight Review, PlotJuggler and pyulog do, finds it where PX4 has it), plus our
//! own `apid_gains` and `sim_truth`.
//!
//! Frames and units are PX4's: NED positions in m from the estimator's origin, velocities in
//! m/s, FRD body rates in rad/s, quaternions body-to-NED with w first, timestamps in µs of
//! simulated time.

use super::{Field, Format, Sample, Type, a, f};
use crate::flight::commander::Phase;
use crate::flight::control::LawState;
use crate::flight::guidance::geo::LocalFrame;
use crate::flight::navigator::{MissionState, Mode};
use crate::flight::readings::Readings;
use crate::flight::stack::StackOutput;
use crate::flight::types::quaternion;

use Type::{Bool, F32, F64, I32, U8, U16, U32, U64};

const T: Field = f(U64, "timestamp");
const TS: Field = f(U64, "timestamp_sample");

/// `vehicle_attitude`: the estimate's attitude.
pub const VEHICLE_ATTITUDE: Format = Format {
    name: "vehicle_attitude",
    fields: &[
        T,
        TS,
        a(F32, 4, "q"),
        a(F32, 4, "delta_q_reset"),
        f(U8, "quat_reset_counter"),
    ],
};

/// `vehicle_local_position`: the estimate in the local NED frame.
pub const VEHICLE_LOCAL_POSITION: Format = Format {
    name: "vehicle_local_position",
    fields: &[
        T,
        TS,
        f(Bool, "xy_valid"),
        f(Bool, "z_valid"),
        f(Bool, "v_xy_valid"),
        f(Bool, "v_z_valid"),
        f(F32, "x"),
        f(F32, "y"),
        f(F32, "z"),
        f(F32, "vx"),
        f(F32, "vy"),
        f(F32, "vz"),
        f(F32, "z_deriv"),
        f(F32, "heading"),
        f(Bool, "xy_global"),
        f(Bool, "z_global"),
        f(U64, "ref_timestamp"),
        f(F64, "ref_lat"),
        f(F64, "ref_lon"),
        f(F32, "ref_alt"),
        f(F32, "dist_bottom"),
        f(Bool, "dist_bottom_valid"),
        f(F32, "eph"),
        f(F32, "epv"),
        f(F32, "evh"),
        f(F32, "evv"),
    ],
};

/// `vehicle_global_position`: the estimate as latitude, longitude and altitude AMSL.
pub const VEHICLE_GLOBAL_POSITION: Format = Format {
    name: "vehicle_global_position",
    fields: &[
        T,
        TS,
        f(F64, "lat"),
        f(F64, "lon"),
        f(F32, "alt"),
        f(F32, "eph"),
        f(F32, "epv"),
        f(Bool, "dead_reckoning"),
    ],
};

/// `vehicle_status`: arming and navigation state (PX4's numbering).
pub const VEHICLE_STATUS: Format = Format {
    name: "vehicle_status",
    fields: &[
        T,
        f(U8, "arming_state"),
        f(U8, "nav_state"),
        f(U8, "vehicle_type"),
        f(Bool, "failsafe"),
        f(U8, "system_type"),
        f(U8, "system_id"),
        f(U8, "component_id"),
    ],
};

/// `vehicle_land_detected`.
pub const VEHICLE_LAND_DETECTED: Format = Format {
    name: "vehicle_land_detected",
    fields: &[
        T,
        f(Bool, "ground_contact"),
        f(Bool, "maybe_landed"),
        f(Bool, "landed"),
        f(Bool, "in_descend"),
    ],
};

/// `sensor_combined`: the IMU sample of the step.
pub const SENSOR_COMBINED: Format = Format {
    name: "sensor_combined",
    fields: &[
        T,
        a(F32, 3, "gyro_rad"),
        f(U32, "gyro_integral_dt"),
        f(I32, "accelerometer_timestamp_relative"),
        a(F32, 3, "accelerometer_m_s2"),
        f(U32, "accelerometer_integral_dt"),
    ],
};

/// `vehicle_attitude_setpoint`: the attitude reference (φd, θd of Eq. 12, ψd) and the
/// collective thrust U1 as a fraction of full thrust along −z.
pub const VEHICLE_ATTITUDE_SETPOINT: Format = Format {
    name: "vehicle_attitude_setpoint",
    fields: &[
        T,
        f(F32, "roll_body"),
        f(F32, "pitch_body"),
        f(F32, "yaw_body"),
        a(F32, 4, "q_d"),
        a(F32, 3, "thrust_body"),
    ],
};

/// `vehicle_local_position_setpoint`: the reference flown.
pub const VEHICLE_LOCAL_POSITION_SETPOINT: Format = Format {
    name: "vehicle_local_position_setpoint",
    fields: &[
        T,
        f(F32, "x"),
        f(F32, "y"),
        f(F32, "z"),
        f(F32, "vx"),
        f(F32, "vy"),
        f(F32, "vz"),
        a(F32, 3, "acceleration"),
        f(F32, "yaw"),
        f(F32, "yawspeed"),
    ],
};

/// `actuator_motors`: the normalised motor commands 0..1 (Parrot rotor order), the rest NaN.
pub const ACTUATOR_MOTORS: Format = Format {
    name: "actuator_motors",
    fields: &[T, TS, f(U16, "reversible_flags"), a(F32, 12, "control")],
};

/// `battery_status`.
pub const BATTERY_STATUS: Format = Format {
    name: "battery_status",
    fields: &[
        T,
        f(Bool, "connected"),
        f(F32, "voltage_v"),
        f(F32, "current_a"),
        f(F32, "discharged_mah"),
        f(F32, "remaining"),
        f(U8, "cell_count"),
        f(U8, "warning"),
    ],
};

/// `estimator_status`: accuracy and innovation test ratios.
pub const ESTIMATOR_STATUS: Format = Format {
    name: "estimator_status",
    fields: &[
        T,
        TS,
        f(F32, "pos_horiz_accuracy"),
        f(F32, "pos_vert_accuracy"),
        f(F32, "mag_test_ratio"),
        f(F32, "vel_test_ratio"),
        f(F32, "pos_test_ratio"),
        f(F32, "hgt_test_ratio"),
        f(F32, "hagl_test_ratio"),
        f(U32, "rejected_inputs"),
    ],
};

/// `manual_control_setpoint`: the sticks of the last MANUAL_CONTROL, −1..1 (throttle too).
pub const MANUAL_CONTROL_SETPOINT: Format = Format {
    name: "manual_control_setpoint",
    fields: &[
        T,
        TS,
        f(Bool, "valid"),
        f(U8, "data_source"),
        f(F32, "roll"),
        f(F32, "pitch"),
        f(F32, "yaw"),
        f(F32, "throttle"),
    ],
};

/// `mission_result`.
pub const MISSION_RESULT: Format = Format {
    name: "mission_result",
    fields: &[
        T,
        f(I32, "seq_reached"),
        f(U16, "seq_current"),
        f(U16, "seq_total"),
        f(Bool, "valid"),
        f(Bool, "finished"),
    ],
};

/// `vehicle_command`: a command as received (COMMAND_LONG or COMMAND_INT).
pub const VEHICLE_COMMAND: Format = Format {
    name: "vehicle_command",
    fields: &[
        T,
        f(F32, "param1"),
        f(F32, "param2"),
        f(F32, "param3"),
        f(F32, "param4"),
        f(F64, "param5"),
        f(F64, "param6"),
        f(F32, "param7"),
        f(U32, "command"),
        f(U8, "target_system"),
        f(U8, "target_component"),
        f(U8, "source_system"),
        f(U8, "source_component"),
        f(Bool, "from_external"),
    ],
};

/// `vehicle_command_ack`: the answer to a command.
pub const VEHICLE_COMMAND_ACK: Format = Format {
    name: "vehicle_command_ack",
    fields: &[
        T,
        f(U32, "command"),
        f(U8, "result"),
        f(U8, "target_system"),
        f(U8, "target_component"),
        f(Bool, "from_external"),
    ],
};

/// Ours: the control law's adaptive state per channel (x, y, z, roll, pitch, yaw): the
/// APID's k̂p, k̂i, k̂d, r̂ and sliding variable s (Eq. 14-19), the SMC-STA's v; NaN where the
/// law has no such state.
pub const APID_GAINS: Format = Format {
    name: "apid_gains",
    fields: &[
        T,
        a(F32, 6, "kp"),
        a(F32, 6, "ki"),
        a(F32, 6, "kd"),
        a(F32, 6, "r_hat"),
        a(F32, 6, "s"),
        a(F32, 6, "sta_v"),
    ],
};

/// Ours: the simulator's truth of the step (HIL_STATE_QUATERNION), NED from where the
/// vehicle was at the first truth sample (the estimator's origin), and geodetic.
pub const SIM_TRUTH: Format = Format {
    name: "sim_truth",
    fields: &[
        T,
        f(F32, "x"),
        f(F32, "y"),
        f(F32, "z"),
        f(F32, "vx"),
        f(F32, "vy"),
        f(F32, "vz"),
        f(F32, "roll"),
        f(F32, "pitch"),
        f(F32, "yaw"),
        f(F64, "lat"),
        f(F64, "lon"),
        f(F32, "alt"),
    ],
};

/// Every topic, in message-id order (the id of a topic is its index).
pub const ALL: [&Format; 17] = [
    &VEHICLE_ATTITUDE,
    &VEHICLE_LOCAL_POSITION,
    &VEHICLE_GLOBAL_POSITION,
    &VEHICLE_STATUS,
    &VEHICLE_LAND_DETECTED,
    &SENSOR_COMBINED,
    &VEHICLE_ATTITUDE_SETPOINT,
    &VEHICLE_LOCAL_POSITION_SETPOINT,
    &ACTUATOR_MOTORS,
    &BATTERY_STATUS,
    &ESTIMATOR_STATUS,
    &MANUAL_CONTROL_SETPOINT,
    &MISSION_RESULT,
    &VEHICLE_COMMAND,
    &VEHICLE_COMMAND_ACK,
    &APID_GAINS,
    &SIM_TRUTH,
];

/// The message id of `format` (its index in [`ALL`]).
pub fn id_of(format: &Format) -> u16 {
    ALL.iter()
        .position(|f| f.name == format.name)
        .unwrap_or(usize::MAX) as u16
}

/// The simulator's truth of a step, NED from the estimator's origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthNed {
    /// Simulated time, µs.
    pub time_us: u64,
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// ZYX Euler angles, rad.
    pub euler_rad: [f64; 3],
    /// Latitude, longitude (deg) and altitude AMSL (m).
    pub geo: [f64; 3],
}

/// Mission progress for `mission_result`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MissionView {
    /// The current item.
    pub current: u16,
    /// Items in the mission.
    pub total: u16,
    /// Progress.
    pub state: MissionState,
    /// The last item reached (None: none yet).
    pub reached: Option<u16>,
}

/// What one step gives the topics.
#[derive(Debug, Clone, Copy)]
pub struct Step<'a> {
    /// The stack's output of the step.
    pub output: &'a StackOutput,
    /// The raw samples.
    pub readings: &'a Readings,
    /// The control law's states, x, y, z, roll, pitch, yaw.
    pub laws: &'a [LawState; 6],
    /// The simulator's truth of the step.
    pub truth: Option<TruthNed>,
    /// The local frame (home as origin) for geodetic positions.
    pub frame: &'a LocalFrame,
    /// Full collective thrust, N (thrust setpoints are U1 over it).
    pub full_thrust_n: f64,
    /// Our system id.
    pub system_id: u8,
}

impl Step<'_> {
    fn time_us(&self) -> u64 {
        self.output.status.time_us
    }
}

/// PX4's `nav_state` of a mode in a phase (vehicle_status.msg numbering).
pub fn nav_state(mode: Mode, phase: Phase) -> u8 {
    match (mode, phase) {
        (Mode::Offboard, _) => 14,
        (Mode::Mission, _) => 3,
        (Mode::Return, _) => 5,
        (Mode::Orbit, _) => 21,
        (Mode::Follow, _) => 19,
        (Mode::Position, _) => 2,
        (Mode::Altitude, _) => 1,
        (Mode::Stabilized, _) => 15,
        (_, Phase::Takeoff) | (Mode::Takeoff, _) => 17,
        (_, Phase::Landing) | (Mode::Land, _) => 18,
        _ => 4,
    }
}

/// `vehicle_attitude`.
pub fn vehicle_attitude(s: &Step) -> Sample {
    let e = s.output.status.estimate.state;
    let mut x = Sample::at(s.time_us());
    x.u64(s.time_us())
        .f32s(&quaternion(e.euler_rad))
        .f32s(&[0.0; 4])
        .u8(0);
    x
}

/// `vehicle_local_position`.
pub fn vehicle_local_position(s: &Step) -> Sample {
    let st = &s.output.status;
    let e = st.estimate;
    let v = e.status;
    let p = e.state.pos_ned_m;
    let vel = e.state.vel_ned_m_s;
    let origin = s.frame.origin();
    let [sn, se, sd] = e.pos_std_ned_m;
    let [svn, sve, svd] = e.vel_std_ned_m_s;
    let horizontal = v.initialised && v.horizontal_valid;
    let vertical = v.initialised && v.altitude_valid;
    let mut x = Sample::at(s.time_us());
    x.u64(s.time_us())
        .bool(horizontal)
        .bool(vertical)
        .bool(horizontal)
        .bool(vertical)
        .f32s(&p)
        .f32s(&vel)
        .f32(vel[2])
        .f32(e.state.euler_rad[2])
        .bool(horizontal && v.gps_active)
        .bool(vertical && v.baro_active)
        .u64(0)
        .f64(origin.lat_deg)
        .f64(origin.lon_deg)
        .f32(origin.alt_amsl_m)
        .f32(e.height_above_ground_m.unwrap_or(f64::NAN))
        .bool(e.height_above_ground_m.is_some())
        .f32(sn.hypot(se))
        .f32(sd)
        .f32(svn.hypot(sve))
        .f32(svd);
    x
}

/// `vehicle_global_position`.
pub fn vehicle_global_position(s: &Step) -> Sample {
    let e = s.output.status.estimate;
    let g = s.frame.to_geo(e.state.pos_ned_m);
    let [sn, se, sd] = e.pos_std_ned_m;
    let mut x = Sample::at(s.time_us());
    x.u64(s.time_us())
        .f64(g.lat_deg)
        .f64(g.lon_deg)
        .f32(g.alt_amsl_m)
        .f32(sn.hypot(se))
        .f32(sd)
        .bool(!e.status.gps_active);
    x
}

/// `vehicle_status` (PX4: arming_state 1 standby, 2 armed; vehicle_type 1 rotary wing;
/// system_type MAV_TYPE_QUADROTOR).
pub fn vehicle_status(s: &Step) -> Sample {
    let st = &s.output.status;
    let mut x = Sample::at(s.time_us());
    x.u8(if st.phase.is_armed() { 2 } else { 1 })
        .u8(nav_state(st.mode, st.phase))
        .u8(1)
        .bool(!st.failsafes.is_empty())
        .u8(2)
        .u8(s.system_id)
        .u8(1);
    x
}

/// `vehicle_land_detected`.
pub fn vehicle_land_detected(s: &Step) -> Sample {
    let phase = s.output.status.phase;
    let landed = !phase.is_flying();
    let mut x = Sample::at(s.time_us());
    x.bool(landed)
        .bool(landed)
        .bool(landed)
        .bool(phase == Phase::Landing);
    x
}

/// `sensor_combined` (None before the first IMU sample).
pub fn sensor_combined(s: &Step) -> Option<Sample> {
    let imu = s.readings.imu?;
    let mut x = Sample::at(imu.time_us);
    x.f32s(&imu.value.gyro_frd_rad_s)
        .u32(0)
        .i32(0)
        .f32s(&imu.value.accel_frd_m_s2)
        .u32(0);
    Some(x)
}

/// `vehicle_attitude_setpoint` (NaN on the ground, where no reference is flown).
pub fn vehicle_attitude_setpoint(s: &Step) -> Sample {
    let st = &s.output.status;
    let att = st.att_ref_rad.unwrap_or([f64::NAN; 3]);
    let thrust = if s.full_thrust_n > 0.0 {
        st.u[0] / s.full_thrust_n
    } else {
        f64::NAN
    };
    let mut x = Sample::at(s.time_us());
    x.f32s(&att)
        .f32s(&quaternion(att))
        .f32s(&[0.0, 0.0, -thrust]);
    x
}

/// `vehicle_local_position_setpoint` (NaN on the ground).
pub fn vehicle_local_position_setpoint(s: &Step) -> Sample {
    let r = s.output.status.reference;
    let nan3 = [f64::NAN; 3];
    let mut x = Sample::at(s.time_us());
    x.f32s(&r.map_or(nan3, |r| r.pos_ned_m))
        .f32s(&r.map_or(nan3, |r| r.vel_ned_m_s))
        .f32s(&r.map_or(nan3, |r| r.acc_ned_m_s2))
        .f32(r.map_or(f64::NAN, |r| r.yaw_rad))
        .f32(r.map_or(f64::NAN, |r| r.yaw_rate_rad_s));
    x
}

/// `actuator_motors`.
pub fn actuator_motors(s: &Step) -> Sample {
    let mut control = [f64::NAN; 12];
    control[..4].copy_from_slice(&s.output.motor_cmd);
    let mut x = Sample::at(s.time_us());
    x.u64(s.time_us()).u16(0).f32s(&control);
    x
}

/// `battery_status` (the Mambo's one-cell LiPo; warning 0 none).
pub fn battery_status(s: &Step) -> Sample {
    let b = s.output.status.battery;
    let mut x = Sample::at(s.time_us());
    x.bool(true)
        .f32(b.voltage_v)
        .f32(b.current_a)
        .f32(b.consumed_mah)
        .f32(b.remaining)
        .u8(1)
        .u8(0);
    x
}

/// `estimator_status`.
pub fn estimator_status(s: &Step) -> Sample {
    let e = s.output.status.estimate;
    let t = e.test_ratios;
    let r = |v: Option<f64>| v.unwrap_or(f64::NAN);
    let [sn, se, sd] = e.pos_std_ned_m;
    let mut x = Sample::at(s.time_us());
    x.u64(s.time_us())
        .f32(sn.hypot(se))
        .f32(sd)
        .f32(r(t.heading))
        .f32(r(t.gps_vel.or(t.flow)))
        .f32(r(t.gps_pos))
        .f32(r(t.baro))
        .f32(r(t.sonar))
        .u32(u32::try_from(e.status.rejected_inputs).unwrap_or(u32::MAX));
    x
}

/// `manual_control_setpoint` from sticks (−1..1; throttle −1..1, 0 the centre), data
/// source 2 (MAVLink instance 0) as PX4 numbers it.
pub fn manual_control_setpoint(
    time_us: u64,
    roll: f64,
    pitch: f64,
    yaw: f64,
    throttle: f64,
) -> Sample {
    let mut x = Sample::at(time_us);
    x.u64(time_us)
        .bool(true)
        .u8(2)
        .f32(roll)
        .f32(pitch)
        .f32(yaw)
        .f32(throttle);
    x
}

/// `mission_result`.
pub fn mission_result(time_us: u64, m: MissionView) -> Sample {
    let mut x = Sample::at(time_us);
    x.i32(m.reached.map_or(-1, i32::from))
        .u16(m.current)
        .u16(m.total)
        .bool(m.total > 0)
        .bool(m.state == MissionState::Complete);
    x
}

/// `vehicle_command`.
pub fn vehicle_command(time_us: u64, c: &CommandRecord) -> Sample {
    let p = c.params;
    let mut x = Sample::at(time_us);
    x.f32s(&p[..4])
        .f64(p[4])
        .f64(p[5])
        .f32(p[6])
        .u32(u32::from(c.command))
        .u8(c.target.0)
        .u8(c.target.1)
        .u8(c.source.0)
        .u8(c.source.1)
        .bool(true);
    x
}

/// `vehicle_command_ack`.
pub fn vehicle_command_ack(time_us: u64, command: u16, result: u8, target: (u8, u8)) -> Sample {
    let mut x = Sample::at(time_us);
    x.u32(u32::from(command))
        .u8(result)
        .u8(target.0)
        .u8(target.1)
        .bool(true);
    x
}

/// A received command, for `vehicle_command`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandRecord {
    /// MAV_CMD id.
    pub command: u16,
    /// param1..7 (COMMAND_INT's x and y as the integers they are).
    pub params: [f64; 7],
    /// Addressed to (system, component).
    pub target: (u8, u8),
    /// Sent by (system, component).
    pub source: (u8, u8),
}

/// `apid_gains`.
pub fn apid_gains(s: &Step) -> Sample {
    let mut cols = [[f64::NAN; 6]; 6];
    for (ch, law) in s.laws.iter().enumerate() {
        match *law {
            LawState::Apid { gains, r_hat, s } => {
                cols[0][ch] = gains.kp;
                cols[1][ch] = gains.ki;
                cols[2][ch] = gains.kd;
                cols[3][ch] = r_hat;
                cols[4][ch] = s;
            }
            LawState::Sta { v } => cols[5][ch] = v,
            LawState::Tanh => {}
        }
    }
    let mut x = Sample::at(s.time_us());
    for c in &cols {
        x.f32s(c);
    }
    x
}

/// `sim_truth` (None without a truth sample).
pub fn sim_truth(s: &Step) -> Option<Sample> {
    let t = s.truth?;
    let mut x = Sample::at(t.time_us);
    x.f32s(&t.pos_ned_m)
        .f32s(&t.vel_ned_m_s)
        .f32s(&t.euler_rad)
        .f64(t.geo[0])
        .f64(t.geo[1])
        .f32(t.geo[2]);
    Some(x)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::flight::guidance::geo::GeoPoint;
    use crate::flight::sensors::SensorFrame;
    use crate::flight::stack::{FlightStack, StackConfig};

    fn stepped() -> (FlightStack, StackOutput) {
        let config = StackConfig::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        )))
        .unwrap();
        let mut stack = FlightStack::new(config);
        let out = stack.step(&SensorFrame::default(), 5000);
        (stack, out)
    }

    #[test]
    fn every_sample_has_the_size_its_format_declares_and_the_ids_are_the_table_order() {
        let (stack, out) = stepped();
        let laws = stack.controller().law_states();
        let readings = stack.readings();
        let frame = LocalFrame::new(GeoPoint {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_amsl_m: 488.0,
        });
        let s = Step {
            output: &out,
            readings: &readings,
            laws: &laws,
            truth: Some(TruthNed {
                time_us: 5000,
                pos_ned_m: [0.0; 3],
                vel_ned_m_s: [0.0; 3],
                euler_rad: [0.0; 3],
                geo: [47.0, 8.0, 488.0],
            }),
            frame: &frame,
            full_thrust_n: 2.0,
            system_id: 1,
        };
        let cmd = CommandRecord {
            command: 400,
            params: [1.0; 7],
            target: (1, 1),
            source: (255, 190),
        };
        let mission = MissionView {
            current: 0,
            total: 3,
            state: MissionState::NotStarted,
            reached: None,
        };
        let samples: Vec<(&Format, Sample)> = vec![
            (&VEHICLE_ATTITUDE, vehicle_attitude(&s)),
            (&VEHICLE_LOCAL_POSITION, vehicle_local_position(&s)),
            (&VEHICLE_GLOBAL_POSITION, vehicle_global_position(&s)),
            (&VEHICLE_STATUS, vehicle_status(&s)),
            (&VEHICLE_LAND_DETECTED, vehicle_land_detected(&s)),
            (&SENSOR_COMBINED, sensor_combined(&s).unwrap()),
            (&VEHICLE_ATTITUDE_SETPOINT, vehicle_attitude_setpoint(&s)),
            (
                &VEHICLE_LOCAL_POSITION_SETPOINT,
                vehicle_local_position_setpoint(&s),
            ),
            (&ACTUATOR_MOTORS, actuator_motors(&s)),
            (&BATTERY_STATUS, battery_status(&s)),
            (&ESTIMATOR_STATUS, estimator_status(&s)),
            (
                &MANUAL_CONTROL_SETPOINT,
                manual_control_setpoint(1, 0.0, 0.0, 0.0, 0.0),
            ),
            (&MISSION_RESULT, mission_result(1, mission)),
            (&VEHICLE_COMMAND, vehicle_command(1, &cmd)),
            (
                &VEHICLE_COMMAND_ACK,
                vehicle_command_ack(1, 400, 0, (255, 190)),
            ),
            (&APID_GAINS, apid_gains(&s)),
            (&SIM_TRUTH, sim_truth(&s).unwrap()),
        ];
        assert_eq!(samples.len(), ALL.len());
        for (i, (fmt, sample)) in samples.iter().enumerate() {
            assert_eq!(sample.bytes().len(), fmt.size(), "{}", fmt.name);
            assert_eq!(id_of(fmt) as usize, i, "{}", fmt.name);
            assert_eq!(fmt.fields[0].name, "timestamp");
        }
    }

    #[test]
    fn the_quaternion_of_a_yaw_is_a_rotation_about_down_and_px4_nav_states_match_the_modes() {
        let q = quaternion([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let h = std::f64::consts::FRAC_1_SQRT_2;
        for (got, want) in q.iter().zip([h, 0.0, 0.0, h]) {
            assert!((got - want).abs() < 1e-12, "{q:?}");
        }
        assert_eq!(nav_state(Mode::Mission, Phase::Track), 3);
        assert_eq!(nav_state(Mode::Hold, Phase::Takeoff), 17);
        assert_eq!(nav_state(Mode::Hold, Phase::Landing), 18);
        assert_eq!(nav_state(Mode::Offboard, Phase::Track), 14);
        assert_eq!(nav_state(Mode::Hold, Phase::Hold), 4);
    }
}
