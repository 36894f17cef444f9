//! Telemetry of the raw sensor samples and the motor outputs, from the flight stack's
//! [`Readings`](crate::flight::readings::Readings) (what the estimator received, after
//! failure injection): GPS_RAW_INT, HIGHRES_IMU, SCALED_IMU, VIBRATION, SERVO_OUTPUT_RAW and
//! ACTUATOR_OUTPUT_STATUS. Body axes are FRD; times are simulated µs since the start.

use mavlink::dialects::common::{
    ACTUATOR_OUTPUT_STATUS_DATA, GPS_RAW_INT_DATA, GpsFixType, HIGHRES_IMU_DATA,
    HighresImuUpdatedFlags as Updated, MavMessage, SCALED_IMU_DATA, SERVO_OUTPUT_RAW_DATA,
    VIBRATION_DATA,
};

use super::{Snapshot, deg_e7, mm};

/// A GNSS receiver that sent no fix for this long of simulated time is absent, µs
/// (ten periods of the simulated 10 Hz receiver).
pub const GPS_LOST_AFTER_US: u64 = 1_000_000;

/// Standard gravity, m/s² (SCALED_IMU's milli-g).
const G0_M_S2: f64 = 9.80665;

/// PWM of a stopped motor and of full thrust, µs (SERVO_OUTPUT_RAW).
const PWM_RANGE_US: (f64, f64) = (1000.0, 2000.0);

/// A non-negative value scaled into a u16 field whose `u16::MAX` means unknown.
fn u16_field(v: f64) -> u16 {
    v.round().clamp(0.0, f64::from(u16::MAX - 1)) as u16
}

/// A non-negative value scaled into a u32 field.
fn u32_field(v: f64) -> u32 {
    v.round().clamp(0.0, f64::from(u32::MAX)) as u32
}

/// A value scaled into an i16 field (SCALED_IMU), saturated.
fn i16_field(v: f64) -> i16 {
    v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The simulated time of the last step, µs (0 before the first).
fn now_us(s: &Snapshot) -> u64 {
    s.status.map_or(0, |st| st.time_us)
}

/// GPS_RAW_INT from the last fix the stack received. No fix within [`GPS_LOST_AFTER_US`]
/// (the receiver is off, failed or absent) is `GPS_FIX_TYPE_NO_GPS`, no satellites and
/// every accuracy unknown. With a fix: its fix type (a receiver's 0 or 1 is NO_FIX, 2 2-D,
/// 3 and above 3-D), position (altitude AMSL), ground speed and course, the satellites it
/// used; `eph`/`epv` are the simulator's accuracies in cm, the value PX4 SITL reports in
/// these HDOP×100 fields, and `h_acc`/`v_acc` the same in mm. Speed, heading and ellipsoid
/// altitude accuracies are unknown (0), and there is no GNSS yaw (0).
pub fn gps_raw_int(s: &Snapshot) -> MavMessage {
    let now = now_us(s);
    let fix = s
        .readings
        .gps
        .filter(|g| now.saturating_sub(g.time_us) <= GPS_LOST_AFTER_US);
    let Some(fix) = fix else {
        return MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
            time_usec: now,
            fix_type: GpsFixType::GPS_FIX_TYPE_NO_GPS,
            eph: u16::MAX,
            epv: u16::MAX,
            vel: u16::MAX,
            cog: u16::MAX,
            satellites_visible: 0,
            ..GPS_RAW_INT_DATA::default()
        });
    };
    let g = fix.value;
    let fix_type = match g.fix_type {
        0 | 1 => GpsFixType::GPS_FIX_TYPE_NO_FIX,
        2 => GpsFixType::GPS_FIX_TYPE_2D_FIX,
        _ => GpsFixType::GPS_FIX_TYPE_3D_FIX,
    };
    let [vn, ve, _] = g.vel_ned_m_s;
    let speed_m_s = vn.hypot(ve);
    // Below 0.1 m/s the course is the receiver's noise: unknown.
    let cog = if speed_m_s >= 0.1 {
        u16_field(ve.atan2(vn).to_degrees().rem_euclid(360.0) * 100.0) % 36000
    } else {
        u16::MAX
    };
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: fix.time_us,
        lat: deg_e7(g.lat_deg),
        lon: deg_e7(g.lon_deg),
        alt: mm(g.alt_amsl_m),
        eph: u16_field(g.eph_m * 100.0),
        epv: u16_field(g.epv_m * 100.0),
        vel: u16_field(speed_m_s * 100.0),
        cog,
        fix_type,
        satellites_visible: g.satellites,
        alt_ellipsoid: 0,
        h_acc: u32_field(g.eph_m * 1000.0),
        v_acc: u32_field(g.epv_m * 1000.0),
        vel_acc: 0,
        hdg_acc: 0,
        yaw: 0,
    })
}

