//! MAVLink 2 message signing on the ground-station links (`spec/reliability.md` §3), without
//! sockets or clocks: the caller passes the time as a signing timestamp (10 µs units since
//! 2015-01-01 00:00 UTC, see [`timestamp_since_unix`]).
//!
//! Why not `mavlink::SigningData`: it reads the wall clock itself, panics on a poisoned lock
//! (`expect`) and knows only "accept every unsigned frame" or "none", where the links need an
//! allow-list (HEARTBEAT, RADIO_STATUS). Its replay and first-stream rules are the same as
//! here (and as the C library's `mavlink_signature_check`); the tests below check that frames
//! it signs verify here and that frames signed here verify there.
//!
//! The rules, per `(link id, system id, component id)` stream as written in the frame:
//! - the signature is `sha256(key ‖ frame from STX to the timestamp)[..6]`, compared in
//!   constant time;
//! - a stream seen before must have a strictly larger timestamp than its last good frame
//!   (an equal one is a replay);
//! - a stream seen for the first time is accepted only if its timestamp is later than the
//!   floor (see below) and at most one minute behind our local timestamp (the larger of the
//!   clock, our last outgoing timestamp and the newest good incoming one). Later frames of a
//!   known stream only need to increase: a pymavlink client advances its timestamp by one
//!   unit per message, not with the clock;
//! - the floor is the newest timestamp of everything no longer remembered: the newest
//!   timestamp seen or sent before a restart ([`Signing::resume`], kept in a file by
//!   [`super::signing_state`]) and the last timestamp of every stream forgotten since. A
//!   frame taken before, sent again to a vehicle that has forgotten its stream, is refused:
//!   its timestamp is not above the floor;
//! - nothing is remembered from a frame that fails: a forged frame with a timestamp far in
//!   the future cannot lock a stream out (pymavlink 2.4.50 stores the timestamp before it
//!   checks the signature and can be locked out that way);
//! - unsigned frames (MAVLink 1 and unsigned MAVLink 2) are refused unless they are
//!   HEARTBEAT or RADIO_STATUS ([`Verdict::UnsignedAllowed`]); even those are not handed to
//!   the services ([`Signing::decode`]): a HEARTBEAT would otherwise keep the GCS-loss
//!   failsafe quiet and make its sender the peer that receives telemetry, and both must need
//!   the key;
//! - at most [`MAX_STREAMS`] streams are remembered. A new one beyond that replaces the
//!   least recently heard stream if that one has been silent for [`IDLE_FORGET`] (its last
//!   timestamp raises the floor), and is refused otherwise: throwaway streams of a key
//!   holder cannot lock new clients out until a restart;
//! - what we sign is remembered as a stream of ours, so our own frames sent back to us (a
//!   reflection: a UDP echo, or an attacker replaying our telemetry) are refused as replays.

use std::collections::HashMap;
use std::fmt;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::time::Duration;

use mavlink::MAVLinkMessageRaw;
use mavlink::Message as _;
use mavlink::dialects::common::MavMessage;
use sha2::{Digest, Sha256};

use super::codec::{Inbound, decode_datagram_with};

/// 2015-01-01 00:00:00 UTC in seconds since the Unix epoch: signing timestamps count from it.
pub const EPOCH_2015_UNIX_S: u64 = 1_420_070_400;
/// One minute in timestamp units (10 µs).
pub const ONE_MINUTE: u64 = 6_000_000;
/// At most this many streams are remembered (the C library keeps 16).
pub const MAX_STREAMS: usize = 64;
/// With [`MAX_STREAMS`] known, a stream silent this long (10 s, in timestamp units) gives
/// its place to a new one: PX4's default ground-station-loss timeout (`COM_DL_LOSS_T`,
/// 10 s), so a ground station that sends its 1 Hz heartbeats is never forgotten, and a test
/// of the table stays short. Forgetting costs no safety (the stream's last timestamp raises
/// the floor), only the "known streams need not be within a minute" leniency for it.
pub const IDLE_FORGET: u64 = 10 * 100_000;
/// Message ids accepted unsigned: HEARTBEAT (0) and RADIO_STATUS (109), as PX4 and ArduPilot.
pub const UNSIGNED_ALLOWED: [u32; 2] = [0, 109];

/// The "signed" incompatibility flag.
const IFLAG_SIGNED: u8 = 0x01;
/// Link id, 48-bit timestamp, 48-bit signature.
const SIGNATURE_BLOCK: usize = 13;
/// The timestamp field is 48 bits wide.
const MAX_TIMESTAMP: u64 = (1 << 48) - 1;
/// A key file larger than this is not a key file.
const MAX_KEY_FILE_BYTES: u64 = 4096;

/// The signing timestamp of a wall-clock time given as the time since the Unix epoch
/// (0 before 2015).
pub fn timestamp_since_unix(since_unix_epoch: Duration) -> u64 {
    let us = since_unix_epoch
        .as_micros()
        .saturating_sub(u128::from(EPOCH_2015_UNIX_S) * 1_000_000);
    u64::try_from(us / 10)
        .unwrap_or(MAX_TIMESTAMP)
        .min(MAX_TIMESTAMP)
}

/// A 32-byte secret key. Its `Debug` shows no key material, and it has no `Display`.
#[derive(Clone, PartialEq, Eq)]
pub struct SigningKey([u8; 32]);

impl fmt::Debug for SigningKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("SigningKey(<secret>)")
    }
}

impl SigningKey {
    /// A key from its 32 bytes; all zeros means "signing off" in MAVLink and is refused.
    pub fn new(bytes: [u8; 32]) -> Result<Self, KeyError> {
        if bytes == [0; 32] {
            return Err(KeyError::AllZero);
        }
        Ok(Self(bytes))
    }

