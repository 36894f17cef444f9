//! Hostile input against the running autopilot (`spec/reliability.md` §1.4, §6): random
//! datagrams, truncated frames, bad CRCs, CRC-valid frames with wrong lengths, and valid
//! frames with NaN, ±Inf and huge values in every float field of MISSION_ITEM_INT,
//! COMMAND_LONG, COMMAND_INT and PARAM_SET. Each valid-but-wrong message gets its refusal
//! (the exact mission result code, a command ACK, the unchanged PARAM_VALUE), garbage gets
//! silence, the process keeps serving, and the stored mission and parameters are unchanged.
//! A flood of such traffic does not stop the lockstep flight from holding its altitude.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use autopilot::flight::stack::StackConfig;
use autopilot::mission::Item;
use e2e::{config_dir, gcs_for, options, out_dir, start};
use mavlink::MavHeader;
use mavlink::dialects::common::{
    COMMAND_INT_DATA, COMMAND_LONG_DATA, MavCmd, MavFrame, MavMessage, MavMissionResult,
    PARAM_REQUEST_LIST_DATA,
};
use rand_chacha::ChaCha8Rng;
use rand_core::{Rng, SeedableRng};
use sitl::gcs::{Gcs, MavParamType, takeoff_params};
use sitl::missions::{self as scenario, Mission as Scenario};

const HOSTILE: [f32; 5] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, -1e30];

fn frame(msg: &MavMessage, seq: u8) -> Vec<u8> {
    let mut buf = Vec::new();
    let h = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    };
    mavlink::write_v2_msg(&mut buf, h, msg).unwrap();
    buf
}

fn connected(gcs: &mut Gcs) {
    gcs.heartbeat().unwrap();
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.time_boot_ms.is_some_and(|ms| ms >= 500) && t.system_id.is_some()
    })
    .unwrap();
}

fn same(a: &[Item], b: &[Item]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.same_bits(y))
}

/// Garbage of every kind, sent from its own socket; returns how many datagrams.
fn garbage(to: std::net::SocketAddr, valid: &[Vec<u8>], rng: &mut ChaCha8Rng) -> usize {
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut n = 0;
    let mut send = |b: &[u8]| {
        let _ = s.send_to(b, to);
        n += 1;
    };
    // Random bytes, with and without a MAVLink start byte.
    for k in 0..3000 {
        let len = (rng.next_u32() % 400) as usize;
        let mut b: Vec<u8> = (0..len).map(|_| rng.next_u32() as u8).collect();
        if k % 2 == 0 && !b.is_empty() {
            b[0] = if k % 4 == 0 { 0xFD } else { 0xFE };
        }
        send(&b);
    }
    for v in valid {
        // Every truncation, and every single-byte corruption (bad CRC or a changed field).
        for cut in 0..v.len() {
            send(&v[..cut]);
        }
        for i in 0..v.len() {
            let mut b = v.clone();
            b[i] ^= 0x5A;
            send(&b);
        }
        // The length byte says 0 or 255 while the rest stays (CRC then fails), and the
        // same with the CRC recomputed over the lie (a CRC-valid frame of the wrong length).
        for len in [0u8, 255] {
            let mut b = v.clone();
            b[1] = len;
            send(&b);
            let end = (10 + usize::from(len)).min(b.len().saturating_sub(2));
            let msgid = u32::from(b[7]) | (u32::from(b[8]) << 8) | (u32::from(b[9]) << 16);
            use mavlink::Message as _;
            let crc = mavlink::calculate_crc(&b[1..end], MavMessage::extra_crc(msgid));
            let mut c = b[..end].to_vec();
            c.extend_from_slice(&crc.to_le_bytes());
            send(&c);
        }
    }
    n
}

