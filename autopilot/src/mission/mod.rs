//! The MAVLink mission protocol (mavlink.md §1.4, §3, §4, §5): pure code, no sockets, no
//! clock. The caller feeds parsed messages and wall-clock milliseconds to
//! [`MissionServer`] and sends the [`Reply`]s it returns.
//!
//! - [`item`]: the stored [`Item`] / [`Plan`] and exact MISSION_ITEM(_INT) conversions.
//! - [`validate`](mod@validate): which commands, frames and parameter values are accepted.
//! - [`fence`]: fence plans → geofence zones, rally plans → rally points.
//! - [`server`]: upload / download / clear / set-current for mission, fence and rally.
//! - [`wpl`]: QGC WPL 110 files (MAVProxy `wp save` / `wp load`).

pub mod fence;
pub mod item;
pub mod server;
pub mod validate;
pub mod wpl;

#[cfg(test)]
mod server_tests;

pub use item::{Item, NotASinglePlan, Plan, PlanKind, mav_cmd_from_id, mav_frame_from_id};
pub use server::{
    Event, MissionServer, Peer, Reply, ServerConfig, UnparsedItem, UnparsedTransfer,
    decode_unparsed_item, decode_unparsed_transfer,
};
pub use validate::{Limits, PlanContext, Refused, validate, validate_in_plan};
pub use wpl::{WplError, format_wpl, parse_wpl};
