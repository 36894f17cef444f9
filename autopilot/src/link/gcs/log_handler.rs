//! The MAVLink log download protocol (LOG_REQUEST_LIST → LOG_ENTRY, LOG_REQUEST_DATA →
//! LOG_DATA, LOG_REQUEST_END, LOG_ERASE) over the flight-log folder, served the way PX4's
//! `mavlink_log_handler` serves it. The protocol logic ([`LogHandler`]) reads no clock and
//! touches no file: it asks a [`LogStore`] for the folder's entries and for bytes, so it is
//! tested on an in-memory store; [`FsLogStore`] is the std-fs store the autopilot uses.
//!
//! # The folder
//! PX4's layout: `<log_dir>/YYYY-MM-DD/HH_MM_SS.ulg`, one ULog per flight (arming to
//! disarming), the name being the flight's start in UTC. Only regular files with such a name
//! in such a folder are logs. Anything else (other extensions, names that are not a valid
//! time, files outside a date folder, symlinks, symlinked date folders) is neither listed nor
//! erased. PX4 (`mavlink_log_handler.cpp`, 2024 rewrite) lists every regular file found in
//! any sub-folder and takes its time from the file's mtime; here the time comes from the
//! name, as the ULog writer names the file when the flight starts.
//!
//! # Ids
//! A listing is a snapshot taken when LOG_REQUEST_LIST arrives (PX4 rescans the folder on
//! every LOG_REQUEST_LIST too). Logs are sorted oldest first, id 0 the oldest: PX4 numbers
//! them in `readdir` order, which is no order at all; chronological ids do not change when
//! a later flight adds a file, so they stay stable across listings until an erase. At most
//! 65535 logs are listed (ids are u16), the newest ones. A log's size is its size at the
//! listing, and data are served up to that size only: the file of a flight in progress
//! grows, and a client (MAVSDK) must not see more bytes than LOG_ENTRY announced. List
//! again to see the new size.
//!
//! # Answers, and where they differ from PX4
//! * LOG_REQUEST_LIST(start, end): one LOG_ENTRY per id in `start..=min(end, n - 1)`
//!   (`end` 0xFFFF = all), `num_logs` = n, `last_log_num` = the last id of that range (PX4
//!   sends n there for end 0xFFFF, one past the last id). With no logs (or no folder yet), a
//!   single LOG_ENTRY with id 0 and num_logs 0, which the MAVLink spec asks for and MAVSDK
//!   reads as "no log files" (`log_files_impl.cpp process_log_entry`); PX4's 2024 handler
//!   sends nothing and MAVSDK times out. A start beyond the list gets nothing (as PX4).
//! * LOG_REQUEST_DATA(id, ofs, count): LOG_DATA of 90 bytes from `ofs` until
//!   `min(ofs + count, size)` (the last one shorter), paced on [`LogHandler::poll`]. A new
//!   request replaces the one in progress (MAVSDK re-requests missing parts this way). An id
//!   beyond the listing, or any data request before a listing, is ignored and stops the
//!   transfer in progress (PX4). An offset at or beyond the end, or a count of 0, is
//!   answered by one LOG_DATA with count 0 at that offset (PX4 before 2024 and ArduPilot do
//!   this; the 2024 PX4 handler sends nothing).
//! * LOG_REQUEST_END: stops the listing or transfer in progress (PX4); the listing is kept.
//! * LOG_ERASE: deletes every listed log and the date folders it leaves empty, then forgets
//!   the listing (PX4 deletes everything under its log folder; files that are not logs are
//!   left alone here). PX4 does not refuse it while armed, and neither does this handler,
//!   but the file of the flight in progress is never deleted: the one the ULog recorder
//!   writes (`FlightStack::flight_log`, set from arming to disarming) is spared.
//! * Armed: PX4's handler serves lists and data while armed (PX4-Autopilot issue 27025 is a
//!   download running into a new flight), so this one does too. ArduPilot refuses.
//!
//! # Pacing
//! PX4 sends up to 256 KiB per iteration of its mavlink thread, bounded by the free space of
//! the link's transmit buffer. Here [`LogHandler::poll`], called on every 2 ms link tick,
//! sends at most `per_tick` messages (LOG_ENTRY or LOG_DATA); the default
//! [`DEFAULT_PER_TICK`] = 32 is 16000 messages/s, 1.44 MB/s of log data at most, which
//! the service packs [`FRAMES_PER_DATAGRAM`] = 8 to a datagram (MAVSDK 4.1 on loopback
//! measured 1.1 MB/s; 16 a tick gave 0.70 MB/s). MAVSDK asks for a chunk at a time:
//! 512 LOG_DATA in `log_files_impl.h` (CHUNK_SIZE) on main; the 4.1 library logged 27
//! chunks for a 300 kB log, so 128 there.
//!
//! Not PX4: the last [`DEFAULT_TAIL_REPEAT`] = 8 LOG_DATA (one datagram) of every data
//! answer that ran to its end before the end of the log are sent once more on the next
//! poll. MAVSDK asks again for the missing parts of a chunk only once it holds the chunk's
//! last LOG_DATA, otherwise after 0.5 s without data, one range per timeout
//! (`check_and_request_missing_bins`); at 20 % datagram loss a lost end of chunk cost a
//! 0.5 s stall per hole (a 300 kB log took 23-29 s, 6-14 s with the repeat). A duplicate
//! rewrites the same bytes at the same offset. Answers that reach the end of the log are
//! not repeated: MAVProxy's `log download` ends on the short last LOG_DATA, starts the next
//! log and does not check LOG_DATA's id, so a late copy would land in the next file.
//! LOG_ENTRY is not repeated either (MAVProxy prints every LOG_ENTRY it gets).

