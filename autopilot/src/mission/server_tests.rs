//! Behaviour tests of the mission server (mavlink.md §1.4, §3, §4, §5).

// The legacy float messages are deprecated in common.xml but pymavlink still sends them.
#![allow(deprecated)]

use mavlink::MavlinkVersion;
use mavlink::Message as _;
use mavlink::MessageData as _;
use mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_CLEAR_ALL_DATA, MISSION_COUNT_DATA, MISSION_ITEM_DATA,
    MISSION_ITEM_INT_DATA, MISSION_REQUEST_DATA, MISSION_REQUEST_INT_DATA,
    MISSION_REQUEST_LIST_DATA, MISSION_SET_CURRENT_DATA, MavCmd, MavFrame, MavMessage,
    MavMissionResult as R, MavMissionType as T, MavSeverity,
};

use super::*;

const fn addr(port: u16) -> std::net::SocketAddr {
    std::net::SocketAddr::V4(std::net::SocketAddrV4::new(
        std::net::Ipv4Addr::new(127, 0, 0, 1),
        port,
    ))
}
const GCS: Peer = Peer {
    link: 0,
    addr: addr(14550),
    system_id: 255,
    component_id: 190,
};
const OTHER: Peer = Peer {
    link: 1,
    addr: addr(14551),
    system_id: 245,
    component_id: 190,
};
/// GCS's ids from another UDP port of the same link.
const TWIN: Peer = Peer {
    addr: addr(14560),
    ..GCS
};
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

fn server() -> MissionServer {
    MissionServer::new(ServerConfig::with_defaults(1, 1, LIMITS))
}

fn count(n: u16, mission_type: T) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: n,
        target_system: 1,
        target_component: 1,
        mission_type,
        opaque_id: 0,
    })
}

/// A valid GLOBAL_RELATIVE_ALT_INT-style waypoint (frame 3, as MAVSDK sends) near Zürich.
fn wp(seq: u16) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: 0.5,
        param2: 1.0,
        param3: 0.0,
        param4: f32::NAN,
        x: 473_977_420 + i32::from(seq) * 37,
        y: 85_455_940 - i32::from(seq) * 53,
        z: 2.0 + f32::from(seq) * 0.125,
        seq,
        command: MavCmd::MAV_CMD_NAV_WAYPOINT,
        target_system: 1,
        target_component: 0,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        current: u8::from(seq == 0),
        autocontinue: 1,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
    }
}

fn int_msg(d: MISSION_ITEM_INT_DATA) -> MavMessage {
    MavMessage::MISSION_ITEM_INT(d)
}

/// A refusal that names a limit: a WARNING STATUSTEXT, then the MISSION_ACK (its fields and
/// the text).
fn ack_with_text(replies: &[Reply]) -> ((R, T, u32), String) {
    assert_eq!(replies.len(), 2, "{replies:?}");
    let MavMessage::STATUSTEXT(t) = &replies[0].msg else {
        panic!("expected STATUSTEXT first, got {replies:?}")
    };
    assert_eq!(t.severity, MavSeverity::MAV_SEVERITY_WARNING);
    let text = t.text.to_str().unwrap_or_default().to_string();
    (ack(&replies[1..]), text)
}

/// The MISSION_ACK fields (result, mission_type, opaque_id) of the only reply, or of the
/// reply after a refusal's STATUSTEXT (whose text `ack_with_text` checks).
fn ack(replies: &[Reply]) -> (R, T, u32) {
    let replies = match replies {
        [t, rest @ ..] if matches!(t.msg, MavMessage::STATUSTEXT(_)) => rest,
        all => all,
    };
    assert_eq!(replies.len(), 1, "{replies:?}");
    match &replies[0].msg {
        MavMessage::MISSION_ACK(a) => (a.mavtype, a.mission_type, a.opaque_id),
        other => panic!("expected MISSION_ACK, got {other:?}"),
    }
}

/// The only reply's requested seq and whether it is the legacy MISSION_REQUEST.
fn request(replies: &[Reply]) -> (u16, bool) {
    assert_eq!(replies.len(), 1, "{replies:?}");
    match &replies[0].msg {
        MavMessage::MISSION_REQUEST_INT(r) => (r.seq, false),
        MavMessage::MISSION_REQUEST(r) => (r.seq, true),
        other => panic!("expected a request, got {other:?}"),
    }
}

/// Upload `items` from `peer` in order, answering each request; returns the final replies.
fn upload(s: &mut MissionServer, peer: Peer, items: &[MavMessage], t: T) -> Vec<Reply> {
    let n = u16::try_from(items.len()).unwrap();
    let mut replies = s.handle(peer, &count(n, t), 0);
    for (i, m) in items.iter().enumerate() {
        assert_eq!(request(&replies).0 as usize, i);
        replies = s.handle(peer, m, 10 + i as u64);
    }
    replies
}

/// A server holding a stored 3-waypoint mission.
fn server_with_mission() -> (MissionServer, Plan) {
    let mut s = server();
    let items: Vec<_> = (0..3).map(|i| int_msg(wp(i))).collect();
    let r = upload(&mut s, GCS, &items, T::MAV_MISSION_TYPE_MISSION);
    assert_eq!(ack(&r).0, R::MAV_MISSION_ACCEPTED);
    s.take_events();
    let plan = s.plan(PlanKind::Mission).clone();
    (s, plan)
}

fn assert_plan_unchanged(s: &MissionServer, before: &Plan) {
    let now = s.plan(PlanKind::Mission);
    assert_eq!(now.id, before.id);
    assert_eq!(now.items.len(), before.items.len());
    for (a, b) in now.items.iter().zip(before.items.iter()) {
        assert!(a.same_bits(b));
    }
}

