//! The perturbation of the paper's §4.2 (`spec/control.md` §5).
//!
//! - x, y, z: a pulse of amplitude 0.025 every 15 s, entered as linear acceleration (m/s²),
//!   modelled on Simulink's Pulse Generator (period 15 s, width 5 % = 0.75 s, phase 0).
//! - φ, θ, ψ: Gaussian noise N(0, 0.08) as angular acceleration (rad/s²), 0.08 read as the
//!   *variance* (Simulink Random Number block), each sample held 0.1 s, one independent
//!   stream per axis.
//!
//! Every interpretation is a field of [`PerturbationConfig`]; the defaults are the spec's.
//! The units can be switched to a force (N, divided by the mass) and a torque (N·m, divided
//! by each axis's inertia).
//! The pulse is applied along +x, +y, +z of the frame the paper writes its plant in, which
//! is NED (its z row is `m z̈ = m g − U1 cθ cφ`), so the z pulse pushes down.

use serde::{Deserialize, Serialize};

use super::Disturbance;
use crate::rng::GaussianSource;

/// How the 0.08 of `N(0, 0.08)` is read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseSpread {
    /// 0.08 is the variance (σ = 0.2828), as in Simulink's Random Number block. Default.
    Variance,
    /// 0.08 is the standard deviation.
    Sigma,
}

/// The unit the pulse amplitude is read in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PulseUnit {
    /// m/s², added to the translational acceleration directly. Default.
    MS2,
    /// N, a force: divided by the truth's mass.
    Newton,
}

/// The unit the attitude noise is read in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoiseUnit {
    /// rad/s², added to the angular acceleration directly. Default.
    RadS2,
    /// N·m, a torque: divided by the truth's inertia about each axis.
    NewtonMetre,
}

/// What the perturbation acts on, to turn forces and torques into accelerations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyScale {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Inertia about roll, pitch, yaw, kg·m².
    pub inertia_kg_m2: [f64; 3],
}

/// Parameters of the §4.2 perturbation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerturbationConfig {
    /// Pulse height on x, y and z, in `pulse_unit`.
    pub pulse_amplitude: f64,
    /// Unit of `pulse_amplitude`.
    pub pulse_unit: PulseUnit,
    /// Pulse period, s.
    pub pulse_period_s: f64,
    /// Time the pulse is high in each period, s.
    pub pulse_width_s: f64,
    /// Delay of the first pulse, s.
    pub pulse_phase_s: f64,
    /// The number written in `N(0, ·)` for φ, θ, ψ: a variance or a σ by `noise_spread`, of a
    /// quantity in `noise_unit`.
    pub attitude_noise: f64,
    /// Unit of the attitude noise.
    pub noise_unit: NoiseUnit,
    /// Whether `attitude_noise` is a variance or a standard deviation.
    pub noise_spread: NoiseSpread,
    /// Hold time of each noise sample, s.
    pub noise_hold_s: f64,
}

impl Default for PerturbationConfig {
    fn default() -> Self {
        Self {
            pulse_amplitude: 0.025,
            pulse_unit: PulseUnit::MS2,
            pulse_period_s: 15.0,
            pulse_width_s: 0.75,
            pulse_phase_s: 0.0,
            attitude_noise: 0.08,
            noise_unit: NoiseUnit::RadS2,
            noise_spread: NoiseSpread::Variance,
            noise_hold_s: 0.1,
        }
    }
}

impl PerturbationConfig {
    /// Standard deviation of the attitude noise, in `noise_unit`.
    pub fn noise_sigma_rad_s2(&self) -> f64 {
        match self.noise_spread {
            NoiseSpread::Variance => self.attitude_noise.max(0.0).sqrt(),
            NoiseSpread::Sigma => self.attitude_noise.abs(),
        }
    }
}

/// The perturbation as a function of simulated time; the noise is drawn from seeded streams.
#[derive(Debug, Clone)]
pub struct PaperPerturbation {
    config: PerturbationConfig,
    pulse_m_s2: f64,
    sigma_rad_s2: [f64; 3],
    streams: [GaussianSource; 3],
    held: [f64; 3],
    held_index: Option<u64>,
}

impl PaperPerturbation {
    /// Stream numbers 100, 101, 102 of `seed` feed φ, θ and ψ. `body` turns force and torque
    /// units into accelerations (unused with the default units).
    pub fn new(config: PerturbationConfig, seed: u64, body: BodyScale) -> Self {
        let sigma = config.noise_sigma_rad_s2();
        let sigma_rad_s2 = match config.noise_unit {
            NoiseUnit::RadS2 => [sigma; 3],
            NoiseUnit::NewtonMetre => body.inertia_kg_m2.map(|i| sigma / i),
        };
        let pulse_m_s2 = match config.pulse_unit {
            PulseUnit::MS2 => config.pulse_amplitude,
            PulseUnit::Newton => config.pulse_amplitude / body.mass_kg,
        };
        Self {
            pulse_m_s2,
            sigma_rad_s2,
            config,
            streams: [
                GaussianSource::new(seed, 100),
                GaussianSource::new(seed, 101),
                GaussianSource::new(seed, 102),
            ],
            held: [0.0; 3],
            held_index: None,
        }
    }

