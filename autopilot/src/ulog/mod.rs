//! PX4's ULog file format, version 1 (docs.px4.io, "ULog File Format"), as bytes: the
//! header, the definitions (flag bits, formats, info, parameters) and the data messages
//! (subscriptions, samples, log strings, parameter changes, sync and dropout marks).
//!
//! Pure: every function appends whole messages to a `Vec<u8>`; the file is written elsewhere
//! ([`crate::link::ulog_recorder`]). Little endian throughout. Each message is
//! `u16 size (of what follows the 3-byte header), u8 type, payload`.
//!
//! The topics we log and their fields are in [`topics`].

pub mod topics;

/// The file magic: "ULog", 0x01 0x12 0x35, then the version byte (1).
const MAGIC: [u8; 8] = [0x55, 0x4c, 0x6f, 0x67, 0x01, 0x12, 0x35, 0x01];

/// The sync message's magic (a reader can find message boundaries again after it).
const SYNC_MAGIC: [u8; 8] = [0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12];

/// A message type byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Kind {
    FlagBits = b'B',
    Format = b'F',
    Info = b'I',
    Parameter = b'P',
    AddLogged = b'A',
    Data = b'D',
    Logging = b'L',
    Sync = b'S',
    Dropout = b'O',
}

/// Why a message could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum UlogError {
    /// The payload is longer than a message can carry (65 535 bytes).
    #[error("a ULog message of {0} bytes is too long")]
    TooLong(usize),
    /// A key or name is longer than its one-byte length field allows.
    #[error("a ULog key of {0} bytes is too long")]
    KeyTooLong(usize),
}

/// Append one message of `kind` with `payload`.
fn message(out: &mut Vec<u8>, kind: Kind, payload: &[u8]) -> Result<(), UlogError> {
    let size = u16::try_from(payload.len()).map_err(|_| UlogError::TooLong(payload.len()))?;
    out.extend_from_slice(&size.to_le_bytes());
    out.push(kind as u8);
    out.extend_from_slice(payload);
    Ok(())
}

/// The 16-byte file header: magic, version 1, and the time the log starts, µs (the
/// timestamps of the samples are on the same clock: simulated time since the simulation
/// started).
pub fn header(out: &mut Vec<u8>, start_us: u64) {
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&start_us.to_le_bytes());
}

/// The flag bits message, first after the header: no compatibility or incompatibility
/// flags (no appended data), so any version-1 reader may read the file.
pub fn flag_bits(out: &mut Vec<u8>) {
    // 8 compat + 8 incompat flag bytes + 3 appended offsets (u64): 40 zero bytes.
    let _ = message(out, Kind::FlagBits, &[0u8; 40]);
}

/// A field type of a format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Type {
    /// `uint8_t`.
    U8,
    /// `uint16_t`.
    U16,
    /// `int32_t`.
    I32,
    /// `uint32_t`.
    U32,
    /// `uint64_t`.
    U64,
    /// `float`.
    F32,
    /// `double`.
    F64,
    /// `bool`.
    Bool,
}

impl Type {
    /// The C name ULog uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::U8 => "uint8_t",
            Self::U16 => "uint16_t",
            Self::I32 => "int32_t",
            Self::U32 => "uint32_t",
            Self::U64 => "uint64_t",
            Self::F32 => "float",
            Self::F64 => "double",
            Self::Bool => "bool",
        }
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            Self::U8 | Self::Bool => 1,
            Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::U64 | Self::F64 => 8,
        }
    }
}

/// One field: its type, its array length (1 for a scalar) and its name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Field {
    /// The element type.
    pub ty: Type,
    /// Elements (1: a scalar, written without `[n]`).
    pub len: usize,
    /// The field name (PX4's where PX4 has the field).
    pub name: &'static str,
}

/// A scalar field.
pub const fn f(ty: Type, name: &'static str) -> Field {
    Field { ty, len: 1, name }
}

/// An array field.
pub const fn a(ty: Type, len: usize, name: &'static str) -> Field {
    Field { ty, len, name }
}

/// A message format: a topic name and its fields, the first `uint64_t timestamp`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Format {
    /// The topic name (PX4's uORB name where PX4 has the topic).
    pub name: &'static str,
    /// The fields in order.
    pub fields: &'static [Field],
}

impl Format {
    /// The size of one sample, bytes (fields packed, no padding).
    pub fn size(&self) -> usize {
        self.fields.iter().map(|f| f.ty.size() * f.len).sum()
    }

    /// The format text: `name:type field;type[n] field;...`.
    pub fn text(&self) -> String {
        let mut s = format!("{}:", self.name);
        for fd in self.fields {
            s.push_str(fd.ty.name());
            if fd.len != 1 {
                s.push_str(&format!("[{}]", fd.len));
            }
            s.push(' ');
            s.push_str(fd.name);
            s.push(';');
        }
        s
    }
}

