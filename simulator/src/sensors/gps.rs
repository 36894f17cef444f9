//! GNSS: the truth of `delay_s` ago (a delay line), plus white noise, as latitude,
//! longitude and altitude from a flat-earth conversion around the home.
//!
//! Defaults: 10 Hz, 100 ms delay, σ 0.3 m horizontal, 0.5 m vertical, 0.05 m/s velocity
//! (engineering choices inside the range of PX4's simulators, `spec/simulator.md` §5),
//! eph/epv reported as those σ, 3-D fix, 10 satellites; home at PX4 SITL's default
//! (47.397742°, 8.545594°, 488 m). Until `delay_s` of history exists the oldest truth
//! (the start state) is reported.

use std::collections::VecDeque;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{GpsReading, TruthSnapshot, streams};
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// Earth radius of the flat-earth conversion, m (the mean radius).
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Where z_ned = 0 and the NED origin are on the Earth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HomeConfig {
    /// Latitude of the NED origin, degrees.
    pub lat_deg: f64,
    /// Longitude of the NED origin, degrees.
    pub lon_deg: f64,
    /// Altitude of the ground (z_ned = 0), m MSL.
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

/// A position on the Earth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Geodetic {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude, m MSL.
    pub alt_amsl_m: f64,
}

impl HomeConfig {
    /// Range checks; keys are named `home.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        if !(self.lat_deg.is_finite() && self.lat_deg.abs() < 89.0) {
            return Err(v.fail("home.lat_deg", "must be a latitude within ±89 degrees"));
        }
        v.finite("home.lon_deg", self.lon_deg)?;
        v.finite("home.alt_amsl_m", self.alt_amsl_m)
    }

    /// The position `pos_ned_m` (NED, m, from the home) on the Earth (flat-earth around the
    /// home: north/R and east/(R·cos lat0) as angles).
    pub fn geodetic(&self, pos_ned_m: &Vector3<f64>) -> Geodetic {
        let lat0 = self.lat_deg.to_radians();
        Geodetic {
            lat_deg: self.lat_deg + (pos_ned_m.x / EARTH_RADIUS_M).to_degrees(),
            lon_deg: self.lon_deg + (pos_ned_m.y / (EARTH_RADIUS_M * lat0.cos())).to_degrees(),
            alt_amsl_m: self.alt_amsl_m - pos_ned_m.z,
        }
    }
}

/// GNSS parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    /// False: no GNSS fixes.
    pub enabled: bool,
    /// Fix rate, Hz (a whole number of control steps per fix).
    pub rate_hz: f64,
    /// Age of the truth each fix reports, s.
    pub delay_s: f64,
    /// White noise on north and east, m (also reported as eph).
    pub horizontal_sigma_m: f64,
    /// White noise on down, m (also reported as epv).
    pub vertical_sigma_m: f64,
    /// White noise on each velocity component, m/s.
    pub velocity_sigma_m_s: f64,
    /// Reported fix type (3 = 3-D).
    pub fix_type: u8,
    /// Reported satellites in use.
    pub satellites: u8,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 10.0,
            delay_s: 0.1,
            horizontal_sigma_m: 0.3,
            vertical_sigma_m: 0.5,
            velocity_sigma_m_s: 0.05,
            fix_type: 3,
            satellites: 10,
        }
    }
}

impl GpsConfig {
    /// Range checks; keys are named `sensors.gps.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        v.positive("sensors.gps.rate_hz", self.rate_hz)?;
        v.non_negative("sensors.gps.delay_s", self.delay_s)?;
        if self.delay_s > 10.0 {
            return Err(v.fail("sensors.gps.delay_s", "must be at most 10 s"));
        }
        v.non_negative("sensors.gps.horizontal_sigma_m", self.horizontal_sigma_m)?;
        v.non_negative("sensors.gps.vertical_sigma_m", self.vertical_sigma_m)?;
        v.non_negative("sensors.gps.velocity_sigma_m_s", self.velocity_sigma_m_s)?;
        if self.fix_type > 6 {
            return Err(v.fail("sensors.gps.fix_type", "must be a GPS_FIX_TYPE, 0..=6"));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy)]
struct Record {
    time_us: u64,
    pos_ned_m: Vector3<f64>,
    vel_ned_m_s: Vector3<f64>,
}

/// The GNSS receiver with its delay line.
#[derive(Debug, Clone)]
pub struct Gps {
    config: GpsConfig,
    home: HomeConfig,
    delay_us: u64,
    history: VecDeque<Record>,
    pos_noise: [GaussianSource; 3],
    vel_noise: [GaussianSource; 3],
}

impl Gps {
    /// A receiver around `home`, noise from streams [`streams::GPS_POS_NOISE`]..+5 of `seed`.
    pub fn new(config: GpsConfig, home: HomeConfig, seed: u64) -> Self {
        Self {
            delay_us: (config.delay_s * 1e6).round() as u64,
            config,
            home,
            history: VecDeque::new(),
            pos_noise: [0, 1, 2].map(|i| GaussianSource::new(seed, streams::GPS_POS_NOISE + i)),
            vel_noise: [0, 1, 2].map(|i| GaussianSource::new(seed, streams::GPS_VEL_NOISE + i)),
        }
    }

