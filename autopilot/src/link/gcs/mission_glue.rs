//! Stored MAVLink mission items → the navigator's local items. The items were validated when
//! they were uploaded (`mission::validate`); here only the frames are resolved: global
//! frames through the local projection from home, relative altitudes above home, LOCAL_NED
//! as it is.

// Real clients still send the deprecated PING, GET_HOME_POSITION, REQUEST_AUTOPILOT_
// CAPABILITIES and the *_INT global frames: they must be understood.
#![allow(deprecated)]

use mavlink::dialects::common::{MavCmd, MavFrame};

use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::navigator::{MissionItem, NavItem};
use crate::mission::Item;

/// Where the frames are anchored.
#[derive(Debug, Clone, Copy)]
pub struct Anchor<'a> {
    /// The local projection (origin = configured home, ground level).
    pub frame: &'a LocalFrame,
    /// Home, NED, m (where the vehicle armed).
    pub home_ned_m: [f64; 3],
    /// The configured default cruise speed (DO_CHANGE_SPEED −2), m/s.
    pub default_speed_m_s: f64,
}

fn is_relative(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

fn is_global(frame: MavFrame) -> bool {
    matches!(
        frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    )
}

/// Height above home of an item's altitude, m.
pub fn height_above_home(item: &Item, a: &Anchor) -> f64 {
    let z = f64::from(item.z);
    if is_relative(item.frame) {
        z
    } else if is_global(item.frame) {
        z - (a.frame.origin().alt_amsl_m - a.home_ned_m[2])
    } else {
        a.home_ned_m[2] - z
    }
}

/// The NED position of an item's x, y, z.
pub fn position_ned(item: &Item, a: &Anchor) -> [f64; 3] {
    if is_global(item.frame) {
        let origin = a.frame.origin();
        let alt = if is_relative(item.frame) {
            origin.alt_amsl_m - a.home_ned_m[2] + f64::from(item.z)
        } else {
            f64::from(item.z)
        };
        a.frame.to_ned(GeoPoint {
            lat_deg: item.x,
            lon_deg: item.y,
            alt_amsl_m: alt,
        })
    } else {
        [item.x, item.y, f64::from(item.z)]
    }
}

/// x = y = 0 (or NaN) means "where the vehicle is" for take-off and landing.
fn here(item: &Item) -> bool {
    let zero = |v: f64| v == 0.0 || v.is_nan();
    zero(item.x) && zero(item.y)
}

/// The device a payload item (`validate::is_payload_command`) is for.
fn device(cmd: MavCmd) -> &'static str {
    use MavCmd::*;
    match cmd {
        MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
        | MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE
        | MAV_CMD_DO_MOUNT_CONFIGURE
        | MAV_CMD_DO_MOUNT_CONTROL => "gimbal",
        MAV_CMD_DO_GRIPPER => "gripper",
        MAV_CMD_DO_WINCH => "winch",
        MAV_CMD_DO_SET_SERVO | MAV_CMD_DO_REPEAT_SERVO => "servo",
        MAV_CMD_DO_SET_RELAY | MAV_CMD_DO_REPEAT_RELAY => "relay",
        _ => "camera",
    }
}

/// A yaw parameter in degrees (NaN = none) as radians.
fn yaw_of(deg: f64) -> Option<f64> {
    deg.is_finite().then(|| deg.to_radians())
}

/// Convert one stored item; None for items the navigator has nothing to do with.
pub fn nav_item(item: &Item, a: &Anchor) -> Option<MissionItem> {
    use MavCmd::*;
    let p = item.param.map(f64::from);
    let hold = |v: f64| if v.is_finite() { v.max(0.0) } else { 0.0 };
    let nav = match item.command {
        MAV_CMD_NAV_TAKEOFF => NavItem::Takeoff {
            altitude_m: height_above_home(item, a),
        },
        MAV_CMD_NAV_WAYPOINT => NavItem::Waypoint {
            pos_ned_m: position_ned(item, a),
            hold_s: hold(p[0]),
            acceptance_m: (p[1].is_finite() && p[1] > 0.0).then_some(p[1]),
            yaw_rad: yaw_of(p[3]),
        },
        MAV_CMD_NAV_SPLINE_WAYPOINT | MAV_CMD_NAV_LOITER_TIME => NavItem::Waypoint {
            pos_ned_m: position_ned(item, a),
            hold_s: hold(p[0]),
            acceptance_m: None,
            yaw_rad: None,
        },
        MAV_CMD_NAV_LOITER_UNLIM => NavItem::Waypoint {
            pos_ned_m: position_ned(item, a),
            hold_s: f64::INFINITY,
            acceptance_m: None,
            yaw_rad: yaw_of(p[3]),
        },
        MAV_CMD_NAV_LOITER_TURNS => NavItem::LoiterTurns {
            center_ned_m: position_ned(item, a),
            radius_m: p[2].abs(),
            clockwise: p[2] >= 0.0,
            turns: p[0],
        },
        MAV_CMD_NAV_LAND => NavItem::Land {
            pos_ne_m: if here(item) {
                None
            } else {
                let n = position_ned(item, a);
                Some([n[0], n[1]])
            },
        },
        MAV_CMD_NAV_RETURN_TO_LAUNCH => NavItem::ReturnToLaunch,
        MAV_CMD_NAV_DELAY | MAV_CMD_CONDITION_DELAY => NavItem::Delay {
            seconds: p[0].max(0.0),
        },
        MAV_CMD_DO_CHANGE_SPEED => NavItem::ChangeSpeed {
            speed_m_s: if p[1] == -2.0 {
                Some(a.default_speed_m_s)
            } else if p[1] > 0.0 {
                Some(p[1])
            } else {
                None
            },
        },
        MAV_CMD_DO_JUMP => NavItem::Jump {
            target_seq: p[0] as u16,
            repeat: p[1] as u16,
        },
        MAV_CMD_CONDITION_YAW => NavItem::Yaw {
            heading_rad: p[0].to_radians(),
            rate_rad_s: (p[1].is_finite() && p[1] > 0.0).then(|| p[1].to_radians()),
            direction: if p[2] == -1.0 {
                -1
            } else if p[2] == 1.0 {
                1
            } else {
                0
            },
            relative: p[3] == 1.0,
        },
        MAV_CMD_DO_SET_ROI_LOCATION => NavItem::Roi {
            point_ned_m: Some(position_ned(item, a)),
        },
        MAV_CMD_DO_SET_ROI if p[0] == 3.0 => NavItem::Roi {
            point_ned_m: Some(position_ned(item, a)),
        },
        MAV_CMD_DO_SET_ROI | MAV_CMD_DO_SET_ROI_NONE => NavItem::Roi { point_ned_m: None },
        MAV_CMD_DO_LAND_START => NavItem::LandStart,
        cmd if crate::mission::validate::is_payload_command(cmd) => NavItem::NoDevice {
            device: device(cmd),
        },
        _ => return None,
    };
    Some(MissionItem {
        seq: item.seq,
        item: nav,
    })
}

/// Convert a whole mission.
pub fn nav_mission(items: &[Item], a: &Anchor) -> Vec<MissionItem> {
    items.iter().filter_map(|i| nav_item(i, a)).collect()
}