/// Upload [good, `bad`] over a stored mission: the ACK code, after checking the stored plan
/// is unchanged and no event was raised.
fn rejected(bad: MISSION_ITEM_INT_DATA) -> R {
    let (mut s, before) = server_with_mission();
    let bad = MISSION_ITEM_INT_DATA { seq: 1, ..bad };
    let r = upload(
        &mut s,
        GCS,
        &[int_msg(wp(0)), int_msg(bad)],
        T::MAV_MISSION_TYPE_MISSION,
    );
    let (code, mission_type, _) = ack(&r);
    assert_eq!(mission_type, T::MAV_MISSION_TYPE_MISSION);
    assert_plan_unchanged(&s, &before);
    assert!(s.take_events().is_empty());
    assert!(!s.upload_in_progress(), "an error ACK ends the upload");
    code
}

fn with_params(p: [f32; 4]) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        ..wp(1)
    }
}

// ---- one test per result code -------------------------------------------------------

#[test]
fn an_unknown_command_id_is_answered_unsupported() {
    let (mut s, before) = server_with_mission();
    assert_eq!(
        request(&s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 0)),
        (0, false)
    );
    let unknown = UnparsedItem {
        seq: 0,
        command: 42424,
        frame: 3,
        mission_type: 0,
        target_system: 1,
        target_component: 1,
    };
    let r = s.handle_unparsed_item(GCS, unknown, 5);
    assert_eq!(ack(&r).0, R::MAV_MISSION_UNSUPPORTED);
    assert_plan_unchanged(&s, &before);
    assert!(!s.upload_in_progress());
}

#[test]
fn a_known_but_unsupported_command_is_answered_unsupported() {
    let servo = MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_DO_PARACHUTE,
        frame: MavFrame::MAV_FRAME_MISSION,
        ..with_params([1.0, 0.0, 0.0, 0.0])
    };
    assert_eq!(rejected(servo), R::MAV_MISSION_UNSUPPORTED);
}

#[test]
fn an_unknown_frame_value_is_answered_unsupported_frame() {
    let (mut s, before) = server_with_mission();
    s.handle(GCS, &count(1, T::MAV_MISSION_TYPE_MISSION), 0);
    let unknown = UnparsedItem {
        seq: 0,
        command: 16,
        frame: 200,
        mission_type: 0,
        target_system: 0,
        target_component: 0,
    };
    let r = s.handle_unparsed_item(GCS, unknown, 5);
    assert_eq!(ack(&r).0, R::MAV_MISSION_UNSUPPORTED_FRAME);
    assert_plan_unchanged(&s, &before);
}

#[test]
fn a_known_frame_the_command_does_not_take_is_answered_unsupported_frame() {
    let body = MISSION_ITEM_INT_DATA {
        frame: MavFrame::MAV_FRAME_BODY_FRD,
        ..wp(1)
    };
    assert_eq!(rejected(body), R::MAV_MISSION_UNSUPPORTED_FRAME);
    let wp_in_mission_frame = MISSION_ITEM_INT_DATA {
        frame: MavFrame::MAV_FRAME_MISSION,
        ..wp(1)
    };
    assert_eq!(
        rejected(wp_in_mission_frame),
        R::MAV_MISSION_UNSUPPORTED_FRAME
    );
}

#[test]
fn a_negative_or_nan_hold_time_is_invalid_param1() {
    assert_eq!(
        rejected(with_params([-1.0, 1.0, 0.0, 0.0])),
        R::MAV_MISSION_INVALID_PARAM1
    );
    assert_eq!(
        rejected(with_params([f32::NAN, 1.0, 0.0, 0.0])),
        R::MAV_MISSION_INVALID_PARAM1
    );
}

#[test]
fn a_negative_acceptance_radius_or_precision_landing_is_invalid_param2() {
    assert_eq!(
        rejected(with_params([0.0, -1.0, 0.0, 0.0])),
        R::MAV_MISSION_INVALID_PARAM2
    );
    let precision_land = MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_LAND,
        x: 0,
        y: 0,
        ..with_params([0.0, 2.0, 0.0, f32::NAN])
    };
    assert_eq!(rejected(precision_land), R::MAV_MISSION_INVALID_PARAM2);
}

#[test]
fn a_non_zero_reserved_pass_radius_is_stored_and_ignored_as_px4_does() {
    let mut s = server();
    let item = MISSION_ITEM_INT_DATA {
        seq: 0,
        ..with_params([0.0, 1.0, 5.0, 0.0])
    };
    let r = upload(&mut s, GCS, &[int_msg(item)], T::MAV_MISSION_TYPE_MISSION);
    assert_eq!(ack(&r).0, R::MAV_MISSION_ACCEPTED);
    assert_eq!(s.plan(PlanKind::Mission).items[0].param[2], 5.0);
}

#[test]
fn a_yaw_beyond_360_degrees_or_infinite_is_invalid_param4() {
    assert_eq!(
        rejected(with_params([0.0, 1.0, 0.0, 361.0])),
        R::MAV_MISSION_INVALID_PARAM4
    );
    assert_eq!(
        rejected(with_params([0.0, 1.0, 0.0, f32::NEG_INFINITY])),
        R::MAV_MISSION_INVALID_PARAM4
    );
}

#[test]
fn a_latitude_beyond_90_degrees_is_invalid_param5_x() {
    let bad = MISSION_ITEM_INT_DATA {
        x: 900_000_001,
        ..wp(1)
    };
    assert_eq!(rejected(bad), R::MAV_MISSION_INVALID_PARAM5_X);
}

#[test]
fn a_longitude_beyond_180_degrees_is_invalid_param6_y() {
    let bad = MISSION_ITEM_INT_DATA {
        y: -1_800_000_001,
        ..wp(1)
    };
    assert_eq!(rejected(bad), R::MAV_MISSION_INVALID_PARAM6_Y);
}

