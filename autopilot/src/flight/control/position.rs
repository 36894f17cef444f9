//! The outer loop: Eq. 11's small-angle translational model and its inverse, Eq. 12, in NED;
//! and the command filter that gives the attitude references their derivatives.
//!
//! NED/FRD small-angle model (the mirror of `spec/control.md` §2):
//! ```text
//! [ẍ; ÿ] = (U1/m)·[−sψ  −cψ;  cψ  −sψ]·[φd; θd]                  (Eq. 11)
//! φd = (m/U1)·(−sψd·ax + cψd·ay),  θd = (m/U1)·(−cψd·ax − sψd·ay)   (Eq. 12)
//! ```
//! (Nose up, θ > 0, accelerates towards −x; right wing down, φ > 0, towards +y.)

/// Eq. 12: roll and pitch references (rad) for virtual accelerations `ax`, `ay` (NED, m/s²),
/// yaw reference `yaw_rad`, collective thrust `u1_n` (N) and mass `mass_kg`. Both are
/// clamped to ±`max_tilt_rad`.
pub fn attitude_from_acceleration(
    ax_m_s2: f64,
    ay_m_s2: f64,
    yaw_rad: f64,
    u1_n: f64,
    mass_kg: f64,
    max_tilt_rad: f64,
) -> (f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    let k = mass_kg / u1_n;
    let phi = k * (-s * ax_m_s2 + c * ay_m_s2);
    let theta = k * (-c * ax_m_s2 - s * ay_m_s2);
    let clamp = |a: f64| {
        if a.is_finite() {
            a.clamp(-max_tilt_rad, max_tilt_rad)
        } else {
            0.0
        }
    };
    (clamp(phi), clamp(theta))
}

/// Eq. 11: horizontal acceleration (NED, m/s²) that small roll/pitch angles give.
pub fn acceleration_from_attitude(
    roll_rad: f64,
    pitch_rad: f64,
    yaw_rad: f64,
    u1_n: f64,
    mass_kg: f64,
) -> (f64, f64) {
    let (s, c) = yaw_rad.sin_cos();
    let k = u1_n / mass_kg;
    (
        k * (-s * roll_rad - c * pitch_rad),
        k * (c * roll_rad - s * pitch_rad),
    )
}

/// Second-order command filter `ẍf = ω²(r − xf) − 2ζω·ẋf` giving a smooth reference, its
/// rate and its acceleration (`spec/control.md` §2: ω = 40 rad/s, ζ = 1). Integrated by
/// semi-implicit Euler; the first input initialises it at rest on that input.
#[derive(Debug, Clone)]
pub struct CommandFilter {
    omega_rad_s: f64,
    zeta: f64,
    value: f64,
    rate: f64,
    accel: f64,
    started: bool,
}

/// Output of [`CommandFilter::update`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Filtered {
    /// Filtered value.
    pub value: f64,
    /// Its first derivative, per s.
    pub rate: f64,
    /// Its second derivative, per s².
    pub accel: f64,
}

impl CommandFilter {
    /// A filter with natural frequency `omega_rad_s` and damping `zeta`.
    pub fn new(omega_rad_s: f64, zeta: f64) -> Self {
        Self {
            omega_rad_s,
            zeta,
            value: 0.0,
            rate: 0.0,
            accel: 0.0,
            started: false,
        }
    }

    /// Feed the raw reference `r`, advance by `dt_s`.
    pub fn update(&mut self, r: f64, dt_s: f64) -> Filtered {
        if !self.started {
            self.value = r;
            self.started = true;
        }
        let w = self.omega_rad_s;
        self.accel = w * w * (r - self.value) - 2.0 * self.zeta * w * self.rate;
        self.rate += self.accel * dt_s;
        self.value += self.rate * dt_s;
        Filtered {
            value: self.value,
            rate: self.rate,
            accel: self.accel,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq12_inverts_eq11_for_any_yaw_and_thrust() {
        for &(ax, ay, yaw, u1) in &[
            (0.3, -0.2, 0.0, 0.618),
            (-0.1, 0.4, 0.7, 0.7),
            (0.05, 0.05, -2.5, 0.5),
        ] {
            let (phi, theta) = attitude_from_acceleration(ax, ay, yaw, u1, 0.063, 10.0);
            let (bx, by) = acceleration_from_attitude(phi, theta, yaw, u1, 0.063);
            assert!((bx - ax).abs() < 1e-12 && (by - ay).abs() < 1e-12);
        }
    }

    #[test]
    fn eq12_asks_nose_down_to_accelerate_north_and_clamps_the_tilt() {
        let (phi, theta) = attitude_from_acceleration(1.0, 0.0, 0.0, 0.618, 0.063, 0.5);
        assert!(theta < 0.0 && phi.abs() < 1e-15);
        let (_, big) = attitude_from_acceleration(100.0, 0.0, 0.0, 0.618, 0.063, 0.5);
        assert_eq!(big, -0.5);
    }

    #[test]
    fn command_filter_settles_on_a_step_with_zero_rate() {
        let mut f = CommandFilter::new(40.0, 1.0);
        f.update(0.0, 0.005);
        let mut out = f.update(0.1, 0.005);
        for _ in 0..400 {
            out = f.update(0.1, 0.005);
        }
        assert!((out.value - 0.1).abs() < 1e-6 && out.rate.abs() < 1e-5);
    }

    #[test]
    fn command_filter_tracks_the_slope_of_a_ramp() {
        let mut f = CommandFilter::new(40.0, 1.0);
        let mut out = f.update(0.0, 0.001);
        for k in 1..3000 {
            out = f.update(0.2 * k as f64 * 0.001, 0.001);
        }
        assert!((out.rate - 0.2).abs() < 1e-3, "rate {}", out.rate);
    }
}
