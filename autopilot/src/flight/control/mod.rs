//! Control laws: APID (the paper's §3) and the two SMC baselines (§4), composed into the
//! cascade of Figure 2: altitude → Eq. 12 position loop → attitude, then the mixer.
//!
//! Every law is per channel, fed `e = r − q`, `ė` and `r̈` ([`ChannelInput`]). The
//! [`Controller`] turns channel outputs into (U1, U2, U3, U4) with the law's output mapping
//! (`spec/control.md` §3.4 for APID; equivalent control for the SMC baselines, §4).
//!
//! NED throughout: for every law the z channel output `u_z` enters as
//! `U1 = (m·g − u_z)/(cφ cθ)` (M1) or `U1 = m(g − u_z)/(cφ cθ)` (acceleration outputs),
//! the mirror image of the z-up form `U1 = (m·g + u_z)/(cφ cθ)` of the spec.

pub mod apid;
pub mod fuzzy;
pub mod mixer;
pub mod position;
pub mod smc_sta;
pub mod smc_tanh;

use std::fmt;
use std::path::Path;
use std::str::FromStr;

use config_loader::{ConfigError, Validator, load_toml};
use serde::{Deserialize, Serialize};

use self::apid::{
    AdaptationBound, ApidChannel, ApidConfig, InitialGainPreset, OutputMapping, PidGains,
};
use self::position::{CommandFilter, attitude_from_acceleration};
use self::smc_sta::{StaChannel, StaChannelParams};
use self::smc_tanh::{TanhChannel, TanhChannelParams};
use super::nominal::{ModelCoefficients, NominalModel};
use super::types::{ControlOutput, PositionReference, VehicleState};

/// The six controlled channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// North position.
    X,
    /// East position.
    Y,
    /// Down position (altitude channel).
    Z,
    /// Roll φ.
    Roll,
    /// Pitch θ.
    Pitch,
    /// Yaw ψ.
    Yaw,
}

impl Axis {
    /// All channels in the order x, y, z, roll, pitch, yaw.
    pub const ALL: [Axis; 6] = [
        Axis::X,
        Axis::Y,
        Axis::Z,
        Axis::Roll,
        Axis::Pitch,
        Axis::Yaw,
    ];
}

/// One value per channel, as in the parameter files' `[law.x]`, `[law.y]`, … tables.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerAxis<T> {
    /// North position channel.
    pub x: T,
    /// East position channel.
    pub y: T,
    /// Altitude channel.
    pub z: T,
    /// Roll channel.
    pub roll: T,
    /// Pitch channel.
    pub pitch: T,
    /// Yaw channel.
    pub yaw: T,
}

impl<T: Copy> PerAxis<T> {
    /// The value of `axis`.
    pub fn get(&self, axis: Axis) -> T {
        match axis {
            Axis::X => self.x,
            Axis::Y => self.y,
            Axis::Z => self.z,
            Axis::Roll => self.roll,
            Axis::Pitch => self.pitch,
            Axis::Yaw => self.yaw,
        }
    }
}

/// What a channel law is fed each step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelInput {
    /// Tracking error e = r − q (Eq. 13).
    pub e: f64,
    /// Its derivative ė = ṙ − q̇.
    pub e_dot: f64,
    /// Second derivative of the reference r̈ (used by the SMC laws' equivalent control).
    pub r_ddot: f64,
}

/// Which control law flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// SMC-based adaptive PID with fuzzy compensator (§3).
    Apid,
    /// SMC with super-twisting (§4, ref. \[27\]).
    Sta,
    /// SMC with tanh reaching law (§4, ref. \[26\]).
    Tanh,
}

impl ControllerKind {
    /// The three laws in the paper's table order.
    pub const ALL: [ControllerKind; 3] = [
        ControllerKind::Sta,
        ControllerKind::Tanh,
        ControllerKind::Apid,
    ];

