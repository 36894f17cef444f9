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
    AUTOPILOT_VERSION_DATA, COMMAND_ACK_DATA, MavMessage, MavResult, MavType, PING_DATA,
};
use mavlink::{MavHeader, MessageData as _};

use super::codec::{COMPONENT_ID, Encoder, Inbound, decode_datagram, unsupported_ack_frame};
use super::commands::{self, Action, Cmd, CommandKey, inject_failure, refusal_result};
use super::mission_glue::{Anchor, nav_mission};
use super::setpoints;
use super::telemetry::{self, LinkProfile, Schedule, Snapshot, Stream};
use crate::flight::commander::Phase;
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::navigator::{Mode, NavCommand, NavEvent, Severity};
use crate::flight::stack::{FlightStack, StackConfig};
use crate::mission::fence::{geofence, rally_points};
use crate::mission::{Event as MissionEvent, Limits, MissionServer, Peer, PlanKind, ServerConfig};
use crate::params::ParamService;

/// How long an accepted command's answer is replayed for a duplicate instead of acting again, ms.
const DUPLICATE_WINDOW_MS: f64 = 3000.0;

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
    /// To the link's remote and to its last peer.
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
}

/// The services.
pub struct Service {
    config: ServiceConfig,
    encoder: Encoder,
    links: Vec<LinkState>,
    missions: MissionServer,
    params: ParamService,
    frame: LocalFrame,
    recent: VecDeque<(CommandKey, MavResult, f64)>,
    next_heartbeat_ms: f64,
    last_heartbeat: Option<(Phase, Mode, u8)>,
    last_home: Option<[f64; 3]>,
    last_phase: Option<Phase>,
    last_mission: Option<(u16, u16, u32, u8)>,
    pending_save: Option<StackConfig>,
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
                highres_imu_us: None,
            })
            .collect();
        let missions = MissionServer::new(ServerConfig {
            system_id: config.system_id,
            component_id: COMPONENT_ID,
            capacity: [1000, 64, 32],
            retry_ms: 250,
            retries: 5,
            limits: limits(stack),
        });
        Self {
            encoder: Encoder::new(config.system_id, COMPONENT_ID),
            params: ParamService::new(config.system_id, COMPONENT_ID),
            links,
            missions,
            frame: LocalFrame::new(GeoPoint::from(home)),
            recent: VecDeque::new(),
            next_heartbeat_ms: 0.0,
            last_heartbeat: None,
            last_home: None,
            last_phase: None,
            last_mission: None,
            pending_save: None,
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

    fn frame_bytes(&mut self, msg: &MavMessage) -> Vec<u8> {
        self.encoder.encode(msg)
    }

    fn reply(&mut self, link: usize, peer: SocketAddr, msg: &MavMessage) -> Outgoing {
        Outgoing {
            link,
            dest: Dest::To(peer),
            bytes: self.frame_bytes(msg),
        }
    }

    fn broadcast(&mut self, msg: &MavMessage, out: &mut Vec<Outgoing>) {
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
                    let from = Peer {
                        link,
                        system_id: header.system_id as u8,
                        component_id: header.component_id,
                    };
                    let replies = self
                        .missions
                        .handle_unparsed_item(from, item, now_ms as u64);
                    for r in replies {
                        let o = self.reply(r.link, peer, &r.msg);
                        out.push(o);
                    }
                }
            }
        }
        self.after_mission_events(stack, &mut out);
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
                if h.mavtype == MavType::MAV_TYPE_GCS {
                    stack.note_gcs_heartbeat();
                }
            }
            MavMessage::COMMAND_LONG(c) => {
                if self.addressed_to_us(c.target_system, c.target_component) {
                    let cmd = Cmd::from_long(c);
                    self.on_command(link, peer, sender, cmd, now_ms, stack, out);
                }
            }
            MavMessage::COMMAND_INT(c) => {
                if self.addressed_to_us(c.target_system, c.target_component) {
                    let cmd = Cmd::from_int(c);
                    self.on_command(link, peer, sender, cmd, now_ms, stack, out);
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
                    stack.manual_control(sticks);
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
            MavMessage::PARAM_REQUEST_LIST(_)
            | MavMessage::PARAM_REQUEST_READ(_)
            | MavMessage::PARAM_SET(_) => {
                let mut config = stack.config().clone();
                let armed = stack.phase().is_armed();
                let reply = self.params.handle(&mut config, armed, msg);
                if let Some(name) = reply.changed {
                    tracing::info!(param = name, "parameter changed");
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
                    system_id: sender.0,
                    component_id: sender.1,
                };
                let replies = self.missions.handle(from, msg, now_ms as u64);
                for r in replies {
                    let o = self.reply(r.link, peer, &r.msg);
                    out.push(o);
                }
            }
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

    #[allow(clippy::too_many_arguments)]
    fn on_command(
        &mut self,
        link: usize,
        peer: SocketAddr,
        sender: (u8, u8),
        cmd: Cmd,
        now_ms: f64,
        stack: &mut FlightStack,
        out: &mut Vec<Outgoing>,
    ) {
        let key = cmd.key(sender);
        self.recent
            .retain(|(_, _, t)| now_ms - *t <= DUPLICATE_WINDOW_MS);
        let replayed = self
            .recent
            .iter()
            .find(|(k, _, _)| *k == key)
            .map(|(_, r, _)| *r);
        let result = match replayed {
            Some(r) => r,
            None => {
                // Only the sender's last accepted command is a retransmission: once another
                // comes, an earlier one is new again (arm, disarm, arm within the window
                // arms; it had been answered ACCEPTED from here and stayed disarmed).
                self.recent.retain(|(k, _, _)| k.sender() != key.sender());
                let r = self.execute(link, peer, cmd, stack, out);
                // Requests for messages are answered every time; accepted actions only once.
                // A refusal changed nothing, so a repeat is judged again (it may succeed
                // now, e.g. after SYS_FAILURE_EN was set).
                if r == MavResult::MAV_RESULT_ACCEPTED && !cmd.is_request() {
                    self.recent.push_back((key, r, now_ms));
                    if self.recent.len() > 32 {
                        self.recent.pop_front();
                    }
                }
                tracing::info!(command = ?cmd.command, ?r, "command");
                r
            }
        };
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

    fn execute(
        &mut self,
        link: usize,
        peer: SocketAddr,
        cmd: Cmd,
        stack: &mut FlightStack,
        out: &mut Vec<Outgoing>,
    ) -> MavResult {
        let action = match commands::decode(&cmd, &self.frame, stack) {
            Ok(a) => a,
            Err(refused) => return refused,
        };
        let nav = |stack: &mut FlightStack, c: NavCommand| refusal_result(stack.navigate(c));
        match action {
            Action::Nav(c) => nav(stack, c),
            Action::SetCurrent(seq) => {
                let r = nav(stack, NavCommand::SetCurrent(seq));
                if r == MavResult::MAV_RESULT_ACCEPTED {
                    self.last_mission = None;
                }
                r
            }
            Action::Reposition { speed_m_s, target } => {
                if let Some(speed) = speed_m_s {
                    let r = nav(stack, NavCommand::ChangeSpeed(Some(speed)));
                    if r != MavResult::MAV_RESULT_ACCEPTED {
                        return r;
                    }
                }
                let Some(target) = target else {
                    return MavResult::MAV_RESULT_DENIED;
                };
                nav(
                    stack,
                    NavCommand::Reposition {
                        north_east_m: target.north_east_m,
                        down_m: target.down_m,
                    },
                )
            }
            Action::Accept => MavResult::MAV_RESULT_ACCEPTED,
            Action::RequestMessage(id) => match self.message_by_id(id, stack) {
                Some(msgs) => {
                    for m in msgs {
                        let o = self.reply(link, peer, &m);
                        out.push(o);
                    }
                    MavResult::MAV_RESULT_ACCEPTED
                }
                None => MavResult::MAV_RESULT_DENIED,
            },
            Action::AutopilotVersion => {
                let m = telemetry::autopilot_version(self.config.system_id);
                let o = self.reply(link, peer, &m);
                out.push(o);
                MavResult::MAV_RESULT_ACCEPTED
            }
            Action::HomePosition => {
                let snap = Snapshot::take(stack);
                let m = telemetry::home_position(&snap, &self.frame);
                let o = self.reply(link, peer, &m);
                out.push(o);
                MavResult::MAV_RESULT_ACCEPTED
            }
            Action::SetInterval {
                stream,
                interval_us,
            } => {
                if let Some(l) = self.links.get_mut(link) {
                    l.schedule.set_interval(stream, interval_us, 0.0);
                }
                MavResult::MAV_RESULT_ACCEPTED
            }
            Action::InjectFailure(p) => inject_failure(p, stack, |t| {
                self.broadcast(&telemetry::status_text(Severity::Warning, t), out);
            }),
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

    /// Everything due at `now_ms`: heartbeats (1 Hz, and at once on a mode, arming or
    /// failsafe change), the streams of each link, the navigator's and the failsafes' events
    /// and mission re-requests.
    pub fn on_tick(&mut self, now_ms: f64, stack: &mut FlightStack) -> Vec<Outgoing> {
        let mut out = Vec::new();
        // Mission upload re-requests.
        for r in self.missions.poll(now_ms as u64) {
            if let Some(peer) = self.last_peer(r.link) {
                let o = self.reply(r.link, peer, &r.msg);
                out.push(o);
            }
        }
        self.after_mission_events(stack, &mut out);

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
        out
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::flight::stack::StackConfig;
    use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage};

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
            },
            stack,
        )
    }

    fn frame(msg: &MavMessage) -> Vec<u8> {
        let mut buf = Vec::new();
        let header = MavHeader {
            system_id: GCS.0.into(),
            component_id: GCS.1,
            sequence: 0,
        };
        mavlink::write_v2_msg(&mut buf, header, msg).unwrap();
        buf
    }

    fn long(command: MavCmd, p: [f32; 7], target: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: target,
            target_component: 0,
            confirmation: 0,
        })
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
        assert_eq!(s.on_datagram(0, peer, &f, 0.0, &mut st).len(), 1);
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
    const NEW_STREAMS: [u32; 10] = [24, 26, 36, 74, 105, 141, 230, 241, 331, 375];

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
                (375, 0.0, 0.0),
            ]
        );
    }
}
