//! The mission-protocol server: upload, download, clear and set-current for the three plan
//! types, driven by the caller with wall-clock milliseconds (no clock, no sockets).
//!
//! Protocol rules: mavlink.md §5 (atomic upload, re-request of out-of-sequence items, count 0
//! = clear, re-request every 250 ms until 5 s pass without progress, as PX4's
//! `MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT` / `MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT` in
//! PX4-Autopilot src/modules/mavlink/mavlink_mission.h and the timeout check in
//! `MavlinkMissionManager::send()` of mavlink_mission.cpp), §1.4 (MAVSDK: REQUEST_INT only, ACK after the last item,
//! COUNT resent on timeout), §3 (pymavlink: legacy MISSION_ITEM / MISSION_REQUEST, target 0),
//! §4 (MAVProxy bursts all REQUEST_INTs of a download at once).

// MISSION_ITEM / MISSION_REQUEST / MISSION_SET_CURRENT are deprecated in common.xml, but
// pymavlink and MAVProxy still use them (mavlink.md §3, §5).
#![allow(deprecated)]

use std::net::SocketAddr;

use mavlink::dialects::common::{
    MISSION_ACK_DATA, MISSION_COUNT_DATA, MISSION_REQUEST_DATA, MISSION_REQUEST_INT_DATA,
    MavMessage, MavMissionResult, MavMissionType, MavSeverity, STATUSTEXT_DATA,
};

use super::fence::geofence;
use super::item::{Item, Plan, PlanKind, mav_cmd_from_id, mav_frame_from_id};
use super::validate::{Limits, PlanContext, Refused, validate, validate_in_plan};
use crate::flight::geofence::Geofence;
use crate::refusal;

/// Server settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServerConfig {
    /// Our MAVLink system id (messages targeted elsewhere are ignored; 0 is accepted).
    pub system_id: u8,
    /// Our MAVLink component id (0 is accepted too).
    pub component_id: u8,
    /// Maximum items per plan, indexed by `PlanKind::index()` (mission, fence, rally).
    pub capacity: [usize; 3],
    /// Time without the expected item before a request is re-sent, ms (PX4: 250).
    pub retry_ms: u64,
    /// Time without progress before a transfer is given up, ms (PX4: 5000): an upload is
    /// cancelled, a download's snapshot dropped.
    pub timeout_ms: u64,
    /// Limits items are validated against.
    pub limits: Limits,
}

impl ServerConfig {
    /// The defaults of mavlink.md §5: capacity 1000 / 64 / 32, 250 ms re-requests, 5 s.
    pub fn with_defaults(system_id: u8, component_id: u8, limits: Limits) -> Self {
        ServerConfig {
            system_id,
            component_id,
            capacity: [1000, 64, 32],
            retry_ms: 250,
            timeout_ms: 5000,
            limits,
        }
    }
}

/// Where a message came from: the link index (the caller's numbering), the sender's UDP
/// address and its MAVLink ids. A transfer belongs to one peer, all four equal: two clients
/// with the same ids on different ports are two peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Peer {
    /// The caller's link index; replies go back on it.
    pub link: usize,
    /// The sender's UDP address; replies go to it.
    pub addr: SocketAddr,
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
}

/// One message to send, already addressed to the peer (target_system/component set).
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    /// Link index to send on.
    pub link: usize,
    /// The UDP address to send to.
    pub addr: SocketAddr,
    /// The message.
    pub msg: MavMessage,
}

/// Something the rest of the autopilot must react to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A plan was replaced by a completed upload.
    Replaced(PlanKind),
    /// A plan was cleared.
    Cleared(PlanKind),
    /// MISSION_SET_CURRENT to this (valid) mission seq: the caller broadcasts MISSION_CURRENT.
    SetCurrent(u16),
}

