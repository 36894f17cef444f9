//! # MAVLink FTP server
//!
//! The FILE_TRANSFER_PROTOCOL service (MAVLink devguide `services/ftp.md`), over the sandbox
//! of [`vfs`]: `/log` (read, remove), `/data` (read, write), `/@PARAM/param.pck` (read).
//! No socket and no clock: [`Server::handle`] answers one request, [`Server::poll`] (every
//! link tick) sends burst packets, finishes long CRCs and closes idle sessions; the caller
//! passes wall-clock milliseconds in. File I/O happens here, bounded per call.
//!
//! ## Layout
//! - [`wire`]: the 251-byte payload, opcodes, NAK codes (pure).
//! - [`vfs`]: path parsing (pure) and the sandbox's resolution.
//! - [`crc`]: the CRC32 variant of CalcFileCRC32 (pure).
//! - [`param_pck`]: the packed parameter file (pure).
//!
//! ## Behaviour the clients need (where it was read)
//! - Sessions are chosen by the client and echoed: MAVSDK always uses session 0 and never
//!   reads the one an ACK carries (`mavlink_ftp_client.h` `_session = 0`); MAVProxy 1.8.75
//!   picks its own ids and routes replies by the session byte (`mavproxy_ftp.py`
//!   `_packet_worker`). Sessions are keyed by (sender system, component, session id), at
//!   most [`MAX_SESSIONS`] (MAVProxy's default `max_sessions`, ArduPilot's count).
//! - A reply's seq is the request's + 1, its `req_opcode` the request's opcode, its offset
//!   the request's (MAVProxy finds a write's block from the ACK's offset).
//! - A repeated request (same sender, session and bytes within [`DUPLICATE_WINDOW_MS`])
//!   gets the cached reply again instead of acting twice (devguide "Timeouts/Resending";
//!   PX4 does the same). A repeated BurstReadFile restarts the burst.
//! - Burst packets carry consecutive seq numbers (MAVSDK drops a reply whose seq equals the
//!   last one it saw), at most [`BURST_PACKETS_PER_POLL`] per poll; a burst ends with
//!   `burst_complete = 1` at the end of the file or after [`BURST_MAX_BYTES`] (PX4 ends its
//!   bursts after ~35 kB too); a burst at or past the end is a NAK EOF.
//! - ListDirectory at an index at or past the last entry is a NAK EOF, also for an empty
//!   folder (MAVProxy would ask again forever after an empty ACK).
//! - CreateFile never replaces a file (FileExists, as PX4's `O_EXCL`); its data goes to a
//!   hidden staging file that is linked into place on TerminateSession/ResetSessions
//!   (MAVSDK waits for that ACK before it reports success; QGC resets instead). A session
//!   that times out or a write that failed leaves no file behind. OpenFileWO writes in
//!   place (the opcode asks to modify that file).

pub mod crc;
pub mod param_pck;
pub mod vfs;
pub mod wire;

#[cfg(test)]
mod tests;

use std::collections::{BTreeMap, VecDeque};
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::net::SocketAddr;
use std::path::PathBuf;

use crate::flight::stack::StackConfig;
pub use vfs::{Area, Node, Sandbox, VfsError};
use wire::{HEADER_LEN, MAX_DATA, NAK};
pub use wire::{Nak, Opcode, PAYLOAD_LEN, Payload};

/// Sessions open at once, over all clients.
pub const MAX_SESSIONS: usize = 5;
/// A session without a request for this long is closed (an unfinished upload discarded), ms.
pub const SESSION_TIMEOUT_MS: u64 = 5000;
/// A request repeated within this long after its last copy gets the cached reply, ms.
pub const DUPLICATE_WINDOW_MS: u64 = 3000;
/// Burst packets sent per [`Server::poll`] (every 2 ms: up to 4000 packets, ~950 kB/s).
pub const BURST_PACKETS_PER_POLL: usize = 8;
/// A burst ends (burst_complete) after this many bytes; the client asks for the next, B.
pub const BURST_MAX_BYTES: u32 = 32 * 1024;
/// CRC32 of files up to this size is computed at once; larger ones over several polls, B.
pub const CRC_INLINE_BYTES: u64 = 64 * 1024;
/// Bytes a long CRC32 reads per poll (~0.15 ms of table CRC: the poll runs under the
/// flight stack's lock).
pub const CRC_BYTES_PER_POLL: usize = 64 * 1024;
/// Replies kept for repeated requests.
const REPLY_CACHE: usize = 16;