use std::fs::File;
use std::io::{self, Read, Seek, SeekFrom};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use mavlink::dialects::common::{
    LOG_DATA_DATA, LOG_ENTRY_DATA, LOG_REQUEST_DATA_DATA, LOG_REQUEST_LIST_DATA, MavMessage,
};

/// Bytes of log data in one LOG_DATA.
pub const LOG_DATA_LEN: usize = 90;

/// Messages sent per link tick by default (see the module doc, Pacing).
pub const DEFAULT_PER_TICK: usize = 32;

/// The last messages of each answer sent again by default (see the module doc, Pacing):
/// one datagram's worth.
pub const DEFAULT_TAIL_REPEAT: usize = FRAMES_PER_DATAGRAM;

/// The most logs one listing holds: ids are u16, and 0xFFFF means "to the end" in a request.
pub const MAX_LOGS: usize = u16::MAX as usize;

/// A log store failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// An I/O operation on `path` failed.
    #[error("{op} {}: {source}", path.display())]
    Io {
        /// What was being done ("list", "read", "remove").
        op: &'static str,
        /// The path it was done on.
        path: PathBuf,
        /// The error.
        source: io::Error,
    },
}

/// What an entry inside a date folder is (symlinks are not followed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntryKind {
    /// A regular file.
    File,
    /// Anything else: a directory, a symlink, a device.
    Other,
}

/// One entry found inside a folder of the log folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanEntry {
    /// The folder's name (e.g. "2026-12-24").
    pub dir: String,
    /// The entry's name (e.g. "18_44_05.ulg").
    pub name: String,
    /// What it is.
    pub kind: EntryKind,
    /// Its size, bytes (0 unless a file).
    pub size_bytes: u64,
}

/// Where the logs are: the protocol's only access to files.
pub trait LogStore {
    /// Every entry of every real (not symlinked) folder directly inside the log folder. A
    /// missing log folder has no entries.
    fn scan(&mut self) -> Result<Vec<ScanEntry>, StoreError>;
    /// Read from `dir/name` at `offset` (bytes) into `buf` until it is full or the file
    /// ends; the bytes read.
    fn read_at(
        &mut self,
        dir: &str,
        name: &str,
        offset: u64,
        buf: &mut [u8],
    ) -> Result<usize, StoreError>;
    /// Delete the file `dir/name`.
    fn remove(&mut self, dir: &str, name: &str) -> Result<(), StoreError>;
    /// Delete the folder `dir` if it is empty; whether it was deleted.
    fn remove_dir_if_empty(&mut self, dir: &str) -> Result<bool, StoreError>;
}

/// A store with no logs (the autopilot runs without a log folder).
#[derive(Debug, Default, Clone, Copy)]
pub struct NoLogs;