/// A MISSION_ITEM (39) or MISSION_ITEM_INT (73) the typed parser refused (unknown command id
/// or frame value, `ParserError::InvalidEnum`), as read from the raw payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnparsedItem {
    /// Item sequence number.
    pub seq: u16,
    /// Raw command id.
    pub command: u16,
    /// Raw frame value.
    pub frame: u8,
    /// Raw mission_type (0 when a MAVLink 1 frame or truncation dropped it).
    pub mission_type: u8,
    /// Addressed system id.
    pub target_system: u8,
    /// Addressed component id.
    pub target_component: u8,
}

/// MAVLink id of MISSION_ITEM.
const MISSION_ITEM_ID: u32 = 39;
/// MAVLink id of MISSION_ITEM_INT.
const MISSION_ITEM_INT_ID: u32 = 73;
/// Full payload length of both item messages (with the mission_type extension), bytes.
const ITEM_PAYLOAD_LEN: usize = 38;

/// Read an item the typed parser refused from its raw payload (zero-padded to 38 bytes, as
/// MAVLink 2 truncates trailing zeros). Layout for both ids: param1..4 f32 @0..16, x @16,
/// y @20, z @24, seq u16 @28, command u16 @30, target_system @32, target_component @33,
/// frame @34, current @35, autocontinue @36, mission_type @37. `None` for other ids.
pub fn decode_unparsed_item(message_id: u32, payload: &[u8]) -> Option<UnparsedItem> {
    if message_id != MISSION_ITEM_ID && message_id != MISSION_ITEM_INT_ID {
        return None;
    }
    let mut p = [0u8; ITEM_PAYLOAD_LEN];
    let n = payload.len().min(ITEM_PAYLOAD_LEN);
    p[..n].copy_from_slice(&payload[..n]);
    Some(UnparsedItem {
        seq: u16::from_le_bytes([p[28], p[29]]),
        command: u16::from_le_bytes([p[30], p[31]]),
        target_system: p[32],
        target_component: p[33],
        frame: p[34],
        mission_type: p[37],
    })
}

/// A transfer message (MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_CLEAR_ALL,
/// MISSION_REQUEST(_INT)) whose `mission_type` the typed parser refused (a value that names no
/// MAV_MISSION_TYPE, e.g. 7), as read from the raw payload. It still gets a MISSION_ACK
/// UNSUPPORTED naming that value, or the client would wait for its timeout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnparsedTransfer {
    /// MAVLink message id.
    pub message_id: u32,
    /// Raw mission_type.
    pub mission_type: u8,
    /// Addressed system id.
    pub target_system: u8,
    /// Addressed component id.
    pub target_component: u8,
}

/// MAVLink ids of MISSION_REQUEST, MISSION_REQUEST_LIST, MISSION_COUNT, MISSION_CLEAR_ALL and
/// MISSION_REQUEST_INT.
const TRANSFER_IDS: [u32; 5] = [40, 43, 44, 45, 51];

/// Read a transfer message the typed parser refused ([`UnparsedTransfer`]) from its raw payload
/// (zero-padded, as MAVLink 2 truncates trailing zeros). Layouts: REQUEST / REQUEST_INT: seq
/// u16 @0, target @2, @3, mission_type @4; REQUEST_LIST / CLEAR_ALL: target @0, @1,
/// mission_type @2; COUNT: count u16 @0, target @2, @3, mission_type @4. `None` for other ids.
pub fn decode_unparsed_transfer(message_id: u32, payload: &[u8]) -> Option<UnparsedTransfer> {
    if !TRANSFER_IDS.contains(&message_id) {
        return None;
    }
    let mut p = [0u8; 5];
    let n = payload.len().min(5);
    p[..n].copy_from_slice(&payload[..n]);
    let at = if matches!(message_id, 43 | 45) { 0 } else { 2 };
    Some(UnparsedTransfer {
        message_id,
        mission_type: p[at + 2],
        target_system: p[at],
        target_component: p[at + 1],
    })
}

