//! The ground-station link (first cut): UDP with PX4's port convention. The autopilot binds
//! 127.0.0.1:(18570 + instance) and speaks first, to 127.0.0.1:14550 (the GCS default), and
//! also answers whoever last sent to it. It sends HEARTBEAT at 1 Hz of wall time (clients
//! time out on wall time) and at once when the mode or arming changes, ATTITUDE and
//! LOCAL_POSITION_NED at rates of simulated time, and handles COMMAND_LONG arm/disarm (400),
//! NAV_TAKEOFF (22) and NAV_LAND (21) with COMMAND_ACK; any other command gets
//! `MAV_RESULT_UNSUPPORTED`. The full service set comes with the ground-station issue.
//!
//! Identity: system 1, component 1, `MAV_TYPE_QUADROTOR`, `MAV_AUTOPILOT_PX4`, PX4
//! `custom_mode` (`spec/mavlink.md` §1.2), so MAVSDK, pymavlink and MAVProxy decode it alike.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use mavlink::dialects::common::{
    ATTITUDE_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType,
};
use mavlink::{MavHeader, MavlinkVersion};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;

use crate::flight::commander::{Command, Phase, Refusal};
use crate::flight::stack::{FlightStack, Status};

/// The vehicle's MAVLink system id.
pub const SYSTEM_ID: u8 = 1;
/// The autopilot's component id (`MAV_COMP_ID_AUTOPILOT1`).
pub const COMPONENT_ID: u8 = 1;
/// `param2` of COMPONENT_ARM_DISARM that forces a disarm in flight.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// Settings of the GCS link.
#[derive(Debug, Clone)]
pub struct GcsOptions {
    /// Local address to bind (PX4: 127.0.0.1:18570 + instance).
    pub bind: SocketAddr,
    /// Where to send unprompted (PX4: 127.0.0.1:14550).
    pub remote: SocketAddr,
    /// ATTITUDE rate in simulated time, Hz.
    pub attitude_rate_hz: f64,
    /// LOCAL_POSITION_NED rate in simulated time, Hz.
    pub position_rate_hz: f64,
}

/// PX4's `custom_mode` for a commander phase (main mode AUTO = 4, sub modes: 2 takeoff,
/// 3 loiter/hold, 6 land).
pub fn px4_custom_mode(phase: Phase) -> u32 {
    let sub: u32 = match phase {
        Phase::Takeoff => 2,
        Phase::Landing | Phase::Landed => 6,
        Phase::Disarmed | Phase::Idle | Phase::Hold => 3,
    };
    (4 << 16) | (sub << 24)
}

/// The HEARTBEAT for a phase.
pub fn heartbeat(phase: Phase) -> MavMessage {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if phase.is_armed() {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: px4_custom_mode(phase),
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode,
        system_status: if phase.is_flying() {
            MavState::MAV_STATE_ACTIVE
        } else {
            MavState::MAV_STATE_STANDBY
        },
        mavlink_version: 3,
    })
}

/// The stack's answer to a COMMAND_LONG, as a MAVLink result.
pub fn handle_command(stack: &mut FlightStack, cmd: &COMMAND_LONG_DATA) -> MavResult {
    let command = match cmd.command {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            if cmd.param1 == 1.0 {
                Command::Arm
            } else if cmd.param1 == 0.0 {
                Command::Disarm {
                    force: cmd.param2 == FORCE_DISARM_MAGIC,
                }
            } else {
                return MavResult::MAV_RESULT_DENIED;
            }
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => Command::Takeoff {
            // param7: altitude above the take-off point, m; NaN (MAVSDK) = the default.
            altitude_m: cmd.param7.is_finite().then_some(f64::from(cmd.param7)),
        },
        MavCmd::MAV_CMD_NAV_LAND => Command::Land,
        _ => return MavResult::MAV_RESULT_UNSUPPORTED,
    };
    match stack.command(command) {
        Ok(()) | Err(Refusal::AlreadyThere) => MavResult::MAV_RESULT_ACCEPTED,
        Err(Refusal::BadParameter) => MavResult::MAV_RESULT_DENIED,
        Err(Refusal::EstimateInvalid) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        Err(Refusal::NotArmed | Refusal::NotLanded | Refusal::NotFlying) => {
            MavResult::MAV_RESULT_DENIED
        }
    }
}

fn time_boot_ms(status: &Status) -> u32 {
    (status.time_us / 1000).min(u64::from(u32::MAX)) as u32
}

/// ATTITUDE from the estimate.
pub fn attitude(status: &Status) -> MavMessage {
    let s = status.estimate.state;
    let [roll, pitch, yaw] = s.euler_rad.map(|v| v as f32);
    let [rs, ps, ys] = s.euler_rate_rad_s.map(|v| v as f32);
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: time_boot_ms(status),
        roll,
        pitch,
        yaw,
        rollspeed: rs,
        pitchspeed: ps,
        yawspeed: ys,
    })
}

