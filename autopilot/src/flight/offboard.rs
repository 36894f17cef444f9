//! Offboard control (PX4 custom main mode 6), the pure part: the setpoints a client streams
//! (SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT, SET_ATTITUDE_TARGET),
//! once the link has decoded them (fields the `type_mask` ignores, or sent as NaN, are
//! `None`), checked the way PX4 checks them and resolved into the local NED frame; and the
//! stream's proof of life.
//!
//! PX4's rules, as read in its MAVLink receiver (`handle_message_set_position_target_*`) and
//! position controller (`PositionControl::_inputValid`):
//! - every field is used or not by its own `type_mask` bit; a target with no position,
//!   velocity or acceleration is invalid, and a force (bit 10) is not supported;
//! - every axis needs a position, a velocity or an acceleration, and north and east come in
//!   pairs (both positions or neither, and so on);
//! - MAV_FRAME_BODY_NED rotates the velocity and the acceleration from the body (FRD) to
//!   NED, and drops the position (the rotation here is by the heading; see `body_to_ned`);
//! - yaw and yaw rate are each used when given; without either the heading is held.
//!
//! Beyond PX4, MAV_FRAME_LOCAL_OFFSET_NED (a position offset from the vehicle, in NED) and
//! MAV_FRAME_BODY_OFFSET_NED (an offset along the heading, and body velocities as BODY_NED)
//! are flown as the MAVLink spec defines them; PX4 refuses both. Every target also has to
//! be inside the flight envelope ([`super::envelope`]).

use nalgebra::{Rotation3, Vector3};

use super::control::wrap_pi;
use super::envelope::{Envelope, MAX_CLIMB_M_S, MAX_DESCENT_M_S};
use super::types::{PositionReference, VehicleState};

/// Offboard may be entered while the last valid setpoint is younger than this (the
/// "> 2 Hz" proof of life), s. PX4's commander makes Offboard available as soon as a setpoint
/// is recent (`offboardCheck`: any control flag and data recent; the hysteresis of
/// `_offboard_available` delays only its loss, by COM_OF_LOSS_T), and MAVSDK's examples
/// call `offboard.start()` right after their first `set_position_ned`: so no longer stream
/// is asked for, although PX4's guide speaks of "more than a second".
pub const MAX_GAP_S: f64 = 0.5;
/// Highest horizontal acceleration feed-forward accepted, m/s²: the speed profile's 2 m/s²
/// and a margin, inside the 5.4 m/s² of the tilt limit (as the orbit's).
pub const MAX_ACCEL_M_S2: f64 = super::envelope::MAX_ORBIT_ACCEL_M_S2;

/// Frame of a SET_POSITION_TARGET_LOCAL_NED.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LocalFrame {
    /// MAV_FRAME_LOCAL_NED (1): from home, NED.
    LocalNed,
    /// MAV_FRAME_LOCAL_OFFSET_NED (7): position as an offset from the vehicle, NED.
    LocalOffsetNed,
    /// MAV_FRAME_BODY_NED (8): velocity and acceleration along the body axes (FRD).
    BodyNed,
    /// MAV_FRAME_BODY_OFFSET_NED (9): position offset along the heading (forward, right,
    /// down), velocity and acceleration along the body axes.
    BodyOffsetNed,
}

/// A SET_POSITION_TARGET_LOCAL_NED as the link decoded it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LocalTarget {
    /// Position (x, y, z), m, in the message's frame.
    pub pos_m: [Option<f64>; 3],
    /// Velocity, m/s.
    pub vel_m_s: [Option<f64>; 3],
    /// Acceleration, m/s².
    pub acc_m_s2: [Option<f64>; 3],
    /// `type_mask` bit 10: the acceleration fields are a force.
    pub force: bool,
    /// Yaw, rad (from north, clockwise).
    pub yaw_rad: Option<f64>,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: Option<f64>,
}

impl LocalTarget {
    /// A position-only target (MAVSDK's `set_position_ned`).
    pub fn position(p_m: [f64; 3]) -> Self {
        Self {
            pos_m: p_m.map(Some),
            ..Self::default()
        }
    }

    /// A velocity-only target (MAVSDK's `set_velocity_ned`, `set_velocity_body`).
    pub fn velocity(v_m_s: [f64; 3]) -> Self {
        Self {
            vel_m_s: v_m_s.map(Some),
            ..Self::default()
        }
    }
}

/// A trajectory setpoint in the local NED frame (PX4's `trajectory_setpoint`): each axis
/// holds a position, a velocity or an acceleration, and the ones given beside a position are
/// its feed-forward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Trajectory {
    /// Position, NED from home, m.
    pub pos_ned_m: [Option<f64>; 3],
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: [Option<f64>; 3],
    /// Acceleration, NED, m/s².
    pub acc_ned_m_s2: [Option<f64>; 3],
    /// Yaw, rad.
    pub yaw_rad: Option<f64>,
    /// Yaw rate, rad/s.
    pub yaw_rate_rad_s: Option<f64>,
}

