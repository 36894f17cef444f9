//! The fuzzy compensator of §3.2 (Eqs. 32–39).
//!
//! Three rules on the sliding variable s — P → r̂, Z → 0, N → −r̂ — with triangular input
//! memberships, singleton outputs and centre-of-gravity defuzzification (Eq. 33). With the
//! breakpoints s_a = −s_b = φ_f (an engineering choice, `spec/control.md` §3.2):
//!
//! ```text
//! w1 = clamp(s/φ_f, 0, 1),  w3 = clamp(−s/φ_f, 0, 1),  w2 = 1 − w1 − w3
//! u_fzc = r̂·(w1 − w3)                                    (Eq. 38)
//! ```
//! so the compensator is an adaptive boundary-layer saturation and s·(w1 − w3) ≥ 0 (Eq. 39).

/// Which of the paper's four cases (Eqs. 34–37) an input falls in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FuzzyCase {
    /// s > s_a: only rule 1 fires (w1 = 1).
    PositiveSaturated,
    /// 0 < s ≤ s_a: rules 1 and 2 blend.
    PositiveBlend,
    /// s_b < s ≤ 0: rules 2 and 3 blend.
    NegativeBlend,
    /// s ≤ s_b: only rule 3 fires (w3 = 1).
    NegativeSaturated,
}

/// Firing strengths of the three rules; they sum to 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Memberships {
    /// Rule 1, s is Positive.
    pub w1: f64,
    /// Rule 2, s is Zero.
    pub w2: f64,
    /// Rule 3, s is Negative.
    pub w3: f64,
}

impl Memberships {
    /// Memberships of `s` with breakpoints ±`phi_f` (`phi_f` > 0, in the units of s).
    /// A non-finite `s` fires nothing but Zero.
    pub fn of(s: f64, phi_f: f64) -> Self {
        if !s.is_finite() || phi_f.is_nan() || phi_f <= 0.0 {
            return Self {
                w1: 0.0,
                w2: 1.0,
                w3: 0.0,
            };
        }
        let w1 = (s / phi_f).clamp(0.0, 1.0);
        let w3 = (-s / phi_f).clamp(0.0, 1.0);
        Self {
            w1,
            w2: 1.0 - w1 - w3,
            w3,
        }
    }

    /// σ(s) = w1 − w3 ∈ [−1, 1].
    pub fn sigma(&self) -> f64 {
        self.w1 - self.w3
    }

    /// The case of Eqs. 34–37 these memberships belong to.
    pub fn case(&self) -> FuzzyCase {
        if self.w1 >= 1.0 {
            FuzzyCase::PositiveSaturated
        } else if self.w1 > 0.0 {
            FuzzyCase::PositiveBlend
        } else if self.w3 >= 1.0 {
            FuzzyCase::NegativeSaturated
        } else {
            FuzzyCase::NegativeBlend
        }
    }
}

/// Centre-of-gravity output with singletons r1 = r̂, r2 = 0, r3 = −r̂ (Eq. 33).
pub fn compensator_output(r_hat: f64, m: &Memberships) -> f64 {
    let num = r_hat * m.w1 + 0.0 * m.w2 - r_hat * m.w3;
    let den = m.w1 + m.w2 + m.w3;
    num / den
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn case_1_large_positive_s_fires_only_rule_1() {
        let m = Memberships::of(2.5, 1.0);
        assert_eq!(m.case(), FuzzyCase::PositiveSaturated);
        assert_eq!((m.w1, m.w2, m.w3), (1.0, 0.0, 0.0));
        assert_eq!(compensator_output(0.3, &m), 0.3);
    }

    #[test]
    fn case_2_small_positive_s_blends_rules_1_and_2() {
        let m = Memberships::of(0.25, 1.0);
        assert_eq!(m.case(), FuzzyCase::PositiveBlend);
        assert!((m.w1 - 0.25).abs() < 1e-15 && (m.w2 - 0.75).abs() < 1e-15 && m.w3 == 0.0);
        assert!((compensator_output(0.4, &m) - 0.1).abs() < 1e-15);
    }

    #[test]
    fn case_3_small_negative_s_blends_rules_2_and_3() {
        let m = Memberships::of(-0.5, 2.0);
        assert_eq!(m.case(), FuzzyCase::NegativeBlend);
        assert!(m.w1 == 0.0 && (m.w2 - 0.75).abs() < 1e-15 && (m.w3 - 0.25).abs() < 1e-15);
        assert!((compensator_output(0.4, &m) + 0.1).abs() < 1e-15);
    }

    #[test]
    fn case_4_large_negative_s_fires_only_rule_3() {
        let m = Memberships::of(-7.0, 1.0);
        assert_eq!(m.case(), FuzzyCase::NegativeSaturated);
        assert_eq!((m.w1, m.w2, m.w3), (0.0, 0.0, 1.0));
        assert_eq!(compensator_output(0.3, &m), -0.3);
    }

    #[test]
    fn zero_s_fires_only_rule_2_and_outputs_nothing() {
        let m = Memberships::of(0.0, 1.0);
        assert_eq!((m.w1, m.w2, m.w3), (0.0, 1.0, 0.0));
        assert_eq!(compensator_output(5.0, &m), 0.0);
    }

    #[test]
    fn memberships_sum_to_one_and_s_times_sigma_is_never_negative() {
        for k in -300..=300 {
            let s = k as f64 * 0.01;
            let m = Memberships::of(s, 0.7);
            assert!((m.w1 + m.w2 + m.w3 - 1.0).abs() < 1e-15);
            assert!(s * m.sigma() >= 0.0, "Eq. 39 fails at s = {s}");
            assert!((0.0..=1.0).contains(&m.w1) && (0.0..=1.0).contains(&m.w3));
        }
    }
}
