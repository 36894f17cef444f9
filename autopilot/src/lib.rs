//! The autopilot of the Parrot Mambo SITL.
//!
//! # Layout
//! - [`flight`]: pure flight code (no clock, no sockets, no MAVLink types).
//!   - [`flight::control`]: APID (§3 of Noordin et al. 2022), SMC-STA and SMC-TanH (§4),
//!     the Eq. 12 position loop, the command filter and the mixer.
//!   - [`flight::nominal`]: the nominal airframe model the controllers assume.
//!   - [`flight::types`]: vehicle state, references and control outputs (NED/FRD, SI).
//!   - [`flight::sensors`]: the sensor frame the stack receives each step.
//!   - [`flight::readings`]: the last raw samples, vibration levels and motor commands
//!     (for the telemetry streams).
//!   - [`flight::estimation`]: the EKF that turns sensor frames into a state estimate.
//!   - [`flight::commander`]: arming, take-off, hold, landing, disarm (a state machine).
//!   - [`flight::stack`]: `FlightStack::step(sensors, now)`: estimator → commander → law →
//!     mixer.
//! - [`params`]: PX4-style parameters as views of the stack config, the MAVLink parameter
//!   service (PARAM_* with bytewise encoding) and the `--params` file.
//! - [`link`]: the edge. PX4's simulator API (codec and lockstep loop) and the ground-station
//!   UDP link; they speak to `flight` only through typed values.
//! - [`mission`]: the MAVLink mission protocol (upload/download/clear of mission, fence and
//!   rally plans, item validation, QGC WPL files); pure, driven with wall-clock ms.
//! - [`refusal`]: the operator's STATUSTEXT for every refusal, built in one place.
//! - [`ulog`]: PX4's ULog format and the topics of our flight logs (pure bytes).

pub mod flight;
pub mod link;
pub mod mission;
pub mod params;
pub mod refusal;
pub mod ulog;

pub use flight::control::{Controller, ControllerConfig, ControllerKind};
pub use flight::nominal::NominalModel;
