//! Item validation: which commands and frames this autopilot flies, the parameter ranges it
//! accepts (mavlink.md §5 "Command parameters" and MAV_MISSION_RESULT codes), and the checks
//! of an item against the plan around it (PX4's feasibility checks: the first waypoint's
//! distance, the geofence, jump targets).
//!
//! Every refusal is a [`Refused`]: the MAV_MISSION_RESULT (x → `INVALID_PARAM5_X`,
//! y → `INVALID_PARAM6_Y`, z → `INVALID_PARAM7`) and the operator's STATUSTEXT, built by
//! [`crate::refusal`], naming the item, the field, its value and what is accepted
//! (`"Item 3 refused: param1 -1, 0..3600 s"`, `"Fence item 2 refused: …"`).
//!
//! Reserved parameters are handled as PX4 handles them: ignored, whatever their value
//! (PX4's feasibility checker never looks at them), except an infinite one, which is refused
//! because the plan is stored and sent back to every client.

// QGC and ArduPilot plans still carry the deprecated DO_MOUNT_* and DO_SET_ROI: they are
// read like the rest.
#![allow(deprecated)]

use std::fmt::Display;

use mavlink::dialects::common::{MavCmd, MavMissionResult};

use super::item::{FrameClass, Item, PlanKind, frame_class};
use crate::flight::geofence::{Breach, Geofence};
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::refusal;

use MavMissionResult::{
    MAV_MISSION_INVALID_PARAM1 as P1, MAV_MISSION_INVALID_PARAM2 as P2,
    MAV_MISSION_INVALID_PARAM3 as P3, MAV_MISSION_INVALID_PARAM4 as P4,
    MAV_MISSION_INVALID_PARAM5_X as P5, MAV_MISSION_INVALID_PARAM6_Y as P6,
    MAV_MISSION_INVALID_PARAM7 as P7,
};

/// PX4's `MIS_DIST_1WP` default: the first waypoint may be at most this far from home, m.
pub const DEFAULT_MAX_FIRST_WAYPOINT_M: f64 = 900.0;

/// Vehicle limits an item is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Highest take-off altitude accepted, metres above home.
    pub max_alt_m: f64,
    /// Highest DO_CHANGE_SPEED speed accepted, m/s.
    pub max_speed_m_s: f64,
    /// Home altitude above mean sea level, metres (turns AMSL take-off altitudes into heights).
    pub home_alt_amsl_m: f64,
    /// Home latitude, degrees (the geofence's centre).
    pub home_lat_deg: f64,
    /// Home longitude, degrees.
    pub home_lon_deg: f64,
    /// Geofence: largest horizontal distance from home, m (0 = none; PX4 GF_MAX_HOR_DIST).
    pub fence_max_horizontal_m: f64,
    /// Geofence: largest height above home, m (0 = none; PX4 GF_MAX_VER_DIST).
    pub fence_max_vertical_m: f64,
    /// Largest distance of the first positional item from home, m (0 = none; PX4
    /// MIS_DIST_1WP).
    pub max_first_waypoint_m: f64,
}

impl Limits {
    /// The highest height above home an item may fly to: the vehicle's limit, or the
    /// geofence's when that is lower.
    fn ceiling_m(&self) -> f64 {
        if self.fence_max_vertical_m > 0.0 {
            self.max_alt_m.min(self.fence_max_vertical_m)
        } else {
            self.max_alt_m
        }
    }

    /// The local frame at home (the fence and distance checks' origin).
    pub fn home_frame(&self) -> LocalFrame {
        LocalFrame::new(GeoPoint {
            lat_deg: self.home_lat_deg,
            lon_deg: self.home_lon_deg,
            alt_amsl_m: self.home_alt_amsl_m,
        })
    }
}

/// A refused item: the result code to answer with and the operator's message.
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    /// The MAV_MISSION_RESULT of the MISSION_ACK.
    pub code: MavMissionResult,
    /// The STATUSTEXT, at most 50 bytes.
    pub text: String,
}

impl Refused {
    /// Refuse item `seq` of a `kind` plan with `code`, saying `why`: "Item 3 refused: …"
    /// for a mission item, "Fence item 3 refused: …" for the other plans.
    pub fn new(kind: PlanKind, seq: u16, code: MavMissionResult, why: impl Display) -> Self {
        let what = match kind {
            PlanKind::Mission => format!("Item {seq}"),
            _ => format!("{} item {seq}", kind.name()),
        };
        Refused {
            code,
            text: refusal::text(&what, why),
        }
    }
}

/// A number as the operator reads it: at most 7 decimals, no trailing zeros.
fn num(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    let s = format!("{v:.7}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.into() }
}

/// The checks of one item.
struct Check<'a> {
    item: &'a Item,
    kind: PlanKind,
}

impl Check<'_> {
    fn refuse(&self, code: MavMissionResult, why: impl Display) -> Refused {
        Refused::new(self.kind, self.item.seq, code, why)
    }

    /// The value of the field a code names (param1..4, x, y, z).
    fn value(&self, code: MavMissionResult) -> f64 {
        match code {
            P1 => f64::from(self.item.param[0]),
            P2 => f64::from(self.item.param[1]),
            P3 => f64::from(self.item.param[2]),
            P4 => f64::from(self.item.param[3]),
            P5 => self.item.x,
            P6 => self.item.y,
            _ => f64::from(self.item.z),
        }
    }

    /// The field a code names, with its value: "param2 1", "lat 95", "alt 32".
    fn field(&self, code: MavMissionResult) -> String {
        let global = frame_class(self.item.frame) == FrameClass::Global;
        let name = match code {
            P1 => "param1",
            P2 => "param2",
            P3 => "param3",
            P4 => "param4",
            P5 => {
                if global {
                    "lat"
                } else {
                    "x"
                }
            }
            P6 => {
                if global {
                    "lon"
                } else {
                    "y"
                }
            }
            _ => {
                if global {
                    "alt"
                } else {
                    "z"
                }
            }
        };
        format!("{name} {}", num(self.value(code)))
    }

    /// Refuse with `code` unless `ok`; the text names the field, its value and `accepted`.
    fn need(&self, ok: bool, code: MavMissionResult, accepted: &str) -> Result<(), Refused> {
        if ok {
            Ok(())
        } else {
            Err(self.refuse(code, format_args!("{}, {accepted}", self.field(code))))
        }
    }

    /// An ignored (reserved or unused) parameter: anything but infinity.
    fn ignored(&self, code: MavMissionResult) -> Result<(), Refused> {
        self.need(!self.value(code).is_infinite(), code, "must be finite")
    }

    fn ignored_all(&self, codes: &[MavMissionResult]) -> Result<(), Refused> {
        codes.iter().try_for_each(|&c| self.ignored(c))
    }

    fn frame(&self, ok: bool) -> Result<(), Refused> {
        if ok {
            Ok(())
        } else {
            Err(self.refuse(
                MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
                format_args!("frame {} unsupported", self.item.frame as u32),
            ))
        }
    }
}

/// Check one item of a `kind` plan on its own. `Ok(())` or the refusal.
pub fn validate(item: &Item, kind: PlanKind, limits: &Limits) -> Result<(), Refused> {
    let c = Check { item, kind };
    match kind {
        PlanKind::Mission => validate_mission(&c, limits),
        PlanKind::Fence | PlanKind::Rally => validate_geo(&c),
    }
}

