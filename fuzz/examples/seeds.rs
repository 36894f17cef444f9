//! Writes the seed corpus of every fuzz target into `fuzz/corpus/<target>/` (run it from
//! anywhere: `cargo run --manifest-path fuzz/Cargo.toml --example seeds`). Seeds are real
//! frames from the dialect's own encoder and the simulator's own step encoder, wrapped in
//! each target's input format, plus CRC-valid frames with wrong lengths, unknown ids and
//! unknown enum values. Before writing, every hand-laid payload builder of the fuzz crate
//! is checked against the dialect's parser, so the targets' typed operations mean what they
//! say.

#![allow(deprecated)]

use std::path::{Path, PathBuf};

use mambo_fuzz::payload::{self, ItemFields};
use mambo_fuzz::{FrameSpec, REPO, payload_of};
use mavlink::dialects::common::{
    AttitudeTargetTypemask, COMMAND_LONG_DATA, HEARTBEAT_DATA, HIL_ACTUATOR_CONTROLS_DATA,
    HilActuatorControlsFlags, MANUAL_CONTROL_DATA, MISSION_COUNT_DATA, MavAutopilot, MavCmd,
    MavFrame, MavMessage, MavMissionType, MavModeFlag, MavState, MavType, PARAM_REQUEST_LIST_DATA,
    PositionTargetTypemask, SET_ATTITUDE_TARGET_DATA, SET_POSITION_TARGET_LOCAL_NED_DATA,
    SYS_STATUS_DATA,
};
use mavlink::{MavHeader, MavlinkVersion, Message as _};
use simulator::bridge::{frame_encoder, sensor_messages};
use simulator::world::World;