    /// Put the truth of one control step into the delay line (call every step, in time
    /// order, including the steps with a fix).
    pub fn record(&mut self, truth: &TruthSnapshot) {
        self.history.push_back(Record {
            time_us: truth.time_us,
            pos_ned_m: truth.state.pos_ned_m,
            vel_ned_m_s: truth.state.vel_ned_m_s,
        });
    }

    /// Record `truth` and return the fix that reports the truth of `delay_s` before it.
    pub fn sample(&mut self, truth: &TruthSnapshot) -> GpsReading {
        self.record(truth);
        let target = truth.time_us.saturating_sub(self.delay_us);
        // Drop what no later fix can need: keep the newest record at or before the target.
        while self.history.len() > 1 && self.history[1].time_us <= target {
            self.history.pop_front();
        }
        let r = self.history.front().copied().unwrap_or(Record {
            time_us: truth.time_us,
            pos_ned_m: truth.state.pos_ned_m,
            vel_ned_m_s: truth.state.vel_ned_m_s,
        });
        let c = &self.config;
        let sigma = [
            c.horizontal_sigma_m,
            c.horizontal_sigma_m,
            c.vertical_sigma_m,
        ];
        let mut pos = r.pos_ned_m;
        let mut vel = r.vel_ned_m_s;
        for i in 0..3 {
            pos[i] += self.pos_noise[i].normal(0.0, sigma[i]);
            vel[i] += self.vel_noise[i].normal(0.0, c.velocity_sigma_m_s);
        }
        let g = self.home.geodetic(&pos);
        GpsReading {
            fix_type: c.fix_type,
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_amsl_m: g.alt_amsl_m,
            vel_ned_m_s: vel.into(),
            eph_m: c.horizontal_sigma_m,
            epv_m: c.vertical_sigma_m,
            satellites: c.satellites,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::test_support::truth_at;

    #[test]
    fn flat_earth_conversion_is_one_degree_per_111_km_north() {
        let home = HomeConfig::default();
        let g = home.geodetic(&Vector3::new(111_194.9, 0.0, -10.0));
        assert!((g.lat_deg - home.lat_deg - 1.0).abs() < 1e-6, "{g:?}");
        assert_eq!(g.alt_amsl_m, 498.0);
        let e = home.geodetic(&Vector3::new(0.0, 1000.0, 0.0));
        let expected = (1000.0 / (EARTH_RADIUS_M * 47.397742f64.to_radians().cos())).to_degrees();
        assert!((e.lon_deg - home.lon_deg - expected).abs() < 1e-12);
    }

    #[test]
    fn reports_the_position_of_100_ms_earlier() {
        let cfg = GpsConfig {
            horizontal_sigma_m: 0.0,
            vertical_sigma_m: 0.0,
            velocity_sigma_m_s: 0.0,
            ..GpsConfig::default()
        };
        let home = HomeConfig::default();
        let mut gps = Gps::new(cfg, home, 1);
        // Flying north at 2 m/s, 1 m up; a fix every 20 steps of 5 ms.
        let truth = |k: u64| {
            let mut t = truth_at(k * 5000, 1.0, [0.0; 3], [2.0, 0.0, 0.0], [0.0; 3]);
            t.state.pos_ned_m.x = 2.0 * k as f64 * 0.005;
            t
        };
        let mut fixes = Vec::new();
        for k in 0..=200u64 {
            let t = truth(k);
            if k % 20 == 0 {
                fixes.push((k, gps.sample(&t)));
            } else {
                gps.record(&t);
            }
        }
        for (k, fix) in fixes {
            let north_reported = (fix.lat_deg - home.lat_deg).to_radians() * EARTH_RADIUS_M;
            let delayed_k = k.saturating_sub(20);
            let north_expected = 2.0 * delayed_k as f64 * 0.005;
            assert!(
                (north_reported - north_expected).abs() < 1e-6,
                "step {k}: {north_reported} vs {north_expected}"
            );
            assert!((fix.alt_amsl_m - 489.0).abs() < 1e-9);
        }
        assert!(
            gps.history.len() <= 21,
            "delay line grows: {}",
            gps.history.len()
        );
    }

    #[test]
    fn noise_and_reported_accuracy_match_the_config() {
        let mut gps = Gps::new(GpsConfig::default(), HomeConfig::default(), 7);
        let t = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let n = 20_000;
        let mut north = Vec::new();
        let mut down = Vec::new();
        let mut vel = Vec::new();
        let mut last = GpsReading::default();
        for _ in 0..n {
            last = gps.sample(&t);
            north.push((last.lat_deg - 47.397742).to_radians() * EARTH_RADIUS_M);
            down.push(489.0 - last.alt_amsl_m);
            vel.push(last.vel_ned_m_s[0]);
        }
        let rms = |xs: &[f64]| (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((rms(&north) / 0.3 - 1.0).abs() < 0.05);
        assert!((rms(&down) / 0.5 - 1.0).abs() < 0.05);
        assert!((rms(&vel) / 0.05 - 1.0).abs() < 0.05);
        assert_eq!(
            (last.eph_m, last.epv_m, last.fix_type, last.satellites),
            (0.3, 0.5, 3, 10)
        );
    }
}
