//! The edge of the simulator: PX4's simulator MAVLink API (`spec/simulator.md` §1).
//!
//! - This module: the pure encoder of one step's [`SensorOutput`] into MAVLink messages
//!   ([`sensor_messages`]) and the decoder of the autopilot's motor commands
//!   ([`actuator_commands`]). The in-process harness calls them too, so that in-process and
//!   two-process runs see the same f32-quantised values.
//! - [`server`]: the TCP server, lockstep loop and CSV log; [`pacer`]: wall-clock pacing;
//!   the truth log is written by the `row_file` crate, in whole rows at least every second.
//!
//! # Messages of one step, in order
//! 1. `HIL_GPS` (when a fix is due): lat/lon degE7, alt mm MSL, eph/epv cm (PX4 reads
//!    `eph·1e-2` as metres), vel/vn/ve/vd cm/s, cog cdeg (65535 below 0.1 m/s).
//! 2. `DISTANCE_SENSOR` (when due): cm, ultrasound, facing down (`PITCH_270`), id 0.
//! 3. `HIL_OPTICAL_FLOW` (when due): rad, µs, quality, distance m.
//! 4. `HIL_STATE_QUATERNION` (truth): q (w, x, y, z), body rates, degE7, mm, cm/s, mG.
//! 5. `HIL_SENSOR`, last: m/s², rad/s, gauss, hPa, m, °C; `fields_updated` = 0x3F (IMU)
//!    | 0x1C0 when the magnetometer was sampled | 0x1A00 when the barometer was
//!    (abs_pressure + pressure_alt + temperature: PX4 checks whole groups). Fields of a
//!    sensor not sampled this step are 0.
//!
//! Every `time_usec` is the simulated time of the step; `DISTANCE_SENSOR.time_boot_ms` is
//! the same time in ms.

pub use mav_frame::FrameEncoder;
use mavlink::dialects::common::{
    DISTANCE_SENSOR_DATA, HIL_ACTUATOR_CONTROLS_DATA, HIL_GPS_DATA, HIL_OPTICAL_FLOW_DATA,
    HIL_SENSOR_DATA, HIL_STATE_QUATERNION_DATA, HilSensorUpdatedFlags, MavDistanceSensor,
    MavMessage, MavSensorOrientation,
};

use crate::world::SensorOutput;

pub mod pacer;
pub mod server;

/// MAVLink system id the simulator sends with.
pub const SYSTEM_ID: u8 = 1;
/// MAVLink component id the simulator sends with (MAV_COMP_ID_USER27, an arbitrary choice).
pub const COMPONENT_ID: u8 = 51;

/// `fields_updated` bits of the accelerometer and gyro (always set).
pub const FIELDS_IMU: u32 = 0x3F;
/// `fields_updated` bits of the magnetometer (x, y, z).
pub const FIELDS_MAG: u32 = 0x1C0;
/// `fields_updated` bits of the barometer (abs_pressure, pressure_alt, temperature).
pub const FIELDS_BARO: u32 = 0x1A00;

/// Standard gravity for the milli-g fields, m/s².
const G0_M_S2: f64 = 9.80665;

/// Round to the nearest i16, saturating (NaN → 0).
fn to_i16(x: f64) -> i16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// Round to the nearest u16, saturating (NaN → 0).
fn to_u16(x: f64) -> u16 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(0.0, f64::from(u16::MAX)) as u16
    }
}

