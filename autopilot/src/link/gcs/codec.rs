//! MAVLink framing for the ground-station links: one encoder (sequence numbers, our
//! system and component id), a datagram decoder that accepts MAVLink 1 and 2 and keeps the
//! frames the typed parser refuses (commands and mission items with ids the dialect does not
//! know: they still need an answer), and the hand-built COMMAND_ACK for such a command.

use std::sync::Mutex;

use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_INT_DATA, COMMAND_LONG_DATA, MISSION_ITEM_INT_DATA, MavMessage,
    MavMissionResult, MavResult,
};
use mavlink::{MavHeader, MessageData as _};

use crate::flight::stack::FlightStack;
use crate::mission::{
    UnparsedItem, UnparsedTransfer, decode_unparsed_item, decode_unparsed_transfer,
};

/// The vehicle's MAVLink system id of instance 0 (PX4: 1 + instance).
pub const SYSTEM_ID: u8 = 1;
/// The autopilot's component id (`MAV_COMP_ID_AUTOPILOT1`).
pub const COMPONENT_ID: u8 = 1;

/// The encoder of the autopilot's frames: `FrameEncoder::new(system_id, COMPONENT_ID)`.
pub type Encoder = mav_frame::FrameEncoder;

/// One frame of a datagram.
// Short-lived: each is handled as soon as it is decoded.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum Inbound {
    /// A message of the common dialect.
    Message(MavHeader, MavMessage),
    /// A COMMAND_LONG whose command id the dialect does not know (the typed parse refuses
    /// it); it still gets an answer, `MAV_RESULT_UNSUPPORTED`, or MAVSDK would time out.
    UnknownCommand {
        /// Sender's system id.
        system_id: u8,
        /// Sender's component id.
        component_id: u8,
        /// The command id.
        command: u16,
        /// Addressed system (0 = all).
        target_system: u8,
    },
    /// A MISSION_ITEM or MISSION_ITEM_INT with a command id or frame the dialect does not know.
    UnknownMissionItem(MavHeader, UnparsedItem),
    /// A mission transfer message (COUNT, REQUEST_LIST, CLEAR_ALL, REQUEST(_INT)) with a
    /// mission_type the dialect does not know.
    UnknownMissionType(MavHeader, UnparsedTransfer),
}

/// MAVLink id of COMMAND_LONG.
const COMMAND_LONG_ID: u32 = COMMAND_LONG_DATA::ID;
/// MAVLink id of COMMAND_INT.
const COMMAND_INT_ID: u32 = COMMAND_INT_DATA::ID;
/// MAVLink ids of MISSION_ITEM and MISSION_ITEM_INT.
// MISSION_ITEM is deprecated, but real clients still send it.
#[allow(deprecated)]
const MISSION_ITEM_IDS: [u32; 2] = [
    mavlink::dialects::common::MISSION_ITEM_DATA::ID,
    MISSION_ITEM_INT_DATA::ID,
];
/// MAVLink id of MISSION_ACK.
const MISSION_ACK_ID: u32 = mavlink::dialects::common::MISSION_ACK_DATA::ID;
/// MAVLink id of COMMAND_ACK.
const COMMAND_ACK_ID: u32 = COMMAND_ACK_DATA::ID;

/// Decode every frame of one datagram (v1 and v2), skipping garbage and frames with a bad
/// CRC.
pub fn decode_datagram(bytes: &[u8]) -> Vec<Inbound> {
    decode_datagram_with(bytes, |_| true)
}

/// [`decode_datagram`], keeping only the CRC-valid frames that `accept` takes (the signature
/// check of a signed link, `signing::Signing::decode`).
pub fn decode_datagram_with(
    bytes: &[u8],
    mut accept: impl FnMut(&mavlink::MAVLinkMessageRaw) -> bool,
) -> Vec<Inbound> {
    use mavlink::Message as _;
    let mut out = Vec::new();
    // A read-ahead buffer of the datagram's size (raised to one maximum frame): the
    // default capacity (16 KiB, zeroed) cost more than decoding a small datagram.
    let mut reader = mavlink::MavlinkReader::with_capacity(bytes.len(), bytes);
    // Bounded: each successful read consumes at least one frame's bytes.
    for _ in 0..64 {
        let raw = match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => raw,
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => continue,
        };
        if !accept(&raw) {
            continue;
        }
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
            Ok(m) => out.push(Inbound::Message(header, m)),
            Err(_) if matches!(raw.message_id(), COMMAND_LONG_ID | COMMAND_INT_ID) => {
                // MAVLink 2 drops trailing zero bytes: pad back to the full payload. The
                // command id sits at bytes 28..30 in both; the target system at 30.
                let mut p = [0u8; 35];
                let n = raw.payload().len().min(35);
                p[..n].copy_from_slice(&raw.payload()[..n]);
                out.push(Inbound::UnknownCommand {
                    system_id: header.system_id as u8,
                    component_id: header.component_id,
                    command: u16::from_le_bytes([p[28], p[29]]),
                    target_system: p[30],
                });
            }
            Err(_) if MISSION_ITEM_IDS.contains(&raw.message_id()) => {
                if let Some(item) = decode_unparsed_item(raw.message_id(), raw.payload()) {
                    out.push(Inbound::UnknownMissionItem(header, item));
                }
            }
            Err(_) => {
                if let Some(t) = decode_unparsed_transfer(raw.message_id(), raw.payload()) {
                    out.push(Inbound::UnknownMissionType(header, t));
                }
            }
        }
    }
    out
}