impl LogStore for NoLogs {
    fn scan(&mut self) -> Result<Vec<ScanEntry>, StoreError> {
        Ok(Vec::new())
    }
    fn read_at(&mut self, _: &str, _: &str, _: u64, _: &mut [u8]) -> Result<usize, StoreError> {
        Ok(0)
    }
    fn remove(&mut self, _: &str, _: &str) -> Result<(), StoreError> {
        Ok(())
    }
    fn remove_dir_if_empty(&mut self, _: &str) -> Result<bool, StoreError> {
        Ok(false)
    }
}

/// One listed log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogFile {
    /// Its date folder ("YYYY-MM-DD").
    pub dir: String,
    /// Its file name ("HH_MM_SS.ulg").
    pub name: String,
    /// Its size at the listing, bytes (saturated at u32::MAX, LOG_ENTRY's field).
    pub size_bytes: u32,
    /// The flight's start from the name, UTC seconds since 1970 (0 if beyond u32).
    pub time_utc_s: u32,
}

/// Days since 1970-01-01 of a proleptic Gregorian date (`month` 1..=12).
fn days_since_epoch(year: i64, month: u32, day: u32) -> i64 {
    // Count years from March, so that the leap day ends the year.
    let (y, m) = if month <= 2 {
        (year - 1, i64::from(month) + 9)
    } else {
        (year, i64::from(month) - 3)
    };
    let era = y.div_euclid(400);
    let year_of_era = y.rem_euclid(400);
    let day_of_year = (153 * m + 2) / 5 + i64::from(day) - 1;
    let day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
    // 719468 days from 0000-03-01 to 1970-01-01.
    era * 146_097 + day_of_era - 719_468
}

fn days_in_month(year: i64, month: u32) -> u32 {
    match month {
        4 | 6 | 9 | 11 => 30,
        2 if (year % 4 == 0 && year % 100 != 0) || year % 400 == 0 => 29,
        2 => 28,
        _ => 31,
    }
}

/// `n` ASCII digits at `s[at..]` as a number.
fn digits(s: &[u8], at: usize, n: usize) -> Option<u32> {
    let part = s.get(at..at + n)?;
    part.iter().try_fold(0u32, |acc, &b| {
        b.is_ascii_digit().then(|| acc * 10 + u32::from(b - b'0'))
    })
}

/// The UTC time (seconds since 1970) a log's folder and file name give, if they are a
/// valid `YYYY-MM-DD` and `HH_MM_SS.ulg`. Times before 1970 or beyond u32 give 0.
pub fn log_time_utc(dir: &str, name: &str) -> Option<u32> {
    let d = dir.as_bytes();
    let n = name.as_bytes();
    if d.len() != 10 || d[4] != b'-' || d[7] != b'-' {
        return None;
    }
    if n.len() != 12 || n[2] != b'_' || n[5] != b'_' || !name.ends_with(".ulg") {
        return None;
    }
    let year = i64::from(digits(d, 0, 4)?);
    let month = digits(d, 5, 2)?;
    let day = digits(d, 8, 2)?;
    let (h, m, s) = (digits(n, 0, 2)?, digits(n, 3, 2)?, digits(n, 6, 2)?);
    if !(1..=12).contains(&month) || day == 0 || day > days_in_month(year, month) {
        return None;
    }
    if h > 23 || m > 59 || s > 59 {
        return None;
    }
    let t = days_since_epoch(year, month, day) * 86_400 + i64::from(h * 3600 + m * 60 + s);
    Some(u32::try_from(t).unwrap_or(0))
}

/// The logs among a scan's entries, oldest first, at most [`MAX_LOGS`] (the newest).
pub fn listing(entries: Vec<ScanEntry>) -> Vec<LogFile> {
    let mut logs: Vec<LogFile> = entries
        .into_iter()
        .filter(|e| e.kind == EntryKind::File)
        .filter_map(|e| {
            let time_utc_s = log_time_utc(&e.dir, &e.name)?;
            Some(LogFile {
                size_bytes: u32::try_from(e.size_bytes).unwrap_or(u32::MAX),
                time_utc_s,
                dir: e.dir,
                name: e.name,
            })
        })
        .collect();
    // The names are fixed-width, so their order is the flights' order.
    logs.sort_by(|a, b| (&a.dir, &a.name).cmp(&(&b.dir, &b.name)));
    if logs.len() > MAX_LOGS {
        logs.drain(..logs.len() - MAX_LOGS);
    }
    logs
}

