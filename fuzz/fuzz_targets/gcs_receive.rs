//! The whole receive path of the ground-station link: datagram bytes → `decode_datagram` →
//! `Service::on_datagram` (commands, mission and parameter protocols, heartbeats) against a
//! real `FlightStack` that flies in a closed lockstep loop with the simulator's `World`,
//! with `Service::on_tick` after every step.
//!
//! The input is a program of operations (first byte of each: the operation, modulo 10):
//! raw datagrams, CRC-valid frames of any id and any length byte, typed-but-hand-laid
//! COMMAND_LONG / COMMAND_INT / mission / parameter / heartbeat messages whose enum fields
//! may hold unknown values, lockstep steps, and wall-clock jumps (GCS-loss failsafe,
//! mission re-requests). After every step: motor commands in 0..1, estimate, reference and
//! U finite. At the end: the link still answers PARAM_REQUEST_READ and still sends its
//! heartbeat.
//!
//! Several peers on two links: the rest of an operation's byte (divided by 10) picks which
//! of four ground stations sends it (two UDP addresses with the same system id, two with
//! others) and on which link (GCS or API), so uploads, parameter lists and commands from
//! different peers interleave. Signed inputs: an input whose first byte is 128 or more runs
//! a vehicle with a signing key, as `run --signing-key` does (frames go through
//! `Signing::decode` before the services, answers through `Signing::sign`); each
//! operation's datagram is then sent unsigned, signed with the key by its peer's own stream,
//! signed with another key, or as a replay of an earlier signed datagram.

#![no_main]

use std::net::SocketAddr;

use autopilot::link::gcs::codec::{Inbound, decode_datagram};
use autopilot::link::gcs::signing::EPOCH_2015_UNIX_S;
use autopilot::link::gcs::telemetry::LinkProfile;
use autopilot::link::gcs::{LinkSpec, Service, ServiceConfig, Signing, SigningKey};
use libfuzzer_sys::fuzz_target;
use mambo_fuzz::payload::{self, ItemFields};
use mambo_fuzz::{FrameSpec, IFLAG_SIGNED, IFLAG_SYSID32, Input, Loop, check_stack, known_ids};
use mavlink::MavlinkReader;
use mavlink::dialects::common::MavMessage;

/// Commands the service acts on, and a few it does not know or does not fly.
const COMMANDS: [u16; 18] = [
    400, 176, 300, 224, 22, 21, 20, 34, 192, 178, 512, 520, 410, 511, 183, 0, 31000, 65535,
];
/// Mission-item commands: the ones flown, fence and rally items, unknown ids.
const ITEM_COMMANDS: [u16; 16] = [
    16, 18, 20, 21, 22, 93, 178, 5000, 5001, 5002, 5003, 5004, 5100, 0, 31000, 65535,
];
/// Mission types: mission, fence, rally, ALL and an unknown value.
const MISSION_TYPES: [u8; 5] = [0, 1, 2, 255, 7];
/// Frames: GLOBAL, LOCAL_NED, MISSION, GLOBAL_RELATIVE_ALT, the _INT ones, others, unknown.
const FRAMES: [u8; 10] = [0, 1, 2, 3, 5, 6, 7, 10, 21, 200];

/// Cap on lockstep steps per input (15 s of simulated flight: enough to arm, take off and
/// fly a short mission). An input at the cap runs in about 1 s under AddressSanitizer,
/// half the 2 s stall watchdog of run.sh.
const MAX_STEPS: u32 = 3_000;

/// The ground stations: (UDP port, system id, component id). The first two share a system
/// and component id from different addresses (two copies of one script).
const PEERS: [(u16, u8, u8); 4] = [
    (40000, 255, 190),
    (40001, 255, 190),
    (40002, 245, 190),
    (14540, 1, 240),
];

/// How an operation's datagram is sent to a signed vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sent {
    /// As built (unsigned).
    Plain,
    /// Signed with the vehicle's key by the peer's own stream.
    Signed,
    /// Signed with another key.
    WrongKey,
    /// The last datagram signed with the key, again (a replay).
    Replay,
}

/// The vehicle's key in signed inputs, and the forger's.
const KEY: [u8; 32] = [0x5a; 32];
const OTHER_KEY: [u8; 32] = [0xa5; 32];

/// Wall time at the start of an input, in signing units (10 µs since 2015): a fixed day in
/// 2026, so every run of one input is the same.
const START_TIMESTAMP: u64 = (1_798_000_000 - EPOCH_2015_UNIX_S) * 100_000;