/// Why a setpoint is not flown; [`Rejection::text`] is the operator's message.
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// No position, velocity or acceleration in it.
    Empty,
    /// A force setpoint (`type_mask` bit 10).
    Force,
    /// A value that is infinite (NaN is "not given").
    NotFinite,
    /// An axis with neither a position, a velocity nor an acceleration.
    AxisMissing(usize),
    /// North and east not given alike.
    Unpaired,
    /// Position needs a frame the target cannot give (BODY_NED drops positions).
    PositionDropped,
    /// Outside the flight envelope (the message names the limit).
    Envelope(String),
    /// An attitude target without an attitude or rates, or a thrust outside 0..1.
    Attitude(&'static str),
    /// A coordinate frame the message cannot be flown in (its MAV_FRAME number).
    Frame(u8),
}

impl Rejection {
    /// The STATUSTEXT (at most 50 characters).
    pub fn text(&self) -> String {
        match self {
            Self::Empty => "Offboard setpoint invalid: no field set".to_string(),
            Self::Force => "Offboard setpoint: force not supported".to_string(),
            Self::NotFinite => "Offboard setpoint invalid: not finite".to_string(),
            Self::AxisMissing(axis) => {
                format!(
                    "Offboard setpoint invalid: no {} input",
                    ["x", "y", "z"][*axis % 3]
                )
            }
            Self::Unpaired => "Offboard setpoint invalid: x and y differ".to_string(),
            Self::PositionDropped => "Offboard: BODY_NED has no position".to_string(),
            Self::Envelope(text) => text.clone(),
            Self::Attitude(why) => format!("Offboard attitude invalid: {why}"),
            Self::Frame(frame) => format!("Offboard setpoint: frame {frame} unsupported"),
        }
    }
}

/// Where the vehicle is, for the relative frames and the envelope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Context<'a> {
    /// The estimate.
    pub state: &'a VehicleState,
    /// The limits.
    pub envelope: Envelope,
    /// Home's NED z, m (heights are from home).
    pub home_down_m: f64,
}

fn finite_or_none(v: [Option<f64>; 3]) -> Result<[Option<f64>; 3], Rejection> {
    if v.iter().flatten().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(Rejection::NotFinite)
    }
}

fn any(v: &[Option<f64>; 3]) -> bool {
    v.iter().any(Option::is_some)
}

/// Body (FRD) to NED for a body-frame velocity or acceleration: by the heading alone.
/// PX4's receiver rotates by the whole attitude, which turns the tilt that flying forward
/// needs into a vertical speed: a 1 m/s forward turn lost 0.29 m of height in 8 s that way
/// here. With the heading, "forward" stays level, as `set_velocity_body` users expect.
fn body_to_ned(state: &VehicleState) -> Rotation3<f64> {
    Rotation3::from_euler_angles(0.0, 0.0, state.euler_rad[2])
}

/// Rotate the given components of a body vector to NED; the ones not given count as 0, as
/// PX4 does, and every NED axis is then given.
fn rotate(r: &Rotation3<f64>, v: [Option<f64>; 3]) -> [Option<f64>; 3] {
    if !any(&v) {
        return [None; 3];
    }
    let w = r * Vector3::new(
        v[0].unwrap_or(0.0),
        v[1].unwrap_or(0.0),
        v[2].unwrap_or(0.0),
    );
    [Some(w.x), Some(w.y), Some(w.z)]
}

