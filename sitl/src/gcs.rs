//! A small ground station in Rust for `sitl fly` and the end-to-end tests: it talks to the
//! autopilot over UDP MAVLink as pymavlink would, sends COMMAND_LONG with retries, and
//! waits on telemetry in *simulated* time (the `time_boot_ms` of LOCAL_POSITION_NED), with a
//! wall-clock cap as a safety net so that nothing waits forever.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use autopilot::link::gcs::{Inbound, decode_datagram};
use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};
pub use mavlink::dialects::common::{MavCmd, MavResult};
use mavlink::{MavHeader, MavlinkVersion};

/// The GCS's system id (QGroundControl and MAVProxy use 255; MAVSDK 245).
pub const GCS_SYSTEM_ID: u8 = 255;
/// The GCS's component id (`MAV_COMP_ID_MISSIONPLANNER`).
pub const GCS_COMPONENT_ID: u8 = 190;

/// Why a GCS operation failed.
#[derive(Debug, thiserror::Error)]
pub enum GcsError {
    /// Socket trouble.
    #[error("GCS socket: {0}")]
    Io(#[from] std::io::Error),
    /// No COMMAND_ACK after every retry.
    #[error("no COMMAND_ACK for {command:?} after {tries} tries")]
    NoAck {
        /// The command.
        command: MavCmd,
        /// How many times it was sent.
        tries: u32,
    },
    /// The autopilot refused the command.
    #[error("{command:?} refused: {result:?}")]
    Refused {
        /// The command.
        command: MavCmd,
        /// What the autopilot answered.
        result: MavResult,
    },
    /// A wait ran out of wall-clock time.
    #[error("timed out after {wall_s:.1} s of wall time waiting for {what}")]
    Timeout {
        /// What was awaited.
        what: String,
        /// The wall-clock cap, s.
        wall_s: f64,
    },
}

/// The latest telemetry seen.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Telemetry {
    /// Armed flag of the last HEARTBEAT.
    pub armed: Option<bool>,
    /// custom_mode of the last HEARTBEAT (PX4 encoding).
    pub custom_mode: Option<u32>,
    /// Simulated time of the last LOCAL_POSITION_NED, ms.
    pub time_boot_ms: Option<u32>,
    /// Last LOCAL_POSITION_NED position, NED, m.
    pub pos_ned_m: Option<[f32; 3]>,
    /// Last ATTITUDE [roll, pitch, yaw], rad.
    pub attitude_rad: Option<[f32; 3]>,
    /// HEARTBEATs seen.
    pub heartbeats: u64,
}

/// A UDP ground station bound to 127.0.0.1.
pub struct Gcs {
    socket: UdpSocket,
    vehicle: SocketAddr,
    sequence: u8,
    telemetry: Telemetry,
}

impl Gcs {
    /// Bind 127.0.0.1:`local_port` (0 = any free port) and talk to `vehicle`.
    pub fn bind(local_port: u16, vehicle: SocketAddr) -> Result<Self, GcsError> {
        let socket = UdpSocket::bind(("127.0.0.1", local_port))?;
        socket.set_read_timeout(Some(Duration::from_millis(50)))?;
        Ok(Self {
            socket,
            vehicle,
            sequence: 0,
            telemetry: Telemetry::default(),
        })
    }

    /// The local address (give its port to the autopilot as `--gcs-remote`).
    pub fn local_addr(&self) -> Result<SocketAddr, GcsError> {
        Ok(self.socket.local_addr()?)
    }

    /// The latest telemetry.
    pub fn telemetry(&self) -> Telemetry {
        self.telemetry
    }

    fn send(&mut self, msg: &MavMessage) -> Result<(), GcsError> {
        let header = MavHeader {
            system_id: GCS_SYSTEM_ID.into(),
            component_id: GCS_COMPONENT_ID,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let mut buf = Vec::with_capacity(64);
        let _ = mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, msg);
        self.socket.send_to(&buf, self.vehicle)?;
        Ok(())
    }

