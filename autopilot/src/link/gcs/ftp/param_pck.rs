//! `@PARAM/param.pck`: every parameter packed in ArduPilot's format, the one MAVProxy 1.8.75
//! decodes (`MAVProxy/modules/lib/param_ftp.py` `ftp_param_decode`). Pure.
//!
//! Layout, little-endian:
//! - header: magic `0x671b` u16, `num_params` u16, `total_params` u16 (the parser checks
//!   that it decoded exactly `total_params` entries; both are the table's count here);
//! - per parameter, in table (name) order: a type byte (low nibble: 3 = int32, 4 = float;
//!   the high nibble carries flags, 0 here), a length byte (high nibble: suffix length - 1,
//!   low nibble: how many leading characters are shared with the previous name, 0..=15),
//!   the name's suffix, then the value (4 bytes);
//! - zero bytes between entries are padding and skipped by the parser (none are written).
//!
//! MAVProxy asks for `@PARAM/param.pck?withdefaults=1`; the defaults variant (magic
//! `0x671c`) is not served, since the parser accepts the plain magic for either request.

use crate::flight::stack::StackConfig;
use crate::params::{ParamTable, ParamValue};

/// Magic of a file without defaults.
pub const MAGIC: u16 = 0x671b;
/// Type code of an int32 value.
pub const TYPE_INT32: u8 = 3;
/// Type code of a float value.
pub const TYPE_FLOAT: u8 = 4;

/// Longest name an entry can carry: a 4-bit shared prefix (15) + a 4-bit suffix length
/// (16) allow more, but a MAVLink name has at most 16 characters.
const MAX_NAME: usize = 16;

/// Pack `(name, value)` pairs, already in ascending name order. Names longer than 16 bytes
/// or empty are left out (the parameter table has none; a test checks it).
pub fn pack<'a>(params: impl IntoIterator<Item = (&'a str, ParamValue)>) -> Vec<u8> {
    let mut body = Vec::new();
    let mut count: u16 = 0;
    let mut last: &[u8] = &[];
    for (name, value) in params {
        let name = name.as_bytes();
        if name.is_empty() || name.len() > MAX_NAME || count == u16::MAX {
            continue;
        }
        let shared = name
            .iter()
            .zip(last.iter())
            .take_while(|(a, b)| a == b)
            .count();
        // At least one suffix byte, and at most 15 shared (the nibble's range).
        let common = shared.min(15).min(name.len() - 1);
        let suffix = &name[common..];
        let (kind, bytes) = match value {
            ParamValue::Int32(v) => (TYPE_INT32, v.to_le_bytes()),
            ParamValue::Real32(v) => (TYPE_FLOAT, v.to_le_bytes()),
        };
        body.push(kind);
        body.push((((suffix.len() - 1) as u8) << 4) | common as u8);
        body.extend_from_slice(suffix);
        body.extend_from_slice(&bytes);
        last = name;
        count += 1;
    }
    let mut out = Vec::with_capacity(6 + body.len());
    out.extend_from_slice(&MAGIC.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&count.to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// The file for the parameters of `config`, as they are now.
pub fn build(config: &StackConfig) -> Vec<u8> {
    let entries = (0..ParamTable::count()).filter_map(|i| {
        let name = ParamTable::name(i)?;
        let value = ParamTable::get(config, i)?;
        Some((name, value))
    });
    pack(entries)
}