    /// The key MAVProxy's `signing setup PASSPHRASE` derives: SHA-256 of the passphrase.
    pub fn from_passphrase(passphrase: &str) -> Self {
        Self(Sha256::digest(passphrase.as_bytes()).into())
    }

    fn sha256_48(&self, data: &[u8]) -> [u8; 6] {
        let mut h = Sha256::new();
        h.update(self.0);
        h.update(data);
        let d = h.finalize();
        let mut s = [0u8; 6];
        s.copy_from_slice(&d[..6]);
        s
    }
}

/// How the key file was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyFormat {
    /// Exactly 32 bytes that are not text.
    Raw,
    /// 64 hexadecimal digits (surrounding whitespace ignored).
    Hex,
    /// One line of text, hashed with SHA-256 (MAVProxy's `signing setup`).
    Passphrase,
}

impl fmt::Display for KeyFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Raw => "32 raw bytes",
            Self::Hex => "64 hex digits",
            Self::Passphrase => "passphrase, SHA-256",
        })
    }
}

/// What is wrong with a key (never shows the key or the file's text).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// Nothing but whitespace.
    #[error("the file is empty")]
    Empty,
    /// The all-zero key.
    #[error("the key is all zeros, which MAVLink reserves for \"signing off\"")]
    AllZero,
    /// Binary content of the wrong size.
    #[error("{0} bytes of binary data: a raw key is exactly 32 bytes")]
    BadRawLength(usize),
    /// Only hex digits, but not 64 of them.
    #[error("{0} hex digits: a hex key has 64")]
    BadHexLength(usize),
    /// A passphrase must be one line.
    #[error("more than one line of text: a passphrase is a single line")]
    MultiLine,
    /// Far too large.
    #[error("larger than {MAX_KEY_FILE_BYTES} bytes: not a key file")]
    TooLarge,
}

/// Read a key: 64 hex digits; or exactly 32 bytes that are not text; or one line of text, a
/// passphrase, whose SHA-256 is the key (MAVProxy's `signing setup PASSPHRASE`). Leading and
/// trailing whitespace (a final newline) is ignored in the text forms.
pub fn parse_key(contents: &[u8]) -> Result<(SigningKey, KeyFormat), KeyError> {
    let text = std::str::from_utf8(contents)
        .ok()
        .filter(|t| !t.chars().any(|c| c.is_control() && !c.is_whitespace()));
    let Some(text) = text else {
        // Binary: only a raw key.
        let bytes: [u8; 32] = contents
            .try_into()
            .map_err(|_| KeyError::BadRawLength(contents.len()))?;
        return Ok((SigningKey::new(bytes)?, KeyFormat::Raw));
    };
    let t = text.trim();
    if t.is_empty() {
        return Err(KeyError::Empty);
    }
    if t.chars().all(|c| c.is_ascii_hexdigit()) && t.len() >= 32 {
        if t.len() != 64 {
            return Err(KeyError::BadHexLength(t.len()));
        }
        let mut bytes = [0u8; 32];
        for (b, pair) in bytes.iter_mut().zip(t.as_bytes().chunks_exact(2)) {
            *b = (hex_digit(pair[0]) << 4) | hex_digit(pair[1]);
        }
        return Ok((SigningKey::new(bytes)?, KeyFormat::Hex));
    }
    if t.lines().count() > 1 {
        return Err(KeyError::MultiLine);
    }
    Ok((SigningKey::from_passphrase(t), KeyFormat::Passphrase))
}

fn hex_digit(c: u8) -> u8 {
    match c {
        b'0'..=b'9' => c - b'0',
        b'a'..=b'f' => c - b'a' + 10,
        b'A'..=b'F' => c - b'A' + 10,
        _ => 0,
    }
}

/// A key read from a file.
#[derive(Debug, Clone)]
pub struct LoadedKey {
    /// The key.
    pub key: SigningKey,
    /// How the file was read.
    pub format: KeyFormat,
    /// Other users may read the file (mode `o+r`): the caller should warn.
    pub world_readable: bool,
}

/// A key file that cannot be used, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("signing key file {}: {problem}", path.display())]
pub struct KeyFileError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: KeyFileProblem,
}

/// Why a key file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileProblem {
    /// It cannot be read.
    #[error("cannot read it: {0}")]
    Read(#[from] std::io::Error),
    /// Its content is not a key.
    #[error("{0}")]
    Key(#[from] KeyError),
}

/// Read the key file at `path` (see [`parse_key`]).
pub fn load_key_file(path: &Path) -> Result<LoadedKey, KeyFileError> {
    let err = |problem: KeyFileProblem| KeyFileError {
        path: path.to_path_buf(),
        problem,
    };
    let file = std::fs::File::open(path).map_err(|e| err(e.into()))?;
    let meta = file.metadata().map_err(|e| err(e.into()))?;
    if meta.is_dir() {
        return Err(err(std::io::Error::other("it is a directory").into()));
    }
    let mut contents = Vec::new();
    file.take(MAX_KEY_FILE_BYTES + 1)
        .read_to_end(&mut contents)
        .map_err(|e| err(e.into()))?;
    if contents.len() as u64 > MAX_KEY_FILE_BYTES {
        return Err(err(KeyError::TooLarge.into()));
    }
    let (key, format) = parse_key(&contents).map_err(|e| err(e.into()))?;
    // Best effort: the buffer held the key's text.
    contents.iter_mut().for_each(|b| *b = 0);
    #[cfg(unix)]
    let world_readable = {
        use std::os::unix::fs::PermissionsExt as _;
        meta.permissions().mode() & 0o004 != 0
    };
    #[cfg(not(unix))]
    let world_readable = false;
    Ok(LoadedKey {
        key,
        format,
        world_readable,
    })
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Not signed, and not on the allow-list.
    Unsigned,
    /// The signature does not match the key.
    BadSignature,
    /// Not newer than the last good frame of its stream.
    Replay,
    /// A new stream more than a minute behind our time, or not later than the floor (the
    /// newest timestamp before the restart, or of a forgotten stream).
    Stale,
    /// A new stream when [`MAX_STREAMS`] are known and none has been silent for
    /// [`IDLE_FORGET`].
    TooManyStreams,
    /// Incompatibility flags other than "signed".
    UnknownFlags,
}

/// What the verifier says of one frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Signed with our key, new on its stream.
    Signed,
    /// Unsigned HEARTBEAT or RADIO_STATUS: not an attack, but it may do nothing.
    UnsignedAllowed,
    /// Refused.
    Rejected(Reject),
}

