//! The one MAVLink 2 frame encoder of the workspace: a sender's system and component id and
//! a running sequence number that wraps at 255. The autopilot, the simulator and the SITL
//! harness all write their frames with it, so a header is built in one place only.

use mavlink::{MavHeader, Message};

/// Writes MAVLink 2 frames from one system / component with a wrapping sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameEncoder {
    /// Sender's MAVLink system id.
    pub system_id: u8,
    /// Sender's MAVLink component id.
    pub component_id: u8,
    /// Sequence number of the next frame.
    pub sequence: u8,
}

impl FrameEncoder {
    /// An encoder for frames from `system_id` / `component_id`, starting at sequence 0.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
        }
    }

    /// Take the next sequence number (for a frame built by hand) and advance it.
    pub fn next_sequence(&mut self) -> u8 {
        let s = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        s
    }

    /// The header of the next frame (its sequence number is taken).
    pub fn next_header(&mut self) -> MavHeader {
        MavHeader {
            system_id: self.system_id.into(),
            component_id: self.component_id,
            sequence: self.next_sequence(),
        }
    }

    /// Append one MAVLink 2 frame carrying `msg` to `out`.
    pub fn encode_into<M: Message>(&mut self, msg: &M, out: &mut Vec<u8>) {
        let header = self.next_header();
        // Writing into a Vec cannot fail.
        let _ = mavlink::write_v2_msg(out, header, msg);
    }

    /// Append one frame for each of `msgs` to `out`, in order.
    pub fn encode_all_into<M: Message>(&mut self, msgs: &[M], out: &mut Vec<u8>) {
        for m in msgs {
            self.encode_into(m, out);
        }
    }

    /// One MAVLink 2 frame carrying `msg`, in a buffer of its own.
    pub fn encode<M: Message>(&mut self, msg: &M) -> Vec<u8> {
        let mut buf = Vec::with_capacity(64);
        self.encode_into(msg, &mut buf);
        buf
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MavMessage};

    fn heartbeat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    #[test]
    fn frames_match_the_library_writer_byte_for_byte() {
        let mut enc = FrameEncoder {
            system_id: 255,
            component_id: 190,
            sequence: 7,
        };
        let ours = enc.encode(&heartbeat());
        let mut theirs = Vec::new();
        let header = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 7,
        };
        mavlink::write_versioned_msg(
            &mut theirs,
            mavlink::MavlinkVersion::V2,
            header,
            &heartbeat(),
        )
        .unwrap();
        assert_eq!(ours, theirs);
        assert_eq!(enc.sequence, 8);
    }

    #[test]
    fn the_sequence_wraps_from_255_to_0() {
        let mut enc = FrameEncoder {
            system_id: 1,
            component_id: 1,
            sequence: 254,
        };
        let mut buf = Vec::new();
        enc.encode_all_into(&[heartbeat(), heartbeat(), heartbeat()], &mut buf);
        assert_eq!(enc.sequence, 1);
        let mut reader = mavlink::MavlinkReader::new(buf.as_slice());
        let seqs: Vec<u8> = (0..3)
            .map(|_| reader.read_any_message::<MavMessage>().unwrap().0.sequence)
            .collect();
        assert_eq!(seqs, [254, 255, 0]);
    }
}
