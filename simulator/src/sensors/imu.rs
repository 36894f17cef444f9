//! Accelerometer and gyro, sampled every control step.
//!
//! reading = truth + bias(t) + turn-on bias + white noise, clipped to the range, per axis:
//! - truth: the specific force of the rigid body (FRD, m/s²) and its body rates (rad/s);
//! - white noise σ_d = ND/√dt = ND·√rate per sample (ND the noise density);
//! - bias: Gauss–Markov, b ← φ·b + σ_bd·n with φ = e^(−dt/τ) and
//!   σ_bd = √(−σ_b²·τ/2·(e^(−2dt/τ) − 1)) (σ_b the random walk; RotorS / PX4 Gazebo
//!   `addNoise`, Maybeck 4-114). For t ≪ τ it grows like σ_b·√t.
//! - turn-on bias: one N(0, σ_on²) draw per axis at start.
//!
//! Defaults: white noise of the IIM42653 (PX4 Gazebo Classic 2025), bias walk of the
//! ADIS16448 (RotorS), turn-on σ an engineering choice, range ±16 g / ±2000 °/s (PX4's
//! simulated IMU FIFO); see `docs/simulator.md`.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::{ImuReading, TruthSnapshot, streams};
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// IMU parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// False makes the IMU ideal (truth, no noise, bias or clipping): it cannot be absent,
    /// since `HIL_SENSOR` carries the lockstep clock.
    pub enabled: bool,
    /// Accelerometer white-noise density, m/s²/√Hz.
    pub accel_noise_density_m_s2_sqrt_hz: f64,
    /// Gyro white-noise density, rad/s/√Hz.
    pub gyro_noise_density_rad_s_sqrt_hz: f64,
    /// Accelerometer bias random walk, m/s³/√Hz.
    pub accel_bias_random_walk_m_s3_sqrt_hz: f64,
    /// Accelerometer bias correlation time, s.
    pub accel_bias_correlation_time_s: f64,
    /// Gyro bias random walk, rad/s²/√Hz.
    pub gyro_bias_random_walk_rad_s2_sqrt_hz: f64,
    /// Gyro bias correlation time, s.
    pub gyro_bias_correlation_time_s: f64,
    /// σ of the accelerometer turn-on bias, m/s².
    pub accel_turn_on_bias_sigma_m_s2: f64,
    /// σ of the gyro turn-on bias, rad/s.
    pub gyro_turn_on_bias_sigma_rad_s: f64,
    /// Accelerometer range (readings clipped to ±range), m/s².
    pub accel_range_m_s2: f64,
    /// Gyro range (readings clipped to ±range), rad/s.
    pub gyro_range_rad_s: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            accel_noise_density_m_s2_sqrt_hz: 6.37e-3,
            gyro_noise_density_rad_s_sqrt_hz: 8.7266e-4,
            accel_bias_random_walk_m_s3_sqrt_hz: 6.0e-3,
            accel_bias_correlation_time_s: 300.0,
            gyro_bias_random_walk_rad_s2_sqrt_hz: 3.879e-5,
            gyro_bias_correlation_time_s: 1000.0,
            accel_turn_on_bias_sigma_m_s2: 0.02,
            gyro_turn_on_bias_sigma_rad_s: 0.003,
            accel_range_m_s2: 156.9064,
            gyro_range_rad_s: 34.906585,
        }
    }
}

impl ImuConfig {
    /// Range checks; keys are named `sensors.imu.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        let k = |s: &str| format!("sensors.imu.{s}");
        v.non_negative(
            &k("accel_noise_density_m_s2_sqrt_hz"),
            self.accel_noise_density_m_s2_sqrt_hz,
        )?;
        v.non_negative(
            &k("gyro_noise_density_rad_s_sqrt_hz"),
            self.gyro_noise_density_rad_s_sqrt_hz,
        )?;
        v.non_negative(
            &k("accel_bias_random_walk_m_s3_sqrt_hz"),
            self.accel_bias_random_walk_m_s3_sqrt_hz,
        )?;
        v.positive(
            &k("accel_bias_correlation_time_s"),
            self.accel_bias_correlation_time_s,
        )?;
        v.non_negative(
            &k("gyro_bias_random_walk_rad_s2_sqrt_hz"),
            self.gyro_bias_random_walk_rad_s2_sqrt_hz,
        )?;
        v.positive(
            &k("gyro_bias_correlation_time_s"),
            self.gyro_bias_correlation_time_s,
        )?;
        v.non_negative(
            &k("accel_turn_on_bias_sigma_m_s2"),
            self.accel_turn_on_bias_sigma_m_s2,
        )?;
        v.non_negative(
            &k("gyro_turn_on_bias_sigma_rad_s"),
            self.gyro_turn_on_bias_sigma_rad_s,
        )?;
        v.positive(&k("accel_range_m_s2"), self.accel_range_m_s2)?;
        v.positive(&k("gyro_range_rad_s"), self.gyro_range_rad_s)
    }
}