/// Resolve a SET_POSITION_TARGET_LOCAL_NED in `frame` into the local NED frame and check it.
pub fn resolve_local(
    frame: LocalFrame,
    target: &LocalTarget,
    ctx: &Context<'_>,
) -> Result<Trajectory, Rejection> {
    let pos = finite_or_none(target.pos_m)?;
    let vel = finite_or_none(target.vel_m_s)?;
    let acc = finite_or_none(target.acc_m_s2)?;
    let yaw_rad = target.yaw_rad.filter(|y| !y.is_nan());
    let yaw_rate_rad_s = target.yaw_rate_rad_s.filter(|y| !y.is_nan());
    if [yaw_rad, yaw_rate_rad_s]
        .iter()
        .flatten()
        .any(|y| !y.is_finite())
    {
        return Err(Rejection::NotFinite);
    }
    if !(any(&pos) || any(&vel) || any(&acc)) {
        return Err(Rejection::Empty);
    }
    if any(&acc) && target.force {
        return Err(Rejection::Force);
    }
    let here = ctx.state.pos_ned_m;
    let r = body_to_ned(ctx.state);
    let offset = |p: [Option<f64>; 3], rotated: [f64; 3]| {
        let mut out = [None; 3];
        for i in 0..3 {
            out[i] = p[i].map(|_| here[i] + rotated[i]);
        }
        out
    };
    let traj = match frame {
        LocalFrame::LocalNed => Trajectory {
            pos_ned_m: pos,
            vel_ned_m_s: vel,
            acc_ned_m_s2: acc,
            yaw_rad,
            yaw_rate_rad_s,
        },
        LocalFrame::LocalOffsetNed => Trajectory {
            pos_ned_m: offset(pos, pos.map(|p| p.unwrap_or(0.0))),
            vel_ned_m_s: vel,
            acc_ned_m_s2: acc,
            yaw_rad,
            yaw_rate_rad_s,
        },
        LocalFrame::BodyNed => {
            if !(any(&vel) || any(&acc)) {
                return Err(Rejection::PositionDropped);
            }
            Trajectory {
                pos_ned_m: [None; 3],
                vel_ned_m_s: rotate(&r, vel),
                acc_ned_m_s2: rotate(&r, acc),
                yaw_rad,
                yaw_rate_rad_s,
            }
        }
        LocalFrame::BodyOffsetNed => {
            // The offset turns with the heading only: "forward 1 m" stays level.
            let heading = Rotation3::from_euler_angles(0.0, 0.0, ctx.state.euler_rad[2]);
            let p = heading
                * Vector3::new(
                    pos[0].unwrap_or(0.0),
                    pos[1].unwrap_or(0.0),
                    pos[2].unwrap_or(0.0),
                );
            Trajectory {
                pos_ned_m: offset(pos, [p.x, p.y, p.z]),
                vel_ned_m_s: rotate(&r, vel),
                acc_ned_m_s2: rotate(&r, acc),
                yaw_rad,
                yaw_rate_rad_s,
            }
        }
    };
    check(&traj, ctx)?;
    Ok(traj)
}

/// PX4's input rules (every axis set, north and east alike) and the envelope.
pub fn check(traj: &Trajectory, ctx: &Context<'_>) -> Result<(), Rejection> {
    for axis in 0..3 {
        let set = traj.pos_ned_m[axis].is_some()
            || traj.vel_ned_m_s[axis].is_some()
            || traj.acc_ned_m_s2[axis].is_some();
        if !set {
            return Err(Rejection::AxisMissing(axis));
        }
    }
    for v in [&traj.pos_ned_m, &traj.vel_ned_m_s, &traj.acc_ned_m_s2] {
        if v[0].is_some() != v[1].is_some() {
            return Err(Rejection::Unpaired);
        }
    }
    let height = traj.pos_ned_m[2].map(|z| ctx.home_down_m - z);
    let speed = match traj.vel_ned_m_s {
        [Some(n), Some(e), _] => Some(n.hypot(e)),
        _ => None,
    };
    if let Some(text) = ctx.envelope.refusal("Offboard", height, speed, None) {
        return Err(Rejection::Envelope(text));
    }
    if let Some(vz) = traj.vel_ned_m_s[2] {
        if -vz > MAX_CLIMB_M_S {
            return Err(Rejection::Envelope(format!(
                "Offboard refused: climb {:.1}, limit {MAX_CLIMB_M_S:.1} m/s",
                -vz
            )));
        }
        if vz > MAX_DESCENT_M_S {
            return Err(Rejection::Envelope(format!(
                "Offboard refused: descent {vz:.1}, limit {MAX_DESCENT_M_S:.1} m/s"
            )));
        }
    }
    if let [Some(n), Some(e), _] = traj.acc_ned_m_s2 {
        let a = n.hypot(e);
        if a > MAX_ACCEL_M_S2 {
            return Err(Rejection::Envelope(format!(
                "Offboard refused: accel {a:.1}, limit {MAX_ACCEL_M_S2:.1} m/s^2"
            )));
        }
    }
    Ok(())
}

/// A setpoint's position is carried forward with its velocity for at most this long, s
/// (the stream is lost after `COM_OF_LOSS_T` anyway).
pub const MAX_EXTRAPOLATION_S: f64 = 0.5;

/// `traj` as it stands `age_s` after it arrived: on every axis with a position and a
/// velocity, the position moved on by the velocity (for at most [`MAX_EXTRAPOLATION_S`]).
/// A client that moves its point along a path at 20 Hz (MAVSDK's
/// `set_position_velocity_ned`) otherwise gives the position loop a staircase whose steps
/// the APID's adaptation learns from: its pitch gains ran away and the vehicle fell 1.4 m.
pub fn extrapolate(traj: &Trajectory, age_s: f64) -> Trajectory {
    let mut t = *traj;
    let age = age_s.clamp(0.0, MAX_EXTRAPOLATION_S);
    for i in 0..3 {
        if let (Some(p), Some(v)) = (t.pos_ned_m[i], t.vel_ned_m_s[i]) {
            t.pos_ned_m[i] = Some(p + v * age);
        }
    }
    t
}

