//! The barometer's height scale, calibrated against the sonar in flight.
//!
//! A pressure altitude is a height only in the standard atmosphere: in air of density ρ the
//! pressure falls by ρ·g per metre, and the standard conversion reads ρ/ρ_ISA metres for
//! each one climbed (the simulator's Table 3 air, 1.184 kg/m³ against 1.225, reads 3.4 %
//! short: 34 cm at 10 m). Below the sonar's range the sonar holds the height and the baro
//! offset state absorbs that error; above it the height rides on the baro alone. So, while
//! both are fused in flight, the pairs (height, baro height) are fitted by least squares,
//! `baro = k·height + c`, and the baro is fused as `baro / k` ([`BaroScale::factor`]).
//!
//! The fit is weighed in by the height span it has seen: nothing below 0.5 m of standard
//! deviation (heights within 0..1 m cannot spread more: a flight at 1 m keeps the factor at
//! exactly 1 and flies as before), all of it from 1 m (a climb through the sonar's 4 m
//! gives about 1.15 m). A slope outside
//! [0.8, 1.25] is taken as no fit. PX4 EKF2 does not calibrate this scale; its baro height
//! carries the error. [E]

/// Standard deviation of the fitted heights below which the fit is not used, m.
const MIN_SPAN_M: f64 = 0.5;
/// Standard deviation from which the fit is used whole, m.
const FULL_SPAN_M: f64 = 1.0;
/// Slopes accepted as a scale.
const SLOPE_RANGE: (f64, f64) = (0.8, 1.25);

/// Running sums of the least-squares fit of baro height against height.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaroScale {
    n: f64,
    sum_h: f64,
    sum_b: f64,
    sum_hh: f64,
    sum_hb: f64,
}

impl BaroScale {
    /// Add one pair: `height_m` (sonar-held, m above the floor) and `baro_m` (pressure
    /// altitude minus its reference, m). Non-finite pairs are ignored.
    pub fn add(&mut self, height_m: f64, baro_m: f64) {
        if !(height_m.is_finite() && baro_m.is_finite()) {
            return;
        }
        self.n += 1.0;
        self.sum_h += height_m;
        self.sum_b += baro_m;
        self.sum_hh += height_m * height_m;
        self.sum_hb += height_m * baro_m;
    }

    /// Standard deviation of the heights seen, m.
    pub fn span_m(&self) -> f64 {
        if self.n < 2.0 {
            return 0.0;
        }
        let mean = self.sum_h / self.n;
        (self.sum_hh / self.n - mean * mean).max(0.0).sqrt()
    }

    /// The fitted slope k (baro metres per metre), if the span allows a fit.
    pub fn slope(&self) -> Option<f64> {
        if self.span_m() < MIN_SPAN_M {
            return None;
        }
        let mean_h = self.sum_h / self.n;
        let mean_b = self.sum_b / self.n;
        let var = self.sum_hh / self.n - mean_h * mean_h;
        let cov = self.sum_hb / self.n - mean_h * mean_b;
        let k = cov / var;
        (k.is_finite() && (SLOPE_RANGE.0..=SLOPE_RANGE.1).contains(&k)).then_some(k)
    }

    /// What the baro height is multiplied by before it is fused: 1/k weighed in by the span
    /// (exactly 1 without a fit).
    pub fn factor(&self) -> f64 {
        let Some(k) = self.slope() else { return 1.0 };
        let w = ((self.span_m() - MIN_SPAN_M) / (FULL_SPAN_M - MIN_SPAN_M)).clamp(0.0, 1.0);
        1.0 + w * (1.0 / k - 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_climb_through_four_metres_recovers_the_air_density_ratio() {
        let k = 1.184 / 1.225;
        let mut s = BaroScale::default();
        for i in 0..800 {
            let h = 4.0 * f64::from(i) / 800.0;
            // 0.086 m of noise, as the simulator's 1 Pa, from a fixed sequence.
            let noise = 0.086 * ((f64::from(i) * 12.9898).sin() * 43758.5453).fract();
            s.add(h, k * h + 0.2 + noise);
        }
        assert!((s.slope().unwrap() - k).abs() < 0.005, "{:?}", s.slope());
        assert!((s.factor() - 1.0 / k).abs() < 0.005);
    }

    #[test]
    fn a_hover_at_one_metre_leaves_the_baro_exactly_as_it_is() {
        let mut s = BaroScale::default();
        for i in 0..100 {
            s.add(f64::from(i) / 100.0, 0.9 * f64::from(i) / 100.0);
        }
        for _ in 0..1000 {
            s.add(1.0, 0.9);
        }
        assert!(s.span_m() < MIN_SPAN_M);
        assert_eq!(s.factor(), 1.0);
    }

    #[test]
    fn an_implausible_slope_or_bad_input_is_no_fit() {
        let mut s = BaroScale::default();
        for i in 0..400 {
            let h = f64::from(i) / 100.0;
            s.add(h, 2.0 * h);
            s.add(f64::NAN, 1.0);
        }
        assert_eq!(s.slope(), None);
        assert_eq!(s.factor(), 1.0);
        assert_eq!(BaroScale::default().factor(), 1.0);
    }
}
