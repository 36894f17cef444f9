//! Command decoding: COMMAND_LONG and COMMAND_INT into one [`Cmd`], its parameters checked
//! and turned into a typed [`Action`] (or the `MAV_RESULT` that refuses it), and the
//! stack's refusals as result codes. The service ([`super::service`]) carries the actions
//! out and answers with the COMMAND_ACK.

// Real clients still send the deprecated GET_HOME_POSITION, REQUEST_AUTOPILOT_CAPABILITIES
// and the *_INT global frames: they must be understood.
#![allow(deprecated)]

use mavlink::dialects::common::{COMMAND_INT_DATA, COMMAND_LONG_DATA, MavCmd, MavFrame, MavResult};

use super::telemetry::{self, Stream};
use crate::flight::commander::{Command, Refusal};
use crate::flight::guidance::geo::{GeoPoint, LocalFrame};
use crate::flight::injection::{Mode as FailureMode, Sensor};
use crate::flight::navigator::{Mode, NavCommand, OrbitRequest};
use crate::flight::stack::FlightStack;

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
    /// Change the speed first if given, then fly to the target (None: DENIED).
    Reposition {
        /// The new speed, m/s.
        speed_m_s: Option<f64>,
        /// The target (None: a frame we do not take).
        target: Option<CommandPoint>,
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
    /// MAV_CMD_INJECT_FAILURE with its parameters ([`inject_failure`]).
    InjectFailure([f32; 4]),
}

/// Check `cmd`'s parameters and say what it asks for, or the result that refuses it. `frame`
/// turns global coordinates into NED; `stack` gives home and the current position.
pub fn decode(cmd: &Cmd, frame: &LocalFrame, stack: &FlightStack) -> Result<Action, MavResult> {
    let p = cmd.p;
    let denied = Err(MavResult::MAV_RESULT_DENIED);
    match cmd.command {
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
            if p[0] == 1.0 {
                Ok(Action::Nav(NavCommand::Basic(Command::Arm)))
            } else if p[0] == 0.0 {
                Ok(Action::Nav(NavCommand::Basic(Command::Disarm {
                    force: p[1] == FORCE_DISARM_MAGIC,
                })))
            } else {
                denied
            }
        }
        MavCmd::MAV_CMD_DO_SET_MODE => {
            // Only the custom-mode bit matters (pymavlink sends 29, MAVSDK 1 | 128).
            if (p[0] as u32) & 1 == 0 {
                return denied;
            }
            match telemetry::mode_from_px4(p[1] as u32, p[2] as u32) {
                Some(mode) => Ok(Action::Nav(NavCommand::SetMode(mode))),
                None => denied,
            }
        }
        MavCmd::MAV_CMD_MISSION_START => {
            let first = (p[0].is_finite() && p[0] >= 0.0).then_some(p[0] as u16);
            Ok(Action::Nav(NavCommand::StartMission { first }))
        }
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT => {
            if !(p[0].is_finite() && p[0] >= 0.0) {
                return denied;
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
        MavCmd::MAV_CMD_DO_ORBIT => {
            let radius = if p[0].is_finite() {
                f64::from(p[0])
            } else {
                1.0
            };
            if radius == 0.0 {
                return denied;
            }
            let speed = (p[1].is_finite() && p[1] != 0.0).then(|| f64::from(p[1].abs()));
            let turns = if p[3].is_finite() && p[3] > 0.0 {
                Some(f64::from(p[3]) / std::f64::consts::TAU)
            } else {
                None
            };
            let Some(center) = command_point(cmd, frame, stack) else {
                return denied;
            };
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
            target: command_point(cmd, frame, stack),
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
                return denied;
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
                return denied;
            };
            if !p[1].is_finite() {
                return denied;
            }
            Ok(Action::SetInterval {
                stream,
                interval_us: p[1],
            })
        }
        MavCmd::MAV_CMD_INJECT_FAILURE => Ok(Action::InjectFailure(p)),
        _ => Err(MavResult::MAV_RESULT_UNSUPPORTED),
    }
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
pub fn inject_failure(
    p: [f32; 4],
    stack: &mut FlightStack,
    mut text: impl FnMut(&str),
) -> MavResult {
    if !stack.config().failsafe.failure_injection {
        text("failure injection is off (SYS_FAILURE_EN 0)");
        return MavResult::MAV_RESULT_DENIED;
    }
    let as_u32 =
        |v: f32| (v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= 255.0).then_some(v as u32);
    let sensor = as_u32(p[0]).and_then(Sensor::from_failure_unit);
    let mode = as_u32(p[1]).and_then(FailureMode::from_failure_type);
    let (Some(sensor), Some(mode)) = (sensor, mode) else {
        return MavResult::MAV_RESULT_UNSUPPORTED;
    };
    stack.inject_failure(sensor, mode);
    text(&format!("failure injected: {sensor:?} {mode:?}"));
    MavResult::MAV_RESULT_ACCEPTED
}

/// A refusal as a MAVLink command result.
pub fn refusal_result(r: Result<(), Refusal>) -> MavResult {
    match r {
        Ok(()) | Err(Refusal::AlreadyThere) => MavResult::MAV_RESULT_ACCEPTED,
        Err(Refusal::EstimateInvalid) => MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
        Err(
            Refusal::BadParameter
            | Refusal::NoMission
            | Refusal::NotArmed
            | Refusal::NotLanded
            | Refusal::NotFlying
            | Refusal::OutsideFence
            | Refusal::NoSetpointStream
            | Refusal::NoManualInput,
        ) => MavResult::MAV_RESULT_DENIED,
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
        let Ok(Action::Reposition { target, .. }) = decode(&cmd, &origin, &st) else {
            panic!("not a reposition");
        };
        let t = target.expect("a target");
        assert!((t.down_m.expect("an altitude") + 2.0).abs() < 1e-3, "{t:?}");
    }
}
