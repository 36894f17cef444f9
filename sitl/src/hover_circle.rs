//! The "hover-and-circle" flight, in process: the scenario `sitl bench` also flies in
//! RotorPy (`gcs-scripts/peers/rotorpy_hover_circle.py`) to compare the cost of a simulated
//! second.
//!
//! Our vehicle starts on the ground (RotorPy's starts hovering at 1 m): arm at 1 s and take
//! off to 1 m, hold the point above the origin until 10 s, then orbit a circle of radius
//! 0.5 m with a period of 10 s (π/10 m/s) clockwise around the point 0.5 m north of the
//! hover point (so the circle passes through it), with the navigator's orbit, until the end.

use std::f64::consts::PI;
use std::time::Instant;

use autopilot::flight::commander::Command;
use autopilot::flight::navigator::{NavCommand, OrbitRequest};
use autopilot::flight::stack::StackConfig;
use simulator::world::{WorldConfig, WorldError};

use crate::inprocess::{LockstepRecord, fly_with};

/// Hover altitude, m.
pub const ALTITUDE_M: f64 = 1.0;
/// Circle radius, m.
pub const RADIUS_M: f64 = 0.5;
/// Circle period, s.
pub const PERIOD_S: f64 = 10.0;
/// The circle starts here, simulated s.
pub const CIRCLE_AT_S: f64 = 10.0;
/// Arm and take off here, simulated s.
pub const ARM_AT_S: f64 = 1.0;
/// The radius error is measured from here on (one period after the circle starts), s.
pub const SETTLED_AT_S: f64 = CIRCLE_AT_S + PERIOD_S;
/// The circle's centre, NED, m.
pub const CENTER_NED_M: [f64; 3] = [RADIUS_M, 0.0, -ALTITUDE_M];

/// One timed flight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverCircleRun {
    /// Lockstep steps flown.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time of the flight (world and stack construction included), s.
    pub wall_s: f64,
    /// RMS of (horizontal distance of the true position from the centre − radius) from
    /// [`SETTLED_AT_S`] on, m.
    pub radius_rms_m: f64,
    /// RMS altitude error over the same window, m.
    pub altitude_rms_m: f64,
}

impl HoverCircleRun {
    /// Wall seconds per simulated second.
    pub fn wall_per_sim(&self) -> f64 {
        self.wall_s / self.sim_s
    }

    /// Wall time per step, µs.
    pub fn step_us(&self) -> f64 {
        self.wall_s * 1e6 / self.steps.max(1) as f64
    }

    /// Simulated seconds per wall second.
    pub fn real_time_factor(&self) -> f64 {
        self.sim_s / self.wall_s
    }
}

/// Fly the scenario for `duration_s` simulated seconds and return every step.
pub fn fly(
    world: WorldConfig,
    stack: StackConfig,
    duration_s: f64,
) -> Result<Vec<LockstepRecord>, WorldError> {
    let period_s = world.control_period_s;
    let max_steps = (duration_s / period_s).ceil() as u64 + 1;
    let (mut armed, mut circling) = (false, false);
    fly_with(world, stack, max_steps, |t_s, st, status| {
        if status.is_some() {
            return t_s < duration_s;
        }
        if !armed && t_s >= ARM_AT_S && st.estimate().is_valid() {
            armed = st.command(Command::Arm).is_ok()
                && st
                    .command(Command::Takeoff {
                        altitude_m: Some(ALTITUDE_M),
                    })
                    .is_ok();
        }
        if armed && !circling && t_s >= CIRCLE_AT_S {
            circling = st
                .navigate(NavCommand::Orbit(OrbitRequest {
                    center_ne_m: Some([CENTER_NED_M[0], CENTER_NED_M[1]]),
                    down_m: Some(CENTER_NED_M[2]),
                    radius_m: RADIUS_M,
                    clockwise: true,
                    speed_m_s: Some(2.0 * PI * RADIUS_M / PERIOD_S),
                    turns: None,
                }))
                .is_ok();
        }
        true
    })
}

/// RMS radius and altitude errors of `records` from `from_s` on (NaN when none).
pub fn circle_errors(records: &[LockstepRecord], from_s: f64) -> (f64, f64) {
    let (mut r2, mut z2, mut n) = (0.0, 0.0, 0u64);
    for r in records.iter().filter(|r| r.time_us as f64 * 1e-6 >= from_s) {
        let dn = r.pos_ned_m[0] - CENTER_NED_M[0];
        let de = r.pos_ned_m[1] - CENTER_NED_M[1];
        let e = dn.hypot(de) - RADIUS_M;
        let ez = r.pos_ned_m[2] - CENTER_NED_M[2];
        r2 += e * e;
        z2 += ez * ez;
        n += 1;
    }
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    ((r2 / n as f64).sqrt(), (z2 / n as f64).sqrt())
}

/// Fly and time the scenario.
pub fn timed(
    world: WorldConfig,
    stack: StackConfig,
    duration_s: f64,
) -> Result<HoverCircleRun, WorldError> {
    let t0 = Instant::now();
    let records = fly(world, stack, duration_s)?;
    let wall_s = t0.elapsed().as_secs_f64();
    let (radius_rms_m, altitude_rms_m) = circle_errors(&records, SETTLED_AT_S);
    Ok(HoverCircleRun {
        steps: records.len() as u64,
        sim_s: records.last().map_or(0.0, |r| r.time_us as f64 * 1e-6),
        wall_s,
        radius_rms_m,
        altitude_rms_m,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_hover_and_circle_flight_takes_off_then_flies_the_circle_within_8_cm() {
        let cfg = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config");
        let world = WorldConfig::load(&cfg.join("world/mambo.toml"), 1).unwrap();
        let stack = StackConfig::load(&cfg.join("autopilot/mambo.toml")).unwrap();
        let records = fly(world, stack, 30.0).unwrap();
        assert_eq!(records.len(), 6001);
        // At the hover point (within 10 cm) just before the circle starts.
        let at = |t_s: f64| {
            let r = records
                .iter()
                .find(|r| r.time_us as f64 * 1e-6 >= t_s)
                .unwrap();
            r.pos_ned_m
        };
        let p = at(CIRCLE_AT_S - 0.1);
        assert!(
            p[0].hypot(p[1]) < 0.1 && (p[2] + ALTITUDE_M).abs() < 0.1,
            "{p:?}"
        );
        let (radius_rms, alt_rms) = circle_errors(&records, SETTLED_AT_S);
        assert!(radius_rms < 0.08, "radius error RMS {radius_rms} m");
        assert!(alt_rms < 0.05, "altitude error RMS {alt_rms} m");
        // Half a period after the circle starts it is across the circle from the start
        // (0.5 m per side of the centre, give or take the lag).
        let q = at(CIRCLE_AT_S + 0.5 * PERIOD_S + 1.0);
        assert!(q[0] > 0.6, "{q:?}");
    }
}
