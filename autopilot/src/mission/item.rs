//! The stored mission item and its exact conversions to and from the MAVLink wire forms
//! (mavlink.md §5 "Mission types and encoding").

// MISSION_ITEM (float) is deprecated in common.xml, but pymavlink sends it (mavlink.md §3).
#![allow(deprecated)]

use mavlink::MavlinkVersion;
use mavlink::MessageData as _;
use mavlink::dialects::common::{
    MISSION_ITEM_DATA, MISSION_ITEM_INT_DATA, MavCmd, MavFrame, MavMissionType,
};

/// Which of the three independently stored plans an item belongs to (MAVLink `mission_type`
/// 0, 1, 2; §5: "Store the types separately").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PlanKind {
    /// `MAV_MISSION_TYPE_MISSION` (0): the flight plan.
    Mission,
    /// `MAV_MISSION_TYPE_FENCE` (1): geofence items.
    Fence,
    /// `MAV_MISSION_TYPE_RALLY` (2): rally points.
    Rally,
}

impl PlanKind {
    /// All three kinds, in `mission_type` order.
    pub const ALL: [PlanKind; 3] = [PlanKind::Mission, PlanKind::Fence, PlanKind::Rally];

    /// "Mission", "Fence", "Rally": the plan's name in the operator's messages.
    pub fn name(self) -> &'static str {
        match self {
            PlanKind::Mission => "Mission",
            PlanKind::Fence => "Fence",
            PlanKind::Rally => "Rally",
        }
    }

    /// Index 0, 1, 2 (= the MAVLink `mission_type` value), e.g. into `ServerConfig::capacity`.
    pub fn index(self) -> usize {
        match self {
            PlanKind::Mission => 0,
            PlanKind::Fence => 1,
            PlanKind::Rally => 2,
        }
    }
}

impl From<PlanKind> for MavMissionType {
    fn from(kind: PlanKind) -> Self {
        match kind {
            PlanKind::Mission => MavMissionType::MAV_MISSION_TYPE_MISSION,
            PlanKind::Fence => MavMissionType::MAV_MISSION_TYPE_FENCE,
            PlanKind::Rally => MavMissionType::MAV_MISSION_TYPE_RALLY,
        }
    }
}

/// `MAV_MISSION_TYPE_ALL` (255) names no single plan.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("mission_type ALL (255) names no single plan")]
pub struct NotASinglePlan;

impl TryFrom<MavMissionType> for PlanKind {
    type Error = NotASinglePlan;
    fn try_from(t: MavMissionType) -> Result<Self, Self::Error> {
        match t {
            MavMissionType::MAV_MISSION_TYPE_MISSION => Ok(PlanKind::Mission),
            MavMissionType::MAV_MISSION_TYPE_FENCE => Ok(PlanKind::Fence),
            MavMissionType::MAV_MISSION_TYPE_RALLY => Ok(PlanKind::Rally),
            MavMissionType::MAV_MISSION_TYPE_ALL => Err(NotASinglePlan),
        }
    }
}

/// How a frame's x/y are scaled in `MISSION_ITEM_INT`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FrameClass {
    /// Latitude/longitude, degrees · 1e7 on the wire.
    Global,
    /// Local metres, m · 1e4 on the wire.
    Local,
    /// `MAV_FRAME_MISSION` (2): x/y are plain params 5/6, sent unscaled.
    Mission,
}

/// Classify a frame by its numeric value (so deprecated `_INT` variants need not be named).
pub(crate) fn frame_class(frame: MavFrame) -> FrameClass {
    match frame as u32 {
        // GLOBAL, GLOBAL_RELATIVE_ALT, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, TERRAIN_ALT(_INT).
        0 | 3 | 5 | 6 | 10 | 11 => FrameClass::Global,
        2 => FrameClass::Mission,
        _ => FrameClass::Local,
    }
}

