//! What the fuzz targets share: a byte cursor that reads zeros past the end of the input, a
//! builder of CRC-valid MAVLink frames (any message id, any length byte, MAVLink 1 or 2,
//! signed or 32-bit-sysid flags), hand-laid payloads of the messages the autopilot acts on
//! (so enum fields can carry values the dialect does not know), and the vehicle templates
//! (configuration, a world and a stack that has aligned its estimator), built once per
//! process and cloned for every input so that each run is deterministic.
//!
//! The payload offsets follow MAVLink's wire order (fields sorted by size, extensions last);
//! the `seeds` example checks every builder against the dialect's own parser.

use std::path::Path;
use std::sync::OnceLock;

use autopilot::flight::stack::{FlightStack, StackConfig};
use autopilot::link::lockstep::{LockstepStep, SimRead, read_next, step_on_frame};
use autopilot::link::sim::{Assembled, FrameAssembler};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavlinkReader, Message as _};
use simulator::bridge::{FrameEncoder, actuator_commands, frame_encoder, sensor_messages};
use simulator::world::{World, WorldConfig};

/// The repository root (the fuzz crate lives in `fuzz/`).
pub const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

/// Reads the fuzzer's bytes front to back; past the end every read gives zeros, so a short
/// input is still a complete program.
#[derive(Debug, Clone)]
pub struct Input<'a> {
    data: &'a [u8],
    pos: usize,
}

/// Floats worth trying in any parameter field: the special values, the boundaries the
/// validators check, and the numbers real clients send.
pub const FLOATS: [f32; 40] = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    2.0,
    3.0,
    4.0,
    5.0,
    10.0,
    29.0,
    30.0,
    100.0,
    101.0,
    1000.0,
    3600.0,
    360.0,
    21196.0,
    488.0,
    490.0,
    47.397_74,
    8.545_594,
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    f32::MIN_POSITIVE,
    1e-45,
    1e10,
    -1e10,
    65535.0,
    4_294_967_296.0,
    245.0,
    148.0,
    242.0,
    0.05,
    1e6,
    -2.0,
    115.0,
];

/// Integers worth trying in x/y (degE7 around home, the i32 extremes, local metres·1e4).
pub const INTS: [i32; 16] = [
    0,
    1,
    -1,
    473_977_420,
    85_455_940,
    473_987_420,
    85_465_940,
    i32::MAX,
    i32::MIN,
    900_000_000,
    -900_000_000,
    1_800_000_000,
    -1_800_000_001,
    10_000,
    -10_000,
    100_000_000,
];

impl<'a> Input<'a> {
    /// A cursor at the start of `data`.
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }

    /// True once every byte has been read.
    pub fn is_empty(&self) -> bool {
        self.pos >= self.data.len()
    }

    /// The next byte (0 past the end).
    pub fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos = self.pos.saturating_add(1);
        b
    }

    /// The next two bytes, little-endian.
    pub fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }

    /// The next four bytes, little-endian.
    pub fn u32(&mut self) -> u32 {
        u32::from_le_bytes([self.u8(), self.u8(), self.u8(), self.u8()])
    }

    /// Up to `n` bytes (fewer at the end of the input).
    pub fn bytes(&mut self, n: usize) -> &'a [u8] {
        let start = self.pos.min(self.data.len());
        let end = start.saturating_add(n).min(self.data.len());
        self.pos = self.pos.saturating_add(n);
        &self.data[start..end]
    }

    /// The rest of the input.
    pub fn rest(&mut self) -> &'a [u8] {
        let start = self.pos.min(self.data.len());
        self.pos = self.data.len();
        &self.data[start..]
    }

    /// A float: one of [`FLOATS`] (selector byte below its length) or four raw bytes.
    pub fn f32(&mut self) -> f32 {
        let sel = usize::from(self.u8());
        match FLOATS.get(sel) {
            Some(v) => *v,
            None => f32::from_bits(self.u32()),
        }
    }

    /// An entry of `table` (selector byte below its length), or `raw` read from the input.
    pub fn pick<T: Copy>(&mut self, table: &[T], raw: impl FnOnce(&mut Self) -> T) -> T {
        let sel = usize::from(self.u8());
        match table.get(sel) {
            Some(v) => *v,
            None => raw(self),
        }
    }

    /// An i32: one of [`INTS`] (selector byte below its length) or four raw bytes.
    pub fn i32(&mut self) -> i32 {
        let sel = usize::from(self.u8());
        match INTS.get(sel) {
            Some(v) => *v,
            None => self.u32() as i32,
        }
    }
}

