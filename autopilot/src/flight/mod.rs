//! The flight code: pure, clock-free, no I/O and no MAVLink types. Stepped with an
//! explicit `dt` by the in-process harness (`sitl`) and, later, by the autopilot process.

pub mod commander;
pub mod control;
pub mod estimation;
pub mod nominal;
pub mod sensors;
pub mod stack;
pub mod types;
