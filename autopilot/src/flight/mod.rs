//! The flight code: pure, clock-free, no I/O and no MAVLink types. Stepped with an
//! explicit `dt` by the in-process harness (`sitl`) and, later, by the autopilot process.

pub mod control;
pub mod nominal;
pub mod types;
