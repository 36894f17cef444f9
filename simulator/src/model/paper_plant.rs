//! The paper's idealised plant, Eqs. 1–10 of Noordin et al. (2022), written in NED.
//!
//! State: position and velocity (NED, m and m/s), ZYX Euler angles (roll φ, pitch θ,
//! yaw ψ of the FRD body) and their time derivatives. Like the paper (Eq. 2), the rotational
//! dynamics are written directly in Euler rates, with no body-rate kinematics.
//!
//! ```text
//! ẍ = −(U1/m)(cφ sθ cψ + sφ sψ) + d_x          (Eq. 1, NED; mirror of spec/control.md §1.2)
//! ÿ = −(U1/m)(cφ sθ sψ − sφ cψ) + d_y
//! z̈ =  g − (U1/m) cφ cθ         + d_z          (z down: the paper's own row 3)
//! φ̈ = a1 ψ̇ θ̇ − a2 Ωd θ̇ + b1 U2 + d_φ          (Eq. 2 with Eq. 4's coefficients)
//! θ̈ = a3 ψ̇ φ̇ + a4 Ωd φ̇ + b2 U3 + d_θ
//! ψ̈ = a5 θ̇ φ̇            + b3 U4 + d_ψ
//! ```
//! The rotational rows keep their form under the NED ↔ z-up mirror (θ, ψ, U3, U4 and Ωd all
//! change sign), which `tests::mirror_*` checks against the z-up equations of the spec.
//! Ωd = −Ω1 + Ω2 − Ω3 + Ω4 comes from the inverse of Eq. 3 applied to the inputs, with each
//! Ωi² clamped to ≥ 0. Integration is classic RK4 with the inputs held over the step.

use crate::airframe::PaperAirframe;
use crate::environment::Disturbance;

/// State of the paper plant. NED world frame, FRD body, ZYX Euler angles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperState {
    /// Position, NED, m.
    pub pos_ned_m: [f64; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub euler_rad: [f64; 3],
    /// Time derivatives of roll, pitch, yaw, rad/s.
    pub euler_rate_rad_s: [f64; 3],
}

impl PaperState {
    fn to_array(self) -> [f64; 12] {
        let mut a = [0.0; 12];
        a[0..3].copy_from_slice(&self.pos_ned_m);
        a[3..6].copy_from_slice(&self.vel_ned_m_s);
        a[6..9].copy_from_slice(&self.euler_rad);
        a[9..12].copy_from_slice(&self.euler_rate_rad_s);
        a
    }

    fn from_array(a: &[f64; 12]) -> Self {
        Self {
            pos_ned_m: [a[0], a[1], a[2]],
            vel_ned_m_s: [a[3], a[4], a[5]],
            euler_rad: [a[6], a[7], a[8]],
            euler_rate_rad_s: [a[9], a[10], a[11]],
        }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.to_array().iter().all(|v| v.is_finite())
    }
}

/// The coefficients of Eq. 4 derived from Table 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PaperCoefficients {
    /// (Iyy − Izz)/Ixx.
    pub a1: f64,
    /// Jr/Ixx, 1/... (kg·m² / kg·m²).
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

impl PaperCoefficients {
    /// Eq. 4's a1..a5, b1..b3 from the airframe.
    pub fn from_airframe(a: &PaperAirframe) -> Self {
        let (ixx, iyy, izz) = (a.inertia_xx_kg_m2, a.inertia_yy_kg_m2, a.inertia_zz_kg_m2);
        Self {
            a1: (iyy - izz) / ixx,
            a2: a.rotor_inertia_kg_m2 / ixx,
            a3: (izz - ixx) / iyy,
            a4: a.rotor_inertia_kg_m2 / iyy,
            a5: (ixx - iyy) / izz,
            b1: a.arm_m / ixx,
            b2: a.arm_m / iyy,
            b3: 1.0 / izz,
        }
    }
}

/// Ωd = −Ω1 + Ω2 − Ω3 + Ω4 from the inverse of Eq. 3, with every Ωi² clamped to ≥ 0.
/// `b` and `d` are the thrust and drag coefficients in the units U is written in.
pub fn omega_d_from_inputs(u: [f64; 4], b: f64, d: f64) -> f64 {
    let [u1, u2, u3, u4] = u;
    let w1 = u1 / (4.0 * b) + u2 / (4.0 * b) + u3 / (4.0 * b) - u4 / (4.0 * d);
    let w2 = u1 / (4.0 * b) - u2 / (4.0 * b) + u3 / (4.0 * b) + u4 / (4.0 * d);
    let w3 = u1 / (4.0 * b) - u2 / (4.0 * b) - u3 / (4.0 * b) - u4 / (4.0 * d);
    let w4 = u1 / (4.0 * b) + u2 / (4.0 * b) - u3 / (4.0 * b) + u4 / (4.0 * d);
    let r = |w: f64| {
        if w.is_finite() {
            w.max(0.0).sqrt()
        } else {
            0.0
        }
    };
    -r(w1) + r(w2) - r(w3) + r(w4)
}

