//! The autopilot's nominal airframe model: what the controllers and the mixer *assume*.
//!
//! It is loaded from its own file (`config/autopilot/nominal-*.toml`), separate from the
//! simulator's airframe (the truth), so that robustness runs can perturb the truth only.

use std::path::Path;

use config_loader::{ConfigError, Validator, load_toml};
use serde::{Deserialize, Serialize};

/// The nominal model. Torques are `torque_arm_m · U2`, `torque_arm_m · U3` and `U4`
/// (the paper's Eq. 2 with l = `torque_arm_m`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NominalModel {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Gravitational acceleration, m/s².
    pub gravity_m_s2: f64,
    /// Roll inertia, kg·m².
    pub inertia_xx_kg_m2: f64,
    /// Pitch inertia, kg·m².
    pub inertia_yy_kg_m2: f64,
    /// Yaw inertia, kg·m².
    pub inertia_zz_kg_m2: f64,
    /// Rotor inertia Jr, kg·m².
    pub rotor_inertia_kg_m2: f64,
    /// Moment arm l that turns U2, U3 (N) into roll and pitch torque, m.
    pub torque_arm_m: f64,
    /// Thrust coefficient b in `T = b·Ω²` (units of U1 per Ω²), for Ωd.
    pub thrust_coefficient: f64,
    /// Drag coefficient d in `Q = d·Ω²` (units of U4 per Ω²), for Ωd and the mixer.
    pub drag_coefficient: f64,
    /// Lowest thrust one rotor gives while armed, N (motor command floor).
    pub rotor_thrust_min_n: f64,
    /// Highest thrust of one rotor, N (full command).
    pub rotor_thrust_max_n: f64,
    /// Thrust limits applied by the controllers; absent for the idealised paper plant.
    #[serde(default)]
    pub limits: Option<ThrustLimits>,
}

/// The Parrot-like limits of `spec/control.md` §1.3, applied in the U1 mapping.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrustLimits {
    /// |U1 − m·g| stays within this, N.
    pub u1_max_deviation_n: f64,
    /// Lower bound on cos φ · cos θ in the U1 division.
    pub min_tilt_cosine: f64,
}

/// Eq. 4's coefficients computed from a [`NominalModel`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelCoefficients {
    /// (Iyy − Izz)/Ixx.
    pub a1: f64,
    /// Jr/Ixx.
    pub a2: f64,
    /// (Izz − Ixx)/Iyy.
    pub a3: f64,
    /// Jr/Iyy.
    pub a4: f64,
    /// (Ixx − Iyy)/Izz.
    pub a5: f64,
    /// l/Ixx, 1/(kg·m).
    pub b1: f64,
    /// l/Iyy, 1/(kg·m).
    pub b2: f64,
    /// 1/Izz, 1/(kg·m²).
    pub b3: f64,
}

impl NominalModel {
    /// Collective thrust of four rotors at full command, N: what an Offboard or manual
    /// thrust of 1 asks for (PX4's normalised thrust with a linear thrust model).
    pub fn full_thrust_n(&self) -> f64 {
        4.0 * self.rotor_thrust_max_n
    }

    /// The fraction of full thrust that hovers (PX4 `MPC_THR_HOVER`).
    pub fn hover_thrust(&self) -> f64 {
        (self.mass_kg * self.gravity_m_s2 / self.full_thrust_n()).clamp(0.0, 1.0)
    }

    /// Load and validate a nominal-model file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let m: Self = load_toml(path)?;
        m.validate(path)?;
        Ok(m)
    }

    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("mass_kg", self.mass_kg)?;
        v.positive("gravity_m_s2", self.gravity_m_s2)?;
        v.positive("inertia_xx_kg_m2", self.inertia_xx_kg_m2)?;
        v.positive("inertia_yy_kg_m2", self.inertia_yy_kg_m2)?;
        v.positive("inertia_zz_kg_m2", self.inertia_zz_kg_m2)?;
        v.non_negative("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2)?;
        v.positive("torque_arm_m", self.torque_arm_m)?;
        v.positive("thrust_coefficient", self.thrust_coefficient)?;
        v.positive("drag_coefficient", self.drag_coefficient)?;
        v.non_negative("rotor_thrust_min_n", self.rotor_thrust_min_n)?;
        v.ordered(
            "rotor_thrust_min_n/rotor_thrust_max_n",
            self.rotor_thrust_min_n,
            self.rotor_thrust_max_n,
        )?;
        if let Some(l) = &self.limits {
            v.positive("limits.u1_max_deviation_n", l.u1_max_deviation_n)?;
            if l.min_tilt_cosine.is_nan() || l.min_tilt_cosine <= 0.0 || l.min_tilt_cosine > 1.0 {
                return Err(v.fail("limits.min_tilt_cosine", "must be in (0, 1]"));
            }
        }
        Ok(())
    }

    /// Weight m·g, N.
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2
    }

    /// Yaw torque per unit of thrust difference, d/b, m.
    pub fn yaw_torque_per_thrust_m(&self) -> f64 {
        self.drag_coefficient / self.thrust_coefficient
    }

    /// Eq. 4's a1..a5 and b1..b3.
    pub fn coefficients(&self) -> ModelCoefficients {
        let (ixx, iyy, izz) = (
            self.inertia_xx_kg_m2,
            self.inertia_yy_kg_m2,
            self.inertia_zz_kg_m2,
        );
        ModelCoefficients {
            a1: (iyy - izz) / ixx,
            a2: self.rotor_inertia_kg_m2 / ixx,
            a3: (izz - ixx) / iyy,
            a4: self.rotor_inertia_kg_m2 / iyy,
            a5: (ixx - iyy) / izz,
            b1: self.torque_arm_m / ixx,
            b2: self.torque_arm_m / iyy,
            b3: 1.0 / izz,
        }
    }

    /// Ωd = −Ω1 + Ω2 − Ω3 + Ω4 from the inverse of Eq. 3 (each Ωi² clamped to ≥ 0).
    pub fn omega_d(&self, u: [f64; 4]) -> f64 {
        let b4 = 4.0 * self.thrust_coefficient;
        let d4 = 4.0 * self.drag_coefficient;
        let [u1, u2, u3, u4] = u;
        let sq = [
            u1 / b4 + u2 / b4 + u3 / b4 - u4 / d4,
            u1 / b4 - u2 / b4 + u3 / b4 + u4 / d4,
            u1 / b4 - u2 / b4 - u3 / b4 - u4 / d4,
            u1 / b4 + u2 / b4 - u3 / b4 + u4 / d4,
        ];
        let r = |w: f64| {
            if w.is_finite() {
                w.max(0.0).sqrt()
            } else {
                0.0
            }
        };
        -r(sq[0]) + r(sq[1]) - r(sq[2]) + r(sq[3])
    }

    /// Table 1 of the paper (the nominal model for the paper plant).
    pub fn paper_table1() -> Self {
        Self {
            mass_kg: 0.063,
            gravity_m_s2: 9.81,
            inertia_xx_kg_m2: 0.0582857e-3,
            inertia_yy_kg_m2: 0.0716914e-3,
            inertia_zz_kg_m2: 0.1e-3,
            rotor_inertia_kg_m2: 0.1021e-6,
            torque_arm_m: 0.0624,
            thrust_coefficient: 0.0107,
            drag_coefficient: 0.78264e-3,
            rotor_thrust_min_n: 0.00653,
            rotor_thrust_max_n: 0.3267,
            limits: None,
        }
    }
}
