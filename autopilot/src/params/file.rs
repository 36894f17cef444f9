//! The parameter file of `autopilot run --params FILE`: a flat TOML table `NAME = value`
//! (an integer for INT32, a float for REAL32), loaded over the autopilot config at start and
//! rewritten after every accepted change.
//!
//! Loading is all or nothing: the values are applied to a copy of the configuration, which
//! replaces it only when every line was accepted. Saving writes `FILE.tmp`, syncs it to
//! disk and renames it over `FILE`, so a crash leaves the old or the new file, never a
//! truncated one. Values are written from the `f64` configuration fields with Rust's
//! shortest round-trip formatting, so save → load gives back the same values bit for bit.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{self, Write as _};
use std::path::{Path, PathBuf};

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

/// Load the parameter file `path` over `config`; returns the number of values applied.
/// A missing file is not an error (0 applied). On any error `config` is left unchanged.
pub fn load(path: &Path, config: &mut StackConfig) -> Result<usize, ParamFileError> {
    let text = match fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0),
        Err(source) => {
            return Err(ParamFileError::Read {
                path: path.to_path_buf(),
                source,
            });
        }
    };
    let values: BTreeMap<String, FileValue> = parse_toml(&text, path)?;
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
    Ok(values.len())
}

/// The file's text for `config`: a comment header, then every parameter in index order.
pub fn render(config: &StackConfig) -> String {
    let mut out = String::from(
        "# Parameters of the Mambo autopilot (PX4-style names; docs: `ParamTable::describe`).\n\
         # NAME = value: an integer for INT32, a float for REAL32. Loaded by\n\
         # `autopilot run --params FILE` over the autopilot config, and rewritten by the\n\
         # autopilot after every accepted PARAM_SET. Unknown names are errors.\n",
    );
    for def in ParamTable::defs() {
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
    out
}

/// Write every parameter of `config` to `path`, atomically (`FILE.tmp`, fsync, rename).
pub fn save(path: &Path, config: &StackConfig) -> Result<(), ParamFileError> {
    let write_err = |p: &Path| {
        let p = p.to_path_buf();
        move |source| ParamFileError::Write { path: p, source }
    };
    let Some(file_name) = path.file_name() else {
        return Err(write_err(path)(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the path names no file",
        )));
    };
    let mut tmp_name = file_name.to_os_string();
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let text = render(config);
    {
        let mut f = File::create(&tmp).map_err(write_err(&tmp))?;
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
