//! The down-facing optical-flow camera, integrated between samples.
//!
//! Each control step adds, over its length dt, the flow rates seen at the end of the step
//! (PX4 / MAVLink `HIL_OPTICAL_FLOW` convention, sensor axes = FRD body axes):
//! `flow_x += (p − vy/h)·dt`, `flow_y += (q + vx/h)·dt`, with (vx, vy) the FRD body
//! velocity, (p, q) the true body rates and h the distance along the optical axis (the
//! sonar's truth distance, [`super::sonar::distance_to_ground_m`]); the noisy gyro rates of
//! the same steps are integrated beside them. At each sample the mean flow rate gets white
//! noise of σ 0.05 rad/s (SIH), i.e. `N(0, σ)·T` is added to each integral over T.
//!
//! Quality is 255 when every step of the interval had 0.05 m ≤ h ≤ 30 m (PX4 SIH's range;
//! the sonar's ends at 4 m) and the vehicle off
//! the ground, else 0, and then the flow integrals are 0 (the gyro integrals are kept).
//! Default rate 25 Hz (40 ms, an engineering choice between SIH's 12 Hz and Gazebo's 20 Hz).

use serde::{Deserialize, Serialize};

use super::sonar::distance_to_ground_m;
use super::{FlowReading, TruthSnapshot, streams};
use crate::rng::GaussianSource;
use config_loader::{ConfigError, Validator};

/// Optical-flow parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlowConfig {
    /// False: no flow samples.
    pub enabled: bool,
    /// Sample rate, Hz (a whole number of control steps per sample).
    pub rate_hz: f64,
    /// White noise on the mean flow rate of each sample, rad/s.
    pub noise_sigma_rad_s: f64,
    /// Shortest distance with a valid image, m.
    pub min_distance_m: f64,
    /// Longest distance with a valid image, m.
    pub max_distance_m: f64,
}

impl Default for FlowConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 25.0,
            noise_sigma_rad_s: 0.02,
            min_distance_m: 0.05,
            max_distance_m: 30.0,
        }
    }
}

impl FlowConfig {
    /// Range checks; keys are named `sensors.flow.<key>`.
    pub fn validate(&self, v: &Validator) -> Result<(), ConfigError> {
        v.positive("sensors.flow.rate_hz", self.rate_hz)?;
        v.non_negative("sensors.flow.noise_sigma_rad_s", self.noise_sigma_rad_s)?;
        v.non_negative("sensors.flow.min_distance_m", self.min_distance_m)?;
        v.ordered(
            "sensors.flow.max_distance_m",
            self.min_distance_m,
            self.max_distance_m,
        )
    }
}

/// The optical-flow sensor.
#[derive(Debug, Clone)]
pub struct Flow {
    config: FlowConfig,
    flow_rad: [f64; 2],
    gyro_rad: [f64; 2],
    time_s: f64,
    valid: bool,
    noise: [GaussianSource; 2],
}

impl Flow {
    /// A flow sensor with noise from streams [`streams::FLOW_NOISE`]..+1 of `seed`.
    pub fn new(config: FlowConfig, seed: u64) -> Self {
        Self {
            config,
            flow_rad: [0.0; 2],
            gyro_rad: [0.0; 2],
            time_s: 0.0,
            valid: true,
            noise: [0, 1].map(|i| GaussianSource::new(seed, streams::FLOW_NOISE + i)),
        }
    }

    /// Add one step of `dt_s` (s) ending at `truth`, with the IMU's gyro reading of that
    /// step (FRD, rad/s).
    pub fn integrate(&mut self, truth: &TruthSnapshot, gyro_frd_rad_s: [f64; 3], dt_s: f64) {
        let h = distance_to_ground_m(&truth.state);
        let ok = !truth.state.on_ground
            && h >= self.config.min_distance_m
            && h <= self.config.max_distance_m;
        self.valid &= ok;
        if ok {
            let v = truth.vel_frd_m_s();
            let w = truth.state.rate_frd_rad_s;
            self.flow_rad[0] += (w.x - v.y / h) * dt_s;
            self.flow_rad[1] += (w.y + v.x / h) * dt_s;
        }
        self.gyro_rad[0] += gyro_frd_rad_s[0] * dt_s;
        self.gyro_rad[1] += gyro_frd_rad_s[1] * dt_s;
        self.time_s += dt_s;
    }

