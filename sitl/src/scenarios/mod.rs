//! Scenarios as data (`config/scenarios/*.toml`): reference trajectory, initial state,
//! timing, perturbation and seed. The paper's §4.1/4.2 circle is `paper-circle.toml`.

use std::f64::consts::TAU;
use std::path::Path;

use autopilot::flight::types::PositionReference;
use config_loader::{ConfigError, Validator, load_toml};
use serde::{Deserialize, Serialize};
use simulator::environment::perturbation::PerturbationConfig;

/// The reference a scenario flies. NED.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ReferenceSpec {
    /// The paper's circle: x = c_x + R sin(2πt/T), y = c_y + R cos(2πt/T), z = −altitude.
    Circle {
        /// Radius R, m.
        radius_m: f64,
        /// Period T, s.
        period_s: f64,
        /// Height above the ground (z_ned = −altitude), m.
        altitude_m: f64,
        /// Centre, north and east, m.
        center_ne_m: [f64; 2],
        /// Yaw reference, rad.
        yaw_rad: f64,
    },
    /// Hold one point.
    Hover {
        /// The point, NED, m.
        position_ned_m: [f64; 3],
        /// Yaw reference, rad.
        yaw_rad: f64,
    },
}

impl ReferenceSpec {
    /// The reference and its analytic derivatives at `t_s`.
    pub fn at(&self, t_s: f64) -> PositionReference {
        match *self {
            ReferenceSpec::Circle {
                radius_m: r,
                period_s,
                altitude_m,
                center_ne_m: c,
                yaw_rad,
            } => {
                let w = TAU / period_s;
                let (s, co) = (w * t_s).sin_cos();
                PositionReference {
                    pos_ned_m: [c[0] + r * s, c[1] + r * co, -altitude_m],
                    vel_ned_m_s: [r * w * co, -r * w * s, 0.0],
                    acc_ned_m_s2: [-r * w * w * s, -r * w * w * co, 0.0],
                    yaw_rad,
                    ..PositionReference::default()
                }
            }
            ReferenceSpec::Hover {
                position_ned_m,
                yaw_rad,
            } => PositionReference {
                pos_ned_m: position_ned_m,
                yaw_rad,
                ..PositionReference::default()
            },
        }
    }
}

/// Where the vehicle starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialStateSpec {
    /// On the ground (z = 0) below the reference's t = 0 point, level, at rest. For the
    /// circle that is (0, 1, 0): the default, since Table 2 rules the literal text out.
    BelowReferenceStart,
    /// The paper's literal ζ(0) = (x, y, z, φ, θ, ψ) = (0, 0, 0, 0, 0, 1).
    Literal,
}

/// When a run counts as diverged (it is then stopped).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DivergenceSpec {
    /// Position error beyond which the run has diverged, m.
    pub max_position_error_m: f64,
    /// Roll or pitch beyond which the run has diverged, rad.
    pub max_tilt_rad: f64,
}

/// A closed-loop scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, e.g. "paper-circle".
    pub name: String,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Control period, s (the paper's Ts = 5 ms).
    pub control_period_s: f64,
    /// Physics steps per control period (RK4 at control_period_s / physics_substeps).
    pub physics_substeps: u32,
    /// Seed of every random draw of the run.
    pub seed: u64,
    /// Start of the window of the RMS position error, s.
    pub rms_window_start_s: f64,
    /// The reference.
    pub reference: ReferenceSpec,
    /// The initial state.
    pub initial_state: InitialStateSpec,
    /// The §4.2 perturbation's parameters (used by perturbed runs).
    pub perturbation: PerturbationConfig,
    /// Divergence thresholds.
    pub divergence: DivergenceSpec,
}

impl Scenario {
    /// Load and validate a scenario file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let f: Self = load_toml(path)?;
        f.validate(path)?;
        Ok(f)
    }

    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("duration_s", self.duration_s)?;
        v.positive("control_period_s", self.control_period_s)?;
        if self.physics_substeps == 0 {
            return Err(v.fail("physics_substeps", "must be at least 1"));
        }
        v.non_negative("rms_window_start_s", self.rms_window_start_s)?;
        if let ReferenceSpec::Circle {
            period_s, radius_m, ..
        } = self.reference
        {
            v.positive("reference.period_s", period_s)?;
            v.non_negative("reference.radius_m", radius_m)?;
        }
        let p = &self.perturbation;
        v.non_negative("perturbation.pulse_period_s", p.pulse_period_s)?;
        v.non_negative("perturbation.pulse_width_s", p.pulse_width_s)?;
        v.finite("perturbation.pulse_amplitude", p.pulse_amplitude)?;
        v.finite("perturbation.pulse_phase_s", p.pulse_phase_s)?;
        v.non_negative("perturbation.attitude_noise", p.attitude_noise)?;
        v.positive("perturbation.noise_hold_s", p.noise_hold_s)?;
        v.positive(
            "divergence.max_position_error_m",
            self.divergence.max_position_error_m,
        )?;
        v.positive("divergence.max_tilt_rad", self.divergence.max_tilt_rad)?;
        Ok(())
    }

    /// Number of control steps in the run.
    pub fn steps(&self) -> usize {
        (self.duration_s / self.control_period_s).round() as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn circle_derivatives_match_finite_differences() {
        let r = ReferenceSpec::Circle {
            radius_m: 1.0,
            period_s: 60.0,
            altitude_m: 1.0,
            center_ne_m: [0.0, 0.0],
            yaw_rad: 0.0,
        };
        let h = 1e-4;
        for &t in &[0.0, 7.3, 31.0] {
            let (a, b, c) = (r.at(t - h), r.at(t), r.at(t + h));
            for i in 0..3 {
                let v = (c.pos_ned_m[i] - a.pos_ned_m[i]) / (2.0 * h);
                let acc = (c.pos_ned_m[i] - 2.0 * b.pos_ned_m[i] + a.pos_ned_m[i]) / (h * h);
                assert!((v - b.vel_ned_m_s[i]).abs() < 1e-8);
                assert!((acc - b.acc_ned_m_s2[i]).abs() < 1e-5);
            }
        }
        assert_eq!(r.at(0.0).pos_ned_m, [0.0, 1.0, -1.0]);
    }
}
