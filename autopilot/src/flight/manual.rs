//! Manual control (MANUAL_CONTROL from a joystick, MAVSDK `ManualControl` or QGroundControl's
//! virtual joystick), the pure part: the sticks as PX4 reads them, shaped with PX4's dead
//! zone and expo, and turned into the reference of PX4's three manual multicopter modes.
//!
//! Sticks (PX4 `manual_control_setpoint`): pitch = MANUAL_CONTROL.x/1000 (forward +), roll =
//! y/1000 (right +), yaw = r/1000 (clockwise +), throttle = z/1000·2 − 1 (z 0..1000, so
//! z = 500 is the centre, 0 here).
//!
//! | mode | main mode | sticks |
//! |---|---|---|
//! | Position | 3 (POSCTL) | pitch/roll: velocity along/across the heading up to `MPC_VEL_MANUAL`; throttle: climb rate; yaw: yaw rate. Centred: brake, then hold the point |
//! | Altitude | 2 (ALTCTL) | pitch/roll: tilt up to `MPC_MAN_TILT_MAX`; throttle: climb rate, altitude held when centred; yaw: yaw rate |
//! | Stabilized | 7 (STABILIZED) | pitch/roll: tilt; throttle: collective thrust through PX4's hover-rescaled curve; yaw: yaw rate |
//!
//! Position mode feeds the paper's position loop (Eq. 12) a moving reference: the stick
//! velocity, reached at no more than the guidance's horizontal acceleration (PX4
//! `MPC_ACC_HOR`), with that acceleration as feed-forward. Altitude and Stabilized give the
//! roll and pitch straight to the attitude laws ([`AttitudeCommand`]).

use super::control::wrap_pi;
use super::types::{AttitudeCommand, PositionReference, VehicleState};

/// The four sticks, −1..1 each (PX4's `manual_control_setpoint`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sticks {
    /// Forward +.
    pub pitch: f64,
    /// Right +.
    pub roll: f64,
    /// Up +; 0 is the centre (hold altitude in Position and Altitude).
    pub throttle: f64,
    /// Clockwise (nose right) +.
    pub yaw: f64,
}

impl Sticks {
    /// The sticks of a MANUAL_CONTROL (x, y, z, r as sent; an axis at `i16::MAX` is
    /// "invalid" in MAVLink and reads as centred). None when a value is outside its range.
    pub fn from_manual_control(x: i16, y: i16, z: i16, r: i16) -> Option<Self> {
        let axis = |v: i16, lo: f64| {
            if v == i16::MAX {
                return Some(None);
            }
            let f = f64::from(v) / 1000.0;
            (lo..=1.0).contains(&f).then_some(Some(f))
        };
        let pitch = axis(x, -1.0)?.unwrap_or(0.0);
        let roll = axis(y, -1.0)?.unwrap_or(0.0);
        let throttle = axis(z, 0.0)?.map_or(0.0, |z| z * 2.0 - 1.0);
        let yaw = axis(r, -1.0)?.unwrap_or(0.0);
        Some(Self {
            pitch,
            roll,
            throttle,
            yaw,
        })
    }
}

/// PX4's stick shaping (`math::expo_deadzone`): values inside the dead zone `dz` are 0, the
/// rest rescaled to 0..1 and bent by the expo `e` (`(1 − e)·v + e·v³`).
pub fn expo_deadzone(v: f64, e: f64, dz: f64) -> f64 {
    let v = v.clamp(-1.0, 1.0);
    let d = if v.abs() <= dz {
        0.0
    } else {
        (v - dz * v.signum()) / (1.0 - dz)
    };
    (1.0 - e) * d + e * d * d * d
}

