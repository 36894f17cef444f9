//! The simulator link: PX4's simulator MAVLink API seen from the autopilot
//! (`spec/simulator.md` §1). The simulator is a TCP server (default 127.0.0.1:4560 + instance);
//! the autopilot connects, sends a HEARTBEAT, and then, in lockstep, answers every
//! `HIL_SENSOR` with one `HIL_ACTUATOR_CONTROLS`.
//!
//! The pure half ([`FrameAssembler`], [`actuator_message`]) turns MAVLink into the flight
//! stack's typed [`SensorFrame`] and back; the in-process harness uses it too, so both see
//! the same f32-quantised values. Per step the simulator sends `HIL_GPS`, `DISTANCE_SENSOR`,
//! `HIL_OPTICAL_FLOW` and `HIL_STATE_QUATERNION` when due and the `HIL_SENSOR` last; the
//! `HIL_SENSOR` closes the frame.
//!
//! Truth (`HIL_STATE_QUATERNION`) is decoded into [`Truth`] for logs only: it never enters
//! the flight stack.

use mavlink::dialects::common::{
    DISTANCE_SENSOR_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_GPS_DATA, HIL_OPTICAL_FLOW_DATA,
    HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, HilActuatorControlsFlags, HilSensorUpdatedFlags,
    MavMessage, MavModeFlag,
};
use nalgebra::{Quaternion, UnitQuaternion};

use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::sensors::{
    BaroSample, FlowSample, GpsSample, ImuSample, RangeSample, SensorFrame,
};

/// Ground truth from `HIL_STATE_QUATERNION`, for logging and evaluation only.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Simulated time, µs.
    pub time_us: u64,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_amsl_m: f64,
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// ZYX Euler angles [roll, pitch, yaw], rad.
    pub euler_rad: [f64; 3],
}

impl Truth {
    /// Geodetic position.
    pub fn geo(&self) -> GeoPoint {
        GeoPoint {
            lat_deg: self.lat_deg,
            lon_deg: self.lon_deg,
            alt_amsl_m: self.alt_amsl_m,
        }
    }

    /// Position NED, m, relative to `origin` (the projection of [`LocalFrame`]).
    pub fn pos_ned_from(&self, origin: &Truth) -> [f64; 3] {
        LocalFrame::new(origin.geo()).to_ned(self.geo())
    }
}

/// Collects the messages of one lockstep step into a [`SensorFrame`].
#[derive(Debug, Clone, Default)]
pub struct FrameAssembler {
    pending: SensorFrame,
    truth: Option<Truth>,
}

/// What one message meant to the assembler.
// A frame comes out once per step and is consumed at once: no reason to box it.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Assembled {
    /// A `HIL_SENSOR` closed the frame: step the stack on it.
    Frame(SensorFrame),
    /// Part of the next frame (or truth) was stored.
    Stored,
    /// Not a simulator-API message.
    Other,
}

impl FrameAssembler {
    /// An empty assembler.
    pub fn new() -> Self {
        Self::default()
    }

    /// The latest truth received (for logs).
    pub fn truth(&self) -> Option<Truth> {
        self.truth
    }

    /// Take one message from the simulator.
    pub fn push(&mut self, msg: &MavMessage) -> Assembled {
        match msg {
            MavMessage::HIL_SENSOR(d) => {
                let mut frame = std::mem::take(&mut self.pending);
                decode_hil_sensor(d, &mut frame);
                Assembled::Frame(frame)
            }
            MavMessage::HIL_GPS(d) => {
                self.pending.gps = Some(decode_gps(d));
                Assembled::Stored
            }
            MavMessage::DISTANCE_SENSOR(d) => {
                self.pending.range = Some(decode_range(d));
                Assembled::Stored
            }
            MavMessage::HIL_OPTICAL_FLOW(d) => {
                self.pending.flow = Some(decode_flow(d));
                Assembled::Stored
            }
            MavMessage::HIL_STATE_QUATERNION(d) => {
                self.truth = Some(decode_truth(d));
                Assembled::Stored
            }
            _ => Assembled::Other,
        }
    }
}

