//! Guidance settings (`[guidance]` of the autopilot config) and where the local origin is
//! on the Earth (`[home]`).

use super::super::envelope;
use config_loader::{ConfigError, Validator};
use serde::{Deserialize, Serialize};

/// Guidance settings (`[guidance]` of the autopilot config); `spec/control.md` §6.2–6.3.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuidanceConfig {
    /// Orbit follower lookahead distance, m (the paper's 0.195 m).
    pub orbit_lookahead_m: f64,
    /// Orbit follower MinOrbitRadius, m (must be ≤ 0.5 m or the paper's orbit grows).
    pub min_orbit_radius_m: f64,
    /// Gain of the integral of the orbit's radius error that trims the radius given to the
    /// follower, 1/s (0 = the follower alone, as in the paper).
    pub orbit_radius_trim_gain_1_s: f64,
    /// Gain of the integral of the radial error along the radial direction that moves the
    /// orbit's centre back where it was asked, 1/s (0 = off).
    pub orbit_center_trim_gain_1_s: f64,
    /// Waypoint follower lookahead distance, m (the paper's 0.2 m).
    pub waypoint_lookahead_m: f64,
    /// MinLookaheadDistance of both followers, m.
    pub min_lookahead_m: f64,
    /// Waypoint follower transition radius, m.
    pub transition_radius_m: f64,
    /// Acceptance radius of a waypoint that gives none (param2 = 0), m.
    pub acceptance_radius_m: f64,
    /// Horizontal cruise speed of missions, orbits and returns, m/s (DO_CHANGE_SPEED changes it).
    pub cruise_speed_m_s: f64,
    /// Highest horizontal speed accepted from DO_CHANGE_SPEED or DO_ORBIT, m/s.
    pub max_speed_m_s: f64,
    /// Vertical speed when a leg changes altitude, m/s.
    pub vertical_speed_m_s: f64,
    /// Legs at a cruise speed up to this fly the paper's waypoint follower (§6.3); faster
    /// ones a speed profile with velocity feed-forward (`guidance::profile`), m/s.
    pub follower_max_speed_m_s: f64,
    /// Horizontal acceleration and braking of the speed profile, m/s² (PX4 MPC_ACC_HOR).
    pub accel_m_s2: f64,
    /// Vertical acceleration and braking of the speed profile, m/s² (PX4 MPC_ACC_UP_MAX).
    pub vertical_accel_m_s2: f64,
    /// Return-to-launch: climb to this altitude above home first, m (PX4 RTL_RETURN_ALT).
    pub rtl_return_alt_m: f64,
    /// Position mode's full-stick speed, m/s (PX4 MPC_VEL_MANUAL; PX4's 10 m/s is no Mambo
    /// speed) [E].
    pub manual_speed_m_s: f64,
    /// Full-stick climb rate of Position and Altitude, m/s (PX4 MPC_Z_VEL_MAX_UP) [E].
    pub manual_climb_m_s: f64,
    /// Full-stick descent rate, m/s (PX4 MPC_Z_VEL_MAX_DN) [E].
    pub manual_descent_m_s: f64,
    /// Full-stick yaw rate, rad/s (PX4 MPC_MAN_Y_MAX, 150°/s there; 90°/s here) [E].
    pub manual_yaw_rate_rad_s: f64,
    /// Full-stick tilt of Altitude and Stabilized, rad (PX4 MPC_MAN_TILT_MAX; 35° there,
    /// 20° here) [E].
    pub manual_tilt_rad: f64,
    /// Position mode's acceleration and braking, m/s² (PX4 MPC_ACC_HOR; 1 m/s² here: at
    /// the missions' 2 m/s² the SMC-STA overshot the stick speed by 11 %) [E].
    pub manual_accel_m_s2: f64,
    /// Stick dead zone, 0..1 (PX4 MPC_HOLD_DZ, 0.1).
    pub manual_deadzone: f64,
    /// Stick expo, 0..1 (PX4 MPC_XY_MAN_EXPO, MPC_Z_MAN_EXPO, MPC_YAW_EXPO: 0.6).
    pub manual_expo: f64,
    /// Largest distance of a mission's first waypoint from home, m (PX4 MIS_DIST_1WP and its
    /// default, 900; 0 = no check).
    pub max_first_waypoint_m: f64,
    /// Where Return goes (PX4 RTL_TYPE, default 0): 0 home; 1 the closest mission landing
    /// (DO_LAND_START) or rally point, else home; 2 the mission landing if there is one,
    /// else home; 3 the closest of home, the mission landing and the rally points.
    pub rtl_type: u8,
    /// Yaw rate of the headings a mission sets (waypoint yaw, CONDITION_YAW without a rate,
    /// ROI), rad/s (PX4 MPC_YAWRAUTO_MAX, 45°/s).
    pub auto_yaw_rate_rad_s: f64,
    /// Follow Me height, m (PX4 FLW_TGT_HT, 8; MAVSDK refuses less than 8).
    pub follow_height_m: f64,
    /// Follow Me horizontal distance to the target, m (PX4 FLW_TGT_DST, 8).
    pub follow_distance_m: f64,
    /// Follow Me angle from the target's course, rad (PX4 FLW_TGT_FA, 180° = behind).
    pub follow_angle_rad: f64,
    /// Follow Me responsiveness, 0..1 (PX4 FLW_TGT_RS, 0.1).
    pub follow_responsiveness: f64,
    /// Follow Me altitude mode (PX4 FLW_TGT_ALT_M): 0 height above home, 2 above the
    /// target (1, terrain, is flown as 0: no terrain data).
    pub follow_altitude_mode: u8,
    /// Follow Me speed limit, m/s (PX4 FLW_TGT_MAX_VEL, 5).
    pub follow_max_speed_m_s: f64,
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        Self {
            orbit_lookahead_m: 0.195,
            min_orbit_radius_m: 0.1,
            orbit_radius_trim_gain_1_s: 0.3,
            orbit_center_trim_gain_1_s: 0.3,
            waypoint_lookahead_m: 0.2,
            min_lookahead_m: 0.1,
            transition_radius_m: 0.2,
            acceptance_radius_m: 0.2,
            cruise_speed_m_s: 0.5,
            max_speed_m_s: 2.0,
            vertical_speed_m_s: 0.5,
            follower_max_speed_m_s: 0.5,
            accel_m_s2: 2.0,
            vertical_accel_m_s2: 1.0,
            rtl_return_alt_m: 1.5,
            manual_speed_m_s: 2.0,
            manual_climb_m_s: 1.0,
            manual_descent_m_s: 0.7,
            manual_yaw_rate_rad_s: std::f64::consts::FRAC_PI_2,
            manual_tilt_rad: 20f64.to_radians(),
            manual_accel_m_s2: 1.0,
            manual_deadzone: 0.1,
            manual_expo: 0.6,
            max_first_waypoint_m: crate::mission::validate::DEFAULT_MAX_FIRST_WAYPOINT_M,
            rtl_type: 0,
            auto_yaw_rate_rad_s: 45f64.to_radians(),
            follow_height_m: 8.0,
            follow_distance_m: 8.0,
            follow_angle_rad: std::f64::consts::PI,
            follow_responsiveness: 0.1,
            follow_altitude_mode: 0,
            follow_max_speed_m_s: envelope::MAX_SPEED_M_S,
        }
    }
}

