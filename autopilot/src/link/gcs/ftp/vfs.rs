//! The FTP sandbox: the virtual root `/` holds `log/` (the flight logs' folder), `data/`
//! (a read-write folder) and `@PARAM/` (`param.pck`, built from the parameter table).
//! Nothing else on the host is reachable.
//!
//! A client path is resolved in two steps:
//! 1. [`parse`] (pure): bytes → normalised virtual components. Trailing NULs are dropped
//!    (MAVSDK counts the terminator in `size`); a NUL inside the path, bytes that are not
//!    UTF-8, a `..` that climbs above `/`, and any component starting with `.` (reserved:
//!    uploads are staged in hidden files) are refused. A leading `/` is optional (MAVProxy
//!    asks for `@PARAM/param.pck?...` without one).
//! 2. [`Sandbox::resolve`]: the first component picks the area; any other first component
//!    (`/etc/passwd`, a host path such as `/home/...`) is outside the sandbox. Below the
//!    area's folder every existing component is checked with `symlink_metadata`: a symlink
//!    anywhere on the path is refused, wherever it points.
//!
//! Every refusal is [`VfsError::Protected`], sent as NAK `FileProtected` (9): MAVSDK
//! reports it as `FileProtected` (`mavlink_ftp_client.cpp` `translate`), where a
//! `FailErrno EACCES` would read as a bare `ProtocolError`.

use std::io;
use std::path::{Path, PathBuf};

/// The name of the log area under `/`.
pub const LOG: &str = "log";
/// The name of the data area under `/`.
pub const DATA: &str = "data";
/// The name of the parameter area under `/`.
pub const PARAM: &str = "@PARAM";
/// The one file in `@PARAM/`.
pub const PARAM_PCK: &str = "param.pck";

/// Why a path cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum VfsError {
    /// Outside the sandbox, through a symlink, malformed, or not writable here.
    #[error("protected path")]
    Protected,
    /// Nothing there.
    #[error("not found")]
    NotFound,
    /// The host file system said no.
    #[error("{0}")]
    Io(#[from] io::Error),
}

/// The three folders of the root.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Area {
    /// `/log`: read and remove.
    Log,
    /// `/data`: read and write.
    Data,
    /// `/@PARAM`: `param.pck`, read only.
    Param,
}

impl Area {
    /// The area's name under `/`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Log => LOG,
            Self::Data => DATA,
            Self::Param => PARAM,
        }
    }
}

/// A parsed client path: its normalised components below `/`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VirtualPath {
    /// Components, none empty, `.` or `..`.
    pub parts: Vec<String>,
}

/// Parse a client path (pure; see the module docs for the rules).
pub fn parse(raw: &[u8]) -> Result<VirtualPath, VfsError> {
    let end = raw.iter().rposition(|&b| b != 0).map_or(0, |i| i + 1);
    let raw = &raw[..end];
    if raw.contains(&0) {
        return Err(VfsError::Protected);
    }
    let text = std::str::from_utf8(raw).map_err(|_| VfsError::Protected)?;
    let mut parts: Vec<String> = Vec::new();
    for part in text.split('/') {
        match part {
            "" | "." => {}
            ".." => {
                if parts.pop().is_none() {
                    return Err(VfsError::Protected);
                }
            }
            p if p.starts_with('.') => return Err(VfsError::Protected),
            p => parts.push(p.to_string()),
        }
    }
    Ok(VirtualPath { parts })
}

/// What a path names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Node {
    /// `/`.
    Root,
    /// An area's own folder (`/log`, `/data`, `/@PARAM`).
    AreaRoot(Area),
    /// `/@PARAM/param.pck` (any `?query` after the name is accepted and ignored).
    ParamPck,
    /// A host path inside `log/` or `data/` (it may not exist yet).
    Host {
        /// Which area.
        area: Area,
        /// The host path.
        path: PathBuf,
    },
}

/// The areas' host folders.
#[derive(Debug, Clone, Default)]
pub struct Sandbox {
    /// `log/`, if served.
    pub log_dir: Option<PathBuf>,
    /// `data/`, if served.
    pub data_dir: Option<PathBuf>,
}

impl Sandbox {
    /// The areas listed in `/`, in listing order.
    pub fn areas(&self) -> Vec<Area> {
        let mut v = vec![Area::Param];
        if self.data_dir.is_some() {
            v.push(Area::Data);
        }
        if self.log_dir.is_some() {
            v.push(Area::Log);
        }
        v
    }

    /// The host folder of `area` (None for `@PARAM` or an area not served).
    pub fn dir(&self, area: Area) -> Option<&Path> {
        match area {
            Area::Log => self.log_dir.as_deref(),
            Area::Data => self.data_dir.as_deref(),
            Area::Param => None,
        }
    }

    /// Resolve a client path to what it names (see the module docs).
    pub fn resolve(&self, raw: &[u8]) -> Result<Node, VfsError> {
        let vp = parse(raw)?;
        let Some((first, rest)) = vp.parts.split_first() else {
            return Ok(Node::Root);
        };
        let area = match first.as_str() {
            LOG => Area::Log,
            DATA => Area::Data,
            PARAM => Area::Param,
            _ => return Err(VfsError::Protected),
        };
        if area == Area::Param {
            return match rest {
                [] => Ok(Node::AreaRoot(area)),
                [name] if name.split('?').next() == Some(PARAM_PCK) => Ok(Node::ParamPck),
                _ => Err(VfsError::NotFound),
            };
        }
        let base = self.dir(area).ok_or(VfsError::NotFound)?;
        if rest.is_empty() {
            return Ok(Node::AreaRoot(area));
        }
        let mut path = base.to_path_buf();
        for (i, part) in rest.iter().enumerate() {
            path.push(part);
            match std::fs::symlink_metadata(&path) {
                Ok(m) if m.file_type().is_symlink() => return Err(VfsError::Protected),
                Ok(_) => {}
                // The rest does not exist: nothing below it can be a symlink.
                Err(e) if e.kind() == io::ErrorKind::NotFound => {
                    path.extend(&rest[i + 1..]);
                    return Ok(Node::Host { area, path });
                }
                Err(e) => return Err(VfsError::Io(e)),
            }
        }
        Ok(Node::Host { area, path })
    }
}
