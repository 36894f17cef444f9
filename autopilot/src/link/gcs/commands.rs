//! Command decoding: COMMAND_LONG and COMMAND_INT into one [`Cmd`], its parameters checked
//! and turned into a typed [`Action`] (or the `MAV_RESULT` that refuses it), and the
//! stack's refusals as result codes. The service ([`super::service`]) carries the actions
//! out and answers with the COMMAND_ACK.

// Real clients still send the deprecated GET_HOME_POSITION, REQUEST_AUTOPILOT_CAPABILITIES
// and the *_INT global frames: they must be understood.
#![allow(deprecated)]

use mavlink::dialects::common::{COMMAND_INT_DATA, COMMAND_LONG_DATA, MavCmd, MavFrame, MavResult};

use std::fmt::Display;

use super::calibration;
use super::telemetry::{self, Stream};
use crate::flight::commander::{Command, Refusal};
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::injection::{Mode as FailureMode, Sensor};
use crate::flight::navigator::{MissionState, Mode, NavCommand, OrbitRequest, Severity};
use crate::flight::stack::FlightStack;
use crate::refusal;

/// `param2` of COMPONENT_ARM_DISARM that forces a disarm in flight.
pub const FORCE_DISARM_MAGIC: f32 = 21196.0;

/// A command's identity, for duplicate detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandKey {
    sender: (u8, u8),
    command: u16,
    params: [u32; 7],
}

impl CommandKey {
    /// Who sent it (system, component).
    pub fn sender(&self) -> (u8, u8) {
        self.sender
    }

    /// The command id.
    pub fn command(&self) -> u16 {
        self.command
    }
}

/// A command in one form for COMMAND_LONG and COMMAND_INT.
#[derive(Debug, Clone, Copy)]
pub struct Cmd {
    /// The command id.
    pub command: MavCmd,
    /// param1..param4.
    pub p: [f32; 4],
    /// x: degrees (COMMAND_INT global frames), m (local frames), or param5 of COMMAND_LONG.
    pub x: f64,
    /// y: as `x`; param6 of COMMAND_LONG.
    pub y: f64,
    /// z (param7 of COMMAND_LONG).
    pub z: f32,
    /// The COMMAND_INT frame (None: COMMAND_LONG, global AMSL).
    pub frame: Option<MavFrame>,
    /// x/y were INT32_MAX ("current position") in a COMMAND_INT, or not finite.
    pub xy_unset: bool,
}

impl Cmd {
    /// A COMMAND_LONG.
    pub fn from_long(c: &COMMAND_LONG_DATA) -> Self {
        Self {
            command: c.command,
            p: [c.param1, c.param2, c.param3, c.param4],
            x: f64::from(c.param5),
            y: f64::from(c.param6),
            z: c.param7,
            frame: None,
            xy_unset: !c.param5.is_finite() || !c.param6.is_finite(),
        }
    }

    /// A COMMAND_INT (x, y scaled by 1e7 in global frames, 1e4 in local ones).
    pub fn from_int(c: &COMMAND_INT_DATA) -> Self {
        let unset = c.x == i32::MAX || c.y == i32::MAX;
        let local = matches!(
            c.frame,
            MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_OFFSET_NED
        );
        let scale = if local { 1e4 } else { 1e7 };
        Self {
            command: c.command,
            p: [c.param1, c.param2, c.param3, c.param4],
            x: f64::from(c.x) / scale,
            y: f64::from(c.y) / scale,
            z: c.z,
            frame: Some(c.frame),
            xy_unset: unset,
        }
    }

    /// Its identity as sent by `sender` (system, component).
    pub fn key(&self, sender: (u8, u8)) -> CommandKey {
        CommandKey {
            sender,
            command: self.command as u16,
            params: [
                self.p[0].to_bits(),
                self.p[1].to_bits(),
                self.p[2].to_bits(),
                self.p[3].to_bits(),
                (self.x as f32).to_bits(),
                (self.y as f32).to_bits(),
                self.z.to_bits(),
            ],
        }
    }

    /// A request for messages: answered every time, never replayed as a duplicate.
    pub fn is_request(&self) -> bool {
        matches!(
            self.command,
            MavCmd::MAV_CMD_REQUEST_MESSAGE
                | MavCmd::MAV_CMD_GET_HOME_POSITION
                | MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        )
    }
}

/// What a decoded command asks the service to do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Give the navigator this command.
    Nav(NavCommand),
    /// Make this mission item current (and resend MISSION_CURRENT).
    SetCurrent(u16),
    /// Change the speed first if given, then fly to the target.
    Reposition {
        /// The new speed, m/s.
        speed_m_s: Option<f64>,
        /// The target.
        target: CommandPoint,
    },
    /// Accept without acting (DO_CHANGE_SPEED with "no change").
    Accept,
    /// Send the message with this id (REQUEST_MESSAGE).
    RequestMessage(u32),
    /// Send AUTOPILOT_VERSION.
    AutopilotVersion,
    /// Send HOME_POSITION.
    HomePosition,
    /// Set a stream's interval on the link the command came in on.
    SetInterval {
        /// The stream.
        stream: Stream,
        /// The interval, µs (as param2: 0 = default rate, -1 = off).
        interval_us: f32,
    },
    /// Fail (or restore) a sensor (MAV_CMD_INJECT_FAILURE, checked).
    InjectFailure(Sensor, FailureMode),
    /// Start or cancel a simulated calibration (MAV_CMD_PREFLIGHT_CALIBRATION).
    Calibrate(calibration::Request),
    /// Move home (DO_SET_HOME): to this NED point (m), or None = where the vehicle is.
    SetHome(Option<[f64; 3]>),
    /// DO_PAUSE_CONTINUE 0: hold where the vehicle is.
    Pause,
    /// DO_PAUSE_CONTINUE 1: fly the paused mission on from where it was.
    Continue,
}