/// HIGHRES_IMU from the last step's IMU sample (m/s², rad/s, FRD), the last magnetometer
/// sample (gauss) and the last barometer sample (absolute pressure hPa, pressure altitude m
/// AMSL, temperature °C). There is no airspeed sensor: `diff_pressure` 0, never flagged.
/// `fields_updated` flags the groups whose sample came after simulated time `since_us`
/// (the step of this link's previous HIGHRES_IMU; None = every sample there is, as for a
/// REQUEST_MESSAGE). None before the first IMU sample.
pub fn highres_imu(s: &Snapshot, since_us: Option<u64>) -> Option<MavMessage> {
    let r = &s.readings;
    let imu = r.imu?;
    let fresh = |t: u64| since_us.is_none_or(|since| t > since);
    let mut fields_updated = Updated::empty();
    if fresh(imu.time_us) {
        fields_updated |= Updated::HIGHRES_IMU_UPDATED_XACC
            | Updated::HIGHRES_IMU_UPDATED_YACC
            | Updated::HIGHRES_IMU_UPDATED_ZACC
            | Updated::HIGHRES_IMU_UPDATED_XGYRO
            | Updated::HIGHRES_IMU_UPDATED_YGYRO
            | Updated::HIGHRES_IMU_UPDATED_ZGYRO;
    }
    let mag = r.mag_frd_gauss.map_or([0.0; 3], |m| {
        if fresh(m.time_us) {
            fields_updated |= Updated::HIGHRES_IMU_UPDATED_XMAG
                | Updated::HIGHRES_IMU_UPDATED_YMAG
                | Updated::HIGHRES_IMU_UPDATED_ZMAG;
        }
        m.value
    });
    let (abs_pressure_hpa, pressure_alt_m, temperature_c) = r.baro.map_or((0.0, 0.0, 0.0), |b| {
        if fresh(b.time_us) {
            fields_updated |= Updated::HIGHRES_IMU_UPDATED_ABS_PRESSURE
                | Updated::HIGHRES_IMU_UPDATED_PRESSURE_ALT
                | Updated::HIGHRES_IMU_UPDATED_TEMPERATURE;
        }
        let b = b.value;
        (b.pressure_pa / 100.0, b.pressure_alt_m, b.temperature_c)
    });
    let [xacc, yacc, zacc] = imu.value.accel_frd_m_s2.map(|v| v as f32);
    let [xgyro, ygyro, zgyro] = imu.value.gyro_frd_rad_s.map(|v| v as f32);
    let [xmag, ymag, zmag] = mag.map(|v| v as f32);
    Some(MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: imu.time_us,
        xacc,
        yacc,
        zacc,
        xgyro,
        ygyro,
        zgyro,
        xmag,
        ymag,
        zmag,
        abs_pressure: abs_pressure_hpa as f32,
        diff_pressure: 0.0,
        pressure_alt: pressure_alt_m as f32,
        temperature: temperature_c as f32,
        fields_updated,
        id: 0,
    }))
}

