//! The estimator's settings (`[estimator]` of the autopilot file): the noise model of the
//! error-state EKF of [`super`] and its gates, with defaults tuned against the simulator's
//! sensor noise (`spec/simulator.md` §5 and the brief's figures; `docs/estimation.md`).
//!
//! Every key is required when the table is present (`deny_unknown_fields`, no per-key
//! defaults), as for the other autopilot tables; [`DEFAULT_TOML`] lists them all.

use std::path::Path;

use config_loader::{ConfigError, Validator};
use serde::{Deserialize, Serialize};

/// The longest GPS delay the estimator's state history covers, s.
pub const MAX_GPS_DELAY_S: f64 = 0.25;

/// Estimator settings. Noise densities are continuous-time (per √Hz); standard deviations
/// (`_std_`) are 1σ per sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Gravitational acceleration, m/s².
    pub gravity_m_s2: f64,
    /// Magnetic declination (angle from true north to magnetic north, east positive), rad.
    pub mag_declination_rad: f64,
    /// Fuse GNSS fixes. Off by default: the Mambo has no GNSS receiver and flies indoors.
    pub use_gps: bool,

    /// Gyro white-noise density (attitude process noise), rad/s/√Hz.
    pub gyro_noise_rad_s_sqrt_hz: f64,
    /// Accelerometer white-noise density (velocity process noise), m/s²/√Hz.
    pub accel_noise_m_s2_sqrt_hz: f64,
    /// Gyro-bias random walk, rad/s²/√Hz.
    pub gyro_bias_walk_rad_s2_sqrt_hz: f64,
    /// Accelerometer-bias random walk, m/s³/√Hz (of the estimated axes).
    pub accel_bias_walk_m_s3_sqrt_hz: f64,
    /// Barometer-offset random walk, m/√s.
    pub baro_offset_walk_m_sqrt_s: f64,

    /// Initial roll/pitch uncertainty (after the accelerometer alignment), rad.
    pub init_tilt_std_rad: f64,
    /// Initial yaw uncertainty (after the magnetometer alignment), rad.
    pub init_yaw_std_rad: f64,
    /// Initial gyro-bias uncertainty, rad/s.
    pub init_gyro_bias_std_rad_s: f64,
    /// Initial uncertainty of the accelerometer bias along body x and y, m/s²; 0 = not
    /// estimated (the default: in hover it cannot be told from a tilt, so the tilt absorbs
    /// it, b/g ≈ 0.1° for the simulator's 0.02 m/s²).
    pub init_accel_bias_xy_std_m_s2: f64,
    /// Initial uncertainty of the accelerometer bias along body z, m/s².
    pub init_accel_bias_z_std_m_s2: f64,
    /// Initial barometer-offset uncertainty, m.
    pub init_baro_offset_std_m: f64,

    /// Accelerometer-as-gravity tilt measurement in flight without velocity aiding, rad
    /// (grows by the specific force's departure from g, over g).
    pub accel_tilt_std_rad: f64,
    /// The same measurement while landed, rad.
    pub accel_tilt_landed_std_rad: f64,
    /// Skip the gravity measurement when | |f| − g | exceeds this, m/s².
    pub accel_tilt_gate_m_s2: f64,
    /// Magnetometer heading measurement, rad.
    pub mag_heading_std_rad: f64,
    /// Barometer pressure altitude, m.
    pub baro_std_m: f64,
    /// Sonar distance, m.
    pub sonar_std_m: f64,
    /// Sonar not used beyond this roll or pitch, rad.
    pub sonar_max_tilt_rad: f64,
    /// Optical-flow rate noise over one sample's integration interval, rad/s.
    pub flow_rate_std_rad_s: f64,
    /// Lowest flow quality used (0–255).
    pub flow_min_quality: u8,
    /// Flow not used below this height, m.
    pub flow_min_height_m: f64,
    /// Flow not used beyond this roll or pitch, rad (Parrot model: 0.6).
    pub flow_max_tilt_rad: f64,
    /// Flow not used above this body rate about x or y, rad/s (Parrot model: 7).
    pub flow_max_rate_rad_s: f64,
    /// Age of a GNSS fix when it arrives, s (at most [`MAX_GPS_DELAY_S`]).
    pub gps_delay_s: f64,
    /// GNSS velocity noise, m/s (the fix carries none).
    pub gps_vel_std_m_s: f64,
    /// Innovation gate, in standard deviations of the innovation.
    pub innovation_gate_std: f64,

    /// Zero-velocity measurement while landed, m/s.
    pub landed_vel_std_m_s: f64,
    /// Position-hold (and ground-height) measurement while landed, m.
    pub landed_pos_std_m: f64,
    /// After a touchdown, wait this long before applying the landed constraints, s.
    pub landed_settle_s: f64,

    /// Rotor-drag coefficient k of the body x, y specific force, −k·v_body (PX4 EKF2_MCOEF
    /// per unit mass), 1/s; 0 = no drag fusion.
    pub drag_1_s: f64,
    /// Noise of the drag measurement (a 0.1 s mean of the accelerometer), m/s².
    pub drag_std_m_s2: f64,
    /// An aiding source counts as active this long after its last fused sample, s.
    pub aiding_timeout_s: f64,
    /// In flight, the horizontal estimate is valid only this long after the last velocity
    /// aiding (flow, GNSS or the landed constraints): longer is dead reckoning on the IMU, s.
    pub max_dead_reckoning_s: f64,
    /// Attitude valid while the roll/pitch uncertainty is below this, rad.
    pub valid_tilt_std_rad: f64,
    /// … and the yaw uncertainty below this, rad.
    pub valid_yaw_std_rad: f64,
    /// Altitude valid while its uncertainty is below this, m.
    pub valid_alt_std_m: f64,
    /// Horizontal estimate valid while the horizontal velocity uncertainty is below this, m/s.
    pub valid_vel_std_m_s: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            gravity_m_s2: 9.81,
            mag_declination_rad: 0.0,
            use_gps: false,
            gyro_noise_rad_s_sqrt_hz: 8.7266e-4,
            accel_noise_m_s2_sqrt_hz: 1.0e-2,
            gyro_bias_walk_rad_s2_sqrt_hz: 1.0e-4,
            accel_bias_walk_m_s3_sqrt_hz: 6.0e-3,
            baro_offset_walk_m_sqrt_s: 5.0e-3,
            init_tilt_std_rad: 0.1,
            init_yaw_std_rad: 0.5,
            init_gyro_bias_std_rad_s: 0.01,
            init_accel_bias_xy_std_m_s2: 0.0,
            init_accel_bias_z_std_m_s2: 0.05,
            init_baro_offset_std_m: 0.3,
            accel_tilt_std_rad: 0.2,
            accel_tilt_landed_std_rad: 0.05,
            accel_tilt_gate_m_s2: 2.0,
            mag_heading_std_rad: 0.05,
            baro_std_m: 0.1,
            sonar_std_m: 0.01,
            sonar_max_tilt_rad: 0.35,
            flow_rate_std_rad_s: 0.05,
            flow_min_quality: 1,
            flow_min_height_m: 0.05,
            flow_max_tilt_rad: 0.6,
            flow_max_rate_rad_s: 7.0,
            gps_delay_s: 0.1,
            gps_vel_std_m_s: 0.1,
            innovation_gate_std: 5.0,
            landed_vel_std_m_s: 0.01,
            landed_pos_std_m: 0.005,
            landed_settle_s: 0.3,
            drag_1_s: 0.159,
            drag_std_m_s2: 0.1,
            aiding_timeout_s: 0.5,
            max_dead_reckoning_s: 1.0,
            valid_tilt_std_rad: 0.05,
            valid_yaw_std_rad: 0.2,
            valid_alt_std_m: 0.3,
            valid_vel_std_m_s: 0.3,
        }
    }
}