/// The manual modes' settings (PX4 parameter names; defaults for the Mambo).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ManualLimits {
    /// Full-stick horizontal speed, m/s (`MPC_VEL_MANUAL`).
    pub speed_m_s: f64,
    /// Full-stick climb rate, m/s (`MPC_Z_VEL_MAX_UP`).
    pub climb_m_s: f64,
    /// Full-stick descent rate, m/s (`MPC_Z_VEL_MAX_DN`).
    pub descent_m_s: f64,
    /// Full-stick yaw rate, rad/s (`MPC_MAN_Y_MAX`).
    pub yaw_rate_rad_s: f64,
    /// Full-stick tilt in Altitude and Stabilized, rad (`MPC_MAN_TILT_MAX`).
    pub tilt_rad: f64,
    /// Stick dead zone, 0..1 (`MPC_HOLD_DZ`).
    pub deadzone: f64,
    /// Expo of the horizontal, vertical and yaw sticks (`MPC_XY_MAN_EXPO`, …), 0..1.
    pub expo: f64,
    /// Horizontal acceleration and braking, m/s² (`MPC_ACC_HOR`).
    pub accel_m_s2: f64,
    /// Vertical acceleration and braking, m/s² (`MPC_ACC_UP_MAX`).
    pub vertical_accel_m_s2: f64,
    /// Collective thrust at zero throttle, fraction of full (`MPC_MANTHR_MIN`).
    pub thrust_min: f64,
    /// Collective thrust that hovers, fraction of full (`MPC_THR_HOVER`).
    pub thrust_hover: f64,
    /// Full collective thrust, N.
    pub full_thrust_n: f64,
}

/// Which manual mode flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ManualMode {
    /// POSCTL: velocity sticks, position held.
    Position,
    /// ALTCTL: tilt sticks, altitude held.
    Altitude,
    /// STABILIZED: tilt sticks, throttle is thrust.
    Stabilized,
}

/// The reference a manual mode flies, stepped with the sticks (the moving point of Position
/// mode, the altitude of Altitude mode, the heading of all three).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ManualReference {
    pos_ned_m: Option<[f64; 3]>,
    vel_ned_m_s: [f64; 3],
    yaw_rad: Option<f64>,
    /// Position mode, sticks centred: the point is held (locked once the vehicle stopped).
    locked: bool,
}

/// Position mode: a released vehicle counts as stopped below this speed, m/s [E].
const STOPPED_M_S: f64 = 0.1;

/// Position mode: the moving point is kept within this of the vehicle horizontally, m [E].
pub const POSITION_LEASH_M: f64 = 0.15;

/// Keep the moving point `pos` (NED, m) within `max_m` of the vehicle at `vehicle` (NED,
/// m) horizontally: a point flown as a velocity then leads the vehicle by no more than that.
pub fn leash_horizontal(pos: &mut [f64; 3], vehicle: &[f64; 3], max_m: f64) {
    let lead = [pos[0] - vehicle[0], pos[1] - vehicle[1]];
    let lead_m = lead[0].hypot(lead[1]);
    if lead_m > max_m {
        let k = max_m / lead_m;
        pos[0] = vehicle[0] + lead[0] * k;
        pos[1] = vehicle[1] + lead[1] * k;
    }
}

/// Move `v` towards `goal` by at most `max_step`.
fn slew(v: f64, goal: f64, max_step: f64) -> f64 {
    v + (goal - v).clamp(-max_step, max_step)
}

impl ManualReference {
    /// Start from `from` (the reference flown when the mode was entered).
    pub fn start(from: &PositionReference) -> Self {
        Self {
            pos_ned_m: Some(from.pos_ned_m),
            vel_ned_m_s: [0.0; 3],
            yaw_rad: Some(from.yaw_rad),
            locked: true,
        }
    }

