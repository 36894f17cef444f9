//! The parameter table: PX4-style named values, each a view of one field of
//! [`StackConfig`] (there is no second copy of the values). Pure: no MAVLink types, no I/O.
//!
//! # Names
//! At most 16 characters (the MAVLink `param_id`), upper case. The APID channel parameters
//! are `APID_<CH>_<FIELD>` with the channel codes `X`, `Y`, `Z`, `ROLL`, `PTCH`, `YAW` (at
//! most four letters, so the longest name, `APID_ROLL_BETA_P`, is exactly 16) and the fields
//! `BETA_P`, `BETA_I`, `BETA_D`, `K1`, `K2`, `ETA_R`, `PHI_F`, `KP0`, `KI0`, `KD0`.
//! The others keep PX4's names (`MIS_TAKEOFF_ALT`, `RTL_RETURN_ALT`, … ;
//! `spec/mavlink.md` §1.3 and §1.6), plus `CTRL_LAW` for the control law.
//!
//! # Order
//! The table is sorted by name (byte order); a parameter's index is its position in that
//! order, so indices are stable for a given build.
//!
//! # Values
//! Getters and setters work in `f64`, the type of the configuration fields. A Real32 value
//! from the wire is widened to `f64` exactly; an Int32 value is stored as the integral
//! `f64`. A refused set leaves the configuration exactly as it was (every check happens
//! before the one field is written).

use std::fmt;
use std::sync::LazyLock;

use crate::flight::control::apid::{ApidChannelParams, PidGains};
use crate::flight::control::{Axis, ControllerKind};
use crate::flight::envelope;
use crate::flight::failsafe::{
    BatteryAction, EstimatorAction, FenceAction, LinkLossAction, ManualLossAction,
    OffboardLossAction,
};
use crate::flight::stack::StackConfig;

/// Longest parameter name, characters (MAVLink's 16-byte `param_id`).
pub const MAX_NAME_LEN: usize = 16;

/// How a parameter's value is typed on the wire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamType {
    /// 32-bit float (`MAV_PARAM_TYPE_REAL32`).
    Real32,
    /// 32-bit signed integer (`MAV_PARAM_TYPE_INT32`).
    Int32,
}

impl fmt::Display for ParamType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Real32 => "REAL32",
            Self::Int32 => "INT32",
        })
    }
}

/// A typed parameter value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// A float value.
    Real32(f32),
    /// An integer value.
    Int32(i32),
}

impl ParamValue {
    /// The value's type.
    pub fn kind(self) -> ParamType {
        match self {
            Self::Real32(_) => ParamType::Real32,
            Self::Int32(_) => ParamType::Int32,
        }
    }

    /// The value widened to `f64` (exact for both types).
    pub fn as_f64(self) -> f64 {
        match self {
            Self::Real32(v) => f64::from(v),
            Self::Int32(v) => f64::from(v),
        }
    }
}

/// Why a parameter could not be set (or decoded).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ParamError {
    /// No parameter has that name (or index).
    #[error("unknown parameter")]
    UnknownName,
    /// The value's type is not the parameter's type.
    #[error("wrong type, expected {expected}")]
    WrongType {
        /// The parameter's own type.
        expected: ParamType,
    },
    /// The value is NaN or infinite.
    #[error("value not finite")]
    NotFinite,
    /// The value is outside the parameter's range.
    #[error("out of range {}{min}, {max}]", if *min_exclusive { "(" } else { "[" })]
    OutOfRange {
        /// Lower bound.
        min: f64,
        /// Upper bound (inclusive).
        max: f64,
        /// True when the lower bound itself is not allowed.
        min_exclusive: bool,
    },
    /// The parameter may only change while disarmed.
    #[error("not while armed")]
    NotWhileArmed,
    /// The wire type is one this autopilot does not use (only REAL32 and INT32).
    #[error("unsupported wire type")]
    UnsupportedType,
}

/// The allowed interval of a value, computed from the current configuration (some upper
/// bounds are other configuration fields, e.g. `commander.max_altitude_m`).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bounds {
    min: f64,
    max: f64,
    min_exclusive: bool,
}

impl Bounds {
    fn contains(&self, x: f64) -> bool {
        let above = if self.min_exclusive {
            x > self.min
        } else {
            x >= self.min
        };
        above && x <= self.max
    }

    fn error(&self) -> ParamError {
        ParamError::OutOfRange {
            min: self.min,
            max: self.max,
            min_exclusive: self.min_exclusive,
        }
    }
}