/// A refused command: the result the COMMAND_ACK carries and the operator's text, said once
/// as a STATUSTEXT ([`crate::refusal`]'s "`{what} refused: {why}`").
#[derive(Debug, Clone, PartialEq)]
pub struct Refused {
    /// DENIED, TEMPORARILY_REJECTED, UNSUPPORTED or FAILED.
    pub result: MavResult,
    /// The STATUSTEXT's severity.
    pub severity: Severity,
    /// The STATUSTEXT; None when the flight stack has said why already (its own event).
    pub text: Option<String>,
}

impl Refused {
    fn new(result: MavResult, severity: Severity, what: &str, why: impl Display) -> Self {
        Self {
            result,
            severity,
            text: Some(refusal::text(what, why)),
        }
    }

    /// DENIED (not possible now, or a bad parameter), a warning.
    pub fn denied(what: &str, why: impl Display) -> Self {
        Self::new(MavResult::MAV_RESULT_DENIED, Severity::Warning, what, why)
    }

    /// TEMPORARILY_REJECTED (try again shortly, e.g. the estimate is not valid yet): for
    /// information, as clients retry these on their own.
    pub fn later(what: &str, why: impl Display) -> Self {
        Self::new(
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            Severity::Info,
            what,
            why,
        )
    }

    /// UNSUPPORTED, for information (PX4 says nothing; clients probe with these).
    pub fn unsupported(what: &str, why: impl Display) -> Self {
        Self::new(MavResult::MAV_RESULT_UNSUPPORTED, Severity::Info, what, why)
    }

    /// FAILED, a warning.
    pub fn failed(what: &str, why: impl Display) -> Self {
        Self::new(MavResult::MAV_RESULT_FAILED, Severity::Warning, what, why)
    }

    /// A request for a message or a rate refused (DENIED), for information: ground
    /// stations probe for what a vehicle sends.
    pub fn request_denied(what: &str, why: impl Display) -> Self {
        Self::new(MavResult::MAV_RESULT_DENIED, Severity::Info, what, why)
    }

    /// The same refusal said as a warning.
    pub fn warning(self) -> Self {
        Self {
            severity: Severity::Warning,
            ..self
        }
    }

    /// A flight-stack refusal of the command named `what`; `told` = the stack said why
    /// itself. None for [`Refusal::AlreadyThere`] (accepted: commands are idempotent).
    pub fn from_stack(what: &str, r: Refusal, told: bool) -> Option<Self> {
        let mut refused = match r {
            Refusal::AlreadyThere => return None,
            Refusal::EstimateInvalid => Self::later(what, r),
            Refusal::BadParameter
            | Refusal::NoMission
            | Refusal::NotArmed
            | Refusal::NotLanded
            | Refusal::NotFlying
            | Refusal::OutsideFence
            | Refusal::NoSetpointStream
            | Refusal::NoManualInput => Self::denied(what, r),
        };
        if told {
            refused.text = None;
        }
        Some(refused)
    }
}

/// The name of `cmd` in refusal texts ("Arm", "Takeoff", "Mission mode", "Command 183" ...).
pub fn what(cmd: &Cmd) -> String {
    let p = cmd.p;
    let name = match cmd.command {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if p[0] == 0.0 => "Disarm",
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => "Arm",
        MavCmd::MAV_CMD_DO_SET_MODE => {
            return match telemetry::mode_from_px4(p[1] as u32, p[2] as u32) {
                Some(mode) if (p[0] as u32) & 1 == 1 => format!("{mode:?} mode"),
                _ => "Mode".to_string(),
            };
        }
        MavCmd::MAV_CMD_MISSION_START => "Mission start",
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => "Set current",
        MavCmd::MAV_CMD_NAV_TAKEOFF => "Takeoff",
        MavCmd::MAV_CMD_NAV_LAND => "Land",
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => "Return",
        MavCmd::MAV_CMD_DO_FOLLOW => "Follow",
        MavCmd::MAV_CMD_DO_ORBIT => "Orbit",
        MavCmd::MAV_CMD_DO_REPOSITION => "Reposition",
        MavCmd::MAV_CMD_DO_CHANGE_SPEED => "Speed",
        MavCmd::MAV_CMD_REQUEST_MESSAGE => "Message request",
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => "Interval",
        MavCmd::MAV_CMD_INJECT_FAILURE => "Inject failure",
        MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION => "Calibration",
        MavCmd::MAV_CMD_DO_SET_HOME => "Set home",
        MavCmd::MAV_CMD_DO_PAUSE_CONTINUE if p[0] == 0.0 => "Pause",
        MavCmd::MAV_CMD_DO_PAUSE_CONTINUE if p[0] == 1.0 => "Continue",
        MavCmd::MAV_CMD_DO_PAUSE_CONTINUE => "Pause/continue",
        MavCmd::MAV_CMD_DO_GRIPPER => "Gripper",
        MavCmd::MAV_CMD_DO_WINCH => "Winch",
        MavCmd::MAV_CMD_CONDITION_DELAY => "CONDITION_DELAY",
        MavCmd::MAV_CMD_CONDITION_CHANGE_ALT => "CONDITION_CHANGE_ALT",
        MavCmd::MAV_CMD_CONDITION_DISTANCE => "CONDITION_DISTANCE",
        MavCmd::MAV_CMD_CONDITION_YAW => "CONDITION_YAW",
        MavCmd::MAV_CMD_CONDITION_LAST => "CONDITION_LAST",
        other => return unknown_command(other as u32),
    };
    name.to_string()
}

