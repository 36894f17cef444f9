//! The Mambo's sensors, each a pure model sampled from the truth at an explicit simulated
//! time, its noise drawn from its own seeded streams ([`crate::rng::GaussianSource`]).
//!
//! # Layout
//! - [`imu`] — accelerometer and gyro (every control step).
//! - [`mag`] — magnetometer.
//! - [`baro`] — barometer (pressure, pressure altitude, temperature).
//! - [`sonar`] — the down-facing ultrasound range sensor.
//! - [`flow`] — the down-facing optical-flow camera.
//! - [`gps`] — GNSS with a delay line, and the flat-earth conversion around the home.
//!
//! The readings are in SI units, NED world / FRD body frame, named with their unit. They
//! mirror `autopilot::flight::sensors` field for field (the two crates share no code).
//! Random stream numbers of a run seed are listed in [`streams`].

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::model::rigid_body::RigidBodyState;

pub mod baro;
pub mod flow;
pub mod gps;
pub mod imu;
pub mod mag;
pub mod sonar;

/// Stream numbers of the run seed, one per sensor purpose and axis (the paper
/// perturbation uses 100–102, Dryden turbulence 300–302).
pub mod streams {
    /// Accelerometer white noise, x, y, z.
    pub const ACCEL_NOISE: u64 = 200;
    /// Gyro white noise, x, y, z.
    pub const GYRO_NOISE: u64 = 203;
    /// Accelerometer bias random walk, x, y, z.
    pub const ACCEL_BIAS_WALK: u64 = 206;
    /// Gyro bias random walk, x, y, z.
    pub const GYRO_BIAS_WALK: u64 = 209;
    /// Turn-on biases (accelerometer then gyro, x, y, z each), drawn once.
    pub const TURN_ON_BIAS: u64 = 212;
    /// Magnetometer white noise, x, y, z.
    pub const MAG_NOISE: u64 = 220;
    /// Barometer white noise.
    pub const BARO_NOISE: u64 = 230;
    /// Sonar white noise.
    pub const SONAR_NOISE: u64 = 240;
    /// Optical-flow rate noise, x, y.
    pub const FLOW_NOISE: u64 = 250;
    /// GPS position noise north, east, down.
    pub const GPS_POS_NOISE: u64 = 260;
    /// GPS velocity noise north, east, down.
    pub const GPS_VEL_NOISE: u64 = 263;
}

/// What the sensors see of the vehicle at one instant: the rigid body's state and the
/// specific force of the last physics step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSnapshot {
    /// Simulated time, µs.
    pub time_us: u64,
    /// Rigid-body state (NED position and velocity, body-to-NED attitude, FRD rates).
    pub state: RigidBodyState,
    /// Specific force (non-gravitational force over mass), FRD, m/s².
    pub specific_force_frd_m_s2: Vector3<f64>,
}

impl TruthSnapshot {
    /// Height of the centre of mass above the flat ground (z_ned = 0), m.
    pub fn height_m(&self) -> f64 {
        -self.state.pos_ned_m.z
    }

    /// Velocity in the FRD body frame, m/s.
    pub fn vel_frd_m_s(&self) -> Vector3<f64> {
        self.state
            .att_body_to_ned
            .inverse_transform_vector(&self.state.vel_ned_m_s)
    }
}

/// One IMU sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuReading {
    /// Specific force, FRD, m/s² (at rest and level: (0, 0, −g)).
    pub accel_frd_m_s2: [f64; 3],
    /// Angular rate about FRD x, y, z, rad/s.
    pub gyro_frd_rad_s: [f64; 3],
}

/// One barometer sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaroReading {
    /// Static pressure, Pa.
    pub pressure_pa: f64,
    /// Pressure altitude, m MSL (standard atmosphere, referenced to the home altitude).
    pub pressure_alt_m: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
}

/// One down-facing range (sonar) sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RangeReading {
    /// Measured distance along body +z, m, clipped to [min, max].
    pub distance_m: f64,
    /// Minimum valid distance, m.
    pub min_distance_m: f64,
    /// Maximum valid distance, m.
    pub max_distance_m: f64,
}

/// One optical-flow sample, integrated since the previous one.
///
/// Convention (PX4 / MAVLink `HIL_OPTICAL_FLOW`, sensor axes = FRD body axes):
/// `integrated_xy_rad = [∫(p − vy/h) dt, ∫(q + vx/h) dt]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowReading {
    /// Integrated flow about body x and y, rad.
    pub integrated_xy_rad: [f64; 2],
    /// Integrated (noisy) gyro rate about body x and y over the same interval, rad.
    pub integrated_gyro_xy_rad: [f64; 2],
    /// Integration interval, s.
    pub integration_time_s: f64,
    /// Quality 0 (bad) … 255 (best).
    pub quality: u8,
    /// Distance to the ground along the optical axis, m (the sonar's truth distance; −1
    /// when body z does not point at the ground).
    pub distance_m: f64,
}

/// One GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GpsReading {
    /// Fix type (3 = 3-D, as MAVLink `GPS_FIX_TYPE`).
    pub fix_type: u8,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude, m MSL.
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

/// The `[sensors]` section of a world file.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorsConfig {
    /// Accelerometer and gyro.
    pub imu: imu::ImuConfig,
    /// Magnetometer.
    pub mag: mag::MagConfig,
    /// Barometer.
    pub baro: baro::BaroConfig,
    /// Down-facing sonar.
    pub sonar: sonar::SonarConfig,
    /// Down-facing optical flow.
    pub flow: flow::FlowConfig,
    /// GNSS.
    pub gps: gps::GpsConfig,
}

#[cfg(test)]
pub(crate) mod test_support {
    //! Truth snapshots for the sensor tests.

    use nalgebra::{UnitQuaternion, Vector3};

    use super::TruthSnapshot;
    use crate::model::rigid_body::RigidBodyState;

    /// In the air at `height_m`, with roll/pitch/yaw (rad), NED velocity and FRD rates.
    pub fn truth_at(
        time_us: u64,
        height_m: f64,
        euler_rad: [f64; 3],
        vel_ned_m_s: [f64; 3],
        rate_frd_rad_s: [f64; 3],
    ) -> TruthSnapshot {
        let mut state = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -height_m), 0.0);
        state.att_body_to_ned =
            UnitQuaternion::from_euler_angles(euler_rad[0], euler_rad[1], euler_rad[2]);
        state.vel_ned_m_s = Vector3::from(vel_ned_m_s);
        state.rate_frd_rad_s = Vector3::from(rate_frd_rad_s);
        state.on_ground = height_m <= 0.0;
        TruthSnapshot {
            time_us,
            state,
            specific_force_frd_m_s2: Vector3::new(0.0, 0.0, -9.81),
        }
    }
}