    /// Short lower-case name: "apid", "sta", "tanh".
    pub fn name(self) -> &'static str {
        match self {
            Self::Apid => "apid",
            Self::Sta => "sta",
            Self::Tanh => "tanh",
        }
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown controller name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown controller `{0}` (expected apid, sta or tanh)")]
pub struct UnknownController(pub String);

impl FromStr for ControllerKind {
    type Err = UnknownController;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "apid" => Ok(Self::Apid),
            "sta" | "smc-sta" => Ok(Self::Sta),
            "tanh" | "smc-tanh" => Ok(Self::Tanh),
            _ => Err(UnknownController(s.to_string())),
        }
    }
}

/// Settings of the outer loop shared by every law (`spec/control.md` §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OuterLoopConfig {
    /// Clamp of the roll and pitch references from Eq. 12, rad.
    pub max_tilt_rad: f64,
    /// Natural frequency of the attitude-reference command filter, rad/s.
    pub command_filter_omega_rad_s: f64,
    /// Damping ratio of the command filter.
    pub command_filter_zeta: f64,
}

/// A whole parameter set: every law's gains and the outer-loop settings
/// (`config/controllers/*.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Outer-loop settings.
    pub outer: OuterLoopConfig,
    /// APID settings and per-channel parameters.
    pub apid: ApidConfig,
    /// SMC-STA per-channel gains.
    pub sta: PerAxis<StaChannelParams>,
    /// SMC-TanH per-channel gains.
    pub tanh: PerAxis<TanhChannelParams>,
}

impl ControllerConfig {
    /// Load and validate a parameter set.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let c: Self = load_toml(path)?;
        c.validate(path)?;
        Ok(c)
    }

    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("outer.max_tilt_rad", self.outer.max_tilt_rad)?;
        v.positive(
            "outer.command_filter_omega_rad_s",
            self.outer.command_filter_omega_rad_s,
        )?;
        v.positive("outer.command_filter_zeta", self.outer.command_filter_zeta)?;
        v.non_negative("apid.gain_bound_factor", self.apid.gain_bound_factor)?;
        v.within("apid.leakage_1_s", self.apid.leakage_1_s, 0.0, 10.0)?;
        for (axis, name) in Axis::ALL.iter().zip(AXIS_NAMES) {
            let a = self.apid.channels.get(*axis);
            let key = |k: &str| format!("apid.channels.{name}.{k}");
            for (k, x) in [
                ("beta_p", a.beta_p),
                ("beta_i", a.beta_i),
                ("beta_d", a.beta_d),
                ("k1", a.k1),
                ("k2", a.k2),
                ("eta_r", a.eta_r),
            ] {
                v.finite(&key(k), x)?;
            }
            v.positive(&key("phi_f"), a.phi_f)?;
            if a.sgn_g != 1.0 && a.sgn_g != -1.0 {
                return Err(v.fail(&key("sgn_g"), "must be 1 or -1"));
            }
            let s = self.sta.get(*axis);
            v.non_negative(&format!("sta.{name}.lambda"), s.lambda)?;
            v.non_negative(&format!("sta.{name}.k1"), s.k1)?;
            v.non_negative(&format!("sta.{name}.k2"), s.k2)?;
            let t = self.tanh.get(*axis);
            v.non_negative(&format!("tanh.{name}.lambda"), t.lambda)?;
            v.non_negative(&format!("tanh.{name}.eta"), t.eta)?;
            v.non_negative(&format!("tanh.{name}.k"), t.k)?;
            v.positive(&format!("tanh.{name}.epsilon"), t.epsilon)?;
        }
        Ok(())
    }
}

/// Flying level without a position ([`Controller::set_level`]): the estimated velocity is
/// damped at this rate, 1/s [E] …
const LEVEL_DAMPING_1_S: f64 = 1.0;
/// … with roll and pitch references within this, rad (5°) [E].
const LEVEL_MAX_TILT_RAD: f64 = 0.087;

/// The channels' names in config files and messages, in `Axis::ALL` order.
const AXIS_NAMES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// One channel's law.
#[derive(Debug, Clone)]
enum Law {
    Apid(ApidChannel),
    Sta(StaChannel),
    Tanh(TanhChannel),
}

impl Law {
    fn update(&mut self, input: ChannelInput, dt_s: f64) -> f64 {
        match self {
            Law::Apid(c) => c.update(input, dt_s),
            Law::Sta(c) => c.update(input, dt_s),
            Law::Tanh(c) => c.update(input, dt_s),
        }
    }
}