#[test]
fn a_nan_altitude_or_a_takeoff_above_the_limit_is_invalid_param7() {
    let nan = MISSION_ITEM_INT_DATA {
        z: f32::NAN,
        ..wp(1)
    };
    assert_eq!(rejected(nan), R::MAV_MISSION_INVALID_PARAM7);
    let too_high = MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_TAKEOFF,
        z: 31.0,
        seq: 1,
        ..with_params([0.0, 0.0, 0.0, f32::NAN])
    };
    let (mut s, before) = server_with_mission();
    let r = upload(
        &mut s,
        GCS,
        &[int_msg(wp(0)), int_msg(too_high)],
        T::MAV_MISSION_TYPE_MISSION,
    );
    let ((code, _, _), text) = ack_with_text(&r);
    assert_eq!(code, R::MAV_MISSION_INVALID_PARAM7);
    assert_eq!(text, "Item 1 refused: 31.0 m, ceiling 30.0 m");
    assert_plan_unchanged(&s, &before);
    let delay_with_infinite_z = MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_DELAY,
        frame: MavFrame::MAV_FRAME_MISSION,
        x: 0,
        y: 0,
        z: f32::INFINITY,
        ..with_params([1.0, -1.0, -1.0, -1.0])
    };
    assert_eq!(
        rejected(delay_with_infinite_z),
        R::MAV_MISSION_INVALID_PARAM7
    );
}

#[test]
fn an_item_seq_beyond_the_count_is_invalid_sequence() {
    let (mut s, before) = server_with_mission();
    s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 0);
    let r = s.handle(GCS, &int_msg(wp(2)), 5);
    assert_eq!(ack(&r).0, R::MAV_MISSION_INVALID_SEQUENCE);
    assert_plan_unchanged(&s, &before);
    assert!(!s.upload_in_progress());
    // And an item with no upload running at all.
    let r = s.handle(GCS, &int_msg(wp(0)), 6);
    assert_eq!(ack(&r).0, R::MAV_MISSION_INVALID_SEQUENCE);
    assert_plan_unchanged(&s, &before);
}

#[test]
fn a_count_larger_than_capacity_is_answered_no_space() {
    let (mut s, before) = server_with_mission();
    let r = s.handle(GCS, &count(1001, T::MAV_MISSION_TYPE_MISSION), 0);
    assert_eq!(
        ack(&r),
        (R::MAV_MISSION_NO_SPACE, T::MAV_MISSION_TYPE_MISSION, 0)
    );
    assert!(!s.upload_in_progress());
    let r = s.handle(GCS, &count(65, T::MAV_MISSION_TYPE_FENCE), 0);
    assert_eq!(ack(&r).0, R::MAV_MISSION_NO_SPACE);
    let r = s.handle(GCS, &count(33, T::MAV_MISSION_TYPE_RALLY), 0);
    assert_eq!(ack(&r).0, R::MAV_MISSION_NO_SPACE);
    // At capacity is fine.
    assert_eq!(
        request(&s.handle(GCS, &count(1000, T::MAV_MISSION_TYPE_MISSION), 0)).0,
        0
    );
    assert_plan_unchanged(&s, &before);
}

#[test]
fn a_second_uploader_is_denied_while_the_first_one_finishes() {
    let (mut s, before) = server_with_mission();
    s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 0);
    s.handle(GCS, &int_msg(wp(0)), 1);
    let r = s.handle(OTHER, &count(5, T::MAV_MISSION_TYPE_MISSION), 2);
    assert_eq!(ack(&r).0, R::MAV_MISSION_DENIED);
    assert_eq!(r[0].link, OTHER.link);
    match &r[r.len() - 1].msg {
        MavMessage::MISSION_ACK(a) => assert_eq!((a.target_system, a.target_component), (245, 190)),
        m => panic!("{m:?}"),
    }
    assert_plan_unchanged(&s, &before);
    let r = s.handle(OTHER, &clear_all(T::MAV_MISSION_TYPE_ALL), 3);
    assert_eq!(ack(&r).0, R::MAV_MISSION_DENIED);
    assert_plan_unchanged(&s, &before);
    // The first upload is undisturbed.
    let r = s.handle(GCS, &int_msg(wp(1)), 4);
    assert_eq!(ack(&r).0, R::MAV_MISSION_ACCEPTED);
    assert_eq!(s.plan(PlanKind::Mission).items.len(), 2);
}

#[test]
fn an_item_of_another_mission_type_is_answered_error() {
    let (mut s, before) = server_with_mission();
    s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 0);
    let fence_item = MISSION_ITEM_INT_DATA {
        mission_type: T::MAV_MISSION_TYPE_FENCE,
        ..wp(0)
    };
    let r = s.handle(GCS, &int_msg(fence_item), 1);
    assert_eq!(ack(&r).0, R::MAV_MISSION_ERROR);
    assert_plan_unchanged(&s, &before);
}

// ---- round trips ------------------------------------------------------------------

#[test]
fn a_100_item_int_upload_downloads_equal_field_by_field() {
    let mut s = server();
    let sent: Vec<MISSION_ITEM_INT_DATA> = (0..100).map(wp).collect();
    let msgs: Vec<_> = sent.iter().cloned().map(int_msg).collect();
    let r = upload(&mut s, GCS, &msgs, T::MAV_MISSION_TYPE_MISSION);
    let (code, _, id) = ack(&r);
    assert_eq!(code, R::MAV_MISSION_ACCEPTED);
    assert_ne!(id, 0);
    assert_eq!(s.take_events(), vec![Event::Replaced(PlanKind::Mission)]);

    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
    });
    match &s.handle(GCS, &list, 100)[0].msg {
        MavMessage::MISSION_COUNT(c) => assert_eq!((c.count, c.opaque_id), (100, id)),
        m => panic!("{m:?}"),
    }
    for d in &sent {
        let r = s.handle(GCS, &req_int(d.seq, T::MAV_MISSION_TYPE_MISSION), 200);
        let MavMessage::MISSION_ITEM_INT(got) = &r[0].msg else {
            panic!("{r:?}")
        };
        assert_eq!(
            (got.x, got.y, got.seq, got.command, got.frame),
            (d.x, d.y, d.seq, d.command, d.frame)
        );
        assert_eq!(got.z.to_bits(), d.z.to_bits());
        for (a, b) in [
            (got.param1, d.param1),
            (got.param2, d.param2),
            (got.param3, d.param3),
            (got.param4, d.param4),
        ] {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!(
            (got.current, got.autocontinue, got.mission_type),
            (d.current, d.autocontinue, d.mission_type)
        );
        assert_eq!((got.target_system, got.target_component), (255, 190));
    }
}