/// What is being sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Pending {
    Nothing,
    /// LOG_ENTRY for ids `next..=last`.
    Entries {
        next: u16,
        last: u16,
    },
    /// The single "no logs" LOG_ENTRY.
    NoLogs,
    /// LOG_DATA of log `id` from `ofs` to `end` (bytes) of the request from `from`; `tail`
    /// once the end is being sent again.
    Data {
        id: u16,
        from: u32,
        ofs: u32,
        end: u32,
        tail: bool,
    },
    /// One LOG_DATA with count 0 at `ofs`: nothing there to send.
    EmptyData {
        id: u16,
        ofs: u32,
    },
}

/// What an erase did.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Erased {
    /// Logs deleted.
    pub files: usize,
    /// Date folders deleted (left empty).
    pub folders: usize,
    /// The log spared as the flight in progress, if any ("dir/name").
    pub kept: Option<String>,
}

/// The log download protocol of one link (PX4 has one handler per MAVLink instance).
#[derive(Debug, Clone)]
pub struct LogHandler {
    listing: Option<Vec<LogFile>>,
    pending: Pending,
    per_tick: usize,
    tail_repeat: usize,
}

impl Default for LogHandler {
    fn default() -> Self {
        Self::new(DEFAULT_PER_TICK, DEFAULT_TAIL_REPEAT)
    }
}

impl LogHandler {
    /// A handler sending at most `per_tick` messages per [`Self::poll`] (at least 1), and
    /// the last `tail_repeat` messages of each answer again on the next poll (module doc,
    /// Pacing; at most `per_tick`, 0 = never).
    pub fn new(per_tick: usize, tail_repeat: usize) -> Self {
        let per_tick = per_tick.max(1);
        Self {
            listing: None,
            pending: Pending::Nothing,
            per_tick,
            tail_repeat: tail_repeat.min(per_tick),
        }
    }

    /// The current listing (None before the first LOG_REQUEST_LIST and after an erase).
    pub fn listing(&self) -> Option<&[LogFile]> {
        self.listing.as_deref()
    }

    /// Whether a listing or transfer is in progress.
    pub fn is_busy(&self) -> bool {
        self.pending != Pending::Nothing
    }

    /// LOG_REQUEST_LIST: list the folder again and start sending LOG_ENTRY. On a store
    /// error nothing is sent and the previous listing is kept.
    pub fn request_list(
        &mut self,
        req: &LOG_REQUEST_LIST_DATA,
        store: &mut (impl LogStore + ?Sized),
    ) -> Result<(), StoreError> {
        let logs = listing(store.scan()?);
        self.pending = match logs.len() {
            0 => Pending::NoLogs,
            n => {
                let last_id = (n - 1) as u16;
                let last = req.end.min(last_id);
                if req.start > last {
                    Pending::Nothing
                } else {
                    Pending::Entries {
                        next: req.start,
                        last,
                    }
                }
            }
        };
        self.listing = Some(logs);
        Ok(())
    }

    /// LOG_REQUEST_DATA: start (or restart) sending a log's bytes.
    pub fn request_data(&mut self, req: &LOG_REQUEST_DATA_DATA) {
        let Some(log) = self
            .listing
            .as_ref()
            .and_then(|l| l.get(usize::from(req.id)))
        else {
            self.pending = Pending::Nothing;
            return;
        };
        let end = u64::from(req.ofs) + u64::from(req.count);
        let end = end.min(u64::from(log.size_bytes)) as u32;
        self.pending = if req.ofs >= end {
            Pending::EmptyData {
                id: req.id,
                ofs: req.ofs,
            }
        } else {
            Pending::Data {
                id: req.id,
                from: req.ofs,
                ofs: req.ofs,
                end,
                tail: false,
            }
        };
    }

    /// LOG_REQUEST_END: stop sending.
    pub fn request_end(&mut self) {
        self.pending = Pending::Nothing;
    }