/// What one channel's law holds besides its parameters, for logs: the APID's adapted gains,
/// compensator height and sliding variable, or the SMC-STA's integral state. Units follow
/// the channel and, for the APID, the output mapping (`spec/control.md` §3.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LawState {
    /// APID (§3): k̂p, k̂i, k̂d after the last update (Eq. 31), r̂ (Eq. 51), and s of the
    /// last update (Eq. 18; m/s on x, y, z, rad/s on roll, pitch, yaw).
    Apid {
        /// The adapted gains.
        gains: PidGains,
        /// Fuzzy-compensator height r̂, channel-output units.
        r_hat: f64,
        /// Sliding variable s of the last update.
        s: f64,
    },
    /// SMC-STA (§4): the super-twisting integral state v, m/s² or rad/s².
    Sta {
        /// Integral state v.
        v: f64,
    },
    /// SMC-TanH (§4): nothing adapts.
    Tanh,
}

impl Law {
    fn state(&self) -> LawState {
        match self {
            Law::Apid(c) => LawState::Apid {
                gains: c.gains(),
                r_hat: c.r_hat(),
                s: c.sliding_variable(),
            },
            Law::Sta(c) => LawState::Sta {
                v: c.integral_state(),
            },
            Law::Tanh(_) => LawState::Tanh,
        }
    }
}

/// How channel outputs turn into U.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mapping {
    /// APID M1: z in N, attitude outputs are U2..U4.
    Force,
    /// APID M2: accelerations, divided by Eq. 4's input gains, no model cancellation.
    Accel,
    /// SMC: desired accelerations through the nominal model's inverse (equivalent control).
    ModelInverse,
}

/// The cascade controller of one law: altitude, Eq. 12 position loop, attitude.
#[derive(Debug, Clone)]
pub struct Controller {
    kind: ControllerKind,
    laws: [Law; 6],
    mapping: Mapping,
    nominal: NominalModel,
    coeffs: ModelCoefficients,
    outer: OuterLoopConfig,
    filters: [CommandFilter; 2],
    omega_d_prev: f64,
    /// Fly level (φd = θd = 0) with the x, y channels at rest: no horizontal estimate.
    level: bool,
    /// Largest rate of Eq. 12's roll and pitch references, rad/s (None: no limit, the
    /// paper's cascade).
    tilt_rate_limit_rad_s: Option<f64>,
    /// Eq. 12's roll and pitch references of the last step, rad (for the rate limit).
    tilt_prev_rad: Option<[f64; 2]>,
}

impl Controller {
    /// The controller of `kind` with the parameters of `config` and the nominal model.
    pub fn new(kind: ControllerKind, config: &ControllerConfig, nominal: NominalModel) -> Self {
        let laws = Axis::ALL.map(|axis| match kind {
            ControllerKind::Apid => {
                let a = &config.apid;
                let params = a.channels.get(axis);
                let preset = a.initial_gains.gains(axis, a.mapping);
                let bound = AdaptationBound::new(
                    a.gain_bound_factor,
                    params.initial_gains(preset),
                    InitialGainPreset::Parrot.gains(axis, a.mapping),
                    params.phi_f,
                );
                Law::Apid(
                    ApidChannel::new(params, preset, a.eta_sign_policy, a.gain_projection)
                        .with_bound(bound)
                        .with_leakage(a.leakage_1_s),
                )
            }
            ControllerKind::Sta => Law::Sta(StaChannel::new(config.sta.get(axis))),
            ControllerKind::Tanh => Law::Tanh(TanhChannel::new(config.tanh.get(axis))),
        });
        let mapping = match (kind, config.apid.mapping) {
            (ControllerKind::Apid, OutputMapping::M1) => Mapping::Force,
            (ControllerKind::Apid, OutputMapping::M2) => Mapping::Accel,
            _ => Mapping::ModelInverse,
        };
        let o = config.outer;
        Self {
            kind,
            laws,
            mapping,
            coeffs: nominal.coefficients(),
            nominal,
            outer: o,
            filters: [
                CommandFilter::new(o.command_filter_omega_rad_s, o.command_filter_zeta),
                CommandFilter::new(o.command_filter_omega_rad_s, o.command_filter_zeta),
            ],
            omega_d_prev: 0.0,
            level: false,
            tilt_rate_limit_rad_s: None,
            tilt_prev_rad: None,
        }
    }