/// The name of a command id in refusal texts: "Command 31010".
pub fn unknown_command(id: u32) -> String {
    format!("Command {id}")
}

/// The text for a command id this vehicle does not take (UNSUPPORTED).
pub fn unsupported(id: u32) -> Refused {
    Refused::unsupported(&unknown_command(id), "unsupported")
}

/// A frame's name without MAVLink's prefix, for refusal texts.
fn frame_name(frame: Option<MavFrame>) -> String {
    let f = format!("{:?}", frame.unwrap_or(MavFrame::MAV_FRAME_GLOBAL));
    f.trim_start_matches("MAV_FRAME_").to_string()
}

/// Check `cmd`'s parameters and say what it asks for, or the refusal (result and text). `frame`
/// turns global coordinates into NED; `stack` gives home, the current position and state.
pub fn decode(cmd: &Cmd, frame: &LocalFrame, stack: &FlightStack) -> Result<Action, Refused> {
    let p = cmd.p;
    let what = what(cmd);
    let what = what.as_str();
    match cmd.command {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            if p[0] == 1.0 {
                Ok(Action::Nav(NavCommand::Basic(Command::Arm)))
            } else if p[0] == 0.0 {
                Ok(Action::Nav(NavCommand::Basic(Command::Disarm {
                    force: p[1] == FORCE_DISARM_MAGIC,
                })))
            } else {
                Err(Refused::denied(
                    what,
                    format_args!("param1 {}, must be 0 or 1", p[0]),
                ))
            }
        }
        MavCmd::MAV_CMD_DO_SET_MODE => {
            // Only the custom-mode bit matters (pymavlink sends 29, MAVSDK 1 | 128).
            if !p[0].is_finite() || (p[0] as u32) & 1 == 0 {
                return Err(Refused::denied(
                    what,
                    format_args!("param1 {}, custom mode bit unset", p[0]),
                ));
            }
            let (main, sub) = (p[1] as u32, p[2] as u32);
            match telemetry::mode_from_px4(main, sub) {
                Some(mode) => Ok(Action::Nav(NavCommand::SetMode(mode))),
                None => Err(Refused::denied(
                    what,
                    format_args!("custom mode {main}/{sub} not supported"),
                )),
            }
        }
        MavCmd::MAV_CMD_MISSION_START => {
            // common.xml: param1 first_item and param2 last_item are item indexes (minValue 0,
            // increment 1, no default). PX4 (Commander.cpp, VEHICLE_CMD_MISSION_START) takes a
            // finite param1 from -1 up, -1 meaning the current item, and denies a non-finite
            // one; an index past the mission is refused by the navigator.
            let index = |v: f32| v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= 65535.0;
            if p[0] == -1.0 && (p[1].is_nan() || index(p[1])) {
                return Ok(Action::Nav(NavCommand::StartMission { first: None }));
            }
            if !index(p[0]) {
                return Err(Refused::denied(
                    what,
                    format_args!("param1 {}, must be an item index", p[0]),
                ));
            }
            // param2 (last item) is not used: NaN or an index is taken, anything else refused.
            if !(p[1].is_nan() || index(p[1])) {
                return Err(Refused::denied(
                    what,
                    format_args!("param2 {}, must be an item index", p[1]),
                ));
            }
            Ok(Action::Nav(NavCommand::StartMission {
                first: Some(p[0] as u16),
            }))
        }
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
            if !(p[0].is_finite() && p[0] >= 0.0) {
                return Err(Refused::denied(
                    what,
                    format_args!("param1 {}, must be >= 0", p[0]),
                ));
            }
            Ok(Action::SetCurrent(p[0] as u16))
        }
        MavCmd::MAV_CMD_NAV_TAKEOFF => {
            // PX4: param7 is the altitude AMSL; NaN (MAVSDK) = MIS_TAKEOFF_ALT.
            let altitude_m = if cmd.z.is_finite() {
                let ground_amsl = frame.origin().alt_amsl_m - stack.home_ned_m()[2];
                Some(f64::from(cmd.z) - ground_amsl)
            } else {
                None
            };
            Ok(Action::Nav(NavCommand::Basic(Command::Takeoff {
                altitude_m,
            })))
        }
        MavCmd::MAV_CMD_NAV_LAND => Ok(Action::Nav(NavCommand::Basic(Command::Land))),
        MavCmd::MAV_CMD_NAV_RETURN_TO_LAUNCH => Ok(Action::Nav(NavCommand::SetMode(Mode::Return))),
        // ArduPilot's DO_FOLLOW (PX4 has none): param1 the system to follow, 0 stops. The
        // target is whatever FOLLOW_TARGET reports, so any non-zero id starts Follow Me.
        MavCmd::MAV_CMD_DO_FOLLOW => {
            if p[0] == 0.0 {
                Ok(Action::Nav(NavCommand::SetMode(Mode::Hold)))
            } else if p[0].is_finite() && p[0] > 0.0 && p[0] <= 255.0 {
                Ok(Action::Nav(NavCommand::SetMode(Mode::Follow)))
            } else {
                Err(Refused::denied(
                    what,
                    format_args!("param1 {}, system 0..255", p[0]),
                ))
            }
        }
        MavCmd::MAV_CMD_DO_ORBIT => {
            let radius = if p[0].is_finite() {
                f64::from(p[0])
            } else {
                1.0
            };
            if radius == 0.0 {
                return Err(Refused::denied(what, "radius 0 m"));
            }
            let speed = (p[1].is_finite() && p[1] != 0.0).then(|| f64::from(p[1].abs()));
            let turns = if p[3].is_finite() && p[3] > 0.0 {
                Some(f64::from(p[3]) / std::f64::consts::TAU)
            } else {
                None
            };
            let center = point_in_frame(cmd, frame, stack, what)?;
            Ok(Action::Nav(NavCommand::Orbit(OrbitRequest {
                center_ne_m: Some(center.north_east_m),
                down_m: center.down_m,
                radius_m: radius.abs(),
                clockwise: radius > 0.0,
                speed_m_s: speed,
                turns,
            })))
        }
        MavCmd::MAV_CMD_DO_REPOSITION => Ok(Action::Reposition {
            speed_m_s: (p[0].is_finite() && p[0] > 0.0).then(|| f64::from(p[0])),
            target: point_in_frame(cmd, frame, stack, what)?,
        }),
        MavCmd::MAV_CMD_DO_CHANGE_SPEED => {
            if p[1] == -1.0 {
                Ok(Action::Accept)
            } else if p[1] == -2.0 {
                Ok(Action::Nav(NavCommand::ChangeSpeed(None)))
            } else {
                Ok(Action::Nav(NavCommand::ChangeSpeed(Some(f64::from(p[1])))))
            }
        }
        MavCmd::MAV_CMD_REQUEST_MESSAGE => {
            if !p[0].is_finite() || p[0] < 0.0 {
                return Err(Refused::request_denied(
                    what,
                    format_args!("param1 {}, not an id", p[0]),
                ));
            }
            Ok(Action::RequestMessage(p[0] as u32))
        }
        MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES => Ok(Action::AutopilotVersion),
        MavCmd::MAV_CMD_GET_HOME_POSITION => Ok(Action::HomePosition),
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
            let Some(stream) = (p[0] >= 0.0)
                .then(|| Stream::from_message_id(p[0] as u32))
                .flatten()
            else {
                return Err(Refused::request_denied(
                    what,
                    format_args!("message {} not streamed", p[0]),
                ));
            };
            if !p[1].is_finite() {
                return Err(Refused::request_denied(
                    what,
                    format_args!("param2 {}, not an interval", p[1]),
                ));
            }
            Ok(Action::SetInterval {
                stream,
                interval_us: p[1],
            })
        }
        MavCmd::MAV_CMD_INJECT_FAILURE => inject_failure(p, stack, what),
        MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION => {
            let all = [p[0], p[1], p[2], p[3], cmd.x as f32, cmd.y as f32, cmd.z];
            let request =
                calibration::request(all).map_err(|why| Refused::unsupported(what, why))?;
            // PX4: TEMPORARILY_REJECTED while armed (MAVSDK checks this before sending).
            if request != calibration::Request::Cancel && stack.phase().is_armed() {
                return Err(Refused::later(what, "vehicle armed").warning());
            }
            Ok(Action::Calibrate(request))
        }
        MavCmd::MAV_CMD_DO_SET_HOME => set_home(cmd, frame, stack, what),
        MavCmd::MAV_CMD_DO_PAUSE_CONTINUE => {
            if p[0] == 0.0 {
                Ok(Action::Pause)
            } else if p[0] == 1.0 {
                Ok(Action::Continue)
            } else {
                Err(Refused::denied(
                    what,
                    format_args!("param1 {}, must be 0 or 1", p[0]),
                ))
            }
        }
        // PX4 SITL without the device: its payload deliverer answers DO_GRIPPER FAILED; no
        // module answers DO_WINCH.
        MavCmd::MAV_CMD_DO_GRIPPER => Err(Refused::failed(what, "the Mambo has no gripper")),
        MavCmd::MAV_CMD_DO_WINCH => {
            Err(Refused::unsupported(what, "the Mambo has no winch").warning())
        }
        // PX4's commander does not take the CONDITION_* commands outside a mission.
        MavCmd::MAV_CMD_CONDITION_DELAY
        | MavCmd::MAV_CMD_CONDITION_CHANGE_ALT
        | MavCmd::MAV_CMD_CONDITION_DISTANCE
        | MavCmd::MAV_CMD_CONDITION_YAW
        | MavCmd::MAV_CMD_CONDITION_LAST => {
            Err(Refused::unsupported(what, "only in missions").warning())
        }
        other => Err(unsupported(other as u32)),
    }
}

