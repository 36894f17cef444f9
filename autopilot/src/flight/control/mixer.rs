//! The mixer: (U1, U2, U3, U4) → four normalised motor commands, through the autopilot's
//! nominal model (inverse of Eq. 3, `spec/control.md` §1.3), with saturation.
//!
//! Per-rotor thrust `T_i = b·Ω_i²`; with κ = d/b (yaw torque per thrust, m):
//! ```text
//! T1 = U1/4 + U2/4 + U3/4 − U4/4κ     T2 = U1/4 − U2/4 + U3/4 + U4/4κ
//! T3 = U1/4 − U2/4 − U3/4 − U4/4κ     T4 = U1/4 + U2/4 − U3/4 + U4/4κ
//! ```
//! Rotor 1 front-left (CW from above), 2 front-right, 3 rear-right, 4 rear-left (Parrot).
//! The motor command is `T_i / T_max` ∈ [T_min/T_max, 1] (thrust-linear, as the simulator's
//! motor model: full command gives T_max).
//!
//! Saturation (an engineering choice): when a rotor leaves [T_min, T_max], the mixer keeps
//! roll and pitch first. It moves the collective within its room, then scales the yaw part
//! down, then the roll/pitch part, by the largest factor that fits; a final clamp guards
//! against rounding.

use super::super::nominal::NominalModel;

/// Output of [`Mixer::mix`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixerOutput {
    /// Normalised motor commands, 0..1, rotor order 1..4.
    pub motor_cmd: [f64; 4],
    /// The rotor thrusts those commands give, N.
    pub thrust_n: [f64; 4],
    /// True when the demanded U could not be met within the rotor limits.
    pub saturated: bool,
}

/// The mixer of one nominal model.
#[derive(Debug, Clone, Copy)]
pub struct Mixer {
    kappa_m: f64,
    t_min_n: f64,
    t_max_n: f64,
}

const ROLL: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
const PITCH: [f64; 4] = [1.0, 1.0, -1.0, -1.0];
const YAW: [f64; 4] = [-1.0, 1.0, -1.0, 1.0];

impl Mixer {
    /// The mixer of `model`.
    pub fn new(model: &NominalModel) -> Self {
        Self {
            kappa_m: model.yaw_torque_per_thrust_m(),
            t_min_n: model.rotor_thrust_min_n,
            t_max_n: model.rotor_thrust_max_n,
        }
    }

    /// Rotor thrusts for `u` with no limits (the exact inverse of [`Mixer::u_from_thrusts`]).
    pub fn thrusts_unlimited(&self, u: [f64; 4]) -> [f64; 4] {
        std::array::from_fn(|i| {
            u[0] / 4.0
                + ROLL[i] * u[1] / 4.0
                + PITCH[i] * u[2] / 4.0
                + YAW[i] * u[3] / (4.0 * self.kappa_m)
        })
    }

    /// Eq. 3 forward: (U1 N, U2 N, U3 N, U4 N·m) from rotor thrusts.
    pub fn u_from_thrusts(&self, t: [f64; 4]) -> [f64; 4] {
        let dot = |w: &[f64; 4]| (0..4).map(|i| w[i] * t[i]).sum::<f64>();
        [
            t.iter().sum(),
            dot(&ROLL),
            dot(&PITCH),
            self.kappa_m * dot(&YAW),
        ]
    }

    /// Does a differential part `diff` fit around some collective in [T_min, T_max]?
    fn fits(&self, diff: &[f64; 4]) -> bool {
        let (lo, hi) = min_max(diff);
        hi - lo <= self.t_max_n - self.t_min_n + 1e-15
    }

    /// Mix `u` into motor commands within the rotor limits.
    pub fn mix(&self, u: [f64; 4]) -> MixerOutput {
        // Non-finite inputs become 0 and absurd ones are bounded, so the arithmetic stays finite.
        let u = u.map(|v| {
            if v.is_finite() {
                v.clamp(-1e6, 1e6)
            } else {
                0.0
            }
        });
        let raw = self.thrusts_unlimited(u);
        if raw
            .iter()
            .all(|t| (self.t_min_n..=self.t_max_n).contains(t))
        {
            return self.output(raw, false);
        }
        let rp: [f64; 4] = std::array::from_fn(|i| ROLL[i] * u[1] / 4.0 + PITCH[i] * u[2] / 4.0);
        let yaw: [f64; 4] = std::array::from_fn(|i| YAW[i] * u[3] / (4.0 * self.kappa_m));
        let with = |a: f64, b: f64| -> [f64; 4] { std::array::from_fn(|i| a * rp[i] + b * yaw[i]) };
        let diff = if self.fits(&with(1.0, 1.0)) {
            with(1.0, 1.0)
        } else if self.fits(&with(1.0, 0.0)) {
            let b = largest_fitting(|b| self.fits(&with(1.0, b)));
            with(1.0, b)
        } else {
            let a = largest_fitting(|a| self.fits(&with(a, 0.0)));
            with(a, 0.0)
        };
        let (lo, hi) = min_max(&diff);
        let collective = (u[0] / 4.0).clamp(
            self.t_min_n - lo,
            (self.t_max_n - hi).max(self.t_min_n - lo),
        );
        let t = diff.map(|d| (collective + d).clamp(self.t_min_n, self.t_max_n));
        self.output(t, true)
    }