    /// LOG_ERASE: delete every log (of a fresh scan) but the flight in progress,
    /// `in_progress` (`YYYY-MM-DD/HH_MM_SS.ulg`, the one the recorder writes); the listing is
    /// forgotten. Stops at the first store error, with what was deleted before it gone.
    pub fn erase(
        &mut self,
        store: &mut (impl LogStore + ?Sized),
        in_progress: Option<&str>,
    ) -> Result<Erased, StoreError> {
        self.pending = Pending::Nothing;
        self.listing = None;
        let mut logs = listing(store.scan()?);
        let mut erased = Erased::default();
        if let Some(keep) = in_progress
            && let Some(i) = logs
                .iter()
                .position(|l| keep == format!("{}/{}", l.dir, l.name))
        {
            let kept = logs.remove(i);
            erased.kept = Some(format!("{}/{}", kept.dir, kept.name));
        }
        let mut dirs: Vec<String> = Vec::new();
        for log in &logs {
            store.remove(&log.dir, &log.name)?;
            erased.files += 1;
            if dirs.last() != Some(&log.dir) {
                dirs.push(log.dir.clone());
            }
        }
        for dir in &dirs {
            if store.remove_dir_if_empty(dir)? {
                erased.folders += 1;
            }
        }
        Ok(erased)
    }

    /// The messages due now, at most `per_tick`. A read error stops the transfer.
    pub fn poll(
        &mut self,
        store: &mut (impl LogStore + ?Sized),
    ) -> Result<Vec<MavMessage>, StoreError> {
        let mut out = Vec::new();
        match self.pending {
            Pending::Nothing => {}
            Pending::NoLogs => {
                out.push(MavMessage::LOG_ENTRY(LOG_ENTRY_DATA {
                    time_utc: 0,
                    size: 0,
                    id: 0,
                    num_logs: 0,
                    last_log_num: 0,
                }));
                self.pending = Pending::Nothing;
            }
            Pending::Entries { next, last } => {
                let logs = self.listing.as_deref().unwrap_or_default();
                let num_logs = logs.len() as u16;
                let mut id = next;
                self.pending = loop {
                    if out.len() >= self.per_tick {
                        break Pending::Entries { next: id, last };
                    }
                    let Some(log) = logs.get(usize::from(id)) else {
                        break Pending::Nothing;
                    };
                    out.push(MavMessage::LOG_ENTRY(LOG_ENTRY_DATA {
                        time_utc: log.time_utc_s,
                        size: log.size_bytes,
                        id,
                        num_logs,
                        last_log_num: last,
                    }));
                    if id >= last {
                        break Pending::Nothing;
                    }
                    id += 1;
                };
            }
            Pending::EmptyData { id, ofs } => {
                out.push(log_data(id, ofs, &[]));
                self.pending = Pending::Nothing;
            }
            Pending::Data {
                id,
                from,
                ofs,
                end,
                tail,
            } => {
                self.pending = Pending::Nothing;
                let Some(log) = self.listing.as_ref().and_then(|l| l.get(usize::from(id))) else {
                    return Ok(out);
                };
                let want = ((end - ofs) as usize).min(self.per_tick * LOG_DATA_LEN);
                let mut buf = vec![0u8; want];
                let got = store.read_at(&log.dir, &log.name, u64::from(ofs), &mut buf)?;
                let mut at = ofs;
                for chunk in buf[..got].chunks(LOG_DATA_LEN) {
                    out.push(log_data(id, at, chunk));
                    at += chunk.len() as u32;
                }
                // A file shorter than listed (truncated or replaced): stop at its end.
                if got == want && at < end {
                    self.pending = Pending::Data {
                        id,
                        from,
                        ofs: at,
                        end,
                        tail,
                    };
                } else if got == want && !tail && self.tail_repeat > 0 && end < log.size_bytes {
                    // The answer's last `tail_repeat` messages once more, on the next poll
                    // (not at the end of the log: module doc, Pacing).
                    let messages = (end - from).div_ceil(LOG_DATA_LEN as u32);
                    let repeat = (self.tail_repeat as u32).min(messages);
                    self.pending = Pending::Data {
                        id,
                        from,
                        ofs: from + (messages - repeat) * LOG_DATA_LEN as u32,
                        end,
                        tail: true,
                    };
                }
            }
        }
        Ok(out)
    }
}