/// Frames counted by verdict since the start.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Counters {
    /// Good signed frames.
    pub signed: u64,
    /// Unsigned HEARTBEAT / RADIO_STATUS.
    pub unsigned_allowed: u64,
    /// Refused: unsigned.
    pub unsigned: u64,
    /// Refused: bad signature.
    pub bad_signature: u64,
    /// Refused: replayed or old timestamp on a known stream.
    pub replay: u64,
    /// Refused: a new stream more than a minute old, or not above the floor.
    pub stale: u64,
    /// Refused: too many streams.
    pub too_many_streams: u64,
    /// Refused: unknown incompatibility flags.
    pub unknown_flags: u64,
}

impl Counters {
    /// All refused frames.
    pub fn rejected(&self) -> u64 {
        self.unsigned
            + self.bad_signature
            + self.replay
            + self.stale
            + self.too_many_streams
            + self.unknown_flags
    }

    fn count(&mut self, v: Verdict) {
        let c = match v {
            Verdict::Signed => &mut self.signed,
            Verdict::UnsignedAllowed => &mut self.unsigned_allowed,
            Verdict::Rejected(Reject::Unsigned) => &mut self.unsigned,
            Verdict::Rejected(Reject::BadSignature) => &mut self.bad_signature,
            Verdict::Rejected(Reject::Replay) => &mut self.replay,
            Verdict::Rejected(Reject::Stale) => &mut self.stale,
            Verdict::Rejected(Reject::TooManyStreams) => &mut self.too_many_streams,
            Verdict::Rejected(Reject::UnknownFlags) => &mut self.unknown_flags,
        };
        *c += 1;
    }
}

/// What is remembered of one stream.
#[derive(Debug, Clone, Copy)]
struct Stream {
    /// Its last good timestamp.
    last: u64,
    /// Our time (the `now` of the call) when it was last heard, timestamp units.
    heard: u64,
}

/// Signing state of the vehicle, shared by its links: the key, the last good timestamp of
/// each incoming stream, the local timestamp (never decreasing) and the floor for new
/// streams.
#[derive(Debug)]
pub struct Signing {
    key: SigningKey,
    streams: HashMap<(u8, u32, u8), Stream>,
    timestamp: u64,
    /// The newest timestamp sent or accepted (or the floor): what a restart must not go
    /// below ([`Signing::newest`]).
    newest: u64,
    /// New streams must be later than this.
    floor: u64,
    counters: Counters,
}

impl Signing {
    /// Signing with `key`, no stream known yet, nothing known from before (floor 0).
    pub fn new(key: SigningKey) -> Self {
        Self::resume(key, 0)
    }

    /// Signing with `key` after a restart: `floor` is the newest timestamp seen or sent
    /// before it (or the wall clock at start, when that is not known). A new stream must be
    /// later than it, and our own timestamps start above it.
    pub fn resume(key: SigningKey, floor: u64) -> Self {
        let floor = floor.min(MAX_TIMESTAMP);
        Self {
            key,
            streams: HashMap::new(),
            timestamp: floor,
            newest: floor,
            floor,
            counters: Counters::default(),
        }
    }

    /// Frames counted so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The newest timestamp sent or accepted so far, and at least the floor: the value to
    /// keep across a restart ([`Signing::resume`]).
    pub fn newest(&self) -> u64 {
        self.newest
    }

    /// The floor new streams must be above.
    pub fn floor(&self) -> u64 {
        self.floor
    }

    /// With the table full: forget the least recently heard stream if it has been silent
    /// for [`IDLE_FORGET`] at `now`, raising the floor to its last timestamp.
    fn forget_idle(&mut self, now: u64) -> bool {
        let Some((&id, &oldest)) = self.streams.iter().min_by_key(|(_, s)| s.heard) else {
            return false;
        };
        if now.saturating_sub(oldest.heard) < IDLE_FORGET {
            return false;
        }
        self.streams.remove(&id);
        self.floor = self.floor.max(oldest.last);
        self.newest = self.newest.max(self.floor);
        true
    }

    /// The local timestamp: the largest of `now`, the last one sent and the newest good
    /// incoming one.
    fn local(&mut self, now: u64) -> u64 {
        self.timestamp = self.timestamp.max(now.min(MAX_TIMESTAMP));
        self.timestamp
    }

    /// Judge one frame at time `now` (and count it).
    pub fn verify(&mut self, frame: &MAVLinkMessageRaw, now: u64) -> Verdict {
        let v = self.judge(frame, now);
        self.counters.count(v);
        v
    }