    fn output(&self, t: [f64; 4], saturated: bool) -> MixerOutput {
        MixerOutput {
            motor_cmd: t.map(|ti| (ti / self.t_max_n).clamp(0.0, 1.0)),
            thrust_n: t,
            saturated,
        }
    }
}

fn min_max(v: &[f64; 4]) -> (f64, f64) {
    v.iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        })
}

/// The largest factor in [0, 1] for which `fits` holds (bisection; `fits(0)` is assumed).
fn largest_fitting(fits: impl Fn(f64) -> bool) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mambo() -> NominalModel {
        NominalModel {
            thrust_coefficient: 4.72e-8,
            drag_coefficient: 1.139e-10,
            torque_arm_m: 0.04412,
            inertia_xx_kg_m2: 5.82857e-5,
            inertia_yy_kg_m2: 7.16914e-5,
            inertia_zz_kg_m2: 1.0e-4,
            rotor_inertia_kg_m2: 1.0209e-7,
            ..NominalModel::paper_table1()
        }
    }

    #[test]
    fn round_trip_inside_limits_returns_the_same_u() {
        let m = Mixer::new(&mambo());
        for u in [
            [0.618, 0.0, 0.0, 0.0],
            [0.7, 0.02, -0.03, 1e-5],
            [0.4, -0.05, 0.01, -2e-5],
        ] {
            let out = m.mix(u);
            assert!(!out.saturated, "{u:?}");
            let back = m.u_from_thrusts(out.thrust_n);
            for i in 0..4 {
                assert!((back[i] - u[i]).abs() < 1e-12, "{u:?} -> {back:?}");
            }
            for i in 0..4 {
                assert!((out.motor_cmd[i] * 0.3267 - out.thrust_n[i]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn hover_is_a_quarter_of_the_weight_on_each_rotor() {
        let out = Mixer::new(&mambo()).mix([0.63 * 9.81 / 10.0, 0.0, 0.0, 0.0]);
        for t in out.thrust_n {
            assert!((t - 0.0630 * 9.81 / 4.0).abs() < 1e-12);
        }
    }

    #[test]
    fn too_much_thrust_saturates_every_rotor_at_full_command_but_keeps_roll() {
        let m = Mixer::new(&mambo());
        let out = m.mix([2.0, 0.04, 0.0, 0.0]);
        assert!(out.saturated);
        assert!(out.motor_cmd.iter().all(|&c| c <= 1.0 && c > 0.0));
        let back = m.u_from_thrusts(out.thrust_n);
        assert!((back[1] - 0.04).abs() < 1e-9, "roll kept: {back:?}");
        assert!(
            back[0] <= 4.0 * 0.3267 + 1e-12,
            "collective capped: {back:?}"
        );
        assert!(
            back[0] > 4.0 * 0.3267 - 0.04 - 1e-9,
            "collective only lowered to make room for roll"
        );
    }

    #[test]
    fn yaw_is_given_up_before_roll_and_pitch() {
        let m = Mixer::new(&mambo());
        // A huge yaw demand with a moderate roll demand: roll is met, yaw is cut.
        let out = m.mix([0.618, 0.1, 0.0, 1.0]);
        let back = m.u_from_thrusts(out.thrust_n);
        assert!(out.saturated);
        assert!((back[1] - 0.1).abs() < 1e-9);
        assert!(back[3] > 0.0 && back[3] < 1.0);
        assert!(
            out.thrust_n
                .iter()
                .all(|&t| (0.00653 - 1e-12..=0.3267 + 1e-12).contains(&t))
        );
    }

    #[test]
    fn zero_thrust_request_keeps_rotors_at_the_armed_minimum() {
        let out = Mixer::new(&mambo()).mix([0.0, 0.0, 0.0, 0.0]);
        assert!(out.saturated);
        for t in out.thrust_n {
            assert!((t - 0.00653).abs() < 1e-15);
        }
    }

    #[test]
    fn non_finite_input_never_produces_non_finite_commands() {
        let out = Mixer::new(&mambo()).mix([f64::NAN, f64::INFINITY, 0.0, 0.0]);
        assert!(out.motor_cmd.iter().all(|c| c.is_finite()));
    }
}