/// LOCAL_POSITION_NED from the estimate.
pub fn local_position(status: &Status) -> MavMessage {
    let s = status.estimate.state;
    let [x, y, z] = s.pos_ned_m.map(|v| v as f32);
    let [vx, vy, vz] = s.vel_ned_m_s.map(|v| v as f32);
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: time_boot_ms(status),
        x,
        y,
        z,
        vx,
        vy,
        vz,
    })
}

/// Encodes messages from system 1 / component 1 with a running sequence number.
#[derive(Debug, Default)]
pub struct Encoder {
    sequence: u8,
}

impl Encoder {
    /// Take the next sequence number (for a frame built by hand).
    pub fn next_sequence(&mut self) -> u8 {
        let s = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        s
    }

    /// One MAVLink 2 frame.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let mut buf = Vec::with_capacity(64);
        self.encode_into(msg, &mut buf);
        buf
    }

    /// Append one MAVLink 2 frame to `out`.
    pub fn encode_into(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        let header = MavHeader {
            system_id: SYSTEM_ID.into(),
            component_id: COMPONENT_ID,
            sequence: self.next_sequence(),
        };
        // Writing to a Vec cannot fail.
        let _ = mavlink::write_versioned_msg(out, MavlinkVersion::V2, header, msg);
    }
}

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
    },
}

/// MAVLink id of COMMAND_LONG.
const COMMAND_LONG_ID: u32 = 76;
/// MAVLink id of COMMAND_ACK.
const COMMAND_ACK_ID: u32 = 77;

/// Decode every frame of one datagram (v1 and v2), skipping garbage and frames with a bad
/// CRC.
pub fn decode_datagram(bytes: &[u8]) -> Vec<Inbound> {
    use mavlink::Message as _;
    let mut out = Vec::new();
    let mut reader = mavlink::MavlinkReader::new(bytes);
    // Bounded: each successful read consumes at least one frame's bytes.
    for _ in 0..64 {
        let raw = match reader.read_any_raw_message::<MavMessage>() {
            Ok(raw) => raw,
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => continue,
        };
        let header = MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        };
        match MavMessage::parse(raw.version(), raw.message_id(), raw.payload()) {
            Ok(m) => out.push(Inbound::Message(header, m)),
            Err(_) if raw.message_id() == COMMAND_LONG_ID => {
                // MAVLink 2 drops trailing zero bytes: pad back to the 33-byte payload.
                let mut p = [0u8; 33];
                let n = raw.payload().len().min(33);
                p[..n].copy_from_slice(&raw.payload()[..n]);
                out.push(Inbound::UnknownCommand {
                    system_id: header.system_id as u8,
                    component_id: header.component_id,
                    command: u16::from_le_bytes([p[28], p[29]]),
                });
            }
            Err(_) => {}
        }
    }
    out
}

/// A COMMAND_ACK frame for a command id the dialect has no name for (built by hand: the
/// typed COMMAND_ACK cannot carry it), from system 1 / component 1.
pub fn unsupported_ack_frame(sequence: u8, command: u16, target: (u8, u8)) -> Vec<u8> {
    use mavlink::Message as _;
    // COMMAND_ACK payload: command u16, result u8, then the extensions progress u8,
    // result_param2 i32, target_system u8, target_component u8.
    let mut payload = vec![0u8; 10];
    payload[..2].copy_from_slice(&command.to_le_bytes());
    payload[2] = MavResult::MAV_RESULT_UNSUPPORTED as u8;
    payload[8] = target.0;
    payload[9] = target.1;
    while payload.len() > 1 && payload.last() == Some(&0) {
        payload.pop();
    }
    let mut frame = vec![
        0xFD,
        payload.len() as u8,
        0,
        0,
        sequence,
        SYSTEM_ID,
        COMPONENT_ID,
        COMMAND_ACK_ID as u8,
        0,
        0,
    ];
    frame.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(COMMAND_ACK_ID));
    frame.extend_from_slice(&crc.to_le_bytes());
    frame
}