    /// Limit the rate of Eq. 12's roll and pitch references to `rad_s` (None: no limit).
    /// The flight stack sets it: a velocity stopped at once (a client's setpoint) asked Eq.
    /// 12 for a 0.3 rad step that saturated the rotors, drove the APID pitch gains to their
    /// bound and lost 1.7 m of height (PX4's attitude loop limits its rates, MC_PITCHRATE_MAX).
    pub fn set_tilt_rate_limit(&mut self, rad_s: Option<f64>) {
        self.tilt_rate_limit_rad_s = rad_s;
    }

    /// Fly level with the heading held and the altitude controlled, the x and y channels
    /// left as they are and only the estimated velocity damped, within 5° of level (true),
    /// or back on the position loop (false). The flight stack sets
    /// it while the horizontal estimate is invalid in flight. While level, every APID
    /// channel's adaptation is frozen: gains learnt on a failing estimate are not learnt.
    pub fn set_level(&mut self, level: bool) {
        self.level = level;
        for law in &mut self.laws {
            if let Law::Apid(c) = law {
                c.set_frozen(level);
            }
        }
    }

    /// True while [`Controller::set_level`] holds.
    pub fn is_level(&self) -> bool {
        self.level
    }

    /// The law flying.
    pub fn kind(&self) -> ControllerKind {
        self.kind
    }

    /// The APID channel of `axis`, when this is an APID controller (for inspecting gains).
    pub fn apid_channel(&self, axis: Axis) -> Option<&ApidChannel> {
        match &self.laws[axis as usize] {
            Law::Apid(c) => Some(c),
            _ => None,
        }
    }

