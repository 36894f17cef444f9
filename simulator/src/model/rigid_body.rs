//! The Parrot Mambo as a 6-DOF quaternion rigid body: the simulator's truth for
//! `--plant mambo`.
//!
//! # Conventions
//! - World frame NED (x north, y east, z down); body frame FRD (x forward, y right, z down).
//! - The attitude quaternion rotates body vectors into NED: v_ned = q · v_frd.
//! - Euler angles are ZYX (roll φ, pitch θ, yaw ψ) with R = Rz(ψ)·Ry(θ)·Rx(φ).
//! - Rotor layout, spin directions, thrust/torque and the motor lag: see [`super::rotor`].
//!
//! # Dynamics
//! ```text
//! m·v̇ = m·g·ẑ_ned + R·(0, 0, −ΣT_i) − c_lin·(v − wind) + m·d_lin
//! I·ω̇ = τ_rotors + τ_gyro − ω × (I·ω) − c_ang·ω + I·d_ang     (d_ang added as ω̇ directly)
//! q̇   = ½ q ⊗ (0, ω)
//! ṗ   = v
//! ```
//! Position, velocity, attitude quaternion and body rates are integrated together with
//! classic RK4; the quaternion is renormalised after each step. Motor commands, wind and
//! disturbance are held constant over a step. The rotor speeds obey the first-order lag of
//! [`super::rotor`]; since their target is constant over a step and they do not depend on the
//! body state, RK4 evaluates them from the lag's exact solution at the stage times
//! (0, h/2, h) instead of carrying them as RK4 states. This is the same trajectory to RK4
//! accuracy and is stable for any ratio of the motor time constant to the step.
//!
//! # Ground contact
//! Flat ground at z_ned = 0 (positive z is below ground), modelled as a kinematic constraint
//! applied after each integration step, not as a spring: if the new z ≥ 0 and the vehicle is
//! either moving down (v_z > 0) or its net non-contact vertical acceleration (thrust's NED z
//! component, gravity, drag and disturbance, evaluated at the new state) is not upward, the
//! vehicle is placed on the ground: z = 0, velocity and body rates zeroed, roll and pitch
//! levelled (it sits on its legs), yaw kept, `on_ground = true`. If it was already on the
//! ground before the step, its horizontal position and yaw are also kept from before the step
//! (ground friction holds it); on touchdown they are taken from the integrated state.
//! Otherwise `on_ground = false`. So a vehicle at rest lifts off as soon as the upward
//! thrust exceeds the weight (plus any downward disturbance). While on the ground the
//! accelerometer reads the normal force: −g along body z.
//!
//! # Robustness
//! Motor commands are clamped to [0, 1] (NaN → 0); non-finite wind or disturbance
//! components are treated as 0; a non-finite or non-positive `dt_s` leaves the state
//! unchanged. Nothing here panics.
//!
//! # Sources
//! Parrot/MathWorks `vehicleVars.m` constants (mass, inertia, rotor constants, command gain)
//! via `spec/simulator.md` §4, loaded from `config/airframes/mambo.toml`; the mixer signs are
//! the paper's Eq. 3 in the Parrot numbering (`spec/control.md` §1.3).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::rotor::{ROTOR_COUNT, RotorSet};
use crate::airframe::MamboAirframe;
use crate::environment::Disturbance;

/// Full state of the rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBodyState {
    /// Position of the centre of mass, NED, m (z < 0 is above the ground).
    pub pos_ned_m: Vector3<f64>,
    /// Velocity of the centre of mass, NED, m/s.
    pub vel_ned_m_s: Vector3<f64>,
    /// Attitude: rotates FRD body vectors into NED (v_ned = q · v_frd).
    pub att_body_to_ned: UnitQuaternion<f64>,
    /// Body angular rates p, q, r about FRD x, y, z, rad/s.
    pub rate_frd_rad_s: Vector3<f64>,
    /// Rotor speeds (magnitudes, ≥ 0) in Parrot order, rad/s.
    pub rotor_speed_rad_s: [f64; ROTOR_COUNT],
    /// True while the vehicle rests on the ground (z_ned = 0 constraint active).
    pub on_ground: bool,
}