/// Run the GCS link until `shutdown`. `telemetry` carries status snapshots from the
/// lockstep loop at the stream rate in simulated time.
pub async fn run(
    options: GcsOptions,
    stack: Arc<Mutex<FlightStack>>,
    mut telemetry: mpsc::Receiver<Status>,
    shutdown: CancellationToken,
) -> anyhow::Result<()> {
    let socket = UdpSocket::bind(options.bind).await?;
    tracing::info!(bind = %options.bind, remote = %options.remote, "GCS link up");
    let mut encoder = Encoder::default();
    let mut last_peer: Option<SocketAddr> = None;
    let mut heartbeat_tick = tokio::time::interval(Duration::from_secs(1));
    let mut next_attitude_us = 0u64;
    let mut next_position_us = 0u64;
    let mut last_phase: Option<Phase> = None;
    let period_us = |hz: f64| (1e6 / hz.max(0.1)) as u64;
    let mut buf = vec![0u8; 2048];

    let send_all = |socket: &UdpSocket, bytes: &[u8], peer: Option<SocketAddr>| {
        let _ = socket.try_send_to(bytes, options.remote);
        if let Some(p) = peer.filter(|p| *p != options.remote) {
            let _ = socket.try_send_to(bytes, p);
        }
    };

    loop {
        tokio::select! {
            _ = shutdown.cancelled() => return Ok(()),
            _ = heartbeat_tick.tick() => {
                let phase = lock(&stack).phase();
                let bytes = encoder.encode(&heartbeat(phase));
                send_all(&socket, &bytes, last_peer);
            }
            snapshot = telemetry.recv() => {
                let Some(status) = snapshot else {
                    // The lockstep loop has ended; keep answering until shutdown.
                    shutdown.cancelled().await;
                    return Ok(());
                };
                // A mode or arming change is announced at once, not at the next tick.
                if last_phase != Some(status.phase) {
                    last_phase = Some(status.phase);
                    let bytes = encoder.encode(&heartbeat(status.phase));
                    send_all(&socket, &bytes, last_peer);
                }
                if status.time_us >= next_attitude_us {
                    next_attitude_us = status.time_us + period_us(options.attitude_rate_hz);
                    let bytes = encoder.encode(&attitude(&status));
                    send_all(&socket, &bytes, last_peer);
                }
                if status.time_us >= next_position_us {
                    next_position_us = status.time_us + period_us(options.position_rate_hz);
                    let bytes = encoder.encode(&local_position(&status));
                    send_all(&socket, &bytes, last_peer);
                }
            }
            received = socket.recv_from(&mut buf) => {
                let Ok((n, peer)) = received else { continue };
                last_peer = Some(peer);
                for inbound in decode_datagram(&buf[..n]) {
                    let (header, msg) = match inbound {
                        Inbound::Message(h, m) => (h, m),
                        Inbound::UnknownCommand { system_id, component_id, command } => {
                            tracing::info!(command, "unknown command: UNSUPPORTED");
                            let bytes = unsupported_ack_frame(
                                encoder.next_sequence(),
                                command,
                                (system_id, component_id),
                            );
                            let _ = socket.try_send_to(&bytes, peer);
                            continue;
                        }
                    };
                    if let MavMessage::COMMAND_LONG(cmd) = msg {
                        if cmd.target_system != 0 && cmd.target_system != SYSTEM_ID {
                            continue;
                        }
                        let result = handle_command(&mut lock(&stack), &cmd);
                        tracing::info!(command = ?cmd.command, ?result, "command");
                        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                            command: cmd.command,
                            result,
                            progress: 0,
                            result_param2: 0,
                            target_system: header.system_id as u8,
                            target_component: header.component_id,
                        });
                        let bytes = encoder.encode(&ack);
                        let _ = socket.try_send_to(&bytes, peer);
                    }
                }
            }
        }
    }
}

/// Lock the stack; a poisoned lock (a panic elsewhere) still gives the data.
pub fn lock(stack: &Mutex<FlightStack>) -> std::sync::MutexGuard<'_, FlightStack> {
    stack.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_follow_the_px4_encoding() {
        assert_eq!(px4_custom_mode(Phase::Takeoff), 0x0204_0000);
        assert_eq!(px4_custom_mode(Phase::Hold), 0x0304_0000);
        assert_eq!(px4_custom_mode(Phase::Landing), 0x0604_0000);
    }

    #[test]
    fn heartbeat_says_armed_only_when_armed() {
        let MavMessage::HEARTBEAT(h) = heartbeat(Phase::Hold) else {
            panic!()
        };
        assert!(
            h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
        let MavMessage::HEARTBEAT(h) = heartbeat(Phase::Disarmed) else {
            panic!()
        };
        assert!(
            !h.base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
    }

    #[test]
    fn datagrams_with_two_frames_and_garbage_decode_both_frames() {
        let mut e = Encoder::default();
        let mut bytes = vec![0x00, 0x11];
        bytes.extend(e.encode(&heartbeat(Phase::Idle)));
        bytes.extend([0xFD, 0x01]);
        bytes.extend(e.encode(&heartbeat(Phase::Hold)));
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
        let mut frame = vec![0xFD, 33, 0, 0, 7, 255, 190, 76, 0, 0];
        frame.extend_from_slice(&payload);
        let crc = mavlink::calculate_crc(&frame[1..], MavMessage::extra_crc(76));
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
                command: 42424
            }]
        );
        let ack = unsupported_ack_frame(3, 42424, (255, 190));
        let mut reader = mavlink::MavlinkReader::new(&ack[..]);
        let raw = reader.read_any_raw_message::<MavMessage>().unwrap();
        assert_eq!(raw.message_id(), 77);
        assert_eq!(raw.system_id(), 1);
        let p = raw.payload();
        assert_eq!(u16::from_le_bytes([p[0], p[1]]), 42424);
        assert_eq!(p[2], MavResult::MAV_RESULT_UNSUPPORTED as u8);
        assert_eq!((p[8], p[9]), (255, 190));
        // A known command still parses as a message.
        let known = decode_datagram(&command_long_frame(21));
        assert!(matches!(
            &known[..],
            [Inbound::Message(_, MavMessage::COMMAND_LONG(c))] if c.command == MavCmd::MAV_CMD_NAV_LAND
        ));
    }
}