/// An upload in progress.
#[derive(Debug, Clone)]
struct Upload {
    peer: Peer,
    kind: PlanKind,
    count: u16,
    items: Vec<Item>,
    /// The uploader sent a legacy float MISSION_ITEM: request with legacy MISSION_REQUEST.
    legacy: bool,
    /// When the expected item was last requested, ms.
    last_request_ms: u64,
    /// When the upload began or last received an expected item, ms: `timeout_ms` after it
    /// the upload is given up.
    last_progress_ms: u64,
    /// The zones a mission is checked against: the fence plan stored when its upload began
    /// (checked whole when it was uploaded); none for the other plans.
    fence: Geofence,
}

impl Upload {
    fn expected(&self) -> u16 {
        // items.len() < count ≤ u16::MAX while the upload runs.
        self.items.len() as u16
    }
}

/// The upload that finished last, to re-ACK a repeated final item (the client missed the ACK).
#[derive(Debug, Clone, Copy)]
struct Finished {
    peer: Peer,
    kind: PlanKind,
    last: Item,
    id: u32,
}

/// A download in progress: which stored plan (by id) the peer is reading. While it runs, a
/// plan replaced or cleared under it is kept here, so the peer reads the whole old plan and
/// never a mix of old and new items (PX4 holds its `MAVLINK_WPM_STATE_SENDLIST` state the same
/// way, mavlink_mission.cpp `handle_mission_request_list`).
#[derive(Debug, Clone)]
struct Download {
    peer: Peer,
    kind: PlanKind,
    /// The id of the plan the MISSION_COUNT announced.
    id: u32,
    /// That plan's items, once the stored plan has been replaced (else read the stored one).
    kept: Option<Vec<Item>>,
    /// When the peer last asked (REQUEST_LIST or an item request), ms: `timeout_ms` after it
    /// the download is dropped.
    last_activity_ms: u64,
}

/// Downloads tracked at once; the least recently active one is dropped for a new one.
const MAX_DOWNLOADS: usize = 8;

/// The mission-protocol server for the mission, fence and rally plans.
#[derive(Debug, Clone)]
pub struct MissionServer {
    config: ServerConfig,
    plans: [Plan; 3],
    upload: Option<Upload>,
    downloads: Vec<Download>,
    finished: Option<Finished>,
    events: Vec<Event>,
    last_id: u32,
}

type Res = MavMissionResult;

fn mission_type_from_u8(v: u8) -> MavMissionType {
    match v {
        1 => MavMissionType::MAV_MISSION_TYPE_FENCE,
        2 => MavMissionType::MAV_MISSION_TYPE_RALLY,
        255 => MavMissionType::MAV_MISSION_TYPE_ALL,
        _ => MavMissionType::MAV_MISSION_TYPE_MISSION,
    }
}

impl MissionServer {
    /// A server with three empty plans (id 0).
    pub fn new(config: ServerConfig) -> Self {
        MissionServer {
            config,
            plans: [Plan::default(), Plan::default(), Plan::default()],
            upload: None,
            downloads: Vec::new(),
            finished: None,
            events: Vec::new(),
            last_id: 0,
        }
    }

    /// The stored plan of one kind.
    pub fn plan(&self, kind: PlanKind) -> &Plan {
        &self.plans[kind.index()]
    }

    /// Events since the last call, oldest first.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// Replace the validation limits (applies to items received from now on).
    pub fn set_limits(&mut self, limits: Limits) {
        self.config.limits = limits;
    }

    /// Whether an upload is in progress.
    pub fn upload_in_progress(&self) -> bool {
        self.upload.is_some()
    }