/// The paper plant with its state.
#[derive(Debug, Clone)]
pub struct PaperPlant {
    airframe: PaperAirframe,
    coeffs: PaperCoefficients,
    state: PaperState,
}

impl PaperPlant {
    /// A plant at `initial`.
    pub fn new(airframe: PaperAirframe, initial: PaperState) -> Self {
        Self {
            coeffs: PaperCoefficients::from_airframe(&airframe),
            airframe,
            state: initial,
        }
    }

    /// The current state.
    pub fn state(&self) -> &PaperState {
        &self.state
    }

    /// The airframe parameters.
    pub fn airframe(&self) -> &PaperAirframe {
        &self.airframe
    }

    /// The Eq. 4 coefficients in use.
    pub fn coefficients(&self) -> &PaperCoefficients {
        &self.coeffs
    }

    /// Time derivative of the state vector for inputs `u` = (U1 N, U2 N, U3 N, U4 N·m).
    fn derivative(
        &self,
        x: &[f64; 12],
        u: [f64; 4],
        omega_d: f64,
        dist: &Disturbance,
    ) -> [f64; 12] {
        let a = &self.airframe;
        let c = &self.coeffs;
        let (sphi, cphi) = x[6].sin_cos();
        let (sth, cth) = x[7].sin_cos();
        let (spsi, cpsi) = x[8].sin_cos();
        let (dphi, dth, dpsi) = (x[9], x[10], x[11]);
        let t_m = u[0] / a.mass_kg;
        let dl = dist.lin_acc_ned_m_s2;
        let da = dist.ang_acc_rad_s2;
        [
            x[3],
            x[4],
            x[5],
            -t_m * (cphi * sth * cpsi + sphi * spsi) + dl[0],
            -t_m * (cphi * sth * spsi - sphi * cpsi) + dl[1],
            a.gravity_m_s2 - t_m * cphi * cth + dl[2],
            dphi,
            dth,
            dpsi,
            c.a1 * dpsi * dth - c.a2 * omega_d * dth + c.b1 * u[1] + da[0],
            c.a3 * dpsi * dphi + c.a4 * omega_d * dphi + c.b2 * u[2] + da[1],
            c.a5 * dth * dphi + c.b3 * u[3] + da[2],
        ]
    }