/// MAVLink 2 incompatibility flag: signed frame (13 signature bytes follow the CRC).
pub const IFLAG_SIGNED: u8 = 0x01;
/// MAVLink 2 incompatibility flag of rust-mavlink 0.21: a 4-byte system id.
pub const IFLAG_SYSID32: u8 = 0x02;

/// One frame to build.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameSpec {
    /// MAVLink 1 (0xFE) instead of 2 (0xFD).
    pub v1: bool,
    /// MAVLink 2 incompatibility flags ([`IFLAG_SIGNED`], [`IFLAG_SYSID32`], or unknown bits).
    pub incompat: u8,
    /// Sequence number.
    pub seq: u8,
    /// Sender system id (only the low byte unless [`IFLAG_SYSID32`]).
    pub system_id: u32,
    /// Sender component id.
    pub component_id: u8,
    /// Message id (only the low byte in MAVLink 1).
    pub id: u32,
    /// Payload bytes.
    pub payload: Vec<u8>,
    /// The length byte to write, if not the payload's own length: the payload is cut or
    /// zero-padded to it, so a frame "of the wrong length" is still CRC-valid.
    pub len: Option<u8>,
    /// Trim trailing zero bytes as MAVLink 2 senders do (at least one byte stays).
    pub trim: bool,
}

impl FrameSpec {
    /// A MAVLink 2 frame of `payload` from the usual ground station (255/190).
    pub fn gcs(id: u32, payload: Vec<u8>) -> Self {
        Self {
            v1: false,
            incompat: 0,
            seq: 0,
            system_id: 255,
            component_id: 190,
            id,
            payload,
            len: None,
            trim: true,
        }
    }

    /// The frame's bytes, CRC computed with the dialect's CRC_EXTRA (0 for an id the
    /// dialect does not know: such a frame is still well-formed, and dropped by the reader).
    pub fn build(&self) -> Vec<u8> {
        let mut payload = self.payload.clone();
        if let Some(len) = self.len {
            payload.resize(usize::from(len), 0);
        }
        if self.trim && !self.v1 {
            while payload.len() > 1 && payload.last() == Some(&0) {
                payload.pop();
            }
        }
        payload.truncate(255);
        let len = payload.len() as u8;
        let mut f = Vec::with_capacity(payload.len() + 28);
        if self.v1 {
            f.extend_from_slice(&[
                0xFE,
                len,
                self.seq,
                self.system_id as u8,
                self.component_id,
                self.id as u8,
            ]);
        } else {
            let id = self.id.to_le_bytes();
            f.extend_from_slice(&[0xFD, len, self.incompat, 0, self.seq]);
            if self.incompat & IFLAG_SYSID32 != 0 {
                f.extend_from_slice(&self.system_id.to_le_bytes());
            } else {
                f.push(self.system_id as u8);
            }
            f.extend_from_slice(&[self.component_id, id[0], id[1], id[2]]);
        }
        f.extend_from_slice(&payload);
        let id = if self.v1 { self.id & 0xFF } else { self.id };
        let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(id));
        f.extend_from_slice(&crc.to_le_bytes());
        if !self.v1 && self.incompat & IFLAG_SIGNED != 0 {
            // link id, 48-bit timestamp, 48-bit signature: arbitrary (the GCS link does
            // not verify signatures unless signing is configured).
            f.extend_from_slice(&[0u8; 13]);
        }
        f
    }
}