    /// Close the interval: the sample since the previous one (the integrals restart).
    pub fn sample(&mut self, truth: &TruthSnapshot) -> FlowReading {
        let t = self.time_s;
        let sigma = self.config.noise_sigma_rad_s;
        let n = [
            self.noise[0].normal(0.0, sigma),
            self.noise[1].normal(0.0, sigma),
        ];
        let good = self.valid && t > 0.0;
        let reading = FlowReading {
            integrated_xy_rad: if good {
                [self.flow_rad[0] + n[0] * t, self.flow_rad[1] + n[1] * t]
            } else {
                [0.0; 2]
            },
            integrated_gyro_xy_rad: self.gyro_rad,
            integration_time_s: t,
            quality: if good { 255 } else { 0 },
            distance_m: distance_to_ground_m(&truth.state),
        };
        let reading = FlowReading {
            // Body z not pointing at the ground: unknown (negative, as MAVLink has it).
            distance_m: if reading.distance_m.is_finite() {
                reading.distance_m
            } else {
                -1.0
            },
            ..reading
        };
        self.flow_rad = [0.0; 2];
        self.gyro_rad = [0.0; 2];
        self.time_s = 0.0;
        self.valid = true;
        reading
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensors::test_support::truth_at;

    const DT: f64 = 0.005;

    fn quiet() -> Flow {
        Flow::new(
            FlowConfig {
                noise_sigma_rad_s: 0.0,
                ..FlowConfig::default()
            },
            1,
        )
    }

    /// Eight steps (40 ms) at a fixed truth and gyro; the mean rates of the sample.
    fn rates(t: &crate::sensors::TruthSnapshot, gyro: [f64; 3]) -> ([f64; 2], [f64; 2], u8) {
        let mut f = quiet();
        for _ in 0..8 {
            f.integrate(t, gyro, DT);
        }
        let r = f.sample(t);
        assert!((r.integration_time_s - 0.04).abs() < 1e-12);
        let span = r.integration_time_s;
        (
            r.integrated_xy_rad.map(|x| x / span),
            r.integrated_gyro_xy_rad.map(|x| x / span),
            r.quality,
        )
    }

    #[test]
    fn moving_forward_at_one_metre_gives_plus_one_rad_s_on_flow_y() {
        let t = truth_at(0, 1.0, [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3]);
        let (flow, gyro, q) = rates(&t, [0.0; 3]);
        assert_eq!(q, 255);
        assert!(
            flow[0].abs() < 1e-12 && (flow[1] - 1.0).abs() < 1e-12,
            "{flow:?}"
        );
        assert_eq!(gyro, [0.0; 2]);
    }

    #[test]
    fn moving_right_gives_negative_flow_x_and_heading_rotates_the_body_velocity() {
        // Heading east, moving east: +x body.
        let east = truth_at(
            0,
            2.0,
            [0.0, 0.0, std::f64::consts::FRAC_PI_2],
            [0.0, 1.0, 0.0],
            [0.0; 3],
        );
        let (flow, _, _) = rates(&east, [0.0; 3]);
        assert!(
            flow[0].abs() < 1e-12 && (flow[1] - 0.5).abs() < 1e-12,
            "{flow:?}"
        );
        // Heading north, moving east: +y body.
        let right = truth_at(0, 1.0, [0.0; 3], [0.0, 0.5, 0.0], [0.0; 3]);
        let (flow, _, _) = rates(&right, [0.0; 3]);
        assert!(
            (flow[0] + 0.5).abs() < 1e-12 && flow[1].abs() < 1e-12,
            "{flow:?}"
        );
    }

    #[test]
    fn a_pure_roll_rate_shows_in_flow_x_and_in_the_integrated_gyro() {
        let t = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.3, 0.0, 0.0]);
        let (flow, gyro, q) = rates(&t, [0.3, 0.0, 0.0]);
        assert_eq!(q, 255);
        assert!(
            (flow[0] - 0.3).abs() < 1e-12 && flow[1].abs() < 1e-12,
            "{flow:?}"
        );
        assert!(
            (gyro[0] - 0.3).abs() < 1e-12 && gyro[1].abs() < 1e-12,
            "{gyro:?}"
        );
    }

    #[test]
    fn quality_is_zero_on_the_ground_and_out_of_range() {
        let ground = truth_at(0, 0.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let (flow, _, q) = rates(&ground, [0.0; 3]);
        assert_eq!((flow, q), ([0.0; 2], 0));
        let high = truth_at(0, 30.5, [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3]);
        assert_eq!(rates(&high, [0.0; 3]).2, 0);
        let low = truth_at(0, 0.04, [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3]);
        assert_eq!(rates(&low, [0.0; 3]).2, 0);
        let ok = truth_at(0, 0.06, [0.0; 3], [0.0; 3], [0.0; 3]);
        assert_eq!(rates(&ok, [0.0; 3]).2, 255);
        // Above the sonar's 4 m the image is still good (the envelope's 10 m).
        let above_sonar = truth_at(0, 10.0, [0.0; 3], [1.0, 0.0, 0.0], [0.0; 3]);
        assert_eq!(rates(&above_sonar, [0.0; 3]).2, 255);
    }

    #[test]
    fn flow_noise_has_the_configured_sigma_on_the_mean_rate() {
        let config = FlowConfig {
            noise_sigma_rad_s: 0.05,
            ..FlowConfig::default()
        };
        let mut f = Flow::new(config, 5);
        let t = truth_at(0, 1.0, [0.0; 3], [0.0; 3], [0.0; 3]);
        let mut xs = Vec::new();
        for _ in 0..10_000 {
            for _ in 0..8 {
                f.integrate(&t, [0.0; 3], DT);
            }
            let r = f.sample(&t);
            xs.push(r.integrated_xy_rad[0] / r.integration_time_s);
        }
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((sd / 0.05 - 1.0).abs() < 0.05, "σ {sd}");
    }
}