/// Linux errno values sent with [`Nak::FailErrno`] for conditions found without a syscall.
mod errno {
    pub const ENOTDIR: u8 = 20;
    pub const EISDIR: u8 = 21;
    pub const EINVAL: u8 = 22;
    pub const EFBIG: u8 = 27;
}

/// Who sent a request, and where its replies go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Requester {
    /// Link index.
    pub link: usize,
    /// The sender's address.
    pub peer: SocketAddr,
    /// The sender's MAVLink system id (the reply's target_system).
    pub system_id: u8,
    /// The sender's component id (the reply's target_component: MAVProxy drops replies
    /// addressed to another component).
    pub component_id: u8,
}

/// One payload to send.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// The requester it answers.
    pub to: Requester,
    /// The payload.
    pub payload: Payload,
}

/// The server's folders.
#[derive(Debug, Clone, Default)]
pub struct FtpConfig {
    /// Served as `/log` (read, remove).
    pub log_dir: Option<PathBuf>,
    /// Served as `/data` (read, write).
    pub data_dir: Option<PathBuf>,
}

type Key = (u8, u8, u8);

/// An upload's staging file and where it goes.
#[derive(Debug)]
struct Staged {
    temp: PathBuf,
    target: PathBuf,
}

#[derive(Debug)]
enum Source {
    /// A host file open for reading, with its size at open (B).
    Read { file: File, size: u32 },
    /// A file built at open (param.pck).
    Memory(Vec<u8>),
    /// A host file open for writing.
    Write {
        file: File,
        staged: Option<Staged>,
        failed: bool,
    },
}

#[derive(Debug)]
struct Burst {
    /// The BurstReadFile request (session, opcode, for the replies).
    request: Payload,
    /// Next byte to send.
    offset: u32,
    /// Seq of the next packet.
    seq: u16,
    /// Data bytes per packet.
    chunk: usize,
    /// Bytes sent in this burst.
    sent: u32,
}

#[derive(Debug)]
struct Session {
    owner: Requester,
    source: Source,
    last_ms: u64,
    burst: Option<Burst>,
}

#[derive(Debug)]
struct Cached {
    key: Key,
    request: Vec<u8>,
    reply: Payload,
    at_ms: u64,
}

#[derive(Debug)]
struct CrcJob {
    key: Key,
    owner: Requester,
    request: Payload,
    request_bytes: Vec<u8>,
    file: File,
    crc: u32,
}

/// What a request produced.
enum Outcome {
    /// Reply with this.
    Reply(Payload),
    /// Nothing now: a burst or a CRC job will answer from [`Server::poll`].
    Later,
}

/// The MAVLink FTP server.
#[derive(Debug)]
pub struct Server {
    sandbox: Sandbox,
    /// The flight log being written (host path): never removed.
    in_progress: Option<PathBuf>,
    sessions: BTreeMap<Key, Session>,
    cache: VecDeque<Cached>,
    crc_jobs: VecDeque<CrcJob>,
    uploads: u32,
}

fn io_nak(e: &io::Error) -> Nak {
    match e.kind() {
        io::ErrorKind::NotFound => Nak::FileNotFound,
        io::ErrorKind::AlreadyExists => Nak::FileExists,
        _ => e.raw_os_error().map_or(Nak::Fail, |n| {
            Nak::FailErrno(u8::try_from(n).unwrap_or(u8::MAX))
        }),
    }
}

impl From<VfsError> for Nak {
    fn from(e: VfsError) -> Self {
        match e {
            VfsError::Protected => Nak::FileProtected,
            VfsError::NotFound => Nak::FileNotFound,
            VfsError::Io(e) => io_nak(&e),
        }
    }
}