impl RigidBodyState {
    /// At rest at `pos_ned_m` (NED, m) with level attitude and heading `yaw_rad` (rad, ZYX
    /// yaw), zero velocity and rates, rotors stopped; `on_ground` is true when z ≥ 0.
    pub fn at_rest(pos_ned_m: Vector3<f64>, yaw_rad: f64) -> Self {
        Self {
            pos_ned_m,
            vel_ned_m_s: Vector3::zeros(),
            att_body_to_ned: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad),
            rate_frd_rad_s: Vector3::zeros(),
            rotor_speed_rad_s: [0.0; ROTOR_COUNT],
            on_ground: pos_ned_m.z >= 0.0,
        }
    }

    /// ZYX Euler angles [roll φ, pitch θ, yaw ψ], rad; φ, ψ ∈ (−π, π], θ ∈ [−π/2, π/2].
    pub fn euler_zyx_rad(&self) -> [f64; 3] {
        let m = self.att_body_to_ned.to_rotation_matrix().into_inner();
        let roll = m[(2, 1)].atan2(m[(2, 2)]);
        let pitch = (-m[(2, 0)]).clamp(-1.0, 1.0).asin();
        let yaw = m[(1, 0)].atan2(m[(0, 0)]);
        [roll, pitch, yaw]
    }

    /// ZYX Euler-angle rates [φ̇, θ̇, ψ̇], rad/s, from the body rates:
    /// φ̇ = p + (q sφ + r cφ) tθ, θ̇ = q cφ − r sφ, ψ̇ = (q sφ + r cφ)/cθ.
    /// Singular (non-finite) at θ = ±π/2.
    pub fn euler_rates_rad_s(&self) -> [f64; 3] {
        let [roll, pitch, _] = self.euler_zyx_rad();
        let (sp, cp) = roll.sin_cos();
        let (p, q, r) = (
            self.rate_frd_rad_s.x,
            self.rate_frd_rad_s.y,
            self.rate_frd_rad_s.z,
        );
        let qr = q * sp + r * cp;
        [p + qr * pitch.tan(), q * cp - r * sp, qr / pitch.cos()]
    }
}

/// The Mambo rigid body: airframe, state and cached derived constants.
#[derive(Debug, Clone)]
pub struct RigidBody {
    airframe: MamboAirframe,
    state: RigidBodyState,
    rotors: RotorSet,
    inertia_kg_m2: Vector3<f64>,
    specific_force_frd_m_s2: Vector3<f64>,
}

/// Integrated part of the state (quaternion not normalised within a step).
#[derive(Debug, Clone, Copy)]
struct Kinematic {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    att: Quaternion<f64>,
    rate: Vector3<f64>,
}

/// Time derivative of [`Kinematic`].
#[derive(Debug, Clone, Copy)]
struct Derivative {
    pos: Vector3<f64>,
    vel: Vector3<f64>,
    att: Quaternion<f64>,
    rate: Vector3<f64>,
}

/// Inputs held constant over a step, already sanitised.
#[derive(Debug, Clone, Copy)]
struct Inputs {
    lin_acc_ned: Vector3<f64>,
    ang_acc_frd: Vector3<f64>,
    wind_ned: Vector3<f64>,
}

impl Inputs {
    fn none() -> Self {
        Self {
            lin_acc_ned: Vector3::zeros(),
            ang_acc_frd: Vector3::zeros(),
            wind_ned: Vector3::zeros(),
        }
    }
}

fn finite_or_zero(v: Vector3<f64>) -> Vector3<f64> {
    v.map(|x| if x.is_finite() { x } else { 0.0 })
}

impl Kinematic {
    fn of(s: &RigidBodyState) -> Self {
        Self {
            pos: s.pos_ned_m,
            vel: s.vel_ned_m_s,
            att: s.att_body_to_ned.into_inner(),
            rate: s.rate_frd_rad_s,
        }
    }

    fn add(&self, d: &Derivative, h: f64) -> Self {
        Self {
            pos: self.pos + d.pos * h,
            vel: self.vel + d.vel * h,
            att: self.att + d.att * h,
            rate: self.rate + d.rate * h,
        }
    }
}

