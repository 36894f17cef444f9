//! A small ground station in Rust for `sitl fly` and the end-to-end tests: it talks to the
//! autopilot over UDP MAVLink as pymavlink would, sends COMMAND_LONG with retries, and
//! waits on telemetry in *simulated* time (the `time_boot_ms` of LOCAL_POSITION_NED), with a
//! wall-clock cap as a safety net so that nothing waits forever.

use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use autopilot::link::gcs::{Inbound, decode_datagram};
use mav_frame::FrameEncoder;
use mavlink::dialects::common::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MISSION_ACK_DATA, MISSION_COUNT_DATA,
    MISSION_REQUEST_INT_DATA, MISSION_REQUEST_LIST_DATA, MavAutopilot, MavMessage,
    MavMissionResult, MavMissionType, MavModeFlag, MavState, MavType, PARAM_REQUEST_READ_DATA,
    PARAM_SET_DATA,
};
pub use mavlink::dialects::common::{MavCmd, MavParamType, MavResult};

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
    /// The vehicle's system id (from its HEARTBEAT).
    pub system_id: Option<u8>,
    /// Home altitude, m AMSL (HOME_POSITION).
    pub home_alt_amsl_m: Option<f64>,
    /// Last MISSION_CURRENT: (seq, total, mission_state).
    pub mission: Option<(u16, u16, u8)>,
    /// Highest MISSION_ITEM_REACHED seq seen.
    pub reached: Option<u16>,
    /// Last EXTENDED_SYS_STATE landed state (1 on ground, 2 in air, 3 take-off, 4 landing).
    pub landed_state: Option<u8>,
}

/// Mission transfers: a request or item unanswered this long is sent again (PX4's
/// `MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT`, src/modules/mavlink/mavlink_mission.h).
pub const TRANSFER_RETRY: Duration = Duration::from_millis(250);
/// Mission transfers: this long without progress ends the transfer (PX4's
/// `MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT`).
pub const TRANSFER_TIMEOUT: Duration = Duration::from_secs(5);

/// The read timeout of the ground station's socket.
const READ_TIMEOUT: Duration = Duration::from_millis(50);

/// A UDP ground station bound to 127.0.0.1.
pub struct Gcs {
    socket: UdpSocket,
    vehicle: SocketAddr,
    encoder: FrameEncoder,
    telemetry: Telemetry,
    vehicle_system_id: u8,
    texts: Vec<String>,
}

impl Gcs {
    /// Bind 127.0.0.1:`local_port` (0 = any free port) and talk to `vehicle`.
    pub fn bind(local_port: u16, vehicle: SocketAddr) -> Result<Self, GcsError> {
        let socket = UdpSocket::bind(("127.0.0.1", local_port))?;
        socket.set_read_timeout(Some(READ_TIMEOUT))?;
        Ok(Self {
            socket,
            vehicle,
            encoder: FrameEncoder::new(GCS_SYSTEM_ID, GCS_COMPONENT_ID),
            telemetry: Telemetry::default(),
            vehicle_system_id: 0,
            texts: Vec::new(),
        })
    }

    /// The local address (give its port to the autopilot as `--gcs-remote`).
    pub fn local_addr(&self) -> Result<SocketAddr, GcsError> {
        Ok(self.socket.local_addr()?)
    }

    /// The socket (to read raw datagrams beside the GCS).
    pub fn socket(&self) -> &UdpSocket {
        &self.socket
    }

    /// The latest telemetry.
    pub fn telemetry(&self) -> Telemetry {
        self.telemetry
    }

    /// Send `msg` to the vehicle (setpoints, manual control).
    pub fn send(&mut self, msg: &MavMessage) -> Result<(), GcsError> {
        let buf = self.encoder.encode(msg);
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
        self.read_for(wait, false)
    }

    /// Wait at most `wait` for a datagram, then read whatever else is already queued and
    /// return: for request/answer transfers, which should answer each message at once.
    pub fn poll_any(&mut self, wait: Duration) -> Result<Vec<MavMessage>, GcsError> {
        self.read_for(wait, true)
    }

