//! When to spin for the peer's next message (([`crate::SpinReader`])): only
//! while spinning pays, i.e. while the peer answers within the spin budget.
//!
//! Spinning saves the wake-up of a sleeping thread (more than a whole step on a small VM)
//! when the peer answers at once (`--speed max`). When the peer is paced (the simulator at
//! `--speed 1` sleeps about 5 ms between steps), every spin runs its whole budget for
//! nothing: 100 µs × 200 steps a second is 2 % of a core per vehicle. [`SpinGate`] stops
//! spinning after a wait longer than the budget and then tries again after 1, 2, 4, … up
//! to [`MAX_SKIP`] steps without spinning (a probe), so a paced link costs one spin in
//! [`MAX_SKIP`] steps, and a link that answers fast again spins again from the next probe.
//! Spinning decides only when a message is read, never what it says: the flight is the
//! same with or without it.

use std::time::Duration;

/// The most steps skipped between two probes.
pub const MAX_SKIP: u32 = 64;

/// Whether to spin before the next read, from how long the last spun waits took.
#[derive(Debug, Clone)]
pub struct SpinGate {
    budget: Duration,
    /// Steps still to skip before the next probe.
    skip: u32,
    /// The skip after the next miss (doubles up to [`MAX_SKIP`]).
    backoff: u32,
    /// The current wait was spun (only those tell whether spinning pays).
    spinning: bool,
}

impl SpinGate {
    /// A gate for spins of `budget` (zero: never spin).
    pub fn new(budget: Duration) -> Self {
        Self {
            budget,
            skip: 0,
            backoff: 1,
            spinning: false,
        }
    }

    /// How long to spin for the next message now: the budget, or zero while skipping.
    pub fn spin_now(&mut self) -> Duration {
        if self.budget.is_zero() {
            return Duration::ZERO;
        }
        if self.skip > 0 {
            self.skip -= 1;
            self.spinning = false;
            return Duration::ZERO;
        }
        self.spinning = true;
        self.budget
    }

    /// The next message came `waited` after the spin began (or after the send when not
    /// spinning; those waits include the wake-up and are not counted).
    pub fn waited(&mut self, waited: Duration) {
        if !self.spinning {
            return;
        }
        if waited <= self.budget {
            self.backoff = 1;
            self.skip = 0;
        } else {
            self.skip = self.backoff;
            self.backoff = (self.backoff * 2).min(MAX_SKIP);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BUDGET: Duration = Duration::from_micros(100);

    /// The spins of `steps` steps whose waits all take `wait`.
    fn spins(gate: &mut SpinGate, steps: u32, wait: Duration) -> u32 {
        let mut n = 0;
        for _ in 0..steps {
            if !gate.spin_now().is_zero() {
                n += 1;
            }
            gate.waited(wait);
        }
        n
    }

    #[test]
    fn a_peer_that_answers_within_the_budget_is_always_spun_for() {
        let mut g = SpinGate::new(BUDGET);
        assert_eq!(spins(&mut g, 1000, Duration::from_micros(20)), 1000);
    }

    #[test]
    fn a_paced_peer_is_spun_for_once_in_max_skip_steps_after_the_backoff() {
        let mut g = SpinGate::new(BUDGET);
        // 1 + 2 + 4 + … + 64 skipped around the first 7 probes, then one probe per 65 steps.
        let n = spins(&mut g, 2000, Duration::from_millis(5));
        let steady = (2000 - 127 - 7) / (MAX_SKIP + 1);
        assert!(n >= 7 + steady && n <= 8 + steady, "{n} spins");
        assert!(n < 40, "{n} spins");
    }

    #[test]
    fn spinning_resumes_at_the_first_probe_that_is_answered_in_time() {
        let mut g = SpinGate::new(BUDGET);
        spins(&mut g, 500, Duration::from_millis(5));
        // Fast again: at most MAX_SKIP steps unspun, then every step spun.
        let n = spins(&mut g, 200, Duration::from_micros(20));
        assert!(n >= 200 - MAX_SKIP, "{n} spins");
        assert_eq!(spins(&mut g, 100, Duration::from_micros(20)), 100);
    }

    #[test]
    fn one_late_answer_costs_one_unspun_step() {
        let mut g = SpinGate::new(BUDGET);
        spins(&mut g, 10, Duration::from_micros(20));
        assert_eq!(spins(&mut g, 1, Duration::from_millis(1)), 1);
        assert!(g.spin_now().is_zero());
        g.waited(Duration::from_millis(1)); // not spun: not counted
        assert_eq!(g.spin_now(), BUDGET);
    }

    #[test]
    fn a_zero_budget_never_spins() {
        let mut g = SpinGate::new(Duration::ZERO);
        assert_eq!(spins(&mut g, 10, Duration::from_micros(1)), 0);
    }
}