/// The typed message as a MAVLink 2 payload (full length, extensions included).
pub fn payload_of(msg: &MavMessage) -> Vec<u8> {
    let mut buf = [0u8; 255];
    let n = msg.ser(mavlink::MavlinkVersion::V2, &mut buf);
    buf[..n].to_vec()
}

/// Every message id the common dialect knows, ascending (computed once).
pub fn known_ids() -> &'static [u32] {
    static IDS: OnceLock<Vec<u32>> = OnceLock::new();
    IDS.get_or_init(|| {
        (0..=u32::from(u16::MAX))
            .filter(|&id| MavMessage::default_message_from_id(id).is_some())
            .collect()
    })
}

/// Hand-laid payloads, so that enum fields can hold any byte.
pub mod payload {
    fn put_f32(p: &mut [u8], at: usize, v: f32) {
        p[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }

    fn put_u16(p: &mut [u8], at: usize, v: u16) {
        p[at..at + 2].copy_from_slice(&v.to_le_bytes());
    }

    fn put_u32(p: &mut [u8], at: usize, v: u32) {
        p[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }

    /// HEARTBEAT (0).
    pub fn heartbeat(mavtype: u8, autopilot: u8, base_mode: u8, custom_mode: u32) -> Vec<u8> {
        let mut p = vec![0u8; 9];
        put_u32(&mut p, 0, custom_mode);
        p[4] = mavtype;
        p[5] = autopilot;
        p[6] = base_mode;
        p[7] = 4; // MAV_STATE_ACTIVE
        p[8] = 3;
        p
    }

    /// COMMAND_LONG (76): params 1..7, command, target, confirmation.
    pub fn command_long(command: u16, params: [f32; 7], target: (u8, u8), conf: u8) -> Vec<u8> {
        let mut p = vec![0u8; 33];
        for (i, v) in params.iter().enumerate() {
            put_f32(&mut p, 4 * i, *v);
        }
        put_u16(&mut p, 28, command);
        p[30] = target.0;
        p[31] = target.1;
        p[32] = conf;
        p
    }

    /// COMMAND_INT (75): params 1..4, x, y, z, command, target, frame.
    pub fn command_int(
        command: u16,
        params: [f32; 4],
        xyz: (i32, i32, f32),
        frame: u8,
        target: (u8, u8),
    ) -> Vec<u8> {
        let mut p = vec![0u8; 35];
        for (i, v) in params.iter().enumerate() {
            put_f32(&mut p, 4 * i, *v);
        }
        put_u32(&mut p, 16, xyz.0 as u32);
        put_u32(&mut p, 20, xyz.1 as u32);
        put_f32(&mut p, 24, xyz.2);
        put_u16(&mut p, 28, command);
        p[30] = target.0;
        p[31] = target.1;
        p[32] = frame;
        p
    }

    /// MISSION_COUNT (44).
    pub fn mission_count(count: u16, mission_type: u8, target: (u8, u8)) -> Vec<u8> {
        let mut p = vec![0u8; 9];
        put_u16(&mut p, 0, count);
        p[2] = target.0;
        p[3] = target.1;
        p[4] = mission_type;
        p
    }

    /// One mission item's fields, as on the wire.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct ItemFields {
        /// param1..4.
        pub params: [f32; 4],
        /// x (degE7 or m·1e4 in MISSION_ITEM_INT; the bits of an f32 in MISSION_ITEM).
        pub x: i32,
        /// y, as x.
        pub y: i32,
        /// z.
        pub z: f32,
        /// seq.
        pub seq: u16,
        /// command id.
        pub command: u16,
        /// frame.
        pub frame: u8,
        /// current.
        pub current: u8,
        /// autocontinue.
        pub autocontinue: u8,
        /// mission_type.
        pub mission_type: u8,
    }

    /// MISSION_ITEM_INT (73) or, with `float`, the legacy MISSION_ITEM (39) (same layout,
    /// x/y as f32 bits).
    pub fn mission_item(f: &ItemFields, target: (u8, u8)) -> Vec<u8> {
        let mut p = vec![0u8; 38];
        for (i, v) in f.params.iter().enumerate() {
            put_f32(&mut p, 4 * i, *v);
        }
        put_u32(&mut p, 16, f.x as u32);
        put_u32(&mut p, 20, f.y as u32);
        put_f32(&mut p, 24, f.z);
        put_u16(&mut p, 28, f.seq);
        put_u16(&mut p, 30, f.command);
        p[32] = target.0;
        p[33] = target.1;
        p[34] = f.frame;
        p[35] = f.current;
        p[36] = f.autocontinue;
        p[37] = f.mission_type;
        p
    }

    /// MISSION_REQUEST_LIST (43), MISSION_CLEAR_ALL (45): target, mission_type.
    pub fn target_and_type(target: (u8, u8), mission_type: u8) -> Vec<u8> {
        vec![target.0, target.1, mission_type]
    }

    /// MISSION_REQUEST_INT (51) / MISSION_REQUEST (40) / MISSION_SET_CURRENT (41): seq,
    /// target, mission_type.
    pub fn seq_target_type(seq: u16, target: (u8, u8), mission_type: u8) -> Vec<u8> {
        let mut p = vec![0u8; 5];
        put_u16(&mut p, 0, seq);
        p[2] = target.0;
        p[3] = target.1;
        p[4] = mission_type;
        p
    }

    /// MISSION_ACK (47): target, type (result), mission_type.
    pub fn mission_ack(target: (u8, u8), result: u8, mission_type: u8) -> Vec<u8> {
        vec![target.0, target.1, result, mission_type, 0, 0, 0, 0]
    }

    /// PARAM_SET (23).
    pub fn param_set(name: &[u8], value: f32, param_type: u8, target: (u8, u8)) -> Vec<u8> {
        let mut p = vec![0u8; 23];
        put_f32(&mut p, 0, value);
        p[4] = target.0;
        p[5] = target.1;
        let n = name.len().min(16);
        p[6..6 + n].copy_from_slice(&name[..n]);
        p[22] = param_type;
        p
    }

    /// PARAM_REQUEST_READ (20): by index (-1: by name).
    pub fn param_request_read(index: i16, name: &[u8], target: (u8, u8)) -> Vec<u8> {
        let mut p = vec![0u8; 20];
        p[0..2].copy_from_slice(&index.to_le_bytes());
        p[2] = target.0;
        p[3] = target.1;
        let n = name.len().min(16);
        p[4..4 + n].copy_from_slice(&name[..n]);
        p
    }

    /// PARAM_REQUEST_LIST (21).
    pub fn param_request_list(target: (u8, u8)) -> Vec<u8> {
        vec![target.0, target.1]
    }
}

/// The autopilot configuration of the repository (`config/autopilot/mambo.toml`), loaded
/// once.
pub fn stack_config() -> &'static StackConfig {
    static CONFIG: OnceLock<StackConfig> = OnceLock::new();
    CONFIG.get_or_init(|| {
        let path = Path::new(REPO).join("config/autopilot/mambo.toml");
        match StackConfig::load(&path) {
            Ok(c) => c,
            Err(e) => panic!("fuzz setup: {}: {e}", path.display()),
        }
    })
}