/// A MISSION_ACK frame with a raw `mission_type` (built by hand: the typed MISSION_ACK
/// cannot carry a value that names no MAV_MISSION_TYPE), from `system_id` / component 1.
pub fn mission_ack_frame(
    system_id: u8,
    sequence: u8,
    result: MavMissionResult,
    mission_type: u8,
    target: (u8, u8),
) -> Vec<u8> {
    // MISSION_ACK payload: target_system, target_component, type, then the extensions
    // mission_type u8 and opaque_id u32.
    let payload = vec![target.0, target.1, result as u8, mission_type, 0, 0, 0, 0];
    v2_frame(system_id, sequence, MISSION_ACK_ID, payload)
}

/// A COMMAND_ACK frame for a command id the dialect has no name for (built by hand: the
/// typed COMMAND_ACK cannot carry it), from system 1 / component 1.
pub fn unsupported_ack_frame(
    system_id: u8,
    sequence: u8,
    command: u16,
    target: (u8, u8),
) -> Vec<u8> {
    // COMMAND_ACK payload: command u16, result u8, then the extensions progress u8,
    // result_param2 i32, target_system u8, target_component u8.
    let mut payload = vec![0u8; 10];
    payload[..2].copy_from_slice(&command.to_le_bytes());
    payload[2] = MavResult::MAV_RESULT_UNSUPPORTED as u8;
    payload[8] = target.0;
    payload[9] = target.1;
    v2_frame(system_id, sequence, COMMAND_ACK_ID, payload)
}

/// An unsigned MAVLink 2 frame of message `id` (below 256) with `payload` in wire order, from
/// `system_id` / component 1: trailing zeros trimmed as MAVLink 2 senders do, the CRC with the
/// dialect's CRC_EXTRA.
fn v2_frame(system_id: u8, sequence: u8, id: u32, mut payload: Vec<u8>) -> Vec<u8> {
    use mavlink::Message as _;
    while payload.len() > 1 && payload.last() == Some(&0) {
        payload.pop();
    }
    let mut frame = vec![
        0xFD,
        payload.len() as u8,
        0,
        0,
        sequence,
        system_id,
        COMPONENT_ID,
        id as u8,
        0,
        0,
    ];
    frame.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(id));
    frame.extend_from_slice(&crc.to_le_bytes());
    frame
}

/// Lock the stack; a poisoned lock (a panic elsewhere) still gives the data.
pub fn lock(stack: &Mutex<FlightStack>) -> std::sync::MutexGuard<'_, FlightStack> {
    stack.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[allow(deprecated)]
    fn ping(seq: u32) -> MavMessage {
        MavMessage::PING(mavlink::dialects::common::PING_DATA {
            time_usec: 0,
            seq,
            target_system: 0,
            target_component: 0,
        })
    }

    #[test]
    fn datagrams_with_two_frames_and_garbage_decode_both_frames() {
        let mut e = Encoder::new(SYSTEM_ID, COMPONENT_ID);
        let mut bytes = vec![0x00, 0x11];
        bytes.extend(e.encode(&ping(1)));
        bytes.extend([0xFD, 0x01]);
        bytes.extend(e.encode(&ping(2)));
        let got = decode_datagram(&bytes);
        assert_eq!(got.len(), 2);
        let Inbound::Message(h, _) = &got[1] else {
            panic!("{got:?}")
        };
        assert_eq!(h.sequence, 1);
    }

    /// A COMMAND_LONG frame from 255/190 with a raw command id.
    fn command_long_frame(command: u16) -> Vec<u8> {
        use mavlink::Message as _;
        let mut payload = vec![0u8; 33];
        payload[28..30].copy_from_slice(&command.to_le_bytes());
        payload[30] = 1;
        payload[31] = 1;
        let mut frame = vec![0xFD, 33, 0, 0, 7, 255, 190, COMMAND_LONG_ID as u8, 0, 0];
        frame.extend_from_slice(&payload);
        let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(COMMAND_LONG_ID));
        frame.extend_from_slice(&crc.to_le_bytes());
        frame
    }

    #[test]
    fn an_unknown_command_id_is_decoded_raw_and_answered_unsupported() {
        let got = decode_datagram(&command_long_frame(42424));
        assert_eq!(
            got,
            vec![Inbound::UnknownCommand {
                system_id: 255,
                component_id: 190,
                command: 42424,
                target_system: 1,
            }]
        );
        let ack = unsupported_ack_frame(1, 3, 42424, (255, 190));
        let mut reader = mavlink::MavlinkReader::new(&ack[..]);
        let raw = reader.read_any_raw_message::<MavMessage>().unwrap();
        assert_eq!(raw.message_id(), COMMAND_ACK_ID);
        assert_eq!(raw.system_id(), 1);
        let p = raw.payload();
        assert_eq!(u16::from_le_bytes([p[0], p[1]]), 42424);
        assert_eq!(p[2], MavResult::MAV_RESULT_UNSUPPORTED as u8);
        assert_eq!((p[8], p[9]), (255, 190));
        // A known command still parses as a message.
        let known = decode_datagram(&command_long_frame(21));
        assert!(matches!(
            &known[..],
            [Inbound::Message(_, MavMessage::COMMAND_LONG(c))]
                if c.command == mavlink::dialects::common::MavCmd::MAV_CMD_NAV_LAND
        ));
    }
}
