//! The parameter file of `autopilot run --params FILE`: a flat TOML table `NAME = value`
//! (an integer for INT32, a float for REAL32), loaded over the autopilot config at start and
//! rewritten after every accepted change.
//!
//! Loading is all or nothing: the values are applied to a copy of the configuration, which
//! replaces it only when every line was accepted. Saving writes `FILE.tmp` (with the mode of
//! the file it replaces), syncs it to disk and renames it over `FILE`, so a crash leaves the
//! old or the new file, never a truncated one. Values are written from the `f64`
//! configuration fields with Rust's shortest round-trip formatting, so save → load gives back
//! the same values bit for bit.
//!
//! # Integrity record
//! The file the autopilot writes starts with the line [`FORMAT_LINE`] and ends with an
//! integrity record, written last:
//!
//! ```text
//! # integrity: count=101 sha256=<64 hex digits>
//! ```
//!
//! `count` is the number of parameters in the file and `sha256` the SHA-256 of every byte
//! before the record's line. A file that starts with the format line but lacks the record
//! (cut short anywhere), whose record does not match (a changed value, a torn line), or an
//! empty file is refused by [`load_checked`] ([`ParamFileError::Empty`],
//! [`ParamFileError::Truncated`], [`ParamFileError::Corrupt`]). A file without the format
//! line and without a record (written by an earlier version, or by hand) is accepted as it
//! is ([`Integrity::Unrecorded`]; the caller warns and rewrites it with a record). To edit
//! the file by hand, stop the autopilot and delete its first and last lines along with the
//! edit. (PX4 keeps its parameters in a BSON file written by `param_export`,
//! `src/lib/parameters/parameters.cpp`; the record here plays the part of BSON's document
//! length, which tells a cut-short file from a whole one.)

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{self, Write as _};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use config_loader::{ConfigError, parse_toml};
use serde::Deserialize;
use serde::de::IgnoredAny;

use super::table::{ParamError, ParamTable, ParamType};
use crate::flight::stack::StackConfig;

/// Why a parameter file could not be loaded or saved.
#[derive(Debug, thiserror::Error)]
pub enum ParamFileError {
    /// The file exists but could not be read.
    #[error("cannot read {}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: io::Error,
    },
    /// The file (or its temporary copy) could not be written, synced or renamed.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file being written.
        path: PathBuf,
        /// What the operating system said.
        source: io::Error,
    },
    /// The file is saved read-only (no write permission bit): it is left as it is, as PX4
    /// leaves a write-protected SD card.
    #[error("{} is read-only: not saved", path.display())]
    ReadOnly {
        /// The file.
        path: PathBuf,
    },
    /// The file holds nothing (no byte, only blanks, or only comments).
    #[error("{} is empty", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file starts as the autopilot writes it but its integrity record (the last line)
    /// is missing: it was cut short.
    #[error("{} is cut short: its integrity record (the last line) is missing", path.display())]
    Truncated {
        /// The file.
        path: PathBuf,
    },
    /// The integrity record does not match the file.
    #[error("{} is corrupt: {reason}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What does not match.
        reason: String,
    },
    /// Not valid TOML (the parser's message names the line).
    #[error(transparent)]
    Parse(#[from] ConfigError),
    /// A key is not a parameter, or its value has the wrong type or is out of range.
    #[error("{}:{line}: parameter `{key}`: {reason}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The key as written.
        key: String,
        /// Its 1-based line (0 when it could not be located, e.g. a quoted key).
        line: usize,
        /// What is wrong with it.
        reason: ParamError,
    },
}

/// A value as written in the file.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum FileValue {
    Int(i64),
    Float(f64),
    Other(IgnoredAny),
}

/// The 1-based line on which `key = …` is written (0 if not found).
fn line_of(text: &str, key: &str) -> usize {
    text.lines()
        .position(|l| {
            l.trim_start()
                .strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('='))
        })
        .map_or(0, |i| i + 1)
}

/// Apply `key = value` to `config` (disarmed).
fn apply(config: &mut StackConfig, key: &str, value: &FileValue) -> Result<(), ParamError> {
    let def = ParamTable::def(key).ok_or(ParamError::UnknownName)?;
    let expected = def.kind();
    let x = match (expected, value) {
        (ParamType::Int32, FileValue::Int(i)) => {
            let i = i32::try_from(*i).map_err(|_| ParamError::OutOfRange {
                min: f64::from(i32::MIN),
                max: f64::from(i32::MAX),
                min_exclusive: false,
            })?;
            f64::from(i)
        }
        // An integer is accepted for a REAL32 (`MIS_TAKEOFF_ALT = 2`); the f64 keeps it exact
        // up to 2^53, far beyond every range.
        (ParamType::Real32, FileValue::Int(i)) => *i as f64,
        (ParamType::Real32, FileValue::Float(x)) => *x,
        _ => return Err(ParamError::WrongType { expected }),
    };
    def.apply(config, x, false)
}