/// Largest hold / delay time accepted, s.
const MAX_HOLD_S: f32 = 3600.0;
/// Largest acceptance radius of a waypoint, m.
const MAX_ACCEPTANCE_M: f32 = 100.0;
/// Largest number of loiter turns accepted.
const MAX_TURNS: f32 = 1000.0;
/// Loiter radius magnitude bounds, m.
const LOITER_RADIUS_M: (f32, f32) = (0.05, 100.0);
/// Largest yaw magnitude accepted, degrees.
const MAX_YAW_DEG: f32 = 360.0;
/// Largest |x|, |y| accepted in LOCAL_NED, m.
const MAX_LOCAL_M: f64 = 10_000.0;
/// Largest vertex count of a fence polygon (the fence plan holds at most 64 items).
const MAX_FENCE_VERTICES: f32 = 64.0;
/// Largest fence circle radius accepted, m.
const MAX_FENCE_RADIUS_M: f32 = 100_000.0;
/// Largest DO_JUMP repeat count accepted.
const MAX_JUMP_REPEAT: f32 = 1000.0;
/// Largest CONDITION_YAW rate accepted, deg/s.
const MAX_YAW_RATE_DEG_S: f32 = 360.0;

fn reserved64(v: f64) -> bool {
    v == 0.0 || v.is_nan()
}

fn yaw_ok(v: f32) -> bool {
    v.is_nan() || (v.is_finite() && v.abs() <= MAX_YAW_DEG)
}

fn whole(v: f32, lo: f32, hi: f32) -> bool {
    v.is_finite() && v.fract() == 0.0 && (lo..=hi).contains(&v)
}

/// Frames the mission commands accept, by numeric value: GLOBAL 0, LOCAL_NED 1,
/// GLOBAL_RELATIVE_ALT 3, GLOBAL_INT 5, GLOBAL_RELATIVE_ALT_INT 6 (+ MISSION 2 if
/// `mission_frame_ok`).
fn frame_ok(item: &Item, mission_frame_ok: bool) -> bool {
    match item.frame as u32 {
        0 | 1 | 3 | 5 | 6 => true,
        2 => mission_frame_ok,
        _ => false,
    }
}

/// x/y checks for global (lat/lon in degrees) and LOCAL_NED (metres) frames.
fn horizontal(c: &Check) -> Result<(), Refused> {
    let item = c.item;
    match frame_class(item.frame) {
        FrameClass::Global => {
            c.need(item.x.is_finite() && item.x.abs() <= 90.0, P5, "-90..90")?;
            c.need(item.y.is_finite() && item.y.abs() <= 180.0, P6, "-180..180")
        }
        FrameClass::Local => {
            let ok = |v: f64| v.is_finite() && v.abs() <= MAX_LOCAL_M;
            c.need(ok(item.x), P5, "-10000..10000 m")?;
            c.need(ok(item.y), P6, "-10000..10000 m")
        }
        // Not reached: positional commands never accept MAV_FRAME_MISSION.
        FrameClass::Mission => Ok(()),
    }
}

/// The full position check: x/y as `horizontal`, and z a height above home the vehicle can
/// fly: within [0, the ceiling] (a huge or negative altitude is refused, not flown).
fn position(c: &Check, limits: &Limits) -> Result<(), Refused> {
    horizontal(c)?;
    height(c, limits, false)
}

/// The height above home of a positional item, checked: not below home (above it if
/// `above_home`) and at most the ceiling, with the limit in the text.
fn height(c: &Check, limits: &Limits, above_home: bool) -> Result<(), Refused> {
    let item = c.item;
    let h = height_above_home_m(item, limits);
    let ceiling = limits.ceiling_m();
    if !(item.z.is_finite() && h.is_finite()) {
        return Err(c.refuse(P7, format_args!("{}, must be finite", c.field(P7))));
    }
    if h > ceiling {
        return Err(c.refuse(P7, format_args!("{h:.1} m, ceiling {ceiling:.1} m")));
    }
    if h < 0.0 {
        return Err(c.refuse(P7, format_args!("{:.1} m below home", -h)));
    }
    if above_home && h == 0.0 {
        return Err(c.refuse(P7, "0.0 m, must be above home"));
    }
    Ok(())
}

/// LAND / TAKEOFF: x = y = 0 (or NaN) means "here"; otherwise a real position.
fn here_or_horizontal(c: &Check) -> Result<(), Refused> {
    if reserved64(c.item.x) && reserved64(c.item.y) {
        Ok(())
    } else {
        horizontal(c)
    }
}

/// Height above home for the item's frame, m.
fn height_above_home_m(item: &Item, limits: &Limits) -> f64 {
    let z = f64::from(item.z);
    match item.frame as u32 {
        // GLOBAL, GLOBAL_INT: AMSL.
        0 | 5 => z - limits.home_alt_amsl_m,
        // LOCAL_NED: z is down.
        1 => -z,
        // GLOBAL_RELATIVE_ALT(_INT): already relative to home.
        _ => z,
    }
}

/// Camera, gimbal and payload commands PX4 accepts in a mission (its feasibility checker's
/// list); the Mambo has none of these devices: they are flown past with a message.
pub fn is_payload_command(cmd: MavCmd) -> bool {
    use MavCmd::*;
    matches!(
        cmd,
        MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
            | MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE
            | MAV_CMD_DO_MOUNT_CONFIGURE
            | MAV_CMD_DO_MOUNT_CONTROL
            | MAV_CMD_IMAGE_START_CAPTURE
            | MAV_CMD_IMAGE_STOP_CAPTURE
            | MAV_CMD_VIDEO_START_CAPTURE
            | MAV_CMD_VIDEO_STOP_CAPTURE
            | MAV_CMD_DO_CONTROL_VIDEO
            | MAV_CMD_DO_DIGICAM_CONTROL
            | MAV_CMD_DO_SET_CAM_TRIGG_DIST
            | MAV_CMD_DO_SET_CAM_TRIGG_INTERVAL
            | MAV_CMD_DO_TRIGGER_CONTROL
            | MAV_CMD_SET_CAMERA_MODE
            | MAV_CMD_SET_CAMERA_ZOOM
            | MAV_CMD_SET_CAMERA_FOCUS
            | MAV_CMD_OBLIQUE_SURVEY
            | MAV_CMD_DO_GRIPPER
            | MAV_CMD_DO_WINCH
            | MAV_CMD_DO_SET_SERVO
            | MAV_CMD_DO_SET_RELAY
            | MAV_CMD_DO_REPEAT_SERVO
            | MAV_CMD_DO_REPEAT_RELAY
    )
}

