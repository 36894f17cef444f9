//! The down-facing ultrasound range sensor: the distance along body +z to the flat ground
//! at z_ned = 0, h/(cosφ·cosθ) with h = −z_ned, plus white noise, clipped to its range.
//!
//! Outside the range the clipped value is sent (below min → min, above max → max) with the
//! range limits in every sample: the receiver decides. Defaults (engineering choices, near
//! the Gazebo Classic sonar's 0.02–5 m at 20 Hz): 20 Hz, σ 0.005 m, 0.02–4.0 m.

use serde::{Deserialize, Serialize};

use super::{RangeReading, TruthSnapshot, streams};
use crate::model::rigid_body::RigidBodyState;
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// Sonar parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SonarConfig {
    /// False: no range samples.
    pub enabled: bool,
    /// Sample rate, Hz (a whole number of control steps per sample).
    pub rate_hz: f64,
    /// White noise on the distance, m.
    pub noise_sigma_m: f64,
    /// Minimum valid distance, m.
    pub min_distance_m: f64,
    /// Maximum valid distance, m.
    pub max_distance_m: f64,
}

impl Default for SonarConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 20.0,
            noise_sigma_m: 0.005,
            min_distance_m: 0.02,
            max_distance_m: 4.0,
        }
    }
}

impl SonarConfig {
    /// Range checks; keys are named `sensors.sonar.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        v.positive("sensors.sonar.rate_hz", self.rate_hz)?;
        v.non_negative("sensors.sonar.noise_sigma_m", self.noise_sigma_m)?;
        v.non_negative("sensors.sonar.min_distance_m", self.min_distance_m)?;
        v.ordered(
            "sensors.sonar.max_distance_m",
            self.min_distance_m,
            self.max_distance_m,
        )
    }
}

/// Truth distance from the centre of mass along body +z to the ground z_ned = 0, m:
/// h/(cosφ·cosθ) (0 on or below the ground; +∞ when body z does not point down).
pub fn distance_to_ground_m(state: &RigidBodyState) -> f64 {
    let h = -state.pos_ned_m.z;
    if h <= 0.0 {
        return 0.0;
    }
    // cosφ·cosθ is the NED z component of the body z axis.
    let down = state.att_body_to_ned.to_rotation_matrix().into_inner()[(2, 2)];
    if down > 1e-9 { h / down } else { f64::INFINITY }
}

/// The sonar.
#[derive(Debug, Clone)]
pub struct Sonar {
    config: SonarConfig,
    noise: GaussianSource,
}

impl Sonar {
    /// A sonar with noise from stream [`streams::SONAR_NOISE`] of `seed`.
    pub fn new(config: SonarConfig, seed: u64) -> Self {
        Self {
            config,
            noise: GaussianSource::new(seed, streams::SONAR_NOISE),
        }
    }

    /// One sample.
    pub fn sample(&mut self, truth: &TruthSnapshot) -> RangeReading {
        let c = &self.config;
        let d = distance_to_ground_m(&truth.state) + self.noise.normal(0.0, c.noise_sigma_m);
        let d = if d.is_nan() { c.max_distance_m } else { d };
        RangeReading {
            distance_m: d.clamp(c.min_distance_m, c.max_distance_m),
            min_distance_m: c.min_distance_m,
            max_distance_m: c.max_distance_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::test_support::truth_at;

    fn quiet() -> Sonar {
        Sonar::new(
            SonarConfig {
                noise_sigma_m: 0.0,
                ..SonarConfig::default()
            },
            1,
        )
    }

    #[test]
    fn reads_height_over_cos_roll_cos_pitch() {
        let mut s = quiet();
        let t = truth_at(0, 1.0, [0.3, 0.2, 1.0], [0.0; 3], [0.0; 3]);
        let r = s.sample(&t);
        let expected = 1.0 / (0.3f64.cos() * 0.2f64.cos());
        assert!((r.distance_m - expected).abs() < 1e-12, "{r:?}");
        assert!((expected - 1.0680).abs() < 1e-4, "{expected}");
        assert_eq!((r.min_distance_m, r.max_distance_m), (0.02, 4.0));
    }

    #[test]
    fn clips_at_its_limits() {
        let mut s = quiet();
        let low = s.sample(&truth_at(0, 0.01, [0.0; 3], [0.0; 3], [0.0; 3]));
        assert_eq!(low.distance_m, 0.02);
        let ground = s.sample(&truth_at(0, 0.0, [0.0; 3], [0.0; 3], [0.0; 3]));
        assert_eq!(ground.distance_m, 0.02);
        let high = s.sample(&truth_at(0, 5.0, [0.0; 3], [0.0; 3], [0.0; 3]));
        assert_eq!(high.distance_m, 4.0);
        // At 3.9 m with 30° of roll the slant distance, 4.5 m, is beyond range too.
        let slant = s.sample(&truth_at(
            0,
            3.9,
            [std::f64::consts::FRAC_PI_6, 0.0, 0.0],
            [0.0; 3],
            [0.0; 3],
        ));
        assert_eq!(slant.distance_m, 4.0);
        let upside_down = s.sample(&truth_at(0, 1.0, [3.0, 0.0, 0.0], [0.0; 3], [0.0; 3]));
        assert_eq!(upside_down.distance_m, 4.0);
    }

    #[test]
    fn noise_has_sigma_5_mm() {
        let mut s = Sonar::new(SonarConfig::default(), 3);
        let t = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let xs: Vec<f64> = (0..20_000).map(|_| s.sample(&t).distance_m - 1.0).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(mean.abs() < 1e-4, "mean {mean}");
        assert!((sd / 0.005 - 1.0).abs() < 0.05, "σ {sd}");
    }
}
