//! Performance indices of a run: ISE and IAE per axis (the paper's Table 2 and Table 5),
//! chatter as the total variation of each input, and the RMS position error over a window.

use serde::{Deserialize, Serialize};

/// One value per tracked axis: x, y, z (NED, m) and roll, pitch, yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AxisValues {
    /// North position.
    pub x: f64,
    /// East position.
    pub y: f64,
    /// Down position.
    pub z: f64,
    /// Roll.
    pub roll: f64,
    /// Pitch.
    pub pitch: f64,
    /// Yaw.
    pub yaw: f64,
}

impl AxisValues {
    /// From an array in the order x, y, z, roll, pitch, yaw.
    pub fn from_array(a: [f64; 6]) -> Self {
        Self {
            x: a[0],
            y: a[1],
            z: a[2],
            roll: a[3],
            pitch: a[4],
            yaw: a[5],
        }
    }

    /// As an array in the order x, y, z, roll, pitch, yaw.
    pub fn to_array(self) -> [f64; 6] {
        [self.x, self.y, self.z, self.roll, self.pitch, self.yaw]
    }
}

/// Total variation of U1..U4, Σ|U(k) − U(k−1)| (N, N, N, N·m).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Chatter {
    /// Of U1, N.
    pub u1: f64,
    /// Of U2, N.
    pub u2: f64,
    /// Of U3, N.
    pub u3: f64,
    /// Of U4, N·m.
    pub u4: f64,
}

/// The indices of one run.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RunMetrics {
    /// ∫ e² dt per axis.
    pub ise: AxisValues,
    /// ∫ |e| dt per axis.
    pub iae: AxisValues,
    /// Total variation of each input.
    pub chatter: Chatter,
    /// RMS of the 3-D position error over [window start, end], m.
    pub rms_position_error_m: f64,
}

/// Accumulates [`RunMetrics`] one control step at a time (rectangle rule at the control
/// period, errors sampled at the start of each step).
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    window_start_s: f64,
    ise: [f64; 6],
    iae: [f64; 6],
    tv: [f64; 4],
    last_u: Option<[f64; 4]>,
    window_sq_sum: f64,
    window_count: u64,
}

impl MetricsAccumulator {
    /// An empty accumulator whose RMS window starts at `window_start_s`.
    pub fn new(window_start_s: f64) -> Self {
        Self {
            window_start_s,
            ise: [0.0; 6],
            iae: [0.0; 6],
            tv: [0.0; 4],
            last_u: None,
            window_sq_sum: 0.0,
            window_count: 0,
        }
    }

    /// Add one step at `t_s` lasting `dt_s`: errors e = r − q in the order x, y, z, roll,
    /// pitch, yaw, and the inputs applied.
    pub fn add(&mut self, t_s: f64, dt_s: f64, errors: [f64; 6], u: [f64; 4]) {
        for (i, e) in errors.iter().enumerate() {
            self.ise[i] += e * e * dt_s;
            self.iae[i] += e.abs() * dt_s;
        }
        if let Some(prev) = self.last_u {
            for i in 0..4 {
                self.tv[i] += (u[i] - prev[i]).abs();
            }
        }
        self.last_u = Some(u);
        if t_s >= self.window_start_s - 1e-9 {
            self.window_sq_sum +=
                errors[0] * errors[0] + errors[1] * errors[1] + errors[2] * errors[2];
            self.window_count += 1;
        }
    }

    /// The indices so far.
    pub fn finish(&self) -> RunMetrics {
        let rms = if self.window_count > 0 {
            (self.window_sq_sum / self.window_count as f64).sqrt()
        } else {
            f64::NAN
        };
        RunMetrics {
            ise: AxisValues::from_array(self.ise),
            iae: AxisValues::from_array(self.iae),
            chatter: Chatter {
                u1: self.tv[0],
                u2: self.tv[1],
                u3: self.tv[2],
                u4: self.tv[3],
            },
            rms_position_error_m: rms,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_error_integrates_to_error_times_duration() {
        let mut m = MetricsAccumulator::new(5.0);
        for k in 0..1000 {
            m.add(
                k as f64 * 0.01,
                0.01,
                [0.1, -0.2, 0.0, 0.0, 0.0, 0.5],
                [1.0; 4],
            );
        }
        let r = m.finish();
        assert!((r.ise.x - 0.01 * 10.0).abs() < 1e-12);
        assert!((r.iae.y - 0.2 * 10.0).abs() < 1e-12);
        assert!((r.ise.yaw - 0.25 * 10.0).abs() < 1e-12);
        assert_eq!(r.chatter.u1, 0.0);
        assert!((r.rms_position_error_m - (0.05f64).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn chatter_is_the_total_variation_of_each_input() {
        let mut m = MetricsAccumulator::new(0.0);
        for (k, u) in [
            [0.0, 1.0, 0.0, 0.0],
            [1.0, -1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0, 2.0],
        ]
        .iter()
        .enumerate()
        {
            m.add(k as f64, 1.0, [0.0; 6], *u);
        }
        let c = m.finish().chatter;
        assert_eq!((c.u1, c.u2, c.u3, c.u4), (1.5, 4.0, 0.0, 2.0));
    }
}