    /// Handle one parsed message from `from` at `now_ms`. Non-mission messages, and messages
    /// addressed to another system or component, give no reply.
    pub fn handle(&mut self, from: Peer, msg: &MavMessage, now_ms: u64) -> Vec<Reply> {
        use mavlink::Message as _;
        let (Some(ts), Some(tc)) = (msg.target_system_id(), msg.target_component_id()) else {
            return Vec::new();
        };
        if !self.addressed(ts, tc) {
            return Vec::new();
        }
        match msg {
            MavMessage::MISSION_COUNT(d) => self.on_count(from, d, now_ms),
            MavMessage::MISSION_ITEM_INT(d) => {
                self.on_item(from, Item::from_int(d), d.mission_type, false, now_ms)
            }
            MavMessage::MISSION_ITEM(d) => {
                self.on_item(from, Item::from_float(d), d.mission_type, true, now_ms)
            }
            MavMessage::MISSION_REQUEST_LIST(d) => {
                self.on_request_list(from, d.mission_type, now_ms)
            }
            MavMessage::MISSION_REQUEST_INT(d) => {
                self.on_request(from, d.seq, d.mission_type, false, now_ms)
            }
            MavMessage::MISSION_REQUEST(d) => {
                self.on_request(from, d.seq, d.mission_type, true, now_ms)
            }
            MavMessage::MISSION_ACK(d) => {
                // From a downloader: its download ends. From the uploader: a cancel ends it.
                self.downloads
                    .retain(|x| !(x.peer == from && d.mission_type == x.kind.into()));
                if d.mavtype == Res::MAV_MISSION_OPERATION_CANCELLED
                    && self.upload.as_ref().is_some_and(|u| u.peer == from)
                {
                    self.upload = None;
                }
                Vec::new()
            }
            MavMessage::MISSION_CLEAR_ALL(d) => self.on_clear_all(from, d.mission_type),
            MavMessage::MISSION_SET_CURRENT(d) => self.on_set_current(from, d.seq),
            _ => Vec::new(),
        }
    }

    /// Handle an item the typed parser refused (see [`decode_unparsed_item`]). At the
    /// expected seq of the sender's upload it ends the upload with UNSUPPORTED (unknown
    /// command) or UNSUPPORTED_FRAME (unknown frame); other seqs follow the usual rules.
    pub fn handle_unparsed_item(
        &mut self,
        from: Peer,
        item: UnparsedItem,
        now_ms: u64,
    ) -> Vec<Reply> {
        if !self.addressed(item.target_system, item.target_component) {
            return Vec::new();
        }
        let mission_type = mission_type_from_u8(item.mission_type);
        let Some(up) = self.upload.as_mut().filter(|u| u.peer == from) else {
            let code = if self.upload.is_some() {
                Res::MAV_MISSION_DENIED
            } else {
                Res::MAV_MISSION_INVALID_SEQUENCE
            };
            return vec![self.ack(from, code, mission_type, 0)];
        };
        let (kind, count) = (up.kind, up.count);
        if item.mission_type as usize != kind.index() {
            self.upload = None;
            let why = format_args!("mission_type {}", item.mission_type);
            return self.refuse_item(from, kind, item.seq, Res::MAV_MISSION_ERROR, why);
        }
        if item.seq >= count {
            self.upload = None;
            let why = format_args!("beyond the count {count}");
            return self.refuse_item(from, kind, item.seq, Res::MAV_MISSION_INVALID_SEQUENCE, why);
        }
        if item.seq != up.expected() {
            up.last_request_ms = now_ms;
            return vec![Self::request(up)];
        }
        self.upload = None;
        let seq = item.seq;
        if mav_cmd_from_id(item.command).is_none() {
            let why = format_args!("command {} unsupported", item.command);
            self.refuse_item(from, kind, seq, Res::MAV_MISSION_UNSUPPORTED, why)
        } else if mav_frame_from_id(item.frame).is_none() {
            let why = format_args!("frame {} unsupported", item.frame);
            self.refuse_item(from, kind, seq, Res::MAV_MISSION_UNSUPPORTED_FRAME, why)
        } else {
            self.refuse_item(from, kind, seq, Res::MAV_MISSION_ERROR, "malformed")
        }
    }

