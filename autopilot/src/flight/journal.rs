//! What happened besides the steps, for the flight log: the texts said to the operator,
//! commands received and answered, parameter changes, stick inputs and mission items
//! reached. The links write it (they hold the stack while they serve a datagram); the
//! flight log takes it after each step. Bounded: with nobody taking it, the oldest records
//! go and are counted.

use std::collections::VecDeque;

/// Records kept at most; the oldest go first.
const CAPACITY: usize = 1024;

/// One record.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// A STATUSTEXT sent.
    Text {
        /// Its MAV_SEVERITY, 0 (emergency) .. 7 (debug).
        level: u8,
        /// Its text.
        text: String,
    },
    /// A command received (COMMAND_LONG or COMMAND_INT).
    Command {
        /// MAV_CMD id.
        command: u16,
        /// param1..param7 (COMMAND_INT's x, y as sent).
        params: [f64; 7],
        /// Addressed to (system, component).
        target: (u8, u8),
        /// From (system, component).
        source: (u8, u8),
    },
    /// A command answered.
    Ack {
        /// MAV_CMD id.
        command: u16,
        /// MAV_RESULT.
        result: u8,
        /// The sender answered (system, component).
        target: (u8, u8),
    },
    /// A parameter accepted, with the value now stored.
    Param {
        /// Its name.
        name: &'static str,
        /// Its value (exact for both parameter types).
        value: f64,
        /// True for an INT32 parameter.
        integer: bool,
    },
    /// Sticks from MANUAL_CONTROL, −1..1 (throttle too, 0 the centre).
    Sticks {
        /// Right +.
        roll: f64,
        /// Forward +.
        pitch: f64,
        /// Nose right +.
        yaw: f64,
        /// Up +.
        throttle: f64,
    },
    /// A mission item reached.
    Reached(u16),
}

/// The journal (module doc).
#[derive(Debug, Clone, Default)]
pub struct Journal {
    records: VecDeque<(u64, Record)>,
    lost: u64,
}

impl Journal {
    /// Add `record`, at simulated time `time_us`.
    pub fn push(&mut self, time_us: u64, record: Record) {
        if self.records.len() >= CAPACITY {
            self.records.pop_front();
            self.lost += 1;
        }
        self.records.push_back((time_us, record));
    }

    /// Take every record, oldest first, and how many were lost since the last take.
    pub fn take(&mut self) -> (Vec<(u64, Record)>, u64) {
        let lost = std::mem::take(&mut self.lost);
        (self.records.drain(..).collect(), lost)
    }

    /// True when nothing waits.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_journal_drops_the_oldest_and_counts_them_once() {
        let mut j = Journal::default();
        for i in 0..(CAPACITY as u16 + 5) {
            j.push(u64::from(i), Record::Reached(i));
        }
        let (records, lost) = j.take();
        assert_eq!(lost, 5);
        assert_eq!(records.len(), CAPACITY);
        assert_eq!(records[0], (5, Record::Reached(5)));
        assert!(j.is_empty());
        assert_eq!(j.take().1, 0);
    }
}