    fn judge(&mut self, frame: &MAVLinkMessageRaw, now: u64) -> Verdict {
        let unsigned = |id: u32| {
            if UNSIGNED_ALLOWED.contains(&id) {
                Verdict::UnsignedAllowed
            } else {
                Verdict::Rejected(Reject::Unsigned)
            }
        };
        let MAVLinkMessageRaw::V2(v2) = frame else {
            return unsigned(frame.message_id());
        };
        let flags = v2.incompatibility_flags();
        if flags & !IFLAG_SIGNED != 0 {
            return Verdict::Rejected(Reject::UnknownFlags);
        }
        if flags & IFLAG_SIGNED == 0 {
            return unsigned(v2.message_id());
        }
        let bytes = v2.raw_bytes();
        let Some(block_at) = bytes.len().checked_sub(SIGNATURE_BLOCK) else {
            return Verdict::Rejected(Reject::BadSignature);
        };
        let (signed, signature) = bytes.split_at(bytes.len() - 6);
        if !equal_in_constant_time(&self.key.sha256_48(signed), signature) {
            return Verdict::Rejected(Reject::BadSignature);
        }
        let link_id = bytes[block_at];
        let mut ts = [0u8; 8];
        ts[..6].copy_from_slice(&bytes[block_at + 1..block_at + 7]);
        let ts = u64::from_le_bytes(ts);
        let local = self.local(now);
        let stream = (link_id, v2.system_id(), v2.component_id());
        match self.streams.get(&stream) {
            Some(s) if ts <= s.last => return Verdict::Rejected(Reject::Replay),
            Some(_) => {}
            None => {
                if ts <= self.floor || ts.saturating_add(ONE_MINUTE) < local {
                    return Verdict::Rejected(Reject::Stale);
                }
                if self.streams.len() >= MAX_STREAMS && !self.forget_idle(now) {
                    return Verdict::Rejected(Reject::TooManyStreams);
                }
            }
        }
        self.streams.insert(
            stream,
            Stream {
                last: ts,
                heard: now,
            },
        );
        self.timestamp = self.timestamp.max(ts);
        self.newest = self.newest.max(ts);
        Verdict::Signed
    }

    /// The frames of one datagram that are signed with our key and new on their streams;
    /// everything else is counted and dropped, the allow-listed unsigned frames included.
    pub fn decode(&mut self, bytes: &[u8], now: u64) -> Vec<Inbound> {
        decode_datagram_with(bytes, |raw| self.verify(raw, now) == Verdict::Signed)
    }

    /// The next outgoing timestamp: at least `now`, and larger than any timestamp sent or
    /// accepted before (so it never goes backwards when the clock does).
    fn next_timestamp(&mut self, now: u64) -> u64 {
        let t = now.max(self.timestamp.saturating_add(1)).min(MAX_TIMESTAMP);
        self.timestamp = t;
        self.newest = self.newest.max(t);
        t
    }

    /// Sign every frame of an outgoing datagram for link `link_id` (the frames are MAVLink 2,
    /// unsigned, as the encoder makes them). Each frame gets its own timestamp. Bytes that are
    /// not such a frame end the datagram: nothing unsigned leaves a signed link.
    pub fn sign(&mut self, link_id: u8, bytes: &[u8], now: u64) -> Vec<u8> {
        let mut out = Vec::with_capacity(bytes.len() + SIGNATURE_BLOCK);
        let mut rest = bytes;
        while rest.len() >= 12 && rest[0] == 0xFD && rest[2] == 0 {
            let len = usize::from(rest[1]);
            let end = 10 + len + 2;
            if rest.len() < end {
                break;
            }
            let start = out.len();
            out.extend_from_slice(&rest[..end]);
            let frame = &mut out[start..];
            frame[2] |= IFLAG_SIGNED;
            let id = u32::from_le_bytes([frame[7], frame[8], frame[9], 0]);
            let crc = mavlink::calculate_crc(&frame[1..10 + len], MavMessage::extra_crc(id));
            frame[10 + len..].copy_from_slice(&crc.to_le_bytes());
            let ts = self.next_timestamp(now);
            // Our own streams are remembered too: a frame of ours sent back to us (a
            // reflection) is then an old timestamp on a known stream, not a new good frame.
            let own = (link_id, u32::from(frame[5]), frame[6]);
            self.streams.insert(
                own,
                Stream {
                    last: ts,
                    heard: now,
                },
            );
            out.push(link_id);
            out.extend_from_slice(&ts.to_le_bytes()[..6]);
            let signature = self.key.sha256_48(&out[start..]);
            out.extend_from_slice(&signature);
            rest = &rest[end..];
        }
        out
    }
}

