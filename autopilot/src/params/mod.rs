//! Parameters: PX4-style named views of the [`StackConfig`](crate::flight::stack::StackConfig)
//! fields, the MAVLink parameter service (`spec/mavlink.md` §1.6) and the parameter file.
//!
//! - [`table`]: the name-sorted table (types, ranges, armed rule); pure.
//! - [`wire`]: PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET → PARAM_VALUE (+
//!   STATUSTEXT on a refusal), bytewise value encoding.
//! - [`file`]: `autopilot run --params FILE`: load (all or nothing) and atomic save.

pub mod file;
pub mod table;
pub mod wire;

#[cfg(test)]
mod tests;

pub use file::{ParamFileError, load, save};
pub use table::{ParamError, ParamInfo, ParamTable, ParamType, ParamValue};
pub use wire::{ParamReply, ParamService, decode, encode};
