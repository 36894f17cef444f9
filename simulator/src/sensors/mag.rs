//! Magnetometer: the Earth field in NED, turned by the declination, rotated into FRD, plus
//! white noise.
//!
//! Default field (0.21, 0, 0.43) gauss NED with declination 0 (about the field at PX4's
//! Zurich SITL home), σ 0.005 gauss per sample (jMAVSim), 100 Hz (PX4 Gazebo Classic).

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::{TruthSnapshot, streams};
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// Magnetometer parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagConfig {
    /// False: no magnetometer samples.
    pub enabled: bool,
    /// Sample rate, Hz (a whole number of control steps per sample).
    pub rate_hz: f64,
    /// Earth field with zero declination (north, east, down), gauss.
    pub field_ned_gauss: [f64; 3],
    /// Declination: the field's horizontal part is turned this far east of north, degrees.
    pub declination_deg: f64,
    /// White noise per axis and sample, gauss.
    pub noise_sigma_gauss: f64,
}

impl Default for MagConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 100.0,
            field_ned_gauss: [0.21, 0.0, 0.43],
            declination_deg: 0.0,
            noise_sigma_gauss: 0.005,
        }
    }
}

impl MagConfig {
    /// Range checks; keys are named `sensors.mag.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        v.positive("sensors.mag.rate_hz", self.rate_hz)?;
        for (i, b) in self.field_ned_gauss.iter().enumerate() {
            v.finite(&format!("sensors.mag.field_ned_gauss[{i}]"), *b)?;
        }
        v.finite("sensors.mag.declination_deg", self.declination_deg)?;
        v.non_negative("sensors.mag.noise_sigma_gauss", self.noise_sigma_gauss)
    }
}

/// The magnetometer.
#[derive(Debug, Clone)]
pub struct Mag {
    config: MagConfig,
    field_ned_gauss: Vector3<f64>,
    noise: [GaussianSource; 3],
}

impl Mag {
    /// A magnetometer with noise from streams [`streams::MAG_NOISE`]..+2 of `seed`.
    pub fn new(config: MagConfig, seed: u64) -> Self {
        let turn =
            Rotation3::from_axis_angle(&Vector3::z_axis(), config.declination_deg.to_radians());
        Self {
            field_ned_gauss: turn * Vector3::from(config.field_ned_gauss),
            config,
            noise: [0, 1, 2].map(|i| GaussianSource::new(seed, streams::MAG_NOISE + i)),
        }
    }

    /// The field with the declination applied, NED, gauss.
    pub fn field_ned_gauss(&self) -> Vector3<f64> {
        self.field_ned_gauss
    }

    /// One sample: the field in FRD plus noise, gauss.
    pub fn sample(&mut self, truth: &TruthSnapshot) -> [f64; 3] {
        let b = truth
            .state
            .att_body_to_ned
            .inverse_transform_vector(&self.field_ned_gauss);
        let s = self.config.noise_sigma_gauss;
        let mut out = [0.0; 3];
        for (i, o) in out.iter_mut().enumerate() {
            *o = b[i] + self.noise[i].normal(0.0, s);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::test_support::truth_at;

    fn quiet() -> MagConfig {
        MagConfig {
            noise_sigma_gauss: 0.0,
            ..MagConfig::default()
        }
    }

    #[test]
    fn heading_east_sees_north_field_on_minus_body_y() {
        let mut m = Mag::new(quiet(), 1);
        let t = truth_at(
            0,
            1.0,
            [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            [0.0; 3],
            [0.0; 3],
        );
        let b = m.sample(&t);
        assert!(b[0].abs() < 1e-12 && (b[1] + 0.21).abs() < 1e-12 && (b[2] - 0.43).abs() < 1e-12);
    }

    #[test]
    fn declination_turns_the_horizontal_field_east() {
        let cfg = MagConfig {
            declination_deg: 90.0,
            ..quiet()
        };
        let f = Mag::new(cfg, 1).field_ned_gauss();
        assert!(f.x.abs() < 1e-12 && (f.y - 0.21).abs() < 1e-12 && (f.z - 0.43).abs() < 1e-12);
    }

    #[test]
    fn noise_has_sigma_0_005_gauss() {
        let mut m = Mag::new(MagConfig::default(), 4);
        let t = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let xs: Vec<f64> = (0..20_000).map(|_| m.sample(&t)[0] - 0.21).collect();
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((sd / 0.005 - 1.0).abs() < 0.05, "σ {sd}");
    }
}