/// A LOG_DATA carrying `bytes` (at most 90) at `ofs`.
fn log_data(id: u16, ofs: u32, bytes: &[u8]) -> MavMessage {
    let mut data = [0u8; LOG_DATA_LEN];
    let n = bytes.len().min(LOG_DATA_LEN);
    data[..n].copy_from_slice(&bytes[..n]);
    MavMessage::LOG_DATA(LOG_DATA_DATA {
        ofs,
        id,
        count: n as u8,
        data,
    })
}

/// LOG_DATA and LOG_ENTRY frames packed into one datagram by the service (8 LOG_DATA
/// frames are at most 8 × 122 = 976 bytes, signed).
pub const FRAMES_PER_DATAGRAM: usize = 8;

/// Messages for one link's requester.
#[derive(Debug, Clone)]
pub struct LogReplies {
    /// The link.
    pub link: usize,
    /// The requester's address on it.
    pub peer: SocketAddr,
    /// The messages, in order.
    pub messages: Vec<MavMessage>,
}

/// The log download service of the vehicle: a [`LogHandler`] per link, each answering the
/// last address that asked on its link, over one store. Store errors are logged here.
pub struct LogService {
    store: Box<dyn LogStore + Send>,
    links: Vec<(LogHandler, Option<SocketAddr>)>,
}

impl std::fmt::Debug for LogService {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogService")
            .field("links", &self.links)
            .finish_non_exhaustive()
    }
}

impl LogService {
    /// The service of `links` links over the folder `log_dir` (None: no logs, every
    /// listing is empty).
    pub fn new(log_dir: Option<&Path>, links: usize) -> Self {
        let store: Box<dyn LogStore + Send> = match log_dir {
            Some(dir) => Box::new(FsLogStore::new(dir)),
            None => Box::new(NoLogs),
        };
        Self::with_store(store, links)
    }

    /// The service over any store (tests).
    pub fn with_store(store: Box<dyn LogStore + Send>, links: usize) -> Self {
        Self {
            store,
            links: (0..links).map(|_| (LogHandler::default(), None)).collect(),
        }
    }

    /// The target (system, component) of a log protocol request; None for other messages.
    pub fn target(msg: &MavMessage) -> Option<(u8, u8)> {
        match msg {
            MavMessage::LOG_REQUEST_LIST(m) => Some((m.target_system, m.target_component)),
            MavMessage::LOG_REQUEST_DATA(m) => Some((m.target_system, m.target_component)),
            MavMessage::LOG_REQUEST_END(m) => Some((m.target_system, m.target_component)),
            MavMessage::LOG_ERASE(m) => Some((m.target_system, m.target_component)),
            _ => None,
        }
    }

    /// A log protocol request from `peer` on `link` (already known to be addressed to us);
    /// LOG_ERASE spares `in_progress`, the flight log being written.
    pub fn on_message(
        &mut self,
        link: usize,
        peer: SocketAddr,
        msg: &MavMessage,
        in_progress: Option<&str>,
    ) {
        let Some((handler, requester)) = self.links.get_mut(link) else {
            return;
        };
        *requester = Some(peer);
        match msg {
            MavMessage::LOG_REQUEST_LIST(m) => {
                if let Err(e) = handler.request_list(m, self.store.as_mut()) {
                    tracing::warn!("log list: {e}");
                }
            }
            MavMessage::LOG_REQUEST_DATA(m) => handler.request_data(m),
            MavMessage::LOG_REQUEST_END(_) => handler.request_end(),
            MavMessage::LOG_ERASE(_) => match handler.erase(self.store.as_mut(), in_progress) {
                Ok(e) => tracing::info!(
                    files = e.files,
                    folders = e.folders,
                    kept = e.kept.as_deref().unwrap_or("-"),
                    "logs erased"
                ),
                Err(e) => tracing::warn!("log erase: {e}"),
            },
            _ => {}
        }
    }

    /// Whether a link's listing or download is being sent ([`Self::poll`] has messages).
    pub fn is_busy(&self) -> bool {
        self.links
            .iter()
            .any(|(handler, requester)| requester.is_some() && handler.is_busy())
    }

