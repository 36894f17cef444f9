//! Item validation: which commands and frames this autopilot flies, and the parameter
//! ranges it accepts (mavlink.md §5 "Command parameters" and MAV_MISSION_RESULT codes).
//!
//! "Reserved" means 0 or NaN; anything else is answered with that parameter's
//! `MAV_MISSION_INVALID_PARAMn`. x → `INVALID_PARAM5_X`, y → `INVALID_PARAM6_Y`,
//! z → `INVALID_PARAM7`.

use mavlink::dialects::common::{MavCmd, MavMissionResult};

use super::item::{FrameClass, Item, PlanKind, frame_class};
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};

use MavMissionResult::{
    MAV_MISSION_INVALID_PARAM1 as P1, MAV_MISSION_INVALID_PARAM2 as P2,
    MAV_MISSION_INVALID_PARAM3 as P3, MAV_MISSION_INVALID_PARAM4 as P4,
    MAV_MISSION_INVALID_PARAM5_X as P5, MAV_MISSION_INVALID_PARAM6_Y as P6,
    MAV_MISSION_INVALID_PARAM7 as P7,
};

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
}

/// Where an item that passed [`validate`] would take the vehicle outside the geofence: the
/// code to answer with (MAV_MISSION_INVALID_PARAM5_X for the distance, INVALID_PARAM7 for the
/// height; the common dialect of rust-mavlink 0.21 and pymavlink 2.4.50 has no
/// MAV_MISSION_NOT_FEASIBLE yet) and the operator's message.
pub fn outside_fence(item: &Item, limits: &Limits) -> Option<(MavMissionResult, String)> {
    let positional = matches!(
        item.command,
        MavCmd::MAV_CMD_NAV_WAYPOINT
            | MavCmd::MAV_CMD_NAV_LOITER_TURNS
            | MavCmd::MAV_CMD_NAV_LAND
            | MavCmd::MAV_CMD_NAV_TAKEOFF
    );
    if !positional || limits.fence_max_horizontal_m <= 0.0 {
        return None;
    }
    if reserved64(item.x) && reserved64(item.y) {
        return None;
    }
    let (n, e) = match frame_class(item.frame) {
        FrameClass::Global => {
            let frame = LocalFrame::new(GeoPoint {
                lat_deg: limits.home_lat_deg,
                lon_deg: limits.home_lon_deg,
                alt_amsl_m: limits.home_alt_amsl_m,
            });
            let ned = frame.to_ned(GeoPoint {
                lat_deg: item.x,
                lon_deg: item.y,
                alt_amsl_m: limits.home_alt_amsl_m,
            });
            (ned[0], ned[1])
        }
        FrameClass::Local => (item.x, item.y),
        FrameClass::Mission => return None,
    };
    let d = n.hypot(e);
    let item_r = match item.command {
        // The loiter circle's far side counts.
        MavCmd::MAV_CMD_NAV_LOITER_TURNS => f64::from(item.param[2].abs()),
        _ => 0.0,
    };
    (d + item_r > limits.fence_max_horizontal_m).then(|| {
        (
            P5,
            format!(
                "item {}: {:.1} m from home, fence {:.1} m",
                item.seq,
                d + item_r,
                limits.fence_max_horizontal_m
            ),
        )
    })
}