    /// Advance by `dt_s` with inputs `u` = (U1 N, U2 N, U3 N, U4 N·m) and `dist` held constant
    /// (one RK4 step).
    pub fn step(&mut self, u: [f64; 4], dist: &Disturbance, dt_s: f64) {
        let omega_d = omega_d_from_inputs(
            u,
            self.airframe.thrust_coefficient,
            self.airframe.drag_coefficient,
        );
        let x = self.state.to_array();
        let k1 = self.derivative(&x, u, omega_d, dist);
        let k2 = self.derivative(&axpy(&x, 0.5 * dt_s, &k1), u, omega_d, dist);
        let k3 = self.derivative(&axpy(&x, 0.5 * dt_s, &k2), u, omega_d, dist);
        let k4 = self.derivative(&axpy(&x, dt_s, &k3), u, omega_d, dist);
        let mut next = x;
        for i in 0..12 {
            next[i] += dt_s / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.state = PaperState::from_array(&next);
    }

    /// The inputs that hold the plant still in level hover: U1 = m·g, U2 = U3 = U4 = 0.
    pub fn hover_inputs(&self) -> [f64; 4] {
        [
            self.airframe.mass_kg * self.airframe.gravity_m_s2,
            0.0,
            0.0,
            0.0,
        ]
    }
}

fn axpy(x: &[f64; 12], h: f64, k: &[f64; 12]) -> [f64; 12] {
    let mut out = *x;
    for i in 0..12 {
        out[i] += h * k[i];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant_at(z: f64) -> PaperPlant {
        PaperPlant::new(
            PaperAirframe::table1(),
            PaperState {
                pos_ned_m: [0.0, 0.0, z],
                ..PaperState::default()
            },
        )
    }

    #[test]
    fn derived_coefficients_match_the_spec_table() {
        let c = PaperCoefficients::from_airframe(&PaperAirframe::table1());
        assert!((c.a1 - -0.485687).abs() < 1e-6);
        assert!((c.a2 - 1.75172e-3).abs() < 1e-8);
        assert!((c.a3 - 0.581859).abs() < 1e-6);
        assert!((c.a4 - 1.42416e-3).abs() < 1e-8);
        assert!((c.a5 - -0.134057).abs() < 1e-6);
        assert!((c.b1 - 1070.588).abs() < 1e-3);
        assert!((c.b2 - 870.397).abs() < 1e-3);
        assert!((c.b3 - 10000.0).abs() < 1e-9);
    }

    #[test]
    fn hover_inputs_hold_the_plant_still_for_ten_seconds() {
        let mut p = plant_at(-1.0);
        let u = p.hover_inputs();
        for _ in 0..10_000 {
            p.step(u, &Disturbance::default(), 1e-3);
        }
        let s = p.state();
        assert!((s.pos_ned_m[2] + 1.0).abs() < 1e-12, "z {}", s.pos_ned_m[2]);
        assert!(s.pos_ned_m[0].abs() < 1e-12 && s.pos_ned_m[1].abs() < 1e-12);
        assert!(s.euler_rad.iter().all(|a| a.abs() < 1e-12));
    }

    #[test]
    fn free_fall_follows_half_g_t_squared() {
        let mut p = plant_at(-100.0);
        for _ in 0..2000 {
            p.step([0.0; 4], &Disturbance::default(), 1e-3);
        }
        let g = 9.81;
        let s = p.state();
        assert!((s.pos_ned_m[2] - (-100.0 + 0.5 * g * 4.0)).abs() < 1e-9);
        assert!((s.vel_ned_m_s[2] - g * 2.0).abs() < 1e-9);
    }

    #[test]
    fn positive_pitch_tilts_thrust_backwards_and_positive_roll_to_the_right() {
        // NED/FRD: nose up (θ > 0) accelerates towards −x; right wing down (φ > 0) towards +y.
        let mut p = plant_at(-1.0);
        p.state.euler_rad = [0.0, 0.1, 0.0];
        p.step(p.hover_inputs(), &Disturbance::default(), 1e-3);
        assert!(p.state().vel_ned_m_s[0] < 0.0);
        let mut q = plant_at(-1.0);
        q.state.euler_rad = [0.1, 0.0, 0.0];
        q.step(q.hover_inputs(), &Disturbance::default(), 1e-3);
        assert!(q.state().vel_ned_m_s[1] > 0.0);
    }

    /// The z-up equations of spec/control.md §1.2, written verbatim, for the mirror test.
    fn zup_derivative(a: &PaperAirframe, x: &[f64; 12], u: [f64; 4], omega_d: f64) -> [f64; 12] {
        let c = PaperCoefficients::from_airframe(a);
        let (sphi, cphi) = x[6].sin_cos();
        let (sth, cth) = x[7].sin_cos();
        let (spsi, cpsi) = x[8].sin_cos();
        let (dphi, dth, dpsi) = (x[9], x[10], x[11]);
        let t_m = u[0] / a.mass_kg;
        [
            x[3],
            x[4],
            x[5],
            t_m * (cphi * sth * cpsi + sphi * spsi),
            t_m * (cphi * sth * spsi - sphi * cpsi),
            -a.gravity_m_s2 + t_m * cphi * cth,
            dphi,
            dth,
            dpsi,
            c.a1 * dpsi * dth - c.a2 * omega_d * dth + c.b1 * u[1],
            c.a3 * dpsi * dphi + c.a4 * omega_d * dphi + c.b2 * u[2],
            c.a5 * dth * dphi + c.b3 * u[3],
        ]
    }

    /// z_up = −z_ned, y_up = −y_ned, θ_up = −θ_ned, ψ_up = −ψ_ned (and their derivatives).
    fn mirror(x: &[f64; 12]) -> [f64; 12] {
        let sign = [1., -1., -1., 1., -1., -1., 1., -1., -1., 1., -1., -1.];
        let mut m = *x;
        for i in 0..12 {
            m[i] *= sign[i];
        }
        m
    }

    #[test]
    fn mirror_ned_derivative_equals_mirrored_zup_derivative() {
        let a = PaperAirframe::table1();
        let p = plant_at(-1.0);
        let x = [
            0.3, -0.2, -1.1, 0.5, -0.4, 0.2, 0.2, -0.15, 0.7, 0.9, -1.3, 0.4,
        ];
        let u_ned = [0.7, 0.01, -0.02, 0.003];
        let od_ned = 0.37;
        // Inputs and Ωd in the z-up reading: U3, U4 and Ωd change sign.
        let u_up = [u_ned[0], u_ned[1], -u_ned[2], -u_ned[3]];
        let ned = p.derivative(&x, u_ned, od_ned, &Disturbance::default());
        let up = zup_derivative(&a, &mirror(&x), u_up, -od_ned);
        let back = mirror(&up);
        for i in 0..12 {
            assert!(
                (ned[i] - back[i]).abs() < 1e-12,
                "component {i}: {} vs {}",
                ned[i],
                back[i]
            );
        }
    }

    #[test]
    fn omega_d_is_zero_in_pure_thrust_and_signed_by_yaw_torque() {
        let a = PaperAirframe::table1();
        let b = a.thrust_coefficient;
        let d = a.drag_coefficient;
        assert!(omega_d_from_inputs([0.6, 0.0, 0.0, 0.0], b, d).abs() < 1e-12);
        assert!(omega_d_from_inputs([0.6, 0.0, 0.0, 1e-4], b, d) > 0.0);
        assert!(omega_d_from_inputs([0.6, 0.0, 0.0, -1e-4], b, d) < 0.0);
    }
}