    /// Answer a transfer message with a `mission_type` no plan has ([`UnparsedTransfer`]):
    /// the STATUSTEXT naming it, and the result for the MISSION_ACK the caller builds by hand
    /// (the typed MISSION_ACK cannot carry the value): MAV_MISSION_UNSUPPORTED. `None` when
    /// it is addressed elsewhere.
    pub fn handle_unparsed_transfer(
        &self,
        from: Peer,
        t: UnparsedTransfer,
    ) -> Option<(Reply, MavMissionResult)> {
        if !self.addressed(t.target_system, t.target_component) {
            return None;
        }
        let what = match t.message_id {
            44 => "Upload",
            45 => "Clear",
            _ => "Download",
        };
        let text = refusal::text(
            what,
            format_args!("mission_type {} unsupported", t.mission_type),
        );
        Some((warning(from, &text), Res::MAV_MISSION_UNSUPPORTED))
    }

    /// Re-send the pending request every `retry_ms` without the expected item; once
    /// `timeout_ms` pass without progress, ACK OPERATION_CANCELLED and drop the upload (the
    /// stored plan is untouched). Downloads idle for `timeout_ms` are forgotten. Call it
    /// every few tens of ms. (PX4: mavlink_mission.cpp `MavlinkMissionManager::send()`,
    /// 250 ms re-requests, 5 s "Operation timeout".)
    pub fn poll(&mut self, now_ms: u64) -> Vec<Reply> {
        let timeout_ms = self.config.timeout_ms;
        self.downloads
            .retain(|d| now_ms < d.last_activity_ms.saturating_add(timeout_ms));
        let Some(up) = self.upload.as_mut() else {
            return Vec::new();
        };
        if now_ms >= up.last_progress_ms.saturating_add(timeout_ms) {
            let (peer, kind, seq) = (up.peer, up.kind, up.expected());
            self.upload = None;
            let why = format_args!("no item {seq} for {:.1} s", timeout_ms as f64 / 1000.0);
            return self.refuse(peer, kind, Res::MAV_MISSION_OPERATION_CANCELLED, why);
        }
        if now_ms < up.last_request_ms.saturating_add(self.config.retry_ms) {
            return Vec::new();
        }
        up.last_request_ms = now_ms;
        vec![Self::request(up)]
    }

    /// Whether an upload or a download is in progress ([`Self::poll`] has re-requests or
    /// timeouts to watch).
    pub fn is_busy(&self) -> bool {
        self.upload.is_some() || !self.downloads.is_empty()
    }

    /// Whether no upload runs, or `from` owns the one that does.
    fn owner_or_idle(&self, from: Peer) -> bool {
        self.upload.as_ref().is_none_or(|u| u.peer == from)
    }