#[test]
fn a_100_item_float_upload_with_legacy_requests_is_bit_identical() {
    let mut s = server();
    let sent: Vec<MISSION_ITEM_DATA> = (0..100)
        .map(|i| {
            let d = wp(i);
            MISSION_ITEM_DATA {
                param1: d.param1,
                param2: d.param2,
                param3: d.param3,
                param4: d.param4,
                x: 47.397_742 + f32::from(i) * 3.7e-6,
                y: 8.545_594 - f32::from(i) * 5.3e-6,
                z: d.z,
                seq: i,
                command: d.command,
                target_system: 1,
                target_component: 0,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                current: d.current,
                autocontinue: 1,
                mission_type: T::MAV_MISSION_TYPE_MISSION,
            }
        })
        .collect();
    let mut replies = s.handle(GCS, &count(100, T::MAV_MISSION_TYPE_MISSION), 0);
    // The first request is REQUEST_INT; after the first float item they are legacy.
    assert_eq!(request(&replies), (0, false));
    for d in &sent {
        if d.seq > 0 {
            assert_eq!(request(&replies), (d.seq, true));
        }
        replies = s.handle(GCS, &MavMessage::MISSION_ITEM(d.clone()), 1);
    }
    assert_eq!(ack(&replies).0, R::MAV_MISSION_ACCEPTED);
    for d in &sent {
        let r = s.handle(
            GCS,
            &MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq: d.seq,
                target_system: 1,
                target_component: 1,
                mission_type: T::MAV_MISSION_TYPE_MISSION,
            }),
            2,
        );
        let MavMessage::MISSION_ITEM(got) = &r[0].msg else {
            panic!("{r:?}")
        };
        let bits = |m: &MISSION_ITEM_DATA| {
            [m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z].map(f32::to_bits)
        };
        assert_eq!(bits(got), bits(d), "seq {}", d.seq);
        assert_eq!(
            (got.seq, got.command, got.frame, got.current),
            (d.seq, d.command, d.frame, d.current)
        );
    }
}

fn req_int(seq: u16, mission_type: T) -> MavMessage {
    MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
        seq,
        target_system: 1,
        target_component: 1,
        mission_type,
    })
}

fn clear_all(mission_type: T) -> MavMessage {
    MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type,
    })
}

// ---- timing and recovery -----------------------------------------------------------

#[test]
fn an_interrupted_upload_is_re_requested_every_250_ms_for_5_s_then_cancelled() {
    let (mut s, before) = server_with_mission();
    let msgs: Vec<_> = (0..10).map(|i| int_msg(wp(i))).collect();
    let mut replies = s.handle(GCS, &count(10, T::MAV_MISSION_TYPE_MISSION), 1000);
    for (i, m) in msgs.iter().take(5).enumerate() {
        assert_eq!(request(&replies).0 as usize, i);
        replies = s.handle(GCS, m, 1000);
    }
    assert_eq!(request(&replies).0, 5);
    // Silence. Nothing before 250 ms.
    assert!(s.poll(1249).is_empty());
    let mut resent_at = Vec::new();
    let mut cancelled_at = None;
    for t in (1250..=7000).step_by(10) {
        let r = s.poll(t);
        if r.is_empty() {
            continue;
        }
        match &r[r.len() - 1].msg {
            MavMessage::MISSION_REQUEST_INT(q) => {
                assert_eq!(q.seq, 5);
                assert_eq!(r[0].addr, GCS.addr);
                resent_at.push(t);
            }
            MavMessage::MISSION_ACK(a) => {
                assert_eq!(a.mavtype, R::MAV_MISSION_OPERATION_CANCELLED);
                cancelled_at = Some(t);
                break;
            }
            m => panic!("{m:?}"),
        }
    }
    // PX4: every 250 ms, until 5 s without progress.
    let expected: Vec<u64> = (1..20).map(|k| 1000 + 250 * k).collect();
    assert_eq!(resent_at, expected);
    assert_eq!(cancelled_at, Some(6000));
    assert!(!s.upload_in_progress());
    assert!(s.poll(9000).is_empty());
    assert_plan_unchanged(&s, &before);
    assert!(s.take_events().is_empty());
}

#[test]
fn progress_restarts_the_5_s_timeout() {
    let mut s = server();
    s.handle(GCS, &count(3, T::MAV_MISSION_TYPE_MISSION), 0);
    for t in (250..5000).step_by(250) {
        assert_eq!(request(&s.poll(t)).0, 0, "at {t}");
    }
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(0)), 4900)).0, 1);
    for t in (5150..9900).step_by(250) {
        assert_eq!(request(&s.poll(t)).0, 1, "at {t}");
    }
    // A duplicate of item 0 is no progress.
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(0)), 9850)).0, 1);
    assert_eq!(ack(&s.poll(9900)).0, R::MAV_MISSION_OPERATION_CANCELLED);
}

#[test]
fn a_second_uploader_with_the_same_ids_from_another_port_is_denied_and_mixes_nothing() {
    let (mut s, _) = server_with_mission();
    let a: Vec<_> = (0..4).map(|i| int_msg(wp(i))).collect();
    let b: Vec<_> = (0..4)
        .map(|i| {
            let mut d = wp(i);
            d.y += 1000;
            int_msg(d)
        })
        .collect();
    assert_eq!(
        request(&s.handle(GCS, &count(4, T::MAV_MISSION_TYPE_MISSION), 0)).0,
        0
    );
    let r = s.handle(TWIN, &count(4, T::MAV_MISSION_TYPE_MISSION), 1);
    assert_eq!(ack(&r).0, R::MAV_MISSION_DENIED);
    assert!(r.iter().all(|x| x.addr == TWIN.addr), "{r:?}");
    // The twin's items are refused, never taken into the running upload.
    for (k, m) in b.iter().enumerate() {
        let r = s.handle(TWIN, m, 2 + k as u64);
        assert_eq!(ack(&r).0, R::MAV_MISSION_DENIED);
        assert_eq!(r[0].addr, TWIN.addr);
    }
    let mut replies = Vec::new();
    for (k, m) in a.iter().enumerate() {
        replies = s.handle(GCS, m, 10 + k as u64);
        assert_eq!(replies[0].addr, GCS.addr);
    }
    assert_eq!(ack(&replies).0, R::MAV_MISSION_ACCEPTED);
    let stored: Vec<i32> = s
        .plan(PlanKind::Mission)
        .items
        .iter()
        .map(|i| (i.y * 1e7).round() as i32)
        .collect();
    assert_eq!(stored, (0..4).map(|i| wp(i).y).collect::<Vec<_>>());
    // The twin's repeat of its last item is no lost-ACK repeat of the owner's upload.
    assert_eq!(
        ack(&s.handle(TWIN, &a[3], 20)).0,
        R::MAV_MISSION_INVALID_SEQUENCE
    );
    // Done: the twin's own upload is taken now.
    let r = upload(&mut s, TWIN, &b, T::MAV_MISSION_TYPE_MISSION);
    assert_eq!(ack(&r).0, R::MAV_MISSION_ACCEPTED);
}

