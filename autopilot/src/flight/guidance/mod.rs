//! Guidance: where to fly next, as a point in the local NED frame (`spec/control.md` §6).
//!
//! - [`geo`]: the home point and the projection between the local NED frame (metres from
//!   home) and WGS84 latitude, longitude and altitude (azimuthal-equidistant on a sphere).
//! - [`follow`]: Follow Me's point beside a moving target (PX4's FLW_TGT_* parameters).
//! - [`orbit`]: the UAV Orbit Follower of §6.2 (circle about a centre, lookahead point,
//!   turn counter).
//! - [`profile`]: the speed profile of legs faster than the waypoint follower can fly.
//! - [`waypoint`]: the UAV Waypoint Follower of §6.3 (lookahead point on the current leg,
//!   transition radius, finished flag).
//!
//! Everything here is pure and clock-free: each follower is stepped with the current
//! position and course over ground and returns a lookahead point for the position loop.
//! All positions are NED (x north, y east, z down) in metres; angles are radians, measured
//! from north towards east (so a course of +π/2 is due east).

pub mod config;
pub mod follow;
pub mod geo;
pub mod orbit;
pub mod profile;
pub mod waypoint;

#[cfg(test)]
mod tests;

pub use config::{GuidanceConfig, HomeConfig};
pub use geo::{GeoPoint, LocalFrame};
pub use orbit::{OrbitFollower, OrbitOutput, OrbitTrim, TurnDirection};
pub use profile::{ProfileLimits, ProfilePoint, SpeedProfile};
pub use waypoint::{WaypointFollower, WaypointOutput};

/// Horizontal (north, east) difference `a − b`, m.
fn sub2(a: [f64; 3], b: [f64; 3]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

/// Horizontal difference `a − b` of two (north, east) points, m.
fn sub2h(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [a[0] - b[0], a[1] - b[1]]
}

// The one angle wrap, (−π, π]: guidance's callers take `abs()` of it (orbit) or a longitude
// (geo), where −π and π are the same.
use super::control::wrap_pi;