#[test]
fn hostile_input_gets_refusals_or_silence_and_changes_nothing_stored() {
    let dir = out_dir("hostile");
    let mut o = options(4, &dir);
    let vehicle = o.gcs_addr();
    let mut gcs = gcs_for(&mut o);
    let mut sitl = start(o);
    connected(&mut gcs);
    let home = StackConfig::load(&config_dir().join("autopilot/mambo.toml"))
        .unwrap()
        .home;
    let cap = Duration::from_secs(20);

    // What is stored before.
    let baseline = scenario::mission(Scenario::Square, &home);
    assert_eq!(
        gcs.upload_mission(&baseline, cap).unwrap(),
        MavMissionResult::MAV_MISSION_ACCEPTED
    );
    let real = MavParamType::MAV_PARAM_TYPE_REAL32;
    assert_eq!(
        gcs.param_set("APID_X_BETA_P", 0.75, real).unwrap().real(),
        0.75
    );
    let stored = gcs.download_mission(cap).unwrap();
    assert!(same(&stored, &gcs.download_mission(cap).unwrap()));

    // 1. Garbage: silence, and the vehicle still serves.
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let valid = vec![
        frame(
            &MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 0,
                target_component: 0,
            }),
            1,
        ),
        frame(
            &MavMessage::MISSION_ITEM_INT(
                baseline[2].to_int(autopilot::mission::PlanKind::Mission, (0, 0)),
            ),
            2,
        ),
    ];
    let sent = garbage(vehicle, &valid, &mut rng);
    eprintln!("sent {sent} garbage datagrams");
    assert_eq!(gcs.param_read("APID_X_BETA_P").unwrap().real(), 0.75);

    // 2. Mission items with hostile values in each field: the exact code, mission unchanged.
    let wp = baseline[3];
    use MavMissionResult::*;
    let mut cases: Vec<(Item, MavMissionResult)> = Vec::new();
    for v in HOSTILE {
        let mut i = wp;
        i.param[0] = v;
        cases.push((i, MAV_MISSION_INVALID_PARAM1));
        if !v.is_nan() {
            for (k, code) in [
                (1, MAV_MISSION_INVALID_PARAM2),
                (2, MAV_MISSION_INVALID_PARAM3),
                (3, MAV_MISSION_INVALID_PARAM4),
            ] {
                // Param 3 (a fixed wing's pass radius) is ignored as PX4 ignores it: only
                // an infinite value, which could not be sent back, is refused.
                if k == 2 && v.is_finite() {
                    continue;
                }
                let mut i = wp;
                i.param[k] = v;
                cases.push((i, code));
            }
        }
        let mut i = wp;
        i.z = v;
        cases.push((i, MAV_MISSION_INVALID_PARAM7));
    }
    for (x, y, code) in [
        (214.7, 0.0, MAV_MISSION_INVALID_PARAM5_X),
        (-214.7, 0.0, MAV_MISSION_INVALID_PARAM5_X),
        (47.0, 214.7, MAV_MISSION_INVALID_PARAM6_Y),
        (47.0, -214.7, MAV_MISSION_INVALID_PARAM6_Y),
    ] {
        let mut i = wp;
        i.x = x;
        i.y = y;
        cases.push((i, code));
    }
    let mut i = wp;
    i.frame = MavFrame::MAV_FRAME_BODY_FRD;
    cases.push((i, MAV_MISSION_UNSUPPORTED_FRAME));
    for (item, code) in &cases {
        let mut one = *item;
        one.seq = 0;
        one.current = true;
        let got = gcs.upload_mission(&[one], cap).unwrap();
        assert_eq!(got, *code, "{one:?}");
    }
    assert!(
        same(&stored, &gcs.download_mission(cap).unwrap()),
        "the mission changed"
    );

    // 3. Commands with hostile parameters: each is answered, nothing arms.
    let commands = [
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        MavCmd::MAV_CMD_DO_SET_MODE,
        MavCmd::MAV_CMD_MISSION_START,
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        MavCmd::MAV_CMD_NAV_LAND,
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH,
        MavCmd::MAV_CMD_DO_ORBIT,
        MavCmd::MAV_CMD_DO_REPOSITION,
        MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
    ];
    let mut answered = 0;
    for (n, c) in commands.iter().enumerate() {
        for p in 0..7 {
            for (k, v) in HOSTILE.iter().enumerate() {
                let mut params = [0.0f32; 7];
                params[p] = *v;
                // A different p7 each time, so that no two are duplicates of each other.
                if p != 6 {
                    params[6] = (n * 100 + p * 10 + k) as f32 * 1e-3;
                }
                gcs.command(*c, params).unwrap();
                answered += 1;
            }
        }
        // COMMAND_INT with extreme positions.
        for (x, y) in [(i32::MAX, i32::MAX), (i32::MIN, i32::MAX), (0, i32::MIN)] {
            let m = MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                param1: f32::NAN,
                param2: f32::INFINITY,
                param3: 1e30,
                param4: -1e30,
                x,
                y,
                z: f32::NAN,
                command: *c,
                target_system: 0,
                target_component: 0,
                frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                current: 0,
                autocontinue: 0,
            });
            gcs.socket().send_to(&frame(&m, 3), vehicle).unwrap();
        }
    }
    eprintln!("{answered} hostile COMMAND_LONGs answered");
    gcs.poll(Duration::from_millis(300)).unwrap();
    assert_eq!(
        gcs.telemetry().armed,
        Some(false),
        "something armed the vehicle"
    );

    // 4. PARAM_SET with hostile values: the unchanged value comes back.
    for name in [
        "APID_X_BETA_P",
        "APID_ROLL_K1",
        "MIS_TAKEOFF_ALT",
        "RTL_RETURN_ALT",
    ] {
        let before = gcs.param_read(name).unwrap();
        for v in HOSTILE {
            let got = gcs.param_set(name, v, real).unwrap();
            assert_eq!(got.raw.to_bits(), before.raw.to_bits(), "{name} = {v}");
        }
    }
    let int = MavParamType::MAV_PARAM_TYPE_INT32;
    for name in ["CTRL_LAW", "COM_DL_LOSS_T", "NAV_DLL_ACT"] {
        let before = gcs.param_read(name).unwrap();
        for v in [i32::MAX, i32::MIN, -1] {
            let got = gcs.param_set(name, f32::from_bits(v as u32), int).unwrap();
            assert_eq!(got.int(), before.int(), "{name} = {v}");
        }
        // A REAL32 sent for an INT32 parameter: refused too.
        let got = gcs.param_set(name, f32::NAN, real).unwrap();
        assert_eq!(got.int(), before.int(), "{name} as REAL32");
    }

    // Still serving, nothing stored changed, both processes alive.
    assert_eq!(gcs.param_read("APID_X_BETA_P").unwrap().real(), 0.75);
    assert!(
        same(&stored, &gcs.download_mission(cap).unwrap()),
        "the mission changed"
    );
    assert!(
        sitl.autopilot.try_wait().unwrap().is_none(),
        "the autopilot exited"
    );
    assert!(
        sitl.simulator.try_wait().unwrap().is_none(),
        "the simulator exited"
    );
    let (a, s) = sitl.stop().unwrap();
    assert!(
        a.is_some_and(|x| x.success()) && s.is_some_and(|x| x.success()),
        "autopilot {a:?}, simulator {s:?}"
    );
}