fn finite3(v: [f32; 3]) -> Option<[f64; 3]> {
    let out = v.map(f64::from);
    out.iter().all(|x| x.is_finite()).then_some(out)
}

/// The IMU, and the magnetometer and barometer when their whole group is flagged as updated
/// (PX4 checks groups: mag = bits 6–8, baro = abs_pressure + pressure_alt + temperature).
fn decode_hil_sensor(d: &HIL_SENSOR_DATA, frame: &mut SensorFrame) {
    let f = d.fields_updated;
    frame.time_us = d.time_usec;
    frame.imu = ImuSample {
        accel_frd_m_s2: [d.xacc, d.yacc, d.zacc].map(f64::from),
        gyro_frd_rad_s: [d.xgyro, d.ygyro, d.zgyro].map(f64::from),
    };
    let mag = HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_XMAG
        | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_YMAG
        | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_ZMAG;
    frame.mag_frd_gauss = if f.contains(mag) {
        finite3([d.xmag, d.ymag, d.zmag])
    } else {
        None
    };
    let baro = HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_ABS_PRESSURE
        | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_PRESSURE_ALT
        | HilSensorUpdatedFlags::HIL_SENSOR_UPDATED_TEMPERATURE;
    frame.baro = (f.contains(baro) && d.abs_pressure.is_finite()).then(|| BaroSample {
        pressure_pa: f64::from(d.abs_pressure) * 100.0,
        pressure_alt_m: f64::from(d.pressure_alt),
        temperature_c: f64::from(d.temperature),
    });
}

fn decode_gps(d: &HIL_GPS_DATA) -> GpsSample {
    GpsSample {
        fix_type: d.fix_type,
        lat_deg: f64::from(d.lat) * 1e-7,
        lon_deg: f64::from(d.lon) * 1e-7,
        alt_amsl_m: f64::from(d.alt) * 1e-3,
        vel_ned_m_s: [d.vn, d.ve, d.vd].map(|v| f64::from(v) * 0.01),
        // PX4 reads eph/epv as cm of accuracy (spec/simulator.md §1.1).
        eph_m: f64::from(d.eph) * 0.01,
        epv_m: f64::from(d.epv) * 0.01,
        satellites: d.satellites_visible,
    }
}

fn decode_range(d: &DISTANCE_SENSOR_DATA) -> RangeSample {
    RangeSample {
        distance_m: f64::from(d.current_distance) * 0.01,
        min_distance_m: f64::from(d.min_distance) * 0.01,
        max_distance_m: f64::from(d.max_distance) * 0.01,
    }
}

fn decode_flow(d: &HIL_OPTICAL_FLOW_DATA) -> FlowSample {
    FlowSample {
        integrated_xy_rad: [d.integrated_x, d.integrated_y].map(f64::from),
        integrated_gyro_xy_rad: [d.integrated_xgyro, d.integrated_ygyro].map(f64::from),
        integration_time_s: f64::from(d.integration_time_us) * 1e-6,
        quality: d.quality,
        distance_m: f64::from(d.distance),
    }
}

fn decode_truth(d: &HIL_STATE_QUATERNION_DATA) -> Truth {
    let [w, x, y, z] = d.attitude_quaternion.map(f64::from);
    let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    let m = q.to_rotation_matrix().into_inner();
    Truth {
        time_us: d.time_usec,
        lat_deg: f64::from(d.lat) * 1e-7,
        lon_deg: f64::from(d.lon) * 1e-7,
        alt_amsl_m: f64::from(d.alt) * 1e-3,
        vel_ned_m_s: [d.vx, d.vy, d.vz].map(|v| f64::from(v) * 0.01),
        euler_rad: [
            m[(2, 1)].atan2(m[(2, 2)]),
            (-m[(2, 0)]).clamp(-1.0, 1.0).asin(),
            m[(1, 0)].atan2(m[(0, 0)]),
        ],
    }
}