    /// Every link's messages due now (at most the handler's per-tick bound each).
    pub fn poll(&mut self) -> Vec<LogReplies> {
        let mut out = Vec::new();
        for (link, (handler, requester)) in self.links.iter_mut().enumerate() {
            let (Some(peer), true) = (*requester, handler.is_busy()) else {
                continue;
            };
            match handler.poll(self.store.as_mut()) {
                Ok(messages) if !messages.is_empty() => out.push(LogReplies {
                    link,
                    peer,
                    messages,
                }),
                Ok(_) => {}
                Err(e) => tracing::warn!("log download: {e}"),
            }
        }
        out
    }
}

/// The log folder on disk.
#[derive(Debug)]
pub struct FsLogStore {
    root: PathBuf,
    /// The file read last, kept open between ticks.
    open: Option<(PathBuf, File)>,
}

impl FsLogStore {
    /// The store of the folder `root` (which need not exist yet).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self {
            root: root.into(),
            open: None,
        }
    }

    /// The log folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    fn io<'a>(op: &'static str, path: &'a Path) -> impl FnOnce(io::Error) -> StoreError + 'a {
        move |source| StoreError::Io {
            op,
            path: path.to_path_buf(),
            source,
        }
    }
}

impl LogStore for FsLogStore {
    fn scan(&mut self) -> Result<Vec<ScanEntry>, StoreError> {
        let top = match std::fs::read_dir(&self.root) {
            Ok(t) => t,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(Self::io("list", &self.root)(e)),
        };
        let mut out = Vec::new();
        for dir in top {
            let dir = dir.map_err(Self::io("list", &self.root))?;
            // DirEntry::file_type does not follow symlinks.
            let is_dir = dir.file_type().is_ok_and(|t| t.is_dir());
            let Some(dir_name) = dir.file_name().to_str().map(str::to_owned) else {
                continue;
            };
            if !is_dir {
                continue;
            }
            let path = dir.path();
            let inner = std::fs::read_dir(&path).map_err(Self::io("list", &path))?;
            for entry in inner {
                let entry = entry.map_err(Self::io("list", &path))?;
                let Some(name) = entry.file_name().to_str().map(str::to_owned) else {
                    continue;
                };
                let is_file = entry.file_type().is_ok_and(|t| t.is_file());
                let size_bytes = if is_file {
                    entry.metadata().map(|m| m.len()).unwrap_or(0)
                } else {
                    0
                };
                out.push(ScanEntry {
                    dir: dir_name.clone(),
                    name,
                    kind: if is_file {
                        EntryKind::File
                    } else {
                        EntryKind::Other
                    },
                    size_bytes,
                });
            }
        }
        Ok(out)
    }

    fn read_at(
        &mut self,
        dir: &str,
        name: &str,
        offset: u64,
        buf: &mut [u8],
    ) -> Result<usize, StoreError> {
        let path = self.root.join(dir).join(name);
        let file = match &mut self.open {
            Some((p, f)) if *p == path => f,
            slot => {
                let f = File::open(&path).map_err(Self::io("read", &path))?;
                &mut slot.insert((path.clone(), f)).1
            }
        };
        file.seek(SeekFrom::Start(offset))
            .map_err(Self::io("read", &path))?;
        let mut got = 0;
        while got < buf.len() {
            match file.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(Self::io("read", &path)(e)),
            }
        }
        Ok(got)
    }

    fn remove(&mut self, dir: &str, name: &str) -> Result<(), StoreError> {
        let path = self.root.join(dir).join(name);
        if self.open.as_ref().is_some_and(|(p, _)| *p == path) {
            self.open = None;
        }
        std::fs::remove_file(&path).map_err(Self::io("remove", &path))
    }

    fn remove_dir_if_empty(&mut self, dir: &str) -> Result<bool, StoreError> {
        let path = self.root.join(dir);
        let mut entries = std::fs::read_dir(&path).map_err(Self::io("list", &path))?;
        if entries.next().is_some() {
            return Ok(false);
        }
        std::fs::remove_dir(&path).map_err(Self::io("remove", &path))?;
        Ok(true)
    }
}

#[cfg(test)]
#[path = "log_handler_tests.rs"]
mod tests;