    /// Send a GCS HEARTBEAT (so the autopilot knows where to answer).
    pub fn heartbeat(&mut self) -> Result<(), GcsError> {
        self.send(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_GCS,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_ACTIVE,
            mavlink_version: 3,
        }))
    }

    /// Read what has arrived (for at most `wait`); returns the messages and updates the
    /// telemetry.
    pub fn poll(&mut self, wait: Duration) -> Result<Vec<MavMessage>, GcsError> {
        let mut out = Vec::new();
        let deadline = Instant::now() + wait;
        let mut buf = [0u8; 2048];
        // Bounded by the deadline; each recv waits at most the 50 ms read timeout.
        loop {
            match self.socket.recv_from(&mut buf) {
                Ok((n, _)) => {
                    for inbound in decode_datagram(&buf[..n]) {
                        if let Inbound::Message(_, m) = inbound {
                            self.observe(&m);
                            out.push(m);
                        }
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                Err(e) => return Err(e.into()),
            }
            if Instant::now() >= deadline {
                return Ok(out);
            }
        }
    }

    fn observe(&mut self, m: &MavMessage) {
        let t = &mut self.telemetry;
        match m {
            MavMessage::HEARTBEAT(h) => {
                t.armed = Some(
                    h.base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                );
                t.custom_mode = Some(h.custom_mode);
                t.heartbeats += 1;
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                t.time_boot_ms = Some(p.time_boot_ms);
                t.pos_ned_m = Some([p.x, p.y, p.z]);
            }
            MavMessage::ATTITUDE(a) => t.attitude_rad = Some([a.roll, a.pitch, a.yaw]),
            _ => {}
        }
    }

    /// Send COMMAND_LONG and wait for its ACK: 5 tries, 0.5 s apart (MAVSDK's pattern).
    pub fn command(&mut self, command: MavCmd, params: [f32; 7]) -> Result<MavResult, GcsError> {
        let tries = 5;
        for confirmation in 0..tries {
            self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command,
                target_system: 1,
                target_component: 1,
                confirmation: confirmation as u8,
            }))?;
            let deadline = Instant::now() + Duration::from_millis(500);
            while Instant::now() < deadline {
                for m in self.poll(Duration::from_millis(20))? {
                    if let MavMessage::COMMAND_ACK(a) = m
                        && a.command == command
                    {
                        return Ok(a.result);
                    }
                }
            }
        }
        Err(GcsError::NoAck { command, tries })
    }

    /// Like [`Gcs::command`], but a result other than ACCEPTED is an error.
    pub fn command_accepted(&mut self, command: MavCmd, params: [f32; 7]) -> Result<(), GcsError> {
        match self.command(command, params)? {
            MavResult::MAV_RESULT_ACCEPTED => Ok(()),
            result => Err(GcsError::Refused { command, result }),
        }
    }

    /// Poll until `done(telemetry)` holds, for at most `wall_cap` of wall time.
    pub fn wait_until(
        &mut self,
        what: &str,
        wall_cap: Duration,
        mut done: impl FnMut(&Telemetry) -> bool,
    ) -> Result<Telemetry, GcsError> {
        let deadline = Instant::now() + wall_cap;
        loop {
            if done(&self.telemetry) {
                return Ok(self.telemetry);
            }
            if Instant::now() >= deadline {
                return Err(GcsError::Timeout {
                    what: what.to_string(),
                    wall_s: wall_cap.as_secs_f64(),
                });
            }
            self.poll(Duration::from_millis(20))?;
        }
    }

    /// Wait until the vehicle's simulated time reaches `t_ms` (from LOCAL_POSITION_NED).
    pub fn wait_sim_time(&mut self, t_ms: u32, wall_cap: Duration) -> Result<Telemetry, GcsError> {
        self.wait_until(&format!("simulated time {t_ms} ms"), wall_cap, |t| {
            t.time_boot_ms.is_some_and(|now| now >= t_ms)
        })
    }
}

/// NaN for the parameters a command leaves at their default.
pub const UNSET: f32 = f32::NAN;

/// COMPONENT_ARM_DISARM parameters: arm (true) or disarm.
pub fn arm_params(arm: bool) -> [f32; 7] {
    [if arm { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
}

/// NAV_TAKEOFF to `altitude_m` above the take-off point (param7).
pub fn takeoff_params(altitude_m: f32) -> [f32; 7] {
    [0.0, 0.0, 0.0, UNSET, UNSET, UNSET, altitude_m]
}

/// NAV_LAND where the vehicle is.
pub fn land_params() -> [f32; 7] {
    [0.0, 0.0, 0.0, UNSET, UNSET, UNSET, UNSET]
}