/// The `HIL_ACTUATOR_CONTROLS` answering the frame of `time_us`: motor commands 0..1 in
/// `controls[0..4]`, the armed flag in `mode`, and the lockstep flag set.
pub fn actuator_message(time_us: u64, motor_cmd: [f64; 4], armed: bool) -> MavMessage {
    let mut controls = [0.0f32; 16];
    for (c, m) in controls.iter_mut().zip(motor_cmd) {
        *c = if m.is_finite() {
            m.clamp(0.0, 1.0) as f32
        } else {
            0.0
        };
    }
    let mut mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec: time_us,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
        controls,
        mode,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hil_sensor_closes_a_frame_with_the_parts_that_came_before_it() {
        let mut a = FrameAssembler::new();
        let range = MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
            current_distance: 103,
            min_distance: 2,
            max_distance: 400,
            ..Default::default()
        });
        assert_eq!(a.push(&range), Assembled::Stored);
        let sensor = HIL_SENSOR_DATA {
            time_usec: 5000,
            zacc: -9.81,
            xgyro: 0.01,
            abs_pressure: 1013.0,
            pressure_alt: 488.0,
            temperature: 15.0,
            xmag: 0.21,
            zmag: 0.43,
            fields_updated: HilSensorUpdatedFlags::from_bits_retain(0x1BFF),
            ..Default::default()
        };
        let Assembled::Frame(f) = a.push(&MavMessage::HIL_SENSOR(sensor.clone())) else {
            panic!("no frame");
        };
        assert_eq!(f.time_us, 5000);
        assert_eq!(f.imu.accel_frd_m_s2[2], f64::from(-9.81f32));
        assert!((f.range.unwrap().distance_m - 1.03).abs() < 1e-12);
        assert!((f.baro.unwrap().pressure_pa - 101_300.0).abs() < 0.01);
        assert!(f.mag_frd_gauss.is_some());
        // The next frame starts empty, and an IMU-only mask carries no mag or baro.
        let imu_only = HIL_SENSOR_DATA {
            fields_updated: HilSensorUpdatedFlags::from_bits_retain(0x3F),
            ..sensor
        };
        let Assembled::Frame(g) = a.push(&MavMessage::HIL_SENSOR(imu_only)) else {
            panic!("no frame");
        };
        assert!(g.range.is_none() && g.baro.is_none() && g.mag_frd_gauss.is_none());
    }

    #[test]
    fn partial_baro_group_is_ignored_as_px4_does() {
        let mut a = FrameAssembler::new();
        let d = HIL_SENSOR_DATA {
            abs_pressure: 1013.0,
            fields_updated: HilSensorUpdatedFlags::from_bits_retain(0x3F | 0x200),
            ..Default::default()
        };
        let Assembled::Frame(f) = a.push(&MavMessage::HIL_SENSOR(d)) else {
            panic!("no frame");
        };
        assert!(f.baro.is_none());
    }

    #[test]
    fn actuator_message_clamps_and_flags_armed_and_lockstep() {
        let MavMessage::HIL_ACTUATOR_CONTROLS(d) =
            actuator_message(10_000, [0.5, 1.5, -0.1, f64::NAN], true)
        else {
            panic!("wrong message");
        };
        assert_eq!(&d.controls[..4], &[0.5, 1.0, 0.0, 0.0]);
        assert!(d.mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));
        assert_eq!(d.flags.bits(), 1);
    }

    #[test]
    fn truth_positions_are_metres_north_east_down_from_the_origin() {
        let o = Truth {
            lat_deg: 47.0,
            lon_deg: 8.0,
            alt_amsl_m: 488.0,
            ..Truth::default()
        };
        let p = Truth {
            lat_deg: 47.0 + 1.0 / 111_194.9,
            lon_deg: 8.0,
            alt_amsl_m: 489.0,
            ..o
        };
        let ned = p.pos_ned_from(&o);
        assert!((ned[0] - 1.0).abs() < 1e-3 && ned[1].abs() < 1e-9);
        assert!((ned[2] + 1.0).abs() < 1e-9);
    }
}