impl RigidBody {
    /// Rigid body with the given airframe, starting from `initial`.
    pub fn new(airframe: MamboAirframe, initial: RigidBodyState) -> Self {
        let b = &airframe.body;
        let mut body = Self {
            airframe,
            state: initial,
            rotors: RotorSet::new(airframe.rotors),
            inertia_kg_m2: Vector3::new(b.inertia_xx_kg_m2, b.inertia_yy_kg_m2, b.inertia_zz_kg_m2),
            specific_force_frd_m_s2: Vector3::zeros(),
        };
        body.specific_force_frd_m_s2 = if initial.on_ground {
            body.ground_specific_force(&initial.att_body_to_ned)
        } else {
            let k = Kinematic::of(&initial);
            let (_, f) = body.derivative(&k, &initial.rotor_speed_rad_s, &Inputs::none());
            initial.att_body_to_ned.inverse_transform_vector(&f) / b.mass_kg
        };
        body
    }

    /// Current state.
    pub fn state(&self) -> &RigidBodyState {
        &self.state
    }

    /// The airframe parameters.
    pub fn airframe(&self) -> &MamboAirframe {
        &self.airframe
    }

    /// The rotor set (layout and rotor constants) of the airframe.
    pub fn rotors(&self) -> &RotorSet {
        &self.rotors
    }

    /// One RK4 step of length `dt_s` (s) with the normalised motor commands `motor_cmd`
    /// (Parrot order, each clamped to [0, 1]), the disturbance (NED m/s² and FRD rad/s²) and
    /// the wind velocity `wind_ned_m_s` (NED, m/s) held constant, followed by the ground
    /// constraint (module doc).
    pub fn step(
        &mut self,
        motor_cmd: [f64; ROTOR_COUNT],
        disturbance: &Disturbance,
        wind_ned_m_s: Vector3<f64>,
        dt_s: f64,
    ) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        let inputs = Inputs {
            lin_acc_ned: finite_or_zero(Vector3::from(disturbance.lin_acc_ned_m_s2)),
            ang_acc_frd: finite_or_zero(Vector3::from(disturbance.ang_acc_rad_s2)),
            wind_ned: finite_or_zero(wind_ned_m_s),
        };
        let prev = self.state;
        let omega_ss = self.rotors.steady_state_omega_rad_s(motor_cmd);
        let omega_0 = self
            .rotors
            .lagged_omega_rad_s(prev.rotor_speed_rad_s, omega_ss, 0.0);
        let omega_half =
            self.rotors
                .lagged_omega_rad_s(prev.rotor_speed_rad_s, omega_ss, 0.5 * dt_s);
        let omega_end = self
            .rotors
            .lagged_omega_rad_s(prev.rotor_speed_rad_s, omega_ss, dt_s);

        let h = dt_s;
        let s0 = Kinematic::of(&prev);
        let (k1, _) = self.derivative(&s0, &omega_0, &inputs);
        let (k2, _) = self.derivative(&s0.add(&k1, 0.5 * h), &omega_half, &inputs);
        let (k3, _) = self.derivative(&s0.add(&k2, 0.5 * h), &omega_half, &inputs);
        let (k4, _) = self.derivative(&s0.add(&k3, h), &omega_end, &inputs);
        let h6 = h / 6.0;
        let new = Kinematic {
            pos: s0.pos + (k1.pos + (k2.pos + k3.pos) * 2.0 + k4.pos) * h6,
            vel: s0.vel + (k1.vel + (k2.vel + k3.vel) * 2.0 + k4.vel) * h6,
            att: s0.att + (k1.att + (k2.att + k3.att) * 2.0 + k4.att) * h6,
            rate: s0.rate + (k1.rate + (k2.rate + k3.rate) * 2.0 + k4.rate) * h6,
        };
        let att = UnitQuaternion::new_normalize(new.att);
        let new = Kinematic {
            att: att.into_inner(),
            ..new
        };