/// Discretised noise of one three-axis instrument.
#[derive(Debug, Clone)]
struct Channel {
    sigma_d: f64,
    phi: f64,
    sigma_bd: f64,
    range: f64,
    bias: Vector3<f64>,
    turn_on: Vector3<f64>,
    noise: [GaussianSource; 3],
    walk: [GaussianSource; 3],
}

impl Channel {
    #[allow(clippy::too_many_arguments)]
    fn new(
        density: f64,
        walk: f64,
        tau_s: f64,
        range: f64,
        turn_on: Vector3<f64>,
        dt_s: f64,
        seed: u64,
        noise_stream: u64,
        walk_stream: u64,
    ) -> Self {
        Self {
            sigma_d: density / dt_s.sqrt(),
            phi: (-dt_s / tau_s).exp(),
            sigma_bd: (-walk * walk * tau_s / 2.0 * (-2.0 * dt_s / tau_s).exp_m1()).sqrt(),
            range,
            bias: Vector3::zeros(),
            turn_on,
            noise: [0, 1, 2].map(|i| GaussianSource::new(seed, noise_stream + i)),
            walk: [0, 1, 2].map(|i| GaussianSource::new(seed, walk_stream + i)),
        }
    }

    fn measure(&mut self, truth: Vector3<f64>) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (i, o) in out.iter_mut().enumerate() {
            self.bias[i] = self.phi * self.bias[i] + self.sigma_bd * self.walk[i].standard_normal();
            let noisy = truth[i]
                + self.bias[i]
                + self.turn_on[i]
                + self.sigma_d * self.noise[i].standard_normal();
            *o = if noisy.is_finite() {
                noisy.clamp(-self.range, self.range)
            } else {
                0.0
            };
        }
        out
    }
}

/// The IMU: accelerometer and gyro with white noise, drifting and turn-on biases.
#[derive(Debug, Clone)]
pub struct Imu {
    config: ImuConfig,
    accel: Channel,
    gyro: Channel,
}

impl Imu {
    /// An IMU sampled every `sample_period_s` (s), noise from streams of `seed`
    /// ([`streams::ACCEL_NOISE`] … [`streams::TURN_ON_BIAS`]).
    pub fn new(config: ImuConfig, seed: u64, sample_period_s: f64) -> Self {
        let mut on = GaussianSource::new(seed, streams::TURN_ON_BIAS);
        let accel_on =
            Vector3::from_fn(|_, _| on.normal(0.0, config.accel_turn_on_bias_sigma_m_s2));
        let gyro_on = Vector3::from_fn(|_, _| on.normal(0.0, config.gyro_turn_on_bias_sigma_rad_s));
        Self {
            accel: Channel::new(
                config.accel_noise_density_m_s2_sqrt_hz,
                config.accel_bias_random_walk_m_s3_sqrt_hz,
                config.accel_bias_correlation_time_s,
                config.accel_range_m_s2,
                accel_on,
                sample_period_s,
                seed,
                streams::ACCEL_NOISE,
                streams::ACCEL_BIAS_WALK,
            ),
            gyro: Channel::new(
                config.gyro_noise_density_rad_s_sqrt_hz,
                config.gyro_bias_random_walk_rad_s2_sqrt_hz,
                config.gyro_bias_correlation_time_s,
                config.gyro_range_rad_s,
                gyro_on,
                sample_period_s,
                seed,
                streams::GYRO_NOISE,
                streams::GYRO_BIAS_WALK,
            ),
            config,
        }
    }

    /// Per-sample white-noise σ of the accelerometer, m/s².
    pub fn accel_sigma_m_s2(&self) -> f64 {
        self.accel.sigma_d
    }

    /// Per-sample white-noise σ of the gyro, rad/s.
    pub fn gyro_sigma_rad_s(&self) -> f64 {
        self.gyro.sigma_d
    }

    /// Current accelerometer bias (drift + turn-on), FRD, m/s².
    pub fn accel_bias_frd_m_s2(&self) -> Vector3<f64> {
        self.accel.bias + self.accel.turn_on
    }

    /// Current gyro bias (drift + turn-on), FRD, rad/s.
    pub fn gyro_bias_frd_rad_s(&self) -> Vector3<f64> {
        self.gyro.bias + self.gyro.turn_on
    }