/// Round to the nearest i32, saturating (NaN → 0).
fn to_i32(x: f64) -> i32 {
    if x.is_nan() {
        0
    } else {
        x.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}

/// Degrees to degE7.
fn deg_e7(deg: f64) -> i32 {
    to_i32(deg * 1e7)
}

/// Course over ground of a NED velocity, cdeg in [0, 36000), or 65535 below 0.1 m/s.
fn cog_cdeg(vel_ned_m_s: [f64; 3]) -> u16 {
    let speed = vel_ned_m_s[0].hypot(vel_ned_m_s[1]);
    if speed.is_nan() || speed < 0.1 {
        return u16::MAX;
    }
    let deg = vel_ned_m_s[1]
        .atan2(vel_ned_m_s[0])
        .to_degrees()
        .rem_euclid(360.0);
    let cdeg = to_u16(deg * 100.0);
    if cdeg >= 36000 { 0 } else { cdeg }
}

/// The `fields_updated` mask of a step's `HIL_SENSOR`.
pub fn fields_updated(out: &SensorOutput) -> u32 {
    let mut mask = FIELDS_IMU;
    if out.mag_frd_gauss.is_some() {
        mask |= FIELDS_MAG;
    }
    if out.baro.is_some() {
        mask |= FIELDS_BARO;
    }
    mask
}

/// The MAVLink messages of one step, in wire order: `HIL_GPS`, `DISTANCE_SENSOR`,
/// `HIL_OPTICAL_FLOW` (each when due), `HIL_STATE_QUATERNION`, and `HIL_SENSOR` last.
pub fn sensor_messages(out: &SensorOutput) -> Vec<MavMessage> {
    let t = out.time_us;
    let mut msgs = Vec::with_capacity(5);
    if let Some(g) = &out.gps {
        let [vn, ve, vd] = g.vel_ned_m_s;
        msgs.push(MavMessage::HIL_GPS(HIL_GPS_DATA {
            time_usec: t,
            lat: deg_e7(g.lat_deg),
            lon: deg_e7(g.lon_deg),
            alt: to_i32(g.alt_amsl_m * 1000.0),
            eph: to_u16(g.eph_m * 100.0),
            epv: to_u16(g.epv_m * 100.0),
            vel: to_u16(vn.hypot(ve) * 100.0),
            vn: to_i16(vn * 100.0),
            ve: to_i16(ve * 100.0),
            vd: to_i16(vd * 100.0),
            cog: cog_cdeg(g.vel_ned_m_s),
            fix_type: g.fix_type,
            satellites_visible: g.satellites,
            id: 0,
            yaw: 0,
        }));
    }
    if let Some(r) = &out.range {
        msgs.push(MavMessage::DISTANCE_SENSOR(DISTANCE_SENSOR_DATA {
            time_boot_ms: (t / 1000) as u32,
            min_distance: to_u16(r.min_distance_m * 100.0),
            max_distance: to_u16(r.max_distance_m * 100.0),
            current_distance: to_u16(r.distance_m * 100.0),
            mavtype: MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND,
            id: 0,
            orientation: MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270,
            covariance: 0,
            horizontal_fov: 0.0,
            vertical_fov: 0.0,
            quaternion: [0.0; 4],
            signal_quality: 0,
        }));
    }
    if let Some(f) = &out.flow {
        msgs.push(MavMessage::HIL_OPTICAL_FLOW(HIL_OPTICAL_FLOW_DATA {
            time_usec: t,
            integration_time_us: (f.integration_time_s * 1e6).round().clamp(0.0, 4e9) as u32,
            integrated_x: f.integrated_xy_rad[0] as f32,
            integrated_y: f.integrated_xy_rad[1] as f32,
            integrated_xgyro: f.integrated_gyro_xy_rad[0] as f32,
            integrated_ygyro: f.integrated_gyro_xy_rad[1] as f32,
            integrated_zgyro: 0.0,
            time_delta_distance_us: 0,
            distance: f.distance_m as f32,
            temperature: 0,
            sensor_id: 0,
            quality: f.quality,
        }));
    }
    let tr = &out.truth;
    let [vn, ve, vd] = tr.vel_ned_m_s;
    let air = [0, 1, 2].map(|i| tr.vel_ned_m_s[i] - tr.wind_ned_m_s[i]);
    let airspeed_cm_s =
        to_u16((air[0] * air[0] + air[1] * air[1] + air[2] * air[2]).sqrt() * 100.0);
    let mg = tr
        .specific_force_frd_m_s2
        .map(|a| to_i16(a / G0_M_S2 * 1000.0));
    msgs.push(MavMessage::HIL_STATE_QUATERNION(
        HIL_STATE_QUATERNION_DATA {
            time_usec: t,
            attitude_quaternion: tr.att_body_to_ned_wxyz.map(|q| q as f32),
            rollspeed: tr.rate_frd_rad_s[0] as f32,
            pitchspeed: tr.rate_frd_rad_s[1] as f32,
            yawspeed: tr.rate_frd_rad_s[2] as f32,
            lat: deg_e7(tr.lat_deg),
            lon: deg_e7(tr.lon_deg),
            alt: to_i32(tr.alt_amsl_m * 1000.0),
            vx: to_i16(vn * 100.0),
            vy: to_i16(ve * 100.0),
            vz: to_i16(vd * 100.0),
            ind_airspeed: airspeed_cm_s,
            true_airspeed: airspeed_cm_s,
            xacc: mg[0],
            yacc: mg[1],
            zacc: mg[2],
        },
    ));
    let [xacc, yacc, zacc] = out.imu.accel_frd_m_s2.map(|a| a as f32);
    let [xgyro, ygyro, zgyro] = out.imu.gyro_frd_rad_s.map(|w| w as f32);
    let [xmag, ymag, zmag] = out.mag_frd_gauss.unwrap_or([0.0; 3]).map(|b| b as f32);
    let (abs_pressure, pressure_alt, temperature) = out.baro.map_or((0.0, 0.0, 0.0), |b| {
        (
            (b.pressure_pa / 100.0) as f32,
            b.pressure_alt_m as f32,
            b.temperature_c as f32,
        )
    });
    msgs.push(MavMessage::HIL_SENSOR(HIL_SENSOR_DATA {
        time_usec: t,
        xacc,
        yacc,
        zacc,
        xgyro,
        ygyro,
        zgyro,
        xmag,
        ymag,
        zmag,
        abs_pressure,
        diff_pressure: 0.0,
        pressure_alt,
        temperature,
        fields_updated: HilSensorUpdatedFlags::from_bits_retain(fields_updated(out)),
        id: 0,
    }));
    msgs
}

/// The four motor commands of a `HIL_ACTUATOR_CONTROLS`: `controls[0..4]` as f64, clamped
/// to [0, 1], NaN → 0.
pub fn actuator_commands(msg: &HIL_ACTUATOR_CONTROLS_DATA) -> [f64; 4] {
    let mut out = [0.0; 4];
    for (o, c) in out.iter_mut().zip(msg.controls) {
        let c = f64::from(c);
        *o = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    }
    out
}

/// The simulator's frame encoder: frames from [`SYSTEM_ID`]/[`COMPONENT_ID`], from
/// sequence 0.
pub fn frame_encoder() -> FrameEncoder {
    FrameEncoder::new(SYSTEM_ID, COMPONENT_ID)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
mod tests {
    use super::*;
    use crate::sensors::{BaroReading, FlowReading, GpsReading, ImuReading, RangeReading};
    use crate::world::TruthReading;
    use mavlink::MavlinkReader;

    fn full_output() -> SensorOutput {
        SensorOutput {
            time_us: 1_234_565_000,
            imu: ImuReading {
                accel_frd_m_s2: [0.1, -0.2, -9.81],
                gyro_frd_rad_s: [0.01, -0.02, 0.03],
            },
            mag_frd_gauss: Some([0.21, -0.01, 0.43]),
            baro: Some(BaroReading {
                pressure_pa: 101_288.385,
                pressure_alt_m: 488.967,
                temperature_c: 15.0,
            }),
            range: Some(RangeReading {
                distance_m: 1.034,
                min_distance_m: 0.02,
                max_distance_m: 4.0,
            }),
            flow: Some(FlowReading {
                integrated_xy_rad: [0.004, -0.04],
                integrated_gyro_xy_rad: [0.003, 0.0005],
                integration_time_s: 0.04,
                quality: 255,
                distance_m: 1.03,
            }),
            gps: Some(GpsReading {
                fix_type: 3,
                lat_deg: 47.397_751_2,
                lon_deg: 8.545_594_9,
                alt_amsl_m: 489.02,
                vel_ned_m_s: [0.0, -1.0, 0.25],
                eph_m: 0.3,
                epv_m: 0.5,
                satellites: 10,
            }),
            truth: TruthReading {
                pos_ned_m: [1.0, 0.07, -1.0],
                vel_ned_m_s: [0.5, -0.25, 0.1],
                att_body_to_ned_wxyz: [0.9998, 0.01, -0.02, 0.0],
                rate_frd_rad_s: [0.1, 0.2, -0.3],
                specific_force_frd_m_s2: [0.0, 0.0, -9.80665],
                wind_ned_m_s: [0.5, 0.0, 0.0],
                lat_deg: 47.397_751_2,
                lon_deg: 8.545_594_9,
                alt_amsl_m: 489.0,
                on_ground: false,
            },
        }
    }

    /// Encode, send through a byte stream and decode again.
    fn round_trip(out: &SensorOutput) -> Vec<MavMessage> {
        let mut buf = Vec::new();
        let mut enc = frame_encoder();
        enc.sequence = 250;
        enc.encode_all_into(&sensor_messages(out), &mut buf);
        assert_eq!(
            enc.sequence,
            250u8.wrapping_add(sensor_messages(out).len() as u8)
        );
        let mut reader = MavlinkReader::new(buf.as_slice());
        let mut msgs = Vec::new();
        while let Ok((h, m)) = reader.read_any_message::<MavMessage>() {
            assert_eq!(
                (h.system_id, h.component_id),
                (u32::from(SYSTEM_ID), COMPONENT_ID)
            );
            msgs.push(m);
        }
        msgs
    }

    #[test]
    fn messages_come_in_order_with_hil_sensor_last() {
        let msgs = round_trip(&full_output());
        let names: Vec<&str> = msgs
            .iter()
            .map(|m| match m {
                MavMessage::HIL_GPS(_) => "gps",
                MavMessage::DISTANCE_SENSOR(_) => "range",
                MavMessage::HIL_OPTICAL_FLOW(_) => "flow",
                MavMessage::HIL_STATE_QUATERNION(_) => "truth",
                MavMessage::HIL_SENSOR(_) => "sensor",
                _ => "other",
            })
            .collect();
        assert_eq!(names, ["gps", "range", "flow", "truth", "sensor"]);
        let imu_only = SensorOutput {
            mag_frd_gauss: None,
            baro: None,
            range: None,
            flow: None,
            gps: None,
            ..full_output()
        };
        assert_eq!(round_trip(&imu_only).len(), 2);
    }

    #[test]
    fn hil_sensor_carries_si_units_hpa_and_group_masks() {
        let out = full_output();
        let msgs = round_trip(&out);
        let MavMessage::HIL_SENSOR(s) = msgs.last().unwrap() else {
            panic!("last is not HIL_SENSOR");
        };
        assert_eq!(s.time_usec, 1_234_565_000);
        assert_eq!((s.xacc, s.yacc, s.zacc), (0.1, -0.2, -9.81));
        assert_eq!((s.xgyro, s.ygyro, s.zgyro), (0.01, -0.02, 0.03));
        assert_eq!((s.xmag, s.ymag, s.zmag), (0.21, -0.01, 0.43));
        assert_eq!(s.abs_pressure, 1012.88385_f32);
        assert_eq!(s.pressure_alt, 488.967_f32);
        assert_eq!(s.temperature, 15.0);
        assert_eq!(s.fields_updated.bits(), 0x1BFF);
        assert_eq!(s.id, 0);

        let no_mag = SensorOutput {
            mag_frd_gauss: None,
            ..out
        };
        let MavMessage::HIL_SENSOR(s) = round_trip(&no_mag).pop().unwrap() else {
            panic!()
        };
        assert_eq!(s.fields_updated.bits(), 0x3F | 0x1A00);
        assert_eq!((s.xmag, s.ymag, s.zmag), (0.0, 0.0, 0.0));

        let imu_only = SensorOutput {
            mag_frd_gauss: None,
            baro: None,
            ..out
        };
        let MavMessage::HIL_SENSOR(s) = round_trip(&imu_only).pop().unwrap() else {
            panic!()
        };
        assert_eq!(s.fields_updated.bits(), 0x3F);
        assert_eq!(s.abs_pressure, 0.0);

        let no_baro = SensorOutput { baro: None, ..out };
        let MavMessage::HIL_SENSOR(s) = round_trip(&no_baro).pop().unwrap() else {
            panic!()
        };
        assert_eq!(s.fields_updated.bits(), 0x1FF);
    }

    #[test]
    fn hil_gps_uses_dege7_mm_and_centimetres() {
        let MavMessage::HIL_GPS(g) = round_trip(&full_output()).remove(0) else {
            panic!("first is not HIL_GPS")
        };
        assert_eq!(g.time_usec, 1_234_565_000);
        assert_eq!((g.lat, g.lon), (473_977_512, 85_455_949));
        assert_eq!(g.alt, 489_020);
        assert_eq!((g.eph, g.epv), (30, 50));
        assert_eq!((g.vn, g.ve, g.vd, g.vel), (0, -100, 25, 100));
        assert_eq!(g.cog, 27000); // moving west
        assert_eq!((g.fix_type, g.satellites_visible), (3, 10));
        let mut slow = full_output();
        slow.gps.as_mut().unwrap().vel_ned_m_s = [0.05, 0.05, 0.0];
        let MavMessage::HIL_GPS(g) = round_trip(&slow).remove(0) else {
            panic!()
        };
        assert_eq!(g.cog, 65535);
    }

    #[test]
    fn distance_sensor_is_a_downward_ultrasound_in_centimetres() {
        let MavMessage::DISTANCE_SENSOR(d) = round_trip(&full_output()).remove(1) else {
            panic!("second is not DISTANCE_SENSOR")
        };
        assert_eq!(d.time_boot_ms, 1_234_565);
        assert_eq!(
            (d.current_distance, d.min_distance, d.max_distance),
            (103, 2, 400)
        );
        assert_eq!(d.mavtype, MavDistanceSensor::MAV_DISTANCE_SENSOR_ULTRASOUND);
        assert_eq!(
            d.orientation,
            MavSensorOrientation::MAV_SENSOR_ROTATION_PITCH_270
        );
        assert_eq!(d.id, 0);
    }

    #[test]
    fn optical_flow_keeps_radians_and_microseconds() {
        let MavMessage::HIL_OPTICAL_FLOW(f) = round_trip(&full_output()).remove(2) else {
            panic!("third is not HIL_OPTICAL_FLOW")
        };
        assert_eq!(f.time_usec, 1_234_565_000);
        assert_eq!(f.integration_time_us, 40_000);
        assert_eq!((f.integrated_x, f.integrated_y), (0.004, -0.04));
        assert_eq!((f.integrated_xgyro, f.integrated_ygyro), (0.003, 0.0005));
        assert_eq!(f.integrated_zgyro, 0.0);
        assert_eq!(
            (f.quality, f.distance, f.time_delta_distance_us),
            (255, 1.03, 0)
        );
        assert_eq!(f.temperature, 0);
    }

    #[test]
    fn truth_uses_wxyz_quaternion_cm_s_and_milli_g() {
        let MavMessage::HIL_STATE_QUATERNION(q) = round_trip(&full_output()).remove(3) else {
            panic!("fourth is not HIL_STATE_QUATERNION")
        };
        assert_eq!(q.attitude_quaternion, [0.9998, 0.01, -0.02, 0.0]);
        assert_eq!((q.rollspeed, q.pitchspeed, q.yawspeed), (0.1, 0.2, -0.3));
        assert_eq!((q.lat, q.lon, q.alt), (473_977_512, 85_455_949, 489_000));
        assert_eq!((q.vx, q.vy, q.vz), (50, -25, 10));
        assert_eq!((q.xacc, q.yacc, q.zacc), (0, 0, -1000));
        // Air-relative speed: |(0, −0.25, 0.1)| = 0.269 m/s.
        assert_eq!(q.true_airspeed, 27);
    }

    #[test]
    fn actuator_commands_clamp_to_unit_range_and_map_nan_to_zero() {
        let mut controls = [0.0f32; 16];
        controls[..5].copy_from_slice(&[0.5, 1.5, -0.2, f32::NAN, 0.9]);
        let d = HIL_ACTUATOR_CONTROLS_DATA {
            controls,
            ..Default::default()
        };
        assert_eq!(actuator_commands(&d), [0.5, 1.0, 0.0, 0.0]);
        controls[0] = 0.473;
        let d = HIL_ACTUATOR_CONTROLS_DATA {
            controls,
            ..Default::default()
        };
        assert_eq!(actuator_commands(&d)[0], f64::from(0.473f32));
    }

    #[test]
    fn encoding_is_deterministic() {
        let a = sensor_messages(&full_output());
        let b = sensor_messages(&full_output());
        assert_eq!(a, b);
    }
}