/// The format message of `format`.
pub fn format(out: &mut Vec<u8>, format: &Format) -> Result<(), UlogError> {
    message(out, Kind::Format, format.text().as_bytes())
}

/// A key-value message (info or parameter): `u8 key length, key ("type name"), value`.
fn key_value(out: &mut Vec<u8>, kind: Kind, key: &str, value: &[u8]) -> Result<(), UlogError> {
    let len = u8::try_from(key.len()).map_err(|_| UlogError::KeyTooLong(key.len()))?;
    let mut payload = Vec::with_capacity(1 + key.len() + value.len());
    payload.push(len);
    payload.extend_from_slice(key.as_bytes());
    payload.extend_from_slice(value);
    message(out, kind, &payload)
}

/// An information message with a string value (`char[len] name`).
pub fn info_str(out: &mut Vec<u8>, name: &str, value: &str) -> Result<(), UlogError> {
    key_value(
        out,
        Kind::Info,
        &format!("char[{}] {name}", value.len()),
        value.as_bytes(),
    )
}

/// An information message with an `int32_t` value.
pub fn info_i32(out: &mut Vec<u8>, name: &str, value: i32) -> Result<(), UlogError> {
    key_value(
        out,
        Kind::Info,
        &format!("int32_t {name}"),
        &value.to_le_bytes(),
    )
}

/// An information message with a `uint64_t` value.
pub fn info_u64(out: &mut Vec<u8>, name: &str, value: u64) -> Result<(), UlogError> {
    key_value(
        out,
        Kind::Info,
        &format!("uint64_t {name}"),
        &value.to_le_bytes(),
    )
}

/// A parameter value (PX4's two parameter types).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// `int32_t`.
    Int32(i32),
    /// `float`.
    Float(f32),
}

/// A parameter message: the initial value in the definitions, a change in the data.
pub fn parameter(out: &mut Vec<u8>, name: &str, value: ParamValue) -> Result<(), UlogError> {
    match value {
        ParamValue::Int32(v) => key_value(
            out,
            Kind::Parameter,
            &format!("int32_t {name}"),
            &v.to_le_bytes(),
        ),
        ParamValue::Float(v) => key_value(
            out,
            Kind::Parameter,
            &format!("float {name}"),
            &v.to_le_bytes(),
        ),
    }
}

/// A subscription: samples of `name` follow with `msg_id` (multi instance 0).
pub fn add_logged(out: &mut Vec<u8>, msg_id: u16, name: &str) -> Result<(), UlogError> {
    let mut payload = Vec::with_capacity(3 + name.len());
    payload.push(0);
    payload.extend_from_slice(&msg_id.to_le_bytes());
    payload.extend_from_slice(name.as_bytes());
    message(out, Kind::AddLogged, &payload)
}

/// A data message: `msg_id` then the sample bytes (its format's fields, packed).
pub fn data(out: &mut Vec<u8>, msg_id: u16, sample: &[u8]) -> Result<(), UlogError> {
    let size = 2 + sample.len();
    let size16 = u16::try_from(size).map_err(|_| UlogError::TooLong(size))?;
    out.extend_from_slice(&size16.to_le_bytes());
    out.push(Kind::Data as u8);
    out.extend_from_slice(&msg_id.to_le_bytes());
    out.extend_from_slice(sample);
    Ok(())
}

/// A logged string: `level` is the syslog/MAVLink severity 0 (emergency) .. 7 (debug),
/// written as its ASCII digit as PX4 writes it.
pub fn logging(
    out: &mut Vec<u8>,
    level: u8,
    timestamp_us: u64,
    text: &str,
) -> Result<(), UlogError> {
    let mut payload = Vec::with_capacity(9 + text.len());
    payload.push(b'0' + level.min(7));
    payload.extend_from_slice(&timestamp_us.to_le_bytes());
    payload.extend_from_slice(text.as_bytes());
    message(out, Kind::Logging, &payload)
}

/// A sync message.
pub fn sync(out: &mut Vec<u8>) {
    let _ = message(out, Kind::Sync, &SYNC_MAGIC);
}

/// A dropout mark: the logger lost `duration_ms` of data here.
pub fn dropout(out: &mut Vec<u8>, duration_ms: u16) {
    let _ = message(out, Kind::Dropout, &duration_ms.to_le_bytes());
}

/// A sample's bytes, field by field in the format's order (see [`topics`]).
#[derive(Debug, Default, Clone)]
pub struct Sample {
    bytes: Vec<u8>,
}

