//! Wall-clock pacing of the lockstep loop: the only place besides the link timeouts where the
//! simulator reads the wall clock.
//!
//! At speed N the messages of simulated time t go out no earlier than `start + t/N`, a
//! deadline computed from the start (not an accumulation of sleeps), so the pacing error
//! does not drift. `max` sends as fast as the autopilot answers.

use std::str::FromStr;
use std::time::{Duration, Instant};

/// How fast simulated time runs against the wall clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// N simulated seconds per wall second (N > 0; 1 = real time).
    Factor(f64),
    /// No pacing.
    Max,
}

/// Why a `--speed` value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("speed must be `max` or a finite number > 0, got `{0}`")]
pub struct BadSpeed(pub String);

impl FromStr for Speed {
    type Err = BadSpeed;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("max") {
            return Ok(Speed::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(Speed::Factor(x)),
            _ => Err(BadSpeed(s.to_string())),
        }
    }
}

impl std::fmt::Display for Speed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Speed::Factor(x) => write!(f, "{x}x"),
            Speed::Max => write!(f, "max"),
        }
    }
}

/// Wall-clock deadlines for simulated times, from a fixed start.
#[derive(Debug, Clone, Copy)]
pub struct Pacer {
    speed: Speed,
    start: Instant,
}

impl Pacer {
    /// Pace at `speed` from the wall instant `start` (simulated time 0).
    pub fn new(speed: Speed, start: Instant) -> Self {
        Self { speed, start }
    }

    /// Wall time after the start at which simulated time `sim_time_us` (µs) is due, or
    /// `None` at [`Speed::Max`].
    pub fn offset(&self, sim_time_us: u64) -> Option<Duration> {
        match self.speed {
            Speed::Max => None,
            Speed::Factor(n) => Some(Duration::from_secs_f64(sim_time_us as f64 * 1e-6 / n)),
        }
    }

    /// The wall instant at which `sim_time_us` is due (`None` at [`Speed::Max`]).
    pub fn deadline(&self, sim_time_us: u64) -> Option<Instant> {
        self.offset(sim_time_us).map(|d| self.start + d)
    }

    /// Sleep until `sim_time_us` is due (at once if it already is).
    pub fn wait_for(&self, sim_time_us: u64) {
        if let Some(deadline) = self.deadline(sim_time_us) {
            let now = Instant::now();
            if deadline > now {
                std::thread::sleep(deadline - now);
            }
        }
    }

    /// The wall instant of simulated time 0.
    pub fn start(&self) -> Instant {
        self.start
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speed_parses_max_and_positive_factors_only() {
        assert_eq!("max".parse::<Speed>(), Ok(Speed::Max));
        assert_eq!("2.5".parse::<Speed>(), Ok(Speed::Factor(2.5)));
        for bad in ["0", "-1", "nan", "inf", "fast", ""] {
            assert!(bad.parse::<Speed>().is_err(), "{bad}");
        }
    }

    #[test]
    fn deadlines_come_from_the_start_and_scale_with_speed() {
        let p = Pacer::new(Speed::Factor(4.0), Instant::now());
        assert_eq!(p.offset(0), Some(Duration::ZERO));
        assert_eq!(p.offset(1_000_000), Some(Duration::from_millis(250)));
        // 200 000 steps of 5 ms at 1x: exactly 1000 s, no accumulated rounding.
        let one = Pacer::new(Speed::Factor(1.0), Instant::now());
        assert_eq!(one.offset(200_000 * 5000), Some(Duration::from_secs(1000)));
        assert_eq!(Pacer::new(Speed::Max, Instant::now()).offset(5000), None);
    }

    /// A wait never returns before its deadline (how much later depends on the machine's
    /// load, so only the lower bound is a property of the pacer).
    #[test]
    fn one_x_pacing_never_runs_ahead_of_simulated_time() {
        let start = Instant::now();
        let p = Pacer::new(Speed::Factor(1.0), start);
        for k in 1..=20u64 {
            p.wait_for(k * 5000);
            let deadline = p.deadline(k * 5000).expect("paced");
            assert!(Instant::now() >= deadline, "step {k} returned early");
        }
        assert!(start.elapsed() >= Duration::from_millis(100));
    }
}