impl GuidanceConfig {
    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &std::path::Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("guidance.orbit_lookahead_m", self.orbit_lookahead_m)?;
        v.positive("guidance.min_orbit_radius_m", self.min_orbit_radius_m)?;
        v.within(
            "guidance.orbit_center_trim_gain_1_s",
            self.orbit_center_trim_gain_1_s,
            0.0,
            10.0,
        )?;
        v.within(
            "guidance.orbit_radius_trim_gain_1_s",
            self.orbit_radius_trim_gain_1_s,
            0.0,
            10.0,
        )?;
        v.positive("guidance.waypoint_lookahead_m", self.waypoint_lookahead_m)?;
        v.positive("guidance.min_lookahead_m", self.min_lookahead_m)?;
        v.positive("guidance.transition_radius_m", self.transition_radius_m)?;
        v.positive("guidance.acceptance_radius_m", self.acceptance_radius_m)?;
        v.positive("guidance.cruise_speed_m_s", self.cruise_speed_m_s)?;
        v.positive("guidance.max_speed_m_s", self.max_speed_m_s)?;
        v.positive("guidance.vertical_speed_m_s", self.vertical_speed_m_s)?;
        v.positive(
            "guidance.follower_max_speed_m_s",
            self.follower_max_speed_m_s,
        )?;
        v.positive("guidance.accel_m_s2", self.accel_m_s2)?;
        v.positive("guidance.vertical_accel_m_s2", self.vertical_accel_m_s2)?;
        v.positive("guidance.rtl_return_alt_m", self.rtl_return_alt_m)?;
        // Within the flight envelope (`flight::envelope`); the leg's vertical speed serves
        // climbs and descents alike, so the descent limit bounds it.
        v.within(
            "guidance.max_speed_m_s",
            self.max_speed_m_s,
            0.0,
            envelope::MAX_SPEED_M_S,
        )?;
        v.within(
            "guidance.vertical_speed_m_s",
            self.vertical_speed_m_s,
            0.0,
            envelope::MAX_DESCENT_M_S,
        )?;
        v.within(
            "guidance.manual_speed_m_s",
            self.manual_speed_m_s,
            0.0,
            envelope::MAX_SPEED_M_S,
        )?;
        v.within(
            "guidance.manual_climb_m_s",
            self.manual_climb_m_s,
            0.0,
            envelope::MAX_CLIMB_M_S,
        )?;
        v.within(
            "guidance.manual_descent_m_s",
            self.manual_descent_m_s,
            0.0,
            envelope::MAX_DESCENT_M_S,
        )?;
        v.within(
            "guidance.manual_yaw_rate_rad_s",
            self.manual_yaw_rate_rad_s,
            0.0,
            std::f64::consts::TAU,
        )?;
        v.within("guidance.manual_tilt_rad", self.manual_tilt_rad, 0.0, 0.6)?;
        v.positive("guidance.manual_accel_m_s2", self.manual_accel_m_s2)?;
        v.within("guidance.manual_deadzone", self.manual_deadzone, 0.0, 0.9)?;
        v.within("guidance.manual_expo", self.manual_expo, 0.0, 1.0)?;
        v.within(
            "guidance.max_first_waypoint_m",
            self.max_first_waypoint_m,
            0.0,
            10_000.0,
        )?;
        v.within("guidance.rtl_type", f64::from(self.rtl_type), 0.0, 3.0)?;
        v.within(
            "guidance.follow_height_m",
            self.follow_height_m,
            0.5,
            envelope::MAX_HEIGHT_M,
        )?;
        v.within(
            "guidance.follow_distance_m",
            self.follow_distance_m,
            1.0,
            50.0,
        )?;
        v.within(
            "guidance.follow_angle_rad",
            self.follow_angle_rad,
            -std::f64::consts::PI,
            std::f64::consts::PI,
        )?;
        v.within(
            "guidance.follow_responsiveness",
            self.follow_responsiveness,
            0.0,
            1.0,
        )?;
        v.within(
            "guidance.follow_altitude_mode",
            f64::from(self.follow_altitude_mode),
            0.0,
            2.0,
        )?;
        v.within(
            "guidance.follow_max_speed_m_s",
            self.follow_max_speed_m_s,
            0.1,
            envelope::MAX_SPEED_M_S,
        )?;
        v.within(
            "guidance.auto_yaw_rate_rad_s",
            self.auto_yaw_rate_rad_s,
            0.01,
            std::f64::consts::PI,
        )?;
        if self.cruise_speed_m_s > self.max_speed_m_s {
            return Err(v.fail(
                "guidance.cruise_speed_m_s",
                "must not exceed guidance.max_speed_m_s",
            ));
        }
        Ok(())
    }
}

/// Where the local NED origin is on the Earth (`[home]`). The default is PX4 SITL's home
/// (Zürich, 47.397742 N 8.545594 E, 488 m AMSL), so scripts written for PX4 SITL work.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HomeConfig {
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Altitude of the ground at home, m above mean sea level.
    pub alt_amsl_m: f64,
}

impl Default for HomeConfig {
    fn default() -> Self {
        Self {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_amsl_m: 488.0,
        }
    }
}

impl HomeConfig {
    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &std::path::Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.within("home.lat_deg", self.lat_deg, -89.0, 89.0)?;
        v.within("home.lon_deg", self.lon_deg, -180.0, 180.0)?;
        v.finite("home.alt_amsl_m", self.alt_amsl_m)?;
        Ok(())
    }
}
