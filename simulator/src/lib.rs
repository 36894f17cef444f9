//! The simulator: plants, environment, sensors and the PX4 simulator-API bridge of the
//! Parrot Mambo SITL.
//!
//! # Layout
//! - [`airframe`]: airframe parameter files (the truth), loaded from `config/airframes/`.
//! - [`model`]: the paper plant (Eqs. 1–10) and the 6-DOF Mambo rigid body, both NED/FRD.
//! - [`environment`]: atmosphere, wind models and disturbances (the paper's §4.2 perturbation).
//! - [`sensors`]: IMU, magnetometer, barometer, sonar, optical flow, GPS.
//! - [`world`]: the pure pipeline (wind → rigid body → sensors) stepped per control period.
//! - [`bridge`]: the edge: MAVLink encoding of the sensors (pure) and the lockstep TCP server
//!   with pacing ([`bridge::server`]).
//! - [`rng`]: the explicitly seeded random source every stochastic model draws from.
//!
//! Only [`bridge::server`] does I/O or reads the wall clock (for pacing and timeouts); every
//! model is stepped with an explicit `dt`.

pub mod airframe;
pub mod bridge;
pub mod environment;
pub mod model;
pub mod rng;
pub mod sensors;
pub mod world;

pub use config_loader::ConfigError;