/// How fast a velocity setpoint's step is flown, m/s²: the reference's velocity moves to a
/// new velocity at no more than these (PX4's position controller limits the acceleration a
/// velocity step asks for to MPC_ACC_HOR and MPC_ACC_UP_MAX as well); horizontally also at
/// a bounded jerk, ending on an exponential.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityStepLimits {
    /// Horizontal, m/s² (north and east as one vector).
    pub horizontal_m_s2: f64,
    /// Vertical, m/s².
    pub vertical_m_s2: f64,
}

/// A horizontal velocity step's acceleration grows at most this fast, m/s³ [E]: a step to
/// 2 m/s² at once tipped the SMC-TanH's slower attitude loop into a 70 % overshoot of a
/// 1 m/s setpoint.
const VELOCITY_STEP_JERK_M_S3: f64 = 10.0;
/// The acceleration a horizontal velocity step asks for per m/s still to go, 1/s [E] (the
/// last part of a step is an exponential of 0.25 s).
const VELOCITY_STEP_GAIN_1_S: f64 = 8.0;

/// Per axis with a velocity and no position: the velocity of this step and its acceleration
/// when the step from the reference's velocity is more than the limits allow (None: fly
/// the setpoint's velocity and acceleration as given).
fn velocity_toward(
    reference: &PositionReference,
    traj: &Trajectory,
    limits: &VelocityStepLimits,
    dt_s: f64,
) -> [Option<(f64, f64)>; 3] {
    let mut out = [None; 3];
    let velocity_only = |i: usize| traj.pos_ned_m[i].is_none() && traj.vel_ned_m_s[i].is_some();
    let from = reference.vel_ned_m_s;
    if velocity_only(0) && velocity_only(1) && dt_s > 0.0 && limits.horizontal_m_s2.is_finite() {
        let goal = [
            traj.vel_ned_m_s[0].unwrap_or(0.0),
            traj.vel_ned_m_s[1].unwrap_or(0.0),
        ];
        let dv = [goal[0] - from[0], goal[1] - from[1]];
        let a_prev = [reference.acc_ned_m_s2[0], reference.acc_ned_m_s2[1]];
        let settled = dv[0].hypot(dv[1]) < 1e-3 && a_prev[0].hypot(a_prev[1]) < 1e-2;
        if !settled {
            // The acceleration asked: towards the velocity to go, at most the limit ...
            let mut a_goal = dv.map(|d| d * VELOCITY_STEP_GAIN_1_S);
            let norm = a_goal[0].hypot(a_goal[1]);
            if norm > limits.horizontal_m_s2 {
                a_goal = a_goal.map(|a| a * limits.horizontal_m_s2 / norm);
            }
            // ... reached at a bounded jerk, so the tilt it asks of Eq. 12 comes smoothly.
            let max_da = VELOCITY_STEP_JERK_M_S3 * dt_s;
            for i in 0..2 {
                let a = a_prev[i] + (a_goal[i] - a_prev[i]).clamp(-max_da, max_da);
                out[i] = Some((from[i] + a * dt_s, a));
            }
        }
    }
    if velocity_only(2) {
        let dv = traj.vel_ned_m_s[2].unwrap_or(0.0) - from[2];
        let max = limits.vertical_m_s2 * dt_s;
        if dv.abs() > max && dt_s > 0.0 {
            let step = dv.clamp(-max, max);
            out[2] = Some((from[2] + step, step / dt_s));
        }
    }
    out
}

/// The position reference of the next step for the trajectory `traj`, from this step's
/// `reference` (the paper's position loop, Eq. 12, then tracks it with its feed-forward):
/// per axis, a position is the reference with the velocity and acceleration given beside
/// it as feed-forward (0 when not given); a velocity moves the reference at that speed
/// (p ← p + v·dt) with the acceleration as feed-forward, a step in it taken at no more than
/// `limits` (the acceleration then the feed-forward); an acceleration alone moves the
/// velocity (v ← v + a·dt) and the reference with it. Yaw: a yaw is held with the yaw rate
/// as feed-forward, a yaw rate alone turns the reference, neither keeps it.
pub fn advance(
    reference: &PositionReference,
    traj: &Trajectory,
    limits: &VelocityStepLimits,
    dt_s: f64,
) -> PositionReference {
    let mut r = *reference;
    let target = velocity_toward(reference, traj, limits, dt_s);
    for (i, stepped) in target.into_iter().enumerate() {
        let acc = traj.acc_ned_m_s2[i];
        match (traj.pos_ned_m[i], traj.vel_ned_m_s[i]) {
            (Some(p), v) => {
                r.pos_ned_m[i] = p;
                r.vel_ned_m_s[i] = v.unwrap_or(0.0);
                r.acc_ned_m_s2[i] = acc.unwrap_or(0.0);
            }
            (None, Some(v)) => {
                let (v, a) = stepped.unwrap_or((v, acc.unwrap_or(0.0)));
                r.pos_ned_m[i] += v * dt_s;
                r.vel_ned_m_s[i] = v;
                r.acc_ned_m_s2[i] = a;
            }
            (None, None) => {
                let a = acc.unwrap_or(0.0);
                r.pos_ned_m[i] += r.vel_ned_m_s[i] * dt_s + 0.5 * a * dt_s * dt_s;
                r.vel_ned_m_s[i] += a * dt_s;
                r.acc_ned_m_s2[i] = a;
            }
        }
    }
    r.yaw_acc_rad_s2 = 0.0;
    match (traj.yaw_rad, traj.yaw_rate_rad_s) {
        (Some(yaw), rate) => {
            r.yaw_rad = wrap_pi(yaw);
            r.yaw_rate_rad_s = rate.unwrap_or(0.0);
        }
        (None, Some(rate)) => {
            r.yaw_rad = wrap_pi(r.yaw_rad + rate * dt_s);
            r.yaw_rate_rad_s = rate;
        }
        (None, None) => r.yaw_rate_rad_s = 0.0,
    }
    r
}