#[test]
fn an_abandoned_upload_blocks_others_until_its_5_s_timeout() {
    let mut s = server();
    s.handle(GCS, &count(3, T::MAV_MISSION_TYPE_MISSION), 0);
    assert_eq!(
        ack(&s.handle(TWIN, &count(3, T::MAV_MISSION_TYPE_MISSION), 4000)).0,
        R::MAV_MISSION_DENIED
    );
    let r = (1..=30)
        .map(|k| s.poll(k * 250))
        .find(|r| r.len() == 2)
        .unwrap();
    assert_eq!(ack(&r).0, R::MAV_MISSION_OPERATION_CANCELLED);
    assert_eq!(
        request(&s.handle(TWIN, &count(3, T::MAV_MISSION_TYPE_MISSION), 5100)).0,
        0
    );
}

#[test]
fn a_download_reads_the_plan_it_was_announced_even_if_replaced_meanwhile() {
    let (mut s, before) = server_with_mission();
    let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
    });
    let req = |seq| {
        MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
            seq,
            target_system: 1,
            target_component: 1,
            mission_type: T::MAV_MISSION_TYPE_MISSION,
        })
    };
    let r = s.handle(OTHER, &list, 0);
    assert!(
        matches!(&r[0].msg, MavMessage::MISSION_COUNT(c) if c.count == 3 && c.opaque_id == before.id)
    );
    let item_y = |r: &[Reply]| match &r[0].msg {
        MavMessage::MISSION_ITEM_INT(i) => i.y,
        m => panic!("{m:?}"),
    };
    assert_eq!(item_y(&s.handle(OTHER, &req(0), 10)), wp(0).y);
    // GCS replaces the mission with 5 other items during the download.
    let new: Vec<_> = (0..5)
        .map(|i| {
            let mut d = wp(i);
            d.y += 1000;
            int_msg(d)
        })
        .collect();
    assert_eq!(
        ack(&upload(&mut s, GCS, &new, T::MAV_MISSION_TYPE_MISSION)).0,
        R::MAV_MISSION_ACCEPTED
    );
    // OTHER goes on reading the old plan, whole.
    assert_eq!(item_y(&s.handle(OTHER, &req(1), 4000)), wp(1).y);
    assert_eq!(item_y(&s.handle(OTHER, &req(2), 8000)), wp(2).y);
    // Its ACK ends the download: a new request reads the stored plan.
    let done = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: R::MAV_MISSION_ACCEPTED,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    assert!(s.handle(OTHER, &done, 8001).is_empty());
    assert_eq!(item_y(&s.handle(OTHER, &req(2), 8002)), wp(2).y + 1000);
    // A download idle for 5 s is forgotten too.
    s.handle(OTHER, &list, 9000);
    let clear = MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
    });
    s.handle(GCS, &clear, 9001);
    assert_eq!(item_y(&s.handle(OTHER, &req(4), 13_000)), wp(4).y + 1000);
    assert!(s.poll(18_001).is_empty());
    assert_eq!(
        ack(&s.handle(OTHER, &req(4), 18_002)).0,
        R::MAV_MISSION_INVALID_SEQUENCE
    );
}

#[test]
fn a_cancel_from_the_uploader_drops_the_upload() {
    let (mut s, before) = server_with_mission();
    s.handle(GCS, &count(3, T::MAV_MISSION_TYPE_MISSION), 0);
    s.handle(GCS, &int_msg(wp(0)), 1);
    let cancel = MavMessage::MISSION_ACK(MISSION_ACK_DATA {
        target_system: 1,
        target_component: 1,
        mavtype: R::MAV_MISSION_OPERATION_CANCELLED,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    assert!(s.handle(GCS, &cancel, 2).is_empty());
    assert!(!s.upload_in_progress());
    assert!(s.poll(10_000).is_empty());
    assert_plan_unchanged(&s, &before);
}

#[test]
fn duplicate_and_out_of_order_items_re_request_the_expected_seq() {
    let mut s = server();
    s.handle(GCS, &count(4, T::MAV_MISSION_TYPE_MISSION), 0);
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(0)), 1)), (1, false));
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(1)), 2)), (2, false));
    // Duplicate of 1: dropped, 2 requested again.
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(1)), 3)), (2, false));
    // Out of order 3: dropped, 2 requested again.
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(3)), 4)), (2, false));
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(2)), 5)), (3, false));
    let (code, _, id) = ack(&s.handle(GCS, &int_msg(wp(3)), 6));
    assert_eq!(code, R::MAV_MISSION_ACCEPTED);
    let plan = s.plan(PlanKind::Mission);
    assert_eq!(plan.items.len(), 4);
    assert!(
        plan.items
            .iter()
            .enumerate()
            .all(|(i, it)| usize::from(it.seq) == i)
    );
    assert_eq!(plan.id, id);
}