/// The upper bound of a range: a number, or another configuration field.
#[derive(Clone, Copy)]
enum Max {
    /// A fixed bound.
    Value(f64),
    /// The current value of the configuration field `name`.
    Field {
        name: &'static str,
        get: fn(&StackConfig) -> f64,
    },
}

/// A parameter's allowed values: the bounds that are checked and the text that documents
/// them, both from the same numbers so that they cannot disagree.
#[derive(Clone, Copy)]
struct Range {
    min: f64,
    min_exclusive: bool,
    max: Max,
    /// For a code parameter, the codes and their meanings (the text instead of the interval).
    codes: Option<&'static str>,
    /// Appended to the interval's text after a comma (e.g. "0 = no limit").
    note: Option<&'static str>,
}

impl Range {
    /// `[min, max]`.
    const fn closed(min: f64, max: f64) -> Self {
        Self {
            min,
            min_exclusive: false,
            max: Max::Value(max),
            codes: None,
            note: None,
        }
    }

    /// `(min, max]`.
    const fn left_open(min: f64, max: f64) -> Self {
        Self {
            min_exclusive: true,
            ..Self::closed(min, max)
        }
    }

    /// `(min, field]`, the upper bound being the configuration field `name`.
    const fn left_open_to(min: f64, name: &'static str, get: fn(&StackConfig) -> f64) -> Self {
        Self {
            max: Max::Field { name, get },
            ..Self::left_open(min, 0.0)
        }
    }

    /// Documented by its codes instead of the interval.
    const fn codes(self, text: &'static str) -> Self {
        Self {
            codes: Some(text),
            ..self
        }
    }

    /// With a note after the interval.
    const fn note(self, text: &'static str) -> Self {
        Self {
            note: Some(text),
            ..self
        }
    }

    /// The bounds in force under `config`.
    fn bounds(&self, config: &StackConfig) -> Bounds {
        let max = match self.max {
            Max::Value(v) => v,
            Max::Field { get, .. } => get(config),
        };
        Bounds {
            min: self.min,
            max,
            min_exclusive: self.min_exclusive,
        }
    }

    /// The documentation text, e.g. `[0, 1]`, `(0, 10]`, `(0, commander.max_altitude_m]`.
    fn text(&self) -> String {
        if let Some(codes) = self.codes {
            return codes.to_string();
        }
        let open = if self.min_exclusive { "(" } else { "[" };
        let max = match self.max {
            Max::Value(v) => format!("{v}"),
            Max::Field { name, .. } => name.to_string(),
        };
        let mut t = format!("{open}{}, {max}]", self.min);
        if let Some(n) = self.note {
            t.push_str(", ");
            t.push_str(n);
        }
        t
    }
}

/// One row of the table.
#[derive(Clone)]
pub(crate) struct ParamDef {
    name: &'static str,
    kind: ParamType,
    unit: &'static str,
    description: &'static str,
    while_armed: bool,
    range: Range,
    get: fn(&StackConfig) -> f64,
    set: fn(&mut StackConfig, f64),
}

impl fmt::Debug for ParamDef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ParamDef")
            .field("name", &self.name)
            .field("kind", &self.kind)
            .finish_non_exhaustive()
    }
}

impl ParamDef {
    /// The parameter's name.
    pub(crate) fn name(&self) -> &'static str {
        self.name
    }

    /// The parameter's type.
    pub(crate) fn kind(&self) -> ParamType {
        self.kind
    }

    /// The unit, range text and description, for comments.
    pub(crate) fn comment(&self) -> (&'static str, String, &'static str) {
        (self.unit, self.range.text(), self.description)
    }

    /// The field's value as stored (`f64`).
    pub(crate) fn get_f64(&self, config: &StackConfig) -> f64 {
        (self.get)(config)
    }

    /// The value as the parameter's type.
    pub(crate) fn value(&self, config: &StackConfig) -> ParamValue {
        let x = (self.get)(config);
        match self.kind {
            ParamType::Real32 => ParamValue::Real32(x as f32),
            // A saturating cast; the setters only ever store integers here.
            ParamType::Int32 => ParamValue::Int32(x.round() as i32),
        }
    }

    /// Check `x` (already of the right type) and write it.
    pub(crate) fn apply(
        &self,
        config: &mut StackConfig,
        x: f64,
        armed: bool,
    ) -> Result<(), ParamError> {
        if armed && !self.while_armed {
            return Err(ParamError::NotWhileArmed);
        }
        if !x.is_finite() {
            return Err(ParamError::NotFinite);
        }
        let b = self.range.bounds(config);
        if !b.contains(x) {
            return Err(b.error());
        }
        (self.set)(config, x);
        Ok(())
    }
}