    /// One sample of the truth; advances the biases by one sample period.
    pub fn sample(&mut self, truth: &TruthSnapshot) -> ImuReading {
        let f = truth.specific_force_frd_m_s2;
        let w = truth.state.rate_frd_rad_s;
        if !self.config.enabled {
            return ImuReading {
                accel_frd_m_s2: f.into(),
                gyro_frd_rad_s: w.into(),
            };
        }
        ImuReading {
            accel_frd_m_s2: self.accel.measure(f),
            gyro_frd_rad_s: self.gyro.measure(w),
        }
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::sensors::test_support::truth_at;

    const DT: f64 = 0.005;

    fn no_bias() -> ImuConfig {
        ImuConfig {
            accel_bias_random_walk_m_s3_sqrt_hz: 0.0,
            gyro_bias_random_walk_rad_s2_sqrt_hz: 0.0,
            accel_turn_on_bias_sigma_m_s2: 0.0,
            gyro_turn_on_bias_sigma_rad_s: 0.0,
            ..ImuConfig::default()
        }
    }

    fn stats(xs: &[f64]) -> (f64, f64) {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    #[test]
    fn at_rest_reads_minus_g_on_z_with_the_density_times_root_rate_sigma() {
        let mut imu = Imu::new(no_bias(), 9, DT);
        let truth = truth_at(0, 0.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let n = 20_000;
        let samples: Vec<ImuReading> = (0..n).map(|_| imu.sample(&truth)).collect();
        let sigma_a = 6.37e-3 * 200f64.sqrt(); // 0.0901 m/s²
        let sigma_g = 8.7266e-4 * 200f64.sqrt(); // 0.01234 rad/s
        assert!((imu.accel_sigma_m_s2() - sigma_a).abs() < 1e-12);
        let expected = [0.0, 0.0, -9.81];
        for i in 0..3 {
            let (m, s) = stats(
                &samples
                    .iter()
                    .map(|r| r.accel_frd_m_s2[i])
                    .collect::<Vec<_>>(),
            );
            assert!(
                (m - expected[i]).abs() < 4.0 * sigma_a / (n as f64).sqrt(),
                "accel {i} mean {m}"
            );
            assert!((s / sigma_a - 1.0).abs() < 0.1, "accel {i} σ {s}");
            let (m, s) = stats(
                &samples
                    .iter()
                    .map(|r| r.gyro_frd_rad_s[i])
                    .collect::<Vec<_>>(),
            );
            assert!(
                m.abs() < 4.0 * sigma_g / (n as f64).sqrt(),
                "gyro {i} mean {m}"
            );
            assert!((s / sigma_g - 1.0).abs() < 0.1, "gyro {i} σ {s}");
        }
    }

    #[test]
    fn with_default_biases_the_mean_stays_within_four_sigma_of_minus_g() {
        // The mean of 2000 samples (10 s) moves by the turn-on bias (σ 0.02 m/s²), the drift
        // (σ ≈ 6e-3·√10 m/s²) and the white noise of the mean.
        let mut imu = Imu::new(ImuConfig::default(), 2, DT);
        let truth = truth_at(0, 0.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let n = 2000;
        let z: Vec<f64> = (0..n)
            .map(|_| imu.sample(&truth).accel_frd_m_s2[2])
            .collect();
        let (m, _) = stats(&z);
        let sigma_mean = (0.02f64.powi(2)
            + 6.0e-3f64.powi(2) * 10.0
            + (6.37e-3 * 200f64.sqrt()).powi(2) / n as f64)
            .sqrt();
        assert!((m + 9.81).abs() < 4.0 * sigma_mean, "mean {m}");
    }

    #[test]
    fn gyro_bias_random_walk_grows_like_sigma_root_t() {
        let cfg = ImuConfig {
            gyro_turn_on_bias_sigma_rad_s: 0.0,
            ..ImuConfig::default()
        };
        let truth = truth_at(0, 0.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let (t1, t2) = (25.0, 100.0);
        let (k1, k2) = ((t1 / DT) as usize, (t2 / DT) as usize);
        let mut at1 = Vec::new();
        let mut at2 = Vec::new();
        for seed in 0..150 {
            let mut imu = Imu::new(cfg, seed, DT);
            for k in 1..=k2 {
                imu.sample(&truth);
                if k == k1 {
                    at1.extend(imu.gyro_bias_frd_rad_s().iter());
                }
            }
            at2.extend(imu.gyro_bias_frd_rad_s().iter());
        }
        let rms = |xs: &[f64]| (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        let sigma_b = 3.879e-5;
        let (r1, r2) = (rms(&at1), rms(&at2));
        assert!(
            (r1 / (sigma_b * t1.sqrt()) - 1.0).abs() < 0.15,
            "rms at 25 s {r1}"
        );
        assert!(
            (r2 / (sigma_b * t2.sqrt()) - 1.0).abs() < 0.15,
            "rms at 100 s {r2}"
        );
        assert!((r2 / r1 - 2.0).abs() < 0.3, "growth {}", r2 / r1);
    }

    #[test]
    fn readings_clip_at_16_g_and_2000_deg_per_s() {
        let mut imu = Imu::new(ImuConfig::default(), 1, DT);
        let mut truth = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [50.0, -50.0, 0.0]);
        truth.specific_force_frd_m_s2 = Vector3::new(0.0, 0.0, -400.0);
        let r = imu.sample(&truth);
        assert_eq!(r.accel_frd_m_s2[2], -156.9064);
        assert_eq!(r.gyro_frd_rad_s[0], 34.906585);
        assert_eq!(r.gyro_frd_rad_s[1], -34.906585);
    }

    #[test]
    fn disabled_imu_is_ideal() {
        let cfg = ImuConfig {
            enabled: false,
            ..ImuConfig::default()
        };
        let mut imu = Imu::new(cfg, 1, DT);
        let truth = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.1, 0.2, 0.3]);
        let r = imu.sample(&truth);
        assert_eq!(r.accel_frd_m_s2, [0.0, 0.0, -9.81]);
        assert_eq!(r.gyro_frd_rad_s, [0.1, 0.2, 0.3]);
    }
}
