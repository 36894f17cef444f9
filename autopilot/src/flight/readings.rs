//! What the sensors last said and what the motors were last told: the raw values that the
//! telemetry streams report beside the estimate (HIGHRES_IMU, SCALED_IMU, GPS_RAW_INT,
//! ALTITUDE's clearance, VIBRATION, SERVO_OUTPUT_RAW). The flight stack records them after
//! failure injection, so they are what the estimator received. Pure: times are the frames'
//! simulated times, µs, and the vibration filter runs on the frames' `dt`.
//!
//! # Vibration
//! The MAVLink VIBRATION message asks for "vibration levels" per axis without a definition,
//! and PX4 fills it with its own metrics (a coning metric, and filtered lengths of the change
//! of the delta angle and delta velocity between samples). Here it is ArduPilot's
//! definition, which reads in the unit the message's users expect: per FRD axis, the RMS of
//! the high-passed specific force, m/s². The accelerometer's slow part (a first-order
//! low-pass at [`VIBRATION_FLOOR_CUTOFF_HZ`]) is taken off each sample, and the square of
//! what is left is low-passed at [`VIBRATION_CUTOFF_HZ`]; the level is its square root. A
//! vehicle at rest reads its accelerometer noise (a few hundredths of m/s² in the simulated
//! Mambo), a 50 Hz vibration of amplitude A reads about A/√2.

use super::sensors::{BaroSample, GpsSample, ImuSample, RangeSample, SensorFrame};

/// The low-pass that gives the accelerometer's slow part, Hz (ArduPilot's vibration floor).
pub const VIBRATION_FLOOR_CUTOFF_HZ: f64 = 5.0;
/// The low-pass of the squared high-passed specific force, Hz (ArduPilot's).
pub const VIBRATION_CUTOFF_HZ: f64 = 2.0;

/// A sample and the simulated time it arrived at.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stamped<T> {
    /// Simulated time of the frame that brought it, µs.
    pub time_us: u64,
    /// The sample.
    pub value: T,
}

impl<T> Stamped<T> {
    /// `value`, arrived at `time_us`.
    pub fn at(time_us: u64, value: T) -> Self {
        Self { time_us, value }
    }
}

/// The first-order low-pass gain for a step `dt_s` and a cut-off `hz`.
fn low_pass_gain(dt_s: f64, hz: f64) -> f64 {
    let tau_s = 1.0 / (2.0 * std::f64::consts::PI * hz);
    dt_s / (dt_s + tau_s)
}

/// The vibration filter (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Vibration {
    /// The accelerometer's slow part, FRD, m/s² (None before the first sample).
    floor_frd_m_s2: Option<[f64; 3]>,
    /// The low-passed square of the high-passed specific force, FRD, (m/s²)².
    mean_square_frd: [f64; 3],
}

impl Vibration {
    fn update(&mut self, accel_frd_m_s2: [f64; 3], dt_s: f64) {
        let floor = self.floor_frd_m_s2.get_or_insert(accel_frd_m_s2);
        let a_floor = low_pass_gain(dt_s, VIBRATION_FLOOR_CUTOFF_HZ);
        let a_vibe = low_pass_gain(dt_s, VIBRATION_CUTOFF_HZ);
        for ((f, ms), a) in floor
            .iter_mut()
            .zip(self.mean_square_frd.iter_mut())
            .zip(accel_frd_m_s2)
        {
            *f += a_floor * (a - *f);
            let high = a - *f;
            *ms += a_vibe * (high * high - *ms);
        }
    }

    fn level_frd_m_s2(&self) -> [f64; 3] {
        self.mean_square_frd.map(|ms| ms.max(0.0).sqrt())
    }
}

/// The latest raw sensor samples, the vibration levels and the motor commands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Readings {
    /// The IMU sample of the last step.
    pub imu: Option<Stamped<ImuSample>>,
    /// The last magnetometer sample, FRD, gauss.
    pub mag_frd_gauss: Option<Stamped<[f64; 3]>>,
    /// The last barometer sample.
    pub baro: Option<Stamped<BaroSample>>,
    /// The last down-facing range sample (valid or not).
    pub range: Option<Stamped<RangeSample>>,
    /// The last GNSS fix.
    pub gps: Option<Stamped<GpsSample>>,
    /// Normalised motor commands 0..1 of the last step, Parrot rotor order.
    pub motor_cmd: [f64; 4],
    vibration: Vibration,
}