fn equal_in_constant_time(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{
        COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavCmd, MavModeFlag, MavState, MavType,
        RADIO_STATUS_DATA,
    };
    use mavlink::{MavHeader, SigningConfig, SigningData};

    /// 2026-01-01 00:00 UTC as a signing timestamp.
    const NOW: u64 = 11 * 365 * 24 * 3600 * 100_000 + 3 * 24 * 3600 * 100_000;
    const SECOND: u64 = 100_000;

    fn key() -> SigningKey {
        SigningKey::new([7u8; 32]).unwrap()
    }

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        })
    }

    fn arm() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0,
            param2: 0.0,
            param3: 0.0,
            param4: 0.0,
            param5: 0.0,
            param6: 0.0,
            param7: 0.0,
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            confirmation: 0,
        })
    }

    fn header(system: u8, component: u8) -> MavHeader {
        MavHeader {
            system_id: system.into(),
            component_id: component,
            sequence: 0,
        }
    }

    fn unsigned_v2(msg: &MavMessage) -> Vec<u8> {
        let mut b = Vec::new();
        mavlink::write_v2_msg(&mut b, header(255, 190), msg).unwrap();
        b
    }

    /// A frame from 255/190 signed with `key` on `link_id` at timestamp `ts`.
    fn signed(key: &SigningKey, link_id: u8, ts: u64, msg: &MavMessage) -> Vec<u8> {
        signed_from(key, (255, 190), link_id, ts, msg)
    }

    fn signed_from(
        key: &SigningKey,
        from: (u8, u8),
        link_id: u8,
        ts: u64,
        msg: &MavMessage,
    ) -> Vec<u8> {
        let mut b = Vec::new();
        mavlink::write_v2_msg(&mut b, header(from.0, from.1), msg).unwrap();
        Signing::new(key.clone()).sign(link_id, &b, ts)
    }

    fn raw(bytes: &[u8]) -> MAVLinkMessageRaw {
        mavlink::MavlinkReader::new(bytes)
            .read_any_raw_message::<MavMessage>()
            .unwrap()
    }

    fn verdict(s: &mut Signing, bytes: &[u8], now: u64) -> Verdict {
        s.verify(&raw(bytes), now)
    }

    #[test]
    fn timestamps_count_ten_microseconds_from_2015() {
        let at =
            |s: u64, us: u32| timestamp_since_unix(Duration::new(EPOCH_2015_UNIX_S + s, us * 1000));
        assert_eq!(at(0, 0), 0);
        assert_eq!(at(1, 0), 100_000);
        assert_eq!(at(0, 25), 2);
        assert_eq!(timestamp_since_unix(Duration::from_secs(1000)), 0);
    }

    #[test]
    fn a_frame_signed_by_rust_mavlink_with_our_key_is_accepted() {
        let cfg = SigningConfig::new([7u8; 32], 3, true, false);
        let data = SigningData::from_config(cfg);
        let mut b = Vec::new();
        mavlink::write_v2_msg_signed(&mut b, header(255, 190), &arm(), Some(&data)).unwrap();
        // rust-mavlink stamps with the real clock: verify at that clock.
        let now = timestamp_since_unix(
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap(),
        );
        let mut s = Signing::new(key());
        assert_eq!(verdict(&mut s, &b, now), Verdict::Signed);
        let inbound = s.decode(&b, now);
        assert!(inbound.is_empty(), "the same frame again is a replay");
        assert_eq!(s.counters().replay, 1);
    }

    #[test]
    fn frames_we_sign_verify_with_rust_mavlink_and_carry_link_id_and_timestamp() {
        let mut s = Signing::new(key());
        let now = timestamp_since_unix(
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap(),
        );
        let mut two = unsigned_v2(&heartbeat());
        two.extend(unsigned_v2(&arm()));
        let out = s.sign(1, &two, now);
        assert_eq!(out.len(), two.len() + 2 * SIGNATURE_BLOCK);
        let data = SigningData::from_config(SigningConfig::new([7u8; 32], 0, false, false));
        let mut reader = mavlink::MavlinkReader::new(&out[..]);
        let (_, m1) = reader
            .read_any_message_signed::<MavMessage>(Some(&data))
            .unwrap();
        let (_, m2) = reader
            .read_any_message_signed::<MavMessage>(Some(&data))
            .unwrap();
        assert_eq!((m1, m2), (heartbeat(), arm()));
        let first_len = unsigned_v2(&heartbeat()).len() + SIGNATURE_BLOCK;
        let (r1, r2) = (raw(&out), raw(&out[first_len..]));
        let (MAVLinkMessageRaw::V2(r1), MAVLinkMessageRaw::V2(r2)) = (r1, r2) else {
            panic!("v2")
        };
        assert_eq!((r1.signature_link_id(), r2.signature_link_id()), (1, 1));
        assert_eq!(r1.signature_timestamp(), now);
        assert_eq!(r2.signature_timestamp(), now + 1, "one timestamp per frame");
    }

    #[test]
    fn a_wrong_key_a_flipped_signature_and_a_changed_payload_are_refused() {
        let other = SigningKey::from_passphrase("not our key");
        let mut s = Signing::new(key());
        let forged = signed(&other, 0, NOW, &arm());
        assert_eq!(
            verdict(&mut s, &forged, NOW),
            Verdict::Rejected(Reject::BadSignature)
        );
        let mut flipped = signed(&key(), 0, NOW, &arm());
        let n = flipped.len();
        flipped[n - 1] ^= 0x01;
        assert_eq!(
            verdict(&mut s, &flipped, NOW),
            Verdict::Rejected(Reject::BadSignature)
        );
        // Change the payload and fix the CRC: only the signature can tell.
        let mut changed = signed(&key(), 0, NOW, &arm());
        changed[10] ^= 0x40;
        let len = usize::from(changed[1]);
        let crc = mavlink::calculate_crc(
            &changed[1..10 + len],
            MavMessage::extra_crc(
                <mavlink::dialects::common::COMMAND_LONG_DATA as mavlink::MessageData>::ID,
            ),
        );
        changed[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
        assert_eq!(
            verdict(&mut s, &changed, NOW),
            Verdict::Rejected(Reject::BadSignature)
        );
        assert_eq!(s.counters().bad_signature, 3);
        // The good frame at the same timestamp is still new: nothing was stored.
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW, &arm()), NOW),
            Verdict::Signed
        );
    }

    #[test]
    fn a_replayed_or_older_timestamp_on_a_known_stream_is_refused() {
        let mut s = Signing::new(key());
        let first = signed(&key(), 0, NOW, &arm());
        assert_eq!(verdict(&mut s, &first, NOW), Verdict::Signed);
        assert_eq!(
            verdict(&mut s, &first, NOW + SECOND),
            Verdict::Rejected(Reject::Replay)
        );
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW - 1, &arm()), NOW),
            Verdict::Rejected(Reject::Replay)
        );
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW + 1, &arm()), NOW),
            Verdict::Signed
        );
        // A known stream only has to increase: two silent minutes later, a pymavlink-style
        // timestamp (one unit per message since its start) is still accepted.
        assert_eq!(
            verdict(
                &mut s,
                &signed(&key(), 0, NOW + 2, &arm()),
                NOW + 120 * SECOND
            ),
            Verdict::Signed
        );
        assert_eq!(s.counters().replay, 2);
        assert_eq!(s.counters().signed, 3);
    }

    #[test]
    fn a_new_stream_is_accepted_within_one_minute_of_our_time_only() {
        let mut s = Signing::new(key());
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW - 61 * SECOND, &arm()), NOW),
            Verdict::Rejected(Reject::Stale)
        );
        assert_eq!(
            verdict(&mut s, &signed(&key(), 1, NOW - 59 * SECOND, &arm()), NOW),
            Verdict::Signed
        );
        // A stream from the future is fine, and moves our time forward...
        assert_eq!(
            verdict(&mut s, &signed(&key(), 2, NOW + 600 * SECOND, &arm()), NOW),
            Verdict::Signed
        );
        // ...so a new stream at the clock's time is now ten minutes behind.
        assert_eq!(
            verdict(&mut s, &signed(&key(), 3, NOW, &arm()), NOW),
            Verdict::Rejected(Reject::Stale)
        );
        assert_eq!(s.counters().stale, 2);
    }

    #[test]
    fn a_forged_frame_with_a_future_timestamp_changes_nothing() {
        let mut s = Signing::new(key());
        let other = SigningKey::from_passphrase("attacker");
        let forged = signed(&other, 0, NOW + 3600 * SECOND, &arm());
        assert_eq!(
            verdict(&mut s, &forged, NOW),
            Verdict::Rejected(Reject::BadSignature)
        );
        // Neither the stream nor our time moved: the real client at the clock's time works,
        // and our next outgoing timestamp is the clock's.
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW, &arm()), NOW),
            Verdict::Signed
        );
        let out = s.sign(0, &unsigned_v2(&heartbeat()), NOW + 5);
        let MAVLinkMessageRaw::V2(r) = raw(&out) else {
            panic!("v2")
        };
        assert_eq!(r.signature_timestamp(), NOW + 5);
    }

    #[test]
    fn streams_are_separate_per_link_id_system_and_component() {
        let mut s = Signing::new(key());
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW, &arm()), NOW),
            Verdict::Signed
        );
        // Another link id at an older timestamp is another stream.
        assert_eq!(
            verdict(&mut s, &signed(&key(), 1, NOW - SECOND, &arm()), NOW),
            Verdict::Signed
        );
        // Another component, another system: also separate.
        let other_comp = signed_from(&key(), (255, 191), 0, NOW - SECOND, &arm());
        assert_eq!(verdict(&mut s, &other_comp, NOW), Verdict::Signed);
        let other_sys = signed_from(&key(), (254, 190), 0, NOW - SECOND, &arm());
        assert_eq!(verdict(&mut s, &other_sys, NOW), Verdict::Signed);
        // But link 0 of 255/190 remembers its own last timestamp.
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW - SECOND, &arm()), NOW),
            Verdict::Rejected(Reject::Replay)
        );
        assert_eq!(
            verdict(&mut s, &signed(&key(), 1, NOW - SECOND + 1, &arm()), NOW),
            Verdict::Signed
        );
    }

    #[test]
    fn unsigned_heartbeat_and_radio_status_are_allowed_but_reach_no_service() {
        let radio = MavMessage::RADIO_STATUS(RADIO_STATUS_DATA {
            rxerrors: 0,
            fixed: 0,
            rssi: 200,
            remrssi: 190,
            txbuf: 100,
            noise: 10,
            remnoise: 12,
        });
        let mut s = Signing::new(key());
        assert_eq!(
            verdict(&mut s, &unsigned_v2(&heartbeat()), NOW),
            Verdict::UnsignedAllowed
        );
        assert_eq!(
            verdict(&mut s, &unsigned_v2(&radio), NOW),
            Verdict::UnsignedAllowed
        );
        assert_eq!(
            verdict(&mut s, &unsigned_v2(&arm()), NOW),
            Verdict::Rejected(Reject::Unsigned)
        );
        let mut v1 = Vec::new();
        mavlink::write_v1_msg(&mut v1, header(255, 190), &heartbeat()).unwrap();
        assert_eq!(verdict(&mut s, &v1, NOW), Verdict::UnsignedAllowed);
        let mut v1 = Vec::new();
        mavlink::write_v1_msg(&mut v1, header(255, 190), &arm()).unwrap();
        assert_eq!(
            verdict(&mut s, &v1, NOW),
            Verdict::Rejected(Reject::Unsigned)
        );
        // A datagram of an unsigned heartbeat, an unsigned command and a signed command:
        // only the signed command is handed on.
        let mut mixed = unsigned_v2(&heartbeat());
        mixed.extend(unsigned_v2(&arm()));
        mixed.extend(signed(&key(), 0, NOW, &arm()));
        let got = s.decode(&mixed, NOW);
        assert!(
            matches!(&got[..], [Inbound::Message(h, m)] if *m == arm() && h.system_id == 255),
            "{got:?}"
        );
        let c = s.counters();
        assert_eq!((c.unsigned_allowed, c.unsigned, c.signed), (4, 3, 1));
        assert_eq!(c.rejected(), 3);
    }

    #[test]
    fn frames_with_other_incompatibility_flags_are_refused() {
        let mut s = Signing::new(key());
        let mut b = Vec::new();
        let mut h = header(255, 190);
        h.system_id = 0x1_00FF; // rust-mavlink's 32-bit system id extension (flag 0x02)
        mavlink::write_v2_msg(&mut b, h, &arm()).unwrap();
        assert_ne!(b[2] & 0x02, 0);
        assert_eq!(
            verdict(&mut s, &b, NOW),
            Verdict::Rejected(Reject::UnknownFlags)
        );
    }

    #[test]
    fn at_most_max_streams_are_remembered() {
        let mut s = Signing::new(key());
        for i in 0..MAX_STREAMS {
            let b = signed_from(&key(), (255, i as u8), 0, NOW, &arm());
            assert_eq!(verdict(&mut s, &b, NOW), Verdict::Signed);
        }
        let b = signed_from(&key(), (255, 250), 0, NOW, &arm());
        assert_eq!(
            verdict(&mut s, &b, NOW),
            Verdict::Rejected(Reject::TooManyStreams)
        );
        // Known streams go on.
        let b = signed_from(&key(), (255, 0), 0, NOW + 1, &arm());
        assert_eq!(verdict(&mut s, &b, NOW), Verdict::Signed);
    }

    #[test]
    fn after_a_restart_new_streams_must_be_later_than_the_floor_and_ours_start_above_it() {
        // The newest timestamp before the restart was NOW; the clock says NOW + 5 s.
        let mut s = Signing::resume(key(), NOW);
        let at = NOW + 5 * SECOND;
        // A frame signed up to a minute before: inside the window, but not after the floor.
        for ts in [NOW - 30 * SECOND, NOW - 1, NOW] {
            assert_eq!(
                verdict(&mut s, &signed(&key(), 0, ts, &arm()), at),
                Verdict::Rejected(Reject::Stale),
                "{ts}"
            );
        }
        assert_eq!(
            verdict(&mut s, &signed(&key(), 0, NOW + 1, &arm()), at),
            Verdict::Signed
        );
        // The clock behind the floor (set back while we were down): we still sign above it.
        let mut s = Signing::resume(key(), NOW);
        let out = s.sign(0, &unsigned_v2(&heartbeat()), NOW - 3600 * SECOND);
        let MAVLinkMessageRaw::V2(r) = raw(&out) else {
            panic!("v2")
        };
        assert_eq!(r.signature_timestamp(), NOW + 1);
        assert_eq!((s.newest(), s.floor()), (NOW + 1, NOW));
        assert_eq!(s.counters().stale, 0);
    }

    #[test]
    fn the_newest_timestamp_is_the_newest_sent_or_accepted_not_the_clock() {
        let mut s = Signing::new(key());
        assert_eq!(s.newest(), 0);
        let b = signed(&key(), 0, NOW + 5, &arm());
        assert_eq!(verdict(&mut s, &b, NOW + 30 * SECOND), Verdict::Signed);
        assert_eq!(s.newest(), NOW + 5);
        // A forged frame moves nothing.
        let forged = signed(
            &SigningKey::from_passphrase("x"),
            0,
            NOW + 9 * SECOND,
            &arm(),
        );
        assert_eq!(
            verdict(&mut s, &forged, NOW + 30 * SECOND),
            Verdict::Rejected(Reject::BadSignature)
        );
        assert_eq!(s.newest(), NOW + 5);
        let _ = s.sign(0, &unsigned_v2(&heartbeat()), NOW + 200 * SECOND);
        assert_eq!(s.newest(), NOW + 200 * SECOND);
    }

    #[test]
    fn a_full_table_forgets_its_least_recently_heard_stream_after_ten_silent_seconds() {
        let mut s = Signing::new(key());
        for i in 0..MAX_STREAMS {
            let b = signed_from(&key(), (255, i as u8), 0, NOW, &arm());
            assert_eq!(verdict(&mut s, &b, NOW), Verdict::Signed);
        }
        // Stream 0 is heard again 5 s later.
        let again = signed_from(&key(), (255, 0), 0, NOW + 1, &arm());
        assert_eq!(verdict(&mut s, &again, NOW + 5 * SECOND), Verdict::Signed);
        // A new stream 9.99 s after the others were last heard: refused.
        let new = |sys: u8, ts: u64| signed_from(&key(), (sys, 1), 0, ts, &arm());
        let early = NOW + IDLE_FORGET - 1;
        assert_eq!(
            verdict(&mut s, &new(200, early), early),
            Verdict::Rejected(Reject::TooManyStreams)
        );
        // 10 s: one of the silent ones makes room, not stream 0.
        let late = NOW + IDLE_FORGET;
        assert_eq!(verdict(&mut s, &new(200, late), late), Verdict::Signed);
        assert_eq!(
            verdict(&mut s, &again, late),
            Verdict::Rejected(Reject::Replay),
            "stream 0 is still known"
        );
        // The forgotten stream's frame sent again is not a new stream: its timestamp is not
        // above the raised floor.
        assert_eq!(s.floor(), NOW);
        let forgotten = (1..MAX_STREAMS)
            .map(|i| signed_from(&key(), (255, i as u8), 0, NOW, &arm()))
            .filter(|b| verdict(&mut s, b, late) == Verdict::Rejected(Reject::Stale))
            .count();
        assert_eq!(forgotten, 1);
        // Each further new stream takes the place of another silent one.
        assert_eq!(verdict(&mut s, &new(201, late + 1), late), Verdict::Signed);
        assert_eq!(s.counters().too_many_streams, 1);
    }

    #[test]
    fn outgoing_timestamps_never_go_back_and_pass_accepted_incoming_ones() {
        let mut s = Signing::new(key());
        let stamp = |s: &mut Signing, now: u64| {
            let out = s.sign(0, &unsigned_v2(&heartbeat()), now);
            let MAVLinkMessageRaw::V2(r) = raw(&out) else {
                panic!("v2")
            };
            r.signature_timestamp()
        };
        assert_eq!(stamp(&mut s, NOW), NOW);
        assert_eq!(stamp(&mut s, NOW), NOW + 1);
        // The clock steps back a minute: the timestamps do not.
        assert_eq!(stamp(&mut s, NOW - 60 * SECOND), NOW + 2);
        assert_eq!(stamp(&mut s, NOW + SECOND), NOW + SECOND);
        // A good incoming frame from a faster clock: our next one is after it.
        let ahead = signed(&key(), 0, NOW + 10 * SECOND, &arm());
        assert_eq!(verdict(&mut s, &ahead, NOW + SECOND), Verdict::Signed);
        assert_eq!(stamp(&mut s, NOW + SECOND), NOW + 10 * SECOND + 1);
    }

    #[test]
    fn our_own_frames_sent_back_to_us_are_refused_as_replays() {
        let mut s = Signing::new(key());
        let mut ours = Vec::new();
        mavlink::write_v2_msg(&mut ours, header(1, 1), &heartbeat()).unwrap();
        let sent = s.sign(1, &ours, NOW);
        assert_eq!(
            verdict(&mut s, &sent, NOW + 10),
            Verdict::Rejected(Reject::Replay)
        );
        // The same identity on another link id is another stream, and so is a client's.
        assert_eq!(
            verdict(&mut s, &Signing::new(key()).sign(0, &ours, NOW), NOW),
            Verdict::Signed
        );
        assert_eq!(
            verdict(&mut s, &signed(&key(), 1, NOW, &arm()), NOW),
            Verdict::Signed
        );
    }

    #[test]
    fn signing_stops_at_bytes_that_are_not_an_unsigned_v2_frame() {
        let mut s = Signing::new(key());
        let mut b = unsigned_v2(&heartbeat());
        let one = b.len();
        b.extend([0x00, 0x01, 0x02]);
        b.extend(unsigned_v2(&arm()));
        let out = s.sign(0, &b, NOW);
        assert_eq!(out.len(), one + SIGNATURE_BLOCK);
        assert!(s.sign(0, &b[..one - 1], NOW).is_empty(), "a cut frame");
    }

    #[test]
    fn key_files_take_hex_raw_bytes_or_a_mavproxy_passphrase() {
        let hex = "00112233445566778899aabbccddeeffFFEEDDCCBBAA99887766554433221100";
        let (k, f) = parse_key(format!("  {hex}\n").as_bytes()).unwrap();
        assert_eq!(f, KeyFormat::Hex);
        let mut want = [0u8; 32];
        for i in 0..16 {
            want[i] = (i as u8) * 0x11;
            want[31 - i] = (i as u8) * 0x11;
        }
        assert_eq!(k, SigningKey::new(want).unwrap());
        let mut raw = [0u8; 32];
        raw[0] = 0x80;
        raw[31] = 0x01;
        assert_eq!(
            parse_key(&raw).unwrap(),
            (SigningKey::new(raw).unwrap(), KeyFormat::Raw)
        );
        // SHA-256("abc") is the FIPS 180-2 test vector.
        let (k, f) = parse_key(b"abc\n").unwrap();
        assert_eq!(f, KeyFormat::Passphrase);
        let abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
        assert_eq!(k, parse_key(abc.as_bytes()).unwrap().0);
        // 32 printable bytes are a passphrase, not a raw key.
        let text = b"a passphrase of thirty-two bytes";
        assert_eq!(text.len(), 32);
        assert_eq!(parse_key(text).unwrap().1, KeyFormat::Passphrase);
    }

    #[test]
    fn malformed_keys_are_refused_with_the_reason() {
        assert_eq!(parse_key(b"").unwrap_err(), KeyError::Empty);
        assert_eq!(parse_key(b" \n\n").unwrap_err(), KeyError::Empty);
        assert_eq!(parse_key(&[0u8; 32]).unwrap_err(), KeyError::AllZero);
        assert_eq!(
            parse_key(&"0".repeat(64).into_bytes()).unwrap_err(),
            KeyError::AllZero
        );
        assert_eq!(
            parse_key(&[0x80u8; 31]).unwrap_err(),
            KeyError::BadRawLength(31)
        );
        assert_eq!(
            parse_key(&"ab".repeat(31).into_bytes()).unwrap_err(),
            KeyError::BadHexLength(62)
        );
        assert_eq!(
            parse_key(b"line one\nline two\n").unwrap_err(),
            KeyError::MultiLine
        );
    }

    #[test]
    fn a_key_file_error_names_the_file_and_a_key_never_prints() {
        let dir = std::env::temp_dir().join(format!("signing-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let missing = dir.join("missing.key");
        let e = load_key_file(&missing).unwrap_err().to_string();
        assert!(
            e.contains("missing.key") && e.contains("cannot read"),
            "{e}"
        );
        let bad = dir.join("bad.key");
        std::fs::write(&bad, "ab".repeat(20)).unwrap();
        let e = load_key_file(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.key") && e.contains("40 hex digits"), "{e}");
        assert!(!e.contains("abab"), "{e}");
        let good = dir.join("good.key");
        std::fs::write(&good, "correct horse battery staple\n").unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            std::fs::set_permissions(&good, std::fs::Permissions::from_mode(0o644)).unwrap();
            assert!(load_key_file(&good).unwrap().world_readable);
            std::fs::set_permissions(&good, std::fs::Permissions::from_mode(0o600)).unwrap();
        }
        let loaded = load_key_file(&good).unwrap();
        assert!(!loaded.world_readable);
        assert_eq!(loaded.format, KeyFormat::Passphrase);
        let shown = format!("{loaded:?}");
        assert!(!shown.contains("horse"), "{shown}");
        assert!(!shown.contains(&format!("{:?}", loaded.key.0)), "{shown}");
        assert_eq!(format!("{:?}", loaded.key), "SigningKey(<secret>)");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