#[test]
fn a_repeated_last_item_re_sends_the_lost_accept() {
    let mut s = server();
    let msgs: Vec<_> = (0..3).map(|i| int_msg(wp(i))).collect();
    let (_, _, id) = ack(&upload(&mut s, GCS, &msgs, T::MAV_MISSION_TYPE_MISSION));
    assert_eq!(s.take_events().len(), 1);
    let r = s.handle(GCS, &msgs[2], 100);
    assert_eq!(
        ack(&r),
        (R::MAV_MISSION_ACCEPTED, T::MAV_MISSION_TYPE_MISSION, id)
    );
    assert!(s.take_events().is_empty(), "no second replace");
    assert_eq!(s.plan(PlanKind::Mission).id, id);
    // From another peer it is just out of sequence.
    assert_eq!(
        ack(&s.handle(OTHER, &msgs[2], 101)).0,
        R::MAV_MISSION_INVALID_SEQUENCE
    );
}

#[test]
fn a_repeated_count_re_sends_the_request_and_a_new_count_restarts() {
    let mut s = server();
    assert_eq!(
        request(&s.handle(GCS, &count(3, T::MAV_MISSION_TYPE_MISSION), 0)).0,
        0
    );
    // MAVSDK resends COUNT when it missed our request.
    assert_eq!(
        request(&s.handle(GCS, &count(3, T::MAV_MISSION_TYPE_MISSION), 500)).0,
        0
    );
    assert!(
        s.poll(600).is_empty(),
        "the resent COUNT restarted the retry timer"
    );
    assert_eq!(request(&s.handle(GCS, &int_msg(wp(0)), 700)).0, 1);
    // A new COUNT after an item restarts the upload from 0.
    assert_eq!(
        request(&s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 800)).0,
        0
    );
    s.handle(GCS, &int_msg(wp(0)), 801);
    assert_eq!(
        ack(&s.handle(GCS, &int_msg(wp(1)), 802)).0,
        R::MAV_MISSION_ACCEPTED
    );
    assert_eq!(s.plan(PlanKind::Mission).items.len(), 2);
}

// ---- download, clear, set current, kinds -----------------------------------------

#[test]
fn a_burst_of_requests_is_answered_one_item_each() {
    let (mut s, _) = server_with_mission();
    let burst = [2u16, 0, 1, 1, 7];
    let answers: Vec<Vec<Reply>> = burst
        .iter()
        .map(|&q| s.handle(GCS, &req_int(q, T::MAV_MISSION_TYPE_MISSION), 0))
        .collect();
    for (q, r) in burst.iter().zip(answers.iter()) {
        match &r[r.len() - 1].msg {
            MavMessage::MISSION_ITEM_INT(it) => assert_eq!(it.seq, *q),
            MavMessage::MISSION_ACK(a) => {
                assert_eq!(*q, 7);
                assert_eq!(a.mavtype, R::MAV_MISSION_INVALID_SEQUENCE);
            }
            m => panic!("{m:?}"),
        }
    }
    assert!(matches!(&answers[1][0].msg, MavMessage::MISSION_ITEM_INT(it) if it.current == 1));
}

fn fence_vertex(seq: u16) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        mission_type: T::MAV_MISSION_TYPE_FENCE,
        current: 0,
        ..with_params([4.0, 0.0, 0.0, 0.0])
    }
    .with_seq(seq)
}

fn rally_point(seq: u16) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_RALLY_POINT,
        frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        mission_type: T::MAV_MISSION_TYPE_RALLY,
        current: 0,
        ..with_params([0.0; 4])
    }
    .with_seq(seq)
}

trait WithSeq {
    fn with_seq(self, seq: u16) -> Self;
}
impl WithSeq for MISSION_ITEM_INT_DATA {
    fn with_seq(self, seq: u16) -> Self {
        MISSION_ITEM_INT_DATA { seq, ..self }
    }
}

#[test]
fn fence_and_rally_are_stored_apart_from_the_mission() {
    let (mut s, before) = server_with_mission();
    let fence: Vec<_> = (0..4).map(|i| int_msg(fence_vertex(i))).collect();
    let (code, t, fence_id) = ack(&upload(&mut s, GCS, &fence, T::MAV_MISSION_TYPE_FENCE));
    assert_eq!(
        (code, t),
        (R::MAV_MISSION_ACCEPTED, T::MAV_MISSION_TYPE_FENCE)
    );
    let rally: Vec<_> = (0..2).map(|i| int_msg(rally_point(i))).collect();
    let (code, _, rally_id) = ack(&upload(&mut s, GCS, &rally, T::MAV_MISSION_TYPE_RALLY));
    assert_eq!(code, R::MAV_MISSION_ACCEPTED);
    assert_eq!(
        s.take_events(),
        vec![
            Event::Replaced(PlanKind::Fence),
            Event::Replaced(PlanKind::Rally)
        ]
    );
    assert_plan_unchanged(&s, &before);
    assert_eq!(s.plan(PlanKind::Fence).items.len(), 4);
    assert_eq!(s.plan(PlanKind::Rally).items.len(), 2);
    let ids = [before.id, fence_id, rally_id];
    assert!(ids.iter().all(|&i| i != 0) && ids[0] != ids[1] && ids[1] != ids[2]);
    // Download of the fence gives fence items with mission_type FENCE.
    let r = s.handle(GCS, &req_int(3, T::MAV_MISSION_TYPE_FENCE), 0);
    let MavMessage::MISSION_ITEM_INT(it) = &r[0].msg else {
        panic!("{r:?}")
    };
    assert_eq!(
        (it.command, it.mission_type),
        (
            MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            T::MAV_MISSION_TYPE_FENCE
        )
    );
    // Clearing only the fence leaves the other two.
    assert_eq!(
        ack(&s.handle(GCS, &clear_all(T::MAV_MISSION_TYPE_FENCE), 0)).0,
        R::MAV_MISSION_ACCEPTED
    );
    assert!(s.plan(PlanKind::Fence).items.is_empty());
    assert_eq!(s.plan(PlanKind::Rally).items.len(), 2);
    assert_plan_unchanged(&s, &before);
    // A mission item in a fence upload is unsupported there.
    s.handle(GCS, &count(1, T::MAV_MISSION_TYPE_FENCE), 0);
    let wrong = MISSION_ITEM_INT_DATA {
        mission_type: T::MAV_MISSION_TYPE_FENCE,
        ..wp(0)
    };
    assert_eq!(
        ack(&s.handle(GCS, &int_msg(wrong), 1)).0,
        R::MAV_MISSION_UNSUPPORTED
    );
}

