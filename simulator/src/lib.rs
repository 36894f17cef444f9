//! The simulator: plants, environment and (later) sensors of the Parrot Mambo SITL.
//!
//! # Layout
//! - [`airframe`]: airframe parameter files (the truth), loaded from `config/airframes/`.
//! - [`model`]: the paper plant (Eqs. 1–10) and the 6-DOF Mambo rigid body, both NED/FRD.
//! - [`environment`]: disturbances, among them the paper's §4.2 perturbation.
//! - [`rng`]: the explicitly seeded random source every stochastic model draws from.
//!
//! Nothing here reads a clock or does I/O beyond loading a config file; every model is
//! stepped with an explicit `dt`.

pub mod airframe;
pub mod environment;
pub mod model;
pub mod rng;

pub use config_loader::ConfigError;
