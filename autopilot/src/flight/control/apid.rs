//! The SMC-based adaptive PID of §3 (APID), one channel.
//!
//! Per step, with e = r − q (Eq. 13) and the integral E of e:
//! ```text
//! s     = ė + k1·e + k2·E                                   (Eq. 18)
//! u     = k̂p·e + k̂i·E + k̂d·ė + u_fzc,  u_fzc = r̂·σ(s)       (Eqs. 27, 28, 38)
//! k̂p   += βp·sgn(g)·s·e·dt,  k̂i += βi·sgn(g)·s·E·dt,  k̂d += βd·sgn(g)·s·ė·dt   (Eq. 31)
//! r̂    += ηr·s·σ(s)·dt                                      (Eq. 51)
//! ```
//! States are integrated by forward Euler at the control period; the gains are updated
//! after u is computed, so u uses the previous step's gains (`spec/control.md` §3.1).
//! sgn(g) = +1 on every channel of the NED implementation: U1 = (m·g − u_z)/(cφ cθ) makes
//! z̈ grow with u_z, and the other channels' inputs act with positive gain.

use serde::{Deserialize, Serialize};

use super::fuzzy::{Memberships, compensator_output};
use super::{Axis, ChannelInput, PerAxis};

/// Learning rates, sliding constants and compensator settings of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApidChannelParams {
    /// Learning rate βp of k̂p.
    pub beta_p: f64,
    /// Learning rate βi of k̂i.
    pub beta_i: f64,
    /// Learning rate βd of k̂d.
    pub beta_d: f64,
    /// Sliding constant k1 (weight of e in s), 1/s.
    pub k1: f64,
    /// Sliding constant k2 (weight of ∫e in s), 1/s².
    pub k2: f64,
    /// Fuzzy learning rate ηr ("n_fz"), signed as written in the parameter set.
    pub eta_r: f64,
    /// Membership breakpoint φ_f = s_a = −s_b, in the units of s.
    pub phi_f: f64,
    /// sgn(g) of Eq. 31, +1 or −1.
    pub sgn_g: f64,
    /// Override of the initial gain k̂p(0); None = the preset's value for this channel
    /// (in the units of the output mapping's gains).
    #[serde(default)]
    pub kp0: Option<f64>,
    /// Override of the initial gain k̂i(0); None = the preset's value.
    #[serde(default)]
    pub ki0: Option<f64>,
    /// Override of the initial gain k̂d(0); None = the preset's value.
    #[serde(default)]
    pub kd0: Option<f64>,
}

impl ApidChannelParams {
    /// The gains the channel starts from: each override that is set, else `preset`'s value.
    pub fn initial_gains(&self, preset: PidGains) -> PidGains {
        PidGains {
            kp: self.kp0.unwrap_or(preset.kp),
            ki: self.ki0.unwrap_or(preset.ki),
            kd: self.kd0.unwrap_or(preset.kd),
        }
    }
}

/// What to do with a negative ηr (Table 4 prints negative values; Eq. 49 needs ηr > 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EtaSignPolicy {
    /// Use ηr as written. Default.
    Literal,
    /// Use |ηr|.
    AbsValue,
}

/// How channel outputs become U1..U4 (`spec/control.md` §3.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputMapping {
    /// M1 (default): z output in N, attitude outputs are U2, U3 (N) and U4 (N·m) directly.
    M1,
    /// M2: every output is an acceleration; U = output / (Eq. 4's input gain).
    M2,
}

/// Initial gains k̂p(0), k̂i(0), k̂d(0) (not given by the paper, `spec/control.md` §3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialGainPreset {
    /// The Parrot SSPPM default flight-controller gains converted to the mapping's units.
    Parrot,
    /// All gains start at 0.
    Zero,
}