#[test]
fn clear_all_with_all_clears_the_three_plans() {
    let (mut s, before) = server_with_mission();
    upload(
        &mut s,
        GCS,
        &[int_msg(fence_vertex(0))],
        T::MAV_MISSION_TYPE_FENCE,
    );
    upload(
        &mut s,
        GCS,
        &[int_msg(rally_point(0))],
        T::MAV_MISSION_TYPE_RALLY,
    );
    s.take_events();
    let (code, t, id) = ack(&s.handle(GCS, &clear_all(T::MAV_MISSION_TYPE_ALL), 0));
    assert_eq!(
        (code, t),
        (R::MAV_MISSION_ACCEPTED, T::MAV_MISSION_TYPE_ALL)
    );
    for k in PlanKind::ALL {
        assert!(s.plan(k).items.is_empty(), "{k:?}");
        assert_ne!(s.plan(k).id, 0);
    }
    assert_eq!(id, s.plan(PlanKind::Mission).id);
    assert_ne!(id, before.id);
    assert_eq!(
        s.take_events(),
        vec![
            Event::Cleared(PlanKind::Mission),
            Event::Cleared(PlanKind::Fence),
            Event::Cleared(PlanKind::Rally)
        ]
    );
}

#[test]
fn a_count_of_zero_clears_the_plan_with_a_new_id() {
    let (mut s, before) = server_with_mission();
    let (code, _, id) = ack(&s.handle(GCS, &count(0, T::MAV_MISSION_TYPE_MISSION), 0));
    assert_eq!(code, R::MAV_MISSION_ACCEPTED);
    assert!(id != 0 && id != before.id);
    assert!(s.plan(PlanKind::Mission).items.is_empty());
    assert_eq!(s.take_events(), vec![Event::Cleared(PlanKind::Mission)]);
}

#[test]
fn set_current_in_range_raises_an_event_and_out_of_range_warns() {
    let (mut s, _) = server_with_mission();
    let set = |seq| {
        MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
            seq,
            target_system: 1,
            target_component: 0,
        })
    };
    assert!(s.handle(GCS, &set(2), 0).is_empty());
    assert_eq!(s.take_events(), vec![Event::SetCurrent(2)]);
    let r = s.handle(GCS, &set(3), 0);
    assert!(s.take_events().is_empty());
    let MavMessage::STATUSTEXT(t) = &r[0].msg else {
        panic!("{r:?}")
    };
    assert_eq!(t.severity, MavSeverity::MAV_SEVERITY_WARNING);
    assert_eq!(
        t.text.to_str().unwrap(),
        "Set current refused: no item 3, mission has 3"
    );
}

#[test]
fn messages_for_another_system_or_component_are_ignored() {
    let mut s = server();
    let for_sys2 = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 2,
        target_component: 1,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    assert!(s.handle(GCS, &for_sys2, 0).is_empty());
    let for_comp9 = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 2,
        target_system: 1,
        target_component: 9,
        mission_type: T::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    });
    assert!(s.handle(GCS, &for_comp9, 0).is_empty());
    assert!(!s.upload_in_progress());
    let heartbeat = MavMessage::HEARTBEAT(Default::default());
    assert!(s.handle(GCS, &heartbeat, 0).is_empty());
}

#[test]
fn an_unknown_command_on_the_wire_decodes_raw_from_a_truncated_payload() {
    let item = MISSION_ITEM_INT_DATA {
        target_component: 1,
        ..wp(4)
    };
    let mut buf = [0u8; 64];
    let n = item.ser(MavlinkVersion::V2, &mut buf);
    buf[30..32].copy_from_slice(&42424u16.to_le_bytes());
    let payload = &buf[..n];
    assert!(n < 38, "MAVLink 2 truncated the zero mission_type");
    assert!(MavMessage::parse(MavlinkVersion::V2, 73, payload).is_err());
    let raw = decode_unparsed_item(73, payload).unwrap();
    assert_eq!(
        raw,
        UnparsedItem {
            seq: 4,
            command: 42424,
            frame: 3,
            mission_type: 0,
            target_system: 1,
            target_component: 1,
        }
    );
    assert_eq!(decode_unparsed_item(76, payload), None);
}

#[test]
fn set_limits_applies_to_later_items() {
    let mut s = server();
    let takeoff = MISSION_ITEM_INT_DATA {
        command: MavCmd::MAV_CMD_NAV_TAKEOFF,
        z: 20.0,
        ..with_params([0.0, 0.0, 0.0, f32::NAN])
    }
    .with_seq(0);
    assert_eq!(
        ack(&upload(
            &mut s,
            GCS,
            &[int_msg(takeoff.clone())],
            T::MAV_MISSION_TYPE_MISSION
        ))
        .0,
        R::MAV_MISSION_ACCEPTED
    );
    s.set_limits(Limits {
        max_alt_m: 10.0,
        ..LIMITS
    });
    let r = upload(
        &mut s,
        GCS,
        &[int_msg(takeoff)],
        T::MAV_MISSION_TYPE_MISSION,
    );
    let ((code, _, _), text) = ack_with_text(&r);
    assert_eq!(code, R::MAV_MISSION_INVALID_PARAM7);
    assert_eq!(text, "Item 0 refused: 20.0 m, ceiling 10.0 m");
}