    /// The name of an APID channel whose adaptation stopped at its bound since the last
    /// call (one per call), for the operator's message.
    pub fn take_adaptation_stopped(&mut self) -> Option<&'static str> {
        self.laws
            .iter_mut()
            .zip(AXIS_NAMES)
            .find_map(|(law, name)| match law {
                Law::Apid(c) => c.take_stopped_report().then_some(name),
                _ => None,
            })
    }

    /// Every channel's [`LawState`], in [`Axis::ALL`] order (x, y, z, roll, pitch, yaw).
    pub fn law_states(&self) -> [LawState; 6] {
        self.laws.each_ref().map(Law::state)
    }

    /// One control step of `dt_s` from the measured `state` towards `reference`.
    pub fn update(
        &mut self,
        state: &VehicleState,
        reference: &PositionReference,
        dt_s: f64,
    ) -> ControlOutput {
        let m = self.nominal.mass_kg;
        let g = self.nominal.gravity_m_s2;
        let [phi, theta, _psi] = state.euler_rad;
        let [dphi, dtheta, dpsi] = state.euler_rate_rad_s;
        let limits = self.nominal.limits;
        let cos_floor = limits.map_or(1e-3, |l| l.min_tilt_cosine);
        let tilt = (phi.cos() * theta.cos()).max(cos_floor);

        let pos_input = |i: usize| ChannelInput {
            e: reference.pos_ned_m[i] - state.pos_ned_m[i],
            e_dot: reference.vel_ned_m_s[i] - state.vel_ned_m_s[i],
            r_ddot: reference.acc_ned_m_s2[i],
        };

        // Altitude first: Eq. 12 uses this step's U1. A commanded thrust replaces it (the
        // altitude law is then not stepped, so it learns nothing while it does not fly).
        let commanded_thrust = reference.attitude.and_then(|a| a.thrust_n);
        let mut u1 = match commanded_thrust {
            Some(thrust_n) => thrust_n,
            None => {
                let u_z = self.laws[Axis::Z as usize].update(pos_input(2), dt_s);
                match self.mapping {
                    Mapping::Force => (m * g - u_z) / tilt,
                    Mapping::Accel | Mapping::ModelInverse => m * (g - u_z) / tilt,
                }
            }
        };
        let mut u1_limited = false;
        if let Some(l) = limits {
            let w = m * g;
            let lim = u1.clamp(
                (w - l.u1_max_deviation_n).max(0.0),
                w + l.u1_max_deviation_n,
            );
            u1_limited = lim != u1;
            u1 = lim;
        }
        if !u1.is_finite() {
            u1 = m * g;
            u1_limited = true;
        }

        let clamp_tilt = |a: f64| {
            if a.is_finite() {
                a.clamp(-self.outer.max_tilt_rad, self.outer.max_tilt_rad)
            } else {
                0.0
            }
        };
        let (phi_d, theta_d) = if let Some(a) = reference.attitude {
            // Attitude given: straight to the attitude laws, the x, y channels rest.
            (clamp_tilt(a.roll_rad), clamp_tilt(a.pitch_rad))
        } else if self.level {
            // No position to hold: damp the estimated velocity (the rotor-drag-aided one),
            // within a few degrees of level.
            let [vn, ve, _] = state.vel_ned_m_s;
            attitude_from_acceleration(
                -LEVEL_DAMPING_1_S * vn,
                -LEVEL_DAMPING_1_S * ve,
                reference.yaw_rad,
                u1.max(0.1 * m * g),
                m,
                LEVEL_MAX_TILT_RAD,
            )
        } else {
            let ax = self.laws[Axis::X as usize].update(pos_input(0), dt_s);
            let ay = self.laws[Axis::Y as usize].update(pos_input(1), dt_s);
            // Guard Eq. 12 against a vanishing thrust (e.g. commanded descent at full speed).
            let u1_eq12 = u1.max(0.1 * m * g);
            attitude_from_acceleration(
                ax,
                ay,
                reference.yaw_rad,
                u1_eq12,
                m,
                self.outer.max_tilt_rad,
            )
        };
        let (phi_d, theta_d) = match (self.tilt_rate_limit_rad_s, self.tilt_prev_rad) {
            (Some(rate), Some([p0, t0])) if reference.attitude.is_none() => {
                // Only a reference that moves too fast is changed (bit for bit otherwise).
                let max = rate * dt_s;
                let limit = |a: f64, a0: f64| {
                    if (a - a0).abs() > max {
                        a0 + max.copysign(a - a0)
                    } else {
                        a
                    }
                };
                (limit(phi_d, p0), limit(theta_d, t0))
            }
            _ => (phi_d, theta_d),
        };
        self.tilt_prev_rad = Some([phi_d, theta_d]);
        let fr = self.filters[0].update(phi_d, dt_s);
        let fp = self.filters[1].update(theta_d, dt_s);

        let att = |r: f64, r_dot: f64, r_ddot: f64, q: f64, q_dot: f64| ChannelInput {
            e: r - q,
            e_dot: r_dot - q_dot,
            r_ddot,
        };
        let yaw_err = wrap_pi(reference.yaw_rad - state.euler_rad[2]);
        let in_roll = att(phi_d, fr.rate, fr.accel, phi, dphi);
        let in_pitch = att(theta_d, fp.rate, fp.accel, theta, dtheta);
        let in_yaw = ChannelInput {
            e: yaw_err,
            e_dot: reference.yaw_rate_rad_s - dpsi,
            r_ddot: reference.yaw_acc_rad_s2,
        };
        let v_roll = self.laws[Axis::Roll as usize].update(in_roll, dt_s);
        let v_pitch = self.laws[Axis::Pitch as usize].update(in_pitch, dt_s);
        let v_yaw = self.laws[Axis::Yaw as usize].update(in_yaw, dt_s);

        let c = &self.coeffs;
        let od = self.omega_d_prev;
        let (u2, u3, u4) = match self.mapping {
            Mapping::Force => (v_roll, v_pitch, v_yaw),
            Mapping::Accel => (v_roll / c.b1, v_pitch / c.b2, v_yaw / c.b3),
            Mapping::ModelInverse => (
                (v_roll - c.a1 * dpsi * dtheta + c.a2 * od * dtheta) / c.b1,
                (v_pitch - c.a3 * dpsi * dphi - c.a4 * od * dphi) / c.b2,
                (v_yaw - c.a5 * dtheta * dphi) / c.b3,
            ),
        };
        let u = [u1, u2, u3, u4].map(|v| if v.is_finite() { v } else { 0.0 });
        self.omega_d_prev = self.nominal.omega_d(u);
        ControlOutput {
            u,
            att_ref_rad: [phi_d, theta_d, reference.yaw_rad],
            u1_limited,
        }
    }
}