/// Wire scale of x/y in `MISSION_ITEM_INT` for a frame (units per degree or per metre).
fn int_scale(frame: MavFrame) -> f64 {
    match frame_class(frame) {
        FrameClass::Global => 1e7,
        FrameClass::Local => 1e4,
        FrameClass::Mission => 1.0,
    }
}

/// Build a `MISSION_ITEM_INT` payload carrying `command` and `frame` and let the generated
/// parser decide whether the dialect knows them (the crate exposes no other numeric lookup).
fn probe(command: u16, frame: u8) -> Option<MISSION_ITEM_INT_DATA> {
    let mut payload = [0u8; MISSION_ITEM_INT_DATA::ENCODED_LEN];
    payload[30..32].copy_from_slice(&command.to_le_bytes());
    payload[34] = frame;
    MISSION_ITEM_INT_DATA::deser(MavlinkVersion::V2, &payload).ok()
}

/// The dialect's `MavCmd` for a numeric command id, if it has one.
pub fn mav_cmd_from_id(command: u16) -> Option<MavCmd> {
    probe(command, 0).map(|d| d.command)
}

/// The dialect's `MavFrame` for a numeric frame value, if it has one.
pub fn mav_frame_from_id(frame: u8) -> Option<MavFrame> {
    probe(MavCmd::MAV_CMD_NAV_WAYPOINT as u16, frame).map(|d| d.frame)
}

/// One stored mission, fence or rally item.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Item {
    /// Position in the plan, 0-based.
    pub seq: u16,
    /// Coordinate frame of x/y/z.
    pub frame: MavFrame,
    /// The command.
    pub command: MavCmd,
    /// The `current` flag as uploaded.
    pub current: bool,
    /// Continue to the next item when this one completes.
    pub autocontinue: bool,
    /// Command parameters 1–4 (units per command, see `validate`).
    pub param: [f32; 4],
    /// Global frames: latitude in degrees; local frames (LOCAL_NED): metres north;
    /// `MAV_FRAME_MISSION`: param 5 as sent.
    pub x: f64,
    /// Global frames: longitude in degrees; local frames: metres east; `MAV_FRAME_MISSION`:
    /// param 6 as sent.
    pub y: f64,
    /// Altitude (global frames, m; relative or AMSL by frame) or local z (m, down).
    pub z: f32,
}

impl Item {
    /// From `MISSION_ITEM_INT`: x/y divided by 1e7 (global), 1e4 (local) or 1 (MISSION
    /// frame). `to_int` inverts this exactly for every i32.
    pub fn from_int(d: &MISSION_ITEM_INT_DATA) -> Self {
        let s = int_scale(d.frame);
        Item {
            seq: d.seq,
            frame: d.frame,
            command: d.command,
            current: d.current != 0,
            autocontinue: d.autocontinue != 0,
            param: [d.param1, d.param2, d.param3, d.param4],
            x: f64::from(d.x) / s,
            y: f64::from(d.y) / s,
            z: d.z,
        }
    }

    /// From the legacy float `MISSION_ITEM`: x/y widened to f64 (exact; `to_float` narrows
    /// back bit-identically).
    pub fn from_float(d: &MISSION_ITEM_DATA) -> Self {
        Item {
            seq: d.seq,
            frame: d.frame,
            command: d.command,
            current: d.current != 0,
            autocontinue: d.autocontinue != 0,
            param: [d.param1, d.param2, d.param3, d.param4],
            x: f64::from(d.x),
            y: f64::from(d.y),
            z: d.z,
        }
    }

    /// To `MISSION_ITEM_INT` addressed to `target` = (system id, component id). x/y are
    /// `(x · scale).round()` (saturating), NaN becomes 0.
    pub fn to_int(&self, kind: PlanKind, target: (u8, u8)) -> MISSION_ITEM_INT_DATA {
        let s = int_scale(self.frame);
        MISSION_ITEM_INT_DATA {
            param1: self.param[0],
            param2: self.param[1],
            param3: self.param[2],
            param4: self.param[3],
            x: (self.x * s).round() as i32,
            y: (self.y * s).round() as i32,
            z: self.z,
            seq: self.seq,
            command: self.command,
            target_system: target.0,
            target_component: target.1,
            frame: self.frame,
            current: u8::from(self.current),
            autocontinue: u8::from(self.autocontinue),
            mission_type: kind.into(),
        }
    }