/// The APID section of a parameter set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApidConfig {
    /// Output mapping M1 or M2.
    pub mapping: OutputMapping,
    /// Initial-gain preset.
    pub initial_gains: InitialGainPreset,
    /// Sign policy for ηr.
    pub eta_sign_policy: EtaSignPolicy,
    /// Keep k̂p, k̂i, k̂d ≥ 0 (projection; off in the paper).
    pub gain_projection: bool,
    /// Adaptation bound [E]: a channel whose |k̂| exceeds this many times its scale (the
    /// largest of its Parrot-preset and initial gains), whose |r̂| exceeds this many times
    /// scale·φ_f, or whose state is not finite, goes back to its initial gains, r̂ = 0, and
    /// stops adapting for the rest of the flight (a fixed PID). 0 = no bound (the paper).
    #[serde(default = "default_gain_bound_factor")]
    pub gain_bound_factor: f64,
    /// σ-modification rate σ of the adaptation, 1/s [E]: every adapted quantity also leaks
    /// back towards where it started, k̂̇ = β·sgn(g)·s·e − σ·(k̂ − k̂(0)) and
    /// r̂̇ = ηr·s·σ(s) − σ·r̂ (Ioannou & Kokotović 1983; Ioannou & Sun, *Robust Adaptive
    /// Control*, 1996, §8.4.1 "fixed σ-modification"). Eq. 31's pure gradient integrates
    /// k1·e² > 0 from every bit of noise, so its gains only ever grow in a long flight; the
    /// leak bounds them at β·⟨s·e⟩/σ from the start. 0 = the paper's law (`sitl paper`).
    #[serde(default)]
    pub leakage_1_s: f64,
    /// Per-channel parameters.
    pub channels: PerAxis<ApidChannelParams>,
}

fn default_gain_bound_factor() -> f64 {
    10.0
}

/// The bound of one channel's adaptive state (`ApidConfig::gain_bound_factor`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptationBound {
    /// Largest |k̂p|, |k̂i|, |k̂d|.
    pub max_gain: f64,
    /// Largest |r̂|.
    pub max_r_hat: f64,
}

impl AdaptationBound {
    /// The bound for a channel starting from `initial` gains, with `scale_gains` (the
    /// Parrot preset's) setting the scale too, `factor` times it; None when `factor` ≤ 0.
    pub fn new(factor: f64, initial: PidGains, scale_gains: PidGains, phi_f: f64) -> Option<Self> {
        if !(factor.is_finite() && factor > 0.0) {
            return None;
        }
        let scale = [initial, scale_gains]
            .iter()
            .flat_map(|g| [g.kp, g.ki, g.kd])
            .fold(0.0_f64, |m, k| m.max(k.abs()));
        Some(Self {
            max_gain: factor * scale,
            max_r_hat: factor * scale * phi_f,
        })
    }
}

/// The three PID gains of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PidGains {
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain.
    pub ki: f64,
    /// Derivative gain.
    pub kd: f64,
}

const fn g(kp: f64, ki: f64, kd: f64) -> PidGains {
    PidGains { kp, ki, kd }
}

impl InitialGainPreset {
    /// The preset's gains for `axis` under `mapping` (`spec/control.md` §3.5 tables).
    pub fn gains(self, axis: Axis, mapping: OutputMapping) -> PidGains {
        match self {
            Self::Zero => PidGains::default(),
            Self::Parrot => match (mapping, axis) {
                (_, Axis::X | Axis::Y) => g(2.354, 0.0, 0.981),
                (OutputMapping::M1, Axis::Z) => g(0.8, 0.0, 0.3),
                (OutputMapping::M1, Axis::Roll) => g(0.16026, 0.16026, 0.04487),
                (OutputMapping::M1, Axis::Pitch) => g(0.20833, 0.16026, 0.03205),
                (OutputMapping::M1, Axis::Yaw) => g(0.004, 0.0, 0.0012),
                (OutputMapping::M2, Axis::Z) => g(12.70, 0.0, 4.762),
                (OutputMapping::M2, Axis::Roll) => g(171.6, 171.6, 48.04),
                (OutputMapping::M2, Axis::Pitch) => g(181.3, 139.5, 27.90),
                (OutputMapping::M2, Axis::Yaw) => g(40.0, 0.0, 12.0),
            },
        }
    }
}