struct Rig {
    lp: Loop,
    service: Service,
    offset_ms: f64,
    steps: u32,
    /// Who sends the current operation: index into [`PEERS`], and the link.
    peer: usize,
    link: usize,
    sent: Sent,
    /// The vehicle's signing, in a signed input.
    signing: Option<Signing>,
    /// Each peer's signing stream (link id = the peer's index) and a forger's.
    clients: Vec<Signing>,
    forger: Signing,
    last_signed: Option<Vec<u8>>,
    /// Highest true altitude reached, m (for MAMBO_FUZZ_TRACE).
    highest_m: f64,
}

fn key(bytes: [u8; 32]) -> SigningKey {
    match SigningKey::new(bytes) {
        Ok(k) => k,
        Err(e) => panic!("fuzz key refused: {e:?}"),
    }
}

impl Rig {
    fn new(signed: bool) -> Self {
        let lp = Loop::aligned();
        let a: SocketAddr = SocketAddr::from(([127, 0, 0, 1], 14550));
        let b: SocketAddr = SocketAddr::from(([127, 0, 0, 1], 14540));
        let service = Service::new(
            ServiceConfig {
                system_id: 1,
                links: vec![
                    LinkSpec {
                        name: "gcs",
                        bind: a,
                        remote: a,
                        profile: LinkProfile::Normal,
                    },
                    LinkSpec {
                        name: "api",
                        bind: b,
                        remote: b,
                        profile: LinkProfile::Onboard,
                    },
                ],
                params_file: None,
                // No folders: the FTP and log requests a fuzzer sends touch no disk (the
                // protocols themselves, @PARAM/param.pck included, are still exercised).
                log_dir: None,
                data_dir: None,
            },
            &lp.stack,
        );
        Self {
            lp,
            service,
            offset_ms: 0.0,
            steps: 0,
            peer: 0,
            link: 0,
            sent: Sent::Plain,
            signing: signed.then(|| Signing::new(key(KEY))),
            clients: (0..PEERS.len()).map(|_| Signing::new(key(KEY))).collect(),
            forger: Signing::new(key(OTHER_KEY)),
            last_signed: None,
            highest_m: 0.0,
        }
    }

    fn now_ms(&self) -> f64 {
        self.lp.time_ms() + self.offset_ms
    }

    /// The wall clock's signing timestamp now (the links read it for every datagram).
    fn timestamp(&self) -> u64 {
        START_TIMESTAMP + (self.now_ms() * 100.0) as u64
    }

    fn address(&self) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], PEERS[self.peer].0))
    }

    /// Who sends the next operation, from its first byte: the peer and link, and (signed
    /// inputs) how it is signed.
    fn select(&mut self, op: u8) {
        let sel = op / 10;
        self.peer = usize::from(sel % 4);
        self.link = usize::from((sel / 4) % 2);
        self.sent = match sel / 8 {
            0 => Sent::Plain,
            1 => Sent::Signed,
            2 => Sent::WrongKey,
            _ => Sent::Replay,
        };
    }

    /// One datagram in from the current peer on the current link, as the links pass it on;
    /// every answer must be non-empty MAVLink.
    fn datagram(&mut self, bytes: &[u8]) -> Vec<Inbound> {
        let now = self.now_ms();
        let ts = self.timestamp();
        let peer = self.address();
        let link = self.link;
        let out = match self.signing.as_mut() {
            None => self
                .service
                .on_datagram(link, peer, bytes, now, &mut self.lp.stack),
            Some(signing) => {
                let wire = match self.sent {
                    Sent::Plain => bytes.to_vec(),
                    Sent::Signed => {
                        let signed = self.clients[self.peer].sign(self.peer as u8, bytes, ts);
                        self.last_signed = Some(signed.clone());
                        signed
                    }
                    Sent::WrongKey => self.forger.sign(self.peer as u8, bytes, ts),
                    Sent::Replay => self.last_signed.clone().unwrap_or_default(),
                };
                let frames = signing.decode(&wire, ts);
                let out = self
                    .service
                    .on_frames(link, peer, frames, now, &mut self.lp.stack);
                out.into_iter()
                    .map(|mut o| {
                        o.bytes = signing.sign(o.link as u8, &o.bytes, ts);
                        o
                    })
                    .collect()
            }
        };
        let mut got = Vec::new();
        for o in out {
            assert!(o.link < 2, "answer on link {}", o.link);
            // CRC-valid frames (a COMMAND_ACK for a command id the dialect does not know
            // is valid MAVLink the typed parser refuses).
            let mut reader = MavlinkReader::new(&o.bytes[..]);
            let mut frames = 0;
            while reader.read_any_raw_message::<MavMessage>().is_ok() {
                frames += 1;
            }
            assert!(frames > 0, "answer without a valid frame {:?}", o.bytes);
            got.extend(decode_datagram(&o.bytes));
        }
        got
    }

    fn frame(&mut self, id: u32, payload: Vec<u8>) {
        let (_, system_id, component_id) = PEERS[self.peer];
        let spec = FrameSpec {
            system_id: u32::from(system_id),
            component_id,
            ..FrameSpec::gcs(id, payload)
        };
        self.datagram(&spec.build());
    }

    fn tick(&mut self, steps: u32) {
        for _ in 0..steps {
            if self.steps >= MAX_STEPS {
                return;
            }
            self.steps += 1;
            self.lp.step();
            check_stack(&self.lp.stack);
            self.highest_m = self.highest_m.max(-self.lp.world.truth().pos_ned_m[2]);
            let now = self.now_ms();
            let _ = self.service.on_tick(now, &mut self.lp.stack);
        }
    }
}