/// The operator's message for an item [`validate`] refused with `code` because it asks for
/// more than the vehicle's limits (the flight envelope): a height above the ceiling or a
/// speed above the highest. None for the other refusals (malformed items).
pub fn limit_text(item: &Item, limits: &Limits, code: MavMissionResult) -> Option<String> {
    let positional = matches!(
        item.command,
        MavCmd::MAV_CMD_NAV_WAYPOINT
            | MavCmd::MAV_CMD_NAV_LOITER_TURNS
            | MavCmd::MAV_CMD_NAV_TAKEOFF
    );
    if code == P7 && positional && item.z.is_finite() {
        let h = takeoff_height_m(item, limits);
        let ceiling = limits.ceiling_m();
        if h > ceiling {
            return Some(format!(
                "item {}: {h:.1} m above the {ceiling:.1} m limit",
                item.seq
            ));
        }
        if h < 0.0 {
            return Some(format!("item {}: {:.1} m below home", item.seq, -h));
        }
    }
    let speed = f64::from(item.param[1]);
    if code == P2
        && item.command == MavCmd::MAV_CMD_DO_CHANGE_SPEED
        && speed.is_finite()
        && speed > limits.max_speed_m_s
    {
        return Some(format!(
            "item {}: {speed:.1} m/s, limit {:.1} m/s",
            item.seq, limits.max_speed_m_s
        ));
    }
    None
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

/// Check one item of a `kind` plan. `Ok(())` or the MAV_MISSION_RESULT to answer with.
pub fn validate(item: &Item, kind: PlanKind, limits: &Limits) -> Result<(), MavMissionResult> {
    match kind {
        PlanKind::Mission => validate_mission(item, limits),
        PlanKind::Fence | PlanKind::Rally => validate_geo(item, kind),
    }
}

fn ok_if(cond: bool, code: MavMissionResult) -> Result<(), MavMissionResult> {
    if cond { Ok(()) } else { Err(code) }
}

fn reserved32(v: f32) -> bool {
    v == 0.0 || v.is_nan()
}

fn reserved64(v: f64) -> bool {
    v == 0.0 || v.is_nan()
}

fn yaw_ok(v: f32) -> bool {
    v.is_nan() || (v.is_finite() && v.abs() <= MAX_YAW_DEG)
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
fn horizontal(item: &Item) -> Result<(), MavMissionResult> {
    match frame_class(item.frame) {
        FrameClass::Global => {
            ok_if(item.x.is_finite() && item.x.abs() <= 90.0, P5)?;
            ok_if(item.y.is_finite() && item.y.abs() <= 180.0, P6)
        }
        FrameClass::Local => {
            ok_if(item.x.is_finite() && item.x.abs() <= MAX_LOCAL_M, P5)?;
            ok_if(item.y.is_finite() && item.y.abs() <= MAX_LOCAL_M, P6)
        }
        // Not reached: positional commands never accept MAV_FRAME_MISSION.
        FrameClass::Mission => Ok(()),
    }
}

/// The full position check: x/y as `horizontal`, and z a height above home the vehicle can
/// fly: within [0, `limits.max_alt_m`] (a huge or negative altitude is refused, not flown).
fn position(item: &Item, limits: &Limits) -> Result<(), MavMissionResult> {
    horizontal(item)?;
    let h = takeoff_height_m(item, limits);
    ok_if(
        item.z.is_finite() && h.is_finite() && (0.0..=limits.ceiling_m()).contains(&h),
        P7,
    )
}

/// LAND / TAKEOFF: x = y = 0 (or NaN) means "here"; otherwise a real position.
fn here_or_horizontal(item: &Item) -> Result<(), MavMissionResult> {
    if reserved64(item.x) && reserved64(item.y) {
        Ok(())
    } else {
        horizontal(item)
    }
}

fn xyz_reserved(item: &Item) -> Result<(), MavMissionResult> {
    ok_if(reserved64(item.x), P5)?;
    ok_if(reserved64(item.y), P6)?;
    ok_if(reserved32(item.z), P7)
}

/// Take-off height above home for the item's frame, m.
fn takeoff_height_m(item: &Item, limits: &Limits) -> f64 {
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

fn validate_mission(item: &Item, limits: &Limits) -> Result<(), MavMissionResult> {
    let [p1, p2, p3, p4] = item.param;
    let unsupported_frame = MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME;
    match item.command {
        MavCmd::MAV_CMD_NAV_WAYPOINT => {
            ok_if(frame_ok(item, false), unsupported_frame)?;
            ok_if(p1.is_finite() && (0.0..=MAX_HOLD_S).contains(&p1), P1)?;
            ok_if(
                p2.is_nan() || (p2.is_finite() && (0.0..=MAX_ACCEPTANCE_M).contains(&p2)),
                P2,
            )?;
            ok_if(reserved32(p3), P3)?;
            ok_if(yaw_ok(p4), P4)?;
            position(item, limits)
        }
        MavCmd::MAV_CMD_NAV_LOITER_TURNS => {
            ok_if(frame_ok(item, false), unsupported_frame)?;
            ok_if(p1.is_finite() && p1 > 0.0 && p1 <= MAX_TURNS, P1)?;
            ok_if(p2.is_nan() || p2 == 0.0 || p2 == 1.0, P2)?;
            let r = p3.abs();
            ok_if(
                p3.is_finite() && r >= LOITER_RADIUS_M.0 && r <= LOITER_RADIUS_M.1,
                P3,
            )?;
            ok_if(p4.is_nan() || p4.is_finite(), P4)?;
            position(item, limits)
        }
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => {
            ok_if(frame_ok(item, true), unsupported_frame)?;
            ok_if(reserved32(p1), P1)?;
            ok_if(reserved32(p2), P2)?;
            ok_if(reserved32(p3), P3)?;
            ok_if(reserved32(p4), P4)?;
            xyz_reserved(item)
        }
        MavCmd::MAV_CMD_NAV_LAND => {
            ok_if(frame_ok(item, false), unsupported_frame)?;
            ok_if(p1.is_nan() || (p1.is_finite() && p1 >= 0.0), P1)?;
            // Precision landing: this vehicle has none, only mode 0 (disabled).
            ok_if(reserved32(p2), P2)?;
            ok_if(reserved32(p3), P3)?;
            ok_if(yaw_ok(p4), P4)?;
            here_or_horizontal(item)?;
            ok_if(item.z.is_nan() || item.z.is_finite(), P7)
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => {
            ok_if(frame_ok(item, false), unsupported_frame)?;
            ok_if(p1.is_nan() || p1.is_finite(), P1)?;
            ok_if(reserved32(p2), P2)?;
            ok_if(reserved32(p3), P3)?;
            ok_if(yaw_ok(p4), P4)?;
            here_or_horizontal(item)?;
            let h = takeoff_height_m(item, limits);
            ok_if(h.is_finite() && h > 0.0 && h <= limits.ceiling_m(), P7)
        }
        MavCmd::MAV_CMD_NAV_DELAY => {
            ok_if(frame_ok(item, true), unsupported_frame)?;
            // −1 would mean "use the time-of-day params": no clock of day here.
            ok_if(p1.is_finite() && (0.0..=MAX_HOLD_S).contains(&p1), P1)?;
            let tod = |v: f32| v.is_nan() || v == 0.0 || v == -1.0;
            ok_if(tod(p2), P2)?;
            ok_if(tod(p3), P3)?;
            ok_if(tod(p4), P4)?;
            xyz_reserved(item)
        }
        MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
            ok_if(frame_ok(item, true), unsupported_frame)?;
            ok_if(
                p1.is_nan() || (p1.fract() == 0.0 && (0.0..=3.0).contains(&p1)),
                P1,
            )?;
            let speed_ok = p2 == -1.0
                || p2 == -2.0
                || (p2.is_finite() && p2 > 0.0 && f64::from(p2) <= limits.max_speed_m_s);
            ok_if(speed_ok, P2)?;
            ok_if(
                p3.is_nan() || p3 == -1.0 || p3 == -2.0 || (0.0..=100.0).contains(&p3),
                P3,
            )?;
            ok_if(reserved32(p4), P4)?;
            // Params 5..7 are unused here; clients send 0 or NaN, and an infinite value is
            // refused like everywhere else (found by the mission_validate fuzz target).
            ok_if(!item.x.is_infinite(), P5)?;
            ok_if(!item.y.is_infinite(), P6)?;
            ok_if(!item.z.is_infinite(), P7)
        }
        _ => Err(MavMissionResult::MAV_MISSION_UNSUPPORTED),
    }
}

fn validate_geo(item: &Item, kind: PlanKind) -> Result<(), MavMissionResult> {
    let supported = match kind {
        PlanKind::Fence => matches!(
            item.command,
            MavCmd::MAV_CMD_NAV_FENCE_RETURN_POINT
                | MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
                | MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
                | MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        ),
        PlanKind::Rally => item.command == MavCmd::MAV_CMD_NAV_RALLY_POINT,
        PlanKind::Mission => false,
    };
    ok_if(supported, MavMissionResult::MAV_MISSION_UNSUPPORTED)?;
    ok_if(
        matches!(item.frame as u32, 0 | 3 | 5 | 6),
        MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME,
    )?;
    // Stored and sent back to every client that downloads the plan: a polygon's vertex
    // count must be a count, a circle's radius a length, and no parameter infinite (found
    // by the mission_validate fuzz target: a vertex with param1 NaN, param2 +Inf was kept).
    let [p1, p2, p3, p4] = item.param;
    let not_inf = |v: f32| !v.is_infinite();
    match item.command {
        MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        | MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION => ok_if(
            p1.is_finite() && p1.fract() == 0.0 && (3.0..=MAX_FENCE_VERTICES).contains(&p1),
            P1,
        )?,
        MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION | MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
            ok_if(p1.is_finite() && p1 > 0.0 && p1 <= MAX_FENCE_RADIUS_M, P1)?
        }
        _ => ok_if(not_inf(p1), P1)?,
    }
    ok_if(not_inf(p2), P2)?;
    ok_if(not_inf(p3), P3)?;
    ok_if(not_inf(p4), P4)?;
    // Fence vertices and rally points are not flown to by a mission: any finite altitude.
    horizontal(item)?;
    ok_if(item.z.is_finite(), P7)
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::MavFrame;

    const LIMITS: Limits = Limits {
        max_alt_m: 30.0,
        max_speed_m_s: 5.0,
        home_alt_amsl_m: 488.0,
        home_lat_deg: 47.397742,
        home_lon_deg: 8.545594,
        fence_max_horizontal_m: 0.0,
        fence_max_vertical_m: 0.0,
    };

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

    fn check(i: Item) -> Result<(), MavMissionResult> {
        validate(&i, PlanKind::Mission, &LIMITS)
    }

    #[test]
    fn items_beyond_the_envelope_are_refused_with_a_message_naming_the_limit() {
        let high = wp([0.0; 4], 47.4, 8.5, 32.0);
        assert_eq!(check(high), Err(P7));
        assert_eq!(
            limit_text(&high, &LIMITS, P7).as_deref(),
            Some("item 0: 32.0 m above the 30.0 m limit")
        );
        let fast = item(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            [1.0, 6.0, -1.0, 0.0],
            0.0,
            0.0,
            0.0,
        );
        assert_eq!(check(fast), Err(P2));
        assert_eq!(
            limit_text(&fast, &LIMITS, P2).as_deref(),
            Some("item 0: 6.0 m/s, limit 5.0 m/s")
        );
        // A malformed item has no limit to name.
        let bad = wp([f32::INFINITY, 0.0, 0.0, 0.0], 47.4, 8.5, 1.0);
        assert_eq!(limit_text(&bad, &LIMITS, P1), None);
    }

    #[test]
    fn mavsdk_style_items_pass() {
        let nan = f32::NAN;
        assert_eq!(check(wp([0.5, 1.0, 0.0, nan], 47.39, 8.54, 10.0)), Ok(()));
        let speed = item(
            MavCmd::MAV_CMD_DO_CHANGE_SPEED,
            MavFrame::MAV_FRAME_MISSION,
            [1.0, 2.0, -1.0, 0.0],
            0.0,
            0.0,
            0.0,
        );
        assert_eq!(check(speed), Ok(()));
        let rtl = item(
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavFrame::MAV_FRAME_MISSION,
            [0.0; 4],
            0.0,
            0.0,
            0.0,
        );
        assert_eq!(check(rtl), Ok(()));
        let delay = item(
            MavCmd::MAV_CMD_NAV_DELAY,
            MavFrame::MAV_FRAME_MISSION,
            [5.0, -1.0, -1.0, -1.0],
            0.0,
            0.0,
            0.0,
        );
        assert_eq!(check(delay), Ok(()));
    }

    #[test]
    fn waypoint_parameters_out_of_range_name_their_param() {
        let nan = f32::NAN;
        assert_eq!(check(wp([-1.0, 1.0, 0.0, nan], 47.0, 8.0, 10.0)), Err(P1));
        assert_eq!(check(wp([3601.0, 1.0, 0.0, nan], 47.0, 8.0, 10.0)), Err(P1));
        assert_eq!(check(wp([nan, 1.0, 0.0, nan], 47.0, 8.0, 10.0)), Err(P1));
        assert_eq!(check(wp([0.0, -0.5, 0.0, nan], 47.0, 8.0, 10.0)), Err(P2));
        assert_eq!(check(wp([0.0, 1.0, 2.0, nan], 47.0, 8.0, 10.0)), Err(P3));
        assert_eq!(check(wp([0.0, 1.0, 0.0, 400.0], 47.0, 8.0, 10.0)), Err(P4));
        assert_eq!(check(wp([0.0; 4], 90.5, 8.0, 10.0)), Err(P5));
        assert_eq!(check(wp([0.0; 4], f64::NAN, 8.0, 10.0)), Err(P5));
        assert_eq!(check(wp([0.0; 4], 47.0, -180.5, 10.0)), Err(P6));
        assert_eq!(check(wp([0.0; 4], 47.0, 8.0, nan)), Err(P7));
    }

    #[test]
    fn loiter_turns_checks_turns_heading_radius() {
        let lt = |param| {
            item(
                MavCmd::MAV_CMD_NAV_LOITER_TURNS,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                param,
                47.0,
                8.0,
                5.0,
            )
        };
        assert_eq!(check(lt([2.0, 0.0, -3.0, f32::NAN])), Ok(()));
        assert_eq!(check(lt([0.0, 0.0, 3.0, 0.0])), Err(P1));
        assert_eq!(check(lt([2.0, 0.5, 3.0, 0.0])), Err(P2));
        assert_eq!(check(lt([2.0, 1.0, 0.01, 0.0])), Err(P3));
        assert_eq!(check(lt([2.0, 1.0, 101.0, 0.0])), Err(P3));
        assert_eq!(check(lt([2.0, 1.0, 3.0, f32::INFINITY])), Err(P4));
    }

    #[test]
    fn takeoff_height_is_measured_above_home_in_every_frame() {
        let to = |frame, z| {
            item(
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                frame,
                [f32::NAN, 0.0, 0.0, f32::NAN],
                0.0,
                0.0,
                z,
            )
        };
        assert_eq!(
            check(to(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 2.5)),
            Ok(())
        );
        assert_eq!(
            check(to(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0)),
            Err(P7)
        );
        assert_eq!(
            check(to(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT, 30.5)),
            Err(P7)
        );
        assert_eq!(check(to(MavFrame::MAV_FRAME_GLOBAL, 490.0)), Ok(()));
        assert_eq!(check(to(MavFrame::MAV_FRAME_GLOBAL, 487.0)), Err(P7));
        assert_eq!(check(to(MavFrame::MAV_FRAME_LOCAL_NED, -2.0)), Ok(()));
        assert_eq!(check(to(MavFrame::MAV_FRAME_LOCAL_NED, 2.0)), Err(P7));
        assert_eq!(
            check(to(MavFrame::MAV_FRAME_MISSION, 2.0)),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        );
    }

    #[test]
    fn land_rejects_precision_landing_and_accepts_here() {
        let land = |p2, x, y| {
            item(
                MavCmd::MAV_CMD_NAV_LAND,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                [0.0, p2, 0.0, f32::NAN],
                x,
                y,
                f32::NAN,
            )
        };
        assert_eq!(check(land(0.0, 0.0, 0.0)), Ok(()));
        assert_eq!(check(land(f32::NAN, 47.0, 8.0)), Ok(()));
        assert_eq!(check(land(1.0, 0.0, 0.0)), Err(P2));
        assert_eq!(check(land(0.0, 47.0, 200.0)), Err(P6));
    }

    #[test]
    fn delay_and_speed_reject_what_this_vehicle_cannot_do() {
        let delay = |p1| {
            item(
                MavCmd::MAV_CMD_NAV_DELAY,
                MavFrame::MAV_FRAME_MISSION,
                [p1, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
            )
        };
        assert_eq!(check(delay(-1.0)), Err(P1));
        let speed = |p1, p2, p3| {
            item(
                MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                MavFrame::MAV_FRAME_MISSION,
                [p1, p2, p3, 0.0],
                0.0,
                0.0,
                0.0,
            )
        };
        assert_eq!(check(speed(1.5, 2.0, -1.0)), Err(P1));
        assert_eq!(check(speed(4.0, 2.0, -1.0)), Err(P1));
        assert_eq!(check(speed(1.0, 5.5, -1.0)), Err(P2));
        assert_eq!(check(speed(1.0, 0.0, -1.0)), Err(P2));
        assert_eq!(check(speed(1.0, -2.0, 101.0)), Err(P3));
        assert_eq!(check(speed(f32::NAN, -1.0, 50.0)), Ok(()));
    }

    #[test]
    fn rtl_with_a_position_is_rejected_on_x() {
        let rtl = item(
            MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [0.0; 4],
            47.0,
            0.0,
            0.0,
        );
        assert_eq!(check(rtl), Err(P5));
    }

    #[test]
    fn fence_and_rally_accept_only_their_commands_in_global_frames() {
        let vertex = item(
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            MavFrame::MAV_FRAME_GLOBAL,
            [4.0, 0.0, 0.0, 0.0],
            47.0,
            8.0,
            0.0,
        );
        assert_eq!(validate(&vertex, PlanKind::Fence, &LIMITS), Ok(()));
        assert_eq!(
            validate(&vertex, PlanKind::Rally, &LIMITS),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        assert_eq!(
            validate(&vertex, PlanKind::Mission, &LIMITS),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED)
        );
        let local = Item {
            frame: MavFrame::MAV_FRAME_LOCAL_NED,
            ..vertex
        };
        assert_eq!(
            validate(&local, PlanKind::Fence, &LIMITS),
            Err(MavMissionResult::MAV_MISSION_UNSUPPORTED_FRAME)
        );
        let rally = Item {
            command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
            x: 95.0,
            ..vertex
        };
        assert_eq!(validate(&rally, PlanKind::Rally, &LIMITS), Err(P5));
    }

    /// Found by the mission_validate fuzz target: DO_CHANGE_SPEED kept z = +Inf.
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
        assert_eq!(validate(&fuzzed, PlanKind::Mission, &LIMITS), Err(P7));
        // MAVSDK's DO_CHANGE_SPEED: MISSION frame, x = y = 0, z = NaN.
        let mavsdk = Item {
            frame: MavFrame::MAV_FRAME_MISSION,
            param: [1.0, 2.5, -1.0, 0.0],
            z: f32::NAN,
            ..fuzzed
        };
        assert_eq!(validate(&mavsdk, PlanKind::Mission, &LIMITS), Ok(()));
        for (x, y, code) in [(f64::INFINITY, 0.0, P5), (0.0, f64::NEG_INFINITY, P6)] {
            let bad = Item { x, y, ..mavsdk };
            assert_eq!(validate(&bad, PlanKind::Mission, &LIMITS), Err(code));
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
        assert_eq!(validate(&fuzzed, PlanKind::Fence, &LIMITS), Err(P1));
        let count = |n: f32| Item {
            param: [n, 0.0, 0.0, 0.0],
            ..fuzzed
        };
        assert_eq!(validate(&count(4.0), PlanKind::Fence, &LIMITS), Ok(()));
        assert_eq!(validate(&count(3.0), PlanKind::Fence, &LIMITS), Ok(()));
        for bad in [2.0, 4.5, 65.0, f32::INFINITY] {
            assert_eq!(
                validate(&count(bad), PlanKind::Fence, &LIMITS),
                Err(P1),
                "{bad}"
            );
        }
        let inf2 = Item {
            param: [4.0, f32::INFINITY, 0.0, 0.0],
            ..fuzzed
        };
        assert_eq!(validate(&inf2, PlanKind::Fence, &LIMITS), Err(P2));
        let circle = |r: f32| Item {
            command: MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            param: [r, 0.0, 0.0, 0.0],
            ..fuzzed
        };
        assert_eq!(validate(&circle(25.0), PlanKind::Fence, &LIMITS), Ok(()));
        for bad in [0.0, -5.0, f32::NAN, f32::INFINITY] {
            assert_eq!(
                validate(&circle(bad), PlanKind::Fence, &LIMITS),
                Err(P1),
                "{bad}"
            );
        }
        let rally = Item {
            command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
            param: [0.0, 0.0, f32::NEG_INFINITY, 0.0],
            ..fuzzed
        };
        assert_eq!(validate(&rally, PlanKind::Rally, &LIMITS), Err(P3));
    }
}
