//! Mission transfers against the real binaries: two uploaders with the same MAVLink ids on
//! different UDP ports (one upload at a time, never a mix), MISSION_START with a first item
//! that is no item index, and transfer messages with a mission_type that names no plan.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::{Duration, Instant};

use e2e::{gcs_for, options, out_dir, same_items, start};
use mavlink::Message as _;
use mavlink::dialects::common::{MavCmd, MavMessage, MavMissionResult, MavResult};
use sitl::gcs::{GCS_COMPONENT_ID, GCS_SYSTEM_ID, Gcs};

use e2e::grid_mission as mission;

#[test]
fn two_uploaders_with_the_same_ids_on_two_ports_never_store_a_mix() {
    let dir = out_dir("mission_two_uploaders");
    let mut o = options(31, &dir);
    o.speed = sitl::launcher::Speed::Factor(1.0);
    let vehicle = o.gcs_addr();
    let mut first = gcs_for(&mut o);
    let sitl = start(o);
    first
        .wait_until("telemetry", Duration::from_secs(30), |t| {
            t.system_id.is_some()
        })
        .unwrap();
    // The same sysid/compid (255/190) from another UDP port.
    let mut second = Gcs::bind(0, vehicle).unwrap();
    let cap = Duration::from_secs(30);
    for trial in 0..4u32 {
        let (a, b) = (mission(20, 2 * trial), mission(20, 2 * trial + 1));
        let barrier = std::sync::Barrier::new(2);
        let (ra, rb) = std::thread::scope(|s| {
            let ta = s.spawn(|| {
                barrier.wait();
                first.upload_mission(&a, cap)
            });
            let tb = s.spawn(|| {
                barrier.wait();
                second.upload_mission(&b, cap)
            });
            (ta.join().unwrap().unwrap(), tb.join().unwrap().unwrap())
        });
        let stored = first.download_mission(cap).unwrap();
        assert!(
            same_items(&stored, &a) || same_items(&stored, &b),
            "trial {trial}: a mix is stored ({ra:?}, {rb:?})"
        );
        use MavMissionResult::{MAV_MISSION_ACCEPTED as OK, MAV_MISSION_DENIED as DENIED};
        match (ra, rb) {
            (OK, DENIED) => assert!(
                same_items(&stored, &a),
                "trial {trial}: A accepted, B stored"
            ),
            (DENIED, OK) => assert!(
                same_items(&stored, &b),
                "trial {trial}: B accepted, A stored"
            ),
            other => panic!("trial {trial}: one ACCEPTED and one DENIED expected, got {other:?}"),
        }
    }
    // Once the first is done, the other port's upload is taken.
    let c = mission(20, 99);
    assert_eq!(
        second.upload_mission(&c, cap).unwrap(),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    assert!(same_items(&first.download_mission(cap).unwrap(), &c));
    sitl.stop().unwrap();
}

/// A MAVLink 2 frame from 255/190 with a raw payload (for values the typed messages cannot
/// carry).
fn raw_frame(message_id: u32, payload: &[u8], sequence: u8) -> Vec<u8> {
    let mut frame = vec![
        0xFD,
        payload.len() as u8,
        0,
        0,
        sequence,
        GCS_SYSTEM_ID,
        GCS_COMPONENT_ID,
        message_id as u8,
        (message_id >> 8) as u8,
        (message_id >> 16) as u8,
    ];
    frame.extend_from_slice(payload);
    let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(message_id));
    frame.extend_from_slice(&crc.to_le_bytes());
    frame
}

/// Raw MISSION_ACKs (message 47) and STATUSTEXTs read from `gcs`'s socket for `wait`:
/// (target_system, type, mission_type) of each ACK, and the texts.
fn raw_acks(gcs: &Gcs, wait: Duration) -> (Vec<(u8, u8, u8)>, Vec<String>) {
    let (mut acks, mut texts) = (Vec::new(), Vec::new());
    let end = Instant::now() + wait;
    let mut buf = [0u8; 4096];
    while Instant::now() < end {
        let Ok((n, _)) = gcs.socket().recv_from(&mut buf) else {
            continue;
        };
        let mut reader = mavlink::MavlinkReader::new(&buf[..n]);
        for _ in 0..64 {
            let Ok(raw) = reader.read_any_raw_message::<MavMessage>() else {
                break;
            };
            let p = raw.payload();
            if raw.message_id() == 47 {
                let mut q = [0u8; 4];
                q[..p.len().min(4)].copy_from_slice(&p[..p.len().min(4)]);
                acks.push((q[0], q[2], q[3]));
            } else if let Ok(MavMessage::STATUSTEXT(t)) =
                MavMessage::parse(raw.version(), raw.message_id(), p)
            {
                texts.push(t.text.to_str().unwrap_or_default().to_string());
            }
        }
    }
    (acks, texts)
}