    fn addressed(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.config.system_id)
            && (target_component == 0 || target_component == self.config.component_id)
    }

    /// A fresh non-zero plan id.
    fn next_id(&mut self) -> u32 {
        self.last_id = self.last_id.wrapping_add(1).max(1);
        self.last_id
    }

    fn ack(&self, to: Peer, result: Res, mission_type: MavMissionType, opaque_id: u32) -> Reply {
        Reply {
            link: to.link,
            addr: to.addr,
            msg: MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                target_system: to.system_id,
                target_component: to.component_id,
                mavtype: result,
                mission_type,
                opaque_id,
            }),
        }
    }

    /// The request for the upload's expected item (legacy once the uploader sent floats).
    fn request(up: &Upload) -> Reply {
        let (seq, target_system, target_component) =
            (up.expected(), up.peer.system_id, up.peer.component_id);
        let mission_type = up.kind.into();
        let msg = if up.legacy {
            MavMessage::MISSION_REQUEST(MISSION_REQUEST_DATA {
                seq,
                target_system,
                target_component,
                mission_type,
            })
        } else {
            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system,
                target_component,
                mission_type,
            })
        };
        Reply {
            link: up.peer.link,
            addr: up.peer.addr,
            msg,
        }
    }

    /// Before the stored `kind` plan changes: downloads reading it keep its items.
    fn keep_for_downloads(&mut self, kind: PlanKind) {
        let plan = &self.plans[kind.index()];
        for d in &mut self.downloads {
            if d.kind == kind && d.kept.is_none() && d.id == plan.id {
                d.kept = Some(plan.items.clone());
            }
        }
    }

    /// Empty one plan with a new id and report it.
    fn clear(&mut self, kind: PlanKind) -> u32 {
        self.keep_for_downloads(kind);
        let id = self.next_id();
        self.plans[kind.index()] = Plan {
            items: Vec::new(),
            id,
        };
        if self.finished.is_some_and(|f| f.kind == kind) {
            self.finished = None;
        }
        self.events.push(Event::Cleared(kind));
        id
    }

    fn on_count(&mut self, from: Peer, d: &MISSION_COUNT_DATA, now_ms: u64) -> Vec<Reply> {
        let Ok(kind) = PlanKind::try_from(d.mission_type) else {
            let text = refusal::text("Upload", "mission_type ALL names no plan");
            return vec![
                warning(from, &text),
                self.ack(from, Res::MAV_MISSION_ERROR, d.mission_type, 0),
            ];
        };
        if let Some(up) = self.upload.as_mut() {
            if up.peer != from {
                // One upload at a time, owned by (link, address, sysid, compid): a second
                // uploader (even with the same ids from another port) waits for the first
                // to finish or time out.
                let why = "another client is uploading";
                return self.refuse(from, kind, Res::MAV_MISSION_DENIED, why);
            }
            if up.kind == kind && up.count == d.count && up.items.is_empty() {
                // The client resent COUNT (it missed our request): request again.
                up.last_request_ms = now_ms;
                return vec![Self::request(up)];
            }
            // Otherwise the same peer restarts its upload.
            self.upload = None;
        }
        if d.count == 0 {
            let id = self.clear(kind);
            return vec![self.ack(from, Res::MAV_MISSION_ACCEPTED, d.mission_type, id)];
        }
        let capacity = self.config.capacity[kind.index()];
        if usize::from(d.count) > capacity {
            let why = format_args!("{} items, capacity {capacity}", d.count);
            return self.refuse(from, kind, Res::MAV_MISSION_NO_SPACE, why);
        }
        if self.finished.is_some_and(|f| f.peer == from) {
            self.finished = None;
        }
        let fence = if kind == PlanKind::Mission {
            let home = self.config.limits.home_frame();
            geofence(&self.plans[PlanKind::Fence.index()].items, &home).unwrap_or_default()
        } else {
            Geofence::default()
        };
        let up = Upload {
            peer: from,
            kind,
            count: d.count,
            items: Vec::with_capacity(usize::from(d.count)),
            legacy: false,
            last_request_ms: now_ms,
            last_progress_ms: now_ms,
            fence,
        };
        let reply = Self::request(&up);
        self.upload = Some(up);
        vec![reply]
    }

    fn on_item(
        &mut self,
        from: Peer,
        item: Item,
        mission_type: MavMissionType,
        legacy: bool,
        now_ms: u64,
    ) -> Vec<Reply> {
        let limits = self.config.limits;
        let Some(up) = self.upload.as_mut().filter(|u| u.peer == from) else {
            // No upload from this peer: a repeat of the last item of its finished upload
            // means our final ACK was lost.
            if let Some(f) = self.finished.filter(|f| {
                f.peer == from && mission_type == f.kind.into() && f.last.same_bits(&item)
            }) {
                return vec![self.ack(from, Res::MAV_MISSION_ACCEPTED, mission_type, f.id)];
            }
            // Another client's upload runs: this item is not mixed into it.
            if !self.owner_or_idle(from) {
                return vec![self.ack(from, Res::MAV_MISSION_DENIED, mission_type, 0)];
            }
            return vec![self.ack(from, Res::MAV_MISSION_INVALID_SEQUENCE, mission_type, 0)];
        };
        up.legacy |= legacy;
        let (kind, count) = (up.kind, up.count);
        if mission_type != kind.into() {
            self.upload = None;
            let why = format_args!("mission_type {}", mission_type as u8);
            return self.refuse_item(from, kind, item.seq, Res::MAV_MISSION_ERROR, why);
        }
        if item.seq >= count {
            self.upload = None;
            let why = format_args!("beyond the count {count}");
            return self.refuse_item(from, kind, item.seq, Res::MAV_MISSION_INVALID_SEQUENCE, why);
        }
        if item.seq != up.expected() {
            // Duplicate or out of order: dropped, the expected seq requested again.
            up.last_request_ms = now_ms;
            return vec![Self::request(up)];
        }
        let checked = validate(&item, kind, &limits).and_then(|()| match kind {
            PlanKind::Mission => {
                let cx = PlanContext {
                    earlier: &up.items,
                    count: up.count,
                    fence: &up.fence,
                };
                validate_in_plan(&item, &cx, &limits)
            }
            _ => Ok(()),
        });
        if let Err(r) = checked {
            self.upload = None;
            return vec![
                warning(from, &r.text),
                self.ack(from, r.code, kind.into(), 0),
            ];
        }
        up.items.push(item);
        up.last_progress_ms = now_ms;
        up.last_request_ms = now_ms;
        if up.items.len() < usize::from(up.count) {
            return vec![Self::request(up)];
        }
        // Last item: replace the plan atomically.
        let Some(done) = self.upload.take() else {
            return Vec::new();
        };
        if kind == PlanKind::Fence
            && let Err(r) = geofence(&done.items, &limits.home_frame())
        {
            return vec![
                warning(from, &r.text),
                self.ack(from, r.code, kind.into(), 0),
            ];
        }
        self.keep_for_downloads(kind);
        let id = self.next_id();
        self.finished = Some(Finished {
            peer: from,
            kind,
            last: item,
            id,
        });
        self.plans[kind.index()] = Plan {
            items: done.items,
            id,
        };
        self.events.push(Event::Replaced(kind));
        vec![self.ack(from, Res::MAV_MISSION_ACCEPTED, kind.into(), id)]
    }

    fn on_request_list(
        &mut self,
        from: Peer,
        mission_type: MavMissionType,
        now_ms: u64,
    ) -> Vec<Reply> {
        let Ok(kind) = PlanKind::try_from(mission_type) else {
            let text = refusal::text("Download", "mission_type ALL names no plan");
            return vec![
                warning(from, &text),
                self.ack(from, Res::MAV_MISSION_ERROR, mission_type, 0),
            ];
        };
        // A new download of this peer and plan replaces its earlier one.
        self.downloads
            .retain(|d| !(d.peer == from && d.kind == kind));
        if self.downloads.len() >= MAX_DOWNLOADS
            && let Some(oldest) = self
                .downloads
                .iter()
                .enumerate()
                .min_by_key(|(_, d)| d.last_activity_ms)
                .map(|(i, _)| i)
        {
            self.downloads.swap_remove(oldest);
        }
        let plan = &self.plans[kind.index()];
        self.downloads.push(Download {
            peer: from,
            kind,
            id: plan.id,
            kept: None,
            last_activity_ms: now_ms,
        });
        vec![Reply {
            link: from.link,
            addr: from.addr,
            msg: MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                // Capacity ≤ u16::MAX items can be uploaded, so this never saturates.
                count: u16::try_from(plan.items.len()).unwrap_or(u16::MAX),
                target_system: from.system_id,
                target_component: from.component_id,
                mission_type,
                opaque_id: plan.id,
            }),
        }]
    }

    fn on_request(
        &mut self,
        from: Peer,
        seq: u16,
        mission_type: MavMissionType,
        legacy: bool,
        now_ms: u64,
    ) -> Vec<Reply> {
        let Ok(kind) = PlanKind::try_from(mission_type) else {
            let text = refusal::text("Download", "mission_type ALL names no plan");
            return vec![
                warning(from, &text),
                self.ack(from, Res::MAV_MISSION_ERROR, mission_type, 0),
            ];
        };
        // The plan this peer's download announced (kept if replaced since), else the stored.
        let download = self
            .downloads
            .iter_mut()
            .find(|d| d.peer == from && d.kind == kind);
        let items = match download {
            Some(d) => {
                d.last_activity_ms = now_ms;
                match &d.kept {
                    Some(kept) => kept,
                    None => &self.plans[kind.index()].items,
                }
            }
            None => &self.plans[kind.index()].items,
        };
        let Some(item) = items.get(usize::from(seq)) else {
            let n = items.len();
            let why = format_args!("no item {seq}, the plan has {n}");
            return self.refuse(from, kind, Res::MAV_MISSION_INVALID_SEQUENCE, why);
        };
        let target = (from.system_id, from.component_id);
        let msg = if legacy {
            MavMessage::MISSION_ITEM(item.to_float(kind, target))
        } else {
            MavMessage::MISSION_ITEM_INT(item.to_int(kind, target))
        };
        vec![Reply {
            link: from.link,
            addr: from.addr,
            msg,
        }]
    }

    fn on_clear_all(&mut self, from: Peer, mission_type: MavMissionType) -> Vec<Reply> {
        let kinds: Vec<PlanKind> = match PlanKind::try_from(mission_type) {
            Ok(kind) => vec![kind],
            Err(_) => PlanKind::ALL.to_vec(),
        };
        let running = self
            .upload
            .as_ref()
            .filter(|u| kinds.contains(&u.kind))
            .map(|u| u.peer);
        match running {
            Some(peer) if peer != from => {
                let text = refusal::text("Clear", "another client is uploading");
                return vec![
                    warning(from, &text),
                    self.ack(from, Res::MAV_MISSION_DENIED, mission_type, 0),
                ];
            }
            Some(_) => self.upload = None,
            None => {}
        }
        let ids: Vec<u32> = kinds.iter().map(|&k| self.clear(k)).collect();
        let id = ids.first().copied().unwrap_or(0);
        vec![self.ack(from, Res::MAV_MISSION_ACCEPTED, mission_type, id)]
    }

    fn on_set_current(&mut self, from: Peer, seq: u16) -> Vec<Reply> {
        if usize::from(seq) < self.plan(PlanKind::Mission).items.len() {
            self.events.push(Event::SetCurrent(seq));
            return Vec::new();
        }
        let n = self.plan(PlanKind::Mission).items.len();
        let text = refusal::text(
            "Set current",
            format_args!("no item {seq}, mission has {n}"),
        );
        vec![warning(from, &text)]
    }
}

