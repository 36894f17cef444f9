//! The flight code: pure, clock-free, no I/O and no MAVLink types. Stepped with an
//! explicit `dt` (or the simulator's time stamps) by the in-process harnesses of `sitl` and
//! by the autopilot process.

pub mod battery;
pub mod commander;
pub mod control;
pub mod envelope;
pub mod estimation;
pub mod failsafe;
pub mod geofence;
pub mod guidance;
pub mod injection;
pub mod journal;
pub mod manual;
pub mod navigator;
pub mod nominal;
pub mod offboard;
pub mod readings;
pub mod sensors;
pub mod stack;
pub mod types;