    /// The pulse value at `t_s`, m/s².
    pub fn pulse_m_s2(&self, t_s: f64) -> f64 {
        let c = &self.config;
        let local = t_s - c.pulse_phase_s;
        if local < 0.0 || c.pulse_period_s <= 0.0 {
            return 0.0;
        }
        // A tiny tolerance keeps t = k·period exactly on the rising edge despite rounding.
        let phase = local.rem_euclid(c.pulse_period_s);
        let near_edge = (c.pulse_period_s - phase) < 1e-9 * c.pulse_period_s.max(1.0);
        if phase < c.pulse_width_s || near_edge {
            self.pulse_m_s2
        } else {
            0.0
        }
    }

    /// The disturbance at `t_s`. Call with non-decreasing times: a new noise sample is drawn
    /// each time `t_s` enters a new hold interval.
    pub fn at(&mut self, t_s: f64) -> Disturbance {
        let p = self.pulse_m_s2(t_s);
        let hold = self.config.noise_hold_s;
        let index = if hold > 0.0 {
            ((t_s / hold) + 1e-9).floor().max(0.0) as u64
        } else {
            0
        };
        if self.held_index != Some(index) {
            for ((h, s), sigma) in self
                .held
                .iter_mut()
                .zip(self.streams.iter_mut())
                .zip(self.sigma_rad_s2)
            {
                *h = s.normal(0.0, sigma);
            }
            self.held_index = Some(index);
        }
        Disturbance {
            lin_acc_ned_m_s2: [p, p, p],
            ang_acc_rad_s2: self.held,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAMBO: BodyScale = BodyScale {
        mass_kg: 0.063,
        inertia_kg_m2: [5.82857e-5, 7.16914e-5, 1.0e-4],
    };

    #[test]
    fn force_and_torque_units_are_divided_by_mass_and_inertia() {
        let cfg = PerturbationConfig {
            pulse_unit: PulseUnit::Newton,
            noise_unit: NoiseUnit::NewtonMetre,
            noise_spread: NoiseSpread::Sigma,
            attitude_noise: 1e-5,
            ..PerturbationConfig::default()
        };
        let p = PaperPerturbation::new(cfg, 1, MAMBO);
        assert!((p.pulse_m_s2(0.1) - 0.025 / 0.063).abs() < 1e-15);
        assert!((p.sigma_rad_s2[2] - 1e-5 / 1.0e-4).abs() < 1e-15);
        assert!((p.sigma_rad_s2[0] - 1e-5 / 5.82857e-5).abs() < 1e-12);
    }

    #[test]
    fn pulse_is_high_for_the_first_five_percent_of_each_period() {
        let p = PaperPerturbation::new(PerturbationConfig::default(), 1, MAMBO);
        for &(t, high) in &[
            (0.0, true),
            (0.74, true),
            (0.76, false),
            (7.0, false),
            (15.0, true),
            (15.7, true),
            (15.8, false),
            (30.2, true),
            (45.5, true),
            (46.0, false),
        ] {
            assert_eq!(p.pulse_m_s2(t) > 0.0, high, "t = {t}");
        }
        assert_eq!(p.pulse_m_s2(0.1), 0.025);
    }

    #[test]
    fn noise_is_held_for_a_tenth_of_a_second_and_has_variance_0_08() {
        let mut p = PaperPerturbation::new(PerturbationConfig::default(), 3, MAMBO);
        let a = p.at(0.0).ang_acc_rad_s2;
        let b = p.at(0.095).ang_acc_rad_s2;
        let c = p.at(0.1).ang_acc_rad_s2;
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mut xs = Vec::new();
        for k in 0..20_000 {
            xs.push(p.at(k as f64 * 0.1).ang_acc_rad_s2[0]);
        }
        let var = xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64;
        assert!((var - 0.08).abs() < 0.004, "variance {var}");
    }

    #[test]
    fn same_seed_same_noise_other_seed_other_noise() {
        let mut a = PaperPerturbation::new(PerturbationConfig::default(), 5, MAMBO);
        let mut b = PaperPerturbation::new(PerturbationConfig::default(), 5, MAMBO);
        let mut c = PaperPerturbation::new(PerturbationConfig::default(), 6, MAMBO);
        let (da, db, dc) = (a.at(1.0), b.at(1.0), c.at(1.0));
        assert_eq!(da, db);
        assert_ne!(da.ang_acc_rad_s2, dc.ang_acc_rad_s2);
    }
}