impl MissionServer {
    /// Refuse `to`'s operation on a `kind` plan with `code`: the STATUSTEXT saying `why`
    /// (built by [`refusal`]), then the MISSION_ACK.
    fn refuse(
        &self,
        to: Peer,
        kind: PlanKind,
        code: Res,
        why: impl std::fmt::Display,
    ) -> Vec<Reply> {
        let text = refusal::text(kind.name(), why);
        vec![warning(to, &text), self.ack(to, code, kind.into(), 0)]
    }

    /// Refuse item `seq` of `to`'s upload ([`Refused::new`]'s text), then the MISSION_ACK.
    fn refuse_item(
        &self,
        to: Peer,
        kind: PlanKind,
        seq: u16,
        code: Res,
        why: impl std::fmt::Display,
    ) -> Vec<Reply> {
        let r = Refused::new(kind, seq, code, why);
        vec![warning(to, &r.text), self.ack(to, code, kind.into(), 0)]
    }
}

/// A STATUSTEXT warning for `to`.
fn warning(to: Peer, text: &str) -> Reply {
    Reply {
        link: to.link,
        addr: to.addr,
        msg: MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            severity: MavSeverity::MAV_SEVERITY_WARNING,
            text: text.into(),
            id: 0,
            chunk_seq: 0,
        }),
    }
}
