//! Mission items with any field value (NaN, ±Inf, huge, any command id, any frame byte)
//! through `mission::validate`, the conversion to the navigator's items
//! (`mission_glue::nav_item`), and the upload state machine of `MissionServer` (two
//! uploaders, interleaved COUNT / ITEM / ITEM_INT / REQUEST / CLEAR / SET_CURRENT / ACK
//! and re-request polls).
//!
//! Checks, independent of the validator's code: an accepted item has no infinite field,
//! a flyable position (lat/lon in range, local metres bounded, height above home within
//! 0..max altitude), bounded hold times and acceptance radii, and converts to finite
//! navigator numbers; every stored plan has `items[i].seq == i`, fits its capacity and
//! holds only items the validator accepts; every reply goes to the peer that asked.

#![no_main]
#![allow(deprecated)]

use autopilot::flight::guidance::geo::{GeoPoint, LocalFrame};
use autopilot::flight::navigator::NavItem;
use autopilot::link::gcs::mission_glue::{Anchor, nav_item};
use autopilot::mission::{
    Item, Limits, MissionServer, Peer, PlanKind, ServerConfig, decode_unparsed_item, validate,
};
use libfuzzer_sys::fuzz_target;
use mambo_fuzz::payload::{self, ItemFields};
use mambo_fuzz::{Input, stack_config};
use mavlink::MavlinkVersion;
use mavlink::Message as _;
use mavlink::dialects::common::{MavMessage, MavMissionResult};

const ITEM_COMMANDS: [u16; 16] = [
    16, 18, 20, 21, 22, 93, 178, 5000, 5001, 5002, 5003, 5004, 5100, 0, 31000, 65535,
];
const FRAMES: [u8; 10] = [0, 1, 2, 3, 5, 6, 7, 10, 21, 200];

fn limits() -> Limits {
    let c = stack_config();
    Limits {
        max_alt_m: c.commander.max_altitude_m,
        max_speed_m_s: c.guidance.max_speed_m_s,
        home_alt_amsl_m: c.home.alt_amsl_m,
        home_lat_deg: c.home.lat_deg,
        home_lon_deg: c.home.lon_deg,
        // A horizontal fence, so that the upload's fence check runs too (it only ever
        // refuses more, so the oracle below still holds).
        fence_max_horizontal_m: 50.0,
        fence_max_vertical_m: 0.0,
        max_first_waypoint_m: 900.0,
    }
}

fn fields(inp: &mut Input) -> ItemFields {
    let flags = inp.u8();
    ItemFields {
        params: [inp.f32(), inp.f32(), inp.f32(), inp.f32()],
        x: inp.i32(),
        y: inp.i32(),
        z: inp.f32(),
        seq: inp.u16() % 8,
        command: inp.pick(&ITEM_COMMANDS, Input::u16),
        frame: inp.pick(&FRAMES, Input::u8),
        current: flags & 1,
        autocontinue: (flags >> 1) & 1,
        mission_type: match (flags >> 2) & 7 {
            0..=2 => 0,
            3 => 1,
            4 => 2,
            5 => 255,
            _ => inp.u8(),
        },
    }
}

/// The independent oracle: what an accepted item must satisfy.
fn check_accepted(item: &Item, kind: PlanKind, l: &Limits) {
    let ctx = || format!("accepted {kind:?} item {item:?}");
    assert!(
        item.param.iter().all(|p| !p.is_infinite()),
        "infinite parameter: {}",
        ctx()
    );
    assert!(
        !item.x.is_infinite() && !item.y.is_infinite() && !item.z.is_infinite(),
        "infinite coordinate: {}",
        ctx()
    );
    let frame = item.frame as u32;
    let global = matches!(frame, 0 | 3 | 5 | 6);
    let height = match frame {
        0 | 5 => f64::from(item.z) - l.home_alt_amsl_m,
        1 => -f64::from(item.z),
        _ => f64::from(item.z),
    };
    let horizontal_ok = || {
        if global {
            item.x.abs() <= 90.0 && item.y.abs() <= 180.0
        } else {
            item.x.abs() <= 10_000.0 && item.y.abs() <= 10_000.0
        }
    };
    let cmd = item.command as u32;
    match kind {
        PlanKind::Mission => {
            assert!(
                matches!(
                    cmd,
                    16 | 17
                        | 18
                        | 19
                        | 20
                        | 21
                        | 22
                        | 82
                        | 93
                        | 112
                        | 115
                        | 177
                        | 178
                        | 189
                        | 195
                        | 197
                        | 201
                ) || autopilot::mission::validate::is_payload_command(item.command),
                "command not flown: {}",
                ctx()
            );
            assert!(matches!(frame, 0 | 1 | 2 | 3 | 5 | 6), "frame: {}", ctx());
            if matches!(cmd, 16 | 18) {
                assert!(frame != 2, "positional item in MISSION frame: {}", ctx());
                assert!(horizontal_ok(), "horizontal: {}", ctx());
                assert!(
                    height.is_finite() && (0.0..=l.max_alt_m).contains(&height),
                    "height {height}: {}",
                    ctx()
                );
            }
            if cmd == 16 {
                let [hold, radius, ..] = item.param;
                assert!((0.0..=3600.0).contains(&hold), "hold: {}", ctx());
                assert!(
                    radius.is_nan() || (0.0..=100.0).contains(&radius),
                    "{}",
                    ctx()
                );
            }
            if cmd == 22 {
                assert!(
                    height > 0.0 && height <= l.max_alt_m,
                    "take-off height {height}: {}",
                    ctx()
                );
            }
            if cmd == 178 {
                let speed = item.param[1];
                assert!(
                    speed == -1.0
                        || speed == -2.0
                        || (speed > 0.0 && f64::from(speed) <= l.max_speed_m_s),
                    "speed: {}",
                    ctx()
                );
            }
        }
        PlanKind::Fence | PlanKind::Rally => {
            assert!(global, "fence/rally frame: {}", ctx());
            assert!(horizontal_ok() && item.z.is_finite(), "{}", ctx());
            let p1 = item.param[0];
            if matches!(cmd, 5001 | 5002) {
                assert!(p1 >= 3.0 && p1.fract() == 0.0, "vertex count: {}", ctx());
            }
            if matches!(cmd, 5003 | 5004) {
                assert!(p1 > 0.0 && p1.is_finite(), "radius: {}", ctx());
            }
        }
    }
}