/// The first line of every file the autopilot writes: a file that starts with it must end
/// with its integrity record (module doc).
pub const FORMAT_LINE: &str =
    "# Mambo autopilot parameter file, format 2: the last line is its integrity record.";

/// The start of the integrity record's line.
const RECORD_PREFIX: &str = "# integrity:";

/// How a loaded file's integrity was established.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrity {
    /// There was no file: nothing applied.
    NoFile,
    /// The integrity record matched.
    Verified,
    /// Neither format line nor record (an earlier version's file, or one edited by hand):
    /// accepted as it is; the caller should say so and rewrite it.
    Unrecorded,
}

/// What [`load_checked`] applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Loaded {
    /// The number of values applied.
    pub applied: usize,
    /// How the file's integrity was established.
    pub integrity: Integrity,
}

/// The integrity record of `body` (the file's text before the record) holding `count`
/// parameters, with its newline.
fn record(body: &str, count: usize) -> String {
    let digest = Sha256::digest(body.as_bytes());
    let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
    format!("{RECORD_PREFIX} count={count} sha256={hex}\n")
}

/// Split `text` into its body and its integrity record's line (without the newline), if
/// its last non-blank line is one.
fn split_record(text: &str) -> (&str, Option<&str>) {
    let trimmed = text.trim_end();
    let start = trimmed.rfind('\n').map_or(0, |i| i + 1);
    let last = &trimmed[start..];
    if last.starts_with(RECORD_PREFIX) {
        (&text[..start], Some(last))
    } else {
        (text, None)
    }
}

/// Check `text` against its integrity record: the text before the record, how its
/// integrity was established, and the number of parameters the record counts.
fn check_integrity<'a>(
    path: &Path,
    text: &'a str,
) -> Result<(&'a str, Integrity, Option<usize>), ParamFileError> {
    let (body, rec) = split_record(text);
    let Some(rec) = rec else {
        // Cut short within the format line, or anywhere after it.
        if text.starts_with(FORMAT_LINE) || FORMAT_LINE.starts_with(text.trim_end()) {
            return Err(ParamFileError::Truncated {
                path: path.to_path_buf(),
            });
        }
        return Ok((text, Integrity::Unrecorded, None));
    };
    let corrupt = |reason: String| ParamFileError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let count = rec
        .strip_prefix(RECORD_PREFIX)
        .and_then(|r| r.trim().strip_prefix("count="))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse::<usize>().ok())
        .ok_or_else(|| corrupt(format!("malformed integrity record `{rec}`")))?;
    if record(body, count).trim_end() != rec {
        return Err(corrupt(
            "the integrity record does not match its contents (a value changed, or a line \
             was lost or torn)"
                .into(),
        ));
    }
    Ok((body, Integrity::Verified, Some(count)))
}

/// Load the parameter file `path` over `config`; returns the number of values applied
/// ([`load_checked`]'s checks).
pub fn load(path: &Path, config: &mut StackConfig) -> Result<usize, ParamFileError> {
    load_checked(path, config).map(|l| l.applied)
}