type Seeds = Vec<(&'static str, Vec<u8>)>;

fn gcs_frame(msg: &MavMessage) -> Vec<u8> {
    let mut buf = Vec::new();
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    if let Err(e) = mavlink::write_v2_msg(&mut buf, header, msg) {
        panic!("encoding {msg:?}: {e}");
    }
    buf
}

/// A raw-datagram operation of `gcs_receive`.
fn raw(frame: &[u8]) -> Vec<u8> {
    assert!(
        frame.len() <= 255,
        "a raw seed datagram is at most 255 bytes"
    );
    let mut op = vec![0u8, frame.len() as u8];
    op.extend_from_slice(frame);
    op
}

/// How a `gcs_receive` operation is sent (its first byte divided by 10, over 8).
#[derive(Clone, Copy)]
enum Sent {
    Plain = 0,
    Signed = 1,
    WrongKey = 2,
    Replay = 3,
}

/// A raw-datagram operation of `gcs_receive` from ground station `peer` (0..4) on `link`
/// (0 GCS, 1 API), sent as `sent` (signed inputs only).
fn raw_from(peer: u8, link: u8, sent: Sent, frame: &[u8]) -> Vec<u8> {
    let sel = (sent as u8) * 8 + link * 4 + peer;
    // The op byte is 10 * sel (op 0, raw): a replay exists only from peers 0 and 1 on the
    // GCS link (sel 24 and 25).
    assert!(
        peer < 4 && link < 2 && sel <= 25,
        "no op byte for {peer}/{link}"
    );
    let mut op = raw(frame);
    op[0] = sel * 10;
    op
}

/// A tick operation of `gcs_receive`: `n` lockstep steps (1..=256).
fn tick(n: u16) -> Vec<u8> {
    vec![8, (n.clamp(1, 256) - 1) as u8]
}

fn parse(id: u32, p: &[u8]) -> MavMessage {
    match MavMessage::parse(MavlinkVersion::V2, id, p) {
        Ok(m) => m,
        Err(e) => panic!("builder of id {id} does not parse: {e:?}"),
    }
}

/// Every payload builder against the dialect's parser.
fn check_builders() {
    let MavMessage::COMMAND_LONG(c) = parse(
        76,
        &payload::command_long(400, [1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 7.5], (1, 2), 3),
    ) else {
        panic!("not COMMAND_LONG")
    };
    assert_eq!(c.command, MavCmd::MAV_CMD_COMPONENT_ARM_DISARM);
    assert_eq!((c.param1, c.param2, c.param7), (1.0, 21196.0, 7.5));
    assert_eq!(
        (c.target_system, c.target_component, c.confirmation),
        (1, 2, 3)
    );

    let MavMessage::COMMAND_INT(c) = parse(
        75,
        &payload::command_int(
            34,
            [5.0, 1.0, 0.0, 6.0],
            (473_977_420, 85_455_940, 20.0),
            6,
            (1, 1),
        ),
    ) else {
        panic!("not COMMAND_INT")
    };
    assert_eq!(c.command, MavCmd::MAV_CMD_DO_ORBIT);
    assert_eq!(
        (c.x, c.y, c.z, c.param4),
        (473_977_420, 85_455_940, 20.0, 6.0)
    );
    assert_eq!(c.frame, MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT);

    let MavMessage::MISSION_COUNT(m) = parse(44, &payload::mission_count(3, 1, (1, 1))) else {
        panic!("not MISSION_COUNT")
    };
    assert_eq!(m.count, 3);
    assert_eq!(m.mission_type, MavMissionType::MAV_MISSION_TYPE_FENCE);

    let f = ItemFields {
        params: [1.0, 2.0, 0.0, f32::NAN],
        x: 473_977_420,
        y: -85_455_940,
        z: 12.5,
        seq: 7,
        command: 16,
        frame: 6,
        current: 1,
        autocontinue: 1,
        mission_type: 0,
    };
    let MavMessage::MISSION_ITEM_INT(d) = parse(73, &payload::mission_item(&f, (1, 1))) else {
        panic!("not MISSION_ITEM_INT")
    };
    assert_eq!((d.x, d.y, d.z, d.seq), (473_977_420, -85_455_940, 12.5, 7));
    assert_eq!(d.command, MavCmd::MAV_CMD_NAV_WAYPOINT);
    assert_eq!((d.current, d.autocontinue, d.param2), (1, 1, 2.0));
    assert!(d.param4.is_nan());
    let float = ItemFields {
        x: 47.5f32.to_bits() as i32,
        ..f
    };
    let MavMessage::MISSION_ITEM(d) = parse(39, &payload::mission_item(&float, (1, 1))) else {
        panic!("not MISSION_ITEM")
    };
    assert_eq!((d.x, d.seq), (47.5, 7));

    let MavMessage::PARAM_SET(p) =
        parse(23, &payload::param_set(b"MIS_TAKEOFF_ALT", 3.0, 9, (1, 1)))
    else {
        panic!("not PARAM_SET")
    };
    assert_eq!(p.param_id.to_str().ok(), Some("MIS_TAKEOFF_ALT"));
    assert_eq!(p.param_value, 3.0);
    let MavMessage::PARAM_REQUEST_READ(r) =
        parse(20, &payload::param_request_read(-1, b"CTRL_LAW", (1, 1)))
    else {
        panic!("not PARAM_REQUEST_READ")
    };
    assert_eq!(
        (r.param_index, r.param_id.to_str().ok()),
        (-1, Some("CTRL_LAW"))
    );
    let MavMessage::HEARTBEAT(h) = parse(0, &payload::heartbeat(6, 8, 0, 0)) else {
        panic!("not HEARTBEAT")
    };
    assert_eq!(h.mavtype, MavType::MAV_TYPE_GCS);
    let MavMessage::MISSION_REQUEST_INT(r) = parse(51, &payload::seq_target_type(4, (1, 1), 2))
    else {
        panic!("not MISSION_REQUEST_INT")
    };
    assert_eq!(
        (r.seq, r.mission_type),
        (4, MavMissionType::MAV_MISSION_TYPE_RALLY)
    );
    assert!(matches!(
        parse(47, &payload::mission_ack((1, 1), 2, 0)),
        MavMessage::MISSION_ACK(_)
    ));
    assert!(matches!(
        parse(43, &payload::target_and_type((1, 1), 0)),
        MavMessage::MISSION_REQUEST_LIST(_)
    ));
    // The frame builder gives the same bytes as the dialect's encoder.
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    assert_eq!(FrameSpec::gcs(0, payload_of(&hb)).build(), gcs_frame(&hb));
}

fn gcs_hb() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

fn long(command: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: 1,
        target_component: 1,
        confirmation: 0,
    })
}