impl Sample {
    /// A sample starting with its `timestamp` field, µs.
    pub fn at(timestamp_us: u64) -> Self {
        let mut s = Self {
            bytes: Vec::with_capacity(128),
        };
        s.bytes.extend_from_slice(&timestamp_us.to_le_bytes());
        s
    }

    /// The bytes so far.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// A `uint8_t`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.bytes.push(v);
        self
    }

    /// A `bool`.
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.bytes.push(u8::from(v));
        self
    }

    /// A `uint16_t`.
    pub fn u16(&mut self, v: u16) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// An `int32_t`.
    pub fn i32(&mut self, v: i32) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `uint32_t`.
    pub fn u32(&mut self, v: u32) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `uint64_t`.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }

    /// A `float` (narrowed from f64: the log keeps PX4's types).
    pub fn f32(&mut self, v: f64) -> &mut Self {
        self.bytes.extend_from_slice(&(v as f32).to_le_bytes());
        self
    }

    /// A `float[n]`.
    pub fn f32s(&mut self, v: &[f64]) -> &mut Self {
        for x in v {
            self.f32(*x);
        }
        self
    }

    /// A `double`.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_header_is_sixteen_bytes_of_magic_version_one_and_the_start_time() {
        let mut out = Vec::new();
        header(&mut out, 0x0102_0304_0506_0708);
        assert_eq!(&out[..7], b"ULog\x01\x12\x35");
        assert_eq!(out[7], 1);
        assert_eq!(
            u64::from_le_bytes(out[8..16].try_into().unwrap()),
            0x0102_0304_0506_0708
        );
    }

    #[test]
    fn a_format_is_written_as_name_colon_typed_fields_with_array_lengths() {
        const FIELDS: &[Field] = &[
            f(Type::U64, "timestamp"),
            a(Type::F32, 4, "q"),
            f(Type::Bool, "ok"),
        ];
        let fmt = Format {
            name: "vehicle_attitude",
            fields: FIELDS,
        };
        assert_eq!(
            fmt.text(),
            "vehicle_attitude:uint64_t timestamp;float[4] q;bool ok;"
        );
        assert_eq!(fmt.size(), 8 + 16 + 1);
        let mut out = Vec::new();
        format(&mut out, &fmt).unwrap();
        assert_eq!(
            u16::from_le_bytes([out[0], out[1]]) as usize,
            fmt.text().len()
        );
        assert_eq!(out[2], b'F');
    }

    #[test]
    fn info_parameter_and_logging_messages_carry_typed_keys_and_values() {
        let mut out = Vec::new();
        info_str(&mut out, "sys_name", "Mambo").unwrap();
        // size = 1 (key len) + key + value.
        let key = "char[5] sys_name";
        assert_eq!(
            u16::from_le_bytes([out[0], out[1]]) as usize,
            1 + key.len() + 5
        );
        assert_eq!(out[2], b'I');
        assert_eq!(out[3] as usize, key.len());
        assert_eq!(&out[4..4 + key.len()], key.as_bytes());
        assert_eq!(&out[4 + key.len()..], b"Mambo");

        let mut p = Vec::new();
        parameter(&mut p, "MPC_XY_CRUISE", ParamValue::Float(2.5)).unwrap();
        assert_eq!(p[2], b'P');
        assert_eq!(&p[p.len() - 4..], &2.5f32.to_le_bytes());

        let mut l = Vec::new();
        logging(&mut l, 4, 123, "Takeoff refused").unwrap();
        assert_eq!(l[2], b'L');
        assert_eq!(l[3], b'4');
        assert_eq!(u64::from_le_bytes(l[4..12].try_into().unwrap()), 123);
        assert_eq!(&l[12..], b"Takeoff refused");
    }

    #[test]
    fn a_data_message_is_the_id_then_the_sample_and_too_long_payloads_are_refused() {
        let mut s = Sample::at(7);
        s.f32(1.5).bool(true).u16(3);
        let mut out = Vec::new();
        data(&mut out, 9, s.bytes()).unwrap();
        assert_eq!(u16::from_le_bytes([out[0], out[1]]), 2 + 8 + 4 + 1 + 2);
        assert_eq!(out[2], b'D');
        assert_eq!(u16::from_le_bytes([out[3], out[4]]), 9);
        assert_eq!(out.len(), 3 + 2 + 15);
        let big = vec![0u8; 70_000];
        assert_eq!(
            data(&mut Vec::new(), 1, &big),
            Err(UlogError::TooLong(70_002))
        );
        let long_key = "k".repeat(300);
        assert_eq!(
            info_str(&mut Vec::new(), &long_key, "v"),
            Err(UlogError::KeyTooLong(long_key.len() + 8))
        );
    }
}
