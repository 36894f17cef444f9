//! The front door of the Mambo SITL: in-process closed-loop runs, the paper's experiments,
//! metrics and reports.
//!
//! # Layout
//! - [`harness`]: a plant and a controller on one simulated clock (no sockets, no threads).
//! - [`scenarios`]: scenarios as data (`config/scenarios/*.toml`).
//! - [`metrics`]: ISE, IAE, chatter, RMS position error.
//! - [`paper`]: the §4.1/4.2 reproduction (3 laws × with/without perturbation) and Table 2.
//! - [`report`]: text table, JSON, CSV traces and SVG figures.
//! - [`trace`]: the recorded time series.
//! - [`paths`]: where the shipped configuration files are found.

pub mod harness;
pub mod metrics;
pub mod paper;
pub mod paths;
pub mod report;
pub mod scenarios;
pub mod trace;