/// Every refusal of the protocol itself (not of an item's fields): its code and its text.
#[test]
fn every_protocol_refusal_answers_its_code_and_a_statustext_saying_why() {
    let texts = |r: &[Reply]| -> (R, String) {
        let ((code, _, _), text) = ack_with_text(r);
        (code, text)
    };
    // MISSION_COUNT for mission_type ALL.
    let mut s = server();
    let r = s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_ALL), 0);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_ERROR,
            "Upload refused: mission_type ALL names no plan".into()
        )
    );
    // Beyond the capacity.
    let r = s.handle(GCS, &count(2000, T::MAV_MISSION_TYPE_MISSION), 0);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_NO_SPACE,
            "Mission refused: 2000 items, capacity 1000".into()
        )
    );
    // A second uploader.
    s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 0);
    let r = s.handle(OTHER, &count(2, T::MAV_MISSION_TYPE_MISSION), 1);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_DENIED,
            "Mission refused: another client is uploading".into()
        )
    );
    let r = s.handle(OTHER, &clear_all(T::MAV_MISSION_TYPE_MISSION), 1);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_DENIED,
            "Clear refused: another client is uploading".into()
        )
    );
    // An item of another plan, and one beyond the count.
    let fence_item = MISSION_ITEM_INT_DATA {
        mission_type: T::MAV_MISSION_TYPE_FENCE,
        ..wp(0)
    };
    let r = s.handle(GCS, &int_msg(fence_item), 2);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_ERROR,
            "Item 0 refused: mission_type 1".into()
        )
    );
    s.handle(GCS, &count(2, T::MAV_MISSION_TYPE_MISSION), 3);
    let r = s.handle(GCS, &int_msg(wp(5)), 4);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_INVALID_SEQUENCE,
            "Item 5 refused: beyond the count 2".into()
        )
    );
    // Items the dialect cannot parse.
    for (command, frame, code, text) in [
        (
            60000u16,
            3u8,
            R::MAV_MISSION_UNSUPPORTED,
            "Item 0 refused: command 60000 unsupported",
        ),
        (
            16,
            200,
            R::MAV_MISSION_UNSUPPORTED_FRAME,
            "Item 0 refused: frame 200 unsupported",
        ),
    ] {
        s.handle(GCS, &count(1, T::MAV_MISSION_TYPE_MISSION), 5);
        let raw = UnparsedItem {
            seq: 0,
            command,
            frame,
            mission_type: 0,
            target_system: 0,
            target_component: 0,
        };
        let r = s.handle_unparsed_item(GCS, raw, 6);
        assert_eq!(texts(&r), (code, text.into()));
    }
    // An upload given up.
    s.handle(GCS, &count(3, T::MAV_MISSION_TYPE_MISSION), 0);
    let r = (1..=30)
        .map(|k| s.poll(k * 250))
        .find(|r| r.len() == 2)
        .expect("cancelled");
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_OPERATION_CANCELLED,
            "Mission refused: no item 0 for 5.0 s".into()
        )
    );
    // Downloads.
    let r = s.handle(GCS, &req_int(4, T::MAV_MISSION_TYPE_MISSION), 0);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_INVALID_SEQUENCE,
            "Mission refused: no item 4, the plan has 0".into()
        )
    );
    let r = s.handle(GCS, &req_int(0, T::MAV_MISSION_TYPE_ALL), 0);
    assert_eq!(
        texts(&r),
        (
            R::MAV_MISSION_ERROR,
            "Download refused: mission_type ALL names no plan".into()
        )
    );
}

/// A fence plan is checked whole: a polygon cut short is refused naming where it breaks,
/// and a mission leg across a stored exclusion polygon is refused at upload.
#[test]
fn a_broken_polygon_and_a_leg_through_an_exclusion_zone_are_refused_at_upload() {
    let mut s = server();
    let vertex = |seq: u16, n: f32, x: i32, y: i32, cmd| MISSION_ITEM_INT_DATA {
        seq,
        command: cmd,
        frame: MavFrame::MAV_FRAME_GLOBAL,
        mission_type: T::MAV_MISSION_TYPE_FENCE,
        x,
        y,
        z: 0.0,
        ..with_params([n, 0.0, 0.0, 0.0])
    };
    let excl = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION;
    // About 1 m north of home, a 0.6 m square across the home meridian.
    let (lat0, lon0) = (473_977_420, 85_455_940);
    let cut = [
        vertex(0, 4.0, lat0 + 60, lon0 - 40, excl),
        vertex(1, 4.0, lat0 + 60, lon0 + 40, excl),
    ];
    let r = upload(&mut s, GCS, &cut.map(int_msg), T::MAV_MISSION_TYPE_FENCE);
    let ((code, _, _), text) = ack_with_text(&r);
    assert_eq!(
        (code, text.as_str()),
        (
            R::MAV_MISSION_INVALID_PARAM1,
            "Fence item 1 refused: polygon of 4 has 2 vertices"
        )
    );
    let square = [
        vertex(0, 4.0, lat0 + 60, lon0 - 40, excl),
        vertex(1, 4.0, lat0 + 60, lon0 + 40, excl),
        vertex(2, 4.0, lat0 + 120, lon0 + 40, excl),
        vertex(3, 4.0, lat0 + 120, lon0 - 40, excl),
    ];
    let r = upload(&mut s, GCS, &square.map(int_msg), T::MAV_MISSION_TYPE_FENCE);
    assert_eq!(ack(&r).0, R::MAV_MISSION_ACCEPTED);
    let point = |seq: u16, x: i32| MISSION_ITEM_INT_DATA {
        seq,
        x,
        y: lon0,
        z: 2.0,
        ..wp(seq)
    };
    let crossing = [point(0, lat0), point(1, lat0 + 200)];
    let r = upload(
        &mut s,
        GCS,
        &crossing.map(int_msg),
        T::MAV_MISSION_TYPE_MISSION,
    );
    let ((code, _, _), text) = ack_with_text(&r);
    assert_eq!(
        (code, text.as_str()),
        (
            R::MAV_MISSION_INVALID_PARAM5_X,
            "Item 1 refused: leg hits exclusion zone 1"
        )
    );
    assert!(s.plan(PlanKind::Mission).items.is_empty());
    let beside = [
        point(0, lat0),
        MISSION_ITEM_INT_DATA {
            y: lon0 + 200,
            ..point(1, lat0 + 200)
        },
    ];
    let r = upload(
        &mut s,
        GCS,
        &beside.map(int_msg),
        T::MAV_MISSION_TYPE_MISSION,
    );
    assert_eq!(ack(&r).0, R::MAV_MISSION_ACCEPTED);
}
