//! Fence and rally plans → the flight code's geometry: the zones of a fence plan (polygons
//! from their runs of vertices, circles) and the rally points, in the local frame at home.

use mavlink::dialects::common::{MavCmd, MavMissionResult};

use super::item::{Item, PlanKind};
use super::validate::{Refused, position_ne_m};
use crate::flight::geofence::{Geofence, Zone};
use crate::flight::guidance::geo::LocalFrame;

/// The zones of a fence plan (each item already valid on its own). A polygon is a run of
/// `param1` consecutive vertices of one kind; a run that is cut short, or longer than its
/// count, is refused, naming the item where it breaks. The return point is not a zone.
pub fn geofence(items: &[Item], home: &LocalFrame) -> Result<Geofence, Refused> {
    use MavCmd::*;
    let mut zones = Vec::new();
    let mut run: Option<(MavCmd, usize, Vec<[f64; 2]>)> = None;
    let broken = |seq: u16, n: usize, got: usize| {
        Refused::new(
            PlanKind::Fence,
            seq,
            MavMissionResult::MAV_MISSION_INVALID_PARAM1,
            format_args!("polygon of {n} has {got} vertices"),
        )
    };
    for item in items {
        let Some(p) = position_ne_m(item, home) else {
            continue;
        };
        let vertex = matches!(
            item.command,
            MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION | MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        );
        if let Some((cmd, n, v)) = run.as_mut()
            && (!vertex || *cmd != item.command || item.param[0] as usize != *n)
        {
            return Err(broken(item.seq, *n, v.len()));
        }
        match item.command {
            MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION | MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION => {
                zones.push(Zone::Circle {
                    inclusion: item.command == MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION,
                    center_ne_m: p,
                    radius_m: f64::from(item.param[0]),
                });
            }
            _ if vertex => {
                let (cmd, n, v) =
                    run.get_or_insert_with(|| (item.command, item.param[0] as usize, Vec::new()));
                v.push(p);
                if v.len() == *n {
                    zones.push(Zone::Polygon {
                        inclusion: *cmd == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                        vertices_ne_m: std::mem::take(v),
                    });
                    run = None;
                }
            }
            _ => {}
        }
    }
    if let Some((_, n, v)) = run {
        let last = items.last().map_or(0, |i| i.seq);
        return Err(broken(last, n, v.len()));
    }
    Ok(Geofence::new(zones))
}

/// The rally points of a rally plan, north/east in the local frame at home, m (Return flies
/// to them at its return altitude: their own altitude is not used).
pub fn rally_points(items: &[Item], home: &LocalFrame) -> Vec<[f64; 2]> {
    items
        .iter()
        .filter(|i| i.command == MavCmd::MAV_CMD_NAV_RALLY_POINT)
        .filter_map(|i| position_ne_m(i, home))
        .collect()
}
