//! The MAVLink services of the vehicle, without sockets: what to answer to each datagram and
//! what to send on each tick. `run` (in `mod.rs`) only moves bytes. Times are wall-clock
//! milliseconds since the service started, passed in by the caller.
//!
//! Services: heartbeat and telemetry streams per link; commands (COMMAND_LONG and
//! COMMAND_INT, decoded in [`super::commands`], idempotent ACKs); the mission protocol (`crate::mission`); parameters
//! (`crate::params`); the GCS-loss failsafe.

// Real clients still send the deprecated PING, GET_HOME_POSITION, REQUEST_AUTOPILOT_
// CAPABILITIES and the *_INT global frames: they must be understood.
#![allow(deprecated)]

use std::collections::VecDeque;
use std::net::SocketAddr;
use std::path::PathBuf;

use mavlink::dialects::common::{
    AUTOPILOT_VERSION_DATA, COMMAND_ACK_DATA, FILE_TRANSFER_PROTOCOL_DATA, MavCmd, MavMessage,
    MavResult, MavType, PING_DATA,
};
use mavlink::{MavHeader, MessageData as _};

use super::calibration::{self, Calibration};
use super::codec::{
    COMPONENT_ID, Encoder, Inbound, decode_datagram, mission_ack_frame, unsupported_ack_frame,
};
use super::commands::{self, Action, Cmd, CommandKey, Refused};
use super::ftp;
use super::log_handler::{FRAMES_PER_DATAGRAM, LogService};
use super::mission_glue::{Anchor, nav_mission};
use super::setpoints;
use super::telemetry::{self, LinkProfile, Schedule, Snapshot, Stream};
use crate::flight::commander::{Command, Phase};
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::journal::Record;
use crate::flight::navigator::{MissionState, Mode, NavCommand, NavEvent, Severity};
use crate::flight::stack::{FlightStack, StackConfig};
use crate::mission::fence::{geofence, rally_points};
use crate::mission::{Event as MissionEvent, Limits, MissionServer, Peer, PlanKind, ServerConfig};
use crate::params::ParamService;
use crate::params::table::{ParamTable, ParamType};

/// The answer to SETUP_SIGNING (a STATUSTEXT, at most 50 characters): the key is not changed
/// over MAVLink.
pub const SETUP_SIGNING_REFUSED: &str = "SETUP_SIGNING refused: the key file sets the key";

/// How long an accepted command's answer is replayed for a retransmission instead of acting
/// again, ms (as long as no other command was accepted in between).
const DUPLICATE_WINDOW_MS: f64 = 3000.0;

/// A peer that sent a HEARTBEAT stays a telemetry peer this long after its last one, ms (five
/// missed heartbeats at the 1 Hz that QGroundControl, MAVProxy and MAVSDK send).
const HEARTBEAT_PEER_MS: f64 = 5000.0;

/// At most this many telemetry peers per link besides its remote (the least recently heard
/// is dropped for a new one).
const TELEMETRY_PEERS: usize = 8;

/// At most this many PARAM_REQUEST_LISTs run at once (one per link and peer; the oldest is
/// dropped for a new one).
const PARAM_LISTS: usize = 8;

/// The period of the ticks while something is paced per tick (a parameter list, a log
/// listing or download, an FTP session, a mission transfer, a calibration), ms: the rates
/// defined per tick below are per 2 ms. With none of these running, the links tick only when
/// a message is due ([`Service::next_tick_ms`]) or the stack changed.
pub const TICK_MS: u64 = 2;

/// PARAM_VALUEs each running list sends per tick (2 ms): 2 000 a second, the 81 values in
/// about 40 ms. PX4 too keeps one list per MAVLink instance (a new PARAM_REQUEST_LIST
/// restarts it) and sends it a few values per pass of the link's loop, never all at once: up
/// to 20 on UDP (3 on a radio), only while the TX buffer has room
/// (PX4-Autopilot `src/modules/mavlink/mavlink_parameters.cpp`,
/// `MavlinkParametersManager::send()` / `send_one()`, `_send_all_index`).
const PARAMS_PER_TICK: u16 = 4;

/// The last accepted command (any sender): a retransmission of it is answered from here.
#[derive(Debug, Clone, Copy)]
struct LastCommand {
    key: CommandKey,
    /// The highest `confirmation` seen for it (COMMAND_LONG; 0 for COMMAND_INT).
    confirmation: u8,
    result: MavResult,
    at_ms: f64,
}

/// A peer the link's broadcasts (heartbeat, telemetry, STATUSTEXT) go to, besides its remote.
#[derive(Debug, Clone, Copy)]
struct TelemetryPeer {
    addr: SocketAddr,
    /// When its last HEARTBEAT came, ms (None: it only asked for streams).
    heartbeat_ms: Option<f64>,
    /// It asked for a stream (SET_MESSAGE_INTERVAL): kept until the table is full, also
    /// without heartbeats (pymavlink scripts often send none).
    requested: bool,
    /// When it was last heard with a heartbeat or a stream request, ms (eviction order).
    heard_ms: f64,
}

/// A PARAM_REQUEST_LIST being answered on the tick.
#[derive(Debug, Clone, Copy)]
struct ParamList {
    link: usize,
    peer: SocketAddr,
    /// The next index to send.
    next: u16,
    /// How many values are still to send (a new request from the same peer makes it a
    /// whole list again, from where it is).
    remaining: u16,
}

/// One link's settings.
#[derive(Debug, Clone)]
pub struct LinkSpec {
    /// A name for logs ("gcs", "api").
    pub name: &'static str,
    /// Local address to bind.
    pub bind: SocketAddr,
    /// Where to send unprompted.
    pub remote: SocketAddr,
    /// Which default rates.
    pub profile: LinkProfile,
}

/// Where a datagram goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// To the link's remote and to its telemetry peers ([`Service::telemetry_peers`]).
    Broadcast,
    /// To one address.
    To(SocketAddr),
}

/// A datagram to send.
#[derive(Debug, Clone)]
pub struct Outgoing {
    /// Link index.
    pub link: usize,
    /// Where.
    pub dest: Dest,
    /// The frames.
    pub bytes: Vec<u8>,
}

#[derive(Debug)]
struct LinkState {
    schedule: Schedule,
    last_peer: Option<SocketAddr>,
    /// Broadcast to these besides the remote.
    peers: Vec<TelemetryPeer>,
    /// Simulated time of the step this link's last streamed HIGHRES_IMU described, µs: its
    /// `fields_updated` flags the samples that came after it.
    highres_imu_us: Option<u64>,
}

/// The service settings.
#[derive(Debug, Clone)]
pub struct ServiceConfig {
    /// Our system id (1 + instance).
    pub system_id: u8,
    /// The links, in order (index = link id).
    pub links: Vec<LinkSpec>,
    /// Save parameters here after every accepted change (see [`Service::take_save`]).
    pub params_file: Option<PathBuf>,
    /// The flight logs' folder (`YYYY-MM-DD/HH_MM_SS.ulg` inside, PX4's layout): served by
    /// the log download protocol and under `/log` by MAVLink FTP. None serves no logs.
    pub log_dir: Option<PathBuf>,
    /// A folder the ground stations may read and write over MAVLink FTP (`/data`).
    pub data_dir: Option<PathBuf>,
}

/// The services.
pub struct Service {
    config: ServiceConfig,
    encoder: Encoder,
    links: Vec<LinkState>,
    missions: MissionServer,
    params: ParamService,
    frame: LocalFrame,
    last_command: Option<LastCommand>,
    param_lists: VecDeque<ParamList>,
    next_heartbeat_ms: f64,
    last_heartbeat: Option<(Phase, Mode, u8)>,
    last_home: Option<[f64; 3]>,
    last_phase: Option<Phase>,
    last_mission: Option<(u16, u16, u32, u8)>,
    pending_save: Option<StackConfig>,
    /// The simulated calibration running (MAV_CMD_PREFLIGHT_CALIBRATION).
    calibration: Option<Calibration>,
    /// STATUSTEXTs sent since the journal last got them: (MAV_SEVERITY, text).
    said: Vec<(u8, String)>,
    /// MAVLink FTP (`/log`, `/data`, `/@PARAM`).
    ftp: ftp::Server,
    /// The log download protocol (LOG_*), per link.
    logs: LogService,
}

/// The mission server's name for the sender of a frame with `header`, from `addr` on `link`.
fn mission_peer(link: usize, addr: SocketAddr, header: &MavHeader) -> Peer {
    Peer {
        link,
        addr,
        system_id: header.system_id as u8,
        component_id: header.component_id,
    }
}

fn limits(stack: &FlightStack) -> Limits {
    let c = stack.config();
    Limits {
        max_alt_m: c.commander.max_altitude_m,
        max_speed_m_s: c.guidance.max_speed_m_s,
        home_alt_amsl_m: c.home.alt_amsl_m,
        home_lat_deg: c.home.lat_deg,
        home_lon_deg: c.home.lon_deg,
        fence_max_horizontal_m: c.failsafe.fence_max_horizontal_m,
        fence_max_vertical_m: c.failsafe.fence_max_vertical_m,
        max_first_waypoint_m: c.guidance.max_first_waypoint_m,
    }
}

impl Service {
    /// Services for `stack`.
    pub fn new(config: ServiceConfig, stack: &FlightStack) -> Self {
        let home = stack.config().home;
        let links = config
            .links
            .iter()
            .map(|l| LinkState {
                schedule: Schedule::new(l.profile),
                last_peer: None,
                peers: Vec::new(),
                highres_imu_us: None,
            })
            .collect();
        let missions = MissionServer::new(ServerConfig {
            system_id: config.system_id,
            component_id: COMPONENT_ID,
            capacity: [1000, 64, 32],
            retry_ms: 250,
            timeout_ms: 5000,
            limits: limits(stack),
        });
        Self {
            encoder: Encoder::new(config.system_id, COMPONENT_ID),
            params: ParamService::new(config.system_id, COMPONENT_ID),
            links,
            missions,
            frame: LocalFrame::new(GeoPoint::from(home)),
            last_command: None,
            param_lists: VecDeque::new(),
            next_heartbeat_ms: 0.0,
            last_heartbeat: None,
            last_home: None,
            last_phase: None,
            last_mission: None,
            pending_save: None,
            calibration: None,
            said: Vec::new(),
            ftp: ftp::Server::new(ftp::FtpConfig {
                log_dir: config.log_dir.clone(),
                data_dir: config.data_dir.clone(),
            }),
            logs: LogService::new(config.log_dir.as_deref(), config.links.len()),
            config,
        }
    }

    /// A configuration to write to the parameter file (after an accepted PARAM_SET), with
    /// the file's path; the caller writes it without holding the stack's lock.
    pub fn take_save(&mut self) -> Option<(PathBuf, StackConfig)> {
        let cfg = self.pending_save.take()?;
        self.config.params_file.clone().map(|p| (p, cfg))
    }

    /// A STATUSTEXT for every link.
    pub fn text(&mut self, severity: Severity, text: &str) -> Vec<Outgoing> {
        let mut out = Vec::new();
        self.broadcast(&telemetry::status_text(severity, text), &mut out);
        out
    }

    /// The configured links.
    pub fn links(&self) -> &[LinkSpec] {
        &self.config.links
    }

    /// The last peer heard on `link`.
    pub fn last_peer(&self, link: usize) -> Option<SocketAddr> {
        self.links.get(link).and_then(|l| l.last_peer)
    }