    /// One step of `dt_s` in `mode` with `sticks`, from the estimate `state`.
    pub fn step(
        &mut self,
        mode: ManualMode,
        sticks: &Sticks,
        limits: &ManualLimits,
        state: &VehicleState,
        dt_s: f64,
    ) -> PositionReference {
        let l = limits;
        let shaped = |v: f64| expo_deadzone(v, l.expo, l.deadzone);
        let pos = self.pos_ned_m.get_or_insert(state.pos_ned_m);
        let yaw = self.yaw_rad.get_or_insert(state.euler_rad[2]);

        // Heading: the yaw stick turns the reference at up to MPC_MAN_Y_MAX.
        let yaw_rate = shaped(sticks.yaw) * l.yaw_rate_rad_s;
        *yaw = wrap_pi(*yaw + yaw_rate * dt_s);

        // Vertical: the throttle stick is a climb rate in Position and Altitude.
        let up = shaped(sticks.throttle);
        let vz_goal = if up >= 0.0 {
            -up * l.climb_m_s
        } else {
            -up * l.descent_m_s
        };
        let vz = slew(self.vel_ned_m_s[2], vz_goal, l.vertical_accel_m_s2 * dt_s);
        let az = (vz - self.vel_ned_m_s[2]) / dt_s.max(1e-6);

        let mut r = PositionReference {
            yaw_rad: *yaw,
            yaw_rate_rad_s: yaw_rate,
            ..PositionReference::default()
        };
        match mode {
            ManualMode::Position => {
                // The stick vector along and across the heading, at most MPC_VEL_MANUAL.
                let (s, c) = yaw.sin_cos();
                let (fwd, right) = (shaped(sticks.pitch), shaped(sticks.roll));
                let mut goal = [
                    (c * fwd - s * right) * l.speed_m_s,
                    (s * fwd + c * right) * l.speed_m_s,
                ];
                let speed = goal[0].hypot(goal[1]);
                if speed > l.speed_m_s {
                    goal = goal.map(|g| g * l.speed_m_s / speed);
                }
                // Accelerate and brake at MPC_ACC_HOR, as one vector.
                let dv = [goal[0] - self.vel_ned_m_s[0], goal[1] - self.vel_ned_m_s[1]];
                let dv_norm = dv[0].hypot(dv[1]);
                let max_dv = l.accel_m_s2 * dt_s;
                let k = if dv_norm > max_dv {
                    max_dv / dv_norm
                } else {
                    1.0
                };
                for i in 0..2 {
                    let v = self.vel_ned_m_s[i] + dv[i] * k;
                    r.acc_ned_m_s2[i] = (v - self.vel_ned_m_s[i]) / dt_s.max(1e-6);
                    pos[i] += v * dt_s;
                    self.vel_ned_m_s[i] = v;
                }
                // A lag while speeding up is not caught up afterwards (PX4 flies the sticks
                // as a velocity, without a point to catch up).
                leash_horizontal(pos, &state.pos_ned_m, POSITION_LEASH_M);
                // Released: once the point has braked, it follows the vehicle until that has
                // stopped too (below STOPPED_M_S), and is held there (PX4 locks the position
                // where the vehicle stops, it does not pull back to where braking ended).
                let braked = goal == [0.0, 0.0] && self.vel_ned_m_s[..2] == [0.0, 0.0];
                if !braked {
                    self.locked = false;
                } else if !self.locked {
                    pos[0] = state.pos_ned_m[0];
                    pos[1] = state.pos_ned_m[1];
                    let [vn, ve, _] = state.vel_ned_m_s;
                    self.locked = vn.hypot(ve) < STOPPED_M_S;
                }
                pos[2] += vz * dt_s;
                self.vel_ned_m_s[2] = vz;
                r.pos_ned_m = *pos;
                r.vel_ned_m_s = self.vel_ned_m_s;
                r.acc_ned_m_s2[2] = az;
            }
            ManualMode::Altitude | ManualMode::Stabilized => {
                // Tilt sticks: forward stick is nose down (θ < 0), right stick right wing
                // down (φ > 0), up to MPC_MAN_TILT_MAX; the position loop rests.
                let roll_rad = sticks.roll.clamp(-1.0, 1.0) * l.tilt_rad;
                let pitch_rad = -sticks.pitch.clamp(-1.0, 1.0) * l.tilt_rad;
                // The horizontal point follows the vehicle, for the mode that comes next.
                pos[0] = state.pos_ned_m[0];
                pos[1] = state.pos_ned_m[1];
                self.vel_ned_m_s[0] = 0.0;
                self.vel_ned_m_s[1] = 0.0;
                let thrust_n = if mode == ManualMode::Stabilized {
                    pos[2] = state.pos_ned_m[2];
                    self.vel_ned_m_s[2] = 0.0;
                    Some(stabilized_thrust(sticks.throttle, l) * l.full_thrust_n)
                } else {
                    pos[2] += vz * dt_s;
                    self.vel_ned_m_s[2] = vz;
                    r.acc_ned_m_s2[2] = az;
                    None
                };
                r.pos_ned_m = *pos;
                r.vel_ned_m_s = self.vel_ned_m_s;
                r.attitude = Some(AttitudeCommand {
                    roll_rad,
                    pitch_rad,
                    thrust_n,
                });
            }
        }
        r
    }
}

