//! Baseline 2: sliding-mode control with a tanh reaching law (SMC-TanH), the paper's
//! ref. \[26\], one channel (`spec/control.md` §4).
//!
//! ```text
//! s = ė + λ·e
//! v_j = r̈ + λ·ė + η·tanh(s/ϵ) + k·s        ⇒  ṡ = −η tanh(s/ϵ) − k s
//! ```
//! v_j is the desired acceleration; the caller inverts the nominal model.

use serde::{Deserialize, Serialize};

use super::ChannelInput;

/// Gains of one TanH channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TanhChannelParams {
    /// Sliding-surface slope λ, 1/s.
    pub lambda: f64,
    /// Height η of the tanh term, channel acceleration units.
    pub eta: f64,
    /// Proportional reaching gain k, 1/s.
    pub k: f64,
    /// Boundary-layer width ϵ, units of s.
    pub epsilon: f64,
}

/// One TanH channel (stateless).
#[derive(Debug, Clone)]
pub struct TanhChannel {
    params: TanhChannelParams,
}

impl TanhChannel {
    /// A channel with `params`.
    pub fn new(params: TanhChannelParams) -> Self {
        Self { params }
    }

    /// One control step: the desired acceleration v_j.
    pub fn update(&mut self, input: ChannelInput, _dt_s: f64) -> f64 {
        let p = &self.params;
        let s = input.e_dot + p.lambda * input.e;
        input.r_ddot + p.lambda * input.e_dot + p.eta * (s / p.epsilon).tanh() + p.k * s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reaching_term_saturates_at_eta_outside_the_boundary_layer() {
        let p = TanhChannelParams {
            lambda: 1.5,
            eta: 2.0,
            k: 1.0,
            epsilon: 0.01,
        };
        let mut c = TanhChannel::new(p);
        let u = c.update(
            ChannelInput {
                e: 1.0,
                e_dot: 0.0,
                r_ddot: 0.0,
            },
            0.005,
        );
        // s = 1.5: tanh(150) = 1, so v = η + k·s.
        assert!((u - (2.0 + 1.5)).abs() < 1e-12);
        let u_neg = c.update(
            ChannelInput {
                e: -1.0,
                e_dot: 0.0,
                r_ddot: 0.0,
            },
            0.005,
        );
        assert!((u_neg + 3.5).abs() < 1e-12);
    }
}
