//! The MAVLink parameter service (`spec/mavlink.md` §1.6): PARAM_REQUEST_LIST,
//! PARAM_REQUEST_READ and PARAM_SET, answered with PARAM_VALUE (and STATUSTEXT for a
//! refusal).
//!
//! Values use the bytewise encoding (`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`): an
//! INT32 travels as the four bytes of the `i32` in the `f32` `param_value` field, a REAL32
//! as itself. MAVSDK checks that every PARAM_VALUE echoes the name and **the type** it asked
//! for, and that a set succeeded by comparing the echoed value with the one it sent; it
//! retries up to 5 times, so every request is answered idempotently.

use mavlink::dialects::common::{
    MavMessage, MavParamType, MavSeverity, PARAM_VALUE_DATA, STATUSTEXT_DATA,
};

use super::table::{MAX_NAME_LEN, ParamError, ParamTable, ParamType, ParamValue};
use crate::flight::stack::StackConfig;

/// The wire type of a parameter type.
pub fn mav_type(kind: ParamType) -> MavParamType {
    match kind {
        ParamType::Real32 => MavParamType::MAV_PARAM_TYPE_REAL32,
        ParamType::Int32 => MavParamType::MAV_PARAM_TYPE_INT32,
    }
}

/// A value as `param_value` and `param_type` (bytewise: an INT32's bits, not its value).
pub fn encode(value: ParamValue) -> (f32, MavParamType) {
    match value {
        ParamValue::Real32(v) => (v, MavParamType::MAV_PARAM_TYPE_REAL32),
        ParamValue::Int32(i) => (f32::from_bits(i as u32), MavParamType::MAV_PARAM_TYPE_INT32),
    }
}

/// The value carried by `param_value` with `param_type` (bytewise). Only REAL32 and INT32
/// are used by this autopilot; other types are [`ParamError::UnsupportedType`].
pub fn decode(param_value: f32, param_type: MavParamType) -> Result<ParamValue, ParamError> {
    match param_type {
        MavParamType::MAV_PARAM_TYPE_REAL32 => Ok(ParamValue::Real32(param_value)),
        MavParamType::MAV_PARAM_TYPE_INT32 => Ok(ParamValue::Int32(param_value.to_bits() as i32)),
        _ => Err(ParamError::UnsupportedType),
    }
}

/// What [`ParamService::handle`] answers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ParamReply {
    /// Messages to send back, in order.
    pub messages: Vec<MavMessage>,
    /// The name of a parameter whose value really changed (the caller applies it to the
    /// running stack and saves the parameter file).
    pub changed: Option<&'static str>,
}

/// The parameter service of one MAVLink component.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ParamService {
    /// Our system id (requests for another system are ignored; 0 addresses everyone).
    pub system_id: u8,
    /// Our component id (requests for another component are ignored; 0 = every one).
    pub component_id: u8,
}

impl ParamService {
    /// A service for `system_id`/`component_id`.
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
        }
    }

    /// The PARAM_VALUE of parameter `index` of `config` (None past the last one): a
    /// PARAM_REQUEST_LIST is answered with these, a few per tick, by the link.
    pub fn value(config: &StackConfig, index: u16) -> Option<MavMessage> {
        param_value(config, index)
    }

    fn is_for_us(&self, target_system: u8, target_component: u8) -> bool {
        (target_system == 0 || target_system == self.system_id)
            && (target_component == 0 || target_component == self.component_id)
    }

    /// Handle one received message; anything but a parameter request for us gives an empty
    /// reply. `armed` refuses the parameters that may only change on the ground.
    pub fn handle(
        &mut self,
        config: &mut StackConfig,
        armed: bool,
        msg: &MavMessage,
    ) -> ParamReply {
        let mut reply = ParamReply::default();
        match msg {
            MavMessage::PARAM_REQUEST_LIST(m)
                if self.is_for_us(m.target_system, m.target_component) =>
            {
                reply.messages = (0..ParamTable::count())
                    .filter_map(|i| param_value(config, i))
                    .collect();
            }
            MavMessage::PARAM_REQUEST_READ(m)
                if self.is_for_us(m.target_system, m.target_component) =>
            {
                let index = match m.param_index {
                    -1 => name_of(&m.param_id).and_then(ParamTable::index_of),
                    i => u16::try_from(i).ok(),
                };
                // Unknown: no answer at all, as PX4 (the client times out and retries).
                if let Some(v) = index.and_then(|i| param_value(config, i)) {
                    reply.messages.push(v);
                }
            }
            MavMessage::PARAM_SET(m) if self.is_for_us(m.target_system, m.target_component) => {
                self.set(
                    config,
                    armed,
                    &m.param_id,
                    m.param_value,
                    m.param_type,
                    &mut reply,
                );
            }
            _ => {}
        }
        reply
    }

    fn set(
        &self,
        config: &mut StackConfig,
        armed: bool,
        param_id: &[u8; 16],
        raw: f32,
        raw_type: MavParamType,
        reply: &mut ParamReply,
    ) {
        let name = name_of(param_id);
        let index = name.and_then(ParamTable::index_of);
        let (Some(index), Some(kind)) = (index, index.and_then(ParamTable::kind)) else {
            let shown = name.unwrap_or("?");
            reply
                .messages
                .push(status_text(&format!("Param {shown}: unknown parameter")));
            return;
        };
        let Some(name) = ParamTable::name(index) else {
            return;
        };
        let before = ParamTable::get(config, index);
        let result = if raw_type == mav_type(kind) {
            decode(raw, raw_type).and_then(|v| ParamTable::set(config, name, v, armed))
        } else {
            Err(ParamError::WrongType { expected: kind })
        };
        // Accepted: the new value; refused: the unchanged value, with the parameter's type.
        if let Some(v) = param_value(config, index) {
            reply.messages.push(v);
        }
        match result {
            Ok(now) => {
                if before != Some(now) {
                    reply.changed = Some(name);
                }
            }
            Err(e) => reply
                .messages
                .push(status_text(&format!("Param {name}: {e}"))),
        }
    }
}

/// The name in a NUL-padded 16-byte `param_id` (all 16 bytes when there is no NUL);
/// None when it is not UTF-8.
fn name_of(param_id: &[u8; 16]) -> Option<&str> {
    let end = param_id
        .iter()
        .position(|&b| b == 0)
        .unwrap_or(MAX_NAME_LEN);
    std::str::from_utf8(&param_id[..end]).ok()
}

/// The PARAM_VALUE of `index`.
fn param_value(config: &StackConfig, index: u16) -> Option<MavMessage> {
    let name = ParamTable::name(index)?;
    let (param_value, param_type) = encode(ParamTable::get(config, index)?);
    Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value,
        param_count: ParamTable::count(),
        param_index: index,
        param_id: name.into(),
        param_type,
    }))
}

/// A WARNING STATUSTEXT (cut to the field's 50 bytes at a character boundary).
fn status_text(text: &str) -> MavMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity: MavSeverity::MAV_SEVERITY_WARNING,
        text: text[..end].into(),
        ..STATUSTEXT_DATA::DEFAULT
    })
}