/// A SET_ATTITUDE_TARGET as the link decoded it (`type_mask` bits 1–3, 7 and 8).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeTarget {
    /// Attitude quaternion (w, x, y, z), body FRD to NED; None when bit 8 ignores it.
    pub q: Option<[f64; 4]>,
    /// Body rates (roll, pitch, yaw), rad/s; each None when its bit ignores it.
    pub rates_frd_rad_s: [Option<f64>; 3],
    /// Collective thrust, 0..1 of the rotors' full thrust; None when bit 7 ignores it.
    pub thrust: Option<f64>,
}

/// An attitude setpoint for the attitude laws.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AttitudeSetpoint {
    /// Hold this attitude (roll, pitch, yaw, rad) with this collective thrust (0..1 of full).
    Attitude {
        /// ZYX Euler angles, rad.
        euler_rad: [f64; 3],
        /// Yaw-rate feed-forward, rad/s.
        yaw_rate_rad_s: Option<f64>,
        /// 0..1 of the full thrust.
        thrust: f64,
    },
    /// Fly these body rates with this collective thrust.
    Rates {
        /// Roll, pitch, yaw rates, rad/s (0 where not given).
        rates_frd_rad_s: [f64; 3],
        /// 0..1 of the full thrust.
        thrust: f64,
    },
}

impl AttitudeSetpoint {
    /// The collective thrust, 0..1 of full.
    pub fn thrust(&self) -> f64 {
        match *self {
            Self::Attitude { thrust, .. } | Self::Rates { thrust, .. } => thrust,
        }
    }
}

/// Check and convert a SET_ATTITUDE_TARGET (PX4: the attitude when given, else the rates).
/// The thrust is the fraction of the full collective thrust, as PX4's normalised thrust:
/// the Mambo hovers at 1/2.1 = 0.48 of it.
pub fn resolve_attitude(target: &AttitudeTarget) -> Result<AttitudeSetpoint, Rejection> {
    let thrust = target.thrust.ok_or(Rejection::Attitude("no thrust"))?;
    if !thrust.is_finite() || !(0.0..=1.0).contains(&thrust) {
        return Err(Rejection::Attitude("thrust outside 0..1"));
    }
    if target
        .rates_frd_rad_s
        .iter()
        .flatten()
        .any(|r| !r.is_finite())
    {
        return Err(Rejection::NotFinite);
    }
    if let Some([w, x, y, z]) = target.q {
        let norm = (w * w + x * x + y * y + z * z).sqrt();
        if !norm.is_finite() || (norm - 1.0).abs() > 0.1 {
            return Err(Rejection::Attitude("quaternion not unit"));
        }
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let (roll, pitch, yaw) = q.euler_angles();
        return Ok(AttitudeSetpoint::Attitude {
            euler_rad: [roll, pitch, yaw],
            yaw_rate_rad_s: target.rates_frd_rad_s[2],
            thrust,
        });
    }
    if target.rates_frd_rad_s.iter().any(Option::is_some) {
        return Ok(AttitudeSetpoint::Rates {
            rates_frd_rad_s: target.rates_frd_rad_s.map(|r| r.unwrap_or(0.0)),
            thrust,
        });
    }
    Err(Rejection::Attitude("no attitude or rates"))
}

/// The offboard stream's proof of life: any valid setpoint message counts, as in PX4.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ProofOfLife {
    /// Last setpoint, s.
    last_s: Option<f64>,
}

impl ProofOfLife {
    /// A setpoint arrived at `now_s`.
    pub fn heard(&mut self, now_s: f64) {
        self.last_s = Some(now_s);
    }

    /// True when a setpoint came less than [`MAX_GAP_S`] before `now_s`: Offboard may be
    /// entered.
    pub fn ready(&self, now_s: f64) -> bool {
        self.last_s.is_some_and(|t| now_s - t < MAX_GAP_S)
    }