/// What [`ParamTable::describe`] lists for each parameter (for documentation).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamInfo {
    /// Name, ≤ 16 characters.
    pub name: &'static str,
    /// Wire type.
    pub kind: ParamType,
    /// Unit ("" for a dimensionless value or a code).
    pub unit: &'static str,
    /// The allowed values, as text (e.g. `(0, 10]`).
    pub range: String,
    /// One-line description.
    pub description: &'static str,
    /// Whether it may change while armed.
    pub while_armed: bool,
}

/// The parameter table (free functions over a static, name-sorted table).
#[derive(Debug, Clone, Copy, Default)]
pub struct ParamTable;

impl ParamTable {
    /// Number of parameters.
    pub fn count() -> u16 {
        // The table has well under 65535 rows (a test checks the count).
        TABLE.len() as u16
    }

    /// The name at `index`.
    pub fn name(index: u16) -> Option<&'static str> {
        TABLE.get(usize::from(index)).map(|d| d.name)
    }

    /// The type at `index`.
    pub fn kind(index: u16) -> Option<ParamType> {
        TABLE.get(usize::from(index)).map(|d| d.kind)
    }

    /// The index of `name` (exact, case-sensitive match).
    pub fn index_of(name: &str) -> Option<u16> {
        TABLE
            .binary_search_by(|d| d.name.cmp(name))
            .ok()
            .map(|i| i as u16)
    }

    /// The value at `index` in `config`.
    pub fn get(config: &StackConfig, index: u16) -> Option<ParamValue> {
        TABLE.get(usize::from(index)).map(|d| d.value(config))
    }

    /// The value of `name` in `config`.
    pub fn get_by_name(config: &StackConfig, name: &str) -> Option<ParamValue> {
        Self::index_of(name).and_then(|i| Self::get(config, i))
    }

    /// Set `name` to `value`; `armed` refuses the parameters that may only change on the
    /// ground. Returns the value now stored. A refusal leaves `config` unchanged.
    pub fn set(
        config: &mut StackConfig,
        name: &str,
        value: ParamValue,
        armed: bool,
    ) -> Result<ParamValue, ParamError> {
        let def = Self::def(name).ok_or(ParamError::UnknownName)?;
        if value.kind() != def.kind {
            return Err(ParamError::WrongType { expected: def.kind });
        }
        def.apply(config, value.as_f64(), armed)?;
        Ok(def.value(config))
    }

    /// Every parameter in index order, for documentation.
    pub fn describe() -> impl Iterator<Item = ParamInfo> {
        TABLE.iter().map(|d| ParamInfo {
            name: d.name,
            kind: d.kind,
            unit: d.unit,
            range: d.range.text(),
            description: d.description,
            while_armed: d.while_armed,
        })
    }

    /// The row of `name`.
    pub(crate) fn def(name: &str) -> Option<&'static ParamDef> {
        Self::index_of(name).map(|i| &TABLE[usize::from(i)])
    }

    /// Every row in index order.
    pub(crate) fn defs() -> &'static [ParamDef] {
        &TABLE
    }
}

static TABLE: LazyLock<Vec<ParamDef>> = LazyLock::new(|| {
    let mut t = Vec::with_capacity(100);
    t.extend(general());
    t.extend(failsafe_params());
    t.extend(manual_params());
    for ch in [
        apid_x(),
        apid_y(),
        apid_z(),
        apid_roll(),
        apid_pitch(),
        apid_yaw(),
    ] {
        t.extend(ch);
    }
    t.sort_by(|a, b| a.name.cmp(b.name));
    t
});