    fn read_for(
        &mut self,
        wait: Duration,
        return_early: bool,
    ) -> Result<Vec<MavMessage>, GcsError> {
        let mut out = Vec::new();
        let deadline = Instant::now() + wait;
        let mut buf = [0u8; 2048];
        let mut received = false;
        // Bounded by the deadline: each recv waits at most the time left (at least 1 ms, at
        // most the read timeout); with `return_early`, once a datagram has arrived only what
        // is already queued is read. (Waiting the whole read timeout after a datagram had
        // arrived kept a transfer from answering it: an upload advanced one item per
        // telemetry datagram, about 30 ms, not per round trip.)
        let result = loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let timeout = left.clamp(Duration::from_millis(1), READ_TIMEOUT);
            let set = if received && return_early {
                self.socket.set_nonblocking(true)
            } else {
                self.socket.set_read_timeout(Some(timeout))
            };
            if let Err(e) = set {
                break Err(e.into());
            }
            match self.socket.recv_from(&mut buf) {
                Ok((n, _)) => {
                    received = true;
                    for inbound in decode_datagram(&buf[..n]) {
                        if let Inbound::Message(h, m) = inbound {
                            if matches!(&m, MavMessage::HEARTBEAT(hb) if hb.mavtype != MavType::MAV_TYPE_GCS)
                            {
                                self.vehicle_system_id = h.system_id as u8;
                            }
                            self.observe(&m);
                            out.push(m);
                        }
                    }
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    if received && return_early {
                        break Ok(out);
                    }
                }
                Err(e) => break Err(e.into()),
            }
            if Instant::now() >= deadline {
                break Ok(out);
            }
        };
        // Readers of the raw socket keep the documented blocking read and its timeout.
        self.socket.set_nonblocking(false)?;
        self.socket.set_read_timeout(Some(READ_TIMEOUT))?;
        result
    }

    /// The STATUSTEXTs received so far (the last 64).
    pub fn status_texts(&self) -> &[String] {
        &self.texts
    }

    fn observe(&mut self, m: &MavMessage) {
        if let MavMessage::STATUSTEXT(st) = m {
            if self.texts.len() >= 64 {
                self.texts.remove(0);
            }
            let text = String::from_utf8_lossy(&st.text[..]);
            self.texts.push(text.trim_end_matches('\0').to_string());
        }
        let t = &mut self.telemetry;
        match m {
            MavMessage::HEARTBEAT(h) if h.mavtype != MavType::MAV_TYPE_GCS => {
                t.armed = Some(
                    h.base_mode
                        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
                );
                t.custom_mode = Some(h.custom_mode);
                t.heartbeats += 1;
                t.system_id = Some(self.vehicle_system_id);
            }
            MavMessage::LOCAL_POSITION_NED(p) => {
                t.time_boot_ms = Some(t.time_boot_ms.unwrap_or(0).max(p.time_boot_ms));
                t.pos_ned_m = Some([p.x, p.y, p.z]);
            }
            MavMessage::ATTITUDE(a) => {
                t.time_boot_ms = Some(t.time_boot_ms.unwrap_or(0).max(a.time_boot_ms));
                t.attitude_rad = Some([a.roll, a.pitch, a.yaw]);
            }
            MavMessage::HOME_POSITION(h) => t.home_alt_amsl_m = Some(f64::from(h.altitude) * 1e-3),
            MavMessage::MISSION_CURRENT(m) => {
                t.mission = Some((m.seq, m.total, m.mission_state as u8));
            }
            MavMessage::MISSION_ITEM_REACHED(r) => {
                t.reached = Some(t.reached.map_or(r.seq, |s| s.max(r.seq)));
            }
            MavMessage::EXTENDED_SYS_STATE(e) => t.landed_state = Some(e.landed_state as u8),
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
                target_system: self.vehicle_system_id,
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

/// A PARAM_VALUE as the ground station received it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamReading {
    /// The raw `param_value` field (bytewise encoding: an INT32 is the int's bits).
    pub raw: f32,
    /// Its MAVLink type.
    pub param_type: MavParamType,
}

impl ParamReading {
    /// The value as a REAL32.
    pub fn real(self) -> f32 {
        self.raw
    }

    /// The value as an INT32 (bytewise encoding).
    pub fn int(self) -> i32 {
        self.raw.to_bits() as i32
    }
}

fn param_id(name: &str) -> [u8; 16] {
    let mut id = [0u8; 16];
    let n = name.len().min(16);
    id[..n].copy_from_slice(&name.as_bytes()[..n]);
    id
}

impl Gcs {
    /// Send `msg` and wait for the PARAM_VALUE of `name`: 5 tries, 1 s apart (a PARAM_SET
    /// and a read are safe to repeat; MAVSDK does the same).
    fn param_exchange(
        &mut self,
        name: &str,
        msg: &MavMessage,
        what: &str,
    ) -> Result<ParamReading, GcsError> {
        for _ in 0..5 {
            self.send(msg)?;
            let deadline = Instant::now() + Duration::from_secs(1);
            while Instant::now() < deadline {
                for m in self.poll(Duration::from_millis(20))? {
                    if let MavMessage::PARAM_VALUE(v) = m
                        && v.param_id
                            .to_str()
                            .is_ok_and(|n| n.trim_end_matches('\0') == name)
                    {
                        return Ok(ParamReading {
                            raw: v.param_value,
                            param_type: v.param_type,
                        });
                    }
                }
            }
        }
        Err(GcsError::Timeout {
            what: format!("PARAM_VALUE {name} after {what}"),
            wall_s: 5.0,
        })
    }

    /// PARAM_REQUEST_READ by name; the PARAM_VALUE that answers it.
    pub fn param_read(&mut self, name: &str) -> Result<ParamReading, GcsError> {
        let msg = MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: -1,
            target_system: self.vehicle_system_id,
            target_component: 1,
            param_id: param_id(name).into(),
        });
        self.param_exchange(name, &msg, "PARAM_REQUEST_READ")
    }

    /// PARAM_SET (`raw` bytewise-encoded, of `param_type`); the PARAM_VALUE that answers it
    /// (the new value, or the unchanged one if the set was refused).
    pub fn param_set(
        &mut self,
        name: &str,
        raw: f32,
        param_type: MavParamType,
    ) -> Result<ParamReading, GcsError> {
        let msg = MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: raw,
            target_system: self.vehicle_system_id,
            target_component: 1,
            param_id: param_id(name).into(),
            param_type,
        });
        self.param_exchange(name, &msg, "PARAM_SET")
    }

    /// Arm, retrying while the autopilot answers TEMPORARILY_REJECTED (its estimator is
    /// still initialising), for at most `wall_cap`.
    pub fn arm_when_ready(&mut self, wall_cap: Duration) -> Result<(), GcsError> {
        let deadline = Instant::now() + wall_cap;
        loop {
            match self.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm_params(true))? {
                MavResult::MAV_RESULT_ACCEPTED => return Ok(()),
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED if Instant::now() < deadline => {
                    self.poll(Duration::from_millis(50))?;
                }
                result => {
                    return Err(GcsError::Refused {
                        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                        result,
                    });
                }
            }
        }
    }

    /// Ask for `message_id` at `rate_hz` of wall time (SET_MESSAGE_INTERVAL).
    pub fn set_rate(&mut self, message_id: u32, rate_hz: f32) -> Result<(), GcsError> {
        self.command_accepted(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [message_id as f32, 1e6 / rate_hz, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    /// Read and observe whatever is queued on the socket, without waiting.
    pub fn drain(&mut self) -> Result<(), GcsError> {
        self.socket.set_nonblocking(true)?;
        let mut buf = [0u8; 4096];
        let mut result = Ok(());
        // Bounded: a socket buffer holds a finite number of datagrams.
        for _ in 0..100_000 {
            match self.socket.recv_from(&mut buf) {
                Ok((n, _)) => {
                    for inbound in decode_datagram(&buf[..n]) {
                        if let Inbound::Message(_, m) = inbound {
                            self.observe(&m);
                        }
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) => {
                    result = Err(e.into());
                    break;
                }
            }
        }
        self.socket.set_nonblocking(false)?;
        result
    }

    /// Download the mission (MISSION_REQUEST_LIST, then MISSION_REQUEST_INT for each item,
    /// then MISSION_ACK). Each request is re-sent every [`TRANSFER_RETRY`] until its answer
    /// comes; [`TRANSFER_TIMEOUT`] without progress (or `wall_cap` in all) ends it.
    pub fn download_mission(
        &mut self,
        wall_cap: Duration,
    ) -> Result<Vec<autopilot::mission::Item>, GcsError> {
        let target = (self.vehicle_system_id, 1u8);
        let deadline = Instant::now() + wall_cap;
        let stalled = |what: String| GcsError::Timeout {
            what,
            wall_s: TRANSFER_TIMEOUT.as_secs_f64(),
        };
        self.drain()?;
        let list = MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
            target_system: target.0,
            target_component: target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        });
        let mut last_progress = Instant::now();
        let mut count = None;
        while count.is_none() {
            if Instant::now() >= deadline || last_progress.elapsed() >= TRANSFER_TIMEOUT {
                return Err(stalled("MISSION_COUNT".into()));
            }
            self.send(&list)?;
            let asked = Instant::now();
            while count.is_none() && asked.elapsed() < TRANSFER_RETRY {
                for m in self.poll_any(Duration::from_millis(1))? {
                    if let MavMessage::MISSION_COUNT(c) = m
                        && c.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                    {
                        count = Some(c.count);
                    }
                }
            }
        }
        let n = count.unwrap_or(0);
        let mut items = Vec::with_capacity(usize::from(n));
        last_progress = Instant::now();
        while items.len() < usize::from(n) {
            let seq = items.len() as u16;
            if Instant::now() >= deadline || last_progress.elapsed() >= TRANSFER_TIMEOUT {
                return Err(stalled(format!("mission item {seq} of {n}")));
            }
            self.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: target.0,
                target_component: target.1,
                mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            }))?;
            // Wait up to TRANSFER_RETRY for the item (returning as soon as it is here), then
            // ask again.
            let asked = Instant::now();
            while items.len() == usize::from(seq) && asked.elapsed() < TRANSFER_RETRY {
                for m in self.poll_any(Duration::from_millis(1))? {
                    if let MavMessage::MISSION_ITEM_INT(i) = m
                        && i.seq == seq
                        && i.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                        && items.len() == usize::from(seq)
                    {
                        items.push(autopilot::mission::Item::from_int(&i));
                        last_progress = Instant::now();
                    }
                }
            }
        }
        // The download is done: the autopilot may forget it (a lost ACK costs it 5 s).
        self.send(&MavMessage::MISSION_ACK(MISSION_ACK_DATA {
            target_system: target.0,
            target_component: target.1,
            mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        }))?;
        Ok(items)
    }

    /// Upload a mission (MISSION_COUNT, then a MISSION_ITEM_INT for each MISSION_REQUEST_INT
    /// or MISSION_REQUEST, until the MISSION_ACK); returns the ACK's result. MISSION_COUNT is
    /// re-sent every [`TRANSFER_RETRY`] until the first request, and the last item likewise
    /// until the ACK (the autopilot answers a repeated last item with the same ACK); the
    /// upload ends after [`TRANSFER_TIMEOUT`] without progress, or `wall_cap` in all.
    pub fn upload_mission(
        &mut self,
        items: &[autopilot::mission::Item],
        wall_cap: Duration,
    ) -> Result<MavMissionResult, GcsError> {
        use autopilot::mission::PlanKind;
        let target = (self.vehicle_system_id, 1u8);
        let count = MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: target.0,
            target_component: target.1,
            mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
            opaque_id: 0,
        });
        // Late answers of an earlier transfer may still be queued: read them away first.
        self.drain()?;
        self.send(&count)?;
        let deadline = Instant::now() + wall_cap;
        let mut last_progress = Instant::now();
        let mut last_send = Instant::now();
        // An ACCEPTED before the last item went out belongs to another transfer (MAVSDK
        // treats it as a protocol error); only one after it ends this upload.
        let mut sent_last = items.is_empty();
        // The highest seq requested so far (a request for a new seq is progress).
        let mut highest: Option<u16> = None;
        while Instant::now() < deadline {
            for m in self.poll_any(Duration::from_millis(1))? {
                let seq = match &m {
                    MavMessage::MISSION_REQUEST_INT(r)
                        if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
                    {
                        Some(r.seq)
                    }
                    #[allow(deprecated)]
                    MavMessage::MISSION_REQUEST(r)
                        if r.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION =>
                    {
                        Some(r.seq)
                    }
                    MavMessage::MISSION_ACK(a)
                        if a.mission_type == MavMissionType::MAV_MISSION_TYPE_MISSION
                            && (a.mavtype != MavMissionResult::MAV_MISSION_ACCEPTED
                                || sent_last) =>
                    {
                        return Ok(a.mavtype);
                    }
                    _ => None,
                };
                if let Some(seq) = seq
                    && let Some(item) = items.get(usize::from(seq))
                {
                    if highest.is_none_or(|h| seq > h) {
                        highest = Some(seq);
                        last_progress = Instant::now();
                    }
                    if usize::from(seq) + 1 == items.len() {
                        sent_last = true;
                    }
                    last_send = Instant::now();
                    let msg = MavMessage::MISSION_ITEM_INT(item.to_int(PlanKind::Mission, target));
                    self.send(&msg)?;
                }
            }
            if last_progress.elapsed() >= TRANSFER_TIMEOUT {
                let what = match highest {
                    None => "the first MISSION_REQUEST".to_string(),
                    Some(_) if sent_last => "MISSION_ACK".to_string(),
                    Some(h) => format!("the request after item {h}"),
                };
                return Err(GcsError::Timeout {
                    what,
                    wall_s: TRANSFER_TIMEOUT.as_secs_f64(),
                });
            }
            if last_send.elapsed() >= TRANSFER_RETRY {
                last_send = Instant::now();
                if highest.is_none() {
                    // Like MAVSDK: MISSION_COUNT again while no request has come (a COUNT
                    // later on would restart the transfer); once the autopilot requests, it
                    // re-requests on its own.
                    self.send(&count)?;
                } else if sent_last && let Some(item) = items.last() {
                    // The final ACK may be lost: the last item again makes the autopilot
                    // repeat it.
                    let msg = MavMessage::MISSION_ITEM_INT(item.to_int(PlanKind::Mission, target));
                    self.send(&msg)?;
                }
            }
        }
        Err(GcsError::Timeout {
            what: "MISSION_ACK".into(),
            wall_s: wall_cap.as_secs_f64(),
        })
    }
}

/// NaN for the parameters a command leaves at their default.
pub const UNSET: f32 = f32::NAN;

/// COMPONENT_ARM_DISARM parameters: arm (true) or disarm.
pub fn arm_params(arm: bool) -> [f32; 7] {
    [if arm { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
}

/// NAV_TAKEOFF to `altitude_amsl_m` (param7 is the altitude above mean sea level, as in
/// PX4; NaN = MIS_TAKEOFF_ALT above home).
pub fn takeoff_params(altitude_amsl_m: f32) -> [f32; 7] {
    [0.0, 0.0, 0.0, UNSET, UNSET, UNSET, altitude_amsl_m]
}

/// NAV_LAND where the vehicle is.
pub fn land_params() -> [f32; 7] {
    [0.0, 0.0, 0.0, UNSET, UNSET, UNSET, UNSET]
}