    /// To the legacy float `MISSION_ITEM` addressed to `target` = (system id, component id).
    pub fn to_float(&self, kind: PlanKind, target: (u8, u8)) -> MISSION_ITEM_DATA {
        MISSION_ITEM_DATA {
            param1: self.param[0],
            param2: self.param[1],
            param3: self.param[2],
            param4: self.param[3],
            x: self.x as f32,
            y: self.y as f32,
            z: self.z,
            seq: self.seq,
            command: self.command,
            target_system: target.0,
            target_component: target.1,
            frame: self.frame,
            current: u8::from(self.current),
            autocontinue: u8::from(self.autocontinue),
            mission_type: kind.into(),
        }
    }

    /// Bitwise equality (NaN equals NaN of the same bits), used to recognise a repeated item.
    pub fn same_bits(&self, other: &Item) -> bool {
        self.seq == other.seq
            && self.frame == other.frame
            && self.command == other.command
            && self.current == other.current
            && self.autocontinue == other.autocontinue
            && self
                .param
                .iter()
                .zip(other.param.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits())
            && self.x.to_bits() == other.x.to_bits()
            && self.y.to_bits() == other.y.to_bits()
            && self.z.to_bits() == other.z.to_bits()
    }
}

/// One stored plan.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Plan {
    /// The items, `items[i].seq == i`.
    pub items: Vec<Item>,
    /// `opaque_id` / `mission_id`: 0 until the first accepted upload or clear, then a new
    /// non-zero value on every change.
    pub id: u32,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn int_item(frame: MavFrame, x: i32, y: i32) -> MISSION_ITEM_INT_DATA {
        MISSION_ITEM_INT_DATA {
            x,
            y,
            frame,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            ..MISSION_ITEM_INT_DATA::DEFAULT
        }
    }

    #[test]
    fn int_coordinates_survive_the_round_trip_exactly_at_the_extremes() {
        for frame in [
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            MavFrame::MAV_FRAME_LOCAL_NED,
            MavFrame::MAV_FRAME_MISSION,
        ] {
            for v in [
                i32::MIN,
                i32::MIN + 1,
                -900_000_000,
                -1,
                0,
                1,
                473_977_420,
                1_799_999_999,
                i32::MAX - 1,
                i32::MAX,
            ] {
                let d = int_item(frame, v, v.wrapping_neg());
                let back = Item::from_int(&d).to_int(PlanKind::Mission, (0, 0));
                assert_eq!((back.x, back.y), (d.x, d.y), "frame {frame:?} value {v}");
            }
        }
    }

    #[test]
    fn global_int_coordinates_are_degrees_and_local_ones_metres() {
        let g = Item::from_int(&int_item(
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            473_977_420,
            85_455_940,
        ));
        assert!((g.x - 47.397742).abs() < 1e-12 && (g.y - 8.545594).abs() < 1e-12);
        let l = Item::from_int(&int_item(MavFrame::MAV_FRAME_LOCAL_NED, 12_345, -20_000));
        assert!((l.x - 1.2345).abs() < 1e-12 && (l.y + 2.0).abs() < 1e-12);
    }

    #[test]
    fn numeric_ids_map_to_dialect_enums_or_none() {
        assert_eq!(mav_cmd_from_id(16), Some(MavCmd::MAV_CMD_NAV_WAYPOINT));
        assert_eq!(mav_cmd_from_id(42424), None);
        assert_eq!(
            mav_frame_from_id(3),
            Some(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT)
        );
        assert_eq!(mav_frame_from_id(200), None);
    }
}