fn target(inp: &mut Input) -> (u8, u8) {
    match inp.u8() % 4 {
        0 => (1, 1),
        1 => (0, 0),
        2 => (1, 0),
        _ => (inp.u8(), inp.u8()),
    }
}

/// A CRC-valid frame of any id (known or not), any length byte, MAVLink 1 or 2.
fn any_frame(inp: &mut Input) -> Vec<u8> {
    let s = inp.u8();
    let ids = known_ids();
    let id = if s & 0x40 != 0 {
        inp.u32() & 0x00FF_FFFF
    } else {
        ids[usize::from(inp.u16()) % ids.len()]
    };
    let n = usize::from(inp.u8());
    let payload = inp.bytes(n).to_vec();
    let len = match (s >> 4) & 3 {
        0 => None,
        1 => Some(0),
        2 => Some(255),
        _ => Some(inp.u8()),
    };
    let incompat = match (s >> 2) & 3 {
        0 => 0,
        1 => IFLAG_SIGNED,
        2 => IFLAG_SYSID32,
        _ => inp.u8(),
    };
    let (system_id, component_id) = match s & 3 {
        0 => (255, 190),
        1 => (245, 190),
        2 => (1, 1),
        _ => (inp.u32(), inp.u8()),
    };
    FrameSpec {
        v1: s & 0x80 != 0,
        incompat,
        seq: inp.u8(),
        system_id,
        component_id,
        id,
        payload,
        len,
        trim: inp.u8() & 1 == 0,
    }
    .build()
}

fn item_fields(inp: &mut Input, seq: u16, mission_type: u8) -> ItemFields {
    let flags = inp.u8();
    ItemFields {
        params: [inp.f32(), inp.f32(), inp.f32(), inp.f32()],
        x: inp.i32(),
        y: inp.i32(),
        z: inp.f32(),
        seq: if flags & 1 != 0 { inp.u16() } else { seq },
        command: inp.pick(&ITEM_COMMANDS, Input::u16),
        frame: inp.pick(&FRAMES, Input::u8),
        current: (flags >> 1) & 1,
        autocontinue: (flags >> 2) & 1,
        mission_type: if flags & 8 != 0 {
            inp.u8()
        } else {
            mission_type
        },
    }
}