/// The failsafes (`spec/reliability.md` §2; PX4's names where PX4 has the parameter).
fn failsafe_params() -> [ParamDef; 14] {
    [
        ParamDef {
            name: "BAT1_CAPACITY",
            kind: ParamType::Real32,
            unit: "mAh",
            description: "usable battery capacity (the simulated battery drains with thrust)",
            while_armed: true,
            range: Range::closed(1.0, 100_000.0),
            get: |c| c.failsafe.battery_capacity_mah,
            set: |c, x| c.failsafe.battery_capacity_mah = x,
        },
        ParamDef {
            name: "BAT_LOW_THR",
            kind: ParamType::Real32,
            unit: "",
            description: "charge fraction of the low-battery warning",
            while_armed: true,
            range: Range::closed(0.0, 1.0),
            get: |c| c.failsafe.battery_low,
            set: |c, x| c.failsafe.battery_low = x,
        },
        ParamDef {
            name: "BAT_CRIT_THR",
            kind: ParamType::Real32,
            unit: "",
            description: "charge fraction where COM_LOW_BAT_ACT acts",
            while_armed: true,
            range: Range::closed(0.0, 1.0),
            get: |c| c.failsafe.battery_critical,
            set: |c, x| c.failsafe.battery_critical = x,
        },
        ParamDef {
            name: "BAT_EMERGEN_THR",
            kind: ParamType::Real32,
            unit: "",
            description: "charge fraction where the vehicle lands (unless warn only)",
            while_armed: true,
            range: Range::closed(0.0, 1.0),
            get: |c| c.failsafe.battery_emergency,
            set: |c, x| c.failsafe.battery_emergency = x,
        },
        ParamDef {
            name: "COM_LOW_BAT_ACT",
            kind: ParamType::Int32,
            unit: "",
            description: "action at the critical battery level",
            while_armed: true,
            range: Range::closed(0.0, 3.0).codes("0 warn, 2 land, 3 return then land (1 = 3)"),
            get: |c| f64::from(c.failsafe.battery_action.px4_code()),
            set: |c, x| {
                if let Some(a) = BatteryAction::from_px4_code(x as i32) {
                    c.failsafe.battery_action = a;
                }
            },
        },
        ParamDef {
            name: "GF_MAX_HOR_DIST",
            kind: ParamType::Real32,
            unit: "m",
            description: "geofence: largest horizontal distance from home",
            while_armed: true,
            range: Range::closed(0.0, 10_000.0).note("0 = no limit"),
            get: |c| c.failsafe.fence_max_horizontal_m,
            set: |c, x| c.failsafe.fence_max_horizontal_m = x,
        },
        ParamDef {
            name: "GF_MAX_VER_DIST",
            kind: ParamType::Real32,
            unit: "m",
            description: "geofence: largest height above home",
            while_armed: true,
            range: Range::closed(0.0, 10_000.0).note("0 = no limit"),
            get: |c| c.failsafe.fence_max_vertical_m,
            set: |c, x| c.failsafe.fence_max_vertical_m = x,
        },
        ParamDef {
            name: "GF_ACTION",
            kind: ParamType::Int32,
            unit: "",
            description: "action on a geofence breach",
            while_armed: true,
            range: Range::closed(0.0, 5.0)
                .codes("0 none, 1 warn, 2 hold, 3 return, 4 terminate, 5 land"),
            get: |c| f64::from(c.failsafe.fence_action.px4_code()),
            set: |c, x| {
                if let Some(a) = FenceAction::from_px4_code(x as i32) {
                    c.failsafe.fence_action = a;
                }
            },
        },
        ParamDef {
            name: "COM_IMU_LOSS_T",
            kind: ParamType::Real32,
            unit: "s",
            description: "no usable IMU sample this long in flight: motors off",
            while_armed: true,
            range: Range::closed(0.01, 1.0),
            get: |c| c.failsafe.imu_timeout_s,
            set: |c, x| c.failsafe.imu_timeout_s = x,
        },
        ParamDef {
            name: "COM_EST_LOSS_T",
            kind: ParamType::Real32,
            unit: "s",
            description: "invalid estimate this long in flight triggers COM_EST_ACT",
            while_armed: true,
            range: Range::closed(0.1, 10.0),
            get: |c| c.failsafe.estimator_timeout_s,
            set: |c, x| c.failsafe.estimator_timeout_s = x,
        },
        ParamDef {
            name: "COM_EST_ACT",
            kind: ParamType::Int32,
            unit: "",
            description: "action on an invalid estimate",
            while_armed: true,
            range: Range::closed(0.0, 2.0).codes("0 warn, 1 land, 2 terminate"),
            get: |c| f64::from(c.failsafe.estimator_action.code()),
            set: |c, x| {
                if let Some(a) = EstimatorAction::from_code(x as i32) {
                    c.failsafe.estimator_action = a;
                }
            },
        },
        ParamDef {
            name: "SYS_FAILURE_EN",
            kind: ParamType::Int32,
            unit: "",
            description: "allow MAV_CMD_INJECT_FAILURE",
            while_armed: true,
            range: Range::closed(0.0, 1.0).codes("0 off, 1 on"),
            get: |c| f64::from(u8::from(c.failsafe.failure_injection)),
            set: |c, x| c.failsafe.failure_injection = x != 0.0,
        },
        ParamDef {
            name: "APID_GAIN_BND",
            kind: ParamType::Real32,
            unit: "",
            description: "adaptation bound, times each channel's gain scale (next take-off)",
            while_armed: false,
            range: Range::closed(0.0, 1000.0).note("0 = unbounded"),
            get: |c| c.controller_config.apid.gain_bound_factor,
            set: |c, x| c.controller_config.apid.gain_bound_factor = x,
        },
        ParamDef {
            name: "APID_LEAK",
            kind: ParamType::Real32,
            unit: "1/s",
            description: "sigma-modification of the adaptation (next take-off)",
            while_armed: false,
            range: Range::closed(0.0, 10.0).note("0 = the paper's pure gradient"),
            get: |c| c.controller_config.apid.leakage_1_s,
            set: |c, x| c.controller_config.apid.leakage_1_s = x,
        },
    ]
}

