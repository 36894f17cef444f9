//! Airframe parameter files (`config/airframes/*.toml`): the simulator's truth.
//!
//! Every key carries its unit in its name; the files carry it again in a comment.
//! Unknown or missing keys are errors naming the key; values are range-checked.

use std::path::Path;

use config_loader::{ConfigError, Validator, load_toml};
use serde::{Deserialize, Serialize};

/// The paper's Euler-form plant (Eqs. 1–10) with Table 1 parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperAirframe {
    /// Vehicle mass m, kg.
    pub mass_kg: f64,
    /// Lateral moment arm l, m (torques are l·U2 and l·U3).
    pub arm_m: f64,
    /// Thrust coefficient b as printed in Table 1 (the Parrot model's dimensionless Ct).
    pub thrust_coefficient: f64,
    /// Drag (yaw) coefficient d as printed in Table 1 (the Parrot model's dimensionless Cq).
    pub drag_coefficient: f64,
    /// Roll inertia Ixx, kg·m².
    pub inertia_xx_kg_m2: f64,
    /// Pitch inertia Iyy, kg·m².
    pub inertia_yy_kg_m2: f64,
    /// Yaw inertia Izz, kg·m².
    pub inertia_zz_kg_m2: f64,
    /// Rotor inertia Jr, kg·m².
    pub rotor_inertia_kg_m2: f64,
    /// Gravitational acceleration g, m/s².
    pub gravity_m_s2: f64,
}

impl PaperAirframe {
    /// Load and validate a paper-plant airframe file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let a: Self = load_toml(path)?;
        a.validate(path)?;
        Ok(a)
    }

    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("mass_kg", self.mass_kg)?;
        v.positive("arm_m", self.arm_m)?;
        v.positive("thrust_coefficient", self.thrust_coefficient)?;
        v.positive("drag_coefficient", self.drag_coefficient)?;
        v.positive("inertia_xx_kg_m2", self.inertia_xx_kg_m2)?;
        v.positive("inertia_yy_kg_m2", self.inertia_yy_kg_m2)?;
        v.positive("inertia_zz_kg_m2", self.inertia_zz_kg_m2)?;
        v.non_negative("rotor_inertia_kg_m2", self.rotor_inertia_kg_m2)?;
        v.positive("gravity_m_s2", self.gravity_m_s2)?;
        Ok(())
    }

    /// Table 1 of the paper, g = 9.81 m/s² (the values shipped in `config/airframes/paper.toml`).
    pub fn table1() -> Self {
        Self {
            mass_kg: 0.063,
            arm_m: 0.0624,
            thrust_coefficient: 0.0107,
            drag_coefficient: 0.78264e-3,
            inertia_xx_kg_m2: 0.0582857e-3,
            inertia_yy_kg_m2: 0.0716914e-3,
            inertia_zz_kg_m2: 0.1e-3,
            rotor_inertia_kg_m2: 0.1021e-6,
            gravity_m_s2: 9.81,
        }
    }
}

/// Rigid-body part of the Mambo airframe.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyParams {
    /// Mass, kg.
    pub mass_kg: f64,
    /// Principal inertia about body x (forward), kg·m².
    pub inertia_xx_kg_m2: f64,
    /// Principal inertia about body y (right), kg·m².
    pub inertia_yy_kg_m2: f64,
    /// Principal inertia about body z (down), kg·m².
    pub inertia_zz_kg_m2: f64,
    /// Linear drag: force = −coefficient · velocity relative to the air, N·s/m.
    pub linear_drag_n_s_m: f64,
    /// Rotational drag: torque = −coefficient · body rate, N·m·s/rad.
    pub angular_drag_n_m_s_rad: f64,
    /// Gravitational acceleration, m/s² (NED +z).
    pub gravity_m_s2: f64,
}

/// Rotor and motor part of the Mambo airframe (`spec/simulator.md` §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorParams {
    /// |x| = |y| offset of each rotor hub from the centre of mass, m (arm · sin 45°).
    pub arm_xy_m: f64,
    /// Thrust per rotor = coefficient · ω², N/(rad/s)².
    pub thrust_coefficient_n_per_rad2_s2: f64,
    /// Reaction torque per rotor = coefficient · ω², N·m/(rad/s)².
    pub torque_coefficient_n_m_per_rad2_s2: f64,
    /// Inertia of one rotor about its spin axis, kg·m² (gyroscopic term).
    pub rotor_inertia_kg_m2: f64,
    /// Steady-state ω² per Parrot motor-command unit, (rad/s)² per unit.
    pub command_to_omega_sq_gain: f64,
    /// Parrot motor command reached at a normalised command of 1 (full throttle), units.
    pub command_max: f64,
    /// First-order lag of rotor speed behind its command, s (0 = no lag, as in the Parrot model).
    pub motor_time_constant_s: f64,
}

/// The Parrot Mambo as a 6-DOF rigid body: the simulator's truth for `--plant mambo`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MamboAirframe {
    /// Mass, inertia, drag, gravity.
    pub body: BodyParams,
    /// Rotors and motors.
    pub rotors: RotorParams,
}

impl MamboAirframe {
    /// Load and validate a rigid-body airframe file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let a: Self = load_toml(path)?;
        a.validate(path)?;
        Ok(a)
    }

    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        let b = &self.body;
        v.positive("body.mass_kg", b.mass_kg)?;
        v.positive("body.inertia_xx_kg_m2", b.inertia_xx_kg_m2)?;
        v.positive("body.inertia_yy_kg_m2", b.inertia_yy_kg_m2)?;
        v.positive("body.inertia_zz_kg_m2", b.inertia_zz_kg_m2)?;
        v.non_negative("body.linear_drag_n_s_m", b.linear_drag_n_s_m)?;
        v.non_negative("body.angular_drag_n_m_s_rad", b.angular_drag_n_m_s_rad)?;
        v.positive("body.gravity_m_s2", b.gravity_m_s2)?;
        let r = &self.rotors;
        v.positive("rotors.arm_xy_m", r.arm_xy_m)?;
        v.positive(
            "rotors.thrust_coefficient_n_per_rad2_s2",
            r.thrust_coefficient_n_per_rad2_s2,
        )?;
        v.positive(
            "rotors.torque_coefficient_n_m_per_rad2_s2",
            r.torque_coefficient_n_m_per_rad2_s2,
        )?;
        v.non_negative("rotors.rotor_inertia_kg_m2", r.rotor_inertia_kg_m2)?;
        v.positive(
            "rotors.command_to_omega_sq_gain",
            r.command_to_omega_sq_gain,
        )?;
        v.positive("rotors.command_max", r.command_max)?;
        v.non_negative("rotors.motor_time_constant_s", r.motor_time_constant_s)?;
        Ok(())
    }

    /// Highest rotor speed (normalised command 1), rad/s.
    pub fn omega_max_rad_s(&self) -> f64 {
        (self.rotors.command_to_omega_sq_gain * self.rotors.command_max).sqrt()
    }

    /// Thrust of one rotor at full command, N.
    pub fn thrust_max_per_rotor_n(&self) -> f64 {
        self.rotors.thrust_coefficient_n_per_rad2_s2
            * self.rotors.command_to_omega_sq_gain
            * self.rotors.command_max
    }

    /// Thrust-to-weight ratio at full command on all four rotors.
    pub fn thrust_to_weight(&self) -> f64 {
        4.0 * self.thrust_max_per_rotor_n() / (self.body.mass_kg * self.body.gravity_m_s2)
    }
}