/// Wrap an angle to (−π, π], rad: the one angle wrap of the flight code (control, estimation,
/// guidance).
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + std::f64::consts::TAU
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::flight::stack::StackConfig;

    #[test]
    fn wrap_pi_gives_plus_pi_for_minus_pi_and_equals_the_plain_wrap_elsewhere() {
        use std::f64::consts::{PI, TAU};
        assert_eq!(wrap_pi(-PI), PI);
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(3.0 * PI), PI);
        assert_eq!(wrap_pi(0.25), 0.25);
        // The [−π, π) wrap guidance had differs only where it gives −π; orbit takes `abs()`
        // of it and geo a longitude, where −π and π are the same.
        let plain = |a: f64| (a + PI).rem_euclid(TAU) - PI;
        for i in -2000..=2000 {
            let a = f64::from(i) * 0.00731 * PI;
            let (ours, theirs) = (wrap_pi(a), plain(a));
            if theirs == -PI {
                assert_eq!(ours, PI);
            } else {
                assert_eq!(ours.to_bits(), theirs.to_bits(), "{a}");
            }
            assert_eq!(ours.abs().to_bits(), theirs.abs().to_bits(), "{a}");
        }
    }

    fn config() -> StackConfig {
        let path = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        ));
        StackConfig::load(path).unwrap()
    }

    /// A second of hovering 0.5 m below a reference 1 m up (NED: the reference is above).
    fn fly(kind: ControllerKind) -> Controller {
        let c = config();
        let mut ctl = Controller::new(kind, &c.controller_config, c.nominal);
        let state = VehicleState {
            pos_ned_m: [0.0, 0.0, -0.5],
            ..VehicleState::default()
        };
        let reference = PositionReference {
            pos_ned_m: [0.0, 0.0, -1.0],
            ..PositionReference::default()
        };
        for _ in 0..200 {
            ctl.update(&state, &reference, 0.005);
        }
        ctl
    }

    #[test]
    fn apid_law_states_show_the_adapted_gains_and_the_sliding_variable() {
        let c = config();
        let start = Controller::new(ControllerKind::Apid, &c.controller_config, c.nominal);
        let ctl = fly(ControllerKind::Apid);
        let z = Axis::Z as usize;
        let (LawState::Apid { gains: g0, .. }, LawState::Apid { gains, r_hat, s }) =
            (start.law_states()[z], ctl.law_states()[z])
        else {
            panic!("not APID states: {:?}", ctl.law_states());
        };
        assert_eq!(Some(gains), ctl.apid_channel(Axis::Z).map(|ch| ch.gains()));
        // A persisting altitude error of 0.5 m (e = r − q = −0.5 in NED) drives s·e > 0, so
        // k̂p rises from its initial value; s carries e's sign.
        assert!(gains.kp > g0.kp, "kp {} from {}", gains.kp, g0.kp);
        assert!(s < -0.4, "s {s}");
        assert_eq!(
            r_hat,
            ctl.apid_channel(Axis::Z).map_or(f64::NAN, |ch| ch.r_hat())
        );
    }

    #[test]
    fn smc_law_states_are_the_sta_integral_or_nothing() {
        let sta = fly(ControllerKind::Sta).law_states();
        let LawState::Sta { v } = sta[Axis::Z as usize] else {
            panic!("{sta:?}");
        };
        // s < 0 for the whole second: v ramps down at k2 per second.
        let k2 = config().controller_config.sta.z.k2;
        assert!(k2 > 0.0 && (v + k2 * 1.0).abs() < 1e-9, "v {v}, k2 {k2}");
        assert!(
            fly(ControllerKind::Tanh)
                .law_states()
                .iter()
                .all(|s| *s == LawState::Tanh)
        );
    }
}