/// The `[estimator]` table with every key at its default (kept equal to
/// [`EstimatorConfig::default`] by a test; `docs/estimation.md` shows the same text).
pub const DEFAULT_TOML: &str = r#"gravity_m_s2 = 9.81
mag_declination_rad = 0.0
use_gps = false
gyro_noise_rad_s_sqrt_hz = 8.7266e-4
accel_noise_m_s2_sqrt_hz = 1.0e-2
gyro_bias_walk_rad_s2_sqrt_hz = 1.0e-4
accel_bias_walk_m_s3_sqrt_hz = 6.0e-3
baro_offset_walk_m_sqrt_s = 5.0e-3
init_tilt_std_rad = 0.1
init_yaw_std_rad = 0.5
init_gyro_bias_std_rad_s = 0.01
init_accel_bias_xy_std_m_s2 = 0.0
init_accel_bias_z_std_m_s2 = 0.05
init_baro_offset_std_m = 0.3
accel_tilt_std_rad = 0.2
accel_tilt_landed_std_rad = 0.05
accel_tilt_gate_m_s2 = 2.0
mag_heading_std_rad = 0.05
baro_std_m = 0.1
sonar_std_m = 0.01
sonar_max_tilt_rad = 0.35
flow_rate_std_rad_s = 0.05
flow_min_quality = 1
flow_min_height_m = 0.05
flow_max_tilt_rad = 0.6
flow_max_rate_rad_s = 7.0
gps_delay_s = 0.1
gps_vel_std_m_s = 0.1
innovation_gate_std = 5.0
landed_vel_std_m_s = 0.01
landed_pos_std_m = 0.005
landed_settle_s = 0.3
drag_1_s = 0.159
drag_std_m_s2 = 0.1
aiding_timeout_s = 0.5
max_dead_reckoning_s = 1.0
valid_tilt_std_rad = 0.05
valid_yaw_std_rad = 0.2
valid_alt_std_m = 0.3
valid_vel_std_m_s = 0.3
"#;

