//! Rotors and motors of the Mambo rigid body: layout, spin directions, thrust and torque
//! constants, and the first-order motor lag.
//!
//! # Conventions
//! - Body frame FRD (x forward, y right, z down); all vectors here are FRD.
//! - Parrot numbering (`spec/control.md` §1.3): rotor 1 front-left at (+a, −a, 0), rotor 2
//!   front-right at (+a, +a, 0), rotor 3 rear-right at (−a, +a, 0), rotor 4 rear-left at
//!   (−a, −a, 0), a = [`RotorParams::arm_xy_m`].
//! - Rotors 1 and 3 spin about +z_FRD (angular velocity +ω ẑ, clockwise seen from above),
//!   rotors 2 and 4 about −z_FRD; the spin sign is s_i = (+1, −1, +1, −1)
//!   ([`SPIN_DIRECTION`]). Rotor speeds ω_i are magnitudes, ≥ 0, rad/s.
//! - Thrust T_i = kT·ω_i² acts along −z_FRD (upward when level). The aerodynamic reaction
//!   torque on the body is −s_i·kQ·ω_i² about z_FRD.
//! - With these conventions the body torques are exactly the paper's mixer (Eq. 3):
//!   τx = a·(T1 − T2 − T3 + T4) = a·U2, τy = a·(T1 + T2 − T3 − T4) = a·U3,
//!   τz = kQ·(−ω1² + ω2² − ω3² + ω4²) = U4.
//! - Gyroscopic torque of the spinning rotors on the body:
//!   τ_gyro = −ω_body × (Jr·Σ s_i ω_i·ẑ).
//!
//! # Motor model
//! The input is a normalised motor command c ∈ [0, 1] (clamped; NaN → 0). The steady-state
//! speed satisfies ω_ss² = `command_to_omega_sq_gain` · `command_max` · c, so thrust is linear
//! in c (full command: kT·13840.8·500 ≈ 0.3267 N per rotor, ω_max ≈ 2631 rad/s). The rotor
//! speed (not its square) follows with a first-order lag dω/dt = (ω_ss − ω)/τ,
//! τ = `motor_time_constant_s`; τ = 0 means ω = ω_ss instantly (the Parrot model has no lag).
//! Because ω_ss is held constant over a physics step, the lag is advanced with its exact
//! solution ([`lag_step`]), which is stable for any ratio of τ to the step.
//!
//! # Sources
//! Parrot/MathWorks `vehicleVars.m` constants as summarised in `spec/simulator.md` §4
//! (kT = 4.72e-8 N/(rad/s)², kQ = 1.139e-10 N·m/(rad/s)², Jr = 1.0209e-7 kg·m²,
//! `commandToW2Gain` = 13840.8, command limit 500); values come from
//! `config/airframes/mambo.toml` through [`RotorParams`].

use nalgebra::Vector3;

use crate::airframe::RotorParams;

/// Number of rotors.
pub const ROTOR_COUNT: usize = 4;

/// Spin sign s_i of each rotor (dimensionless): +1 = angular velocity along +z_FRD
/// (rotors 1, 3; clockwise seen from above), −1 = along −z_FRD (rotors 2, 4).
pub const SPIN_DIRECTION: [f64; ROTOR_COUNT] = [1.0, -1.0, 1.0, -1.0];

/// Rotor hub positions relative to the centre of mass, FRD, m, in Parrot order
/// (front-left, front-right, rear-right, rear-left). `arm_xy_m` is |x| = |y| of each hub, m.
pub fn rotor_positions_frd_m(arm_xy_m: f64) -> [Vector3<f64>; ROTOR_COUNT] {
    let a = arm_xy_m;
    [
        Vector3::new(a, -a, 0.0),
        Vector3::new(a, a, 0.0),
        Vector3::new(-a, a, 0.0),
        Vector3::new(-a, -a, 0.0),
    ]
}

