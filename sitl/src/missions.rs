//! The paper's §4.3 flights as MAVLink missions (`spec/control.md` §6): the orbit (radius
//! 0.5 m clockwise about the take-off point, 1 m up, lookahead 0.195 m) and the waypoint
//! square (1.5 m × 1.5 m at 1 m, lookahead 0.2 m). Both last about 60 s: take-off and hold
//! until ≈ 5 s, the follower until ≈ 55 s, then the paper's landing logic.
//!
//! The same items are uploaded over MAVLink by `sitl fly orbit|square` and, converted to the
//! navigator's local items, flown in process by the tests.

use autopilot::flight::guidance::HomeConfig;
use autopilot::flight::guidance::geo::{GeoPoint, LocalFrame};
use autopilot::mission::Item;
use mavlink::dialects::common::{MavCmd, MavFrame};

/// Which flight.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mission {
    /// NAV_LOITER_TURNS, radius 0.5 m clockwise.
    Orbit,
    /// NAV_WAYPOINTs around a 1.5 m square.
    Square,
}

impl Mission {
    /// The name used on the command line and in the JSON report.
    pub fn name(self) -> &'static str {
        match self {
            Mission::Orbit => "orbit",
            Mission::Square => "square",
        }
    }

    /// The paper's Table 5 IAE row (x, y, z, φ, θ, ψ).
    pub fn paper_table5(self) -> [f64; 6] {
        match self {
            Mission::Orbit => [6.4330, 6.2010, 1.1290, 0.03619, 0.04502, 0.00118],
            Mission::Square => [6.6441, 4.8270, 1.1280, 0.05802, 0.05134, 0.00116],
        }
    }
}

/// Flight altitude above home, m.
pub const ALTITUDE_M: f64 = 1.0;
/// Orbit radius, m (clockwise).
pub const ORBIT_RADIUS_M: f64 = 0.5;
/// The orbit's centre, NED metres from home: 0.5 m north, so that the circle passes
/// through the take-off point and the follower starts on it (the spec's default centre is
/// the take-off point itself [E]; gcs-scripts/fly_orbit.py flies the same circle).
pub const ORBIT_CENTER_NE_M: [f64; 2] = [0.5, 0.0];
/// Turns of the orbit: about 50 s at the follower's speed.
pub const ORBIT_TURNS: f64 = 3.5;
/// Square side, m.
pub const SQUARE_SIDE_M: f64 = 1.5;
/// Horizontal speed of the square, m/s: its 6 m take about 50 s, as in the paper's timeline.
pub const SQUARE_SPEED_M_S: f64 = 0.125;
/// Acceptance radius of the square's corners, m (the follower's transition radius).
pub const SQUARE_ACCEPTANCE_M: f64 = 0.2;
/// Hold after the take-off before the follower starts, s.
pub const SETTLE_S: f64 = 1.0;

/// The square's corners, NED metres from home: the canonical (0,0) → (1.5,0) → (1.5,1.5) →
/// (0,1.5) → (0,0) of §6.3 with y_ned = −y.
pub fn square_corners_ne() -> [[f64; 2]; 5] {
    let s = SQUARE_SIDE_M;
    [[0.0, 0.0], [s, 0.0], [s, -s], [0.0, -s], [0.0, 0.0]]
}

fn item(seq: u16, frame: MavFrame, command: MavCmd, param: [f32; 4], xyz: (f64, f64, f32)) -> Item {
    Item {
        seq,
        frame,
        command,
        current: seq == 0,
        autocontinue: true,
        param,
        x: xyz.0,
        y: xyz.1,
        z: xyz.2,
    }
}