fn item(seq: u16, command: u16, params: [f32; 4], x: i32, y: i32, z: f32) -> ItemFields {
    ItemFields {
        params,
        x,
        y,
        z,
        seq,
        command,
        frame: 6,
        current: u8::from(seq == 0),
        autocontinue: 1,
        mission_type: 0,
    }
}

fn gcs_receive_seeds() -> Seeds {
    let mut s: Seeds = Vec::new();
    let hb = gcs_frame(&gcs_hb());
    s.push(("heartbeat", raw(&hb)));
    s.push((
        "param-request-list",
        raw(&gcs_frame(&MavMessage::PARAM_REQUEST_LIST(
            PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
            },
        ))),
    ));
    s.push((
        "param-set-takeoff-alt",
        raw(&FrameSpec::gcs(23, payload::param_set(b"MIS_TAKEOFF_ALT", 2.0, 9, (1, 1))).build()),
    ));
    s.push((
        "param-set-nan",
        raw(&FrameSpec::gcs(
            23,
            payload::param_set(b"MPC_XY_CRUISE", f32::NAN, 9, (1, 1)),
        )
        .build()),
    ));
    // Arm, take off, fly, land: a whole flight by commands.
    let mut flight = raw(&hb);
    flight.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))));
    flight.extend(tick(40));
    flight.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        [f32::NAN; 7],
    ))));
    for _ in 0..6 {
        flight.extend(tick(256));
    }
    flight.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_NAV_LAND,
        [f32::NAN; 7],
    ))));
    flight.extend(tick(256));
    s.push(("arm-takeoff-land", flight));
    // Offboard: a position setpoint stream, DO_SET_MODE 6, an attitude target; then manual
    // control in Position mode (DO_SET_MODE 3), with a stick out of range between.
    let setpoint = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        z: -2.0,
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        type_mask: PositionTargetTypemask::from_bits_truncate(0b1101_1111_1000),
        ..SET_POSITION_TARGET_LOCAL_NED_DATA::default()
    });
    let attitude = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [0.996, 0.087, 0.0, 0.0],
        thrust: 0.48,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::from_bits_truncate(7),
        ..SET_ATTITUDE_TARGET_DATA::default()
    });
    let sticks = |x: i16, z: i16| {
        MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            x,
            z,
            target: 1,
            ..MANUAL_CONTROL_DATA::default()
        })
    };
    let mut offboard = raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    )));
    for _ in 0..4 {
        offboard.extend(raw(&gcs_frame(&setpoint)));
        offboard.extend(tick(64));
    }
    offboard.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))));
    for _ in 0..4 {
        offboard.extend(raw(&gcs_frame(&attitude)));
        offboard.extend(tick(64));
    }
    for (x, z) in [(0, 500), (1000, 500), (2000, 500), (0, 900)] {
        offboard.extend(raw(&gcs_frame(&sticks(x, z))));
        offboard.extend(tick(64));
    }
    offboard.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_DO_SET_MODE,
        [1.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))));
    offboard.extend(tick(256));
    s.push(("offboard-attitude-manual", offboard));
    // A three-item mission upload, then mission start.
    let mut mission = raw(&gcs_frame(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 3,
        target_system: 1,
        target_component: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        opaque_id: 0,
    })));
    let items = [
        item(0, 22, [0.0, 0.0, 0.0, f32::NAN], 0, 0, 2.0),
        item(
            1,
            16,
            [0.0, 0.5, 0.0, f32::NAN],
            473_977_600,
            85_456_000,
            2.0,
        ),
        item(2, 20, [0.0; 4], 0, 0, 0.0),
    ];
    for it in &items {
        mission.extend(raw(
            &FrameSpec::gcs(73, payload::mission_item(it, (1, 1))).build()
        ));
    }
    mission.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))));
    mission.extend(raw(&gcs_frame(&long(
        MavCmd::MAV_CMD_MISSION_START,
        [0.0; 7],
    ))));
    for _ in 0..8 {
        mission.extend(tick(256));
    }
    s.push(("mission-upload-start", mission));
    // Two copies of one script (same system and component id, different UDP ports, the
    // fuzz target's peers 0 and 1) upload three-item missions at once, interleaved.
    let count = |n: u16| {
        gcs_frame(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }))
    };
    let mut two = raw_from(0, 0, Sent::Plain, &count(3));
    two.extend(raw_from(1, 0, Sent::Plain, &count(3)));
    for it in &items {
        for peer in [0, 1] {
            two.extend(raw_from(
                peer,
                0,
                Sent::Plain,
                &FrameSpec::gcs(73, payload::mission_item(it, (1, 1))).build(),
            ));
        }
    }
    two.extend(tick(256));
    s.push(("two-uploaders-one-id", two));
    // A signed vehicle (first byte 128 or more): a heartbeat with another key, a signed
    // heartbeat and arm on the API link, a disarm with another key and one unsigned (both
    // refused), then the signed arm replayed on the GCS link.
    let arm = |v: f32| {
        gcs_frame(&long(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ))
    };
    let mut signed = raw_from(0, 1, Sent::WrongKey, &hb);
    signed.extend(raw_from(1, 1, Sent::Signed, &hb));
    signed.extend(raw_from(1, 1, Sent::Signed, &arm(1.0)));
    signed.extend(tick(40));
    signed.extend(raw_from(1, 1, Sent::WrongKey, &arm(0.0)));
    signed.extend(raw_from(2, 0, Sent::Plain, &arm(0.0)));
    signed.extend(raw_from(1, 0, Sent::Replay, &hb));
    signed.extend(tick(40));
    s.push(("signed-replay", signed));
    // The same upload through the typed operations (op 4: type 0, flags 8 = steps between).
    let mut typed = vec![4u8, 0, 0x08, 3, 0, 3];
    for _ in 0..3 {
        // flags, p1..p4, x, y, z, command 16, frame 6, then 20 steps.
        typed.extend([0u8, 0, 0, 0, 22, 3, 4, 5, 0, 5, 20]);
    }
    s.push(("mission-typed", typed));
    // Orbit and reposition by COMMAND_INT.
    s.push((
        "command-int-orbit",
        raw(&FrameSpec::gcs(
            75,
            payload::command_int(
                34,
                [5.0, 1.0, 0.0, 6.0],
                (473_977_420, 85_455_940, 20.0),
                6,
                (1, 1),
            ),
        )
        .build()),
    ));
    // Wrong lengths, unknown ids and enum values, all CRC-valid.
    let wrong = |id: u32, payload: Vec<u8>, len: Option<u8>| {
        raw(&FrameSpec {
            len,
            trim: false,
            ..FrameSpec::gcs(id, payload)
        }
        .build())
    };
    s.push(("heartbeat-len0", wrong(0, Vec::new(), Some(0))));
    s.push(("command-long-len0", wrong(76, Vec::new(), Some(0))));
    let sys = payload_of(&MavMessage::SYS_STATUS(SYS_STATUS_DATA::default()));
    s.push((
        "sys-status-len139-of-11",
        wrong(1, sys[..11].to_vec(), Some(139)),
    ));
    s.push(("serial-control-len0", wrong(126, Vec::new(), Some(0))));
    s.push(("local-position-len0", wrong(32, Vec::new(), Some(0))));
    s.push((
        "mission-item-int-len255",
        raw(&FrameSpec {
            len: Some(255),
            ..FrameSpec::gcs(73, payload::mission_item(&items[1], (1, 1)))
        }
        .build()),
    ));
    s.push(("unknown-id-42424", wrong(42424, vec![1, 2, 3], None)));
    s.push((
        "unknown-command-31000",
        raw(&FrameSpec::gcs(76, payload::command_long(31000, [0.0; 7], (1, 1), 0)).build()),
    ));
    s.push((
        "unknown-mission-frame",
        raw(&FrameSpec::gcs(
            73,
            payload::mission_item(
                &ItemFields {
                    frame: 200,
                    ..items[1]
                },
                (1, 1),
            ),
        )
        .build()),
    ));
    s.push((
        "heartbeat-v1",
        raw(&FrameSpec {
            v1: true,
            ..FrameSpec::gcs(0, payload_of(&gcs_hb()))
        }
        .build()),
    ));
    s.push((
        "heartbeat-signed",
        raw(&FrameSpec {
            incompat: mambo_fuzz::IFLAG_SIGNED,
            ..FrameSpec::gcs(0, payload_of(&gcs_hb()))
        }
        .build()),
    ));
    s
}