/// An accepted mission item converts to finite navigator numbers.
fn check_nav(item: &Item, home_ned_m: [f64; 3]) {
    let c = stack_config();
    let frame = LocalFrame::new(GeoPoint {
        lat_deg: c.home.lat_deg,
        lon_deg: c.home.lon_deg,
        alt_amsl_m: c.home.alt_amsl_m,
    });
    let anchor = Anchor {
        frame: &frame,
        home_ned_m,
        default_speed_m_s: c.guidance.cruise_speed_m_s,
    };
    let Some(nav) = nav_item(item, &anchor) else {
        return;
    };
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let ok = match nav.item {
        // Above home: positive when home is the local origin the item was validated
        // against; elsewhere (the vehicle armed above or below the origin) only finite,
        // and the navigator clamps it on the ground.
        NavItem::Takeoff { altitude_m } => {
            altitude_m.is_finite() && (home_ned_m != [0.0; 3] || altitude_m > 0.0)
        }
        NavItem::Waypoint {
            pos_ned_m,
            hold_s,
            acceptance_m,
            yaw_rad,
        } => {
            finite(&pos_ned_m)
                && !hold_s.is_nan()
                && hold_s >= 0.0
                && yaw_rad.is_none_or(f64::is_finite)
                && acceptance_m.is_none_or(|a| a.is_finite() && a > 0.0)
        }
        NavItem::LoiterTurns {
            center_ned_m,
            radius_m,
            turns,
            ..
        } => finite(&center_ned_m) && radius_m.is_finite() && radius_m > 0.0 && turns > 0.0,
        NavItem::Land { pos_ne_m } => pos_ne_m.is_none_or(|p| finite(&p)),
        NavItem::ReturnToLaunch => true,
        NavItem::Delay { seconds } => seconds.is_finite() && seconds >= 0.0,
        NavItem::ChangeSpeed { speed_m_s } => speed_m_s.is_none_or(|s| s.is_finite() && s > 0.0),
        NavItem::Yaw {
            heading_rad,
            rate_rad_s,
            ..
        } => heading_rad.is_finite() && rate_rad_s.is_none_or(|r| r.is_finite() && r > 0.0),
        NavItem::Roi { point_ned_m } => {
            point_ned_m.is_none_or(|p| p[0].is_finite() && p[1].is_finite())
        }
        NavItem::Jump { .. } | NavItem::LandStart | NavItem::NoDevice { .. } => true,
    };
    assert!(ok, "accepted item {item:?} became {nav:?}");
}

/// The item as the server would see it: typed if the dialect parses it, else raw
/// (short-lived: its size does not matter).
#[allow(clippy::large_enum_variant)]
enum Parsed {
    Typed(MavMessage),
    Raw(autopilot::mission::UnparsedItem),
}

fn parse(id: u32, payload: &[u8]) -> Option<Parsed> {
    match MavMessage::parse(MavlinkVersion::V2, id, payload) {
        Ok(m) => Some(Parsed::Typed(m)),
        Err(_) => decode_unparsed_item(id, payload).map(Parsed::Raw),
    }
}

fn item_of(msg: &MavMessage) -> Option<Item> {
    match msg {
        MavMessage::MISSION_ITEM_INT(d) => Some(Item::from_int(d)),
        MavMessage::MISSION_ITEM(d) => Some(Item::from_float(d)),
        _ => None,
    }
}

fn check_server(server: &MissionServer, config: &ServerConfig) {
    for kind in PlanKind::ALL {
        let plan = server.plan(kind);
        assert!(plan.items.len() <= config.capacity[kind.index()]);
        for (i, item) in plan.items.iter().enumerate() {
            assert_eq!(usize::from(item.seq), i, "{kind:?} plan out of order");
            assert_eq!(
                validate(item, kind, &config.limits),
                Ok(()),
                "stored {kind:?} item the validator refuses: {item:?}"
            );
        }
    }
}