/// The items of mission `s`, in GLOBAL_RELATIVE_ALT (frame 3, as MAVSDK sends), positions
/// from the home `h`.
pub fn mission(s: Mission, h: &HomeConfig) -> Vec<Item> {
    let frame = LocalFrame::new(GeoPoint::from(*h));
    let geo = |n: f64, e: f64| {
        let g = frame.to_geo([n, e, 0.0]);
        (g.lat_deg, g.lon_deg)
    };
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    let mis = MavFrame::MAV_FRAME_MISSION;
    let alt = ALTITUDE_M as f32;
    let mut items = vec![
        item(
            0,
            rel,
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0; 4],
            (0.0, 0.0, alt),
        ),
        item(
            1,
            mis,
            MavCmd::MAV_CMD_NAV_DELAY,
            [SETTLE_S as f32, -1.0, -1.0, -1.0],
            (0.0, 0.0, 0.0),
        ),
    ];
    match s {
        Mission::Orbit => {
            let (lat, lon) = geo(ORBIT_CENTER_NE_M[0], ORBIT_CENTER_NE_M[1]);
            items.push(item(
                2,
                rel,
                MavCmd::MAV_CMD_NAV_LOITER_TURNS,
                [ORBIT_TURNS as f32, 0.0, ORBIT_RADIUS_M as f32, 0.0],
                (lat, lon, alt),
            ));
        }
        Mission::Square => {
            items.push(item(
                2,
                mis,
                MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                [1.0, SQUARE_SPEED_M_S as f32, -1.0, 0.0],
                (0.0, 0.0, 0.0),
            ));
            let corners = &square_corners_ne()[1..];
            for (k, c) in corners.iter().enumerate() {
                let (lat, lon) = geo(c[0], c[1]);
                let seq = items.len() as u16;
                // Fly through the corners; settle 1 s at the last one (home) before landing.
                let hold_s = if k + 1 == corners.len() { 1.0 } else { 0.0 };
                items.push(item(
                    seq,
                    rel,
                    MavCmd::MAV_CMD_NAV_WAYPOINT,
                    [hold_s, SQUARE_ACCEPTANCE_M as f32, 0.0, f32::NAN],
                    (lat, lon, alt),
                ));
            }
        }
    }
    let seq = items.len() as u16;
    items.push(item(
        seq,
        rel,
        MavCmd::MAV_CMD_NAV_LAND,
        [0.0, 0.0, 0.0, f32::NAN],
        (0.0, 0.0, 0.0),
    ));
    items
}

/// Fly mission `s` in process (no sockets): arm, Mission mode, until disarmed after the
/// landing or `max_s` of simulated time.
pub fn fly_in_process(
    s: Mission,
    world: simulator::world::WorldConfig,
    stack: autopilot::flight::stack::StackConfig,
    max_s: f64,
) -> Result<Vec<crate::inprocess::LockstepRecord>, simulator::world::WorldError> {
    Ok(fly_in_process_with(s, world, stack, max_s, [1.0; 4])?.records)
}

/// A mission flown in process.
#[derive(Debug, Clone)]
pub struct InProcessMission {
    /// Every lockstep step.
    pub records: Vec<crate::inprocess::LockstepRecord>,
    /// The navigator reported the mission complete (MISSION_STATE_COMPLETE over MAVLink).
    pub mission_complete: bool,
}

/// [`fly_in_process`] with per-motor gains on the truth
/// ([`crate::inprocess::fly_with_motor_gain`]), also saying whether the navigator completed
/// the mission.
pub fn fly_in_process_with(
    s: Mission,
    world: simulator::world::WorldConfig,
    stack: autopilot::flight::stack::StackConfig,
    max_s: f64,
    motor_gain: [f64; 4],
) -> Result<InProcessMission, simulator::world::WorldError> {
    use autopilot::flight::commander::Command;
    use autopilot::flight::navigator::{MissionState, Mode, NavCommand};
    use autopilot::link::gcs::mission_glue::{Anchor, nav_mission};
    let home = stack.home;
    let items = mission(s, &home);
    let frame = LocalFrame::new(GeoPoint::from(home));
    let default_speed = stack.guidance.cruise_speed_m_s;
    let mut started = false;
    let mut was_armed = false;
    let mut complete = false;
    let max_steps = (max_s / 0.005) as u64 + 1;
    let records = crate::inprocess::fly_with_motor_gain(
        world,
        stack,
        max_steps,
        motor_gain,
        |t_s, st, status| {
            if let Some(status) = status {
                complete |= st.mission_state() == MissionState::Complete;
                let armed = status.phase.is_armed();
                let done = was_armed && !armed;
                was_armed |= armed;
                return !done && t_s < max_s;
            }
            if !started && t_s >= 1.0 && st.estimate().is_valid() {
                let anchor = Anchor {
                    frame: &frame,
                    home_ned_m: st.estimate().state.pos_ned_m,
                    default_speed_m_s: default_speed,
                };
                st.set_mission(nav_mission(&items, &anchor));
                if st.command(Command::Arm).is_ok() {
                    started = st.navigate(NavCommand::SetMode(Mode::Mission)).is_ok();
                }
            }
            true
        },
    )?;
    Ok(InProcessMission {
        records,
        mission_complete: complete,
    })
}