/// The simulator's real stream: `steps` lockstep steps of sensor messages at hover.
fn sensor_stream(steps: usize) -> Vec<u8> {
    let mut world = match World::new(mambo_fuzz::world_config().clone()) {
        Ok(w) => w,
        Err(e) => panic!("world: {e}"),
    };
    let mut encoder = frame_encoder();
    let mut buf = Vec::new();
    let first = world.initial_output();
    encoder.encode_all_into(&sensor_messages(&first), &mut buf);
    for _ in 0..steps {
        let out = world.step([0.0; 4]);
        encoder.encode_all_into(&sensor_messages(&out), &mut buf);
    }
    buf
}

fn actuators(time_usec: u64, c: f32) -> MavMessage {
    let mut controls = [0.0f32; 16];
    controls[..4].fill(c);
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        controls,
        mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
    })
}

fn ap_frame(msg: &MavMessage, seq: u8) -> Vec<u8> {
    let mut buf = Vec::new();
    let header = MavHeader {
        system_id: 1,
        component_id: 1,
        sequence: seq,
    };
    if let Err(e) = mavlink::write_v2_msg(&mut buf, header, msg) {
        panic!("encoding {msg:?}: {e}");
    }
    buf
}

fn sim_link_seeds() -> Seeds {
    let mut s: Seeds = Vec::new();
    // Mode byte: bit 0 autopilot side, bit 1 simulator side; bits 2.. read size - 1.
    let with = |mode: u8, idle: u8, stream: Vec<u8>| {
        let mut v = vec![mode, idle];
        v.extend(stream);
        v
    };
    // 600 steps (3 s) of hover sensors, large reads: the estimator aligns.
    s.push((
        "sensors-600-steps",
        with(1 | (63 << 2), 0, sensor_stream(600)),
    ));
    s.push((
        "sensors-20-steps-short-reads",
        with(1 | (6 << 2), 1, sensor_stream(20)),
    ));
    // The autopilot's side of the conversation.
    let mut answers = ap_frame(
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }),
        0,
    );
    answers.extend(ap_frame(
        &long(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [115.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ),
        1,
    ));
    for i in 0..30u8 {
        answers.extend(ap_frame(
            &actuators(u64::from(i) * 5000, 0.6),
            i.wrapping_add(2),
        ));
    }
    s.push((
        "actuators-30-steps",
        with(2 | (31 << 2), 0, answers.clone()),
    ));
    s.push((
        "both-sides-mixed",
        with(3 | (15 << 2), 1, {
            let mut v = sensor_stream(5);
            v.extend(&answers[..200]);
            v
        }),
    ));
    // Wrong lengths and hostile values, CRC-valid.
    let sim = |id: u32, payload: Vec<u8>, len: Option<u8>| {
        FrameSpec {
            system_id: 1,
            component_id: 51,
            len,
            trim: false,
            ..FrameSpec::gcs(id, payload)
        }
        .build()
    };
    s.push((
        "hil-sensor-len0",
        with(1 | (63 << 2), 0, sim(107, Vec::new(), Some(0))),
    ));
    s.push((
        "hil-actuator-len255",
        with(
            2 | (63 << 2),
            0,
            sim(93, payload_of(&actuators(5000, 0.5)), Some(255)),
        ),
    ));
    s.push((
        "hil-actuator-nan",
        with(2 | (63 << 2), 0, ap_frame(&actuators(5000, f32::NAN), 0)),
    ));
    s.push((
        "set-interval-inf",
        with(
            2 | (63 << 2),
            0,
            ap_frame(
                &long(
                    MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    [115.0, f32::INFINITY, 0.0, 0.0, 0.0, 0.0, 0.0],
                ),
                0,
            ),
        ),
    ));
    // Time running backwards: the stream of 10 steps, then the first step again.
    let mut back = sensor_stream(10);
    back.extend(sensor_stream(0));
    s.push(("sensors-time-backwards", with(1 | (63 << 2), 0, back)));
    s.push((
        "unknown-id",
        with(3 | (63 << 2), 0, sim(42424, vec![9; 20], None)),
    ));
    s
}