fn controller_code(kind: ControllerKind) -> f64 {
    match kind {
        ControllerKind::Apid => 0.0,
        ControllerKind::Sta => 1.0,
        ControllerKind::Tanh => 2.0,
    }
}

fn controller_from_code(code: f64) -> Option<ControllerKind> {
    match code as i32 {
        0 => Some(ControllerKind::Apid),
        1 => Some(ControllerKind::Sta),
        2 => Some(ControllerKind::Tanh),
        _ => None,
    }
}

/// The manual modes (PX4's names; their Mambo defaults are in `GuidanceConfig`).
fn manual_params() -> [ParamDef; 6] {
    [
        ParamDef {
            name: "MPC_VEL_MANUAL",
            kind: ParamType::Real32,
            unit: "m/s",
            description: "Position mode: full-stick horizontal speed",
            while_armed: true,
            range: Range::closed(0.0, envelope::MAX_SPEED_M_S),
            get: |c| c.guidance.manual_speed_m_s,
            set: |c, x| c.guidance.manual_speed_m_s = x,
        },
        ParamDef {
            name: "MPC_MAN_TILT_MAX",
            kind: ParamType::Real32,
            unit: "deg",
            description: "Altitude, Stabilized: full-stick tilt",
            while_armed: true,
            range: Range::closed(0.0, 34.0),
            get: |c| c.guidance.manual_tilt_rad.to_degrees(),
            set: |c, x| c.guidance.manual_tilt_rad = x.to_radians(),
        },
        ParamDef {
            name: "MPC_MAN_Y_MAX",
            kind: ParamType::Real32,
            unit: "deg/s",
            description: "manual modes: full-stick yaw rate",
            while_armed: true,
            range: Range::closed(0.0, 360.0),
            get: |c| c.guidance.manual_yaw_rate_rad_s.to_degrees(),
            set: |c, x| c.guidance.manual_yaw_rate_rad_s = x.to_radians(),
        },
        ParamDef {
            name: "MPC_HOLD_DZ",
            kind: ParamType::Real32,
            unit: "",
            description: "stick dead zone",
            while_armed: true,
            range: Range::closed(0.0, 0.9),
            get: |c| c.guidance.manual_deadzone,
            set: |c, x| c.guidance.manual_deadzone = x,
        },
        ParamDef {
            name: "COM_RC_LOSS_T",
            kind: ParamType::Real32,
            unit: "s",
            description: "manual control missing this long = lost",
            while_armed: true,
            range: Range::closed(0.0, 35.0),
            get: |c| c.failsafe.manual_loss_timeout_s,
            set: |c, x| c.failsafe.manual_loss_timeout_s = x,
        },
        ParamDef {
            name: "NAV_RCL_ACT",
            kind: ParamType::Int32,
            unit: "",
            description: "action on lost manual control (in a manual mode)",
            while_armed: true,
            range: Range::closed(0.0, 6.0)
                .codes("0 disabled, 1 hold, 2 return, 3 land, 5 terminate, 6 disarm"),
            get: |c| f64::from(c.failsafe.manual_loss_action.px4_code()),
            set: |c, x| {
                if let Some(a) = ManualLossAction::from_px4_code(x as i32) {
                    c.failsafe.manual_loss_action = a;
                }
            },
        },
    ]
}

