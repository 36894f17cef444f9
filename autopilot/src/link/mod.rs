//! The edge: tokio tasks and pure codecs that turn MAVLink into the flight stack's typed
//! values and back. No `mavlink` type crosses into [`crate::flight`].
//!
//! - [`sim`]: PX4's simulator API codec (`HIL_*` → [`crate::flight::sensors::SensorFrame`],
//!   motor commands → `HIL_ACTUATOR_CONTROLS`), shared with the in-process harness.
//! - [`lockstep`]: the TCP client loop that steps the stack once per `HIL_SENSOR`.
//! - [`flight_log`]: its CSV flight log, written in whole rows at least every second.
//! - [`ulog_recorder`]: the ULog flight logs, one per flight, in PX4's folder layout.
//! - [`gcs`]: the ground-station UDP link (heartbeat, commands, telemetry).

pub mod flight_log;
pub mod gcs;
pub mod lockstep;
pub mod sim;
pub mod ulog_recorder;