fn validate_mission(c: &Check, limits: &Limits) -> Result<(), Refused> {
    use MavCmd::*;
    let item = c.item;
    let [p1, p2, p3, p4] = item.param;
    let hold = |v: f32| v.is_finite() && (0.0..=MAX_HOLD_S).contains(&v);
    const YAW: &str = "-360..360 or NaN";
    match item.command {
        MAV_CMD_NAV_WAYPOINT | MAV_CMD_NAV_SPLINE_WAYPOINT => {
            c.frame(frame_ok(item, false))?;
            c.need(hold(p1), P1, "0..3600 s")?;
            if item.command == MAV_CMD_NAV_WAYPOINT {
                c.need(
                    p2.is_nan() || (p2.is_finite() && (0.0..=MAX_ACCEPTANCE_M).contains(&p2)),
                    P2,
                    "0..100 m",
                )?;
                // Param 3 is the pass radius of fixed wings: ignored by a multicopter.
                c.ignored(P3)?;
                c.need(yaw_ok(p4), P4, YAW)?;
            } else {
                c.ignored_all(&[P2, P3, P4])?;
            }
            position(c, limits)
        }
        MAV_CMD_NAV_LOITER_UNLIM | MAV_CMD_NAV_LOITER_TIME => {
            c.frame(frame_ok(item, false))?;
            if item.command == MAV_CMD_NAV_LOITER_TIME {
                c.need(hold(p1), P1, "0..3600 s")?;
            } else {
                c.ignored(P1)?;
            }
            // Heading-required and the loiter radius are fixed-wing matters; a multicopter
            // holds the point (PX4 does the same).
            c.ignored_all(&[P2, P3])?;
            if item.command == MAV_CMD_NAV_LOITER_UNLIM {
                c.need(yaw_ok(p4), P4, YAW)?;
            } else {
                c.ignored(P4)?;
            }
            position(c, limits)
        }
        MAV_CMD_NAV_LOITER_TURNS => {
            c.frame(frame_ok(item, false))?;
            c.need(p1.is_finite() && p1 > 0.0 && p1 <= MAX_TURNS, P1, "0..1000")?;
            c.need(p2.is_nan() || p2 == 0.0 || p2 == 1.0, P2, "0 or 1")?;
            let r = p3.abs();
            c.need(
                p3.is_finite() && r >= LOITER_RADIUS_M.0 && r <= LOITER_RADIUS_M.1,
                P3,
                "0.05..100 m",
            )?;
            c.ignored(P4)?;
            position(c, limits)
        }
        MAV_CMD_NAV_RETURN_TO_LAUNCH => {
            c.frame(frame_ok(item, true))?;
            c.ignored_all(&[P1, P2, P3, P4, P5, P6, P7])
        }
        MAV_CMD_NAV_LAND => {
            c.frame(frame_ok(item, false))?;
            c.ignored(P1)?;
            c.need(p2 == 0.0 || p2.is_nan(), P2, "no precision land")?;
            c.ignored(P3)?;
            c.need(yaw_ok(p4), P4, YAW)?;
            here_or_horizontal(c)?;
            c.ignored(P7)
        }
        MAV_CMD_NAV_TAKEOFF => {
            c.frame(frame_ok(item, false))?;
            // Param 1 is a fixed wing's pitch; 2 and 3 are reserved.
            c.ignored_all(&[P1, P2, P3])?;
            c.need(yaw_ok(p4), P4, YAW)?;
            here_or_horizontal(c)?;
            height(c, limits, true)
        }
        MAV_CMD_NAV_DELAY => {
            c.frame(frame_ok(item, true))?;
            // −1 would mean "use the time-of-day params": no clock of day here.
            c.need(hold(p1), P1, "0..3600 s")?;
            let tod = |v: f32| v.is_nan() || v == 0.0 || v == -1.0;
            c.need(tod(p2), P2, "no time of day")?;
            c.need(tod(p3), P3, "no time of day")?;
            c.need(tod(p4), P4, "no time of day")?;
            c.ignored_all(&[P5, P6, P7])
        }
        MAV_CMD_CONDITION_DELAY => {
            c.frame(frame_ok(item, true))?;
            c.need(hold(p1), P1, "0..3600 s")?;
            c.ignored_all(&[P2, P3, P4, P5, P6, P7])
        }
        MAV_CMD_DO_CHANGE_SPEED => {
            c.frame(frame_ok(item, true))?;
            c.need(p1.is_nan() || whole(p1, 0.0, 3.0), P1, "0..3")?;
            let speed = f64::from(p2);
            let speed_ok = p2 == -1.0
                || p2 == -2.0
                || (p2.is_finite() && p2 > 0.0 && speed <= limits.max_speed_m_s);
            if !speed_ok {
                return Err(if speed.is_finite() && speed > limits.max_speed_m_s {
                    c.refuse(
                        P2,
                        format_args!("{speed:.1} m/s, limit {:.1} m/s", limits.max_speed_m_s),
                    )
                } else {
                    c.refuse(P2, format_args!("{}, > 0 or -1, -2", c.field(P2)))
                });
            }
            c.need(
                p3.is_nan() || p3 == -1.0 || p3 == -2.0 || (0.0..=100.0).contains(&p3),
                P3,
                "0..100, -1, -2",
            )?;
            // Param 4 (relative) and 5..7 are unused; an infinite value is refused like
            // everywhere else (found by the mission_validate fuzz target).
            c.ignored_all(&[P4, P5, P6, P7])
        }
        MAV_CMD_DO_JUMP => {
            c.frame(frame_ok(item, true))?;
            c.need(whole(p1, 0.0, f32::from(u16::MAX)), P1, "0..65535")?;
            c.need(whole(p2, 0.0, MAX_JUMP_REPEAT), P2, "0..1000")?;
            c.ignored_all(&[P3, P4, P5, P6, P7])
        }
        MAV_CMD_CONDITION_YAW => {
            c.frame(frame_ok(item, true))?;
            c.need(
                p1.is_finite() && (0.0..=360.0).contains(&p1),
                P1,
                "0..360 deg",
            )?;
            c.need(
                p2.is_nan() || (p2.is_finite() && (0.0..=MAX_YAW_RATE_DEG_S).contains(&p2)),
                P2,
                "0..360 deg/s",
            )?;
            c.need(
                p3.is_nan() || p3 == -1.0 || p3 == 0.0 || p3 == 1.0,
                P3,
                "-1, 0 or 1",
            )?;
            c.need(p4.is_nan() || p4 == 0.0 || p4 == 1.0, P4, "0 or 1")?;
            c.ignored_all(&[P5, P6, P7])
        }
        MAV_CMD_DO_SET_ROI_LOCATION => {
            c.frame(frame_ok(item, false))?;
            c.ignored_all(&[P1, P2, P3, P4])?;
            horizontal(c)?;
            c.ignored(P7)
        }
        MAV_CMD_DO_SET_ROI => {
            // The deprecated form: param 1 is the ROI mode; NONE (0) and LOCATION (3) only.
            c.need(p1 == 0.0 || p1 == 3.0, P1, "0 or 3")?;
            c.ignored_all(&[P2, P3, P4])?;
            if p1 == 3.0 {
                c.frame(frame_ok(item, false))?;
                horizontal(c)?;
            } else {
                c.frame(frame_ok(item, true))?;
                c.ignored_all(&[P5, P6])?;
            }
            c.ignored(P7)
        }
        MAV_CMD_DO_SET_ROI_NONE | MAV_CMD_DO_LAND_START => {
            c.frame(frame_ok(item, true))?;
            c.ignored_all(&[P1, P2, P3, P4, P5, P6, P7])
        }
        cmd if is_payload_command(cmd) => {
            c.frame(frame_ok(item, true))?;
            c.ignored_all(&[P1, P2, P3, P4, P5, P6, P7])
        }
        _ => Err(c.refuse(
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            format_args!("command {} unsupported", item.command as u32),
        )),
    }
}

