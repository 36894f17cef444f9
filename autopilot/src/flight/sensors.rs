//! What the flight stack receives from the sensors each control step, in SI units and the
//! FRD body / NED world frames. The simulator link (`crate::link::sim`) decodes MAVLink
//! `HIL_*` messages into these values; the in-process harness builds them the same way.
//!
//! Samples that did not arrive this step are `None`: a sensor's rate is its own business.

/// One IMU sample (arrives every step, 200 Hz).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuSample {
    /// Specific force (what the accelerometer measures), FRD body frame, m/s².
    /// At rest and level it reads (0, 0, −g).
    pub accel_frd_m_s2: [f64; 3],
    /// Angular rate about FRD x, y, z, rad/s.
    pub gyro_frd_rad_s: [f64; 3],
}

/// Plausibility limits of an IMU sample: |specific force| m/s², |rate| rad/s (well beyond
/// the Parrot's ±50 m/s², ±10 rad/s ranges).
const IMU_LIMITS: (f64, f64) = (500.0, 100.0);

impl ImuSample {
    /// True when every value is finite and within the plausibility limits: the estimator
    /// uses only such samples, and the IMU-loss failsafe counts the time since the last one.
    pub fn is_plausible(&self) -> bool {
        self.accel_frd_m_s2
            .iter()
            .all(|a| a.is_finite() && a.abs() < IMU_LIMITS.0)
            && self
                .gyro_frd_rad_s
                .iter()
                .all(|w| w.is_finite() && w.abs() < IMU_LIMITS.1)
    }
}

/// A barometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaroSample {
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Pressure altitude above mean sea level (standard atmosphere), m.
    pub pressure_alt_m: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
}

/// A down-facing range (sonar) sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RangeSample {
    /// Measured distance along the sensor axis (body +z), m.
    pub distance_m: f64,
    /// The sensor's minimum valid distance, m.
    pub min_distance_m: f64,
    /// The sensor's maximum valid distance, m.
    pub max_distance_m: f64,
}

impl RangeSample {
    /// True when the distance lies within the sensor's valid range.
    pub fn is_valid(&self) -> bool {
        self.distance_m.is_finite()
            && self.distance_m >= self.min_distance_m
            && self.distance_m <= self.max_distance_m
    }
}

/// An optical-flow sample from the down-facing camera, integrated over `integration_time_s`.
///
/// Sign convention (PX4 / MAVLink `HIL_OPTICAL_FLOW`): a right-handed rotation of the sensor
/// about its x axis gives positive `integrated_xy_rad[0]`; motion along +y gives negative
/// `integrated_xy_rad[0]`; motion along +x gives positive `integrated_xy_rad[1]`. Sensor axes
/// are the FRD body axes. So, for body velocity (vx, vy) at height h over flat ground:
/// `flow_x = (p − vy/h)·Δt`, `flow_y = (q + vx/h)·Δt`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowSample {
    /// Integrated flow about body x and y, rad.
    pub integrated_xy_rad: [f64; 2],
    /// Integrated gyro rate about body x and y over the same interval, rad.
    pub integrated_gyro_xy_rad: [f64; 2],
    /// Integration interval, s.
    pub integration_time_s: f64,
    /// Quality 0 (bad) … 255 (best).
    pub quality: u8,
    /// Distance to the ground used by the sensor, m (negative when unknown).
    pub distance_m: f64,
}

/// A GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsSample {
    /// Fix type (0–1 no fix, 2 2-D, 3 3-D, as MAVLink `GPS_FIX_TYPE`).
    pub fix_type: u8,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_amsl_m: f64,
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Horizontal position accuracy (1σ), m.
    pub eph_m: f64,
    /// Vertical position accuracy (1σ), m.
    pub epv_m: f64,
    /// Satellites used.
    pub satellites: u8,
}

impl GpsSample {
    /// True for a 3-D fix.
    pub fn has_3d_fix(&self) -> bool {
        self.fix_type >= 3
    }
}

/// Everything that arrived for one control step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorFrame {
    /// Simulated time of the IMU sample, µs since the start of the simulation.
    pub time_us: u64,
    /// The IMU sample of this step.
    pub imu: ImuSample,
    /// Magnetic field, FRD body frame, gauss (when updated this step).
    pub mag_frd_gauss: Option<[f64; 3]>,
    /// Barometer (when updated this step).
    pub baro: Option<BaroSample>,
    /// Down-facing range sensor (when a sample arrived this step).
    pub range: Option<RangeSample>,
    /// Optical flow (when a sample arrived this step).
    pub flow: Option<FlowSample>,
    /// GNSS (when a fix arrived this step; it describes the vehicle some time ago).
    pub gps: Option<GpsSample>,
}

/// Frames of a Mambo resting level on the ground at home, heading north, for tests: the
/// IMU every 5 ms step, the magnetometer every 2nd, the barometer every 4th (488 m), the
/// sonar every 10th (5 cm), and with `gps` a 3-D fix of 10 satellites every 20th, at the
/// simulator's default rates. No noise: the values are exact.
#[cfg(test)]
pub(crate) fn resting_frame(step: u64, gps: bool) -> SensorFrame {
    SensorFrame {
        time_us: step * 5000,
        imu: ImuSample {
            accel_frd_m_s2: [0.0, 0.0, -9.81],
            gyro_frd_rad_s: [0.0; 3],
        },
        mag_frd_gauss: (step % 2 == 0).then_some([0.21, 0.0, 0.43]),
        baro: (step % 4 == 0).then_some(BaroSample {
            pressure_pa: 95_598.0,
            pressure_alt_m: 488.0,
            temperature_c: 15.0,
        }),
        range: (step % 10 == 0).then_some(RangeSample {
            distance_m: 0.05,
            min_distance_m: 0.02,
            max_distance_m: 4.0,
        }),
        flow: None,
        gps: (gps && step % 20 == 0).then_some(GpsSample {
            fix_type: 3,
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_amsl_m: 488.0,
            vel_ned_m_s: [0.0; 3],
            eph_m: 0.3,
            epv_m: 0.5,
            satellites: 10,
        }),
    }
}