impl From<io::Error> for Nak {
    fn from(e: io::Error) -> Self {
        io_nak(&e)
    }
}

/// The bytes that identify a request: header and used data.
fn request_bytes(raw: &[u8; PAYLOAD_LEN]) -> Vec<u8> {
    let used = usize::from(raw[4]).min(MAX_DATA);
    raw[..HEADER_LEN + used].to_vec()
}

/// Read into `buf` from `offset` until it is full or the file ends; the bytes read.
fn read_at(file: &mut File, offset: u64, buf: &mut [u8]) -> io::Result<usize> {
    file.seek(SeekFrom::Start(offset))?;
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl Source {
    fn size(&self) -> Option<u32> {
        match self {
            Self::Read { size, .. } => Some(*size),
            Self::Memory(v) => Some(v.len() as u32),
            Self::Write { .. } => None,
        }
    }

    /// Up to `buf.len()` bytes from `offset`; Err(Eof) at or past the end.
    fn read(&mut self, offset: u32, buf: &mut [u8]) -> Result<usize, Nak> {
        let size = self.size().ok_or(Nak::InvalidSession)?;
        if offset >= size {
            return Err(Nak::Eof);
        }
        match self {
            Self::Read { file, .. } => Ok(read_at(file, u64::from(offset), buf)?),
            Self::Memory(v) => {
                let start = offset as usize;
                let n = buf.len().min(v.len() - start);
                buf[..n].copy_from_slice(&v[start..start + n]);
                Ok(n)
            }
            Self::Write { .. } => Err(Nak::InvalidSession),
        }
    }
}

/// The data bytes of a request, as its `size` says.
fn data(req: &Payload) -> &[u8] {
    &req.data[..usize::from(req.size).min(req.data.len())]
}

/// A host path inside an area that may be written (`/data`).
fn writable(node: Node) -> Result<PathBuf, Nak> {
    match node {
        Node::Host {
            area: Area::Data,
            path,
        } => Ok(path),
        _ => Err(Nak::FileProtected),
    }
}

/// A host path inside an area whose files may be removed (`/data`, `/log`).
fn removable(node: Node) -> Result<PathBuf, Nak> {
    match node {
        Node::Host {
            area: Area::Data | Area::Log,
            path,
        } => Ok(path),
        _ => Err(Nak::FileProtected),
    }
}

impl Server {
    /// A server over `config`'s folders; `data_dir` is created if missing (uploads need it).
    pub fn new(config: FtpConfig) -> Self {
        if let Some(d) = &config.data_dir
            && let Err(e) = fs::create_dir_all(d)
        {
            tracing::warn!(dir = %d.display(), "ftp: cannot create the data folder: {e}");
        }
        Self {
            sandbox: Sandbox {
                log_dir: config.log_dir,
                data_dir: config.data_dir,
            },
            in_progress: None,
            sessions: BTreeMap::new(),
            cache: VecDeque::new(),
            crc_jobs: VecDeque::new(),
            uploads: 0,
        }
    }

    /// Open sessions (for tests and status).
    pub fn open_sessions(&self) -> usize {
        self.sessions.len()
    }

    /// The flight log being written now (`YYYY-MM-DD/HH_MM_SS.ulg` in the log folder, from
    /// `FlightStack::flight_log`): a RemoveFile of it is refused with FileProtected.
    pub fn set_log_in_progress(&mut self, name: Option<&str>) {
        self.in_progress = match (name, self.sandbox.dir(Area::Log)) {
            (Some(n), Some(dir)) => Some(dir.join(n)),
            _ => None,
        };
    }

    /// Answer one FILE_TRANSFER_PROTOCOL payload from `from` at `now_ms`; `config` is the
    /// parameter set `@PARAM/param.pck` is built from.
    pub fn handle(
        &mut self,
        from: Requester,
        raw: &[u8; PAYLOAD_LEN],
        now_ms: u64,
        config: &StackConfig,
    ) -> Vec<Reply> {
        let req = Payload::decode(raw);
        let key = (from.system_id, from.component_id, req.session);
        let bytes = request_bytes(raw);
        if let Some(s) = self.sessions.get_mut(&key) {
            s.last_ms = now_ms;
            s.owner = from;
        }
        let is_burst = req.opcode == Opcode::BurstReadFile.to_u8();
        if !is_burst {
            if let Some(c) = self.cache.iter_mut().find(|c| {
                c.key == key
                    && c.request == bytes
                    && now_ms.saturating_sub(c.at_ms) <= DUPLICATE_WINDOW_MS
            }) {
                c.at_ms = now_ms;
                return vec![Reply {
                    to: from,
                    payload: c.reply.clone(),
                }];
            }
            if self
                .crc_jobs
                .iter()
                .any(|j| j.key == key && j.request_bytes == bytes)
            {
                // Still computing: the answer will come.
                return Vec::new();
            }
        }
        let outcome = match self.execute(from, key, &req, &bytes, now_ms, config) {
            Ok(o) => o,
            Err(nak) => Outcome::Reply(req.nak(nak)),
        };
        match outcome {
            Outcome::Reply(reply) => {
                if !is_burst {
                    self.remember(key, bytes, reply.clone(), now_ms);
                }
                vec![Reply {
                    to: from,
                    payload: reply,
                }]
            }
            Outcome::Later => Vec::new(),
        }
    }

    fn remember(&mut self, key: Key, request: Vec<u8>, reply: Payload, now_ms: u64) {
        self.cache.retain(|c| c.key != key);
        if self.cache.len() >= REPLY_CACHE {
            self.cache.pop_front();
        }
        self.cache.push_back(Cached {
            key,
            request,
            reply,
            at_ms: now_ms,
        });
    }

    fn execute(
        &mut self,
        from: Requester,
        key: Key,
        req: &Payload,
        bytes: &[u8],
        now_ms: u64,
        config: &StackConfig,
    ) -> Result<Outcome, Nak> {
        if usize::from(req.size) > MAX_DATA {
            return Err(Nak::InvalidDataSize);
        }
        let Some(op) = Opcode::from_u8(req.opcode) else {
            return Err(Nak::UnknownCommand);
        };
        let ack = |data: Vec<u8>| Ok(Outcome::Reply(req.ack(data)));
        match op {
            Opcode::None => ack(Vec::new()),
            Opcode::TerminateSession => {
                let s = self.sessions.remove(&key).ok_or(Nak::InvalidSession)?;
                self.crc_jobs.retain(|j| j.key != key);
                close(s, true)?;
                ack(Vec::new())
            }
            Opcode::ResetSessions => {
                let mine: Vec<Key> = self
                    .sessions
                    .keys()
                    .filter(|k| (k.0, k.1) == (key.0, key.1))
                    .copied()
                    .collect();
                self.crc_jobs
                    .retain(|j| (j.key.0, j.key.1) != (key.0, key.1));
                let mut result = Ok(());
                for k in mine {
                    if let Some(s) = self.sessions.remove(&k) {
                        let r = close(s, true);
                        if result.is_ok() {
                            result = r;
                        }
                    }
                }
                result?;
                ack(Vec::new())
            }
            Opcode::ListDirectory => ack(self.list(data(req), req.offset, false, config)?),
            Opcode::ListDirectoryWithTime => ack(self.list(data(req), req.offset, true, config)?),
            Opcode::OpenFileRO => {
                self.check_new_session(key)?;
                let source = match self.sandbox.resolve(data(req))? {
                    Node::Root | Node::AreaRoot(_) => return Err(Nak::FailErrno(errno::EISDIR)),
                    Node::ParamPck => Source::Memory(param_pck::build(config)),
                    Node::Host { path, .. } => open_read(&path)?,
                };
                let size = source.size().unwrap_or(0);
                self.sessions.insert(
                    key,
                    Session {
                        owner: from,
                        source,
                        last_ms: now_ms,
                        burst: None,
                    },
                );
                ack(size.to_le_bytes().to_vec())
            }
            Opcode::ReadFile => {
                let s = self.sessions.get_mut(&key).ok_or(Nak::InvalidSession)?;
                let want = match usize::from(req.size) {
                    0 => MAX_DATA,
                    n => n.min(MAX_DATA),
                };
                let mut buf = vec![0u8; want];
                let n = s.source.read(req.offset, &mut buf)?;
                buf.truncate(n);
                ack(buf)
            }
            Opcode::BurstReadFile => {
                let s = self.sessions.get_mut(&key).ok_or(Nak::InvalidSession)?;
                if s.source.size().is_none() {
                    return Err(Nak::InvalidSession);
                }
                let chunk = match usize::from(req.size) {
                    0 => MAX_DATA,
                    n => n.min(MAX_DATA),
                };
                s.burst = Some(Burst {
                    request: req.clone(),
                    offset: req.offset,
                    seq: req.seq.wrapping_add(1),
                    chunk,
                    sent: 0,
                });
                Ok(Outcome::Later)
            }
            Opcode::CreateFile => {
                self.check_new_session(key)?;
                let target = writable(self.sandbox.resolve(data(req))?)?;
                let parent = target.parent().ok_or(Nak::FileProtected)?.to_path_buf();
                if fs::symlink_metadata(&target).is_ok() {
                    return Err(Nak::FileExists);
                }
                if !fs::metadata(&parent).map(|m| m.is_dir()).unwrap_or(false) {
                    return Err(Nak::FileNotFound);
                }
                let (temp, file) = self.staging_file(&parent)?;
                self.sessions.insert(
                    key,
                    Session {
                        owner: from,
                        source: Source::Write {
                            file,
                            staged: Some(Staged { temp, target }),
                            failed: false,
                        },
                        last_ms: now_ms,
                        burst: None,
                    },
                );
                ack(Vec::new())
            }
            Opcode::OpenFileWO => {
                self.check_new_session(key)?;
                let path = writable(self.sandbox.resolve(data(req))?)?;
                if fs::metadata(&path).map(|m| m.is_dir()).unwrap_or(false) {
                    return Err(Nak::FailErrno(errno::EISDIR));
                }
                let file = OpenOptions::new()
                    .write(true)
                    .create(true)
                    .truncate(false)
                    .open(&path)?;
                self.sessions.insert(
                    key,
                    Session {
                        owner: from,
                        source: Source::Write {
                            file,
                            staged: None,
                            failed: false,
                        },
                        last_ms: now_ms,
                        burst: None,
                    },
                );
                ack(Vec::new())
            }
            Opcode::WriteFile => {
                let s = self.sessions.get_mut(&key).ok_or(Nak::InvalidSession)?;
                let Source::Write { file, failed, .. } = &mut s.source else {
                    return Err(Nak::InvalidSession);
                };
                if *failed {
                    return Err(Nak::Fail);
                }
                let r = file
                    .seek(SeekFrom::Start(u64::from(req.offset)))
                    .and_then(|_| file.write_all(data(req)));
                if let Err(e) = r {
                    *failed = true;
                    return Err(e.into());
                }
                ack(Vec::new())
            }
            Opcode::RemoveFile => {
                let path = removable(self.sandbox.resolve(data(req))?)?;
                if self.in_progress.as_ref() == Some(&path) {
                    return Err(Nak::FileProtected);
                }
                let m = fs::symlink_metadata(&path)?;
                if m.is_dir() {
                    return Err(Nak::FailErrno(errno::EISDIR));
                }
                fs::remove_file(&path)?;
                ack(Vec::new())
            }
            Opcode::CreateDirectory => {
                let path = writable(self.sandbox.resolve(data(req))?)?;
                if fs::symlink_metadata(&path).is_ok() {
                    return Err(Nak::FileExists);
                }
                fs::create_dir(&path)?;
                ack(Vec::new())
            }
            Opcode::RemoveDirectory => {
                let path = removable(self.sandbox.resolve(data(req))?)?;
                let m = fs::symlink_metadata(&path)?;
                if !m.is_dir() {
                    return Err(Nak::FailErrno(errno::ENOTDIR));
                }
                fs::remove_dir(&path)?;
                ack(Vec::new())
            }
            Opcode::TruncateFile => {
                let path = writable(self.sandbox.resolve(data(req))?)?;
                let m = fs::symlink_metadata(&path)?;
                if m.is_dir() {
                    return Err(Nak::FailErrno(errno::EISDIR));
                }
                OpenOptions::new()
                    .write(true)
                    .open(&path)?
                    .set_len(u64::from(req.offset))?;
                ack(Vec::new())
            }
            Opcode::Rename => {
                let d = data(req);
                let split = d
                    .iter()
                    .position(|&b| b == 0)
                    .ok_or(Nak::FailErrno(errno::EINVAL))?;
                let (old, new) = (&d[..split], &d[split + 1..]);
                if new.iter().all(|&b| b == 0) {
                    return Err(Nak::FailErrno(errno::EINVAL));
                }
                let old = writable(self.sandbox.resolve(old)?)?;
                let new = writable(self.sandbox.resolve(new)?)?;
                fs::symlink_metadata(&old)?;
                if fs::symlink_metadata(&new).is_ok() {
                    return Err(Nak::FileExists);
                }
                fs::rename(&old, &new)?;
                ack(Vec::new())
            }
            Opcode::CalcFileCRC32 => {
                let mut file = match self.sandbox.resolve(data(req))? {
                    Node::Root | Node::AreaRoot(_) => return Err(Nak::FailErrno(errno::EISDIR)),
                    Node::ParamPck => {
                        let crc = crc::crc32(&param_pck::build(config));
                        return ack(crc.to_le_bytes().to_vec());
                    }
                    Node::Host { path, .. } => match open_read(&path)? {
                        Source::Read { file, .. } => file,
                        _ => return Err(Nak::Fail),
                    },
                };
                let len = file.metadata()?.len();
                if len <= CRC_INLINE_BYTES {
                    let mut crc = 0;
                    let mut buf = vec![0u8; 16 * 1024];
                    loop {
                        let n = file.read(&mut buf)?;
                        if n == 0 {
                            break;
                        }
                        crc = crc::update(crc, &buf[..n]);
                    }
                    return ack(crc.to_le_bytes().to_vec());
                }
                self.crc_jobs.push_back(CrcJob {
                    key,
                    owner: from,
                    request: req.clone(),
                    request_bytes: bytes.to_vec(),
                    file,
                    crc: 0,
                });
                Ok(Outcome::Later)
            }
        }
    }

    /// Refuse a new session on an id still open (ArduPilot answers Fail; MAVProxy takes it
    /// for "already open" after a retry) or beyond [`MAX_SESSIONS`].
    fn check_new_session(&self, key: Key) -> Result<(), Nak> {
        if self.sessions.contains_key(&key) {
            return Err(Nak::Fail);
        }
        if self.sessions.len() >= MAX_SESSIONS {
            return Err(Nak::NoSessionsAvailable);
        }
        Ok(())
    }

    /// A new hidden staging file in `dir`.
    fn staging_file(&mut self, dir: &std::path::Path) -> Result<(PathBuf, File), Nak> {
        for _ in 0..16 {
            self.uploads = self.uploads.wrapping_add(1);
            let temp = dir.join(format!(
                ".ftp-upload-{}-{}.part",
                std::process::id(),
                self.uploads
            ));
            match OpenOptions::new().write(true).create_new(true).open(&temp) {
                Ok(f) => return Ok((temp, f)),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(e.into()),
            }
        }
        Err(Nak::Fail)
    }

    /// The listing entries of `raw` from index `offset`, as many as fit; `with_time` adds
    /// `\t<size>\t<mtime s>` to every entry (ListDirectoryWithTime; 0 where unknown).
    fn list(
        &self,
        raw: &[u8],
        offset: u32,
        with_time: bool,
        config: &StackConfig,
    ) -> Result<Vec<u8>, Nak> {
        let time = |s: String| if with_time { format!("{s}\t0\t0") } else { s };
        let entries: Vec<Vec<u8>> = match self.sandbox.resolve(raw)? {
            Node::Root => self
                .sandbox
                .areas()
                .iter()
                .map(|a| time(format!("D{}", a.name())).into_bytes())
                .collect(),
            Node::AreaRoot(Area::Param) => {
                let len = param_pck::build(config).len();
                let e = format!("F{}\t{len}", vfs::PARAM_PCK);
                vec![if with_time { format!("{e}\t0") } else { e }.into_bytes()]
            }
            Node::ParamPck => return Err(Nak::FailErrno(errno::ENOTDIR)),
            Node::AreaRoot(area) => {
                let dir = self.sandbox.dir(area).ok_or(Nak::FileNotFound)?;
                // `/` lists the area: a folder not made yet (no log written) is empty.
                if !dir.exists() {
                    return Err(Nak::Eof);
                }
                host_entries(dir, with_time)?
            }
            Node::Host { path, .. } => host_entries(&path, with_time)?,
        };
        let start = offset as usize;
        if start >= entries.len() {
            return Err(Nak::Eof);
        }
        let mut out = Vec::new();
        for e in &entries[start..] {
            if out.len() + e.len() + 1 > MAX_DATA {
                break;
            }
            out.extend_from_slice(e);
            out.push(0);
        }
        Ok(out)
    }

    /// Whether a session is open or a CRC job runs ([`Self::poll`] has work or a timeout to
    /// watch).
    pub fn is_busy(&self) -> bool {
        !self.sessions.is_empty() || !self.crc_jobs.is_empty()
    }

    /// Send due burst packets, finish CRC jobs and close idle sessions, at `now_ms`.
    pub fn poll(&mut self, now_ms: u64) -> Vec<Reply> {
        let mut out = Vec::new();
        let idle: Vec<Key> = self
            .sessions
            .iter()
            .filter(|(_, s)| now_ms.saturating_sub(s.last_ms) > SESSION_TIMEOUT_MS)
            .map(|(k, _)| *k)
            .collect();
        for k in idle {
            if let Some(s) = self.sessions.remove(&k) {
                tracing::info!(session = k.2, "ftp session timed out");
                let _ = close(s, false);
            }
        }
        let mut budget = BURST_PACKETS_PER_POLL;
        for s in self.sessions.values_mut() {
            while budget > 0 {
                let Some(reply) = burst_packet(s) else { break };
                s.last_ms = now_ms;
                budget -= 1;
                out.push(Reply {
                    to: s.owner,
                    payload: reply,
                });
            }
        }
        if let Some(mut job) = self.crc_jobs.pop_front() {
            let mut buf = vec![0u8; CRC_BYTES_PER_POLL];
            let reply = match job.file.read(&mut buf) {
                Ok(0) => Some(job.request.ack(job.crc.to_le_bytes().to_vec())),
                Ok(n) => {
                    job.crc = crc::update(job.crc, &buf[..n]);
                    None
                }
                Err(e) => Some(job.request.nak(e.into())),
            };
            match reply {
                Some(r) => {
                    self.remember(job.key, job.request_bytes.clone(), r.clone(), now_ms);
                    out.push(Reply {
                        to: job.owner,
                        payload: r,
                    });
                }
                None => self.crc_jobs.push_front(job),
            }
        }
        out
    }
}

/// The next packet of `s`'s burst, None when there is no burst.
fn burst_packet(s: &mut Session) -> Option<Payload> {
    let burst = s.burst.as_mut()?;
    let size = s.source.size().unwrap_or(0);
    let mut buf = vec![0u8; burst.chunk];
    let mut p = match s.source.read(burst.offset, &mut buf) {
        Ok(n) => {
            buf.truncate(n);
            let mut p = burst.request.ack(buf);
            p.offset = burst.offset;
            burst.offset += n as u32;
            burst.sent += n as u32;
            let done = burst.offset >= size || n < burst.chunk || burst.sent >= BURST_MAX_BYTES;
            p.burst_complete = u8::from(done);
            p
        }
        Err(nak) => {
            let mut p = burst.request.nak(nak);
            p.offset = burst.offset;
            p.burst_complete = 1;
            p
        }
    };
    p.seq = burst.seq;
    burst.seq = burst.seq.wrapping_add(1);
    if p.burst_complete == 1 || p.opcode == NAK {
        s.burst = None;
    }
    Some(p)
}

/// Open a host file for reading.
fn open_read(path: &std::path::Path) -> Result<Source, Nak> {
    let m = fs::metadata(path)?;
    if m.is_dir() {
        return Err(Nak::FailErrno(errno::EISDIR));
    }
    let size = u32::try_from(m.len()).map_err(|_| Nak::FailErrno(errno::EFBIG))?;
    Ok(Source::Read {
        file: File::open(path)?,
        size,
    })
}

/// Close a session; `commit` links a staged upload into place (never over an existing file).
fn close(s: Session, commit: bool) -> Result<(), Nak> {
    let Source::Write {
        file,
        staged: Some(staged),
        failed,
    } = s.source
    else {
        return Ok(());
    };
    drop(file);
    if !commit || failed {
        let _ = fs::remove_file(&staged.temp);
        return if failed { Err(Nak::Fail) } else { Ok(()) };
    }
    // A hard link fails if the target exists: no silent replace, even if a file appeared
    // there during the upload.
    let linked = fs::hard_link(&staged.temp, &staged.target);
    let result = match linked {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Err(Nak::FileExists),
        Err(_) if fs::symlink_metadata(&staged.target).is_ok() => Err(Nak::FileExists),
        // A file system without hard links: rename (checked above that nothing is there).
        Err(_) => {
            return fs::rename(&staged.temp, &staged.target).map_err(Nak::from);
        }
    };
    let _ = fs::remove_file(&staged.temp);
    result
}

/// The listing entries of a host folder, sorted by name (so that indices are stable between
/// requests): `F<name>\t<size>`, `D<name>`, or `S` for what is neither (symlinks, sockets)
/// or cannot be sent (a name that is not UTF-8 or too long). Hidden names are left out.
/// `with_time` appends `\t<mtime>` (s since 1970) to files and `\t0\t<mtime>` to folders
/// (the form MAVProxy 1.8.75's `handle_list_reply` reads).
fn host_entries(dir: &std::path::Path, with_time: bool) -> Result<Vec<Vec<u8>>, Nak> {
    let m = fs::symlink_metadata(dir)?;
    if !m.is_dir() {
        return Err(Nak::FailErrno(errno::ENOTDIR));
    }
    let mut names: Vec<(std::ffi::OsString, fs::FileType, u64, u64)> = Vec::new();
    for e in fs::read_dir(dir)? {
        let e = e?;
        let name = e.file_name();
        if name.as_encoded_bytes().first() == Some(&b'.') {
            continue;
        }
        let Ok(ft) = e.file_type() else { continue };
        let meta = e.metadata().ok();
        let len = meta
            .as_ref()
            .filter(|_| ft.is_file())
            .map_or(0, |m| m.len());
        let mtime = meta
            .and_then(|m| m.modified().ok())
            .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
            .map_or(0, |d| d.as_secs());
        names.push((name, ft, len, mtime));
    }
    names.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(names
        .into_iter()
        .map(|(name, ft, len, mtime)| {
            let entry = match name.to_str() {
                Some(n) if n.contains(['\t', '\0']) => None,
                Some(n) if ft.is_file() && with_time => Some(format!("F{n}\t{len}\t{mtime}")),
                Some(n) if ft.is_file() => Some(format!("F{n}\t{len}")),
                Some(n) if ft.is_dir() && with_time => Some(format!("D{n}\t0\t{mtime}")),
                Some(n) if ft.is_dir() => Some(format!("D{n}")),
                _ => None,
            };
            match entry {
                Some(e) if e.len() < MAX_DATA => e.into_bytes(),
                _ => b"S".to_vec(),
            }
        })
        .collect())
}