/// The world of the repository (`config/world/mambo.toml`, seed 1), loaded once.
pub fn world_config() -> &'static WorldConfig {
    static CONFIG: OnceLock<WorldConfig> = OnceLock::new();
    CONFIG.get_or_init(|| {
        let path = Path::new(REPO).join("config/world/mambo.toml");
        match WorldConfig::load(&path, 1) {
            Ok(c) => c,
            Err(e) => panic!("fuzz setup: {}: {e}", path.display()),
        }
    })
}

/// The closed lockstep loop in one process, through the real codecs: the world's sensor
/// messages are encoded to bytes, read back by the autopilot's own reader and frame
/// assembler, the stack answers, and the simulator decodes the answer.
#[derive(Debug, Clone)]
pub struct Loop {
    /// The simulated world.
    pub world: World,
    /// The autopilot's stack.
    pub stack: FlightStack,
    assembler: FrameAssembler,
    motor_cmd: [f64; 4],
    encoder: FrameEncoder,
    started: bool,
}

impl Loop {
    /// A new world and a fresh stack on the ground, disarmed.
    pub fn new() -> Self {
        let world = match World::new(world_config().clone()) {
            Ok(w) => w,
            Err(e) => panic!("fuzz setup: world: {e}"),
        };
        Self {
            world,
            stack: FlightStack::new(stack_config().clone()),
            assembler: FrameAssembler::new(),
            motor_cmd: [0.0; 4],
            encoder: frame_encoder(),
            started: false,
        }
    }