#[test]
fn a_flood_on_the_gcs_port_does_not_stop_the_flight_holding_its_altitude() {
    let dir = out_dir("flood");
    let mut o = options(6, &dir);
    o.speed = sitl::launcher::Speed::Factor(20.0);
    let vehicle = o.gcs_addr();
    let mut gcs = gcs_for(&mut o);
    let mut sitl = start(o);
    connected(&mut gcs);
    gcs.arm_when_ready(Duration::from_secs(30)).unwrap();
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_TAKEOFF, takeoff_params(f32::NAN))
        .unwrap();
    gcs.wait_until("the hold", Duration::from_secs(30), |t| {
        t.pos_ned_m.is_some_and(|p| p[2] < -0.95) && t.custom_mode == Some(0x0304_0000)
    })
    .unwrap();
    let flood_from = gcs.telemetry().time_boot_ms.unwrap_or(0);
    // One thread, 2 s of wall time (40 s simulated at 20x), as fast as it can (half of it
    // garbage, half requests the vehicle answers), bounded in count.
    let valid = frame(
        &MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 148.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: MavCmd::MAV_CMD_REQUEST_MESSAGE,
            target_system: 0,
            target_component: 0,
            confirmation: 0,
        }),
        9,
    );
    let threads: Vec<_> = (0..1u64)
        .map(|t| {
            let valid = valid.clone();
            std::thread::spawn(move || {
                let s = UdpSocket::bind("127.0.0.1:0").unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(100 + t);
                let end = Instant::now() + Duration::from_secs(2);
                let mut n = 0u64;
                while Instant::now() < end && n < 2_000_000 {
                    if n % 2 == 0 {
                        let _ = s.send_to(&valid, vehicle);
                    } else {
                        let len = 1 + (rng.next_u32() % 280) as usize;
                        let b: Vec<u8> = (0..len).map(|_| rng.next_u32() as u8).collect();
                        let _ = s.send_to(&b, vehicle);
                    }
                    n += 1;
                }
                n
            })
        })
        .collect();
    let sent: u64 = threads.into_iter().map(|t| t.join().unwrap()).sum();
    gcs.poll(Duration::from_millis(200)).unwrap();
    let flood_to = gcs.telemetry().time_boot_ms.unwrap_or(0);
    eprintln!(
        "flood: {sent} datagrams; simulated {:.1} s meanwhile",
        f64::from(flood_to.saturating_sub(flood_from)) * 1e-3
    );
    assert!(
        sitl.autopilot.try_wait().unwrap().is_none(),
        "the autopilot exited"
    );
    assert!(
        sitl.simulator.try_wait().unwrap().is_none(),
        "the simulator exited"
    );
    // The vehicle still answers, and held 1 m during the flood (flight log, exact truth).
    assert!(gcs.param_read("MIS_TAKEOFF_ALT").is_ok());
    let (a, s) = sitl.stop().unwrap();
    assert!(
        a.is_some_and(|x| x.success()) && s.is_some_and(|x| x.success()),
        "autopilot {a:?}, simulator {s:?}"
    );
    let log = sitl::flight_log::Table::read(&dir.join("autopilot.csv")).unwrap();
    let t = log.integers("time_us").unwrap();
    let d = log.numbers("truth_d_m").unwrap();
    let (lo, hi) = (u64::from(flood_from) * 1000, u64::from(flood_to) * 1000);
    let worst = t
        .iter()
        .zip(&d)
        .filter(|(t, _)| (lo..hi).contains(*t))
        .map(|(_, d)| (d + 1.0).abs())
        .fold(0.0f64, f64::max);
    eprintln!("flood: worst altitude error {:.1} mm", worst * 1e3);
    // The control loop kept running: at least real time during the flood (the flood
    // sender itself takes one of this machine's two cores).
    assert!(
        flood_to > flood_from + 2_000,
        "the simulation hardly ran during the flood"
    );
    assert!(
        worst < 0.05,
        "altitude left 1 m ± 5 cm during the flood: {worst} m"
    );
}