/// DO_PAUSE_CONTINUE 1 against where the mission is: Ok(true) = fly it on (Mission mode, from
/// the item it was paused at), Ok(false) = nothing to do (it is being flown), or why not.
pub fn resume(state: MissionState, what: &str) -> Result<bool, Refused> {
    match state {
        MissionState::Paused => Ok(true),
        MissionState::Active => Ok(false),
        MissionState::NoMission => Err(Refused::denied(what, "no mission uploaded")),
        MissionState::NotStarted => Err(Refused::denied(what, "mission not started")),
        MissionState::Complete => Err(Refused::denied(what, "mission complete")),
    }
}

/// The command's point ([`command_point`]), or its frame refused.
fn point_in_frame(
    cmd: &Cmd,
    frame: &LocalFrame,
    stack: &FlightStack,
    what: &str,
) -> Result<CommandPoint, Refused> {
    command_point(cmd, frame, stack).ok_or_else(|| {
        Refused::denied(
            what,
            format_args!("frame {} unsupported", frame_name(cmd.frame)),
        )
    })
}

/// MAV_CMD_DO_SET_HOME, as PX4's commander: param1 1 = where the vehicle is (rejected for
/// now without a valid estimate), else x, y, z (lat, lon, alt AMSL as PX4 reads param7),
/// all needed (DENIED otherwise). Ours: a home farther than the geofence's limits from the
/// vehicle is refused, as the vehicle would stand outside its own fence at once.
fn set_home(
    cmd: &Cmd,
    frame: &LocalFrame,
    stack: &FlightStack,
    what: &str,
) -> Result<Action, Refused> {
    if cmd.p[0] > 0.5 {
        if !stack.estimate().is_valid() {
            return Err(Refused::later(what, "no position estimate"));
        }
        return Ok(Action::SetHome(None));
    }
    if cmd.xy_unset || !cmd.z.is_finite() {
        return Err(Refused::denied(what, "lat, lon and alt needed"));
    }
    let p = point_in_frame(cmd, frame, stack, what)?;
    let Some(down_m) = p.down_m else {
        return Err(Refused::denied(what, "lat, lon and alt needed"));
    };
    let home = [p.north_east_m[0], p.north_east_m[1], down_m];
    let here = stack.estimate().state.pos_ned_m;
    let fence = &stack.config().failsafe;
    let away_m = (home[0] - here[0]).hypot(home[1] - here[1]);
    if fence.fence_max_horizontal_m > 0.0 && away_m > fence.fence_max_horizontal_m {
        let why = format_args!(
            "{away_m:.1} m away, fence {:.1} m",
            fence.fence_max_horizontal_m
        );
        return Err(Refused::denied(what, why));
    }
    let above_m = home[2] - here[2];
    if fence.fence_max_vertical_m > 0.0 && above_m > fence.fence_max_vertical_m {
        let why = format_args!(
            "{above_m:.1} m below us, fence {:.1} m",
            fence.fence_max_vertical_m
        );
        return Err(Refused::denied(what, why));
    }
    Ok(Action::SetHome(Some(home)))
}