fn validate_geo(c: &Check) -> Result<(), Refused> {
    use MavCmd::*;
    let item = c.item;
    let supported = match c.kind {
        PlanKind::Fence => matches!(
            item.command,
            MAV_CMD_NAV_FENCE_RETURN_POINT
                | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
                | MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
                | MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        ),
        PlanKind::Rally => item.command == MAV_CMD_NAV_RALLY_POINT,
        PlanKind::Mission => false,
    };
    if !supported {
        return Err(c.refuse(
            MavMissionResult::MAV_MISSION_UNSUPPORTED,
            format_args!(
                "command {} not for {}",
                item.command as u32,
                c.kind.name().to_lowercase()
            ),
        ));
    }
    c.frame(matches!(item.frame as u32, 0 | 3 | 5 | 6))?;
    // Stored and sent back to every client that downloads the plan: a polygon's vertex
    // count must be a count, a circle's radius a length, and no parameter infinite (found
    // by the mission_validate fuzz target: a vertex with param1 NaN, param2 +Inf was kept).
    let p1 = item.param[0];
    match item.command {
        MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
            c.need(whole(p1, 3.0, MAX_FENCE_VERTICES), P1, "3..64")?
        }
        MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION | MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => c.need(
            p1.is_finite() && p1 > 0.0 && p1 <= MAX_FENCE_RADIUS_M,
            P1,
            "0..100000 m",
        )?,
        _ => c.ignored(P1)?,
    }
    c.ignored_all(&[P2, P3, P4])?;
    // Fence vertices and rally points are not flown to by a mission: any finite altitude.
    horizontal(c)?;
    c.need(item.z.is_finite(), P7, "must be finite")
}

/// True for the items a vehicle flies to (their x/y is a place).
fn flies_to(item: &Item) -> bool {
    use MavCmd::*;
    match item.command {
        MAV_CMD_NAV_WAYPOINT
        | MAV_CMD_NAV_SPLINE_WAYPOINT
        | MAV_CMD_NAV_LOITER_TURNS
        | MAV_CMD_NAV_LOITER_TIME
        | MAV_CMD_NAV_LOITER_UNLIM => true,
        MAV_CMD_NAV_LAND | MAV_CMD_NAV_TAKEOFF => !(reserved64(item.x) && reserved64(item.y)),
        _ => false,
    }
}

/// North/east of home of an item's x/y, m (None for the MISSION frame).
pub fn position_ne_m(item: &Item, home: &LocalFrame) -> Option<[f64; 2]> {
    match frame_class(item.frame) {
        FrameClass::Global => {
            let ned = home.to_ned(GeoPoint {
                lat_deg: item.x,
                lon_deg: item.y,
                alt_amsl_m: home.origin().alt_amsl_m,
            });
            Some([ned[0], ned[1]])
        }
        FrameClass::Local => Some([item.x, item.y]),
        FrameClass::Mission => None,
    }
}

/// What an item is checked against beside itself: the items before it in the upload, the
/// upload's length, and the stored fence.
#[derive(Debug, Clone, Copy)]
pub struct PlanContext<'a> {
    /// The items received so far, in order, all valid.
    pub earlier: &'a [Item],
    /// The upload's item count.
    pub count: u16,
    /// The stored fence's zones (empty: none).
    pub fence: &'a Geofence,
}