/// Normalised motor command clamped to [0, 1] (dimensionless); NaN maps to 0.
pub fn clamp_command(command: f64) -> f64 {
    if command.is_nan() {
        0.0
    } else {
        command.clamp(0.0, 1.0)
    }
}

/// Steady-state rotor speed for a normalised command, rad/s:
/// ω_ss = sqrt(`command_to_omega_sq_gain` · `command_max` · c), c clamped to [0, 1].
pub fn steady_state_omega_rad_s(params: &RotorParams, command: f64) -> f64 {
    (params.command_to_omega_sq_gain * params.command_max * clamp_command(command)).sqrt()
}

/// Rotor speed after `dt_s` seconds of the first-order lag dω/dt = (ω_ss − ω)/τ with ω_ss
/// held constant, rad/s (exact solution ω_ss + (ω − ω_ss)·e^(−dt/τ)).
///
/// `omega_rad_s` and `omega_ss_rad_s` in rad/s, `tau_s` and `dt_s` in s. A time constant
/// that is zero, negative or not finite means no lag (returns ω_ss); a non-positive or
/// non-finite `dt_s` returns `omega_rad_s` unchanged.
pub fn lag_step(omega_rad_s: f64, omega_ss_rad_s: f64, tau_s: f64, dt_s: f64) -> f64 {
    if !(tau_s.is_finite() && tau_s > 0.0) {
        return omega_ss_rad_s;
    }
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return omega_rad_s;
    }
    omega_ss_rad_s + (omega_rad_s - omega_ss_rad_s) * (-dt_s / tau_s).exp()
}

/// Thrust of one rotor, N, along −z_FRD: T = kT·ω² (`omega_rad_s` in rad/s).
pub fn thrust_n(params: &RotorParams, omega_rad_s: f64) -> f64 {
    params.thrust_coefficient_n_per_rad2_s2 * omega_rad_s * omega_rad_s
}

/// Aerodynamic reaction torque of rotor `index` (0-based, Parrot order) on the body about
/// z_FRD, N·m: −s_i·kQ·ω² (`omega_rad_s` in rad/s). An index ≥ 4 gives 0.
pub fn reaction_torque_z_n_m(params: &RotorParams, index: usize, omega_rad_s: f64) -> f64 {
    let s = SPIN_DIRECTION.get(index).copied().unwrap_or(0.0);
    -s * params.torque_coefficient_n_m_per_rad2_s2 * omega_rad_s * omega_rad_s
}

/// Net force and torque of the four rotors on the body (without the gyroscopic term).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorWrench {
    /// Total thrust ΣT_i, N; the force on the body is (0, 0, −ΣT_i) in FRD.
    pub thrust_total_n: f64,
    /// Torque about the centre of mass, FRD, N·m: thrust moments plus reaction torques.
    pub torque_frd_n_m: Vector3<f64>,
}

impl RotorWrench {
    /// Rotor force on the body, FRD, N: (0, 0, −ΣT_i).
    pub fn force_frd_n(&self) -> Vector3<f64> {
        Vector3::new(0.0, 0.0, -self.thrust_total_n)
    }
}

/// Rotors with cached derived constants. Stateless with respect to the rotor speeds (the
/// speeds live in the rigid-body state); every method is a pure function.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorSet {
    params: RotorParams,
    positions_frd_m: [Vector3<f64>; ROTOR_COUNT],
    omega_sq_max_rad2_s2: f64,
}

impl RotorSet {
    /// Rotor set for the given parameters.
    pub fn new(params: RotorParams) -> Self {
        Self {
            params,
            positions_frd_m: rotor_positions_frd_m(params.arm_xy_m),
            omega_sq_max_rad2_s2: params.command_to_omega_sq_gain * params.command_max,
        }
    }

    /// The rotor parameters.
    pub fn params(&self) -> &RotorParams {
        &self.params
    }

    /// Hub positions, FRD, m (Parrot order).
    pub fn positions_frd_m(&self) -> &[Vector3<f64>; ROTOR_COUNT] {
        &self.positions_frd_m
    }