    /// A loop whose estimator has aligned (ready to arm), built once and cloned.
    pub fn aligned() -> Self {
        static TEMPLATE: OnceLock<Loop> = OnceLock::new();
        TEMPLATE
            .get_or_init(|| {
                let mut l = Loop::new();
                // Bounded: 20 s of simulated time.
                for _ in 0..4000 {
                    l.step();
                    if l.stack.estimate().is_valid() && l.world.time_us() >= 2_000_000 {
                        break;
                    }
                }
                l
            })
            .clone()
    }

    /// Simulated time, ms.
    pub fn time_ms(&self) -> f64 {
        self.world.time_us() as f64 * 1e-3
    }

    /// One lockstep step; returns the motor commands the stack answered with.
    pub fn step(&mut self) -> [f64; 4] {
        let out = if self.started {
            self.world.step(self.motor_cmd)
        } else {
            self.started = true;
            self.world.initial_output()
        };
        let mut buf = Vec::with_capacity(512);
        self.encoder
            .encode_all_into(&sensor_messages(&out), &mut buf);
        let mut reader = MavlinkReader::new(&buf[..]);
        // Bounded: one step is at most five messages.
        for _ in 0..8 {
            let SimRead::Message(msg) = read_next(&mut reader) else {
                break;
            };
            if let Assembled::Frame(frame) = self.assembler.push(&msg) {
                let LockstepStep { output, answer, .. } =
                    step_on_frame(&mut self.stack, None, &frame);
                if let MavMessage::HIL_ACTUATOR_CONTROLS(d) = &answer {
                    self.motor_cmd = actuator_commands(d);
                }
                check_motors(&output.motor_cmd);
            }
        }
        self.motor_cmd
    }
}

impl Default for Loop {
    fn default() -> Self {
        Self::new()
    }
}

/// Motor commands must be finite and within 0..1 whatever came in.
pub fn check_motors(m: &[f64; 4]) {
    assert!(
        m.iter().all(|v| v.is_finite() && (0.0..=1.0).contains(v)),
        "motor commands out of range: {m:?}"
    );
}

/// The estimate and the reference the stack flies must stay finite.
pub fn check_stack(stack: &FlightStack) {
    let Some(s) = stack.status() else { return };
    let e = s.estimate.state;
    assert!(
        e.pos_ned_m
            .iter()
            .chain(&e.vel_ned_m_s)
            .chain(&e.euler_rad)
            .all(|v| v.is_finite()),
        "estimate not finite: {e:?}"
    );
    if let Some(r) = s.reference {
        assert!(
            r.pos_ned_m.iter().all(|v| v.is_finite()),
            "reference not finite: {r:?}"
        );
    }
    assert!(s.u.iter().all(|v| v.is_finite()), "U not finite: {:?}", s.u);
}