/// A command's point in the local frame, decoded from MAVLink's x, y, z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandPoint {
    /// North and east of the local origin, m.
    pub north_east_m: [f64; 2],
    /// NED z (down), m; None = unset (NaN on the wire): keep the altitude.
    pub down_m: Option<f64>,
}

/// The local point of a command's x, y, z (COMMAND_INT frames; COMMAND_LONG: AMSL); None for
/// a frame we do not take. MAVLink's "NaN = unchanged" is decoded here: an unset x, y is
/// where the vehicle is, an unset z is `None` (keep the altitude).
pub fn command_point(cmd: &Cmd, frame: &LocalFrame, stack: &FlightStack) -> Option<CommandPoint> {
    let here = stack.estimate().state.pos_ned_m;
    let mav_frame = cmd.frame.unwrap_or(MavFrame::MAV_FRAME_GLOBAL);
    let local = matches!(mav_frame, MavFrame::MAV_FRAME_LOCAL_NED);
    let global = matches!(
        mav_frame,
        MavFrame::MAV_FRAME_GLOBAL
            | MavFrame::MAV_FRAME_GLOBAL_INT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
            | MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    );
    if !(local || global) {
        return None;
    }
    // PX4 copies a COMMAND_INT's z into param7 whatever its frame, and DO_ORBIT,
    // DO_REPOSITION and NAV_TAKEOFF read param7 as AMSL: so does this, in every global frame
    // (MAVSDK's do_orbit sends its absolute altitude with frame GLOBAL_RELATIVE_ALT).
    // LOCAL_NED (ours, not PX4's) takes x, y, z in the local frame.
    let z = f64::from(cmd.z);
    let p = if cmd.xy_unset {
        here
    } else if local {
        [cmd.x, cmd.y, z]
    } else {
        frame.to_ned(GeoPoint {
            lat_deg: cmd.x,
            lon_deg: cmd.y,
            alt_amsl_m: z,
        })
    };
    let down_m = if !z.is_finite() {
        None
    } else if cmd.xy_unset {
        Some(if local {
            z
        } else {
            frame.origin().alt_amsl_m - z
        })
    } else {
        Some(p[2])
    };
    Some(CommandPoint {
        north_east_m: [p[0], p[1]],
        down_m,
    })
}

