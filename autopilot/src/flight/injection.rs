//! Sensor failure injection (MAVLink MAV_CMD_INJECT_FAILURE, PX4's `failure` command): the
//! stack applies it to each sensor frame before its estimator sees it, as PX4 SITL does in
//! its simulator interface. Pure; the same injection gives the same flight in process and in
//! lockstep.

use super::sensors::{ImuSample, SensorFrame};

/// The sensors that can be failed (MAVLink FAILURE_UNIT_SENSOR_*).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sensor {
    /// Gyroscope and accelerometer (the Mambo has one IMU for both).
    Imu,
    /// Magnetometer.
    Mag,
    /// Barometer.
    Baro,
    /// GNSS.
    Gps,
    /// Optical flow.
    Flow,
    /// Down-facing range sensor.
    Range,
}

impl Sensor {
    /// From MAVLink's FAILURE_UNIT number (GYRO 0 and ACCEL 1 are both the IMU).
    pub fn from_failure_unit(unit: u32) -> Option<Self> {
        match unit {
            0 | 1 => Some(Self::Imu),
            2 => Some(Self::Mag),
            3 => Some(Self::Baro),
            4 => Some(Self::Gps),
            5 => Some(Self::Flow),
            7 => Some(Self::Range),
            _ => None,
        }
    }
}

/// How a sensor fails (MAVLink FAILURE_TYPE_*; OK 0, OFF 1 and GARBAGE 3 are supported).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// Working.
    #[default]
    Ok,
    /// No samples.
    Off,
    /// Samples of NaN.
    Garbage,
}

impl Mode {
    /// From MAVLink's FAILURE_TYPE number.
    pub fn from_failure_type(kind: u32) -> Option<Self> {
        match kind {
            0 => Some(Self::Ok),
            1 => Some(Self::Off),
            3 => Some(Self::Garbage),
            _ => None,
        }
    }
}

/// The injected failures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Injection {
    modes: [Mode; 6],
}

impl Injection {
    /// Fail (or restore) `sensor`.
    pub fn set(&mut self, sensor: Sensor, mode: Mode) {
        self.modes[sensor as usize] = mode;
    }

    /// How `sensor` is failed.
    pub fn mode(&self, sensor: Sensor) -> Mode {
        self.modes[sensor as usize]
    }

    /// True when nothing is failed.
    pub fn is_clear(&self) -> bool {
        self.modes.iter().all(|m| *m == Mode::Ok)
    }

    /// The frame as the failed sensors deliver it.
    pub fn apply(&self, frame: &SensorFrame) -> SensorFrame {
        let mut f = *frame;
        if self.is_clear() {
            return f;
        }
        let nan3 = [f64::NAN; 3];
        match self.mode(Sensor::Imu) {
            Mode::Ok => {}
            // An IMU that stops still leaves the frame's slot: fill it with NaN, which the
            // estimator rejects as it does any implausible sample.
            Mode::Off | Mode::Garbage => {
                f.imu = ImuSample {
                    accel_frd_m_s2: nan3,
                    gyro_frd_rad_s: nan3,
                }
            }
        }
        fn fail<T>(slot: &mut Option<T>, mode: Mode, garble: impl FnOnce(&mut T)) {
            match mode {
                Mode::Ok => {}
                Mode::Off => *slot = None,
                Mode::Garbage => {
                    if let Some(v) = slot.as_mut() {
                        garble(v);
                    }
                }
            }
        }
        fail(&mut f.mag_frd_gauss, self.mode(Sensor::Mag), |m| *m = nan3);
        fail(&mut f.baro, self.mode(Sensor::Baro), |b| {
            b.pressure_pa = f64::NAN;
            b.pressure_alt_m = f64::NAN;
        });
        fail(&mut f.gps, self.mode(Sensor::Gps), |g| {
            g.lat_deg = f64::NAN;
            g.lon_deg = f64::NAN;
            g.alt_amsl_m = f64::NAN;
            g.vel_ned_m_s = nan3;
        });
        fail(&mut f.flow, self.mode(Sensor::Flow), |o| {
            o.integrated_xy_rad = [f64::NAN; 2];
        });
        fail(&mut f.range, self.mode(Sensor::Range), |r| {
            r.distance_m = f64::NAN;
        });
        f
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::flight::sensors::{BaroSample, RangeSample};

    fn frame() -> SensorFrame {
        SensorFrame {
            time_us: 5,
            imu: ImuSample {
                accel_frd_m_s2: [0.0, 0.0, -9.81],
                gyro_frd_rad_s: [0.0; 3],
            },
            mag_frd_gauss: Some([0.2, 0.0, 0.4]),
            baro: Some(BaroSample::default()),
            range: Some(RangeSample::default()),
            flow: None,
            gps: None,
        }
    }

    #[test]
    fn nothing_injected_leaves_the_frame_alone() {
        assert_eq!(Injection::default().apply(&frame()), frame());
    }

    #[test]
    fn an_imu_turned_off_gives_implausible_samples_and_the_others_keep_theirs() {
        let mut i = Injection::default();
        i.set(Sensor::from_failure_unit(0).unwrap(), Mode::Off);
        let f = i.apply(&frame());
        assert!(!f.imu.is_plausible());
        assert_eq!(f.baro, frame().baro);
        i.set(Sensor::Imu, Mode::Ok);
        assert!(i.apply(&frame()).imu.is_plausible());
    }

    #[test]
    fn off_removes_a_sample_and_garbage_makes_it_nan() {
        let mut i = Injection::default();
        i.set(Sensor::Baro, Mode::Off);
        i.set(Sensor::Range, Mode::Garbage);
        let f = i.apply(&frame());
        assert_eq!(f.baro, None);
        assert!(f.range.unwrap().distance_m.is_nan());
        assert_eq!(Mode::from_failure_type(2), None, "STUCK is not supported");
        assert_eq!(Sensor::from_failure_unit(8), None, "no airspeed sensor");
    }
}