    /// Where `link`'s broadcasts go besides its remote: the peers that sent a HEARTBEAT in
    /// the last [`HEARTBEAT_PEER_MS`] and those that asked for a stream, at most
    /// [`TELEMETRY_PEERS`]. A peer that only sends requests gets only their answers.
    pub fn telemetry_peers(&self, link: usize) -> impl Iterator<Item = SocketAddr> + '_ {
        self.links
            .get(link)
            .into_iter()
            .flat_map(|l| l.peers.iter().map(|p| p.addr))
    }

    /// `peer` sent a HEARTBEAT (`heartbeat`) or asked for a stream on `link` at `now_ms`.
    fn note_telemetry_peer(&mut self, link: usize, peer: SocketAddr, heartbeat: bool, now_ms: f64) {
        let Some(l) = self.links.get_mut(link) else {
            return;
        };
        if l.peers.iter().all(|p| p.addr != peer) {
            if l.peers.len() >= TELEMETRY_PEERS
                && let Some(oldest) = (0..l.peers.len())
                    .min_by(|&a, &b| l.peers[a].heard_ms.total_cmp(&l.peers[b].heard_ms))
            {
                l.peers.swap_remove(oldest);
            }
            l.peers.push(TelemetryPeer {
                addr: peer,
                heartbeat_ms: None,
                requested: false,
                heard_ms: now_ms,
            });
        }
        if let Some(p) = l.peers.iter_mut().find(|p| p.addr == peer) {
            p.heard_ms = now_ms;
            if heartbeat {
                p.heartbeat_ms = Some(now_ms);
            } else {
                p.requested = true;
            }
        }
    }

    /// Drop the heartbeat peers whose heartbeats stopped (a stream requester stays).
    fn expire_telemetry_peers(&mut self, now_ms: f64) {
        for l in &mut self.links {
            l.peers.retain(|p| {
                p.requested
                    || p.heartbeat_ms
                        .is_some_and(|t| now_ms - t <= HEARTBEAT_PEER_MS)
            });
        }
    }

    /// A PARAM_REQUEST_LIST from `peer` on `link`: one list per link and peer; a new request
    /// while one runs makes it a whole list again from where it is (nothing is sent twice in
    /// a row, and every value comes after the last request).
    fn start_param_list(&mut self, link: usize, peer: SocketAddr) {
        let count = ParamTable::count();
        if let Some(l) = self
            .param_lists
            .iter_mut()
            .find(|l| l.link == link && l.peer == peer)
        {
            l.remaining = count;
            return;
        }
        if self.param_lists.len() >= PARAM_LISTS {
            self.param_lists.pop_front();
        }
        self.param_lists.push_back(ParamList {
            link,
            peer,
            next: 0,
            remaining: count,
        });
    }

    /// The running lists' next values ([`PARAMS_PER_TICK`] each), each to its requester.
    fn poll_param_lists(&mut self, stack: &FlightStack, out: &mut Vec<Outgoing>) {
        let count = ParamTable::count();
        let mut lists = std::mem::take(&mut self.param_lists);
        for l in &mut lists {
            for _ in 0..PARAMS_PER_TICK.min(l.remaining) {
                if let Some(m) = ParamService::value(stack.config(), l.next) {
                    let o = self.reply(l.link, l.peer, &m);
                    out.push(o);
                }
                l.next = if l.next + 1 >= count { 0 } else { l.next + 1 };
                l.remaining -= 1;
            }
        }
        lists.retain(|l| l.remaining > 0);
        self.param_lists = lists;
    }

    fn frame_bytes(&mut self, msg: &MavMessage) -> Vec<u8> {
        self.encoder.encode(msg)
    }

    fn reply(&mut self, link: usize, peer: SocketAddr, msg: &MavMessage) -> Outgoing {
        self.note_text(msg);
        Outgoing {
            link,
            dest: Dest::To(peer),
            bytes: self.frame_bytes(msg),
        }
    }

    /// Keep a STATUSTEXT for the flight log's journal ([`Service::journal_texts`]).
    fn note_text(&mut self, msg: &MavMessage) {
        if let MavMessage::STATUSTEXT(t) = msg {
            let end = t.text.iter().position(|&b| b == 0).unwrap_or(t.text.len());
            let text = String::from_utf8_lossy(&t.text[..end]).into_owned();
            self.said.push((t.severity as u8, text));
        }
    }

    /// Hand the STATUSTEXTs sent to the stack's journal (the flight log writes them).
    fn journal_texts(&mut self, stack: &mut FlightStack) {
        for (level, text) in self.said.drain(..) {
            stack.journal(Record::Text { level, text });
        }
    }

    fn broadcast(&mut self, msg: &MavMessage, out: &mut Vec<Outgoing>) {
        self.note_text(msg);
        let bytes = self.frame_bytes(msg);
        for link in 0..self.links.len() {
            out.push(Outgoing {
                link,
                dest: Dest::Broadcast,
                bytes: bytes.clone(),
            });
        }
    }

    fn addressed_to_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.config.system_id)
            && (target_component == 0 || target_component == COMPONENT_ID)
    }

    /// Handle one datagram from `peer` on `link`.
    pub fn on_datagram(
        &mut self,
        link: usize,
        peer: SocketAddr,
        bytes: &[u8],
        now_ms: f64,
        stack: &mut FlightStack,
    ) -> Vec<Outgoing> {
        let frames = decode_datagram(bytes);
        self.on_frames(link, peer, frames, now_ms, stack)
    }

    /// Handle the frames of one datagram (already decoded: the caller can skip taking the
    /// stack's lock for a datagram with no MAVLink frame in it).
    pub fn on_frames(
        &mut self,
        link: usize,
        peer: SocketAddr,
        frames: Vec<Inbound>,
        now_ms: f64,
        stack: &mut FlightStack,
    ) -> Vec<Outgoing> {
        if frames.is_empty() {
            return Vec::new();
        }
        if let Some(l) = self.links.get_mut(link) {
            l.last_peer = Some(peer);
        }
        let mut out = Vec::new();
        for inbound in frames {
            match inbound {
                Inbound::Message(header, msg) => {
                    self.on_message(link, peer, header, &msg, now_ms, stack, &mut out);
                }
                Inbound::UnknownCommand {
                    system_id,
                    component_id,
                    command,
                    target_system,
                } => {
                    if target_system != 0 && target_system != self.config.system_id {
                        continue;
                    }
                    tracing::info!(command, "unknown command: UNSUPPORTED");
                    self.say(&commands::unsupported(u32::from(command)), &mut out);
                    let seq = self.encoder.next_sequence();
                    out.push(Outgoing {
                        link,
                        dest: Dest::To(peer),
                        bytes: unsupported_ack_frame(
                            self.config.system_id,
                            seq,
                            command,
                            (system_id, component_id),
                        ),
                    });
                }
                Inbound::UnknownMissionItem(header, item) => {
                    let from = mission_peer(link, peer, &header);
                    let replies = self
                        .missions
                        .handle_unparsed_item(from, item, now_ms as u64);
                    for r in replies {
                        let o = self.reply(r.link, r.addr, &r.msg);
                        out.push(o);
                    }
                }
                Inbound::UnknownMissionType(header, t) => {
                    let from = mission_peer(link, peer, &header);
                    if let Some((text, result)) = self.missions.handle_unparsed_transfer(from, t) {
                        let o = self.reply(text.link, text.addr, &text.msg);
                        out.push(o);
                        let seq = self.encoder.next_sequence();
                        out.push(Outgoing {
                            link,
                            dest: Dest::To(peer),
                            bytes: mission_ack_frame(
                                self.config.system_id,
                                seq,
                                result,
                                t.mission_type,
                                (from.system_id, from.component_id),
                            ),
                        });
                    }
                }
            }
        }
        self.after_mission_events(stack, &mut out);
        self.journal_texts(stack);
        out
    }

    #[allow(clippy::too_many_arguments)]
    fn on_message(
        &mut self,
        link: usize,
        peer: SocketAddr,
        header: MavHeader,
        msg: &MavMessage,
        now_ms: f64,
        stack: &mut FlightStack,
        out: &mut Vec<Outgoing>,
    ) {
        let sender = (header.system_id as u8, header.component_id);
        match msg {
            MavMessage::HEARTBEAT(h) => {
                self.note_telemetry_peer(link, peer, true, now_ms);
                if h.mavtype == MavType::MAV_TYPE_GCS {
                    stack.note_gcs_heartbeat();
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                if self.addressed_to_us(c.target_system, c.target_component) {
                    let cmd = Cmd::from_long(c);
                    let sent = (sender, c.confirmation);
                    self.on_command(link, peer, sent, cmd, now_ms, stack, out);
                }
            }
            MavMessage::COMMAND_INT(c) => {
                if self.addressed_to_us(c.target_system, c.target_component) {
                    let cmd = Cmd::from_int(c);
                    // COMMAND_INT has no confirmation field: a repeat counts as a duplicate.
                    self.on_command(link, peer, (sender, 0), cmd, now_ms, stack, out);
                }
            }
            // Offboard setpoints (PX4: any valid one keeps the stream alive, in any mode).
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(m) => {
                if self.addressed_to_us(m.target_system, m.target_component) {
                    match setpoints::local_ned(m) {
                        Ok((frame, target)) => {
                            let _ = stack.offboard_local(frame, &target);
                        }
                        Err(r) => stack.offboard_refuse(&r),
                    }
                }
            }
            MavMessage::SET_POSITION_TARGET_GLOBAL_INT(m) => {
                if self.addressed_to_us(m.target_system, m.target_component) {
                    match setpoints::global_int(m, &self.frame) {
                        Ok(target) => {
                            let frame = crate::flight::offboard::LocalFrame::LocalNed;
                            let _ = stack.offboard_local(frame, &target);
                        }
                        Err(r) => stack.offboard_refuse(&r),
                    }
                }
            }
            MavMessage::SET_ATTITUDE_TARGET(m) => {
                if self.addressed_to_us(m.target_system, m.target_component) {
                    match setpoints::attitude(m) {
                        Ok(target) => {
                            let _ = stack.offboard_attitude(&target);
                        }
                        Err(r) => stack.offboard_refuse(&r),
                    }
                }
            }
            // Follow Me's target (MAVSDK FollowMe sends one a second): lat/lon degE7, alt
            // AMSL m, velocity NED m/s (bit 1 of est_capabilities; else unknown).
            MavMessage::FOLLOW_TARGET(m) => {
                let p = self.frame.to_ned(crate::flight::guidance::geo::GeoPoint {
                    lat_deg: f64::from(m.lat) * 1e-7,
                    lon_deg: f64::from(m.lon) * 1e-7,
                    alt_amsl_m: f64::from(m.alt),
                });
                let vel = if m.est_capabilities & 0b10 != 0 {
                    m.vel.map(f64::from)
                } else {
                    [f64::NAN; 3]
                };
                stack.follow_target(p, vel);
            }
            // Manual control (PX4: target 0 or our system; an axis out of range drops the
            // message, as a garbled RC frame is dropped).
            MavMessage::MANUAL_CONTROL(m) => {
                if (m.target == 0 || m.target == self.config.system_id)
                    && let Some(sticks) = setpoints::sticks(m)
                {
                    stack.journal(Record::Sticks {
                        roll: sticks.roll,
                        pitch: sticks.pitch,
                        yaw: sticks.yaw,
                        throttle: sticks.throttle,
                    });
                    stack.manual_control(sticks);
                }
            }
            MavMessage::SETUP_SIGNING(m) => {
                // The key comes from the key file only (`docs/mavlink.md`, Message
                // signing); the message (it carries a key) is never logged.
                if self.addressed_to_us(m.target_system, m.target_component) {
                    tracing::info!("SETUP_SIGNING refused: the key file sets the key");
                    let t = telemetry::status_text(Severity::Warning, SETUP_SIGNING_REFUSED);
                    let o = self.reply(link, peer, &t);
                    out.push(o);
                }
            }
            MavMessage::PING(p) => {
                if p.target_system == 0 && p.target_component == 0 {
                    let m = MavMessage::PING(PING_DATA {
                        time_usec: p.time_usec,
                        seq: p.seq,
                        target_system: sender.0,
                        target_component: sender.1,
                    });
                    let o = self.reply(link, peer, &m);
                    out.push(o);
                }
            }
            MavMessage::FILE_TRANSFER_PROTOCOL(m) => {
                if self.addressed_to_us(m.target_system, m.target_component) {
                    let from = ftp::Requester {
                        link,
                        peer,
                        system_id: sender.0,
                        component_id: sender.1,
                    };
                    self.ftp.set_log_in_progress(stack.flight_log());
                    let replies = self
                        .ftp
                        .handle(from, &m.payload, now_ms as u64, stack.config());
                    self.ftp_replies(replies, out);
                }
            }
            // Log download: answered on the tick, to this requester (log_handler.rs).
            MavMessage::LOG_REQUEST_LIST(_)
            | MavMessage::LOG_REQUEST_DATA(_)
            | MavMessage::LOG_REQUEST_END(_)
            | MavMessage::LOG_ERASE(_) => {
                if let Some((system, component)) = LogService::target(msg)
                    && self.addressed_to_us(system, component)
                {
                    self.logs.on_message(link, peer, msg, stack.flight_log());
                }
            }
            // A list is sent on the tick, a few values at a time (poll_param_lists).
            MavMessage::PARAM_REQUEST_LIST(m) => {
                if self.addressed_to_us(m.target_system, m.target_component) {
                    self.start_param_list(link, peer);
                }
            }
            MavMessage::PARAM_REQUEST_READ(_) | MavMessage::PARAM_SET(_) => {
                let mut config = stack.config().clone();
                let armed = stack.phase().is_armed();
                let reply = self.params.handle(&mut config, armed, msg);
                if let Some(name) = reply.changed {
                    tracing::info!(param = name, "parameter changed");
                    if let Some(v) = ParamTable::get_by_name(&config, name) {
                        stack.journal(Record::Param {
                            name,
                            value: v.as_f64(),
                            integer: v.kind() == ParamType::Int32,
                        });
                    }
                    stack.set_config(config);
                    self.missions.set_limits(limits(stack));
                    // Saved by the caller, outside the stack's lock: a slow disk must not
                    // stall the lockstep loop.
                    if self.config.params_file.is_some() {
                        self.pending_save = Some(stack.config().clone());
                    }
                }
                for m in reply.messages {
                    let o = self.reply(link, peer, &m);
                    out.push(o);
                }
            }
            _ => {
                let from = Peer {
                    link,
                    addr: peer,
                    system_id: sender.0,
                    component_id: sender.1,
                };
                let replies = self.missions.handle(from, msg, now_ms as u64);
                for r in replies {
                    let o = self.reply(r.link, r.addr, &r.msg);
                    out.push(o);
                }
            }
        }
    }

    /// FILE_TRANSFER_PROTOCOL messages for `replies`, each to its requester (network 0).
    fn ftp_replies(&mut self, replies: Vec<ftp::Reply>, out: &mut Vec<Outgoing>) {
        for r in replies {
            let m = MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
                target_network: 0,
                target_system: r.to.system_id,
                target_component: r.to.component_id,
                payload: r.payload.encode(),
            });
            let o = self.reply(r.to.link, r.to.peer, &m);
            out.push(o);
        }
    }

    /// Apply the mission server's events to the stack.
    fn after_mission_events(&mut self, stack: &mut FlightStack, out: &mut Vec<Outgoing>) {
        for e in self.missions.take_events() {
            match e {
                MissionEvent::Replaced(PlanKind::Mission)
                | MissionEvent::Cleared(PlanKind::Mission) => {
                    let anchor = Anchor {
                        frame: &self.frame,
                        home_ned_m: stack.home_ned_m(),
                        default_speed_m_s: stack.config().guidance.cruise_speed_m_s,
                    };
                    let items = nav_mission(&self.missions.plan(PlanKind::Mission).items, &anchor);
                    stack.set_mission(items);
                }
                MissionEvent::Replaced(PlanKind::Fence)
                | MissionEvent::Cleared(PlanKind::Fence) => {
                    // The server checked the plan whole before it stored it.
                    let items = &self.missions.plan(PlanKind::Fence).items;
                    stack.set_geofence(geofence(items, &self.frame).unwrap_or_default());
                }
                MissionEvent::Replaced(PlanKind::Rally)
                | MissionEvent::Cleared(PlanKind::Rally) => {
                    let items = &self.missions.plan(PlanKind::Rally).items;
                    stack.set_rally_points(rally_points(items, &self.frame));
                }
                MissionEvent::SetCurrent(seq) => {
                    if let Err(e) = stack.navigate(NavCommand::SetCurrent(seq)) {
                        let m = telemetry::status_text(
                            Severity::Warning,
                            &format!("set current {seq}: {e}"),
                        );
                        self.broadcast(&m, out);
                    }
                }
            }
        }
    }

    /// A command from `sent` = (sender (system, component), COMMAND_LONG `confirmation`).
    ///
    /// Idempotence: the last accepted command, from anyone, is kept for
    /// [`DUPLICATE_WINDOW_MS`]. The same sender, command and parameters again with a
    /// `confirmation` equal to it (the same datagram twice, or MAVSDK's resend, which repeats
    /// the frame unchanged: MAVSDK `src/mavsdk/core/mavlink_command_sender.cpp`,
    /// `receive_timeout()`) or higher (a retransmission as the command protocol describes it:
    /// 0 first, counted up on each resend, mavlink.io `services/command.md`) gets its answer again without
    /// being carried out again. Anything else is carried out: a lower confirmation (a new
    /// request starts at 0), or any accepted command in between, from any sender.
    #[allow(clippy::too_many_arguments)]
    fn on_command(
        &mut self,
        link: usize,
        peer: SocketAddr,
        sent: ((u8, u8), u8),
        cmd: Cmd,
        now_ms: f64,
        stack: &mut FlightStack,
        out: &mut Vec<Outgoing>,
    ) {
        let (sender, confirmation) = sent;
        let key = cmd.key(sender);
        stack.journal(Record::Command {
            command: cmd.command as u16,
            params: [
                f64::from(cmd.p[0]),
                f64::from(cmd.p[1]),
                f64::from(cmd.p[2]),
                f64::from(cmd.p[3]),
                cmd.x,
                cmd.y,
                f64::from(cmd.z),
            ],
            target: (self.config.system_id, COMPONENT_ID),
            source: sender,
        });
        let replayed = self.last_command.as_mut().filter(|l| {
            l.key == key
                && confirmation >= l.confirmation
                && now_ms - l.at_ms <= DUPLICATE_WINDOW_MS
        });
        let result = match replayed {
            Some(l) => {
                l.confirmation = confirmation;
                tracing::info!(command = ?cmd.command, confirmation, "retransmission: answered again");
                l.result
            }
            None => {
                // A refusal is said once (STATUSTEXT), before its COMMAND_ACK.
                let r = match self.execute(link, peer, cmd, now_ms, stack, out) {
                    Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                    Err(refused) => {
                        self.say(&refused, out);
                        refused.result
                    }
                };
                // Requests for messages are answered every time; accepted actions only once.
                // A refusal changed nothing, so a repeat is judged again (it may succeed
                // now, e.g. after SYS_FAILURE_EN was set).
                // An accepted action replaces the last one: any other command accepted in
                // between, from anyone, makes an earlier one new again (land, hold, land lands).
                if r == MavResult::MAV_RESULT_ACCEPTED && !cmd.is_request() {
                    self.last_command = Some(LastCommand {
                        key,
                        confirmation,
                        result: r,
                        at_ms: now_ms,
                    });
                    if cmd.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
                        self.note_telemetry_peer(link, peer, false, now_ms);
                    }
                }
                tracing::info!(command = ?cmd.command, ?r, "command");
                r
            }
        };
        stack.journal(Record::Ack {
            command: cmd.command as u16,
            result: result as u8,
            target: sender,
        });
        let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: cmd.command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: sender.0,
            target_component: sender.1,
        });
        let o = self.reply(link, peer, &ack);
        out.push(o);
    }

    /// Say a refusal's text (if the flight stack has not said it already) on every link.
    fn say(&mut self, refused: &Refused, out: &mut Vec<Outgoing>) {
        if let Some(text) = &refused.text {
            self.broadcast(&telemetry::status_text(refused.severity, text), out);
        }
    }

    /// Carry out a command: Ok (ACCEPTED) or the refusal, with its text.
    #[allow(clippy::too_many_arguments)]
    fn execute(
        &mut self,
        link: usize,
        peer: SocketAddr,
        cmd: Cmd,
        now_ms: f64,
        stack: &mut FlightStack,
        out: &mut Vec<Outgoing>,
    ) -> Result<(), Refused> {
        let action = commands::decode(&cmd, &self.frame, stack)?;
        let what = commands::what(&cmd);
        // A flight-stack refusal with its text, unless the stack said why itself.
        let nav = |stack: &mut FlightStack, c: NavCommand| -> Result<(), Refused> {
            let (r, told) = stack.navigate_told(c);
            match r {
                Ok(()) => Ok(()),
                Err(e) => Refused::from_stack(&what, e, told).map_or(Ok(()), Err),
            }
        };
        match action {
            Action::Nav(NavCommand::Basic(Command::Arm)) if self.calibration.is_some() => {
                // PX4: "Arming denied: calibrating".
                Err(Refused::later(&what, "calibrating").warning())
            }
            Action::Nav(NavCommand::StartMission { first }) => {
                // PX4: "Mission start denied! No valid mission".
                if stack.mission_state() == MissionState::NoMission {
                    return Err(Refused::denied(&what, "no mission uploaded"));
                }
                nav(stack, NavCommand::StartMission { first }).map_err(|r| match (first, &r.text) {
                    (Some(seq), Some(_)) => {
                        Refused::denied(&what, format_args!("no item {seq} in the mission"))
                    }
                    _ => r,
                })
            }
            Action::Nav(c) => nav(stack, c),
            Action::SetCurrent(seq) => {
                // The navigator refuses only an item the mission does not have.
                nav(stack, NavCommand::SetCurrent(seq)).map_err(|r| match r.text {
                    Some(_) => Refused::denied(&what, format_args!("no item {seq} in the mission")),
                    None => r,
                })?;
                self.last_mission = None;
                Ok(())
            }
            Action::Reposition { speed_m_s, target } => {
                if let Some(speed) = speed_m_s {
                    nav(stack, NavCommand::ChangeSpeed(Some(speed)))?;
                }
                nav(
                    stack,
                    NavCommand::Reposition {
                        north_east_m: target.north_east_m,
                        down_m: target.down_m,
                    },
                )
            }
            Action::Accept => Ok(()),
            Action::RequestMessage(id) => {
                let Some(msgs) = self.message_by_id(id, stack) else {
                    return Err(Refused::request_denied(
                        &what,
                        format_args!("message {id} not sent"),
                    ));
                };
                for m in msgs {
                    let o = self.reply(link, peer, &m);
                    out.push(o);
                }
                Ok(())
            }
            Action::AutopilotVersion => {
                let m = telemetry::autopilot_version(self.config.system_id);
                let o = self.reply(link, peer, &m);
                out.push(o);
                Ok(())
            }
            Action::HomePosition => {
                let snap = Snapshot::take(stack);
                let m = telemetry::home_position(&snap, &self.frame);
                let o = self.reply(link, peer, &m);
                out.push(o);
                Ok(())
            }
            Action::SetInterval {
                stream,
                interval_us,
            } => {
                if let Some(l) = self.links.get_mut(link) {
                    l.schedule.set_interval(stream, interval_us, 0.0);
                }
                Ok(())
            }
            Action::InjectFailure(sensor, mode) => {
                stack.inject_failure(sensor, mode);
                let text = format!("failure injected: {sensor:?} {mode:?}");
                self.broadcast(&telemetry::status_text(Severity::Warning, &text), out);
                Ok(())
            }
            Action::Calibrate(request) => self.calibrate(request, now_ms, out),
            Action::SetHome(home) => {
                stack.set_home(home);
                Ok(())
            }
            Action::Pause => nav(stack, NavCommand::SetMode(Mode::Hold)),
            Action::Continue => {
                if commands::resume(stack.mission_state(), &what)? {
                    nav(stack, NavCommand::SetMode(Mode::Mission))?;
                }
                Ok(())
            }
        }
    }

    /// Start or cancel a simulated calibration ([`calibration`]): one at a time (PX4:
    /// TEMPORARILY_REJECTED while one runs); a cancel with none running is accepted.
    fn calibrate(
        &mut self,
        request: calibration::Request,
        now_ms: f64,
        out: &mut Vec<Outgoing>,
    ) -> Result<(), Refused> {
        match request {
            calibration::Request::Start(sensor) => {
                if let Some(running) = &self.calibration {
                    let why = format_args!("{} calibration running", running.sensor().name());
                    return Err(Refused::later("Calibration", why).warning());
                }
                self.calibration = Some(Calibration::start(sensor, now_ms));
            }
            calibration::Request::Cancel => {
                if let Some(c) = self.calibration.take() {
                    let (severity, text) = c.cancel();
                    self.broadcast(&telemetry::status_text(severity, &text), out);
                    self.calibration_ended();
                }
            }
        }
        Ok(())
    }

    /// Say the running calibration's texts that are due; forget it once it is done.
    fn poll_calibration(&mut self, now_ms: f64, out: &mut Vec<Outgoing>) {
        let Some(c) = self.calibration.as_mut() else {
            return;
        };
        let texts = c.poll(now_ms);
        let done = c.is_done();
        for (severity, text) in texts {
            self.broadcast(&telemetry::status_text(severity, &text), out);
        }
        if done {
            self.calibration = None;
            self.calibration_ended();
        }
    }

    /// A calibration ended: the same calibration asked again is a new one, not a
    /// retransmission to answer from the duplicate window.
    fn calibration_ended(&mut self) {
        if self
            .last_command
            .is_some_and(|l| l.key.command() == MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION as u16)
        {
            self.last_command = None;
        }
    }

    /// The messages REQUEST_MESSAGE can ask for.
    fn message_by_id(&self, id: u32, stack: &FlightStack) -> Option<Vec<MavMessage>> {
        if id == AUTOPILOT_VERSION_DATA::ID {
            return Some(vec![telemetry::autopilot_version(self.config.system_id)]);
        }
        let snap = Snapshot::take(stack);
        let stream = Stream::from_message_id(id)?;
        Some(self.stream_messages(stream, &snap))
    }

    fn stream_messages(&self, stream: Stream, snap: &Snapshot) -> Vec<MavMessage> {
        let plan = self.missions.plan(PlanKind::Mission);
        match stream {
            Stream::SysStatus => vec![telemetry::sys_status(snap)],
            Stream::Attitude => telemetry::attitude(snap).into_iter().collect(),
            Stream::AttitudeQuaternion => {
                telemetry::attitude_quaternion(snap).into_iter().collect()
            }
            Stream::LocalPosition => telemetry::local_position(snap).into_iter().collect(),
            Stream::GlobalPosition => telemetry::global_position(snap, &self.frame)
                .into_iter()
                .collect(),
            Stream::MissionCurrent => vec![telemetry::mission_current(
                snap,
                plan.items.len().min(usize::from(u16::MAX)) as u16,
                plan.id,
            )],
            Stream::Battery => vec![telemetry::battery_status(snap)],
            Stream::Home => vec![telemetry::home_position(snap, &self.frame)],
            Stream::ExtendedSysState => vec![telemetry::extended_sys_state(snap)],
            Stream::Gains => telemetry::gains(snap),
            Stream::PositionTarget => telemetry::position_target(snap).into_iter().collect(),
            Stream::PositionTargetGlobal => telemetry::position_target_global(snap, &self.frame)
                .into_iter()
                .collect(),
            Stream::AttitudeTarget => telemetry::attitude_target(snap).into_iter().collect(),
            Stream::GpsRaw => vec![telemetry::gps_raw_int(snap)],
            Stream::VfrHud => telemetry::vfr_hud(snap, &self.frame).into_iter().collect(),
            Stream::Altitude => telemetry::altitude(snap, &self.frame).into_iter().collect(),
            Stream::HighresImu => telemetry::highres_imu(snap, None).into_iter().collect(),
            Stream::ScaledImu => telemetry::scaled_imu(snap).into_iter().collect(),
            Stream::EstimatorStatus => telemetry::estimator_status(snap).into_iter().collect(),
            Stream::Vibration => telemetry::vibration(snap).into_iter().collect(),
            Stream::ServoOutput => vec![telemetry::servo_output_raw(snap)],
            Stream::ActuatorOutput => vec![telemetry::actuator_output_status(snap)],
            Stream::Odometry => telemetry::odometry(snap).into_iter().collect(),
            Stream::UtmGlobalPosition => telemetry::utm_global_position(snap, &self.frame)
                .into_iter()
                .collect(),
        }
    }

    /// A stream's messages for `link`'s schedule: as [`Self::stream_messages`], except that
    /// HIGHRES_IMU flags only the samples that came since this link's previous one.
    fn scheduled_messages(
        &mut self,
        link: usize,
        stream: Stream,
        snap: &Snapshot,
    ) -> Vec<MavMessage> {
        match (stream, self.links.get_mut(link)) {
            (Stream::HighresImu, Some(l)) => {
                let since = l.highres_imu_us;
                let msg = telemetry::highres_imu(snap, since);
                if msg.is_some() {
                    l.highres_imu_us = snap.readings.imu.map(|i| i.time_us);
                }
                msg.into_iter().collect()
            }
            _ => self.stream_messages(stream, snap),
        }
    }

    /// Whether something is paced per tick ([`TICK_MS`]) or has a timeout to watch.
    fn busy(&self) -> bool {
        !self.param_lists.is_empty()
            || self.calibration.is_some()
            || self.logs.is_busy()
            || self.ftp.is_busy()
            || self.missions.is_busy()
    }

    /// When [`Self::on_tick`] next has something to do, ms (called after it at `now_ms`):
    /// the next tick ([`TICK_MS`]) while something paced per tick runs, else the next
    /// heartbeat, stream or heartbeat peer's expiry. What the flight stack says by itself
    /// (events, a new mode or phase: [`FlightStack::link_watch`]) is woken by the lockstep
    /// loop, and a received frame is followed by a tick within [`TICK_MS`] by the caller.
    pub fn next_tick_ms(&self, now_ms: f64) -> f64 {
        if self.busy() {
            return now_ms + TICK_MS as f64;
        }
        let mut next = self.next_heartbeat_ms;
        for l in &self.links {
            if let Some(t) = l.schedule.next_due_ms() {
                next = next.min(t);
            }
            for p in l.peers.iter().filter(|p| !p.requested) {
                if let Some(t) = p.heartbeat_ms {
                    // Expired once strictly more than HEARTBEAT_PEER_MS have passed.
                    next = next.min(t + HEARTBEAT_PEER_MS + 1.0);
                }
            }
        }
        next.max(now_ms)
    }

    /// Everything due at `now_ms`: heartbeats (1 Hz, and at once on a mode, arming or
    /// failsafe change), the streams of each link, the navigator's and the failsafes' events
    /// and mission re-requests.
    pub fn on_tick(&mut self, now_ms: f64, stack: &mut FlightStack) -> Vec<Outgoing> {
        let mut out = Vec::new();
        self.expire_telemetry_peers(now_ms);
        self.poll_calibration(now_ms, &mut out);
        let ftp_replies = self.ftp.poll(now_ms as u64);
        self.ftp_replies(ftp_replies, &mut out);
        // Mission upload re-requests, to the uploader's own address.
        for r in self.missions.poll(now_ms as u64) {
            let o = self.reply(r.link, r.addr, &r.msg);
            out.push(o);
        }
        self.after_mission_events(stack, &mut out);
        // Log download: LOG_ENTRY / LOG_DATA, a bounded number per link and tick.
        for r in self.logs.poll() {
            for batch in r.messages.chunks(FRAMES_PER_DATAGRAM) {
                let mut bytes = Vec::new();
                for m in batch {
                    self.encoder.encode_into(m, &mut bytes);
                }
                let dest = Dest::To(r.peer);
                out.push(Outgoing {
                    link: r.link,
                    dest,
                    bytes,
                });
            }
        }

        let events = stack.take_events();
        let snap = Snapshot::take(stack);
        let hb_key = (snap.phase, snap.mode, telemetry::system_status(&snap) as u8);
        if now_ms >= self.next_heartbeat_ms || self.last_heartbeat != Some(hb_key) {
            self.next_heartbeat_ms = now_ms + 1000.0;
            self.last_heartbeat = Some(hb_key);
            self.broadcast(&telemetry::heartbeat(&snap), &mut out);
        }
        for e in events {
            match e {
                NavEvent::ItemReached(seq) => {
                    stack.journal(Record::Reached(seq));
                    self.broadcast(&telemetry::item_reached(seq), &mut out);
                }
                NavEvent::CurrentChanged(_) => self.last_mission = None,
                NavEvent::ModeChanged(_) => {}
                NavEvent::Text(sev, text) => {
                    self.broadcast(&telemetry::status_text(sev, &text), &mut out);
                }
            }
        }
        // MISSION_CURRENT and HOME_POSITION at once when they change.
        let plan = self.missions.plan(PlanKind::Mission);
        let mission_key = (
            snap.mission_current,
            plan.items.len() as u16,
            plan.id,
            snap.mission_state as u8,
        );
        let mut forced = Vec::new();
        if self.last_mission != Some(mission_key) {
            self.last_mission = Some(mission_key);
            forced.push(Stream::MissionCurrent);
        }
        // The landed state at once when it changes: MAVSDK's in_air() reads only this
        // message, and asks for it at 1 Hz, less often than a fast simulation lands.
        if self.last_phase != Some(snap.phase) {
            self.last_phase = Some(snap.phase);
            forced.push(Stream::ExtendedSysState);
        }
        if self.last_home != Some(snap.home_ned_m) {
            self.last_home = Some(snap.home_ned_m);
            forced.push(Stream::Home);
        }
        for stream in forced {
            for m in self.stream_messages(stream, &snap) {
                self.broadcast(&m, &mut out);
            }
        }
        for link in 0..self.links.len() {
            let due = self.links[link].schedule.due(now_ms);
            let mut bytes = Vec::new();
            for stream in due {
                for m in self.scheduled_messages(link, stream, &snap) {
                    self.encoder.encode_into(&m, &mut bytes);
                }
            }
            if !bytes.is_empty() {
                out.push(Outgoing {
                    link,
                    dest: Dest::Broadcast,
                    bytes,
                });
            }
        }
        // Parameter lists after the telemetry: they are paced, the streams come first.
        self.poll_param_lists(stack, &mut out);
        self.journal_texts(stack);
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::flight::navigator::{MissionItem, NavItem};
    use crate::flight::sensors::{BaroSample, GpsSample, ImuSample, RangeSample, SensorFrame};
    use crate::flight::stack::StackConfig;
    use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage, MavSeverity};

    const GCS: (u8, u8) = (255, 190);
    /// REQUEST_MESSAGE's parameters asking for AUTOPILOT_VERSION.
    const REQUEST_VERSION: [f32; 7] = [
        AUTOPILOT_VERSION_DATA::ID as f32,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ];

    fn stack() -> FlightStack {
        let path = std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        ));
        FlightStack::new(StackConfig::load(path).unwrap())
    }

    fn service(stack: &FlightStack) -> Service {
        let a: SocketAddr = "127.0.0.1:1".parse().unwrap();
        Service::new(
            ServiceConfig {
                system_id: 1,
                links: vec![LinkSpec {
                    name: "gcs",
                    bind: a,
                    remote: a,
                    profile: LinkProfile::Normal,
                }],
                params_file: None,
                log_dir: None,
                data_dir: None,
            },
            stack,
        )
    }

    fn frame(msg: &MavMessage) -> Vec<u8> {
        datagram_from(GCS, std::slice::from_ref(msg))
    }

    fn long(command: MavCmd, p: [f32; 7], target: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(commands::long_data(command, p, target))
    }

    fn replies(out: &[Outgoing]) -> Vec<MavMessage> {
        out.iter()
            .flat_map(|o| decode_datagram(&o.bytes))
            .filter_map(|i| match i {
                Inbound::Message(_, m) => Some(m),
                _ => None,
            })
            .collect()
    }

    fn ack_of(out: &[Outgoing]) -> Option<(MavCmd, MavResult, (u8, u8))> {
        replies(out).into_iter().find_map(|m| match m {
            MavMessage::COMMAND_ACK(a) => {
                Some((a.command, a.result, (a.target_system, a.target_component)))
            }
            _ => None,
        })
    }

    fn send(s: &mut Service, st: &mut FlightStack, msg: &MavMessage, t: f64) -> Vec<Outgoing> {
        let peer: SocketAddr = "127.0.0.1:2".parse().unwrap();
        s.on_datagram(0, peer, &frame(msg), t, st)
    }

    #[test]
    fn a_command_is_acked_to_its_sender_and_a_duplicate_gets_the_same_answer() {
        let mut st = stack();
        let mut s = service(&st);
        // Disarmed on the ground: a landing is refused.
        let land = long(MavCmd::MAV_CMD_NAV_LAND, [f32::NAN; 7], 0);
        let out = send(&mut s, &mut st, &land, 0.0);
        assert_eq!(
            ack_of(&out),
            Some((MavCmd::MAV_CMD_NAV_LAND, MavResult::MAV_RESULT_DENIED, GCS))
        );
        // The same command again within the window: the same answer.
        let out = send(&mut s, &mut st, &land, 500.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_DENIED)
        );
    }

    #[test]
    fn a_command_repeated_after_another_one_is_carried_out_again() {
        let mut st = stack();
        let mut s = service(&st);
        let mode = |sub: f32| {
            long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, 4.0, sub, f32::NAN, f32::NAN, f32::NAN, f32::NAN],
                0,
            )
        };
        let accepted = Some(MavResult::MAV_RESULT_ACCEPTED);
        // Takeoff (4/2), Hold (4/3), Takeoff again, all within the duplicate window.
        for (t, sub, want) in [
            (0.0, 2.0, Mode::Takeoff),
            (200.0, 3.0, Mode::Hold),
            (400.0, 2.0, Mode::Takeoff),
        ] {
            let out = send(&mut s, &mut st, &mode(sub), t);
            assert_eq!(ack_of(&out).map(|a| a.1), accepted, "4/{sub} at {t} ms");
            assert_eq!(st.mode(), want, "4/{sub} at {t} ms");
        }
        // A true retransmission (nothing else in between) is still answered, not redone.
        let out = send(&mut s, &mut st, &mode(2.0), 600.0);
        assert_eq!(ack_of(&out).map(|a| a.1), accepted);
    }

    /// One datagram of `msgs` from `sender` at `peer`.
    fn datagram_from(sender: (u8, u8), msgs: &[MavMessage]) -> Vec<u8> {
        let mut buf = Vec::new();
        for msg in msgs {
            let header = MavHeader {
                system_id: sender.0.into(),
                component_id: sender.1,
                sequence: 0,
            };
            mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
        }
        buf
    }

    fn long_confirmed(command: MavCmd, p: [f32; 7], confirmation: u8) -> MavMessage {
        let mut c = commands::long_data(command, p, 0);
        c.confirmation = confirmation;
        MavMessage::COMMAND_LONG(c)
    }

    fn px4_mode(sub: f32, confirmation: u8) -> MavMessage {
        let n = f32::NAN;
        long_confirmed(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [1.0, 4.0, sub, n, n, n, n],
            confirmation,
        )
    }

    #[test]
    fn a_command_repeated_after_another_senders_command_is_carried_out_again() {
        let mut st = stack();
        let mut s = service(&st);
        let a: SocketAddr = "127.0.0.1:2".parse().unwrap();
        let b: SocketAddr = "127.0.0.1:3".parse().unwrap();
        // A: takeoff (4/2); B: hold (4/3); A: takeoff again, all within the window. The
        // second takeoff is a new request (an accepted command came in between).
        for (peer, sender, sub, want) in [
            (a, GCS, 2.0, Mode::Takeoff),
            (b, (254, 190), 3.0, Mode::Hold),
            (a, GCS, 2.0, Mode::Takeoff),
        ] {
            let out = s.on_datagram(
                0,
                peer,
                &datagram_from(sender, &[px4_mode(sub, 0)]),
                100.0,
                &mut st,
            );
            assert_eq!(
                ack_of(&out),
                Some((
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    MavResult::MAV_RESULT_ACCEPTED,
                    sender
                ))
            );
            assert_eq!(st.mode(), want, "4/{sub} from {sender:?}");
        }
    }

    #[test]
    fn a_retransmission_is_answered_not_redone_and_a_new_request_is_carried_out() {
        let mut st = stack();
        let mut s = service(&st);
        let accepted = Some(MavResult::MAV_RESULT_ACCEPTED);
        let hold = |c| px4_mode(3.0, c);
        assert_eq!(
            ack_of(&send(&mut s, &mut st, &hold(0), 0.0)).map(|a| a.1),
            accepted
        );
        assert_eq!(st.mode(), Mode::Hold);
        // The mode moves without a command (as a failsafe would move it).
        st.navigate(NavCommand::SetMode(Mode::Takeoff)).unwrap();
        // Retransmissions (confirmation 1, 2) and a duplicate of one: answered, not redone.
        for (t, c) in [(300.0, 1), (600.0, 2), (700.0, 2)] {
            assert_eq!(
                ack_of(&send(&mut s, &mut st, &hold(c), t)).map(|a| a.1),
                accepted
            );
            assert_eq!(st.mode(), Mode::Takeoff, "confirmation {c} at {t} ms");
        }
        // A new request (confirmation 0 again): carried out.
        assert_eq!(
            ack_of(&send(&mut s, &mut st, &hold(0), 900.0)).map(|a| a.1),
            accepted
        );
        assert_eq!(st.mode(), Mode::Hold);
        // After the window a retransmission is carried out too.
        st.navigate(NavCommand::SetMode(Mode::Takeoff)).unwrap();
        assert_eq!(
            ack_of(&send(&mut s, &mut st, &hold(1), 4000.0)).map(|a| a.1),
            accepted
        );
        assert_eq!(st.mode(), Mode::Hold);
    }

    fn param_values(out: &[Outgoing]) -> Vec<(SocketAddr, u16)> {
        out.iter()
            .filter_map(|o| {
                let Dest::To(peer) = o.dest else { return None };
                let v: Vec<u16> = decode_datagram(&o.bytes)
                    .into_iter()
                    .filter_map(|f| match f {
                        Inbound::Message(_, MavMessage::PARAM_VALUE(p)) => Some(p.param_index),
                        _ => None,
                    })
                    .collect();
                Some(v.into_iter().map(move |i| (peer, i)))
            })
            .flatten()
            .collect()
    }

    #[test]
    fn between_due_messages_the_links_sleep_and_a_param_list_ticks_every_2_ms() {
        let mut st = stack();
        let mut s = service(&st);
        // The first tick: the heartbeat and every stream (all due at 0).
        s.on_tick(0.0, &mut st);
        // GCS profile: ATTITUDE at 15 Hz is the fastest stream, next due at 66.7 ms.
        let next = s.next_tick_ms(0.0);
        assert!((next - 1000.0 / 15.0).abs() < 1e-9, "{next}");
        // Over 1 s of ticks only when due, GPS_RAW_INT keeps its 5 Hz and the heartbeat its
        // 1 Hz (ATTITUDE needs an estimate: none without steps).
        let (mut t, mut ticks, mut gps, mut heartbeats) = (next, 0, 0, 0);
        while t < 1000.0 {
            let msgs = replies(&s.on_tick(t, &mut st));
            ticks += 1;
            gps += msgs
                .iter()
                .filter(|m| matches!(m, MavMessage::GPS_RAW_INT(_)))
                .count();
            heartbeats += msgs
                .iter()
                .filter(|m| matches!(m, MavMessage::HEARTBEAT(_)))
                .count();
            t = s.next_tick_ms(t);
        }
        assert_eq!(gps, 4, "GPS_RAW_INT at 200, 400, 600 and 800 ms");
        assert_eq!(heartbeats, 0, "the next heartbeat is at 1000 ms");
        assert!(ticks <= 40, "{ticks} ticks in 1 s, not 500");
        // A parameter list is paced per 2 ms tick: the links tick every 2 ms until it is sent.
        let list =
            MavMessage::PARAM_REQUEST_LIST(mavlink::dialects::common::PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
            });
        let a: SocketAddr = "127.0.0.1:2".parse().unwrap();
        s.on_datagram(0, a, &frame(&list), t, &mut st);
        assert_eq!(s.next_tick_ms(t), t + TICK_MS as f64);
        let mut values = 0;
        while s.next_tick_ms(t) == t + TICK_MS as f64 {
            t += TICK_MS as f64;
            values += param_values(&s.on_tick(t, &mut st)).len();
        }
        assert_eq!(values, usize::from(ParamTable::count()));
        assert!(s.next_tick_ms(t) > t + TICK_MS as f64);
    }

    #[test]
    fn a_flood_of_param_lists_from_one_peer_is_one_paced_list() {
        let mut st = stack();
        let mut s = service(&st);
        let a: SocketAddr = "127.0.0.1:2".parse().unwrap();
        let b: SocketAddr = "127.0.0.1:3".parse().unwrap();
        let list =
            MavMessage::PARAM_REQUEST_LIST(mavlink::dialects::common::PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
            });
        let flood = datagram_from(GCS, &vec![list.clone(); 64]);
        assert_eq!(flood.len(), 896);
        // Nothing is answered at once: the list goes out on the ticks.
        let out = s.on_datagram(0, a, &flood, 0.0, &mut st);
        assert!(param_values(&out).is_empty());
        let count = ParamTable::count();
        let mut sent = Vec::new();
        let mut t = 0.0;
        let mut max_per_tick = 0;
        for k in 0..200 {
            t += 2.0;
            let v = param_values(&s.on_tick(t, &mut st));
            max_per_tick = max_per_tick.max(v.len());
            sent.extend(v);
            // Halfway through, the same peer asks again and another peer asks once.
            if k == 5 {
                s.on_datagram(0, a, &flood, t, &mut st);
                s.on_datagram(
                    0,
                    b,
                    &datagram_from((254, 190), std::slice::from_ref(&list)),
                    t,
                    &mut st,
                );
            }
        }
        assert_eq!(max_per_tick, 2 * usize::from(PARAMS_PER_TICK));
        let to_a: Vec<u16> = sent
            .iter()
            .filter(|(p, _)| *p == a)
            .map(|(_, i)| *i)
            .collect();
        let to_b: Vec<u16> = sent
            .iter()
            .filter(|(p, _)| *p == b)
            .map(|(_, i)| *i)
            .collect();
        // A: the first 6 ticks' values, then one whole list from there (merged, not added).
        let first = 6 * usize::from(PARAMS_PER_TICK);
        assert_eq!(to_a.len(), first + usize::from(count));
        let mut after: Vec<u16> = to_a[first..].to_vec();
        after.sort_unstable();
        assert_eq!(after, (0..count).collect::<Vec<_>>());
        // B: one whole list in order.
        assert_eq!(to_b, (0..count).collect::<Vec<_>>());
    }

    #[test]
    fn broadcasts_go_to_heartbeat_and_stream_peers_not_to_a_sender_of_requests() {
        let mut st = stack();
        let mut s = service(&st);
        let peer = |p: u16| -> SocketAddr { SocketAddr::from(([127, 0, 0, 1], p)) };
        let hb = MavMessage::HEARTBEAT(mavlink::dialects::common::HEARTBEAT_DATA {
            mavtype: MavType::MAV_TYPE_GCS,
            ..mavlink::dialects::common::HEARTBEAT_DATA::DEFAULT
        });
        let read = long(MavCmd::MAV_CMD_REQUEST_MESSAGE, REQUEST_VERSION, 0);
        s.on_datagram(
            0,
            peer(10),
            &datagram_from(GCS, std::slice::from_ref(&hb)),
            0.0,
            &mut st,
        );
        s.on_datagram(
            0,
            peer(11),
            &datagram_from((254, 190), std::slice::from_ref(&hb)),
            0.0,
            &mut st,
        );
        s.on_datagram(
            0,
            peer(12),
            &datagram_from((200, 1), &[read]),
            10.0,
            &mut st,
        );
        s.on_datagram(
            0,
            peer(13),
            &datagram_from((201, 1), &[interval(105.0, 20_000.0)]),
            10.0,
            &mut st,
        );
        let mut peers: Vec<SocketAddr> = s.telemetry_peers(0).collect();
        peers.sort();
        assert_eq!(peers, vec![peer(10), peer(11), peer(13)]);
        assert_eq!(s.last_peer(0), Some(peer(13)));
        // Heartbeats stop: dropped 5 s later; the stream requester stays.
        s.on_datagram(
            0,
            peer(11),
            &datagram_from((254, 190), std::slice::from_ref(&hb)),
            4000.0,
            &mut st,
        );
        s.on_tick(5500.0, &mut st);
        let mut peers: Vec<SocketAddr> = s.telemetry_peers(0).collect();
        peers.sort();
        assert_eq!(peers, vec![peer(11), peer(13)]);
        // At most TELEMETRY_PEERS: the least recently heard makes room.
        for p in 0..20u16 {
            let t = 5600.0 + f64::from(p);
            s.on_datagram(
                0,
                peer(100 + p),
                &datagram_from((1, 1), std::slice::from_ref(&hb)),
                t,
                &mut st,
            );
        }
        let peers: Vec<SocketAddr> = s.telemetry_peers(0).collect();
        assert_eq!(peers.len(), TELEMETRY_PEERS);
        assert!(peers.contains(&peer(119)) && !peers.contains(&peer(11)));
    }

    #[test]
    fn commands_for_another_system_are_ignored_and_target_zero_is_for_us() {
        let mut st = stack();
        let mut s = service(&st);
        let req = |target| long(MavCmd::MAV_CMD_REQUEST_MESSAGE, REQUEST_VERSION, target);
        assert!(ack_of(&send(&mut s, &mut st, &req(7), 0.0)).is_none());
        let out = send(&mut s, &mut st, &req(0), 0.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        let version = replies(&out).into_iter().find_map(|m| match m {
            MavMessage::AUTOPILOT_VERSION(v) => Some(v),
            _ => None,
        });
        let caps = version.expect("AUTOPILOT_VERSION").capabilities;
        use mavlink::dialects::common::MavProtocolCapability as C;
        for c in [
            C::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
            C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
            C::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
            C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        ] {
            assert!(caps.contains(c), "{caps:?}");
        }
    }

    #[test]
    fn commands_are_served_only_for_our_system_or_zero_and_our_component_or_zero() {
        let mut st = stack();
        let mut s = service(&st);
        for (ts, tc, served) in [
            (1, 1, true),
            (1, 0, true),
            (0, 0, true),
            (0, 1, true),
            (2, 1, false),
            (255, 0, false),
            (1, 190, false),
            (0, 100, false),
        ] {
            let MavMessage::COMMAND_LONG(mut c) =
                long(MavCmd::MAV_CMD_REQUEST_MESSAGE, REQUEST_VERSION, ts)
            else {
                unreachable!()
            };
            c.target_component = tc;
            let out = send(&mut s, &mut st, &MavMessage::COMMAND_LONG(c), 0.0);
            assert_eq!(ack_of(&out).is_some(), served, "target {ts}/{tc}");
            assert_eq!(out.is_empty(), !served, "target {ts}/{tc}");
        }
        // A command id the dialect does not know, for system 2: no UNSUPPORTED answer.
        use mavlink::Message as _;
        let mut payload = vec![0u8; 33];
        payload[28..30].copy_from_slice(&42424u16.to_le_bytes());
        payload[30] = 2;
        let mut f = vec![
            0xFD,
            33,
            0,
            0,
            0,
            GCS.0,
            GCS.1,
            COMMAND_LONG_DATA::ID as u8,
            0,
            0,
        ];
        f.extend_from_slice(&payload);
        let crc = mavlink::calculate_crc(&f[1..], MavMessage::extra_crc(COMMAND_LONG_DATA::ID));
        f.extend_from_slice(&crc.to_le_bytes());
        let peer: SocketAddr = "127.0.0.1:2".parse().unwrap();
        assert!(s.on_datagram(0, peer, &f, 0.0, &mut st).is_empty());
        f[10 + 30] = 1;
        let crc = mavlink::calculate_crc(&f[1..43], MavMessage::extra_crc(COMMAND_LONG_DATA::ID));
        f[43..].copy_from_slice(&crc.to_le_bytes());
        // For us: UNSUPPORTED (an ACK the dialect cannot decode, its id unknown to it), and
        // said.
        let out = s.on_datagram(0, peer, &f, 0.0, &mut st);
        assert_eq!(out.len(), 2);
        let ack = out
            .iter()
            .find(|o| o.dest == Dest::To(peer))
            .expect("the ACK");
        assert_eq!(ack.bytes[7], 77, "COMMAND_ACK");
        assert_eq!(ack.bytes[12], MavResult::MAV_RESULT_UNSUPPORTED as u8);
        assert_eq!(
            texts(&out),
            [(
                MavSeverity::MAV_SEVERITY_INFO,
                "Command 42424 refused: unsupported".to_string()
            )]
        );
    }

    #[test]
    fn mission_mode_without_a_mission_is_denied_and_an_unknown_px4_mode_too() {
        let mut st = stack();
        let mut s = service(&st);
        let mode = |main: f32, sub: f32| {
            long(
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, main, sub, 0.0, 0.0, 0.0, 0.0],
                1,
            )
        };
        let out = send(&mut s, &mut st, &mode(4.0, 4.0), 0.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_DENIED)
        );
        let out = send(&mut s, &mut st, &mode(7.0, 0.0), 10.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_DENIED)
        );
        // Hold is always possible; pymavlink's set_mode sends param1 = 29.
        let hold = long(
            MavCmd::MAV_CMD_DO_SET_MODE,
            [29.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0],
            1,
        );
        let out = send(&mut s, &mut st, &hold, 20.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
    }

    #[test]
    fn a_known_command_we_do_not_fly_is_unsupported() {
        let mut st = stack();
        let mut s = service(&st);
        let servo = long(MavCmd::MAV_CMD_DO_SET_SERVO, [1.0; 7], 1);
        let out = send(&mut s, &mut st, &servo, 0.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_UNSUPPORTED)
        );
    }

    #[test]
    fn set_message_interval_of_an_unknown_stream_is_denied() {
        let mut st = stack();
        let mut s = service(&st);
        let set = |id: f32| {
            long(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [id, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                1,
            )
        };
        assert_eq!(
            ack_of(&send(&mut s, &mut st, &set(9999.0), 0.0)).map(|a| a.1),
            Some(MavResult::MAV_RESULT_DENIED)
        );
        assert_eq!(
            ack_of(&send(&mut s, &mut st, &set(30.0), 1.0)).map(|a| a.1),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
    }

    #[test]
    fn the_first_tick_sends_a_heartbeat_home_and_mission_state() {
        let mut st = stack();
        let mut s = service(&st);
        let msgs = replies(&s.on_tick(0.0, &mut st));
        assert!(msgs.iter().any(|m| matches!(m, MavMessage::HEARTBEAT(_))));
        assert!(
            msgs.iter()
                .any(|m| matches!(m, MavMessage::HOME_POSITION(_)))
        );
        let mc = msgs.iter().find_map(|m| match m {
            MavMessage::MISSION_CURRENT(c) => Some(c.clone()),
            _ => None,
        });
        assert_eq!(
            mc.map(|c| c.mission_state),
            Some(mavlink::dialects::common::MissionState::MISSION_STATE_NO_MISSION)
        );
    }

    /// The message ids of the streams added for issue 16.
    const NEW_STREAMS: [u32; 11] = [24, 26, 36, 74, 105, 141, 230, 241, 331, 340, 375];

    /// Step `st` on the resting frames `from..to` (5 ms each).
    fn rest(st: &mut FlightStack, from: u64, to: u64) {
        for k in from..to {
            st.step(&crate::flight::sensors::resting_frame(k, true), k * 5000);
        }
    }

    #[test]
    fn request_message_answers_each_new_stream_with_its_message() {
        use mavlink::Message as _;
        let mut st = stack();
        rest(&mut st, 0, 400);
        let mut s = service(&st);
        for id in NEW_STREAMS {
            let mut p = [0.0; 7];
            p[0] = id as f32;
            let out = send(
                &mut s,
                &mut st,
                &long(MavCmd::MAV_CMD_REQUEST_MESSAGE, p, 1),
                0.0,
            );
            assert_eq!(
                ack_of(&out).map(|a| a.1),
                Some(MavResult::MAV_RESULT_ACCEPTED),
                "{id}"
            );
            let got: Vec<u32> = replies(&out).iter().map(|m| m.message_id()).collect();
            assert!(got.contains(&id), "REQUEST_MESSAGE {id}: got {got:?}");
        }
    }

    /// The simulated times (µs) of the HIGHRES_IMU messages on the link from `from_ms` to
    /// `to_ms` of one clock: the stack stepped every 5 ms, the links ticked every 2 ms (as
    /// `gcs::run` does), wall time = simulated time.
    fn highres_times(s: &mut Service, st: &mut FlightStack, from_ms: u64, to_ms: u64) -> Vec<u64> {
        let mut times = Vec::new();
        for ms in from_ms..to_ms {
            if ms % 5 == 0 {
                rest(st, ms / 5, ms / 5 + 1);
            }
            if ms % 2 == 0 {
                for m in replies(&s.on_tick(ms as f64, st)) {
                    if let MavMessage::HIGHRES_IMU(h) = m {
                        times.push(h.time_usec);
                    }
                }
            }
        }
        times
    }

    /// SET_MESSAGE_INTERVAL of message `id` to `interval_us` (−1 off, 0 default).
    fn interval(id: f32, interval_us: f32) -> MavMessage {
        let p = [id, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
        long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p, 1)
    }

    #[test]
    fn set_message_interval_105_at_50_hz_streams_highres_imu_at_50_hz_of_simulated_time() {
        // GIVEN the GCS link, PX4's normal profile: HIGHRES_IMU is off
        let mut st = stack();
        let mut s = service(&st);
        assert!(highres_times(&mut s, &mut st, 0, 2000).is_empty());
        // WHEN a client asks for it at 20 000 µs (MAVSDK's set_rate_imu(50))
        let out = send(&mut s, &mut st, &interval(105.0, 20_000.0), 2000.0);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_ACCEPTED)
        );
        // THEN 10 s bring 500 of them, 20 ms of simulated time apart
        let times = highres_times(&mut s, &mut st, 2000, 12_000);
        assert!(
            (499..=501).contains(&times.len()),
            "{} in 10 s",
            times.len()
        );
        let gaps: Vec<u64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        assert!(gaps.iter().all(|&g| g == 20_000), "gaps {:?}", &gaps[..10]);
        // AND −1 turns it off again
        send(&mut s, &mut st, &interval(105.0, -1.0), 12_000.0);
        assert!(highres_times(&mut s, &mut st, 12_000, 13_000).is_empty());
    }

    #[test]
    fn the_new_streams_are_off_on_the_gcs_link_unless_px4_streams_them_in_normal_mode() {
        let normal = Schedule::new(LinkProfile::Normal);
        let onboard = Schedule::new(LinkProfile::Onboard);
        let rates: Vec<(u32, f64, f64)> = NEW_STREAMS
            .iter()
            .filter_map(|&id| Stream::from_message_id(id))
            .map(|st| {
                let hz = |s: &Schedule| (s.rate_hz(st) * 1e6).round() / 1e6;
                (st.message_id(), hz(&normal), hz(&onboard))
            })
            .collect();
        assert_eq!(
            rates,
            [
                (24, 5.0, 10.0),
                (26, 0.0, 0.0),
                (36, 1.0, 10.0),
                (74, 4.0, 10.0),
                (105, 0.0, 50.0),
                (141, 1.0, 10.0),
                (230, 0.5, 1.0),
                (241, 0.1, 0.5),
                (331, 0.0, 30.0),
                (340, 0.5, 0.0),
                (375, 0.0, 0.0),
            ]
        );
    }

    /// The STATUSTEXTs in `out`, with their severity.
    fn texts(out: &[Outgoing]) -> Said {
        replies(out)
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::STATUSTEXT(t) => {
                    let text = t.text.to_str().unwrap_or_default().to_string();
                    Some((t.severity, text))
                }
                _ => None,
            })
            .collect()
    }

    /// Send `msg` at `t` ms: its ACK's result and every STATUSTEXT it brings, with the next
    /// tick's (the flight stack's own texts go out on the tick).
    fn answer(
        s: &mut Service,
        st: &mut FlightStack,
        msg: &MavMessage,
        t: f64,
    ) -> (MavResult, Said) {
        let out = send(s, st, msg, t);
        let result = ack_of(&out).expect("an ACK").1;
        let mut said = texts(&out);
        said.extend(texts(&s.on_tick(t + 1.0, st)));
        (result, said)
    }

    fn cmd7(command: MavCmd, p: [f32; 7]) -> MavMessage {
        long(command, p, 1)
    }

    /// A COMMAND_LONG with param1 `v`, the others 0.
    fn p1(command: MavCmd, v: f32) -> MavMessage {
        cmd7(command, [v, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    const N: f32 = f32::NAN;
    const WARNING: MavSeverity = MavSeverity::MAV_SEVERITY_WARNING;
    const INFO: MavSeverity = MavSeverity::MAV_SEVERITY_INFO;

    /// Send `msg` at `t` ms: refused with `want`'s result and said once, as its text of its
    /// severity.
    fn assert_refused(
        s: &mut Service,
        st: &mut FlightStack,
        msg: &MavMessage,
        t: f64,
        want: (MavResult, MavSeverity, &str),
    ) {
        assert_eq!(
            answer(s, st, msg, t),
            (want.0, said(want.1, want.2)),
            "{msg:?}"
        );
    }

    /// STATUSTEXTs with their severity.
    type Said = Vec<(MavSeverity, String)>;

    fn said(severity: MavSeverity, text: &str) -> Said {
        vec![(severity, text.to_string())]
    }

    /// A sensor frame of the vehicle at rest on the ground at home, facing north (step `k`
    /// of 5 ms): IMU every step, magnetometer, baro, range, GPS at their usual rates.
    fn at_rest(k: u64, home: crate::flight::guidance::HomeConfig) -> SensorFrame {
        SensorFrame {
            time_us: k * 5000,
            imu: ImuSample {
                accel_frd_m_s2: [0.0, 0.0, -9.81],
                gyro_frd_rad_s: [0.0; 3],
            },
            mag_frd_gauss: (k % 2 == 0).then_some([0.21, 0.0, 0.43]),
            baro: (k % 4 == 0).then_some(BaroSample {
                pressure_pa: 101_325.0 - 11.6 * home.alt_amsl_m,
                pressure_alt_m: home.alt_amsl_m,
                temperature_c: 20.0,
            }),
            range: (k % 10 == 0).then_some(RangeSample {
                distance_m: 0.02,
                min_distance_m: 0.02,
                max_distance_m: 4.0,
            }),
            flow: None,
            gps: (k % 20 == 0).then_some(GpsSample {
                fix_type: 3,
                lat_deg: home.lat_deg,
                lon_deg: home.lon_deg,
                alt_amsl_m: home.alt_amsl_m,
                vel_ned_m_s: [0.0; 3],
                eph_m: 0.5,
                epv_m: 0.8,
                satellites: 10,
            }),
        }
    }

    /// A stack that has rested on the ground until its estimate is valid (it can arm).
    fn settled() -> FlightStack {
        let mut st = stack();
        let home = st.config().home;
        for k in 1..=4000 {
            st.step(&at_rest(k, home), k * 5000);
            if k > 200 && st.estimate().is_valid() {
                return st;
            }
        }
        panic!("no valid estimate after 20 s at rest");
    }

    /// Send `msg` at `t` ms: accepted.
    fn accept(s: &mut Service, st: &mut FlightStack, msg: &MavMessage, t: f64) {
        let out = send(s, st, msg, t);
        assert_eq!(
            ack_of(&out).map(|a| a.1),
            Some(MavResult::MAV_RESULT_ACCEPTED),
            "{msg:?}"
        );
    }

    fn arm(s: &mut Service, st: &mut FlightStack, t: f64) {
        let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        accept(s, st, &cmd7(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm), t);
    }

    #[test]
    fn flight_stack_refusals_on_the_ground_are_said_once_naming_the_command() {
        let mut st = stack();
        let mut s = service(&st);
        let denied = MavResult::MAV_RESULT_DENIED;
        let mode =
            |main: f32, sub: f32| cmd7(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, main, sub, N, N, N, N]);
        let cases: Vec<(MavMessage, MavResult, Said)> = vec![
            (
                cmd7(MavCmd::MAV_CMD_NAV_LAND, [N; 7]),
                denied,
                said(WARNING, "Land refused: not flying"),
            ),
            (
                cmd7(MavCmd::MAV_CMD_NAV_TAKEOFF, [N; 7]),
                denied,
                said(WARNING, "Takeoff refused: not armed"),
            ),
            (
                cmd7(MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH, [N; 7]),
                denied,
                said(WARNING, "Return refused: not flying"),
            ),
            (
                mode(4.0, 5.0),
                denied,
                said(WARNING, "Return mode refused: not flying"),
            ),
            (
                mode(4.0, 6.0),
                denied,
                said(WARNING, "Land mode refused: not flying"),
            ),
            (
                cmd7(MavCmd::MAV_CMD_DO_ORBIT, [1.0, N, N, N, N, N, N]),
                denied,
                said(WARNING, "Orbit refused: not flying"),
            ),
            // The navigator's and the stack's own texts, said once.
            (mode(4.0, 4.0), denied, said(WARNING, "no mission uploaded")),
            (
                cmd7(MavCmd::MAV_CMD_MISSION_START, [0.0; 7]),
                denied,
                said(WARNING, "Mission start refused: no mission uploaded"),
            ),
            (
                mode(6.0, 0.0),
                denied,
                said(WARNING, "Offboard refused: no setpoint stream"),
            ),
            (
                mode(3.0, 0.0),
                denied,
                said(WARNING, "Position mode refused: no manual control"),
            ),
            (
                cmd7(
                    MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                    [1.0, 6.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                ),
                denied,
                said(WARNING, "Speed refused: 6.0 m/s, limit 5.0 m/s"),
            ),
            // The navigator's refusal without a text: the link names it.
            (
                cmd7(
                    MavCmd::MAV_CMD_DO_CHANGE_SPEED,
                    [1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
                ),
                denied,
                said(WARNING, "Speed refused: parameter out of range"),
            ),
            (
                p1(MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT, 5.0),
                denied,
                said(WARNING, "Set current refused: no item 5 in the mission"),
            ),
            // Not yet: the estimator has not converged (the client tries again).
            (
                p1(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                said(INFO, "Arm refused: state estimate not valid"),
            ),
            (
                p1(MavCmd::MAV_CMD_REQUEST_MESSAGE, 397.0),
                denied,
                said(INFO, "Message request refused: message 397 not sent"),
            ),
            (
                p1(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 1.0),
                denied,
                said(WARNING, "Continue refused: no mission uploaded"),
            ),
            (
                p1(MavCmd::MAV_CMD_DO_GRIPPER, 1.0),
                MavResult::MAV_RESULT_FAILED,
                said(WARNING, "Gripper refused: the Mambo has no gripper"),
            ),
        ];
        for (i, (msg, result, want)) in cases.into_iter().enumerate() {
            let t = 100.0 * i as f64;
            assert_eq!(answer(&mut s, &mut st, &msg, t), (result, want), "{msg:?}");
        }
    }

    #[test]
    fn a_reposition_outside_the_geofence_is_refused_with_its_reason() {
        let mut st = stack();
        let mut cfg = st.config().clone();
        cfg.failsafe.fence_max_horizontal_m = 5.0;
        st.set_config(cfg);
        let mut s = service(&st);
        let home = st.config().home;
        let lat = home.lat_deg + (20.0 / 6_371_000.0_f64).to_degrees();
        let go = MavMessage::COMMAND_INT(mavlink::dialects::common::COMMAND_INT_DATA {
            param1: N,
            param2: 1.0,
            param3: 0.0,
            param4: N,
            x: (lat * 1e7).round() as i32,
            y: (home.lon_deg * 1e7).round() as i32,
            z: N,
            command: MavCmd::MAV_CMD_DO_REPOSITION,
            target_system: 1,
            target_component: 1,
            frame: mavlink::dialects::common::MavFrame::MAV_FRAME_GLOBAL_INT,
            current: 0,
            autocontinue: 0,
        });
        assert_refused(
            &mut s,
            &mut st,
            &go,
            0.0,
            (
                MavResult::MAV_RESULT_DENIED,
                WARNING,
                "Reposition refused: outside the geofence",
            ),
        );
    }

    #[test]
    fn refusals_of_an_armed_or_flying_vehicle_are_said() {
        let mut st = settled();
        let mut s = service(&st);
        arm(&mut s, &mut st, 0.0);
        let gyro = p1(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, 1.0);
        assert_refused(
            &mut s,
            &mut st,
            &gyro,
            100.0,
            (
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                WARNING,
                "Calibration refused: vehicle armed",
            ),
        );
        let takeoff = cmd7(MavCmd::MAV_CMD_NAV_TAKEOFF, [N; 7]);
        let (result, _) = answer(&mut s, &mut st, &takeoff, 200.0);
        assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
        let disarm = cmd7(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7]);
        assert_refused(
            &mut s,
            &mut st,
            &disarm,
            300.0,
            (
                MavResult::MAV_RESULT_DENIED,
                WARNING,
                "Disarm refused: not on the ground",
            ),
        );
    }

    #[test]
    fn pause_holds_a_mission_and_continue_flies_it_on_from_the_same_item() {
        let mut st = settled();
        let mut s = service(&st);
        let delays = (0..2).map(|seq| MissionItem {
            seq,
            item: NavItem::Delay { seconds: 1.0 },
        });
        st.set_mission(delays.collect());
        let pause = cmd7(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, [0.0; 7]);
        let resume = p1(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, 1.0);
        assert_refused(
            &mut s,
            &mut st,
            &resume,
            0.0,
            (
                MavResult::MAV_RESULT_DENIED,
                WARNING,
                "Continue refused: mission not started",
            ),
        );
        arm(&mut s, &mut st, 100.0);
        // p1 = -1: from the current item (PX4), here item 0.
        let start = p1(MavCmd::MAV_CMD_MISSION_START, -1.0);
        let past_the_end = p1(MavCmd::MAV_CMD_MISSION_START, 7.0);
        assert_refused(
            &mut s,
            &mut st,
            &past_the_end,
            150.0,
            (
                MavResult::MAV_RESULT_DENIED,
                WARNING,
                "Mission start refused: no item 7 in the mission",
            ),
        );
        assert_eq!(
            answer(&mut s, &mut st, &start, 200.0).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(
            (st.mode(), st.mission_state()),
            (Mode::Mission, MissionState::Active)
        );
        // Continue while it is flown: nothing to do.
        assert_eq!(
            answer(&mut s, &mut st, &resume, 300.0),
            (MavResult::MAV_RESULT_ACCEPTED, vec![])
        );
        assert_eq!(
            answer(&mut s, &mut st, &pause, 400.0).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(
            (st.mode(), st.mission_state()),
            (Mode::Hold, MissionState::Paused)
        );
        assert_eq!(
            answer(&mut s, &mut st, &resume, 500.0).0,
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(
            (st.mode(), st.mission_state()),
            (Mode::Mission, MissionState::Active)
        );
        assert_eq!(st.mission_current(), 0);
    }

    #[test]
    fn set_home_moves_home_resends_home_position_and_arming_keeps_it() {
        let mut st = settled();
        let mut s = service(&st);
        let _ = s.on_tick(0.0, &mut st);
        let home = st.config().home;
        let lat = home.lat_deg + (3.0 / 6_371_000.0_f64).to_degrees();
        let set = cmd7(
            MavCmd::MAV_CMD_DO_SET_HOME,
            [
                0.0,
                N,
                N,
                N,
                lat as f32,
                home.lon_deg as f32,
                (home.alt_amsl_m + 1.0) as f32,
            ],
        );
        accept(&mut s, &mut st, &set, 10.0);
        let moved = st.home_ned_m();
        assert!(
            (moved[0] - 3.0).abs() < 0.5 && (moved[2] + 1.0).abs() < 0.01,
            "{moved:?}"
        );
        let hp = replies(&s.on_tick(11.0, &mut st))
            .into_iter()
            .find_map(|m| match m {
                MavMessage::HOME_POSITION(h) => Some(h),
                _ => None,
            });
        let hp = hp.expect("HOME_POSITION after the change");
        assert!((f64::from(hp.latitude) * 1e-7 - lat).abs() < 1e-5, "{hp:?}");
        assert_eq!(
            hp.altitude,
            ((home.alt_amsl_m + 1.0) * 1000.0).round() as i32
        );
        arm(&mut s, &mut st, 20.0);
        assert_eq!(st.home_ned_m(), moved);
        // "Use the current position": home is where the vehicle is.
        let here = cmd7(MavCmd::MAV_CMD_DO_SET_HOME, [1.0, N, N, N, N, N, N]);
        accept(&mut s, &mut st, &here, 30.0);
        let now = st.home_ned_m();
        assert!(now[0].abs() < 0.2 && now[1].abs() < 0.2, "{now:?}");
    }

    /// The `[cal]` texts said from `from` ms to `to` ms, ticking every 10 ms.
    fn cal_texts(s: &mut Service, st: &mut FlightStack, from: f64, to: f64) -> Vec<String> {
        let mut all = Vec::new();
        let mut t = from;
        while t <= to {
            all.extend(texts(&s.on_tick(t, st)).into_iter().map(|(_, t)| t));
            t += 10.0;
        }
        all
    }

    #[test]
    fn a_calibration_runs_on_the_tick_one_at_a_time_and_arming_waits_for_it() {
        let mut st = settled();
        let mut s = service(&st);
        let gyro = p1(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, 1.0);
        let mag = cmd7(
            MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION,
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        accept(&mut s, &mut st, &gyro, 0.0);
        assert_eq!(
            cal_texts(&mut s, &mut st, 0.0, 0.0),
            ["[cal] calibration started: 2 gyro"]
        );
        // MAVSDK's retry of the same command is answered, not started again.
        accept(&mut s, &mut st, &gyro, 20.0);
        assert_refused(
            &mut s,
            &mut st,
            &mag,
            30.0,
            (
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                WARNING,
                "Calibration refused: gyro calibration running",
            ),
        );
        let arm_cmd = p1(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0);
        assert_refused(
            &mut s,
            &mut st,
            &arm_cmd,
            40.0,
            (
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                WARNING,
                "Arm refused: calibrating",
            ),
        );
        let rest = cal_texts(&mut s, &mut st, 50.0, 2000.0);
        assert_eq!(
            rest.first().map(String::as_str),
            Some("[cal] progress <10>")
        );
        assert_eq!(
            rest.last().map(String::as_str),
            Some("[cal] calibration done: gyro")
        );
        // Done: the same command again (within the duplicate window) is a new calibration.
        accept(&mut s, &mut st, &gyro, 2100.0);
        assert_eq!(
            cal_texts(&mut s, &mut st, 2100.0, 2100.0),
            ["[cal] calibration started: 2 gyro"]
        );
        // All zeros cancels it, said once; nothing more comes.
        let cancel = cmd7(MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION, [0.0; 7]);
        let (result, said_now) = answer(&mut s, &mut st, &cancel, 2200.0);
        assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
        let cancelled: Vec<_> = said_now
            .iter()
            .filter(|(_, t)| t.contains("cancelled"))
            .collect();
        assert_eq!(
            cancelled,
            [&(
                MavSeverity::MAV_SEVERITY_CRITICAL,
                "[cal] calibration cancelled".to_string()
            )]
        );
        assert!(cal_texts(&mut s, &mut st, 2210.0, 5000.0).is_empty());
        arm(&mut s, &mut st, 5100.0);
    }

    fn ftp_request(target_system: u8, opcode: u8, data: &[u8]) -> MavMessage {
        let request = ftp::Payload {
            seq: 10,
            session: 3,
            opcode,
            size: 0,
            req_opcode: 0,
            burst_complete: 0,
            offset: 0,
            data: data.to_vec(),
        };
        MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
            target_network: 0,
            target_system,
            target_component: 1,
            payload: request.encode(),
        })
    }

    fn ftp_replies(out: &[Outgoing]) -> Vec<(u8, u8, u8, ftp::Payload)> {
        replies(out)
            .into_iter()
            .filter_map(|m| match m {
                MavMessage::FILE_TRANSFER_PROTOCOL(f) => Some((
                    f.target_network,
                    f.target_system,
                    f.target_component,
                    ftp::Payload::decode(&f.payload),
                )),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn ftp_requests_for_us_are_answered_to_the_sender_and_bursts_come_on_ticks() {
        let mut st = stack();
        let mut s = service(&st);
        // Another vehicle's request is not ours.
        let out = send(&mut s, &mut st, &ftp_request(7, 3, b"/"), 0.0);
        assert!(ftp_replies(&out).is_empty());
        let out = send(&mut s, &mut st, &ftp_request(1, 3, b"/"), 0.0);
        let r = ftp_replies(&out);
        assert_eq!(r.len(), 1);
        let (network, system, component, p) = &r[0];
        assert_eq!((*network, *system, *component), (0, GCS.0, GCS.1));
        assert_eq!((p.opcode, p.seq, p.session, p.req_opcode), (128, 11, 3, 3));
        assert_eq!(p.data, b"D@PARAM\0");
        // param.pck by burst: the packets come from on_tick, not from the request.
        let out = send(
            &mut s,
            &mut st,
            &ftp_request(0, 4, b"@PARAM/param.pck"),
            1.0,
        );
        let size = ftp_replies(&out)[0].3.data.clone();
        let size = u32::from_le_bytes([size[0], size[1], size[2], size[3]]);
        let mut burst = ftp_request(1, 15, b"");
        if let MavMessage::FILE_TRANSFER_PROTOCOL(f) = &mut burst {
            f.payload[0] = 20;
        }
        assert!(ftp_replies(&send(&mut s, &mut st, &burst, 2.0)).is_empty());
        let mut got = 0;
        for i in 0..20 {
            for (_, _, _, p) in ftp_replies(&s.on_tick(4.0 + 2.0 * f64::from(i), &mut st)) {
                assert_eq!((p.opcode, p.req_opcode), (128, 15));
                got += p.data.len();
            }
        }
        assert_eq!(got as u32, size);
    }

    #[test]
    fn setup_signing_is_refused_with_a_statustext_to_its_sender_only() {
        let mut st = stack();
        let mut s = service(&st);
        let setup = |target_system| {
            MavMessage::SETUP_SIGNING(mavlink::dialects::common::SETUP_SIGNING_DATA {
                initial_timestamp: 1,
                target_system,
                target_component: 1,
                secret_key: [9; 32],
            })
        };
        let out = send(&mut s, &mut st, &setup(1), 0.0);
        assert_eq!(
            texts(&out),
            vec![(
                mavlink::dialects::common::MavSeverity::MAV_SEVERITY_WARNING,
                SETUP_SIGNING_REFUSED.to_string()
            )]
        );
        assert!(SETUP_SIGNING_REFUSED.len() <= 50);
        assert!(out.iter().all(|o| matches!(o.dest, Dest::To(_))));
        // Another vehicle's: nothing.
        assert!(texts(&send(&mut s, &mut st, &setup(7), 0.0)).is_empty());
    }
}