/// MAV_CMD_INJECT_FAILURE (param1 FAILURE_UNIT, param2 FAILURE_TYPE), as PX4: DENIED
/// unless SYS_FAILURE_EN is set, UNSUPPORTED for a unit or type this vehicle cannot fail.
fn inject_failure(p: [f32; 4], stack: &FlightStack, what: &str) -> Result<Action, Refused> {
    if !stack.config().failsafe.failure_injection {
        return Err(Refused::denied(what, "SYS_FAILURE_EN is 0"));
    }
    let as_u32 =
        |v: f32| (v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= 255.0).then_some(v as u32);
    let sensor = as_u32(p[0]).and_then(Sensor::from_failure_unit);
    let mode = as_u32(p[1]).and_then(FailureMode::from_failure_type);
    match (sensor, mode) {
        (Some(sensor), Some(mode)) => Ok(Action::InjectFailure(sensor, mode)),
        _ => Err(Refused::unsupported(
            what,
            format_args!("unit {} type {} unsupported", p[0], p[1]),
        )
        .warning()),
    }
}

/// A COMMAND_LONG's fields: `command` with params `p`, for system `target` (tests).
#[cfg(test)]
pub(crate) fn long_data(command: MavCmd, p: [f32; 7], target: u8) -> COMMAND_LONG_DATA {
    COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command,
        target_system: target,
        target_component: 0,
        confirmation: 0,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::flight::stack::StackConfig;

    fn stack() -> FlightStack {
        let path = std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../config/autopilot/mambo.toml"
        ));
        FlightStack::new(StackConfig::load(path).unwrap())
    }

    /// A COMMAND_INT at home's latitude and longitude plus `north_m`, z = `z`.
    fn int_at(command: MavCmd, frame: MavFrame, north_m: f64, z: f32) -> Cmd {
        let st = stack();
        let home = st.config().home;
        let lat = home.lat_deg + (north_m / 6_371_000.0).to_degrees();
        Cmd::from_int(&COMMAND_INT_DATA {
            param1: 0.5,
            param2: f32::NAN,
            param3: f32::NAN,
            param4: f32::NAN,
            x: (lat * 1e7).round() as i32,
            y: (home.lon_deg * 1e7).round() as i32,
            z,
            command,
            target_system: 1,
            target_component: 1,
            frame,
            current: 0,
            autocontinue: 0,
        })
    }

    #[test]
    fn do_orbit_reads_its_altitude_as_amsl_in_every_global_frame_as_px4_does() {
        let st = stack();
        let home = st.config().home;
        let origin = LocalFrame::new(GeoPoint::from(home));
        // MAVSDK's do_orbit(absolute_altitude_m = home + 1) sends frame GLOBAL_RELATIVE_ALT.
        let amsl = (home.alt_amsl_m + 1.0) as f32;
        for frame in [
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            MavFrame::MAV_FRAME_GLOBAL,
            MavFrame::MAV_FRAME_GLOBAL_INT,
        ] {
            let cmd = int_at(MavCmd::MAV_CMD_DO_ORBIT, frame, 2.0, amsl);
            let Ok(Action::Nav(NavCommand::Orbit(o))) = decode(&cmd, &origin, &st) else {
                panic!("{frame:?}: not an orbit");
            };
            let down = o.down_m.expect("an altitude");
            assert!((down + 1.0).abs() < 1e-3, "{frame:?}: centre z {down} m");
            let [n, e] = o.center_ne_m.expect("a centre");
            assert!(
                (n - 2.0).abs() < 0.02 && e.abs() < 0.02,
                "{frame:?}: {n}, {e}"
            );
        }
        // NaN keeps the altitude; the local frame (ours) reads z as NED.
        let keep = int_at(
            MavCmd::MAV_CMD_DO_ORBIT,
            MavFrame::MAV_FRAME_GLOBAL_INT,
            0.0,
            f32::NAN,
        );
        let Ok(Action::Nav(NavCommand::Orbit(o))) = decode(&keep, &origin, &st) else {
            panic!("not an orbit");
        };
        assert_eq!(o.down_m, None);
    }

    #[test]
    fn do_reposition_reads_its_altitude_as_amsl_in_a_relative_frame_too() {
        let st = stack();
        let home = st.config().home;
        let origin = LocalFrame::new(GeoPoint::from(home));
        let cmd = int_at(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            3.0,
            (home.alt_amsl_m + 2.0) as f32,
        );
        let Ok(Action::Reposition { target: t, .. }) = decode(&cmd, &origin, &st) else {
            panic!("not a reposition");
        };
        assert!((t.down_m.expect("an altitude") + 2.0).abs() < 1e-3, "{t:?}");
    }

    /// A COMMAND_LONG with params `p`.
    fn long(command: MavCmd, p: [f32; 7]) -> Cmd {
        Cmd::from_long(&long_data(command, p, 1))
    }

    /// `cmd` decoded against `st`: its refusal's result, severity and text.
    fn refused(cmd: &Cmd, st: &FlightStack) -> (MavResult, Severity, String) {
        let origin = LocalFrame::new(GeoPoint::from(st.config().home));
        match decode(cmd, &origin, st) {
            Ok(a) => panic!("{:?} accepted: {a:?}", cmd.command),
            Err(r) => (r.result, r.severity, r.text.expect("a text")),
        }
    }

    const N: f32 = f32::NAN;

    #[test]
    fn every_parameter_refusal_names_the_command_and_the_reason() {
        use MavCmd::*;
        use MavResult::*;
        use Severity::{Info, Warning};
        let st = stack();
        let cases: Vec<(MavCmd, [f32; 7], MavResult, Severity, &str)> = vec![
            (
                MAV_CMD_DO_FOLLOW,
                [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Warning,
                "Follow refused: param1 -1, system 0..255",
            ),
            (
                MAV_CMD_COMPONENT_ARM_DISARM,
                [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Warning,
                "Arm refused: param1 2, must be 0 or 1",
            ),
            (
                MAV_CMD_DO_SET_MODE,
                [4.0, 4.0, 3.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Warning,
                "Mode refused: param1 4, custom mode bit unset",
            ),
            (
                MAV_CMD_DO_SET_MODE,
                [1.0, 5.0, 0.0, N, N, N, N],
                MAV_RESULT_DENIED,
                Warning,
                "Mode refused: custom mode 5/0 not supported",
            ),
            (
                MAV_CMD_DO_SET_MODE,
                [1.0, 4.0, 9.0, N, N, N, N],
                MAV_RESULT_DENIED,
                Warning,
                "Mode refused: custom mode 4/9 not supported",
            ),
            (
                MAV_CMD_DO_SET_MISSION_CURRENT,
                [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Warning,
                "Set current refused: param1 -1, must be >= 0",
            ),
            (
                MAV_CMD_DO_ORBIT,
                [0.0, N, N, N, N, N, N],
                MAV_RESULT_DENIED,
                Warning,
                "Orbit refused: radius 0 m",
            ),
            (
                MAV_CMD_REQUEST_MESSAGE,
                [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Info,
                "Message request refused: param1 -1, not an id",
            ),
            (
                MAV_CMD_SET_MESSAGE_INTERVAL,
                [9999.0, 1e5, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Info,
                "Interval refused: message 9999 not streamed",
            ),
            (
                MAV_CMD_SET_MESSAGE_INTERVAL,
                [30.0, N, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Info,
                "Interval refused: param2 NaN, not an interval",
            ),
            (
                MAV_CMD_INJECT_FAILURE,
                [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Warning,
                "Inject failure refused: SYS_FAILURE_EN is 0",
            ),
            (
                MAV_CMD_PREFLIGHT_CALIBRATION,
                [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_UNSUPPORTED,
                Info,
                "Calibration refused: baro not simulated",
            ),
            (
                MAV_CMD_PREFLIGHT_CALIBRATION,
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                MAV_RESULT_UNSUPPORTED,
                Info,
                "Calibration refused: the Mambo has no RC",
            ),
            (
                MAV_CMD_DO_SET_HOME,
                [0.0, N, N, N, N, N, N],
                MAV_RESULT_DENIED,
                Warning,
                "Set home refused: lat, lon and alt needed",
            ),
            (
                MAV_CMD_DO_SET_HOME,
                [1.0, N, N, N, N, N, N],
                MAV_RESULT_TEMPORARILY_REJECTED,
                Info,
                "Set home refused: no position estimate",
            ),
            (
                MAV_CMD_DO_PAUSE_CONTINUE,
                [2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_DENIED,
                Warning,
                "Pause/continue refused: param1 2, must be 0 or 1",
            ),
            (
                MAV_CMD_DO_GRIPPER,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_FAILED,
                Warning,
                "Gripper refused: the Mambo has no gripper",
            ),
            (
                MAV_CMD_DO_WINCH,
                [1.0, 1.0, 0.5, 0.5, 0.0, 0.0, 0.0],
                MAV_RESULT_UNSUPPORTED,
                Warning,
                "Winch refused: the Mambo has no winch",
            ),
            (
                MAV_CMD_CONDITION_DELAY,
                [5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_UNSUPPORTED,
                Warning,
                "CONDITION_DELAY refused: only in missions",
            ),
            (
                MAV_CMD_CONDITION_CHANGE_ALT,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0],
                MAV_RESULT_UNSUPPORTED,
                Warning,
                "CONDITION_CHANGE_ALT refused: only in missions",
            ),
            (
                MAV_CMD_CONDITION_DISTANCE,
                [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_UNSUPPORTED,
                Warning,
                "CONDITION_DISTANCE refused: only in missions",
            ),
            (
                MAV_CMD_CONDITION_YAW,
                [90.0, 10.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                MAV_RESULT_UNSUPPORTED,
                Warning,
                "CONDITION_YAW refused: only in missions",
            ),
            (
                MAV_CMD_CONDITION_LAST,
                [0.0; 7],
                MAV_RESULT_UNSUPPORTED,
                Warning,
                "CONDITION_LAST refused: only in missions",
            ),
            (
                MAV_CMD_DO_SET_SERVO,
                [1.0; 7],
                MAV_RESULT_UNSUPPORTED,
                Info,
                "Command 183 refused: unsupported",
            ),
        ];
        for (command, p, result, severity, text) in cases {
            let got = refused(&long(command, p), &st);
            assert_eq!(
                got,
                (result, severity, text.to_string()),
                "{command:?} {p:?}"
            );
            assert!(text.len() <= crate::refusal::STATUSTEXT_LEN, "{text}");
        }
    }

    #[test]
    fn a_frame_the_vehicle_does_not_take_is_refused_by_name() {
        let st = stack();
        for (command, what) in [
            (MavCmd::MAV_CMD_DO_ORBIT, "Orbit"),
            (MavCmd::MAV_CMD_DO_REPOSITION, "Reposition"),
            (MavCmd::MAV_CMD_DO_SET_HOME, "Set home"),
        ] {
            let cmd = int_at(command, MavFrame::MAV_FRAME_BODY_FRD, 1.0, 490.0);
            let (result, severity, text) = refused(&cmd, &st);
            assert_eq!(result, MavResult::MAV_RESULT_DENIED);
            assert_eq!(severity, Severity::Warning);
            assert_eq!(text, format!("{what} refused: frame BODY_FRD unsupported"));
        }
    }

    #[test]
    fn failure_injection_of_a_unit_or_type_the_vehicle_lacks_is_unsupported() {
        let mut st = stack();
        let mut cfg = st.config().clone();
        cfg.failsafe.failure_injection = true;
        st.set_config(cfg);
        for (p, text) in [
            (
                [8.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                "Inject failure refused: unit 8 type 1 unsupported",
            ),
            (
                [0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                "Inject failure refused: unit 0 type 2 unsupported",
            ),
        ] {
            let got = refused(&long(MavCmd::MAV_CMD_INJECT_FAILURE, p), &st);
            assert_eq!(
                got,
                (
                    MavResult::MAV_RESULT_UNSUPPORTED,
                    Severity::Warning,
                    text.to_string()
                )
            );
        }
        let origin = LocalFrame::new(GeoPoint::from(st.config().home));
        let gyro_off = long(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert_eq!(
            decode(&gyro_off, &origin, &st),
            Ok(Action::InjectFailure(Sensor::Imu, FailureMode::Off))
        );
    }

    #[test]
    fn set_home_farther_than_the_fence_from_the_vehicle_is_refused_with_the_limit() {
        let mut st = stack();
        let mut cfg = st.config().clone();
        cfg.failsafe.fence_max_horizontal_m = 50.0;
        cfg.failsafe.fence_max_vertical_m = 10.0;
        st.set_config(cfg);
        let home = st.config().home;
        let set_home = |north_m: f64, alt_amsl_m: f64| {
            let lat = home.lat_deg + (north_m / 6_371_000.0).to_degrees();
            long(
                MavCmd::MAV_CMD_DO_SET_HOME,
                [
                    0.0,
                    N,
                    N,
                    N,
                    lat as f32,
                    home.lon_deg as f32,
                    alt_amsl_m as f32,
                ],
            )
        };
        let (result, _, text) = refused(&set_home(80.0, home.alt_amsl_m), &st);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        // 80 m north, as far as f32 latitudes resolve it.
        let away: f64 = text
            .strip_prefix("Set home refused: ")
            .and_then(|t| t.strip_suffix(" m away, fence 50.0 m"))
            .and_then(|d| d.parse().ok())
            .unwrap_or_else(|| panic!("{text}"));
        assert!((away - 80.0).abs() < 0.5, "{text}");
        let (result, _, text) = refused(&set_home(0.0, home.alt_amsl_m - 20.0), &st);
        assert_eq!(result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(text, "Set home refused: 20.0 m below us, fence 10.0 m");
        // Within the fence: home moves there (NED, 10 m north, 2 m up; f32 latitudes resolve
        // about 0.4 m).
        let origin = LocalFrame::new(GeoPoint::from(home));
        let Ok(Action::SetHome(Some(h))) =
            decode(&set_home(10.0, home.alt_amsl_m + 2.0), &origin, &st)
        else {
            panic!("not a home");
        };
        assert!(
            (h[0] - 10.0).abs() < 0.5 && h[1].abs() < 0.5 && (h[2] + 2.0).abs() < 0.01,
            "{h:?}"
        );
    }

    #[test]
    fn continue_resumes_only_a_paused_mission_and_says_why_not_otherwise() {
        assert_eq!(resume(MissionState::Paused, "Continue"), Ok(true));
        assert_eq!(resume(MissionState::Active, "Continue"), Ok(false));
        for (state, text) in [
            (
                MissionState::NoMission,
                "Continue refused: no mission uploaded",
            ),
            (
                MissionState::NotStarted,
                "Continue refused: mission not started",
            ),
            (MissionState::Complete, "Continue refused: mission complete"),
        ] {
            let r = resume(state, "Continue").expect_err("refused");
            assert_eq!(r.result, MavResult::MAV_RESULT_DENIED, "{state:?}");
            assert_eq!(r.severity, Severity::Warning, "{state:?}");
            assert_eq!(r.text.as_deref(), Some(text), "{state:?}");
        }
    }

    #[test]
    fn stack_refusals_are_said_unless_the_stack_said_them_and_already_there_is_accepted() {
        let r = Refused::from_stack("Land", Refusal::NotFlying, false).expect("a refusal");
        assert_eq!(r.result, MavResult::MAV_RESULT_DENIED);
        assert_eq!(r.text.as_deref(), Some("Land refused: not flying"));
        let r = Refused::from_stack("Arm", Refusal::EstimateInvalid, false).expect("a refusal");
        assert_eq!(r.result, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        assert_eq!(r.severity, Severity::Info);
        assert_eq!(
            r.text.as_deref(),
            Some("Arm refused: state estimate not valid")
        );
        let r = Refused::from_stack("Speed", Refusal::BadParameter, true).expect("a refusal");
        assert_eq!((r.result, r.text), (MavResult::MAV_RESULT_DENIED, None));
        assert_eq!(
            Refused::from_stack("Arm", Refusal::AlreadyThere, false),
            None
        );
    }
}