/// Load the parameter file `path` over `config`, checking its integrity record (module
/// doc). A missing file is not an error (0 applied, [`Integrity::NoFile`]); an empty, cut
/// short or corrupt one is. On any error `config` is left unchanged.
pub fn load_checked(path: &Path, config: &mut StackConfig) -> Result<Loaded, ParamFileError> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => {
            return Ok(Loaded {
                applied: 0,
                integrity: Integrity::NoFile,
            });
        }
        Err(source) => {
            return Err(ParamFileError::Read {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    if text.trim().is_empty() {
        return Err(ParamFileError::Empty {
            path: path.to_path_buf(),
        });
    }
    let (body, integrity, count) = check_integrity(path, &text)?;
    let values: BTreeMap<String, FileValue> = parse_toml(body, path)?;
    if values.is_empty() {
        return Err(ParamFileError::Empty {
            path: path.to_path_buf(),
        });
    }
    if let Some(count) = count
        && count != values.len()
    {
        return Err(ParamFileError::Corrupt {
            path: path.to_path_buf(),
            reason: format!(
                "the integrity record counts {count} parameters, the file holds {}",
                values.len()
            ),
        });
    }
    let mut copy = config.clone();
    for (key, value) in &values {
        apply(&mut copy, key, value).map_err(|reason| ParamFileError::Invalid {
            path: path.to_path_buf(),
            key: key.clone(),
            line: line_of(&text, key),
            reason,
        })?;
    }
    *config = copy;
    Ok(Loaded {
        applied: values.len(),
        integrity,
    })
}

/// `FILE.tmp`, the temporary file of a save of `path`.
pub fn tmp_path(path: &Path) -> Option<PathBuf> {
    let mut tmp_name = path.file_name()?.to_os_string();
    tmp_name.push(".tmp");
    Some(path.with_file_name(tmp_name))
}

/// Remove a `FILE.tmp` a killed save left beside `path`; true if there was one.
pub fn remove_stale_tmp(path: &Path) -> Result<bool, ParamFileError> {
    let Some(tmp) = tmp_path(path) else {
        return Ok(false);
    };
    match fs::remove_file(&tmp) {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(source) => Err(ParamFileError::Write { path: tmp, source }),
    }
}

/// Move a refused parameter file aside as `FILE.bad-<n>` (the first n from 1 not taken);
/// returns the new name. Nothing is overwritten.
pub fn keep_aside(path: &Path) -> Result<PathBuf, ParamFileError> {
    let name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    for n in 1..10_000u32 {
        let mut aside = name.clone();
        aside.push(format!(".bad-{n}"));
        let aside = path.with_file_name(aside);
        if aside.exists() {
            continue;
        }
        // A hard link keeps the file if another process took the name meanwhile (it fails
        // with AlreadyExists instead of overwriting); then the original goes.
        match fs::hard_link(path, &aside) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
            // No hard links on this file system: a rename (checked free just above).
            Err(_) => {
                fs::rename(path, &aside).map_err(|source| ParamFileError::Write {
                    path: aside.clone(),
                    source,
                })?;
                return Ok(aside);
            }
        }
        fs::remove_file(path).map_err(|source| ParamFileError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        return Ok(aside);
    }
    Err(ParamFileError::Write {
        path: path.to_path_buf(),
        source: io::Error::new(io::ErrorKind::AlreadyExists, "no free FILE.bad-<n> name"),
    })
}

/// True if the file exists and has no write permission bit (it will not be saved).
pub fn is_read_only(path: &Path) -> bool {
    fs::metadata(path).is_ok_and(|m| m.permissions().readonly())
}

/// The file's text for `config`: a comment header, then every parameter in index order.
pub fn render(config: &StackConfig) -> String {
    let mut out = format!("{FORMAT_LINE}\n");
    out.push_str(
        "# Parameters of the Mambo autopilot (PX4-style names; docs: `ParamTable::describe`).\n\
         # NAME = value: an integer for INT32, a float for REAL32. Loaded by\n\
         # `autopilot run --params FILE` over the autopilot config, and rewritten by the\n\
         # autopilot after every accepted PARAM_SET. Unknown names are errors. To edit it\n\
         # by hand, stop the autopilot and delete the first and the last line too.\n",
    );
    let mut count = 0;
    for def in ParamTable::defs() {
        count += 1;
        let (unit, range, description) = def.comment();
        let value = match def.kind() {
            // `{:?}` of an f64 is the shortest text that parses back to the same bits, and
            // always has a '.' or an exponent, so TOML reads it as a float.
            ParamType::Real32 => format!("{:?}", def.get_f64(config)),
            ParamType::Int32 => format!("{}", def.get_f64(config).round() as i64),
        };
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit},")
        };
        out.push_str(&format!(
            "{} = {value}  #{unit} {range}: {description}\n",
            def.name()
        ));
    }
    let rec = record(&out, count);
    out.push_str(&rec);
    out
}

/// Write every parameter of `config` to `path`, atomically (`FILE.tmp`, fsync, rename).
/// An existing file keeps its permission bits; a read-only one is not replaced
/// ([`ParamFileError::ReadOnly`]).
pub fn save(path: &Path, config: &StackConfig) -> Result<(), ParamFileError> {
    let write_err = |p: &Path| {
        let p = p.to_path_buf();
        move |source| ParamFileError::Write { path: p, source }
    };
    let Some(tmp) = tmp_path(path) else {
        return Err(write_err(path)(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the path names no file",
        )));
    };
    let old_mode = match fs::metadata(path) {
        Ok(m) if m.permissions().readonly() => {
            return Err(ParamFileError::ReadOnly {
                path: path.to_path_buf(),
            });
        }
        Ok(m) => Some(m.permissions()),
        Err(e) if e.kind() == io::ErrorKind::NotFound => None,
        Err(source) => return Err(write_err(path)(source)),
    };
    let text = render(config);
    {
        let mut f = File::create(&tmp).map_err(write_err(&tmp))?;
        // Before any byte is written: the file never holds the parameters under a wider
        // mode than the one it replaces (e.g. 0600).
        if let Some(mode) = old_mode {
            f.set_permissions(mode).map_err(write_err(&tmp))?;
        }
        f.write_all(text.as_bytes()).map_err(write_err(&tmp))?;
        f.sync_all().map_err(write_err(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(write_err(path))?;
    // Make the rename itself durable. Some file systems refuse to sync a directory; the
    // file is complete either way, so that failure is not reported.
    if let Some(dir) = path.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}