fn run(data: &[u8]) {
    let mut inp = Input::new(data);
    let l = limits();
    let home = [
        f64::from(inp.u8() as i8),
        f64::from(inp.u8() as i8),
        -f64::from(inp.u8() % 16),
    ];
    let config = ServerConfig {
        capacity: [16, 8, 4],
        ..ServerConfig::with_defaults(1, 1, l)
    };
    let mut server = MissionServer::new(config);
    let peers = [
        Peer {
            link: 0,
            addr: std::net::SocketAddr::from(([127, 0, 0, 1], 14550)),
            system_id: 255,
            component_id: 190,
        },
        Peer {
            link: 1,
            addr: std::net::SocketAddr::from(([127, 0, 0, 1], 14551)),
            system_id: 245,
            component_id: 190,
        },
    ];
    let mut now_ms = 0u64;
    // Bounded: each operation reads at least one byte.
    while !inp.is_empty() {
        let op = inp.u8();
        let from = peers[usize::from(op >> 7)];
        let target = (1u8, if op & 0x40 != 0 { 0 } else { 1 });
        let replies = match op % 8 {
            0..=2 => {
                // An item: validator, conversion, and the server.
                let f = fields(&mut inp);
                let float = op % 8 == 2;
                let id = if float { 39 } else { 73 };
                let bytes = payload::mission_item(&f, target);
                match parse(id, &bytes) {
                    Some(Parsed::Typed(msg)) => {
                        if let Some(item) = item_of(&msg) {
                            for kind in PlanKind::ALL {
                                if validate(&item, kind, &l).is_ok() {
                                    check_accepted(&item, kind, &l);
                                    if kind == PlanKind::Mission {
                                        check_nav(&item, home);
                                        check_nav(&item, [0.0; 3]);
                                    }
                                }
                            }
                        }
                        server.handle(from, &msg, now_ms)
                    }
                    Some(Parsed::Raw(raw)) => server.handle_unparsed_item(from, raw, now_ms),
                    None => Vec::new(),
                }
            }
            3 => {
                let count = u16::from(inp.u8() % 20);
                let mission_type = [0, 1, 2, 255, 9][usize::from(inp.u8() % 5)];
                let bytes = payload::mission_count(count, mission_type, target);
                match MavMessage::parse(MavlinkVersion::V2, 44, &bytes) {
                    Ok(msg) => server.handle(from, &msg, now_ms),
                    Err(_) => Vec::new(),
                }
            }
            4 => {
                let mission_type = [0, 1, 2, 255][usize::from(inp.u8() % 4)];
                let seq = inp.u16() % 20;
                let (id, bytes) = match inp.u8() % 5 {
                    0 => (43, payload::target_and_type(target, mission_type)),
                    1 => (45, payload::target_and_type(target, mission_type)),
                    2 => (51, payload::seq_target_type(seq, target, mission_type)),
                    3 => (40, payload::seq_target_type(seq, target, mission_type)),
                    _ => (41, payload::seq_target_type(seq, target, mission_type)),
                };
                match MavMessage::parse(MavlinkVersion::V2, id, &bytes) {
                    Ok(msg) => server.handle(from, &msg, now_ms),
                    Err(_) => Vec::new(),
                }
            }
            5 => {
                let result = inp.u8() % 16;
                let bytes = payload::mission_ack(target, result, 0);
                match MavMessage::parse(MavlinkVersion::V2, 47, &bytes) {
                    Ok(msg) => server.handle(from, &msg, now_ms),
                    Err(_) => Vec::new(),
                }
            }
            _ => {
                now_ms += u64::from(inp.u16());
                server.poll(now_ms)
            }
        };
        // One protocol answer at most; a refusal may come with a STATUSTEXT for the operator.
        let answers = replies
            .iter()
            .filter(|r| !matches!(r.msg, MavMessage::STATUSTEXT(_)))
            .count();
        assert!(answers <= 1, "more than one answer: {replies:?}");
        for r in &replies {
            assert!(r.link < peers.len());
            let (ts, tc) = (r.msg.target_system_id(), r.msg.target_component_id());
            if let (Some(ts), Some(tc)) = (ts, tc) {
                let to = peers[r.link];
                assert_eq!(r.addr, to.addr, "sent to another address {r:?}");
                assert_eq!(
                    (ts, tc),
                    (to.system_id, to.component_id),
                    "misaddressed {r:?}"
                );
            }
            // An accepted upload or clear names the plan it produced.
            if let MavMessage::MISSION_ACK(a) = &r.msg
                && a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED
            {
                assert_ne!(a.opaque_id, 0, "ACCEPTED without a plan id: {r:?}");
            }
        }
        check_server(&server, &config);
        let _ = server.take_events();
    }
}

fuzz_target!(|data: &[u8]| run(data));
