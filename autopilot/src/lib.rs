//! The autopilot of the Parrot Mambo SITL.
//!
//! # Layout
//! - [`flight`]: pure flight code (no clock, no sockets, no MAVLink types).
//!   - [`flight::control`]: APID (§3 of Noordin et al. 2022), SMC-STA and SMC-TanH (§4),
//!     the Eq. 12 position loop, the command filter and the mixer.
//!   - [`flight::nominal`]: the nominal airframe model the controllers assume.
//!   - [`flight::types`]: vehicle state, references and control outputs (NED/FRD, SI).
//!
//! The MAVLink links and the simulator link arrive with the SITL processes; they will live
//! in `link/` and speak to `flight` only through typed values.

pub mod flight;
pub mod link;

pub use flight::control::{Controller, ControllerConfig, ControllerKind};
pub use flight::nominal::NominalModel;