/// One APID channel with its adaptive state.
#[derive(Debug, Clone)]
pub struct ApidChannel {
    params: ApidChannelParams,
    eta_r: f64,
    projection: bool,
    gains: PidGains,
    r_hat: f64,
    integral: f64,
    last_s: f64,
    initial: PidGains,
    bound: Option<AdaptationBound>,
    leakage_1_s: f64,
    /// Adaptation paused (the gains held as they are) while the flight stack says so.
    frozen: bool,
    /// Adaptation stopped at the bound (for the rest of the flight).
    stopped: bool,
    /// Stopped and not yet reported.
    unreported: bool,
}

impl ApidChannel {
    /// A channel starting from `initial` gains (the preset's), replaced by the per-channel
    /// overrides `params.kp0`, `ki0`, `kd0` where they are set, and r̂ = 0.
    pub fn new(
        params: ApidChannelParams,
        initial: PidGains,
        eta_policy: EtaSignPolicy,
        projection: bool,
    ) -> Self {
        let eta_r = match eta_policy {
            EtaSignPolicy::Literal => params.eta_r,
            EtaSignPolicy::AbsValue => params.eta_r.abs(),
        };
        Self {
            params,
            eta_r,
            projection,
            gains: params.initial_gains(initial),
            r_hat: 0.0,
            integral: 0.0,
            last_s: 0.0,
            initial: params.initial_gains(initial),
            bound: None,
            leakage_1_s: 0.0,
            frozen: false,
            stopped: false,
            unreported: false,
        }
    }

    /// The same channel with its adaptation bounded by `bound`.
    pub fn with_bound(mut self, bound: Option<AdaptationBound>) -> Self {
        self.bound = bound;
        self
    }

    /// The same channel with the σ-modification of [`ApidConfig::leakage_1_s`] (1/s; a
    /// non-finite or negative rate is no leak).
    pub fn with_leakage(mut self, leakage_1_s: f64) -> Self {
        self.leakage_1_s = if leakage_1_s.is_finite() {
            leakage_1_s.max(0.0)
        } else {
            0.0
        };
        self
    }

    /// Hold the gains and r̂ where they are (true) or adapt again (false); the PID and its
    /// integral run on either way.
    pub fn set_frozen(&mut self, frozen: bool) {
        self.frozen = frozen;
    }

    /// True once the adaptation reached its bound and stopped.
    pub fn adaptation_stopped(&self) -> bool {
        self.stopped
    }

    /// True the first time it is asked after the adaptation stopped.
    pub fn take_stopped_report(&mut self) -> bool {
        std::mem::take(&mut self.unreported)
    }

    /// Current adapted gains.
    pub fn gains(&self) -> PidGains {
        self.gains
    }

    /// Current compensator height r̂.
    pub fn r_hat(&self) -> f64 {
        self.r_hat
    }

    /// The sliding variable of the last update.
    pub fn sliding_variable(&self) -> f64 {
        self.last_s
    }

