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
    /// One MAVLink 2 frame.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let header = MavHeader {
            system_id: SYSTEM_ID.into(),
            component_id: COMPONENT_ID,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut buf = Vec::with_capacity(64);
        // Writing to a Vec cannot fail.
        let _ = mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, msg);
        buf
    }
}

/// Decode every frame of one datagram (v1 and v2), skipping garbage.
pub fn decode_datagram(bytes: &[u8]) -> Vec<(MavHeader, MavMessage)> {
    let mut out = Vec::new();
    let mut reader = mavlink::MavlinkReader::new(bytes);
    // Bounded: each successful read consumes at least one frame's bytes.
    for _ in 0..64 {
        match reader.read_any_message::<MavMessage>() {
            Ok(m) => out.push(m),
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => continue,
        }
    }
    out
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
                for (header, msg) in decode_datagram(&buf[..n]) {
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
        assert_eq!(got[1].0.sequence, 1);
    }
}