/// Stabilized mode's throttle curve (PX4 `MPC_THR_CURVE` = 0, "rescale to hover thrust"):
/// the lower half of the stick spans `MPC_MANTHR_MIN`..hover, the upper half hover..full.
pub fn stabilized_thrust(throttle: f64, l: &ManualLimits) -> f64 {
    let t = throttle.clamp(-1.0, 1.0);
    if t < 0.0 {
        l.thrust_hover + (l.thrust_hover - l.thrust_min) * t
    } else {
        l.thrust_hover + (1.0 - l.thrust_hover) * t
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn limits() -> ManualLimits {
        ManualLimits {
            speed_m_s: 2.0,
            climb_m_s: 1.0,
            descent_m_s: 0.5,
            yaw_rate_rad_s: 1.5,
            tilt_rad: 0.35,
            deadzone: 0.1,
            expo: 0.6,
            accel_m_s2: 2.0,
            vertical_accel_m_s2: 1.0,
            thrust_min: 0.08,
            thrust_hover: 0.47,
            full_thrust_n: 1.3,
        }
    }

    #[test]
    fn manual_control_axes_read_as_px4_reads_them() {
        let s = Sticks::from_manual_control(1000, -500, 500, 0).unwrap();
        assert_eq!((s.pitch, s.roll, s.throttle, s.yaw), (1.0, -0.5, 0.0, 0.0));
        let s = Sticks::from_manual_control(0, 0, 1000, i16::MAX).unwrap();
        assert_eq!((s.throttle, s.yaw), (1.0, 0.0));
        assert!(Sticks::from_manual_control(1001, 0, 500, 0).is_none());
        assert!(Sticks::from_manual_control(0, 0, -1, 0).is_none());
    }

    #[test]
    fn the_dead_zone_gives_zero_and_full_stick_gives_one() {
        assert_eq!(expo_deadzone(0.09, 0.6, 0.1), 0.0);
        assert_eq!(expo_deadzone(-0.1, 0.6, 0.1), 0.0);
        assert!((expo_deadzone(1.0, 0.6, 0.1) - 1.0).abs() < 1e-12);
        assert!((expo_deadzone(-1.0, 0.6, 0.1) + 1.0).abs() < 1e-12);
        // Half-way past the dead zone, the expo gives less than linear.
        let half = expo_deadzone(0.55, 0.6, 0.1);
        assert!(half > 0.0 && half < 0.5, "{half}");
    }

    #[test]
    fn full_forward_in_position_mode_speeds_up_at_the_acceleration_to_the_manual_speed() {
        let l = limits();
        // A vehicle that is where the point is (inside the leash).
        let mut state = VehicleState::default();
        let mut m = ManualReference::start(&PositionReference::default());
        let full = Sticks {
            pitch: 1.0,
            ..Sticks::default()
        };
        let dt = 0.005;
        let mut step = |m: &mut ManualReference, s: &Sticks| {
            let r = m.step(ManualMode::Position, s, &l, &state, dt);
            state.pos_ned_m = r.pos_ned_m;
            r
        };
        let mut r = step(&mut m, &full);
        assert!((r.vel_ned_m_s[0] - l.accel_m_s2 * dt).abs() < 1e-12);
        for _ in 0..400 {
            r = step(&mut m, &full);
        }
        assert!((r.vel_ned_m_s[0] - 2.0).abs() < 1e-9 && r.vel_ned_m_s[1].abs() < 1e-12);
        // Released: it brakes at the same rate and the point stops.
        let centred = Sticks::default();
        for _ in 0..200 {
            r = step(&mut m, &centred);
        }
        assert_eq!(r.vel_ned_m_s, [0.0; 3]);
        let stop = r.pos_ned_m;
        r = step(&mut m, &centred);
        assert_eq!(r.pos_ned_m, stop);
        // 1 s at 2 m/s² to 2 m/s (1 m), 0.25 s at 2 m/s… (0.5 m per 0.25 s), then 1 m braking.
        assert!(
            (stop[0] - (1.0 + 2.0 * 1.005 + 1.0)).abs() < 0.02,
            "{stop:?}"
        );
    }

    #[test]
    fn the_point_never_leads_a_lagging_vehicle_by_more_than_the_leash() {
        let l = limits();
        let state = VehicleState::default();
        let mut m = ManualReference::start(&PositionReference::default());
        let full = Sticks {
            pitch: 1.0,
            roll: 1.0,
            ..Sticks::default()
        };
        for _ in 0..1000 {
            let r = m.step(ManualMode::Position, &full, &l, &state, 0.005);
            let lead = r.pos_ned_m[0].hypot(r.pos_ned_m[1]);
            assert!(lead <= POSITION_LEASH_M + 1e-12, "{lead}");
        }
    }

    #[test]
    fn forward_is_along_the_heading() {
        let l = limits();
        let from = PositionReference {
            yaw_rad: std::f64::consts::FRAC_PI_2,
            ..PositionReference::default()
        };
        let mut m = ManualReference::start(&from);
        let full = Sticks {
            pitch: 1.0,
            ..Sticks::default()
        };
        let mut r = from;
        for _ in 0..400 {
            r = m.step(
                ManualMode::Position,
                &full,
                &l,
                &VehicleState::default(),
                0.005,
            );
        }
        // Facing east: forward is +east.
        assert!(r.vel_ned_m_s[0].abs() < 1e-9 && (r.vel_ned_m_s[1] - 2.0).abs() < 1e-9);
    }

    #[test]
    fn altitude_mode_gives_the_tilt_and_holds_the_height_with_the_throttle_centred() {
        let l = limits();
        let from = PositionReference {
            pos_ned_m: [0.0, 0.0, -5.0],
            ..PositionReference::default()
        };
        let mut m = ManualReference::start(&from);
        let s = Sticks {
            pitch: 1.0,
            roll: -0.5,
            ..Sticks::default()
        };
        let r = m.step(
            ManualMode::Altitude,
            &s,
            &l,
            &VehicleState::default(),
            0.005,
        );
        let a = r.attitude.unwrap();
        assert_eq!(a.pitch_rad, -0.35);
        assert_eq!(a.roll_rad, -0.175);
        assert_eq!(a.thrust_n, None);
        assert_eq!(r.pos_ned_m[2], -5.0);
    }

    #[test]
    fn stabilized_throttle_centred_is_the_hover_thrust() {
        let l = limits();
        assert_eq!(stabilized_thrust(0.0, &l), l.thrust_hover);
        assert!((stabilized_thrust(-1.0, &l) - l.thrust_min).abs() < 1e-12);
        assert_eq!(stabilized_thrust(1.0, &l), 1.0);
        let mut m = ManualReference::start(&PositionReference::default());
        let r = m.step(
            ManualMode::Stabilized,
            &Sticks::default(),
            &l,
            &VehicleState::default(),
            0.005,
        );
        let thrust = r.attitude.unwrap().thrust_n.unwrap();
        assert!((thrust - l.thrust_hover * l.full_thrust_n).abs() < 1e-12);
    }
}