/// SCALED_IMU from the same samples as [`highres_imu`]: acceleration in milli-g (of
/// 9.80665 m/s²), rates in mrad/s, field in milligauss (0 before a magnetometer sample), all
/// FRD and saturated to i16; `temperature` 0 (the IMU reports none).
pub fn scaled_imu(s: &Snapshot) -> Option<MavMessage> {
    let r = &s.readings;
    let imu = r.imu?;
    let [xacc, yacc, zacc] = imu
        .value
        .accel_frd_m_s2
        .map(|a| i16_field(a / G0_M_S2 * 1000.0));
    let [xgyro, ygyro, zgyro] = imu.value.gyro_frd_rad_s.map(|w| i16_field(w * 1000.0));
    let [xmag, ymag, zmag] = r
        .mag_frd_gauss
        .map_or([0.0; 3], |m| m.value)
        .map(|b| i16_field(b * 1000.0));
    Some(MavMessage::SCALED_IMU(SCALED_IMU_DATA {
        time_boot_ms: (imu.time_us / 1000).min(u64::from(u32::MAX)) as u32,
        xacc,
        yacc,
        zacc,
        xgyro,
        ygyro,
        zgyro,
        xmag,
        ymag,
        zmag,
        temperature: 0,
    }))
}

/// VIBRATION: per FRD axis the RMS of the high-passed specific force, m/s² (ArduPilot's
/// definition, `crate::flight::readings`). Clipping counts are 0: the autopilot does not
/// clip samples (the simulated IMU saturates at its range, ±16 g, which the autopilot is not
/// told). None before the first step.
pub fn vibration(s: &Snapshot) -> Option<MavMessage> {
    let st = s.status?;
    let [vibration_x, vibration_y, vibration_z] = s.readings.vibration_frd_m_s2().map(|v| v as f32);
    Some(MavMessage::VIBRATION(VIBRATION_DATA {
        time_usec: st.time_us,
        vibration_x,
        vibration_y,
        vibration_z,
        clipping_0: 0,
        clipping_1: 0,
        clipping_2: 0,
    }))
}

/// The PWM of the four motor commands (0..1, Parrot rotor order), µs in 1000..2000.
fn motor_pwm_us(s: &Snapshot) -> [u16; 4] {
    let (lo, hi) = PWM_RANGE_US;
    s.readings
        .motor_cmd
        .map(|c| u16_field(lo + (hi - lo) * c.clamp(0.0, 1.0)))
}

/// SERVO_OUTPUT_RAW, port 0: the four motor commands as PWM, 1000 µs stopped (disarmed
/// too) to 2000 µs full thrust, on outputs 1–4 in the Parrot rotor order; outputs 5–16
/// unused (0). `time_usec` is the simulated time, µs, wrapping after 71 minutes (a u32).
pub fn servo_output_raw(s: &Snapshot) -> MavMessage {
    let [servo1_raw, servo2_raw, servo3_raw, servo4_raw] = motor_pwm_us(s);
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: (now_us(s) & u64::from(u32::MAX)) as u32,
        servo1_raw,
        servo2_raw,
        servo3_raw,
        servo4_raw,
        port: 0,
        ..SERVO_OUTPUT_RAW_DATA::default()
    })
}

/// ACTUATOR_OUTPUT_STATUS: `active` = 4 outputs (PX4 sends the count), the same PWM values
/// as [`servo_output_raw`] in µs, the other 28 channels 0 (unused).
pub fn actuator_output_status(s: &Snapshot) -> MavMessage {
    let mut actuator = [0.0f32; 32];
    for (a, pwm) in actuator.iter_mut().zip(motor_pwm_us(s)) {
        *a = f32::from(pwm);
    }
    MavMessage::ACTUATOR_OUTPUT_STATUS(ACTUATOR_OUTPUT_STATUS_DATA {
        time_usec: now_us(s),
        active: 4,
        actuator,
    })
}