    /// One control step: returns the channel output u (Eq. 27) and adapts the gains.
    pub fn update(&mut self, input: ChannelInput, dt_s: f64) -> f64 {
        let p = &self.params;
        let (e, e_dot) = (input.e, input.e_dot);
        self.integral += e * dt_s;
        let big_e = self.integral;
        let s = e_dot + p.k1 * e + p.k2 * big_e;
        self.last_s = s;
        let m = Memberships::of(s, p.phi_f);
        let u_fzc = compensator_output(self.r_hat, &m);
        let gains = self.gains;
        let u = gains.kp * e + gains.ki * big_e + gains.kd * e_dot + u_fzc;

        if self.stopped || self.frozen {
            return u;
        }
        let k = p.sgn_g * s * dt_s;
        self.gains.kp += p.beta_p * k * e;
        self.gains.ki += p.beta_i * k * big_e;
        self.gains.kd += p.beta_d * k * e_dot;
        if self.projection {
            self.gains.kp = self.gains.kp.max(0.0);
            self.gains.ki = self.gains.ki.max(0.0);
            self.gains.kd = self.gains.kd.max(0.0);
        }
        self.r_hat += self.eta_r * s * m.sigma() * dt_s;
        if self.leakage_1_s > 0.0 {
            // σ-modification, after the gradient step (a leak of σ·dt per step).
            let leak = (self.leakage_1_s * dt_s).min(1.0);
            let g0 = self.initial;
            self.gains.kp -= leak * (self.gains.kp - g0.kp);
            self.gains.ki -= leak * (self.gains.ki - g0.ki);
            self.gains.kd -= leak * (self.gains.kd - g0.kd);
            self.r_hat -= leak * self.r_hat;
        }
        self.contain();
        u
    }