/// Check a valid mission item against the plan around it, as PX4's feasibility checker
/// does: the first waypoint (the first item with a position, a take-off's excepted) within
/// `MIS_DIST_1WP` of home, every item and every
/// leg between them inside the geofence (the simple fence and the fence plan's zones), a
/// DO_JUMP's target inside the mission and not itself.
pub fn validate_in_plan(item: &Item, cx: &PlanContext, limits: &Limits) -> Result<(), Refused> {
    let c = Check {
        item,
        kind: PlanKind::Mission,
    };
    if item.command == MavCmd::MAV_CMD_DO_JUMP {
        let target = item.param[0];
        if target >= f32::from(cx.count) || target == f32::from(item.seq) {
            let why = format_args!("jump to {target}, not 0..{} or self", cx.count);
            return Err(c.refuse(P1, why));
        }
        return Ok(());
    }
    if !flies_to(item) {
        return Ok(());
    }
    let home = limits.home_frame();
    let Some(p) = position_ne_m(item, &home) else {
        return Ok(());
    };
    let previous = cx
        .earlier
        .iter()
        .rev()
        .filter(|i| flies_to(i))
        .find_map(|i| position_ne_m(i, &home));
    let d_home = p[0].hypot(p[1]);
    // The first waypoint: the first place flown to that is not the take-off's own.
    let takeoff = |i: &Item| i.command == MavCmd::MAV_CMD_NAV_TAKEOFF;
    let first = !takeoff(item) && !cx.earlier.iter().any(|i| flies_to(i) && !takeoff(i));
    if first && limits.max_first_waypoint_m > 0.0 && d_home > limits.max_first_waypoint_m {
        let far = if d_home >= 10_000.0 {
            format!("{:.0} km", d_home / 1000.0)
        } else {
            format!("{d_home:.0} m")
        };
        let why = format_args!("{far} > MIS_DIST_1WP {:.0}", limits.max_first_waypoint_m);
        return Err(c.refuse(P5, why));
    }
    // The simple fence: the far side of a loiter circle counts.
    let loiter_r = match item.command {
        MavCmd::MAV_CMD_NAV_LOITER_TURNS => f64::from(item.param[2].abs()),
        _ => 0.0,
    };
    if limits.fence_max_horizontal_m > 0.0 && d_home + loiter_r > limits.fence_max_horizontal_m {
        let why = format_args!(
            "{:.1} m out, GF_MAX_HOR_DIST {:.1}",
            d_home + loiter_r,
            limits.fence_max_horizontal_m
        );
        return Err(c.refuse(P5, why));
    }
    if let Some((_, b)) = cx.fence.leg_breach(previous.unwrap_or([0.0, 0.0]), p) {
        let why = match (cx.fence.breach(p), b) {
            (Some(Breach::OutsideInclusion), _) => "outside fence zones".to_string(),
            (Some(Breach::InsideExclusion { index, .. }), _) => {
                format!("in exclusion zone {}", index + 1)
            }
            (None, Breach::OutsideInclusion) => "leg leaves fence zones".to_string(),
            (None, Breach::InsideExclusion { index, .. }) => {
                format!("leg hits exclusion zone {}", index + 1)
            }
        };
        return Err(c.refuse(P5, why));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::flight::geofence::Zone;
    use MavMissionResult::{
        MAV_MISSION_UNSUPPORTED as UNSUPPORTED, MAV_MISSION_UNSUPPORTED_FRAME as BAD_FRAME,
    };
    use mavlink::dialects::common::MavFrame;

    const LIMITS: Limits = Limits {
        max_alt_m: 30.0,
        max_speed_m_s: 5.0,
        home_alt_amsl_m: 488.0,
        home_lat_deg: 47.397742,
        home_lon_deg: 8.545594,
        fence_max_horizontal_m: 0.0,
        fence_max_vertical_m: 0.0,
        max_first_waypoint_m: 900.0,
    };
    const NAN: f32 = f32::NAN;
    const INF: f32 = f32::INFINITY;

    fn item(command: MavCmd, frame: MavFrame, param: [f32; 4], x: f64, y: f64, z: f32) -> Item {
        Item {
            seq: 0,
            frame,
            command,
            current: false,
            autocontinue: true,
            param,
            x,
            y,
            z,
        }
    }

    /// An item of `command` in GLOBAL_RELATIVE_ALT near home at 5 m.
    fn at(command: MavCmd, param: [f32; 4]) -> Item {
        item(
            command,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            param,
            47.3978,
            8.5456,
            5.0,
        )
    }

    /// An item of `command` in the MISSION frame (no position).
    fn bare(command: MavCmd, param: [f32; 4]) -> Item {
        item(command, MavFrame::MAV_FRAME_MISSION, param, 0.0, 0.0, 0.0)
    }

    fn wp(param: [f32; 4], x: f64, y: f64, z: f32) -> Item {
        item(
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            param,
            x,
            y,
            z,
        )
    }

    fn refused(i: Item, kind: PlanKind) -> (MavMissionResult, String) {
        let r = validate(&i, kind, &LIMITS).expect_err("refused");
        assert!(r.text.len() <= refusal::STATUSTEXT_LEN, "{}", r.text);
        (r.code, r.text)
    }

    /// Every refusal path of the item checks: the code and the operator's text.
    #[test]
    fn every_item_refusal_answers_its_code_and_a_text_naming_field_value_and_limit() {
        use MavCmd::*;
        let cases: Vec<(Item, MavMissionResult, &str)> = vec![
            // Waypoint.
            (
                wp([0.0; 4], 47.4, 8.5, 32.0),
                P7,
                "Item 0 refused: 32.0 m, ceiling 30.0 m",
            ),
            (
                wp([0.0; 4], 47.4, 8.5, -2.0),
                P7,
                "Item 0 refused: 2.0 m below home",
            ),
            (
                wp([0.0; 4], 47.4, 8.5, NAN),
                P7,
                "Item 0 refused: alt NaN, must be finite",
            ),
            (
                wp([-1.0, 0.0, 0.0, NAN], 47.4, 8.5, 1.0),
                P1,
                "Item 0 refused: param1 -1, 0..3600 s",
            ),
            (
                wp([NAN, 0.0, 0.0, NAN], 47.4, 8.5, 1.0),
                P1,
                "Item 0 refused: param1 NaN, 0..3600 s",
            ),
            (
                wp([0.0, -0.5, 0.0, NAN], 47.4, 8.5, 1.0),
                P2,
                "Item 0 refused: param2 -0.5, 0..100 m",
            ),
            (
                wp([0.0, 0.0, INF, NAN], 47.4, 8.5, 1.0),
                P3,
                "Item 0 refused: param3 inf, must be finite",
            ),
            (
                wp([0.0, 0.0, 0.0, 400.0], 47.4, 8.5, 1.0),
                P4,
                "Item 0 refused: param4 400, -360..360 or NaN",
            ),
            (
                wp([0.0; 4], 90.5, 8.5, 1.0),
                P5,
                "Item 0 refused: lat 90.5, -90..90",
            ),
            (
                wp([0.0; 4], f64::NAN, 8.5, 1.0),
                P5,
                "Item 0 refused: lat NaN, -90..90",
            ),
            (
                wp([0.0; 4], 47.4, -180.5, 1.0),
                P6,
                "Item 0 refused: lon -180.5, -180..180",
            ),
            (
                item(
                    MAV_CMD_NAV_WAYPOINT,
                    MavFrame::MAV_FRAME_LOCAL_NED,
                    [0.0; 4],
                    20000.0,
                    0.0,
                    -1.0,
                ),
                P5,
                "Item 0 refused: x 20000, -10000..10000 m",
            ),
            (
                item(
                    MAV_CMD_NAV_WAYPOINT,
                    MavFrame::MAV_FRAME_LOCAL_NED,
                    [0.0; 4],
                    0.0,
                    f64::INFINITY,
                    -1.0,
                ),
                P6,
                "Item 0 refused: y inf, -10000..10000 m",
            ),
            (
                bare(MAV_CMD_NAV_WAYPOINT, [0.0; 4]),
                BAD_FRAME,
                "Item 0 refused: frame 2 unsupported",
            ),
            (
                item(
                    MAV_CMD_NAV_WAYPOINT,
                    MavFrame::MAV_FRAME_BODY_NED,
                    [0.0; 4],
                    1.0,
                    1.0,
                    -1.0,
                ),
                BAD_FRAME,
                "Item 0 refused: frame 8 unsupported",
            ),
            // Spline waypoint, loiters.
            (
                at(MAV_CMD_NAV_SPLINE_WAYPOINT, [4000.0, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 4000, 0..3600 s",
            ),
            (
                at(MAV_CMD_NAV_SPLINE_WAYPOINT, [0.0, INF, 0.0, 0.0]),
                P2,
                "Item 0 refused: param2 inf, must be finite",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TIME, [-5.0, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 -5, 0..3600 s",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TIME, [5.0, 0.0, 0.0, INF]),
                P4,
                "Item 0 refused: param4 inf, must be finite",
            ),
            (
                at(MAV_CMD_NAV_LOITER_UNLIM, [INF, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 inf, must be finite",
            ),
            (
                at(MAV_CMD_NAV_LOITER_UNLIM, [0.0, 0.0, 0.0, 500.0]),
                P4,
                "Item 0 refused: param4 500, -360..360 or NaN",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TURNS, [0.0, 0.0, 3.0, 0.0]),
                P1,
                "Item 0 refused: param1 0, 0..1000",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TURNS, [2.0, 0.5, 3.0, 0.0]),
                P2,
                "Item 0 refused: param2 0.5, 0 or 1",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TURNS, [2.0, 1.0, 0.01, 0.0]),
                P3,
                "Item 0 refused: param3 0.01, 0.05..100 m",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TURNS, [2.0, 1.0, 101.0, 0.0]),
                P3,
                "Item 0 refused: param3 101, 0.05..100 m",
            ),
            (
                at(MAV_CMD_NAV_LOITER_TURNS, [2.0, 1.0, 3.0, INF]),
                P4,
                "Item 0 refused: param4 inf, must be finite",
            ),
            // Return, land, take-off.
            (
                bare(MAV_CMD_NAV_RETURN_TO_LAUNCH, [INF, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 inf, must be finite",
            ),
            (
                item(
                    MAV_CMD_NAV_RETURN_TO_LAUNCH,
                    MavFrame::MAV_FRAME_MISSION,
                    [0.0; 4],
                    0.0,
                    0.0,
                    INF,
                ),
                P7,
                "Item 0 refused: z inf, must be finite",
            ),
            (
                at(MAV_CMD_NAV_LAND, [0.0, 1.0, 0.0, NAN]),
                P2,
                "Item 0 refused: param2 1, no precision land",
            ),
            (
                at(MAV_CMD_NAV_LAND, [INF, 0.0, 0.0, NAN]),
                P1,
                "Item 0 refused: param1 inf, must be finite",
            ),
            (
                at(MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, 720.0]),
                P4,
                "Item 0 refused: param4 720, -360..360 or NaN",
            ),
            (
                item(
                    MAV_CMD_NAV_LAND,
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    [0.0; 4],
                    47.0,
                    200.0,
                    NAN,
                ),
                P6,
                "Item 0 refused: lon 200, -180..180",
            ),
            (
                item(
                    MAV_CMD_NAV_TAKEOFF,
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    [NAN, 0.0, 0.0, NAN],
                    0.0,
                    0.0,
                    0.0,
                ),
                P7,
                "Item 0 refused: 0.0 m, must be above home",
            ),
            (
                item(
                    MAV_CMD_NAV_TAKEOFF,
                    MavFrame::MAV_FRAME_GLOBAL,
                    [NAN, 0.0, 0.0, NAN],
                    0.0,
                    0.0,
                    487.0,
                ),
                P7,
                "Item 0 refused: 1.0 m below home",
            ),
            (
                item(
                    MAV_CMD_NAV_TAKEOFF,
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    [0.0, INF, 0.0, NAN],
                    0.0,
                    0.0,
                    2.0,
                ),
                P2,
                "Item 0 refused: param2 inf, must be finite",
            ),
            (
                item(
                    MAV_CMD_NAV_TAKEOFF,
                    MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                    [0.0, 0.0, 0.0, 400.0],
                    0.0,
                    0.0,
                    2.0,
                ),
                P4,
                "Item 0 refused: param4 400, -360..360 or NaN",
            ),
            (
                bare(MAV_CMD_NAV_TAKEOFF, [0.0; 4]),
                BAD_FRAME,
                "Item 0 refused: frame 2 unsupported",
            ),
            // Delays and speed.
            (
                bare(MAV_CMD_NAV_DELAY, [-1.0, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 -1, 0..3600 s",
            ),
            (
                bare(MAV_CMD_NAV_DELAY, [1.0, 12.0, 0.0, 0.0]),
                P2,
                "Item 0 refused: param2 12, no time of day",
            ),
            (
                bare(MAV_CMD_NAV_DELAY, [1.0, 0.0, 30.0, 0.0]),
                P3,
                "Item 0 refused: param3 30, no time of day",
            ),
            (
                bare(MAV_CMD_NAV_DELAY, [1.0, 0.0, 0.0, 5.0]),
                P4,
                "Item 0 refused: param4 5, no time of day",
            ),
            (
                bare(MAV_CMD_CONDITION_DELAY, [4000.0, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 4000, 0..3600 s",
            ),
            (
                bare(MAV_CMD_DO_CHANGE_SPEED, [1.5, 2.0, -1.0, 0.0]),
                P1,
                "Item 0 refused: param1 1.5, 0..3",
            ),
            (
                bare(MAV_CMD_DO_CHANGE_SPEED, [1.0, 6.0, -1.0, 0.0]),
                P2,
                "Item 0 refused: 6.0 m/s, limit 5.0 m/s",
            ),
            (
                bare(MAV_CMD_DO_CHANGE_SPEED, [1.0, 0.0, -1.0, 0.0]),
                P2,
                "Item 0 refused: param2 0, > 0 or -1, -2",
            ),
            (
                bare(MAV_CMD_DO_CHANGE_SPEED, [1.0, 2.0, 101.0, 0.0]),
                P3,
                "Item 0 refused: param3 101, 0..100, -1, -2",
            ),
            (
                bare(MAV_CMD_DO_CHANGE_SPEED, [1.0, 2.0, -1.0, INF]),
                P4,
                "Item 0 refused: param4 inf, must be finite",
            ),
            // Jump, yaw, ROI.
            (
                bare(MAV_CMD_DO_JUMP, [1.5, 2.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 1.5, 0..65535",
            ),
            (
                bare(MAV_CMD_DO_JUMP, [1.0, 1001.0, 0.0, 0.0]),
                P2,
                "Item 0 refused: param2 1001, 0..1000",
            ),
            (
                bare(MAV_CMD_DO_JUMP, [1.0, -1.0, 0.0, 0.0]),
                P2,
                "Item 0 refused: param2 -1, 0..1000",
            ),
            (
                bare(MAV_CMD_CONDITION_YAW, [400.0, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 400, 0..360 deg",
            ),
            (
                bare(MAV_CMD_CONDITION_YAW, [90.0, -5.0, 0.0, 0.0]),
                P2,
                "Item 0 refused: param2 -5, 0..360 deg/s",
            ),
            (
                bare(MAV_CMD_CONDITION_YAW, [90.0, 0.0, 2.0, 0.0]),
                P3,
                "Item 0 refused: param3 2, -1, 0 or 1",
            ),
            (
                bare(MAV_CMD_CONDITION_YAW, [90.0, 0.0, 1.0, 0.5]),
                P4,
                "Item 0 refused: param4 0.5, 0 or 1",
            ),
            (
                bare(MAV_CMD_DO_SET_ROI_LOCATION, [0.0; 4]),
                BAD_FRAME,
                "Item 0 refused: frame 2 unsupported",
            ),
            (
                at(MAV_CMD_DO_SET_ROI_LOCATION, [INF, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 inf, must be finite",
            ),
            (
                at(MAV_CMD_DO_SET_ROI, [1.0, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 1, 0 or 3",
            ),
            (
                item(
                    MAV_CMD_DO_SET_ROI,
                    MavFrame::MAV_FRAME_GLOBAL,
                    [3.0, 0.0, 0.0, 0.0],
                    95.0,
                    8.0,
                    0.0,
                ),
                P5,
                "Item 0 refused: lat 95, -90..90",
            ),
            (
                bare(MAV_CMD_DO_SET_ROI_NONE, [INF, 0.0, 0.0, 0.0]),
                P1,
                "Item 0 refused: param1 inf, must be finite",
            ),
            (
                bare(MAV_CMD_DO_LAND_START, [0.0, 0.0, INF, 0.0]),
                P3,
                "Item 0 refused: param3 inf, must be finite",
            ),
            (
                bare(MAV_CMD_IMAGE_START_CAPTURE, [0.0, 0.0, 0.0, INF]),
                P4,
                "Item 0 refused: param4 inf, must be finite",
            ),
            (
                item(
                    MAV_CMD_DO_GRIPPER,
                    MavFrame::MAV_FRAME_BODY_FRD,
                    [1.0, 0.0, 0.0, 0.0],
                    0.0,
                    0.0,
                    0.0,
                ),
                BAD_FRAME,
                "Item 0 refused: frame 12 unsupported",
            ),
            // Commands this vehicle does not fly.
            (
                at(MAV_CMD_NAV_VTOL_TAKEOFF, [0.0; 4]),
                UNSUPPORTED,
                "Item 0 refused: command 84 unsupported",
            ),
            (
                at(MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, [5.0, 0.0, 0.0, 0.0]),
                UNSUPPORTED,
                "Item 0 refused: command 5003 unsupported",
            ),
        ];
        for (i, code, text) in cases {
            assert_eq!(
                refused(i, PlanKind::Mission),
                (code, text.to_string()),
                "{i:?}"
            );
        }
    }

    #[test]
    fn every_fence_and_rally_item_refusal_answers_its_code_and_text() {
        use MavCmd::*;
        let f = |command, param, x: f64, z: f32| {
            item(command, MavFrame::MAV_FRAME_GLOBAL, param, x, 8.5, z)
        };
        let cases: Vec<(Item, PlanKind, MavMissionResult, &str)> = vec![
            (
                f(MAV_CMD_NAV_WAYPOINT, [0.0; 4], 47.4, 1.0),
                PlanKind::Fence,
                UNSUPPORTED,
                "Fence item 0 refused: command 16 not for fence",
            ),
            (
                f(
                    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                    [5.0, 0.0, 0.0, 0.0],
                    47.4,
                    0.0,
                ),
                PlanKind::Rally,
                UNSUPPORTED,
                "Rally item 0 refused: command 5003 not for rally",
            ),
            (
                item(
                    MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                    MavFrame::MAV_FRAME_LOCAL_NED,
                    [5.0, 0.0, 0.0, 0.0],
                    1.0,
                    1.0,
                    0.0,
                ),
                PlanKind::Fence,
                BAD_FRAME,
                "Fence item 0 refused: frame 1 unsupported",
            ),
            (
                f(
                    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    [2.0, 0.0, 0.0, 0.0],
                    47.4,
                    0.0,
                ),
                PlanKind::Fence,
                P1,
                "Fence item 0 refused: param1 2, 3..64",
            ),
            (
                f(
                    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                    [4.5, 0.0, 0.0, 0.0],
                    47.4,
                    0.0,
                ),
                PlanKind::Fence,
                P1,
                "Fence item 0 refused: param1 4.5, 3..64",
            ),
            (
                f(
                    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                    [0.0, 0.0, 0.0, 0.0],
                    47.4,
                    0.0,
                ),
                PlanKind::Fence,
                P1,
                "Fence item 0 refused: param1 0, 0..100000 m",
            ),
            (
                f(
                    MAV_CMD_NAV_FENCE_RETURN_POINT,
                    [INF, 0.0, 0.0, 0.0],
                    47.4,
                    0.0,
                ),
                PlanKind::Fence,
                P1,
                "Fence item 0 refused: param1 inf, must be finite",
            ),
            (
                f(
                    MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                    [5.0, INF, 0.0, 0.0],
                    47.4,
                    0.0,
                ),
                PlanKind::Fence,
                P2,
                "Fence item 0 refused: param2 inf, must be finite",
            ),
            (
                f(MAV_CMD_NAV_RALLY_POINT, [0.0, 0.0, -INF, 0.0], 47.4, 0.0),
                PlanKind::Rally,
                P3,
                "Rally item 0 refused: param3 -inf, must be finite",
            ),
            (
                f(MAV_CMD_NAV_RALLY_POINT, [0.0; 4], 95.0, 0.0),
                PlanKind::Rally,
                P5,
                "Rally item 0 refused: lat 95, -90..90",
            ),
            (
                f(MAV_CMD_NAV_RALLY_POINT, [0.0; 4], 47.4, NAN),
                PlanKind::Rally,
                P7,
                "Rally item 0 refused: alt NaN, must be finite",
            ),
        ];
        for (i, kind, code, text) in cases {
            assert_eq!(refused(i, kind), (code, text.to_string()), "{i:?}");
        }
    }

    #[test]
    fn px4_and_qgc_items_pass_and_reserved_params_are_ignored() {
        use MavCmd::*;
        let ok = |i: Item| assert_eq!(validate(&i, PlanKind::Mission, &LIMITS), Ok(()), "{i:?}");
        ok(wp([0.5, 1.0, 0.0, NAN], 47.39, 8.54, 10.0));
        // A non-zero reserved param (QGC's take-off pitch, a fixed wing's pass radius).
        ok(item(
            MAV_CMD_NAV_TAKEOFF,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [15.0, 1.0, 2.0, NAN],
            0.0,
            0.0,
            2.5,
        ));
        ok(wp([0.0, 0.0, 3.0, 90.0], 47.39, 8.54, 3.0));
        ok(bare(MAV_CMD_DO_CHANGE_SPEED, [1.0, 2.0, -1.0, 0.0]));
        ok(item(
            MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [0.0; 4],
            47.0,
            0.0,
            0.0,
        ));
        ok(bare(MAV_CMD_NAV_DELAY, [5.0, -1.0, -1.0, -1.0]));
        ok(bare(MAV_CMD_CONDITION_DELAY, [5.0, 0.0, 0.0, 0.0]));
        ok(bare(MAV_CMD_DO_JUMP, [1.0, 2.0, 0.0, 0.0]));
        ok(bare(MAV_CMD_CONDITION_YAW, [90.0, 30.0, -1.0, 1.0]));
        ok(at(MAV_CMD_DO_SET_ROI_LOCATION, [0.0; 4]));
        ok(at(MAV_CMD_DO_SET_ROI, [3.0, 0.0, 0.0, 0.0]));
        ok(bare(MAV_CMD_DO_SET_ROI, [0.0; 4]));
        ok(bare(MAV_CMD_DO_SET_ROI_NONE, [0.0; 4]));
        ok(bare(MAV_CMD_DO_LAND_START, [0.0; 4]));
        ok(at(MAV_CMD_NAV_LOITER_TIME, [10.0, 1.0, 5.0, 0.0]));
        ok(at(MAV_CMD_NAV_LOITER_UNLIM, [0.0, 0.0, 5.0, NAN]));
        ok(at(MAV_CMD_NAV_SPLINE_WAYPOINT, [1.0, 0.0, 0.0, 0.0]));
        for cmd in [
            MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
            MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE,
            MAV_CMD_IMAGE_START_CAPTURE,
            MAV_CMD_IMAGE_STOP_CAPTURE,
            MAV_CMD_VIDEO_START_CAPTURE,
            MAV_CMD_VIDEO_STOP_CAPTURE,
            MAV_CMD_DO_SET_CAM_TRIGG_DIST,
            MAV_CMD_DO_TRIGGER_CONTROL,
            MAV_CMD_DO_GRIPPER,
            MAV_CMD_DO_WINCH,
            MAV_CMD_DO_SET_SERVO,
            MAV_CMD_DO_SET_RELAY,
        ] {
            ok(bare(cmd, [1.0, 2.0, 3.0, 4.0]));
        }
    }

    fn in_plan(
        i: &Item,
        earlier: &[Item],
        count: u16,
        fence: &Geofence,
        l: &Limits,
    ) -> Result<(), Refused> {
        let cx = PlanContext {
            earlier,
            count,
            fence,
        };
        validate_in_plan(i, &cx, l)
    }

    /// North/east of home, m, as a GLOBAL_RELATIVE_ALT waypoint at 2 m.
    fn wp_ne(seq: u16, n: f64, e: f64) -> Item {
        let p = LIMITS.home_frame().to_geo([n, e, -2.0]);
        Item {
            seq,
            ..wp([0.0; 4], p.lat_deg, p.lon_deg, 2.0)
        }
    }

    #[test]
    fn a_first_waypoint_beyond_mis_dist_1wp_or_at_latitude_zero_is_refused_naming_it() {
        let none = Geofence::default();
        let far = wp_ne(1, 10_000.0, 0.0);
        let r = in_plan(&far, &[], 3, &none, &LIMITS).expect_err("10 km");
        assert_eq!(
            (r.code, r.text.as_str()),
            (P5, "Item 1 refused: 10 km > MIS_DIST_1WP 900")
        );
        let zero = Item {
            seq: 1,
            ..wp([0.0; 4], 0.0, 0.0, 2.0)
        };
        let r = in_plan(&zero, &[], 3, &none, &LIMITS).expect_err("latitude 0");
        assert_eq!(r.code, P5);
        assert!(
            r.text.starts_with("Item 1 refused: ") && r.text.ends_with(" km > MIS_DIST_1WP 900"),
            "{}",
            r.text
        );
        // A take-off at home before it does not make it the second.
        let takeoff = Item {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            seq: 0,
            ..wp_ne(0, 0.0, 0.0)
        };
        let r = in_plan(&far, &[takeoff], 3, &none, &LIMITS).expect_err("after a take-off");
        assert_eq!(r.text, "Item 1 refused: 10 km > MIS_DIST_1WP 900");
        // Only the first: later legs may go on (MIS_DIST_WPS is not checked).
        let near = wp_ne(1, 5.0, 0.0);
        assert_eq!(
            in_plan(&wp_ne(2, 950.0, 0.0), &[near], 3, &none, &LIMITS),
            Ok(())
        );
        // 0 turns the check off.
        let off = Limits {
            max_first_waypoint_m: 0.0,
            ..LIMITS
        };
        assert_eq!(in_plan(&far, &[], 3, &none, &off), Ok(()));
    }

    #[test]
    fn items_and_legs_outside_the_fence_are_refused_naming_the_zone() {
        let square = |inclusion, half: f64, c: [f64; 2]| Zone::Polygon {
            inclusion,
            vertices_ne_m: vec![
                [c[0] - half, c[1] - half],
                [c[0] - half, c[1] + half],
                [c[0] + half, c[1] + half],
                [c[0] + half, c[1] - half],
            ],
        };
        let fence = Geofence::new(vec![
            square(true, 4.0, [0.0, 0.0]),
            square(false, 0.5, [2.0, 0.0]),
        ]);
        let refuse = |i: &Item, earlier: &[Item]| {
            let r = in_plan(i, earlier, 9, &fence, &LIMITS).expect_err("refused");
            (r.code, r.text)
        };
        assert_eq!(
            refuse(&wp_ne(1, 6.0, 0.0), &[]),
            (P5, "Item 1 refused: outside fence zones".into())
        );
        assert_eq!(
            refuse(&wp_ne(1, 2.0, 0.2), &[]),
            (P5, "Item 1 refused: in exclusion zone 2".into())
        );
        // Both ends inside, the leg across the exclusion square.
        assert_eq!(
            refuse(&wp_ne(2, 3.5, 0.0), &[wp_ne(1, 0.5, 0.0)]),
            (P5, "Item 2 refused: leg hits exclusion zone 2".into())
        );
        assert_eq!(
            in_plan(
                &wp_ne(2, 3.5, 2.0),
                &[wp_ne(1, 0.5, 2.0)],
                9,
                &fence,
                &LIMITS
            ),
            Ok(())
        );
        // Both ends inside a notched inclusion polygon, the leg across the notch: refused.
        let notch = Geofence::new(vec![Zone::Polygon {
            inclusion: true,
            vertices_ne_m: vec![
                [0.0, 0.0],
                [0.0, 4.0],
                [4.0, 4.0],
                [4.0, 3.0],
                [1.0, 2.0],
                [4.0, 1.0],
                [4.0, 0.0],
            ],
        }]);
        let r = in_plan(
            &wp_ne(2, 3.5, 3.5),
            &[wp_ne(1, 3.5, 0.5)],
            9,
            &notch,
            &LIMITS,
        )
        .expect_err("leaves");
        assert_eq!(
            (r.code, r.text.as_str()),
            (P5, "Item 2 refused: leg leaves fence zones")
        );
        // The simple fence names its parameter.
        let simple = Limits {
            fence_max_horizontal_m: 5.0,
            ..LIMITS
        };
        let r =
            in_plan(&wp_ne(1, 6.0, 0.0), &[], 9, &Geofence::default(), &simple).expect_err("out");
        assert_eq!(
            (r.code, r.text.as_str()),
            (P5, "Item 1 refused: 6.0 m out, GF_MAX_HOR_DIST 5.0")
        );
    }

    #[test]
    fn a_jump_to_itself_or_beyond_the_mission_is_refused() {
        let jump = |seq, target| Item {
            seq,
            ..bare(MavCmd::MAV_CMD_DO_JUMP, [target, 1.0, 0.0, 0.0])
        };
        let none = Geofence::default();
        let r = in_plan(&jump(3, 7.0), &[], 5, &none, &LIMITS).expect_err("beyond");
        assert_eq!(
            (r.code, r.text.as_str()),
            (P1, "Item 3 refused: jump to 7, not 0..5 or self")
        );
        assert_eq!(
            in_plan(&jump(3, 3.0), &[], 5, &none, &LIMITS).map_err(|r| r.code),
            Err(P1)
        );
        assert_eq!(in_plan(&jump(3, 1.0), &[], 5, &none, &LIMITS), Ok(()));
    }

    /// Found by the mission_validate fuzz target: MAV_CMD_DO_CHANGE_SPEED kept z = +Inf.
    #[test]
    fn change_speed_refuses_infinite_unused_coordinates_and_keeps_nan() {
        let fuzzed = item(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [f32::NAN, 1.838_473_2e-35, -2.0, 0.0],
            0.0,
            2.56e-5,
            f32::INFINITY,
        );
        assert_eq!(refused(fuzzed, PlanKind::Mission).0, P7);
        let mavsdk = Item {
            frame: MavFrame::MAV_FRAME_MISSION,
            param: [1.0, 2.5, -1.0, 0.0],
            z: f32::NAN,
            ..fuzzed
        };
        assert_eq!(validate(&mavsdk, PlanKind::Mission, &LIMITS), Ok(()));
        for (x, y, code) in [(f64::INFINITY, 0.0, P5), (0.0, f64::NEG_INFINITY, P6)] {
            assert_eq!(refused(Item { x, y, ..mavsdk }, PlanKind::Mission).0, code);
        }
    }

    /// Found by the mission_validate fuzz target: a polygon vertex with a NaN vertex count
    /// and an infinite param2 was accepted and stored.
    #[test]
    fn fence_items_need_a_vertex_count_or_radius_and_no_infinite_parameter() {
        let fuzzed = item(
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            MavFrame::MAV_FRAME_GLOBAL,
            [f32::NAN, f32::INFINITY, 4.136_799e-25, 5.0],
            0.0,
            0.0,
            10.0,
        );
        assert_eq!(refused(fuzzed, PlanKind::Fence).0, P1);
        let count = |n: f32| Item {
            param: [n, 0.0, 0.0, 0.0],
            ..fuzzed
        };
        assert_eq!(validate(&count(4.0), PlanKind::Fence, &LIMITS), Ok(()));
        assert_eq!(validate(&count(3.0), PlanKind::Fence, &LIMITS), Ok(()));
        for bad in [2.0, 4.5, 65.0, f32::INFINITY] {
            assert_eq!(refused(count(bad), PlanKind::Fence).0, P1, "{bad}");
        }
        let circle = |r: f32| Item {
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            param: [r, 0.0, 0.0, 0.0],
            ..fuzzed
        };
        assert_eq!(validate(&circle(25.0), PlanKind::Fence, &LIMITS), Ok(()));
        for bad in [0.0, -5.0, f32::NAN, f32::INFINITY] {
            assert_eq!(refused(circle(bad), PlanKind::Fence).0, P1, "{bad}");
        }
    }
}