impl EstimatorConfig {
    /// Range checks; `path` names the origin in errors (keys as `estimator.<key>`).
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("estimator.gravity_m_s2", self.gravity_m_s2)?;
        v.finite("estimator.mag_declination_rad", self.mag_declination_rad)?;
        if self.mag_declination_rad.abs() > std::f64::consts::PI {
            return Err(v.fail("estimator.mag_declination_rad", "must be within [-pi, pi]"));
        }
        for (key, value) in [
            ("gyro_noise_rad_s_sqrt_hz", self.gyro_noise_rad_s_sqrt_hz),
            ("accel_noise_m_s2_sqrt_hz", self.accel_noise_m_s2_sqrt_hz),
            ("init_tilt_std_rad", self.init_tilt_std_rad),
            ("init_yaw_std_rad", self.init_yaw_std_rad),
            ("init_gyro_bias_std_rad_s", self.init_gyro_bias_std_rad_s),
            (
                "init_accel_bias_z_std_m_s2",
                self.init_accel_bias_z_std_m_s2,
            ),
            ("init_baro_offset_std_m", self.init_baro_offset_std_m),
            ("accel_tilt_std_rad", self.accel_tilt_std_rad),
            ("accel_tilt_landed_std_rad", self.accel_tilt_landed_std_rad),
            ("mag_heading_std_rad", self.mag_heading_std_rad),
            ("baro_std_m", self.baro_std_m),
            ("sonar_std_m", self.sonar_std_m),
            ("flow_rate_std_rad_s", self.flow_rate_std_rad_s),
            ("flow_max_rate_rad_s", self.flow_max_rate_rad_s),
            ("gps_vel_std_m_s", self.gps_vel_std_m_s),
            ("innovation_gate_std", self.innovation_gate_std),
            ("landed_vel_std_m_s", self.landed_vel_std_m_s),
            ("landed_pos_std_m", self.landed_pos_std_m),
            ("drag_std_m_s2", self.drag_std_m_s2),
            ("aiding_timeout_s", self.aiding_timeout_s),
            ("max_dead_reckoning_s", self.max_dead_reckoning_s),
            ("valid_tilt_std_rad", self.valid_tilt_std_rad),
            ("valid_yaw_std_rad", self.valid_yaw_std_rad),
            ("valid_alt_std_m", self.valid_alt_std_m),
            ("valid_vel_std_m_s", self.valid_vel_std_m_s),
        ] {
            v.positive(&format!("estimator.{key}"), value)?;
        }
        v.non_negative("estimator.drag_1_s", self.drag_1_s)?;
        for (key, value) in [
            (
                "gyro_bias_walk_rad_s2_sqrt_hz",
                self.gyro_bias_walk_rad_s2_sqrt_hz,
            ),
            (
                "accel_bias_walk_m_s3_sqrt_hz",
                self.accel_bias_walk_m_s3_sqrt_hz,
            ),
            ("baro_offset_walk_m_sqrt_s", self.baro_offset_walk_m_sqrt_s),
            (
                "init_accel_bias_xy_std_m_s2",
                self.init_accel_bias_xy_std_m_s2,
            ),
            ("accel_tilt_gate_m_s2", self.accel_tilt_gate_m_s2),
            ("flow_min_height_m", self.flow_min_height_m),
            ("landed_settle_s", self.landed_settle_s),
        ] {
            v.non_negative(&format!("estimator.{key}"), value)?;
        }
        for (key, value) in [
            ("sonar_max_tilt_rad", self.sonar_max_tilt_rad),
            ("flow_max_tilt_rad", self.flow_max_tilt_rad),
        ] {
            if !(value.is_finite() && value > 0.0 && value < std::f64::consts::FRAC_PI_2) {
                return Err(v.fail(
                    &format!("estimator.{key}"),
                    &format!("must be in (0, pi/2), got {value}"),
                ));
            }
        }
        if !(self.gps_delay_s.is_finite()
            && self.gps_delay_s >= 0.0
            && self.gps_delay_s <= MAX_GPS_DELAY_S)
        {
            return Err(v.fail(
                "estimator.gps_delay_s",
                &format!(
                    "must be in [0, {MAX_GPS_DELAY_S}] s, got {}",
                    self.gps_delay_s
                ),
            ));
        }
        Ok(())
    }
}
