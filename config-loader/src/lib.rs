//! Loading TOML configuration files (airframes, controller parameters, scenarios) with
//! errors that name the file and the key. Shared by every crate of the workspace.

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;

/// Why a configuration file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The file that was asked for.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The file is not valid TOML, a key is missing or unknown, or a value has the wrong type.
    /// The message comes from the TOML parser and names the key and line.
    #[error("{path}: {message}")]
    Parse {
        /// The file that was parsed.
        path: PathBuf,
        /// The parser's message (it names the offending key).
        message: String,
    },
    /// A value parsed but is outside its physical range.
    #[error("{path}: key `{key}` {reason}")]
    Invalid {
        /// The file the value came from.
        path: PathBuf,
        /// The dotted key, e.g. `body.mass_kg`.
        key: String,
        /// What is wrong with it.
        reason: String,
    },
}

/// Parse a TOML file into `T`. Unknown and missing keys are errors (types derive
/// `#[serde(deny_unknown_fields)]`).
pub fn load_toml<T: DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_toml(&text, path)
}

/// Parse TOML text; `origin` names it in errors.
pub fn parse_toml<T: DeserializeOwned>(text: &str, origin: &Path) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Parse {
        path: origin.to_path_buf(),
        message: e.to_string().trim_end().to_string(),
    })
}

/// Checks on parsed values; collects the first failure with the key's name.
pub struct Validator<'a> {
    path: &'a Path,
}

impl<'a> Validator<'a> {
    /// Validate values that came from `path`.
    pub fn new(path: &'a Path) -> Self {
        Self { path }
    }

    fn invalid(&self, key: &str, reason: String) -> ConfigError {
        ConfigError::Invalid {
            path: self.path.to_path_buf(),
            key: key.to_string(),
            reason,
        }
    }

    /// `value` must be finite and > 0.
    pub fn positive(&self, key: &str, value: f64) -> Result<(), ConfigError> {
        if value.is_finite() && value > 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, format!("must be a finite number > 0, got {value}")))
        }
    }

    /// `value` must be finite and ≥ 0.
    pub fn non_negative(&self, key: &str, value: f64) -> Result<(), ConfigError> {
        if value.is_finite() && value >= 0.0 {
            Ok(())
        } else {
            Err(self.invalid(key, format!("must be a finite number >= 0, got {value}")))
        }
    }

    /// `value` must be finite.
    pub fn finite(&self, key: &str, value: f64) -> Result<(), ConfigError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(self.invalid(key, format!("must be finite, got {value}")))
        }
    }

    /// `lo < hi`, both finite.
    pub fn ordered(&self, key: &str, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if lo.is_finite() && hi.is_finite() && lo < hi {
            Ok(())
        } else {
            Err(self.invalid(key, format!("needs min < max, got {lo} and {hi}")))
        }
    }

    /// `lo <= value <= hi` (and finite).
    pub fn within(&self, key: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if value.is_finite() && value >= lo && value <= hi {
            Ok(())
        } else {
            Err(self.invalid(key, format!("must be within {lo}..={hi}, got {value}")))
        }
    }

    /// A failure with a free-form reason.
    pub fn fail(&self, key: &str, reason: &str) -> ConfigError {
        self.invalid(key, reason.to_string())
    }
}