    /// Highest rotor speed (command 1), rad/s.
    pub fn omega_max_rad_s(&self) -> f64 {
        self.omega_sq_max_rad2_s2.sqrt()
    }

    /// Thrust of one rotor at full command, N.
    pub fn thrust_max_per_rotor_n(&self) -> f64 {
        self.params.thrust_coefficient_n_per_rad2_s2 * self.omega_sq_max_rad2_s2
    }

    /// Normalised command (dimensionless, clamped to [0, 1]) whose steady state gives
    /// `thrust_n` newtons on one rotor; NaN gives 0.
    pub fn command_for_thrust(&self, thrust_n: f64) -> f64 {
        clamp_command(thrust_n / self.thrust_max_per_rotor_n())
    }

    /// Steady-state speeds for four normalised commands (each clamped to [0, 1], NaN → 0),
    /// rad/s.
    pub fn steady_state_omega_rad_s(&self, commands: [f64; ROTOR_COUNT]) -> [f64; ROTOR_COUNT] {
        commands.map(|c| (self.omega_sq_max_rad2_s2 * clamp_command(c)).sqrt())
    }

    /// Rotor speeds, rad/s, after `dt_s` seconds of the motor lag from `omega_rad_s`
    /// towards `omega_ss_rad_s` (see [`lag_step`]); τ = `motor_time_constant_s`.
    pub fn lagged_omega_rad_s(
        &self,
        omega_rad_s: [f64; ROTOR_COUNT],
        omega_ss_rad_s: [f64; ROTOR_COUNT],
        dt_s: f64,
    ) -> [f64; ROTOR_COUNT] {
        let tau = self.params.motor_time_constant_s;
        std::array::from_fn(|i| lag_step(omega_rad_s[i], omega_ss_rad_s[i], tau, dt_s))
    }

    /// Total thrust and torque of the rotors on the body for rotor speeds `omega_rad_s`
    /// (rad/s): force (0, 0, −ΣT_i) N in FRD, torque Σ r_i × (0, 0, −T_i) − s_i·kQ·ω_i²·ẑ,
    /// N·m, FRD.
    pub fn wrench(&self, omega_rad_s: &[f64; ROTOR_COUNT]) -> RotorWrench {
        let mut thrust_total_n = 0.0;
        let mut torque = Vector3::zeros();
        for (i, (&w, r)) in omega_rad_s.iter().zip(&self.positions_frd_m).enumerate() {
            let t = thrust_n(&self.params, w);
            thrust_total_n += t;
            torque += r.cross(&Vector3::new(0.0, 0.0, -t));
            torque.z += reaction_torque_z_n_m(&self.params, i, w);
        }
        RotorWrench {
            thrust_total_n,
            torque_frd_n_m: torque,
        }
    }

    /// Net rotor angular momentum along z_FRD, Jr·Σ s_i ω_i, kg·m²/s (rotor speeds in rad/s).
    pub fn angular_momentum_z_kg_m2_s(&self, omega_rad_s: &[f64; ROTOR_COUNT]) -> f64 {
        self.params.rotor_inertia_kg_m2
            * omega_rad_s
                .iter()
                .zip(SPIN_DIRECTION)
                .map(|(w, s)| s * w)
                .sum::<f64>()
    }