fn general() -> [ParamDef; 21] {
    [
        ParamDef {
            name: "CTRL_LAW",
            kind: ParamType::Int32,
            unit: "",
            description: "control law flown from the next take-off",
            while_armed: false,
            range: Range::closed(0.0, 2.0).codes("0 apid, 1 sta, 2 tanh"),
            get: |c| controller_code(c.controller),
            set: |c, x| {
                if let Some(k) = controller_from_code(x) {
                    c.controller = k;
                }
            },
        },
        ParamDef {
            name: "MIS_TAKEOFF_ALT",
            kind: ParamType::Real32,
            unit: "m",
            description: "take-off altitude when NAV_TAKEOFF gives none",
            while_armed: true,
            range: Range::left_open_to(0.0, "commander.max_altitude_m", |c| {
                c.commander.max_altitude_m
            }),
            get: |c| c.commander.takeoff_altitude_m,
            set: |c, x| c.commander.takeoff_altitude_m = x,
        },
        ParamDef {
            name: "FLW_TGT_HT",
            kind: ParamType::Real32,
            unit: "m",
            description: "Follow Me height",
            while_armed: true,
            range: Range::closed(0.5, 10.0),
            get: |c| c.guidance.follow_height_m,
            set: |c, x| c.guidance.follow_height_m = x,
        },
        ParamDef {
            name: "FLW_TGT_DST",
            kind: ParamType::Real32,
            unit: "m",
            description: "Follow Me distance to the target",
            while_armed: true,
            range: Range::closed(1.0, 50.0),
            get: |c| c.guidance.follow_distance_m,
            set: |c, x| c.guidance.follow_distance_m = x,
        },
        ParamDef {
            name: "FLW_TGT_FA",
            kind: ParamType::Real32,
            unit: "deg",
            description: "Follow Me angle from the target's course (180 behind)",
            while_armed: true,
            range: Range::closed(-180.0, 180.0),
            get: |c| c.guidance.follow_angle_rad.to_degrees(),
            set: |c, x| c.guidance.follow_angle_rad = x.to_radians(),
        },
        ParamDef {
            name: "FLW_TGT_RS",
            kind: ParamType::Real32,
            unit: "",
            description: "Follow Me responsiveness (weight of the estimate)",
            while_armed: true,
            range: Range::closed(0.0, 1.0),
            get: |c| c.guidance.follow_responsiveness,
            set: |c, x| c.guidance.follow_responsiveness = x,
        },
        ParamDef {
            name: "FLW_TGT_ALT_M",
            kind: ParamType::Int32,
            unit: "",
            description: "Follow Me altitude mode",
            while_armed: true,
            range: Range::closed(0.0, 2.0)
                .codes("0 above home, 1 terrain (as 0), 2 above the target"),
            get: |c| f64::from(c.guidance.follow_altitude_mode),
            set: |c, x| c.guidance.follow_altitude_mode = x as u8,
        },
        ParamDef {
            name: "FLW_TGT_MAX_VEL",
            kind: ParamType::Real32,
            unit: "m/s",
            description: "Follow Me speed limit",
            while_armed: true,
            range: Range::closed(0.1, 5.0),
            get: |c| c.guidance.follow_max_speed_m_s,
            set: |c, x| c.guidance.follow_max_speed_m_s = x,
        },
        ParamDef {
            name: "MIS_DIST_1WP",
            kind: ParamType::Real32,
            unit: "m",
            description: "largest distance of the first waypoint from home (0 = off)",
            while_armed: true,
            range: Range::closed(0.0, 10_000.0),
            get: |c| c.guidance.max_first_waypoint_m,
            set: |c, x| c.guidance.max_first_waypoint_m = x,
        },
        ParamDef {
            name: "RTL_TYPE",
            kind: ParamType::Int32,
            unit: "",
            description: "return destination",
            while_armed: true,
            range: Range::closed(0.0, 3.0)
                .codes("0 home, 1 closest landing or rally, 2 mission landing, 3 closest of all"),
            get: |c| f64::from(c.guidance.rtl_type),
            set: |c, x| c.guidance.rtl_type = x as u8,
        },
        ParamDef {
            name: "MPC_YAWRAUTO_MAX",
            kind: ParamType::Real32,
            unit: "deg/s",
            description: "yaw rate of the headings missions set",
            while_armed: true,
            range: Range::closed(1.0, 180.0),
            get: |c| c.guidance.auto_yaw_rate_rad_s.to_degrees(),
            set: |c, x| c.guidance.auto_yaw_rate_rad_s = x.to_radians(),
        },
        ParamDef {
            name: "RTL_RETURN_ALT",
            kind: ParamType::Real32,
            unit: "m",
            description: "return-to-launch climbs to this above home first",
            while_armed: true,
            range: Range::left_open(0.0, 10.0),
            get: |c| c.guidance.rtl_return_alt_m,
            set: |c, x| c.guidance.rtl_return_alt_m = x,
        },
        ParamDef {
            name: "MPC_TKO_SPEED",
            kind: ParamType::Real32,
            unit: "m/s",
            description: "take-off climb rate",
            while_armed: true,
            range: Range::left_open(0.0, envelope::MAX_CLIMB_M_S),
            get: |c| c.commander.climb_speed_m_s,
            set: |c, x| c.commander.climb_speed_m_s = x,
        },
        ParamDef {
            name: "MPC_LAND_SPEED",
            kind: ParamType::Real32,
            unit: "m/s",
            description: "landing descent rate (the paper's 0.2)",
            while_armed: true,
            range: Range::left_open(0.0, envelope::MAX_DESCENT_M_S),
            get: |c| c.commander.descent_speed_m_s,
            set: |c, x| c.commander.descent_speed_m_s = x,
        },
        ParamDef {
            name: "MPC_XY_CRUISE",
            kind: ParamType::Real32,
            unit: "m/s",
            description: "horizontal cruise speed of missions, orbits and returns",
            while_armed: true,
            range: Range::left_open_to(0.0, "guidance.max_speed_m_s", |c| c.guidance.max_speed_m_s),
            get: |c| c.guidance.cruise_speed_m_s,
            set: |c, x| c.guidance.cruise_speed_m_s = x,
        },
        ParamDef {
            name: "COM_DL_LOSS_T",
            kind: ParamType::Int32,
            unit: "s",
            description: "ground-station heartbeats missing this long = link lost",
            while_armed: true,
            range: Range::closed(5.0, 300.0),
            get: |c| c.failsafe.gcs_loss_timeout_s,
            set: |c, x| c.failsafe.gcs_loss_timeout_s = x,
        },
        ParamDef {
            name: "NAV_DLL_ACT",
            kind: ParamType::Int32,
            unit: "",
            description: "action on a lost ground-station link",
            while_armed: true,
            range: Range::closed(0.0, 3.0).codes("0 disabled, 1 hold, 2 return, 3 land"),
            get: |c| f64::from(c.failsafe.gcs_loss_action.px4_code()),
            set: |c, x| {
                if let Some(a) = LinkLossAction::from_px4_code(x as i32) {
                    c.failsafe.gcs_loss_action = a;
                }
            },
        },
        ParamDef {
            name: "COM_OF_LOSS_T",
            kind: ParamType::Real32,
            unit: "s",
            description: "offboard setpoints missing this long = lost",
            while_armed: true,
            range: Range::closed(0.0, 60.0),
            get: |c| c.failsafe.offboard_loss_timeout_s,
            set: |c, x| c.failsafe.offboard_loss_timeout_s = x,
        },
        ParamDef {
            name: "COM_OBL_RC_ACT",
            kind: ParamType::Int32,
            unit: "",
            description: "action on lost offboard setpoints (0, 1, 2, 5: hold)",
            while_armed: true,
            range: Range::closed(0.0, 7.0).codes(
                "0 position, 1 altitude, 2 manual, 3 return, 4 land, 5 hold, 6 terminate, 7 disarm",
            ),
            get: |c| f64::from(c.failsafe.offboard_loss_action.px4_code()),
            set: |c, x| {
                if let Some(a) = OffboardLossAction::from_px4_code(x as i32) {
                    c.failsafe.offboard_loss_action = a;
                }
            },
        },
        ParamDef {
            name: "COM_DISARM_LAND",
            kind: ParamType::Real32,
            unit: "s",
            description: "disarm this long after touchdown",
            while_armed: true,
            range: Range::closed(0.0, 60.0),
            get: |c| c.commander.disarm_after_landing_s,
            set: |c, x| c.commander.disarm_after_landing_s = x,
        },
        ParamDef {
            name: "COM_DISARM_PRFLT",
            kind: ParamType::Real32,
            unit: "s",
            description: "disarm this long after arming without take-off (0 never)",
            while_armed: true,
            range: Range::closed(0.0, 600.0),
            get: |c| c.commander.disarm_preflight_s,
            set: |c, x| c.commander.disarm_preflight_s = x,
        },
    ]
}

