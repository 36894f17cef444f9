//! The FILE_TRANSFER_PROTOCOL payload (251 bytes): a 12-byte header and up to 239 data
//! bytes, little-endian (MAVLink devguide, `services/ftp.md`, "Payload Format"). Pure.

/// Bytes in the FILE_TRANSFER_PROTOCOL `payload` field.
pub const PAYLOAD_LEN: usize = 251;
/// Bytes before `data`.
pub const HEADER_LEN: usize = 12;
/// Most data bytes one payload carries.
pub const MAX_DATA: usize = PAYLOAD_LEN - HEADER_LEN;

/// The request opcodes a client sends (devguide "OpCodes/Command").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Opcode {
    /// 0: ignored, always ACKed.
    None = 0,
    /// 1: close one session.
    TerminateSession = 1,
    /// 2: close all sessions (of the requester, here).
    ResetSessions = 2,
    /// 3: list a directory from an entry index.
    ListDirectory = 3,
    /// 4: open a file for reading.
    OpenFileRO = 4,
    /// 5: read one chunk.
    ReadFile = 5,
    /// 6: create a new file for writing.
    CreateFile = 6,
    /// 7: write one chunk.
    WriteFile = 7,
    /// 8: remove a file.
    RemoveFile = 8,
    /// 9: create a directory.
    CreateDirectory = 9,
    /// 10: remove an empty directory.
    RemoveDirectory = 10,
    /// 11: open (or create) a file for writing.
    OpenFileWO = 11,
    /// 12: set a file's length.
    TruncateFile = 12,
    /// 13: rename a path.
    Rename = 13,
    /// 14: CRC32 of a file.
    CalcFileCRC32 = 14,
    /// 15: stream a session's file from an offset.
    BurstReadFile = 15,
    /// 16: ListDirectory with each entry's modification time appended (an ArduPilot
    /// extension that MAVProxy 1.8.75 and MAVSDK 4.1 try first and fall back from).
    ListDirectoryWithTime = 16,
}

impl Opcode {
    /// The opcode of a wire byte, None for one we do not know.
    pub fn from_u8(b: u8) -> Option<Self> {
        Some(match b {
            0 => Self::None,
            1 => Self::TerminateSession,
            2 => Self::ResetSessions,
            3 => Self::ListDirectory,
            4 => Self::OpenFileRO,
            5 => Self::ReadFile,
            6 => Self::CreateFile,
            7 => Self::WriteFile,
            8 => Self::RemoveFile,
            9 => Self::CreateDirectory,
            10 => Self::RemoveDirectory,
            11 => Self::OpenFileWO,
            12 => Self::TruncateFile,
            13 => Self::Rename,
            14 => Self::CalcFileCRC32,
            15 => Self::BurstReadFile,
            16 => Self::ListDirectoryWithTime,
            _ => return None,
        })
    }

    /// The wire byte.
    pub fn to_u8(self) -> u8 {
        self as u8
    }
}

/// The response opcode of an ACK.
pub const ACK: u8 = 128;
/// The response opcode of a NAK.
pub const NAK: u8 = 129;

/// A NAK's error (devguide "NAK Error Information"; `data[0]`, with the errno in `data[1]`
/// for [`Nak::FailErrno`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nak {
    /// 1: unknown failure.
    Fail,
    /// 2: a file-system error, with its errno (Linux numbering).
    FailErrno(u8),
    /// 3: the payload's `size` is invalid.
    InvalidDataSize,
    /// 4: the session is not open.
    InvalidSession,
    /// 5: every session is in use.
    NoSessionsAvailable,
    /// 6: offset past the end of a file or a listing.
    Eof,
    /// 7: unknown opcode.
    UnknownCommand,
    /// 8: the file or directory exists already.
    FileExists,
    /// 9: the file or directory is protected (read-only, or outside the sandbox).
    FileProtected,
    /// 10: the file or directory does not exist.
    FileNotFound,
}