        let (d_end, f_end) = self.derivative(&new, &omega_end, &inputs);
        let contact = new.pos.z >= 0.0 && (new.vel.z > 0.0 || d_end.vel.z >= 0.0);
        if contact {
            let (x, y, yaw) = if prev.on_ground {
                let [_, _, yaw] = prev.euler_zyx_rad();
                (prev.pos_ned_m.x, prev.pos_ned_m.y, yaw)
            } else {
                let yaw = RigidBodyState {
                    att_body_to_ned: att,
                    ..prev
                }
                .euler_zyx_rad()[2];
                (new.pos.x, new.pos.y, yaw)
            };
            let level = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
            self.state = RigidBodyState {
                pos_ned_m: Vector3::new(x, y, 0.0),
                vel_ned_m_s: Vector3::zeros(),
                att_body_to_ned: level,
                rate_frd_rad_s: Vector3::zeros(),
                rotor_speed_rad_s: omega_end,
                on_ground: true,
            };
            self.specific_force_frd_m_s2 = self.ground_specific_force(&level);
        } else {
            self.state = RigidBodyState {
                pos_ned_m: new.pos,
                vel_ned_m_s: new.vel,
                att_body_to_ned: att,
                rate_frd_rad_s: new.rate,
                rotor_speed_rad_s: omega_end,
                on_ground: false,
            };
            self.specific_force_frd_m_s2 =
                att.inverse_transform_vector(&f_end) / self.airframe.body.mass_kg;
        }
    }

    /// Specific force (what an ideal accelerometer at the centre of mass reads), FRD, m/s²:
    /// the non-gravitational forces over the mass at the end of the last step (thrust, drag,
    /// disturbance; on the ground the normal force, i.e. −g along body z when level).
    pub fn specific_force_frd_m_s2(&self) -> Vector3<f64> {
        self.specific_force_frd_m_s2
    }

    /// Specific force at rest on the ground (zero acceleration): R⁻¹·(0, 0, −g), FRD, m/s².
    fn ground_specific_force(&self, att: &UnitQuaternion<f64>) -> Vector3<f64> {
        att.inverse_transform_vector(&Vector3::new(0.0, 0.0, -self.airframe.body.gravity_m_s2))
    }

    /// State derivative and the non-gravitational force (NED, N) at `s` with rotor speeds
    /// `omega` (rad/s).
    fn derivative(
        &self,
        s: &Kinematic,
        omega: &[f64; ROTOR_COUNT],
        inputs: &Inputs,
    ) -> (Derivative, Vector3<f64>) {
        let body = &self.airframe.body;
        let m = body.mass_kg;
        let r = UnitQuaternion::new_normalize(s.att);
        let wrench = self.rotors.wrench(omega);

        let thrust_ned = r.transform_vector(&wrench.force_frd_n());
        let drag_ned = -(s.vel - inputs.wind_ned) * body.linear_drag_n_s_m;
        let force_ned = thrust_ned + drag_ned + inputs.lin_acc_ned * m;
        let vel_dot = Vector3::new(0.0, 0.0, body.gravity_m_s2) + force_ned / m;

        let w = s.rate;
        let i_w = self.inertia_kg_m2.component_mul(&w);
        let torque = wrench.torque_frd_n_m + self.rotors.gyroscopic_torque_frd_n_m(omega, &w)
            - w.cross(&i_w)
            - w * body.angular_drag_n_m_s_rad;
        let rate_dot = torque.component_div(&self.inertia_kg_m2) + inputs.ang_acc_frd;

        let att_dot = s.att * Quaternion::from_imag(w) * 0.5;

        (
            Derivative {
                pos: s.vel,
                vel: vel_dot,
                att: att_dot,
                rate: rate_dot,
            },
            force_ned,
        )
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use std::path::Path;

    use super::*;

    const DT: f64 = 0.001;

    fn mambo() -> MamboAirframe {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/airframes/mambo.toml"
        ));
        MamboAirframe::load(path).expect("mambo.toml loads")
    }

    fn no_drag(mut a: MamboAirframe) -> MamboAirframe {
        a.body.linear_drag_n_s_m = 0.0;
        a.body.angular_drag_n_m_s_rad = 0.0;
        a
    }

    fn hover_omega(a: &MamboAirframe) -> f64 {
        (a.body.mass_kg * a.body.gravity_m_s2 / (4.0 * a.rotors.thrust_coefficient_n_per_rad2_s2))
            .sqrt()
    }

    fn hover_command(a: &MamboAirframe) -> f64 {
        a.body.mass_kg * a.body.gravity_m_s2 / (4.0 * a.thrust_max_per_rotor_n())
    }

    /// In the air at `z` with every rotor at the hover speed.
    fn hovering(a: MamboAirframe, z: f64) -> RigidBody {
        let mut s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, z), 0.0);
        s.rotor_speed_rad_s = [hover_omega(&a); 4];
        RigidBody::new(a, s)
    }

    fn run(body: &mut RigidBody, cmd: [f64; 4], seconds: f64) {
        let n = (seconds / DT).round() as usize;
        for _ in 0..n {
            body.step(cmd, &Disturbance::default(), Vector3::zeros(), DT);
        }
    }

    #[test]
    fn airframe_file_loads_with_parrot_thrust_limits() {
        let a = mambo();
        assert!((a.thrust_max_per_rotor_n() - 0.3267).abs() < 1e-3);
        assert!((a.thrust_to_weight() - 2.1).abs() < 0.05);
        assert!((a.omega_max_rad_s() - 2631.0).abs() < 1.0);
        let body = hovering(a, -1.0);
        assert!(
            (body.rotors().thrust_max_per_rotor_n() - a.thrust_max_per_rotor_n()).abs() < 1e-15
        );
    }

    #[test]
    fn hover_is_an_equilibrium_for_ten_seconds() {
        let a = mambo();
        let c = hover_command(&a);
        let mut body = hovering(a, -1.0);
        run(&mut body, [c; 4], 10.0);
        let s = body.state();
        assert!(
            (s.pos_ned_m - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
            "{:?}",
            s.pos_ned_m
        );
        let [roll, pitch, yaw] = s.euler_zyx_rad();
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12 && yaw.abs() < 1e-12);
        assert!(!s.on_ground);
        // The accelerometer reads the thrust: −g along body z.
        let f = body.specific_force_frd_m_s2();
        assert!((f - Vector3::new(0.0, 0.0, -a.body.gravity_m_s2)).norm() < 1e-9);
    }

    #[test]
    fn free_fall_matches_closed_form() {
        let a = no_drag(mambo());
        let mut body = RigidBody::new(
            a,
            RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -100.0), 0.0),
        );
        run(&mut body, [0.0; 4], 2.0);
        let g = a.body.gravity_m_s2;
        let t: f64 = 2.0;
        let s = body.state();
        assert!((s.pos_ned_m.z - (-100.0 + 0.5 * g * t * t)).abs() < 1e-9);
        assert!((s.vel_ned_m_s.z - g * t).abs() < 1e-9);
        assert!(s.pos_ned_m.xy().norm() < 1e-12);
        // Free fall: the accelerometer reads zero.
        assert!(body.specific_force_frd_m_s2().norm() < 1e-12);
    }

    #[test]
    fn rests_on_ground_below_hover_thrust() {
        let a = mambo();
        let c = 0.5 * hover_command(&a);
        let mut body = RigidBody::new(a, RigidBodyState::at_rest(Vector3::zeros(), 0.3));
        assert!(body.state().on_ground);
        for _ in 0..2000 {
            body.step([c; 4], &Disturbance::default(), Vector3::zeros(), DT);
            let s = body.state();
            assert_eq!(s.pos_ned_m.z, 0.0);
            assert!(s.on_ground);
        }
        let s = body.state();
        assert_eq!(s.vel_ned_m_s, Vector3::zeros());
        assert!((s.euler_zyx_rad()[2] - 0.3).abs() < 1e-12);
        let f = body.specific_force_frd_m_s2();
        assert!((f - Vector3::new(0.0, 0.0, -a.body.gravity_m_s2)).norm() < 1e-12);
    }

    #[test]
    fn lifts_off_with_full_command() {
        let a = mambo();
        let mut body = RigidBody::new(a, RigidBodyState::at_rest(Vector3::zeros(), 0.0));
        run(&mut body, [1.0; 4], 1.0);
        let s = body.state();
        assert!(s.pos_ned_m.z < -0.1, "z = {}", s.pos_ned_m.z);
        assert!(!s.on_ground);
    }

    #[test]
    fn lifts_off_just_above_hover_command_and_not_below() {
        let a = mambo();
        let c = hover_command(&a);
        let mut below = RigidBody::new(a, RigidBodyState::at_rest(Vector3::zeros(), 0.0));
        run(&mut below, [0.99 * c; 4], 1.0);
        assert!(below.state().on_ground);
        let mut above = RigidBody::new(a, RigidBodyState::at_rest(Vector3::zeros(), 0.0));
        run(&mut above, [1.01 * c; 4], 1.0);
        assert!(!above.state().on_ground);
        assert!(above.state().pos_ned_m.z < 0.0);
    }

    #[test]
    fn tilted_landing_levels_and_keeps_yaw() {
        let a = mambo();
        let mut s = RigidBodyState::at_rest(Vector3::new(1.0, 2.0, -0.05), 0.0);
        s.att_body_to_ned = UnitQuaternion::from_euler_angles(0.2, -0.1, 0.7);
        s.vel_ned_m_s = Vector3::new(0.0, 0.0, 1.0);
        let mut body = RigidBody::new(a, s);
        run(&mut body, [0.0; 4], 0.5);
        let s = body.state();
        assert!(s.on_ground);
        assert_eq!(s.pos_ned_m.z, 0.0);
        let [roll, pitch, yaw] = s.euler_zyx_rad();
        assert!(roll.abs() < 1e-12 && pitch.abs() < 1e-12);
        assert!((yaw - 0.7).abs() < 1e-9, "yaw {yaw}");
        assert_eq!(s.rate_frd_rad_s, Vector3::zeros());
    }

    /// Steps from hover with `delta` added to the hover command of the chosen rotors.
    fn rates_after_bump(raise: [bool; 4]) -> Vector3<f64> {
        let a = mambo();
        let c = hover_command(&a);
        let cmd = raise.map(|r| if r { c + 0.05 } else { c });
        let mut body = hovering(a, -10.0);
        run(&mut body, cmd, 0.05);
        body.state().rate_frd_rad_s
    }

    #[test]
    fn left_rotors_roll_right_positive() {
        let w = rates_after_bump([true, false, false, true]);
        assert!(w.x > 0.1, "{w:?}");
        assert!(w.y.abs() < 1e-9 && w.z.abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn front_rotors_pitch_nose_up_positive() {
        let w = rates_after_bump([true, true, false, false]);
        assert!(w.y > 0.1, "{w:?}");
        assert!(w.x.abs() < 1e-9 && w.z.abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn ccw_rotors_yaw_positive_by_reaction_torque() {
        let w = rates_after_bump([false, true, false, true]);
        assert!(w.z > 0.01, "{w:?}");
        assert!(w.x.abs() < 1e-9 && w.y.abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn motor_lag_reaches_63_percent_after_one_time_constant() {
        let a = mambo();
        assert_eq!(a.rotors.motor_time_constant_s, 0.02);
        let mut body = RigidBody::new(
            a,
            RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -100.0), 0.0),
        );
        let w_ss = body.rotors().steady_state_omega_rad_s([0.5; 4])[0];
        run(&mut body, [0.5; 4], a.rotors.motor_time_constant_s);
        for w in body.state().rotor_speed_rad_s {
            let frac = w / w_ss;
            assert!((frac - 0.632).abs() < 0.005, "fraction {frac}");
        }

        let mut instant = a;
        instant.rotors.motor_time_constant_s = 0.0;
        let mut body = RigidBody::new(
            instant,
            RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -100.0), 0.0),
        );
        body.step([0.5; 4], &Disturbance::default(), Vector3::zeros(), DT);
        for w in body.state().rotor_speed_rad_s {
            assert!((w - w_ss).abs() < 1e-9);
        }
    }

    #[test]
    fn quaternion_stays_unit_while_tumbling() {
        let a = mambo();
        let mut s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -1.0e4), 0.0);
        s.rate_frd_rad_s = Vector3::new(0.5, -1.0, 2.0);
        let mut body = RigidBody::new(a, s);
        let mut max_rate: f64 = 0.0;
        for _ in 0..10_000 {
            body.step(
                [0.5, 0.48, 0.5, 0.49],
                &Disturbance::default(),
                Vector3::zeros(),
                DT,
            );
            let s = body.state();
            assert!((s.att_body_to_ned.quaternion().norm() - 1.0).abs() < 1e-12);
            max_rate = max_rate.max(s.rate_frd_rad_s.norm());
        }
        assert!(max_rate > 5.0, "max rate {max_rate}");
        assert!(!body.state().on_ground);
    }

    #[test]
    fn euler_rates_match_finite_difference() {
        let a = mambo();
        let c = hover_command(&a);
        let mut s = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -100.0), 0.0);
        s.att_body_to_ned = UnitQuaternion::from_euler_angles(0.2, -0.15, 0.5);
        s.rate_frd_rad_s = Vector3::new(0.1, -0.2, 0.3);
        s.rotor_speed_rad_s = [hover_omega(&a); 4];
        let mut body = RigidBody::new(a, s);
        let mut states = vec![*body.state()];
        for _ in 0..2000 {
            body.step([c; 4], &Disturbance::default(), Vector3::zeros(), DT);
            states.push(*body.state());
        }
        for k in 1..states.len() - 1 {
            let e0 = states[k - 1].euler_zyx_rad();
            let e1 = states[k + 1].euler_zyx_rad();
            let rates = states[k].euler_rates_rad_s();
            for j in 0..3 {
                let fd = (e1[j] - e0[j]) / (2.0 * DT);
                assert!(
                    (fd - rates[j]).abs() < 1e-6,
                    "k {k} axis {j}: {fd} vs {}",
                    rates[j]
                );
            }
        }
    }

    #[test]
    fn euler_angles_round_trip_zyx() {
        let mut s = RigidBodyState::at_rest(Vector3::zeros(), 0.0);
        s.att_body_to_ned = UnitQuaternion::from_euler_angles(0.3, -0.4, 2.5);
        let [r, p, y] = s.euler_zyx_rad();
        assert!((r - 0.3).abs() < 1e-12 && (p + 0.4).abs() < 1e-12 && (y - 2.5).abs() < 1e-12);
        // Body x axis with pure yaw 90° points east.
        s.att_body_to_ned =
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let x_ned = s.att_body_to_ned * Vector3::x();
        assert!((x_ned - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn disturbance_enters_at_acceleration_level() {
        let a = no_drag(mambo());
        let c = hover_command(&a);
        let mut body = hovering(a, -10.0);
        let d = Disturbance {
            lin_acc_ned_m_s2: [0.5, 0.0, 0.0],
            ang_acc_rad_s2: [0.0, 0.0, 1.0],
        };
        for _ in 0..100 {
            body.step([c; 4], &d, Vector3::zeros(), DT);
        }
        let s = body.state();
        assert!((s.vel_ned_m_s.x - 0.05).abs() < 1e-6, "{:?}", s.vel_ned_m_s);
        assert!(
            (s.rate_frd_rad_s.z - 0.1).abs() < 1e-6,
            "{:?}",
            s.rate_frd_rad_s
        );
    }

    #[test]
    fn wind_drags_towards_air_velocity() {
        let a = mambo();
        let c = hover_command(&a);
        let mut body = hovering(a, -10.0);
        body.step(
            [c; 4],
            &Disturbance::default(),
            Vector3::new(2.0, 0.0, 0.0),
            DT,
        );
        // v̇ = (c/m)(wind − v): v = wind·(1 − e^(−c t / m)).
        let k = a.body.linear_drag_n_s_m / a.body.mass_kg;
        let expected = 2.0 * (1.0 - (-k * DT).exp());
        assert!((body.state().vel_ned_m_s.x - expected).abs() < 1e-12);
    }

    #[test]
    fn nan_inputs_do_not_corrupt_the_state() {
        let a = mambo();
        let mut body = hovering(a, -10.0);
        let d = Disturbance {
            lin_acc_ned_m_s2: [f64::NAN, 0.0, f64::INFINITY],
            ang_acc_rad_s2: [f64::NAN; 3],
        };
        body.step(
            [f64::NAN, 2.0, -1.0, 0.5],
            &d,
            Vector3::new(f64::NAN, 0.0, 0.0),
            DT,
        );
        body.step(
            [0.5; 4],
            &Disturbance::default(),
            Vector3::zeros(),
            f64::NAN,
        );
        body.step([0.5; 4], &Disturbance::default(), Vector3::zeros(), -1.0);
        let s = body.state();
        assert!(s.pos_ned_m.iter().all(|x| x.is_finite()));
        assert!(s.vel_ned_m_s.iter().all(|x| x.is_finite()));
        assert!(s.rate_frd_rad_s.iter().all(|x| x.is_finite()));
        assert!(s.rotor_speed_rad_s.iter().all(|x| x.is_finite()));
        assert!(body.specific_force_frd_m_s2().iter().all(|x| x.is_finite()));
    }
}