    /// Adaptation protection: outside the bound (or not finite), back to the initial gains
    /// and a fixed PID.
    fn contain(&mut self) {
        let g = self.gains;
        let finite =
            g.kp.is_finite() && g.ki.is_finite() && g.kd.is_finite() && self.r_hat.is_finite();
        let within = self.bound.is_none_or(|b| {
            g.kp.abs() <= b.max_gain
                && g.ki.abs() <= b.max_gain
                && g.kd.abs() <= b.max_gain
                && self.r_hat.abs() <= b.max_r_hat
        });
        if finite && within {
            return;
        }
        self.gains = self.initial;
        self.r_hat = 0.0;
        self.stopped = true;
        self.unreported = true;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ApidChannelParams {
        ApidChannelParams {
            beta_p: 1.0,
            beta_i: 0.5,
            beta_d: 1.0,
            k1: 1.0,
            k2: 0.1,
            eta_r: 0.1,
            phi_f: 1.0,
            sgn_g: 1.0,
            kp0: None,
            ki0: None,
            kd0: None,
        }
    }

    fn input(e: f64, e_dot: f64) -> ChannelInput {
        ChannelInput {
            e,
            e_dot,
            r_ddot: 0.0,
        }
    }

    #[test]
    fn gains_grow_while_a_positive_error_persists() {
        let mut c = ApidChannel::new(params(), PidGains::default(), EtaSignPolicy::Literal, false);
        for _ in 0..200 {
            c.update(input(0.2, 0.0), 0.005);
        }
        let g = c.gains();
        assert!(g.kp > 0.0 && g.ki > 0.0, "gains {g:?}");
        assert!(c.r_hat() > 0.0);
    }

    #[test]
    fn gains_grow_while_a_negative_error_persists_too() {
        // s·e > 0 for a persisting error of either sign, so k̂p rises in both cases.
        let mut c = ApidChannel::new(params(), PidGains::default(), EtaSignPolicy::Literal, false);
        for _ in 0..200 {
            c.update(input(-0.2, 0.0), 0.005);
        }
        assert!(c.gains().kp > 0.0 && c.gains().ki > 0.0);
        assert!(c.r_hat() > 0.0);
    }

    #[test]
    fn derivative_gain_grows_with_a_persisting_error_rate() {
        let mut c = ApidChannel::new(params(), PidGains::default(), EtaSignPolicy::Literal, false);
        for _ in 0..100 {
            c.update(input(0.0, 0.3), 0.005);
        }
        assert!(c.gains().kd > 0.0);
    }

    #[test]
    fn negative_sgn_g_reverses_every_adaptation() {
        let mut p = params();
        p.sgn_g = -1.0;
        let mut c = ApidChannel::new(p, PidGains::default(), EtaSignPolicy::Literal, false);
        for _ in 0..100 {
            c.update(input(0.2, 0.1), 0.005);
        }
        assert!(c.gains().kp < 0.0 && c.gains().kd < 0.0 && c.gains().ki < 0.0);
    }

    #[test]
    fn first_output_uses_the_initial_gains_and_one_step_of_adaptation_is_exact() {
        let init = g(2.0, 0.5, 0.25);
        let mut c = ApidChannel::new(params(), init, EtaSignPolicy::Literal, false);
        let dt = 0.01;
        let u = c.update(input(0.4, -0.2), dt);
        let big_e = 0.4 * dt;
        let s = -0.2 + 1.0 * 0.4 + 0.1 * big_e;
        assert!((u - (2.0 * 0.4 + 0.5 * big_e + 0.25 * -0.2)).abs() < 1e-15);
        assert!((c.gains().kp - (2.0 + s * 0.4 * dt)).abs() < 1e-15);
        assert!((c.gains().ki - (0.5 + 0.5 * s * big_e * dt)).abs() < 1e-15);
        assert!((c.gains().kd - (0.25 + s * -0.2 * dt)).abs() < 1e-15);
        assert!((c.r_hat() - 0.1 * s * s.min(1.0) * dt).abs() < 1e-15);
    }

    #[test]
    fn a_runaway_adaptation_stops_at_its_bound_and_restores_the_initial_gains() {
        let p = ApidChannelParams {
            beta_p: 1e6,
            ..params()
        };
        let init = g(2.0, 0.5, 0.75);
        let bound = AdaptationBound::new(10.0, init, init, p.phi_f);
        assert_eq!(bound.map(|b| b.max_gain), Some(20.0));
        let mut c = ApidChannel::new(p, init, EtaSignPolicy::Literal, false).with_bound(bound);
        let input = input(1.0, 0.0);
        c.update(input, 0.005);
        assert!(c.adaptation_stopped());
        assert!(c.take_stopped_report());
        assert!(!c.take_stopped_report(), "reported once");
        assert_eq!(c.gains(), init);
        assert_eq!(c.r_hat(), 0.0);
        for _ in 0..100 {
            c.update(input, 0.005);
        }
        assert_eq!(c.gains(), init, "no more adaptation");
        // Without a bound the same law runs away (only non-finite values are contained).
        let mut free = ApidChannel::new(p, init, EtaSignPolicy::Literal, false);
        free.update(input, 0.005);
        assert!(free.gains().kp > 1000.0);
        assert!(!free.adaptation_stopped());
        assert_eq!(AdaptationBound::new(0.0, init, init, 1.0), None);
    }

    #[test]
    fn sigma_modification_holds_the_gains_where_persistent_error_balances_the_leak() {
        // A persisting error: the paper's gradient grows k̂p without end (β·s·e = 0.04/s);
        // with a leak σ = 0.1/s it settles at k̂p(0) + β·s·e/σ = 2 + 0.4.
        let init = g(2.0, 0.5, 0.75);
        let mut p = params();
        p.beta_i = 0.0;
        p.k2 = 0.0;
        p.eta_r = 0.0;
        let mut free = ApidChannel::new(p, init, EtaSignPolicy::Literal, false);
        let mut leaky = ApidChannel::new(p, init, EtaSignPolicy::Literal, false).with_leakage(0.1);
        for _ in 0..40_000 {
            free.update(input(0.2, 0.0), 0.005);
            leaky.update(input(0.2, 0.0), 0.005);
        }
        assert!(
            (free.gains().kp - (2.0 + 0.04 * 200.0)).abs() < 1e-6,
            "{:?}",
            free.gains()
        );
        assert!((leaky.gains().kp - 2.4).abs() < 1e-3, "{:?}", leaky.gains());
        assert_eq!(
            leaky.gains().ki,
            0.5,
            "no error integral: k̂i stays at its start"
        );
        // Without an error, every gain returns to where it started, r̂ to 0.
        let mut back = leaky.clone();
        back.r_hat = 0.3;
        for _ in 0..40_000 {
            back.update(input(0.0, 0.0), 0.005);
        }
        assert!((back.gains().kp - 2.0).abs() < 1e-4 && back.r_hat().abs() < 1e-4);
        // σ = 0 is the paper's law to the bit.
        let mut zero = ApidChannel::new(p, init, EtaSignPolicy::Literal, false).with_leakage(0.0);
        let mut paper = ApidChannel::new(p, init, EtaSignPolicy::Literal, false);
        for k in 0..1000 {
            let i = input(0.3 * (f64::from(k) * 0.01).sin(), 0.1);
            assert_eq!(
                zero.update(i, 0.005).to_bits(),
                paper.update(i, 0.005).to_bits()
            );
        }
        assert_eq!(
            ApidChannel::new(p, init, EtaSignPolicy::Literal, false)
                .with_leakage(f64::NAN)
                .leakage_1_s,
            0.0
        );
    }

    #[test]
    fn a_frozen_channel_holds_its_gains_and_adapts_again_when_released() {
        let mut c = ApidChannel::new(params(), g(2.0, 0.5, 0.75), EtaSignPolicy::Literal, false);
        c.update(input(0.2, 0.1), 0.005);
        let (gains, r_hat) = (c.gains(), c.r_hat());
        c.set_frozen(true);
        for _ in 0..100 {
            c.update(input(0.2, 0.1), 0.005);
        }
        assert_eq!((c.gains(), c.r_hat()), (gains, r_hat));
        assert!(!c.adaptation_stopped());
        c.set_frozen(false);
        c.update(input(0.2, 0.1), 0.005);
        assert!(c.gains().kp > gains.kp);
    }

    #[test]
    fn literal_negative_eta_drives_r_hat_negative_and_abs_policy_keeps_it_positive() {
        let mut p = params();
        p.eta_r = -0.15;
        let mut lit = ApidChannel::new(p, PidGains::default(), EtaSignPolicy::Literal, false);
        let mut abs = ApidChannel::new(p, PidGains::default(), EtaSignPolicy::AbsValue, false);
        for _ in 0..50 {
            lit.update(input(0.3, 0.0), 0.005);
            abs.update(input(0.3, 0.0), 0.005);
        }
        assert!(lit.r_hat() < 0.0 && abs.r_hat() > 0.0);
    }

    #[test]
    fn projection_keeps_gains_non_negative() {
        let mut p = params();
        p.sgn_g = -1.0;
        let mut c = ApidChannel::new(p, g(0.01, 0.01, 0.01), EtaSignPolicy::Literal, true);
        for _ in 0..100 {
            c.update(input(0.5, 0.5), 0.005);
        }
        let gains = c.gains();
        assert!(gains.kp >= 0.0 && gains.ki >= 0.0 && gains.kd >= 0.0);
    }

    #[test]
    fn set_overrides_replace_only_their_own_initial_gain() {
        let mut p = params();
        p.kp0 = Some(3.5);
        p.kd0 = Some(-0.25);
        let c = ApidChannel::new(p, g(2.0, 0.5, 0.75), EtaSignPolicy::Literal, false);
        assert_eq!(c.gains(), g(3.5, 0.5, -0.25));
    }

    #[test]
    fn parrot_preset_matches_the_spec_tables() {
        let p = InitialGainPreset::Parrot;
        assert_eq!(p.gains(Axis::Z, OutputMapping::M1), g(0.8, 0.0, 0.3));
        assert_eq!(p.gains(Axis::Roll, OutputMapping::M2).kp, 171.6);
        assert_eq!(
            InitialGainPreset::Zero.gains(Axis::X, OutputMapping::M1),
            PidGains::default()
        );
    }
}