/// The preset's initial gains of `axis` under the configured mapping.
fn preset(c: &StackConfig, axis: Axis) -> PidGains {
    let a = &c.controller_config.apid;
    a.initial_gains.gains(axis, a.mapping)
}

/// The ten rows of one APID channel. `$field` is the `PerAxis` field, `$axis` the
/// [`Axis`], `$code` the name's channel code.
macro_rules! apid_channel {
    ($fn_name:ident, $field:ident, $axis:expr, $code:literal) => {
        fn $fn_name() -> [ParamDef; 10] {
            fn ch(c: &StackConfig) -> &ApidChannelParams {
                &c.controller_config.apid.channels.$field
            }
            fn ch_mut(c: &mut StackConfig) -> &mut ApidChannelParams {
                &mut c.controller_config.apid.channels.$field
            }
            let row = |name: &'static str,
                       unit: &'static str,
                       description: &'static str,
                       range: Range,
                       get: fn(&StackConfig) -> f64,
                       set: fn(&mut StackConfig, f64)| ParamDef {
                name,
                kind: ParamType::Real32,
                unit,
                description,
                while_armed: false,
                range,
                get,
                set,
            };
            [
                row(
                    concat!("APID_", $code, "_BETA_P"),
                    "",
                    "learning rate beta_p of k_p (Eq. 31)",
                    Range::closed(0.0, 1e4),
                    |c| ch(c).beta_p,
                    |c, x| ch_mut(c).beta_p = x,
                ),
                row(
                    concat!("APID_", $code, "_BETA_I"),
                    "",
                    "learning rate beta_i of k_i (Eq. 31)",
                    Range::closed(0.0, 1e4),
                    |c| ch(c).beta_i,
                    |c, x| ch_mut(c).beta_i = x,
                ),
                row(
                    concat!("APID_", $code, "_BETA_D"),
                    "",
                    "learning rate beta_d of k_d (Eq. 31)",
                    Range::closed(0.0, 1e4),
                    |c| ch(c).beta_d,
                    |c, x| ch_mut(c).beta_d = x,
                ),
                row(
                    concat!("APID_", $code, "_K1"),
                    "1/s",
                    "sliding constant k1, weight of e in s (Eq. 18)",
                    Range::left_open(0.0, 1e4),
                    |c| ch(c).k1,
                    |c, x| ch_mut(c).k1 = x,
                ),
                row(
                    concat!("APID_", $code, "_K2"),
                    "1/s^2",
                    "sliding constant k2, weight of the integral of e (Eq. 18)",
                    Range::closed(0.0, 1e4),
                    |c| ch(c).k2,
                    |c, x| ch_mut(c).k2 = x,
                ),
                row(
                    concat!("APID_", $code, "_ETA_R"),
                    "",
                    "fuzzy-compensator learning rate eta_r, signed (Eq. 51)",
                    Range::closed(-1e3, 1e3),
                    |c| ch(c).eta_r,
                    |c, x| ch_mut(c).eta_r = x,
                ),
                row(
                    concat!("APID_", $code, "_PHI_F"),
                    "",
                    "membership breakpoint phi_f = s_a = -s_b, units of s",
                    Range::left_open(0.0, 1e3),
                    |c| ch(c).phi_f,
                    |c, x| ch_mut(c).phi_f = x,
                ),
                row(
                    concat!("APID_", $code, "_KP0"),
                    "",
                    "initial k_p (default: the preset's value)",
                    Range::closed(-1e4, 1e4),
                    |c| ch(c).kp0.unwrap_or_else(|| preset(c, $axis).kp),
                    |c, x| ch_mut(c).kp0 = Some(x),
                ),
                row(
                    concat!("APID_", $code, "_KI0"),
                    "",
                    "initial k_i (default: the preset's value)",
                    Range::closed(-1e4, 1e4),
                    |c| ch(c).ki0.unwrap_or_else(|| preset(c, $axis).ki),
                    |c, x| ch_mut(c).ki0 = Some(x),
                ),
                row(
                    concat!("APID_", $code, "_KD0"),
                    "",
                    "initial k_d (default: the preset's value)",
                    Range::closed(-1e4, 1e4),
                    |c| ch(c).kd0.unwrap_or_else(|| preset(c, $axis).kd),
                    |c, x| ch_mut(c).kd0 = Some(x),
                ),
            ]
        }
    };
}

apid_channel!(apid_x, x, Axis::X, "X");
apid_channel!(apid_y, y, Axis::Y, "Y");
apid_channel!(apid_z, z, Axis::Z, "Z");
apid_channel!(apid_roll, roll, Axis::Roll, "ROLL");
apid_channel!(apid_pitch, pitch, Axis::Pitch, "PTCH");
apid_channel!(apid_yaw, yaw, Axis::Yaw, "YAW");