    /// How long no setpoint came up to `now_s`, s (infinite when none ever came); the
    /// failsafe compares it with `COM_OF_LOSS_T`.
    pub fn silence_s(&self, now_s: f64) -> f64 {
        self.last_s.map_or(f64::INFINITY, |t| now_s - t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::envelope::{MAX_HEIGHT_M, MAX_SPEED_M_S};

    const ENVELOPE: Envelope = Envelope {
        max_height_m: MAX_HEIGHT_M,
        max_speed_m_s: MAX_SPEED_M_S,
    };

    fn state(pos: [f64; 3], yaw_rad: f64) -> VehicleState {
        VehicleState {
            pos_ned_m: pos,
            euler_rad: [0.0, 0.0, yaw_rad],
            ..VehicleState::default()
        }
    }

    fn position(p: [f64; 3]) -> LocalTarget {
        LocalTarget::position(p)
    }

    fn velocity(v: [f64; 3]) -> LocalTarget {
        LocalTarget::velocity(v)
    }

    fn resolve(
        frame: LocalFrame,
        t: &LocalTarget,
        s: &VehicleState,
    ) -> Result<Trajectory, Rejection> {
        resolve_local(
            frame,
            t,
            &Context {
                state: s,
                envelope: ENVELOPE,
                home_down_m: 0.0,
            },
        )
    }

    #[test]
    fn a_local_ned_position_is_flown_as_sent() {
        let s = state([1.0, 2.0, -3.0], 0.3);
        let t = resolve(LocalFrame::LocalNed, &position([5.0, 0.0, -5.0]), &s).unwrap();
        assert_eq!(t.pos_ned_m, [Some(5.0), Some(0.0), Some(-5.0)]);
        assert_eq!(t.vel_ned_m_s, [None; 3]);
    }

    #[test]
    fn offsets_start_from_the_vehicle_and_body_offsets_turn_with_the_heading() {
        let s = state([1.0, 2.0, -3.0], std::f64::consts::FRAC_PI_2);
        let t = resolve(LocalFrame::LocalOffsetNed, &position([1.0, 0.0, 0.0]), &s).unwrap();
        assert_eq!(t.pos_ned_m, [Some(2.0), Some(2.0), Some(-3.0)]);
        // Facing east, 1 m forward is 1 m east.
        let t = resolve(LocalFrame::BodyOffsetNed, &position([1.0, 0.0, 0.0]), &s).unwrap();
        let p = t.pos_ned_m.map(Option::unwrap);
        assert!(
            (p[0] - 1.0).abs() < 1e-12 && (p[1] - 3.0).abs() < 1e-12,
            "{p:?}"
        );
    }

    #[test]
    fn body_velocities_are_rotated_to_ned_and_body_ned_positions_are_refused() {
        let s = state([0.0, 0.0, -5.0], std::f64::consts::FRAC_PI_2);
        let t = resolve(LocalFrame::BodyNed, &velocity([2.0, 0.0, 0.0]), &s).unwrap();
        let v = t.vel_ned_m_s.map(Option::unwrap);
        assert!(v[0].abs() < 1e-12 && (v[1] - 2.0).abs() < 1e-12, "{v:?}");
        assert_eq!(
            resolve(LocalFrame::BodyNed, &position([1.0, 0.0, 0.0]), &s),
            Err(Rejection::PositionDropped)
        );
    }

    #[test]
    fn px4_input_rules_refuse_empty_force_unpaired_and_incomplete_targets() {
        let s = state([0.0, 0.0, -2.0], 0.0);
        let f = LocalFrame::LocalNed;
        assert_eq!(
            resolve(f, &LocalTarget::default(), &s),
            Err(Rejection::Empty)
        );
        let force = LocalTarget {
            acc_m_s2: [Some(0.1); 3],
            force: true,
            ..LocalTarget::default()
        };
        assert_eq!(resolve(f, &force, &s), Err(Rejection::Force));
        let unpaired = LocalTarget {
            pos_m: [Some(1.0), None, Some(-2.0)],
            vel_m_s: [None, Some(0.5), None],
            ..LocalTarget::default()
        };
        assert_eq!(resolve(f, &unpaired, &s), Err(Rejection::Unpaired));
        let no_z = LocalTarget {
            pos_m: [Some(1.0), Some(1.0), None],
            ..LocalTarget::default()
        };
        assert_eq!(resolve(f, &no_z, &s), Err(Rejection::AxisMissing(2)));
        let infinite = position([f64::INFINITY, 0.0, -1.0]);
        assert_eq!(resolve(f, &infinite, &s), Err(Rejection::NotFinite));
        // Position with velocity feed-forward, and velocity xy with a z position: flown.
        let ff = LocalTarget {
            pos_m: [Some(1.0), Some(1.0), Some(-2.0)],
            vel_m_s: [Some(0.5), Some(0.0), Some(0.0)],
            yaw_rate_rad_s: Some(0.2),
            ..LocalTarget::default()
        };
        assert!(resolve(f, &ff, &s).is_ok());
        let mixed = LocalTarget {
            pos_m: [None, None, Some(-2.0)],
            vel_m_s: [Some(1.0), Some(0.0), None],
            ..LocalTarget::default()
        };
        assert!(resolve(f, &mixed, &s).is_ok());
    }

    #[test]
    fn targets_outside_the_envelope_are_refused_naming_the_limit() {
        let s = state([0.0, 0.0, -2.0], 0.0);
        let f = LocalFrame::LocalNed;
        let cases = [
            (
                position([0.0, 0.0, -12.0]),
                "Offboard refused: 12.0 m above the 10.0 m limit",
            ),
            (
                velocity([6.0, 0.0, 0.0]),
                "Offboard refused: 6.0 m/s, limit 5.0 m/s",
            ),
            (
                velocity([0.0, 0.0, -3.0]),
                "Offboard refused: climb 3.0, limit 2.0 m/s",
            ),
            (
                velocity([0.0, 0.0, 1.5]),
                "Offboard refused: descent 1.5, limit 1.0 m/s",
            ),
        ];
        for (target, text) in cases {
            let r = resolve(f, &target, &s).unwrap_err();
            assert_eq!(r.text(), text);
            assert!(r.text().len() <= 50);
        }
        // The envelope's corners are inside.
        assert!(resolve(f, &velocity([5.0, 0.0, -2.0]), &s).is_ok());
        assert!(resolve(f, &position([30.0, 0.0, -10.0]), &s).is_ok());
    }

    #[test]
    fn every_rejection_fits_one_statustext() {
        for r in [
            Rejection::Empty,
            Rejection::Force,
            Rejection::NotFinite,
            Rejection::AxisMissing(2),
            Rejection::Unpaired,
            Rejection::PositionDropped,
            Rejection::Attitude("quaternion not unit"),
            Rejection::Attitude("no attitude or rates"),
            Rejection::Frame(255),
        ] {
            assert!(r.text().len() <= 50, "{}", r.text());
        }
    }

    #[test]
    fn an_attitude_target_gives_the_attitude_else_the_rates() {
        let half = std::f64::consts::FRAC_PI_8.sin();
        let roll_quarter = AttitudeTarget {
            q: Some([std::f64::consts::FRAC_PI_8.cos(), half, 0.0, 0.0]),
            thrust: Some(0.5),
            ..AttitudeTarget::default()
        };
        match resolve_attitude(&roll_quarter).unwrap() {
            AttitudeSetpoint::Attitude {
                euler_rad, thrust, ..
            } => {
                assert!((euler_rad[0] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
                assert_eq!(thrust, 0.5);
            }
            other => panic!("{other:?}"),
        }
        let rates = AttitudeTarget {
            rates_frd_rad_s: [Some(0.1), None, None],
            thrust: Some(0.48),
            ..AttitudeTarget::default()
        };
        assert_eq!(
            resolve_attitude(&rates),
            Ok(AttitudeSetpoint::Rates {
                rates_frd_rad_s: [0.1, 0.0, 0.0],
                thrust: 0.48
            })
        );
        let bad = AttitudeTarget {
            q: Some([2.0, 0.0, 0.0, 0.0]),
            thrust: Some(0.5),
            ..AttitudeTarget::default()
        };
        assert_eq!(
            resolve_attitude(&bad),
            Err(Rejection::Attitude("quaternion not unit"))
        );
        let loud = AttitudeTarget {
            thrust: Some(1.5),
            ..roll_quarter
        };
        assert_eq!(
            resolve_attitude(&loud),
            Err(Rejection::Attitude("thrust outside 0..1"))
        );
    }

    const UNLIMITED: VelocityStepLimits = VelocityStepLimits {
        horizontal_m_s2: f64::INFINITY,
        vertical_m_s2: f64::INFINITY,
    };

    #[test]
    fn a_velocity_step_is_flown_at_the_acceleration_limit_with_its_feed_forward() {
        let limits = VelocityStepLimits {
            horizontal_m_s2: 2.0,
            vertical_m_s2: 1.0,
        };
        // From 1.7 m/s north to a stop (and 0.5 m/s up) at 2 m/s² (and 1 m/s²).
        let mut r = PositionReference {
            vel_ned_m_s: [1.7, 0.0, 0.0],
            ..PositionReference::default()
        };
        let stop = Trajectory {
            vel_ned_m_s: [Some(0.0), Some(0.0), Some(-0.5)],
            ..Trajectory::default()
        };
        let dt = 0.005;
        r = advance(&r, &stop, &limits, dt);
        // The acceleration grows at the jerk limit; the vertical one is the limit at once.
        assert!((r.acc_ned_m_s2[0] + VELOCITY_STEP_JERK_M_S3 * dt).abs() < 1e-12);
        assert!((r.acc_ned_m_s2[2] + 1.0).abs() < 1e-9);
        let mut steps = 1;
        while r.vel_ned_m_s[0] != 0.0 || r.acc_ned_m_s2[0] != 0.0 {
            r = advance(&r, &stop, &limits, dt);
            steps += 1;
            assert!(r.acc_ned_m_s2[0] >= -2.0 - 1e-12, "{:?}", r.acc_ned_m_s2);
            assert!(r.vel_ned_m_s[0] > -0.02, "overshoot {:?}", r.vel_ned_m_s);
            assert!(steps < 1000, "not settled: {r:?}");
        }
        // 0.85 s at the limit and its jerk phases, then the 0.25 s exponential to 1 mm/s:
        // settled, the setpoint flies as given, without feed-forward.
        let t = f64::from(steps) * dt;
        assert!((1.0..2.5).contains(&t), "{t} s");
        assert_eq!(r.vel_ned_m_s, [0.0, 0.0, -0.5]);
        assert_eq!(r.acc_ned_m_s2, [0.0; 3]);
    }

    #[test]
    fn velocity_setpoints_move_the_reference_and_positions_hold_it() {
        let start = PositionReference {
            pos_ned_m: [1.0, 2.0, -5.0],
            yaw_rad: 0.5,
            ..PositionReference::default()
        };
        // Velocity north 2 m/s, position z, yaw rate 0.1 rad/s: 1 s of 200 Hz steps.
        let traj = Trajectory {
            pos_ned_m: [None, None, Some(-6.0)],
            vel_ned_m_s: [Some(2.0), Some(0.0), None],
            yaw_rate_rad_s: Some(0.1),
            ..Trajectory::default()
        };
        let mut r = start;
        for _ in 0..200 {
            r = advance(&r, &traj, &UNLIMITED, 0.005);
        }
        assert!((r.pos_ned_m[0] - 3.0).abs() < 1e-9, "{:?}", r.pos_ned_m);
        assert_eq!(r.pos_ned_m[1], 2.0);
        assert_eq!(r.pos_ned_m[2], -6.0);
        assert_eq!(r.vel_ned_m_s, [2.0, 0.0, 0.0]);
        assert!((r.yaw_rad - 0.6).abs() < 1e-9);
        // An acceleration alone ramps the velocity: 0.5 m/s² for 2 s from rest, 1 m.
        let accel = Trajectory {
            pos_ned_m: [None, None, Some(-6.0)],
            acc_ned_m_s2: [Some(0.5), Some(0.0), None],
            yaw_rad: Some(4.0),
            ..Trajectory::default()
        };
        let mut r = start;
        for _ in 0..400 {
            r = advance(&r, &accel, &UNLIMITED, 0.005);
        }
        assert!((r.vel_ned_m_s[0] - 1.0).abs() < 1e-9);
        assert!((r.pos_ned_m[0] - 2.0).abs() < 1e-9, "{:?}", r.pos_ned_m);
        assert!((r.yaw_rad - (4.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-12);
    }

    #[test]
    fn a_position_with_a_velocity_is_carried_forward_between_setpoints() {
        let traj = Trajectory {
            pos_ned_m: [Some(1.0), Some(0.0), Some(-5.0)],
            vel_ned_m_s: [Some(1.0), None, Some(0.0)],
            ..Trajectory::default()
        };
        let t = extrapolate(&traj, 0.04);
        assert!((t.pos_ned_m[0].unwrap() - 1.04).abs() < 1e-12);
        assert_eq!(t.pos_ned_m[1], Some(0.0));
        assert_eq!(t.pos_ned_m[2], Some(-5.0));
        assert_eq!(t.vel_ned_m_s, traj.vel_ned_m_s);
        // Not beyond the cap, nor backwards.
        assert_eq!(extrapolate(&traj, 9.0).pos_ned_m[0], Some(1.5));
        assert_eq!(extrapolate(&traj, -1.0), traj);
    }

    #[test]
    fn offboard_needs_a_recent_setpoint_and_loses_it_after_the_timeout() {
        let mut life = ProofOfLife::default();
        assert!(!life.ready(0.0));
        assert!(life.silence_s(0.0) > 1.0);
        assert!(life.silence_s(0.0).is_infinite());
        // One setpoint (MAVSDK's set_position_ned, then start()): ready at once.
        life.heard(1.0);
        assert!(life.ready(1.0));
        assert!(life.ready(1.49));
        // Older than 0.5 s (below 2 Hz): not ready; lost after COM_OF_LOSS_T.
        assert!(!life.ready(1.5));
        assert!(life.silence_s(2.0) <= 1.0);
        assert!(life.silence_s(2.01) > 1.0);
        assert!((life.silence_s(2.25) - 1.25).abs() < 1e-12);
    }
}
