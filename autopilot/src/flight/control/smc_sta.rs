//! Baseline 1: sliding-mode control with Levant's super-twisting algorithm (SMC-STA),
//! the paper's ref. \[27\], one channel (`spec/control.md` §4).
//!
//! ```text
//! s = ė + λ·e
//! v_j = r̈ + λ·ė + k1·|s|^½·sgn(s) + v,   v̇ = k2·sgn(s),  v(0) = 0
//! ```
//! v_j is the desired acceleration; the caller inverts the nominal model (equivalent control).
//! With w = −v this is the textbook ṡ = −k1|s|^½ sgn s + w, ẇ = −k2 sgn s.

use serde::{Deserialize, Serialize};

use super::ChannelInput;

/// Gains of one STA channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaChannelParams {
    /// Sliding-surface slope λ, 1/s.
    pub lambda: f64,
    /// Gain of the |s|^½ term.
    pub k1: f64,
    /// Gain of the integral (twisting) term.
    pub k2: f64,
}

/// One STA channel and its integral state v.
#[derive(Debug, Clone)]
pub struct StaChannel {
    params: StaChannelParams,
    v: f64,
}

/// sgn with sgn(0) = 0.
fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl StaChannel {
    /// A channel with v(0) = 0.
    pub fn new(params: StaChannelParams) -> Self {
        Self { params, v: 0.0 }
    }

    /// The integral state v.
    pub fn integral_state(&self) -> f64 {
        self.v
    }

    /// One control step: the desired acceleration v_j; then v advances by k2·sgn(s)·dt.
    pub fn update(&mut self, input: ChannelInput, dt_s: f64) -> f64 {
        let p = &self.params;
        let s = input.e_dot + p.lambda * input.e;
        let reaching = p.k1 * s.abs().sqrt() * sgn(s) + self.v;
        self.v += p.k2 * sgn(s) * dt_s;
        input.r_ddot + p.lambda * input.e_dot + reaching
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: StaChannelParams = StaChannelParams {
        lambda: 1.2,
        k1: 1.0,
        k2: 0.002,
    };

    #[test]
    fn integral_state_ramps_at_k2_while_s_stays_positive() {
        let mut c = StaChannel::new(P);
        for _ in 0..1000 {
            c.update(
                ChannelInput {
                    e: 0.1,
                    e_dot: 0.0,
                    r_ddot: 0.0,
                },
                0.005,
            );
        }
        assert!((c.integral_state() - 0.002 * 5.0).abs() < 1e-12);
    }

    #[test]
    fn integral_state_ramps_down_for_negative_s_and_holds_at_zero_s() {
        let mut c = StaChannel::new(P);
        for _ in 0..200 {
            c.update(
                ChannelInput {
                    e: -0.1,
                    e_dot: 0.0,
                    r_ddot: 0.0,
                },
                0.005,
            );
        }
        let v = c.integral_state();
        assert!((v + 0.002).abs() < 1e-12);
        // s = ė + λe = 0 exactly: the integral holds.
        c.update(
            ChannelInput {
                e: 0.5,
                e_dot: -0.6,
                r_ddot: 0.0,
            },
            0.005,
        );
        assert_eq!(c.integral_state(), v);
    }

    #[test]
    fn output_is_feedforward_plus_lambda_e_dot_plus_root_term() {
        let mut c = StaChannel::new(P);
        let u = c.update(
            ChannelInput {
                e: 0.25,
                e_dot: 0.1,
                r_ddot: 0.3,
            },
            0.005,
        );
        let s: f64 = 0.1 + 1.2 * 0.25;
        assert!((u - (0.3 + 1.2 * 0.1 + s.sqrt())).abs() < 1e-15);
    }
}
