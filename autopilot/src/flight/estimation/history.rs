//! A short ring buffer of past posterior states, so that measurements describing the past
//! (a flow sample integrated over the last 40 ms, a GNSS fix 100 ms old) are compared with
//! the estimate of the time they describe.

use nalgebra::{UnitQuaternion, Vector3};

/// Entries kept: 64 steps, 320 ms at 200 Hz.
const LEN: usize = 64;

/// One past posterior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Past {
    /// Estimator time, s.
    pub time_s: f64,
    /// Attitude, FRD → NED.
    pub att: UnitQuaternion<f64>,
    /// Velocity, NED, m/s.
    pub vel_ned_m_s: Vector3<f64>,
    /// Position, NED, m.
    pub pos_ned_m: Vector3<f64>,
}

/// The ring buffer.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct History {
    entries: [Option<Past>; LEN],
    next: usize,
}

impl Default for History {
    fn default() -> Self {
        Self {
            entries: [None; LEN],
            next: 0,
        }
    }
}

impl History {
    /// Store the newest posterior.
    pub fn push(&mut self, past: Past) {
        if let Some(slot) = self.entries.get_mut(self.next) {
            *slot = Some(past);
        }
        self.next = (self.next + 1) % LEN;
    }

    /// Entries from the newest to the oldest.
    pub fn newest_first(&self) -> impl Iterator<Item = &Past> {
        (1..=LEN).filter_map(move |k| {
            let i = (self.next + LEN - k) % LEN;
            self.entries.get(i).and_then(|e| e.as_ref())
        })
    }

    /// The entry closest in time to `time_s` (None when empty).
    pub fn nearest(&self, time_s: f64) -> Option<Past> {
        let mut best: Option<Past> = None;
        for e in self.newest_first() {
            match best {
                Some(b) if (b.time_s - time_s).abs() <= (e.time_s - time_s).abs() => {}
                _ => best = Some(*e),
            }
        }
        best
    }
}
