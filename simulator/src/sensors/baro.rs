//! Barometer: the Table 3 atmosphere at the truth height plus white noise, the pressure
//! altitude of the noisy pressure, and a fixed temperature.
//!
//! Defaults: 50 Hz and σ 1 Pa (PX4 Gazebo Classic), temperature 15 °C.

use serde::{Deserialize, Serialize};

use super::{BaroReading, TruthSnapshot, streams};
use crate::environment::atmosphere::Atmosphere;
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// Barometer parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaroConfig {
    /// False: no barometer samples.
    pub enabled: bool,
    /// Sample rate, Hz (a whole number of control steps per sample).
    pub rate_hz: f64,
    /// White noise on the pressure, Pa.
    pub noise_sigma_pa: f64,
    /// Reported temperature, °C.
    pub temperature_c: f64,
}

impl Default for BaroConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 50.0,
            noise_sigma_pa: 1.0,
            temperature_c: 15.0,
        }
    }
}

impl BaroConfig {
    /// Range checks; keys are named `sensors.baro.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        v.positive("sensors.baro.rate_hz", self.rate_hz)?;
        v.non_negative("sensors.baro.noise_sigma_pa", self.noise_sigma_pa)?;
        v.finite("sensors.baro.temperature_c", self.temperature_c)
    }
}

/// The barometer.
#[derive(Debug, Clone)]
pub struct Baro {
    config: BaroConfig,
    atmosphere: Atmosphere,
    noise: GaussianSource,
}

impl Baro {
    /// A barometer in `atmosphere`, noise from stream [`streams::BARO_NOISE`] of `seed`.
    pub fn new(config: BaroConfig, atmosphere: Atmosphere, seed: u64) -> Self {
        Self {
            config,
            atmosphere,
            noise: GaussianSource::new(seed, streams::BARO_NOISE),
        }
    }

    /// One sample at the truth's height above home.
    pub fn sample(&mut self, truth: &TruthSnapshot) -> BaroReading {
        let p = self.atmosphere.pressure_pa(truth.height_m())
            + self.noise.normal(0.0, self.config.noise_sigma_pa);
        BaroReading {
            pressure_pa: p,
            pressure_alt_m: self.atmosphere.pressure_altitude_m(p),
            temperature_c: self.config.temperature_c,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::environment::atmosphere::AtmosphereConfig;
    use crate::sensors::test_support::truth_at;

    fn baro(sigma: f64) -> Baro {
        let cfg = BaroConfig {
            noise_sigma_pa: sigma,
            ..BaroConfig::default()
        };
        Baro::new(
            cfg,
            Atmosphere::new(AtmosphereConfig::default(), 9.81, 488.0),
            1,
        )
    }

    #[test]
    fn pressure_falls_11_6_pa_per_metre() {
        let mut b = baro(0.0);
        let p0 = b.sample(&truth_at(0, 0.0, [0.0; 3], [0.0; 3], [0.0; 3]));
        let p1 = b.sample(&truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.0; 3]));
        let p10 = b.sample(&truth_at(0, 10.0, [0.0; 3], [0.0; 3], [0.0; 3]));
        assert_eq!(p0.pressure_pa, 101_300.0);
        assert!((p0.pressure_pa - p1.pressure_pa - 1.184 * 9.81).abs() < 1e-9);
        assert!((p0.pressure_pa - p10.pressure_pa - 116.1504).abs() < 1e-6);
        assert!((p0.pressure_alt_m - 488.0).abs() < 1e-9);
        assert!((p10.pressure_alt_m - 488.0 - 9.67).abs() < 0.02, "{p10:?}");
        assert_eq!(p1.temperature_c, 15.0);
    }

    #[test]
    fn noise_has_sigma_1_pa() {
        let mut b = baro(1.0);
        let t = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let mean_p = 101_300.0 - 11.61504;
        let xs: Vec<f64> = (0..20_000)
            .map(|_| b.sample(&t).pressure_pa - mean_p)
            .collect();
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((sd - 1.0).abs() < 0.05, "σ {sd}");
    }
}