impl Readings {
    /// Keep what arrived in `frame`, `dt_s` after the previous one; the vibration filter takes
    /// only plausible IMU samples (a NaN must not stay in it).
    pub fn record(&mut self, frame: &SensorFrame, dt_s: f64) {
        let t = frame.time_us;
        self.imu = Some(Stamped::at(t, frame.imu));
        if frame.imu.is_plausible() && dt_s.is_finite() && dt_s > 0.0 {
            self.vibration.update(frame.imu.accel_frd_m_s2, dt_s);
        }
        if let Some(m) = frame.mag_frd_gauss {
            self.mag_frd_gauss = Some(Stamped::at(t, m));
        }
        if let Some(b) = frame.baro {
            self.baro = Some(Stamped::at(t, b));
        }
        if let Some(r) = frame.range {
            self.range = Some(Stamped::at(t, r));
        }
        if let Some(g) = frame.gps {
            self.gps = Some(Stamped::at(t, g));
        }
    }

    /// The vibration level per FRD axis, m/s² (RMS of the high-passed specific force).
    pub fn vibration_frd_m_s2(&self) -> [f64; 3] {
        self.vibration.level_frd_m_s2()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT_S: f64 = 0.005;
    const G: f64 = 9.80665;

    fn frame(k: u64, accel_frd_m_s2: [f64; 3]) -> SensorFrame {
        SensorFrame {
            time_us: k * 5000,
            imu: ImuSample {
                accel_frd_m_s2,
                gyro_frd_rad_s: [0.0; 3],
            },
            ..SensorFrame::default()
        }
    }

    #[test]
    fn a_vehicle_at_rest_without_noise_reads_no_vibration() {
        let mut r = Readings::default();
        for k in 0..2000 {
            r.record(&frame(k, [0.0, 0.0, -G]), DT_S);
        }
        assert!(r.vibration_frd_m_s2().iter().all(|v| v.abs() < 1e-9));
    }

    #[test]
    fn a_50_hz_vibration_reads_its_rms_on_its_axis_only() {
        // GIVEN a 50 Hz, 2 m/s² vibration along body z on top of gravity, 10 s at 200 Hz
        let mut r = Readings::default();
        for k in 0..2000 {
            let t = k as f64 * DT_S;
            let z = -G + 2.0 * (2.0 * std::f64::consts::PI * 50.0 * t + 0.3).sin();
            r.record(&frame(k, [0.0, 0.0, z]), DT_S);
        }
        // THEN z reads about 2/√2 (the 5 Hz floor passes 1 % of 50 Hz), x and y nothing
        let [x, y, z] = r.vibration_frd_m_s2();
        assert!((z - 2.0 / 2f64.sqrt()).abs() < 0.1, "z {z}");
        assert!(x.abs() < 1e-9 && y.abs() < 1e-9, "x {x} y {y}");
    }

    #[test]
    fn a_garbage_imu_sample_is_reported_but_does_not_poison_the_vibration() {
        let mut r = Readings::default();
        r.record(&frame(0, [0.0, 0.0, -G]), DT_S);
        r.record(&frame(1, [f64::NAN; 3]), DT_S);
        r.record(&frame(2, [0.0, 0.0, -G]), DT_S);
        assert!(r.vibration_frd_m_s2().iter().all(|v| v.is_finite()));
        r.record(&frame(3, [f64::NAN; 3]), DT_S);
        assert!(r.imu.is_some_and(|s| s.value.accel_frd_m_s2[0].is_nan()));
    }

    #[test]
    fn samples_keep_the_time_of_the_frame_that_brought_them() {
        let mut r = Readings::default();
        let mut f = frame(1, [0.0, 0.0, -G]);
        f.gps = Some(GpsSample {
            fix_type: 3,
            satellites: 10,
            ..GpsSample::default()
        });
        r.record(&f, DT_S);
        r.record(&frame(2, [0.0, 0.0, -G]), DT_S);
        assert_eq!(
            r.gps.map(|g| (g.time_us, g.value.satellites)),
            Some((5000, 10))
        );
        assert_eq!(r.imu.map(|s| s.time_us), Some(10_000));
        assert!(r.baro.is_none() && r.mag_frd_gauss.is_none() && r.range.is_none());
    }
}