fn mission_validate_seeds() -> Seeds {
    let mut s: Seeds = Vec::new();
    // Op 3: MISSION_COUNT; op 0: MISSION_ITEM_INT (fields as `fields()` reads them).
    let count = |n: u8| vec![3u8, n, 0];
    // flags, p1..p4 (selector bytes into FLOATS), x, y (selectors into INTS), z (FLOATS),
    // seq u16, command (selector into ITEM_COMMANDS), frame (selector into FRAMES).
    let item = |seq: u8, cmd: u8, p: [u8; 4], xy: [u8; 2], z: u8, frame: u8| {
        vec![
            0u8, 0, p[0], p[1], p[2], p[3], xy[0], xy[1], z, seq, 0, cmd, frame,
        ]
    };
    let home = vec![0u8, 0, 0];
    let mut valid = home.clone();
    valid.extend(count(3));
    valid.extend(item(0, 4, [0, 0, 0, 22], [0, 0], 5, 5));
    valid.extend(item(1, 0, [0, 4, 0, 22], [3, 4], 5, 5));
    valid.extend(item(2, 2, [0, 0, 0, 0], [0, 0], 0, 2));
    valid.extend([4u8, 0, 0, 0, 0]); // MISSION_REQUEST_LIST
    valid.extend([6u8, 0xFA, 0x00]); // poll 250 ms later
    s.push(("upload-takeoff-waypoint-rtl", valid));
    let mut hostile = home.clone();
    hostile.extend(count(2));
    hostile.extend(item(0, 0, [22, 23, 24, 25], [7, 8], 23, 5));
    hostile.extend(item(0, 1, [29, 22, 0, 0], [9, 10], 25, 1));
    hostile.extend(item(0, 14, [0, 0, 0, 0], [0, 0], 0, 9));
    s.push(("nan-inf-huge-unknown", hostile));
    let mut fence = home;
    fence.extend([3u8, 2, 1]); // COUNT 2, fence
    fence.extend(vec![0u8, 12, 0, 0, 0, 0, 3, 4, 5, 0, 0, 9, 5]);
    fence.extend(vec![0u8, 12, 0, 0, 0, 0, 5, 6, 5, 1, 0, 9, 5]);
    s.push(("fence-upload", fence));
    s
}

fn write(target: &str, seeds: &Seeds) -> std::io::Result<()> {
    let dir: PathBuf = Path::new(REPO).join("fuzz/corpus").join(target);
    std::fs::create_dir_all(&dir)?;
    for entry in std::fs::read_dir(&dir)? {
        std::fs::remove_file(entry?.path())?;
    }
    for (name, bytes) in seeds {
        std::fs::write(dir.join(name), bytes)?;
    }
    println!("{}: {} seeds", dir.display(), seeds.len());
    Ok(())
}

fn main() -> std::io::Result<()> {
    check_builders();
    write("gcs_receive", &gcs_receive_seeds())?;
    write("sim_link", &sim_link_seeds())?;
    write("mission_validate", &mission_validate_seeds())?;
    Ok(())
}