    /// Gyroscopic torque of the spinning rotors on the body, FRD, N·m:
    /// −ω_body × (Jr·Σ s_i ω_i·ẑ), with body rates `rate_frd_rad_s` (rad/s) and rotor
    /// speeds `omega_rad_s` (rad/s).
    pub fn gyroscopic_torque_frd_n_m(
        &self,
        omega_rad_s: &[f64; ROTOR_COUNT],
        rate_frd_rad_s: &Vector3<f64>,
    ) -> Vector3<f64> {
        let h = Vector3::new(0.0, 0.0, self.angular_momentum_z_kg_m2_s(omega_rad_s));
        -rate_frd_rad_s.cross(&h)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn mambo_rotors() -> RotorParams {
        RotorParams {
            arm_xy_m: 0.04412,
            thrust_coefficient_n_per_rad2_s2: 4.72e-8,
            torque_coefficient_n_m_per_rad2_s2: 1.139e-10,
            rotor_inertia_kg_m2: 1.0209e-7,
            command_to_omega_sq_gain: 13840.8,
            command_max: 500.0,
            motor_time_constant_s: 0.02,
        }
    }

    #[test]
    fn full_command_gives_parrot_thrust_and_speed_limits() {
        let set = RotorSet::new(mambo_rotors());
        assert!((set.thrust_max_per_rotor_n() - 0.3267).abs() < 1e-3);
        assert!((set.omega_max_rad_s() - 2631.0).abs() < 1.0);
        let w = set.steady_state_omega_rad_s([1.0, 0.5, 0.0, 0.25]);
        assert!((w[0] - set.omega_max_rad_s()).abs() < 1e-9);
        // Thrust is linear in the command.
        let p = mambo_rotors();
        assert!((thrust_n(&p, w[1]) - 0.5 * set.thrust_max_per_rotor_n()).abs() < 1e-12);
        assert!((thrust_n(&p, w[3]) - 0.25 * set.thrust_max_per_rotor_n()).abs() < 1e-12);
        assert_eq!(w[2], 0.0);
    }

    #[test]
    fn commands_are_clamped_and_nan_is_zero() {
        assert_eq!(clamp_command(f64::NAN), 0.0);
        assert_eq!(clamp_command(-3.0), 0.0);
        assert_eq!(clamp_command(7.0), 1.0);
        assert_eq!(clamp_command(0.3), 0.3);
        let set = RotorSet::new(mambo_rotors());
        let w = set.steady_state_omega_rad_s([f64::NAN, 2.0, -1.0, f64::INFINITY]);
        assert_eq!(w[0], 0.0);
        assert!((w[1] - set.omega_max_rad_s()).abs() < 1e-9);
        assert_eq!(w[2], 0.0);
        assert!((w[3] - set.omega_max_rad_s()).abs() < 1e-9);
        assert_eq!(set.command_for_thrust(f64::NAN), 0.0);
        assert!((set.command_for_thrust(0.5 * set.thrust_max_per_rotor_n()) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn layout_is_parrot_numbering_in_frd() {
        let a = 0.04412;
        let r = rotor_positions_frd_m(a);
        // 1 front-left, 2 front-right, 3 rear-right, 4 rear-left (x forward, y right).
        assert_eq!(r[0], Vector3::new(a, -a, 0.0));
        assert_eq!(r[1], Vector3::new(a, a, 0.0));
        assert_eq!(r[2], Vector3::new(-a, a, 0.0));
        assert_eq!(r[3], Vector3::new(-a, -a, 0.0));
        assert_eq!(SPIN_DIRECTION, [1.0, -1.0, 1.0, -1.0]);
    }

    #[test]
    fn wrench_matches_paper_mixer_signs() {
        let p = mambo_rotors();
        let set = RotorSet::new(p);
        let omega = [1500.0, 1700.0, 1900.0, 2100.0];
        let t: Vec<f64> = omega.iter().map(|&w| thrust_n(&p, w)).collect();
        let w2: Vec<f64> = omega.iter().map(|w| w * w).collect();
        let a = p.arm_xy_m;
        let kq = p.torque_coefficient_n_m_per_rad2_s2;
        let u2 = t[0] - t[1] - t[2] + t[3];
        let u3 = t[0] + t[1] - t[2] - t[3];
        let u4 = kq * (-w2[0] + w2[1] - w2[2] + w2[3]);
        let wr = set.wrench(&omega);
        assert!((wr.thrust_total_n - t.iter().sum::<f64>()).abs() < 1e-15);
        assert!((wr.torque_frd_n_m.x - a * u2).abs() < 1e-15);
        assert!((wr.torque_frd_n_m.y - a * u3).abs() < 1e-15);
        assert!((wr.torque_frd_n_m.z - u4).abs() < 1e-18);
        assert_eq!(wr.force_frd_n(), Vector3::new(0.0, 0.0, -wr.thrust_total_n));
    }

    #[test]
    fn single_rotor_torque_signs() {
        let p = mambo_rotors();
        let set = RotorSet::new(p);
        let w = 2000.0;
        let tau = |i: usize| {
            let mut o = [0.0; 4];
            o[i] = w;
            set.wrench(&o).torque_frd_n_m
        };
        // Front-left: +roll (right wing down), +pitch (nose up); CW rotor reacts −z.
        let t1 = tau(0);
        assert!(t1.x > 0.0 && t1.y > 0.0 && t1.z < 0.0);
        // Front-right: −roll, +pitch, CCW reacts +z.
        let t2 = tau(1);
        assert!(t2.x < 0.0 && t2.y > 0.0 && t2.z > 0.0);
        // Rear-right: −roll, −pitch, CW.
        let t3 = tau(2);
        assert!(t3.x < 0.0 && t3.y < 0.0 && t3.z < 0.0);
        // Rear-left: +roll, −pitch, CCW.
        let t4 = tau(3);
        assert!(t4.x > 0.0 && t4.y < 0.0 && t4.z > 0.0);
        let tn = thrust_n(&p, w);
        assert!((t1.x - p.arm_xy_m * tn).abs() < 1e-15);
        assert!((t1.z + p.torque_coefficient_n_m_per_rad2_s2 * w * w).abs() < 1e-18);
        assert_eq!(reaction_torque_z_n_m(&p, 9, w), 0.0);
    }

    #[test]
    fn gyroscopic_torque_is_minus_rate_cross_rotor_momentum() {
        let p = mambo_rotors();
        let set = RotorSet::new(p);
        // Only CW rotors spinning: momentum along +z.
        let omega = [2000.0, 0.0, 2000.0, 0.0];
        let h = p.rotor_inertia_kg_m2 * 4000.0;
        assert!((set.angular_momentum_z_kg_m2_s(&omega) - h).abs() < 1e-18);
        let rate = Vector3::new(1.0, 0.0, 0.0);
        let g = set.gyroscopic_torque_frd_n_m(&omega, &rate);
        // −(x̂ × h ẑ) = −(−h ŷ) = +h ŷ.
        assert!((g - Vector3::new(0.0, h, 0.0)).norm() < 1e-18);
        // Balanced rotors: no gyroscopic torque.
        let g0 = set.gyroscopic_torque_frd_n_m(&[1800.0; 4], &Vector3::new(1.0, 2.0, 3.0));
        assert_eq!(g0, Vector3::zeros());
    }

    #[test]
    fn lag_reaches_63_percent_after_one_time_constant() {
        let tau = 0.02;
        let w_ss = 2000.0;
        // Twenty 1 ms steps from rest.
        let mut w = 0.0;
        for _ in 0..20 {
            w = lag_step(w, w_ss, tau, 0.001);
        }
        let frac = w / w_ss;
        assert!((frac - 0.632).abs() < 0.005, "fraction {frac}");
        assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 1e-12);
        // No lag: immediate.
        assert_eq!(lag_step(0.0, w_ss, 0.0, 0.001), w_ss);
        assert_eq!(lag_step(0.0, w_ss, f64::NAN, 0.001), w_ss);
        // Non-positive dt: unchanged.
        assert_eq!(lag_step(123.0, w_ss, tau, 0.0), 123.0);
        assert_eq!(lag_step(123.0, w_ss, tau, f64::NAN), 123.0);
        // Stable even for a step much longer than τ.
        assert!((lag_step(0.0, w_ss, 1e-4, 0.005) - w_ss).abs() < 1e-9);
        let set = RotorSet::new(mambo_rotors());
        let l = set.lagged_omega_rad_s([0.0; 4], [w_ss; 4], tau);
        assert!(l.iter().all(|&x| (x / w_ss - 0.632).abs() < 0.005));
    }
}