#[test]
fn transfers_with_a_mission_type_no_plan_has_are_answered_unsupported() {
    let dir = out_dir("mission_bad_type");
    let mut o = options(32, &dir);
    o.speed = sitl::launcher::Speed::Factor(1.0);
    let vehicle = o.gcs_addr();
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.system_id.is_some()
    })
    .unwrap();
    // A client of its own: only the answers to it arrive there.
    let probe = Gcs::bind(0, vehicle).unwrap();
    let unsupported = MavMissionResult::MAV_MISSION_UNSUPPORTED as u8;
    // The vehicle's system id (1 + instance), component 1.
    let sys = gcs.telemetry().system_id.unwrap();
    // MISSION_COUNT (44): count 3, target, mission_type 7; REQUEST_LIST (43) and
    // CLEAR_ALL (45): target, mission_type 7; REQUEST_INT (51): seq 0, target, type 7.
    let cases: [(u32, Vec<u8>, &str); 4] = [
        (44, vec![3, 0, sys, 1, 7], "Upload"),
        (43, vec![sys, 1, 7], "Download"),
        (45, vec![sys, 1, 7], "Clear"),
        (51, vec![0, 0, sys, 1, 7], "Download"),
    ];
    for (k, (id, payload, what)) in cases.iter().enumerate() {
        probe
            .socket()
            .send_to(&raw_frame(*id, payload, k as u8), vehicle)
            .unwrap();
        let (acks, texts) = raw_acks(&probe, Duration::from_millis(1500));
        assert_eq!(
            acks,
            vec![(GCS_SYSTEM_ID, unsupported, 7)],
            "message {id}: one MISSION_ACK UNSUPPORTED naming mission_type 7 (texts {texts:?})"
        );
        assert!(
            texts
                .iter()
                .any(|t| t.starts_with(what) && t.contains("mission_type 7")),
            "message {id}: {texts:?}"
        );
    }
    // MISSION_COUNT for MAV_MISSION_TYPE_ALL (255) names no single plan: refused too.
    probe
        .socket()
        .send_to(&raw_frame(44, &[3, 0, sys, 1, 255], 9), vehicle)
        .unwrap();
    let (acks, _) = raw_acks(&probe, Duration::from_millis(1500));
    assert_eq!(acks.len(), 1, "{acks:?}");
    assert_eq!(acks[0].2, 255);
    assert_ne!(acks[0].1, MavMissionResult::MAV_MISSION_ACCEPTED as u8);
    sitl.stop().unwrap();
}

#[test]
fn mission_start_with_a_first_item_that_is_no_index_is_denied_naming_it() {
    let dir = out_dir("mission_start_params");
    let mut o = options(33, &dir);
    o.speed = sitl::launcher::Speed::Factor(1.0);
    let mut gcs = gcs_for(&mut o);
    let sitl = start(o);
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.system_id.is_some()
    })
    .unwrap();
    let cap = Duration::from_secs(30);
    assert_eq!(
        gcs.upload_mission(&mission(3, 0), cap).unwrap(),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    let mode_before = gcs.telemetry().custom_mode;
    for (k, p1) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1.5, -2.0]
        .into_iter()
        .enumerate()
    {
        let before = gcs.status_texts().len();
        // A different p7 each time, so that none is taken for a repeat of the one before.
        let params = [p1, 0.0, 0.0, 0.0, 0.0, 0.0, k as f32];
        let result = gcs.command(MavCmd::MAV_CMD_MISSION_START, params).unwrap();
        assert_eq!(result, MavResult::MAV_RESULT_DENIED, "param1 {p1}");
        let texts = &gcs.status_texts()[before..];
        assert!(
            texts.iter().any(|t| t.contains(&format!("param1 {p1}"))),
            "param1 {p1}: {texts:?}"
        );
    }
    // Nothing started: still disarmed, in the mode it had.
    gcs.wait_until("a heartbeat", Duration::from_secs(5), |t| t.heartbeats > 2)
        .unwrap();
    let t = gcs.telemetry();
    assert_eq!(t.armed, Some(false));
    assert_eq!(t.custom_mode, mode_before);
    sitl.stop().unwrap();
}