fn run(data: &[u8]) {
    let mut rig = Rig::new(data.first().is_some_and(|&b| b >= 128));
    let mut inp = Input::new(data);
    // Bounded: every operation reads at least one byte.
    while !inp.is_empty() {
        let op = inp.u8();
        rig.select(op);
        match op % 10 {
            0 => {
                let n = usize::from(inp.u8());
                let bytes = inp.bytes(n).to_vec();
                rig.datagram(&bytes);
            }
            1 => {
                let count = 1 + usize::from(inp.u8() % 4);
                let mut bytes = Vec::new();
                for _ in 0..count {
                    bytes.extend(any_frame(&mut inp));
                }
                rig.datagram(&bytes);
            }
            2 => {
                let command = inp.pick(&COMMANDS, Input::u16);
                let mut p = [0.0f32; 7];
                for v in &mut p {
                    *v = inp.f32();
                }
                let t = target(&mut inp);
                let conf = inp.u8();
                rig.frame(76, payload::command_long(command, p, t, conf));
            }
            3 => {
                let command = inp.pick(&COMMANDS, Input::u16);
                let p = [inp.f32(), inp.f32(), inp.f32(), inp.f32()];
                let xyz = (inp.i32(), inp.i32(), inp.f32());
                let frame = inp.pick(&FRAMES, Input::u8);
                let t = target(&mut inp);
                rig.frame(75, payload::command_int(command, p, xyz, frame, t));
            }
            4 => {
                // An upload: MISSION_COUNT, then items (int or legacy float), with steps
                // between them when asked.
                let mission_type = inp.pick(&MISSION_TYPES, Input::u8);
                let flags = inp.u8();
                let count = match flags & 3 {
                    0 => u16::from(inp.u8() % 8),
                    1 => u16::from(inp.u8()),
                    _ => inp.pick(&[0, 1, 32, 33, 64, 65, 1000, 1001, 65535], Input::u16),
                };
                let t = target(&mut inp);
                rig.frame(44, payload::mission_count(count, mission_type, t));
                let items = u16::from(inp.u8() % 12);
                for seq in 0..items {
                    let f = item_fields(&mut inp, seq, mission_type);
                    let float = flags & 4 != 0;
                    rig.frame(if float { 39 } else { 73 }, payload::mission_item(&f, t));
                    if flags & 8 != 0 {
                        let n = u32::from(inp.u8() % 64);
                        rig.tick(n);
                    }
                }
            }
            5 => {
                let mission_type = inp.pick(&MISSION_TYPES, Input::u8);
                let t = target(&mut inp);
                let seq = inp.u16() % 16;
                match inp.u8() % 6 {
                    0 => rig.frame(43, payload::target_and_type(t, mission_type)),
                    1 => rig.frame(45, payload::target_and_type(t, mission_type)),
                    2 => rig.frame(51, payload::seq_target_type(seq, t, mission_type)),
                    3 => rig.frame(40, payload::seq_target_type(seq, t, mission_type)),
                    4 => rig.frame(41, payload::seq_target_type(seq, t, mission_type)),
                    _ => {
                        let result = inp.u8() % 17;
                        rig.frame(47, payload::mission_ack(t, result, mission_type));
                    }
                }
            }
            6 => {
                let t = target(&mut inp);
                let count = autopilot::params::ParamTable::count();
                let index = inp.u16() % (count + 1);
                let name = autopilot::params::ParamTable::name(index)
                    .map(|n| n.as_bytes().to_vec())
                    .unwrap_or_else(|| inp.bytes(16).to_vec());
                match inp.u8() % 3 {
                    0 => {
                        let value = if inp.u8() & 1 == 0 {
                            inp.f32()
                        } else {
                            f32::from_bits(inp.i32() as u32)
                        };
                        let ptype = inp.pick(&[9, 6, 0, 1, 10], Input::u8);
                        rig.frame(23, payload::param_set(&name, value, ptype, t));
                    }
                    1 => {
                        let by_index = inp.u8() & 1 == 0;
                        let i = if by_index { index as i16 } else { -1 };
                        rig.frame(20, payload::param_request_read(i, &name, t));
                    }
                    _ => rig.frame(21, payload::param_request_list(t)),
                }
            }
            7 => {
                let mavtype = inp.pick(&[6, 2, 0, 18, 255], Input::u8);
                let autopilot = inp.u8();
                let base_mode = inp.u8();
                let custom = inp.u32();
                rig.frame(0, payload::heartbeat(mavtype, autopilot, base_mode, custom));
            }
            8 => {
                let n = 1 + u32::from(inp.u8());
                rig.tick(n);
            }
            _ => {
                // The wall clock runs ahead of simulated time (it never runs backwards: the
                // links read a monotonic clock).
                let jump = match inp.u8() % 4 {
                    0 => f64::from(inp.u16()),
                    1 => 1000.0 * f64::from(inp.u8()),
                    2 => 250.0 * f64::from(inp.u8() % 8),
                    _ => f64::from(inp.u32()),
                };
                rig.offset_ms += jump;
                let now = rig.now_ms();
                let _ = rig.service.on_tick(now, &mut rig.lp.stack);
            }
        }
    }
    if std::env::var_os("MAMBO_FUZZ_TRACE").is_some() {
        eprintln!(
            "steps {} sim {:.2} s, phase {:?}, mode {:?}, highest {:.2} m, mission {:?}",
            rig.steps,
            rig.lp.time_ms() * 1e-3,
            rig.lp.stack.phase(),
            rig.lp.stack.mode(),
            rig.highest_m,
            rig.lp.stack.mission_state(),
        );
    }
    // The link still works: a parameter read (signed, in a signed input, by the first peer's
    // stream) is answered and the heartbeat still goes out.
    rig.peer = 0;
    rig.link = 0;
    rig.sent = Sent::Signed;
    let read = FrameSpec::gcs(20, payload::param_request_read(0, b"", (1, 1))).build();
    let answers = rig.datagram(&read);
    assert!(
        answers
            .iter()
            .any(|a| matches!(a, Inbound::Message(_, MavMessage::PARAM_VALUE(_)))),
        "no PARAM_VALUE for PARAM_REQUEST_READ 0: {answers:?}"
    );
    let now = rig.now_ms() + 1001.0;
    let out = rig.service.on_tick(now, &mut rig.lp.stack);
    let beat = out
        .iter()
        .flat_map(|o| decode_datagram(&o.bytes))
        .any(|i| matches!(i, Inbound::Message(_, MavMessage::HEARTBEAT(_))));
    assert!(beat, "no heartbeat a second after the last one");
}

fuzz_target!(|data: &[u8]| run(data));