impl Nak {
    /// The error code byte.
    pub fn code(self) -> u8 {
        match self {
            Self::Fail => 1,
            Self::FailErrno(_) => 2,
            Self::InvalidDataSize => 3,
            Self::InvalidSession => 4,
            Self::NoSessionsAvailable => 5,
            Self::Eof => 6,
            Self::UnknownCommand => 7,
            Self::FileExists => 8,
            Self::FileProtected => 9,
            Self::FileNotFound => 10,
        }
    }
}

/// One decoded payload (request or response).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Payload {
    /// Sequence number: a reply carries the request's plus one.
    pub seq: u16,
    /// Session id.
    pub session: u8,
    /// Opcode (request) or ACK/NAK (response).
    pub opcode: u8,
    /// Bytes used in `data`, as the sender wrote it (may exceed [`MAX_DATA`] on a bad
    /// request; [`Payload::data`] is cut to what exists).
    pub size: u8,
    /// In a response: the request's opcode.
    pub req_opcode: u8,
    /// In a burst response: 1 on the last packet of the burst.
    pub burst_complete: u8,
    /// Offset: bytes into a file, or an entry index into a listing.
    pub offset: u32,
    /// The data bytes (at most [`MAX_DATA`]).
    pub data: Vec<u8>,
}

impl Payload {
    /// Decode the 251 payload bytes.
    pub fn decode(bytes: &[u8; PAYLOAD_LEN]) -> Self {
        let size = bytes[4];
        let used = usize::from(size).min(MAX_DATA);
        Self {
            seq: u16::from_le_bytes([bytes[0], bytes[1]]),
            session: bytes[2],
            opcode: bytes[3],
            size,
            req_opcode: bytes[5],
            burst_complete: bytes[6],
            offset: u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]),
            data: bytes[HEADER_LEN..HEADER_LEN + used].to_vec(),
        }
    }

    /// Encode to the 251 payload bytes (`size` is written from `data`'s length).
    pub fn encode(&self) -> [u8; PAYLOAD_LEN] {
        let mut out = [0u8; PAYLOAD_LEN];
        let n = self.data.len().min(MAX_DATA);
        out[0..2].copy_from_slice(&self.seq.to_le_bytes());
        out[2] = self.session;
        out[3] = self.opcode;
        out[4] = n as u8;
        out[5] = self.req_opcode;
        out[6] = self.burst_complete;
        out[8..12].copy_from_slice(&self.offset.to_le_bytes());
        out[HEADER_LEN..HEADER_LEN + n].copy_from_slice(&self.data[..n]);
        out
    }

    /// The reply skeleton to this request: seq + 1, same session and offset, `req_opcode`
    /// = the request's opcode (PX4 `mavlink_ftp.cpp` `_process_request`: MAVSDK drops a
    /// reply whose `req_opcode` is not its last request's opcode).
    pub fn reply(&self, opcode: u8, data: Vec<u8>) -> Self {
        Self {
            seq: self.seq.wrapping_add(1),
            session: self.session,
            opcode,
            size: data.len().min(MAX_DATA) as u8,
            req_opcode: self.opcode,
            burst_complete: 0,
            offset: self.offset,
            data,
        }
    }

    /// An ACK with `data`.
    pub fn ack(&self, data: Vec<u8>) -> Self {
        self.reply(ACK, data)
    }

    /// A NAK with `err` (size 1, or 2 with the errno).
    pub fn nak(&self, err: Nak) -> Self {
        let data = match err {
            Nak::FailErrno(errno) => vec![err.code(), errno],
            _ => vec![err.code()],
        };
        self.reply(NAK, data)
    }

    /// The error of a NAK response, None for anything else.
    pub fn nak_code(&self) -> Option<u8> {
        (self.opcode == NAK).then(|| self.data.first().copied().unwrap_or(0))
    }
}
