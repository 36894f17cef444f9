//! The atmosphere of the paper's Table 3, with the home (z_ned = 0) as its reference level.
//!
//! - T = 288 K, a = 340 m/s, ρ = 1.184 kg/m³, P0 = 101.3e3 Pa at the home altitude.
//! - Static pressure at height h above home (h = −z_ned, m): P = P0 − ρ·g·h, the
//!   hydrostatic law with constant density (11.6 Pa/m with g = 9.81 m/s²).
//! - Pressure altitude (m MSL) uses the ICAO standard atmosphere
//!   h_std(p) = (T0/L)·(1 − (p/p_std)^(R·L/(g0·M))), referenced so that the home pressure
//!   reads the home altitude: alt = home_alt + h_std(p) − h_std(P0) (a QNH setting).
//!   Near the ground the standard formula climbs 1/(1.225·9.80665) = 0.0832 m per Pa, so one
//!   geometric metre reads 0.967 m of pressure altitude: the two models differ by 3.4 %.

use serde::{Deserialize, Serialize};

/// ICAO standard sea-level pressure, Pa.
pub const STD_PRESSURE_PA: f64 = 101_325.0;
/// ICAO standard sea-level temperature, K.
pub const STD_TEMPERATURE_K: f64 = 288.15;
/// ICAO tropospheric lapse rate, K/m.
pub const STD_LAPSE_RATE_K_M: f64 = 0.0065;
/// Exponent R·L/(g0·M) of the standard-atmosphere pressure law (dimensionless).
pub const STD_PRESSURE_EXPONENT: f64 = 0.190_263;

/// Atmosphere parameters (paper Table 3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtmosphereConfig {
    /// Air temperature, K.
    pub temperature_k: f64,
    /// Speed of sound, m/s.
    pub speed_of_sound_m_s: f64,
    /// Static pressure at the home altitude (z_ned = 0), Pa.
    pub pressure_home_pa: f64,
    /// Air density, kg/m³ (constant with height).
    pub density_kg_m3: f64,
}

impl Default for AtmosphereConfig {
    fn default() -> Self {
        Self {
            temperature_k: 288.0,
            speed_of_sound_m_s: 340.0,
            pressure_home_pa: 101.3e3,
            density_kg_m3: 1.184,
        }
    }
}

/// Pressure altitude of `pressure_pa` (Pa) in the ICAO standard atmosphere, m MSL.
pub fn standard_pressure_altitude_m(pressure_pa: f64) -> f64 {
    let ratio = (pressure_pa / STD_PRESSURE_PA).max(0.0);
    STD_TEMPERATURE_K / STD_LAPSE_RATE_K_M * (1.0 - ratio.powf(STD_PRESSURE_EXPONENT))
}

/// The atmosphere around the home: pressure with height and its pressure altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Atmosphere {
    config: AtmosphereConfig,
    gravity_m_s2: f64,
    home_alt_amsl_m: f64,
    home_std_alt_m: f64,
}

impl Atmosphere {
    /// The atmosphere of `config` under gravity `gravity_m_s2` (m/s²), the home being at
    /// `home_alt_amsl_m` (m MSL).
    pub fn new(config: AtmosphereConfig, gravity_m_s2: f64, home_alt_amsl_m: f64) -> Self {
        Self {
            config,
            gravity_m_s2,
            home_alt_amsl_m,
            home_std_alt_m: standard_pressure_altitude_m(config.pressure_home_pa),
        }
    }

    /// The parameters.
    pub fn config(&self) -> &AtmosphereConfig {
        &self.config
    }

    /// Static pressure at `height_m` above home, Pa: P0 − ρ·g·h.
    pub fn pressure_pa(&self, height_m: f64) -> f64 {
        self.config.pressure_home_pa - self.config.density_kg_m3 * self.gravity_m_s2 * height_m
    }

    /// Pressure altitude of `pressure_pa` (Pa), m MSL, referenced so that the home pressure
    /// reads the home altitude.
    pub fn pressure_altitude_m(&self, pressure_pa: f64) -> f64 {
        self.home_alt_amsl_m + standard_pressure_altitude_m(pressure_pa) - self.home_std_alt_m
    }

    /// Air temperature, °C.
    pub fn temperature_c(&self) -> f64 {
        self.config.temperature_k - 273.15
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pressure_falls_by_rho_g_per_metre_from_the_home_pressure() {
        let a = Atmosphere::new(AtmosphereConfig::default(), 9.81, 488.0);
        assert_eq!(a.pressure_pa(0.0), 101_300.0);
        let per_metre = a.pressure_pa(0.0) - a.pressure_pa(1.0);
        assert!((per_metre - 11.615_04).abs() < 1e-9, "{per_metre}");
    }

    #[test]
    fn standard_formula_gives_known_altitudes() {
        assert!(standard_pressure_altitude_m(STD_PRESSURE_PA).abs() < 1e-9);
        // ICAO table: 89 874.6 Pa at 1000 m, 79 495.2 Pa at 2000 m.
        assert!((standard_pressure_altitude_m(89_874.6) - 1000.0).abs() < 0.5);
        assert!((standard_pressure_altitude_m(79_495.2) - 2000.0).abs() < 1.0);
    }

    #[test]
    fn home_pressure_reads_home_altitude_and_one_metre_reads_0_967_m() {
        let a = Atmosphere::new(AtmosphereConfig::default(), 9.81, 488.0);
        assert!((a.pressure_altitude_m(a.pressure_pa(0.0)) - 488.0).abs() < 1e-9);
        let climb = a.pressure_altitude_m(a.pressure_pa(1.0)) - 488.0;
        assert!((climb - 0.967).abs() < 0.002, "{climb}");
    }
}
