//! The commander: arming, take-off, hold, landing and disarm as a pure state machine on
//! simulated time. It turns commands (from a ground station, or a scripted sequence) and the
//! state estimate into a position reference and a motor policy for the flight stack.
//!
//! ```text
//!   Disarmed --Arm--> Idle (armed, on the ground, motors at idle)
//!   Idle --Takeoff(h)--> Takeoff --|alt − h| < tol--> Hold
//!   Hold | Track --track(r)--> Track (flying a reference the navigator gives each step)
//!   Track | Landing --Hold--> Hold (where the vehicle is)
//!   Takeoff | Hold | Track --Land--> Landing --touchdown--> Landed --disarm delay--> Disarmed
//!   Idle --preflight timeout--> Disarmed          any --Disarm (landed) or Kill--> Disarmed
//! ```
//! Take-off moves the altitude reference up from the ground at the take-off point at
//! `climb_speed_m_s`, speeding up and braking at `climb_accel_m_s2` so that it stops at the
//! target without a step in velocity. Landing is the paper's landing logic (`spec/control.md` §6.1): the x, y
//! and yaw references are frozen where the vehicle is, and the altitude reference ramps
//! down at `descent_speed_m_s` (0.2 m/s) to the ground. Touchdown is declared when the
//! estimated height is below `touchdown_height_m` (0.05 m) and the vertical speed below
//! `touchdown_speed_m_s`; the motors then go to their minimum. The vehicle disarms itself
//! `disarm_after_landing_s` after touchdown (PX4 `COM_DISARM_LAND`, 2 s) and
//! `disarm_preflight_s` after arming without a take-off (PX4 `COM_DISARM_PRFLT`, 10 s).

use config_loader::{ConfigError, Validator};
use serde::{Deserialize, Serialize};

use super::envelope;
use super::types::{PositionReference, VehicleState};

/// Commander settings (`[commander]` of the autopilot config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CommanderConfig {
    /// Take-off altitude when a take-off command gives none, m above the take-off point.
    pub takeoff_altitude_m: f64,
    /// Rate of the altitude reference during take-off, m/s.
    pub climb_speed_m_s: f64,
    /// Acceleration limit of the altitude reference during take-off (it speeds up and slows
    /// down smoothly, so the vehicle does not overshoot the target), m/s².
    pub climb_accel_m_s2: f64,
    /// Take-off is complete when the altitude is within this of the target (and the vertical
    /// speed below 0.1 m/s), m.
    pub takeoff_tolerance_m: f64,
    /// Rate of the altitude reference during landing, m/s (the paper's 0.2 m/s).
    pub descent_speed_m_s: f64,
    /// … while the horizontal estimate is invalid (the vehicle flies level and drifts, so it
    /// comes down faster; the envelope's descent limit is 1 m/s), m/s.
    #[serde(default = "default_blind_descent_speed")]
    pub blind_descent_speed_m_s: f64,
    /// Touchdown when the estimated height is below this, m (the paper's 0.05 m).
    pub touchdown_height_m: f64,
    /// … and the estimated vertical speed is below this, m/s.
    pub touchdown_speed_m_s: f64,
    /// Disarm this long after touchdown, s (PX4 COM_DISARM_LAND).
    pub disarm_after_landing_s: f64,
    /// Disarm this long after arming if no take-off came, s (PX4 COM_DISARM_PRFLT); 0 = never.
    pub disarm_preflight_s: f64,
    /// Highest take-off altitude accepted, m.
    pub max_altitude_m: f64,
}

fn default_blind_descent_speed() -> f64 {
    0.6
}

impl Default for CommanderConfig {
    fn default() -> Self {
        Self {
            takeoff_altitude_m: 1.0,
            climb_speed_m_s: 0.5,
            climb_accel_m_s2: 0.25,
            takeoff_tolerance_m: 0.05,
            descent_speed_m_s: 0.2,
            blind_descent_speed_m_s: default_blind_descent_speed(),
            touchdown_height_m: 0.05,
            touchdown_speed_m_s: 0.3,
            disarm_after_landing_s: 2.0,
            disarm_preflight_s: 10.0,
            max_altitude_m: 10.0,
        }
    }
}

impl CommanderConfig {
    /// Range checks; `path` names the origin in errors.
    pub fn validate(&self, path: &std::path::Path) -> Result<(), ConfigError> {
        let v = Validator::new(path);
        v.positive("commander.takeoff_altitude_m", self.takeoff_altitude_m)?;
        v.positive("commander.climb_speed_m_s", self.climb_speed_m_s)?;
        v.positive("commander.climb_accel_m_s2", self.climb_accel_m_s2)?;
        v.positive("commander.takeoff_tolerance_m", self.takeoff_tolerance_m)?;
        v.positive("commander.descent_speed_m_s", self.descent_speed_m_s)?;
        v.within(
            "commander.blind_descent_speed_m_s",
            self.blind_descent_speed_m_s,
            0.05,
            1.0,
        )?;
        v.positive("commander.touchdown_height_m", self.touchdown_height_m)?;
        v.positive("commander.touchdown_speed_m_s", self.touchdown_speed_m_s)?;
        v.non_negative(
            "commander.disarm_after_landing_s",
            self.disarm_after_landing_s,
        )?;
        v.non_negative("commander.disarm_preflight_s", self.disarm_preflight_s)?;
        v.positive("commander.max_altitude_m", self.max_altitude_m)?;
        // Within the flight envelope (`flight::envelope`): a configuration may tighten it.
        for (key, value, most) in [
            (
                "commander.max_altitude_m",
                self.max_altitude_m,
                envelope::MAX_HEIGHT_M,
            ),
            (
                "commander.climb_speed_m_s",
                self.climb_speed_m_s,
                envelope::MAX_CLIMB_M_S,
            ),
            (
                "commander.descent_speed_m_s",
                self.descent_speed_m_s,
                envelope::MAX_DESCENT_M_S,
            ),
        ] {
            v.within(key, value, 0.0, most)?;
        }
        if self.takeoff_altitude_m > self.max_altitude_m {
            return Err(v.fail(
                "commander.takeoff_altitude_m",
                "must not exceed commander.max_altitude_m",
            ));
        }
        Ok(())
    }
}

/// What a ground station or a script asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Arm the motors (only on the ground, with a valid estimate).
    Arm,
    /// Disarm; `force` disarms in the air too (MAVLink's 21196 "kill").
    Disarm {
        /// Disarm even in flight.
        force: bool,
    },
    /// Take off to `altitude_m` above the take-off point, or the configured default.
    Takeoff {
        /// Target altitude, m above the take-off point.
        altitude_m: Option<f64>,
    },
    /// Land where the vehicle is.
    Land,
    /// Stop and hold the position where the vehicle is (in flight).
    Hold,
}

/// What [`takeoff_altitude`] did to a requested take-off altitude.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TakeoffNote {
    /// None was given: the minimum (`MIS_TAKEOFF_ALT`) is used.
    Default,
    /// The request was more than 0.1 m below the minimum: raised to it.
    Raised,
}

/// PX4's take-off altitude rule (its navigator's take-off mode): `MIS_TAKEOFF_ALT`
/// (`min_m`, m above the take-off point) is the lowest take-off; a request below it (below
/// home too) is raised to it, and none given means it. Returns the altitude to climb to, m
/// above the take-off point, and what was done (PX4 tells the operator "Using minimum
/// takeoff altitude", as info for none given, as critical for a request raised by more
/// than 0.1 m). A non-finite request is returned as it is, for the commander to refuse.
pub fn takeoff_altitude(requested_m: Option<f64>, min_m: f64) -> (f64, Option<TakeoffNote>) {
    match requested_m {
        None => (min_m, Some(TakeoffNote::Default)),
        Some(a) if !a.is_finite() || a >= min_m => (a, None),
        Some(a) if a < min_m - 0.1 => (min_m, Some(TakeoffNote::Raised)),
        Some(_) => (min_m, None),
    }
}

/// Why a command was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// Already in the requested state (answered as accepted by the link: idempotent).
    #[error("already in that state")]
    AlreadyThere,
    /// Must be armed first.
    #[error("not armed")]
    NotArmed,
    /// Must be on the ground.
    #[error("not on the ground")]
    NotLanded,
    /// Must be flying.
    #[error("not flying")]
    NotFlying,
    /// The estimator is not ready (pre-arm check).
    #[error("state estimate not valid")]
    EstimateInvalid,
    /// A parameter is out of range (e.g. take-off altitude).
    #[error("parameter out of range")]
    BadParameter,
    /// Mission mode without a mission.
    #[error("no mission uploaded")]
    NoMission,
    /// The target lies outside the geofence.
    #[error("outside the geofence")]
    OutsideFence,
    /// Offboard without a live setpoint stream (no valid setpoint in the last 0.5 s).
    #[error("no offboard setpoint stream")]
    NoSetpointStream,
    /// A manual mode (or arming in one) without live manual control input.
    #[error("no manual control input")]
    NoManualInput,
}

/// The commander's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phase {
    /// Motors off.
    Disarmed,
    /// Armed on the ground, motors at idle.
    Idle,
    /// Climbing to the target altitude.
    Takeoff,
    /// Holding position.
    Hold,
    /// Flying a reference given each step by the navigator (missions, orbits, returns).
    Track,
    /// Descending with the paper's landing logic.
    Landing,
    /// On the ground after touchdown, motors at minimum, waiting to disarm.
    Landed,
}

impl Phase {
    /// True while the motors may spin.
    pub fn is_armed(self) -> bool {
        !matches!(self, Phase::Disarmed)
    }

    /// True while the controllers fly the vehicle.
    pub fn is_flying(self) -> bool {
        matches!(
            self,
            Phase::Takeoff | Phase::Hold | Phase::Track | Phase::Landing
        )
    }

    /// True when [`Commander::track`] takes a reference in this phase (in flight, after
    /// the take-off has completed).
    pub fn accepts_track(self) -> bool {
        matches!(self, Phase::Hold | Phase::Track | Phase::Landing)
    }
}

/// What the navigator reads of the commander: a copy taken before the navigator runs, so
/// the navigator never holds the commander itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommanderView {
    /// The commander's phase.
    pub phase: Phase,
    /// The reference it flies (meaningful while flying).
    pub reference: PositionReference,
}

impl CommanderView {
    /// The view after [`Commander::track`]`(reference)`: the same rule, so a navigator that
    /// tracks and then reads the view sees what the commander will do.
    pub fn after_track(self, reference: PositionReference) -> Self {
        if self.phase.accepts_track() {
            Self {
                phase: Phase::Track,
                reference,
            }
        } else {
            self
        }
    }
}

/// What the flight stack should do this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotorPolicy {
    /// All motors at zero.
    Off,
    /// All motors at their minimum (idle).
    Idle,
    /// Fly towards the reference with the control law.
    Fly(PositionReference),
}

/// The commander.
#[derive(Debug, Clone)]
pub struct Commander {
    config: CommanderConfig,
    phase: Phase,
    /// Simulated time the current phase began, s.
    phase_start_s: f64,
    /// Latest simulated time seen, s.
    now_s: f64,
    /// Reference being flown (hold point, ramps).
    reference: PositionReference,
    /// Target altitude of the take-off (positive up, m above the take-off point).
    takeoff_target_alt_m: f64,
    /// Ground level at take-off, NED z, m.
    ground_z_ned_m: f64,
    /// Set when a new flight begins: the flight stack resets the control law.
    flight_started: bool,
    /// The horizontal estimate is invalid: landings descend at the blind speed.
    blind: bool,
}

impl Commander {
    /// A disarmed commander.
    pub fn new(config: CommanderConfig) -> Self {
        Self {
            config,
            phase: Phase::Disarmed,
            phase_start_s: 0.0,
            now_s: 0.0,
            reference: PositionReference::default(),
            takeoff_target_alt_m: 0.0,
            ground_z_ned_m: 0.0,
            flight_started: false,
            blind: false,
        }
    }

    /// Tell the commander whether the horizontal estimate is valid (the flight stack does,
    /// every step); without it a landing comes down at `blind_descent_speed_m_s`.
    pub fn set_blind(&mut self, blind: bool) {
        self.blind = blind;
    }

    /// The settings.
    pub fn config(&self) -> &CommanderConfig {
        &self.config
    }

    /// The current phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// True when the vehicle rests on the ground (disarmed, idle or landed).
    pub fn on_ground(&self) -> bool {
        matches!(self.phase, Phase::Disarmed | Phase::Idle | Phase::Landed)
    }

    /// The reference flown (meaningful while flying).
    pub fn reference(&self) -> &PositionReference {
        &self.reference
    }

    /// The phase and reference, for the navigator.
    pub fn view(&self) -> CommanderView {
        CommanderView {
            phase: self.phase,
            reference: self.reference,
        }
    }

    /// True once after a take-off began: the caller resets its control law.
    pub fn take_flight_started(&mut self) -> bool {
        std::mem::take(&mut self.flight_started)
    }

    fn enter(&mut self, phase: Phase) {
        self.phase = phase;
        self.phase_start_s = self.now_s;
    }

    /// Handle a command against the latest estimate. `estimate_valid` is the pre-arm check.
    pub fn command(
        &mut self,
        cmd: Command,
        state: &VehicleState,
        estimate_valid: bool,
    ) -> Result<(), Refusal> {
        match cmd {
            Command::Arm => match self.phase {
                Phase::Disarmed if !estimate_valid => Err(Refusal::EstimateInvalid),
                Phase::Disarmed => {
                    self.enter(Phase::Idle);
                    Ok(())
                }
                _ => Err(Refusal::AlreadyThere),
            },
            Command::Disarm { force } => match self.phase {
                Phase::Disarmed => Err(Refusal::AlreadyThere),
                Phase::Idle | Phase::Landed => {
                    self.enter(Phase::Disarmed);
                    Ok(())
                }
                _ if force => {
                    self.enter(Phase::Disarmed);
                    Ok(())
                }
                _ => Err(Refusal::NotLanded),
            },
            Command::Takeoff { altitude_m } => {
                let alt = altitude_m.unwrap_or(self.config.takeoff_altitude_m);
                if !(alt.is_finite() && alt > 0.0 && alt <= self.config.max_altitude_m) {
                    return Err(Refusal::BadParameter);
                }
                match self.phase {
                    Phase::Disarmed => Err(Refusal::NotArmed),
                    Phase::Idle | Phase::Landed => {
                        self.ground_z_ned_m = state.pos_ned_m[2];
                        self.takeoff_target_alt_m = alt;
                        self.reference = PositionReference {
                            pos_ned_m: state.pos_ned_m,
                            yaw_rad: state.euler_rad[2],
                            ..PositionReference::default()
                        };
                        self.flight_started = true;
                        self.enter(Phase::Takeoff);
                        Ok(())
                    }
                    Phase::Takeoff => Err(Refusal::AlreadyThere),
                    Phase::Hold | Phase::Track | Phase::Landing => Err(Refusal::NotLanded),
                }
            }
            Command::Land => match self.phase {
                Phase::Takeoff | Phase::Hold | Phase::Track => {
                    self.reference.pos_ned_m[0] = state.pos_ned_m[0];
                    self.reference.pos_ned_m[1] = state.pos_ned_m[1];
                    self.reference.pos_ned_m[2] = state.pos_ned_m[2].min(self.ground_z_ned_m);
                    self.reference.vel_ned_m_s = [0.0; 3];
                    self.reference.acc_ned_m_s2 = [0.0; 3];
                    self.reference.attitude = None;
                    self.enter(Phase::Landing);
                    Ok(())
                }
                Phase::Landing | Phase::Landed => Err(Refusal::AlreadyThere),
                Phase::Disarmed | Phase::Idle => Err(Refusal::NotFlying),
            },
            Command::Hold => match self.phase {
                Phase::Track | Phase::Landing => {
                    self.reference = PositionReference {
                        pos_ned_m: [
                            state.pos_ned_m[0],
                            state.pos_ned_m[1],
                            self.reference.pos_ned_m[2],
                        ],
                        yaw_rad: self.reference.yaw_rad,
                        ..PositionReference::default()
                    };
                    self.enter(Phase::Hold);
                    Ok(())
                }
                Phase::Hold | Phase::Takeoff => Err(Refusal::AlreadyThere),
                Phase::Disarmed | Phase::Idle | Phase::Landed => Err(Refusal::NotFlying),
            },
        }
    }

    /// Fly `reference` from the next step on (the navigator calls this every step while it
    /// guides). Only in flight, after the take-off has completed.
    pub fn track(&mut self, reference: PositionReference) -> Result<(), Refusal> {
        if !self.phase.accepts_track() {
            return Err(Refusal::NotFlying);
        }
        if self.phase != Phase::Track {
            self.enter(Phase::Track);
        }
        self.reference = reference;
        Ok(())
    }

    /// Replace the settings (a parameter changed); the phase and reference are kept.
    pub fn set_config(&mut self, config: CommanderConfig) {
        self.config = config;
    }

    /// Ground level at the last take-off, NED z, m.
    pub fn ground_z_ned_m(&self) -> f64 {
        self.ground_z_ned_m
    }

    /// Advance to simulated time `now_s` (s) with the latest estimate; returns what the
    /// motors should do this step.
    pub fn update(&mut self, now_s: f64, state: &VehicleState) -> MotorPolicy {
        let dt = (now_s - self.now_s).max(0.0);
        self.now_s = now_s;
        let in_phase_s = now_s - self.phase_start_s;
        let c = self.config;
        match self.phase {
            Phase::Disarmed => MotorPolicy::Off,
            Phase::Idle => {
                if c.disarm_preflight_s > 0.0 && in_phase_s >= c.disarm_preflight_s {
                    self.enter(Phase::Disarmed);
                    MotorPolicy::Off
                } else {
                    MotorPolicy::Idle
                }
            }
            Phase::Takeoff => {
                let target_z = self.ground_z_ned_m - self.takeoff_target_alt_m;
                let r = &mut self.reference;
                let remaining = r.pos_ned_m[2] - target_z;
                // Climb rate: accelerate at a, cruise at the climb speed, and brake so as to
                // stop at the target (v² = 2·a·remaining).
                let prev_up = -r.vel_ned_m_s[2];
                let up = (prev_up + c.climb_accel_m_s2 * dt)
                    .min(c.climb_speed_m_s)
                    .min((2.0 * c.climb_accel_m_s2 * remaining.max(0.0)).sqrt());
                let step = up * dt;
                if remaining > step && up > 1e-4 {
                    let new_up = up.min((2.0 * c.climb_accel_m_s2 * (remaining - step)).sqrt());
                    r.pos_ned_m[2] -= step;
                    r.vel_ned_m_s[2] = -new_up;
                    r.acc_ned_m_s2[2] = -(new_up - prev_up) / dt.max(1e-6);
                } else {
                    r.pos_ned_m[2] = target_z;
                    r.vel_ned_m_s[2] = 0.0;
                    r.acc_ned_m_s2[2] = 0.0;
                }
                if r.pos_ned_m[2] == target_z
                    && (state.pos_ned_m[2] - target_z).abs() < c.takeoff_tolerance_m
                    && state.vel_ned_m_s[2].abs() < 0.1
                {
                    self.enter(Phase::Hold);
                }
                MotorPolicy::Fly(self.reference)
            }
            Phase::Hold | Phase::Track => MotorPolicy::Fly(self.reference),
            Phase::Landing => {
                // Blind, the descent speeds up at the climb's acceleration: a step to the
                // faster speed would overshoot it on the barometer's height.
                let (speed, accel) = if self.blind {
                    let now = self.reference.vel_ned_m_s[2].max(0.0);
                    let speed = (now + c.climb_accel_m_s2 * dt).min(c.blind_descent_speed_m_s);
                    (speed, (speed - now) / dt.max(1e-6))
                } else {
                    (c.descent_speed_m_s, self.reference.acc_ned_m_s2[2])
                };
                let z = self.reference.pos_ned_m[2] + speed * dt;
                if z < self.ground_z_ned_m {
                    self.reference.pos_ned_m[2] = z;
                    self.reference.vel_ned_m_s[2] = speed;
                    self.reference.acc_ned_m_s2[2] = accel;
                } else {
                    self.reference.pos_ned_m[2] = self.ground_z_ned_m;
                    self.reference.vel_ned_m_s[2] = 0.0;
                    if self.blind {
                        self.reference.acc_ned_m_s2[2] = 0.0;
                    }
                }
                let height = self.ground_z_ned_m - state.pos_ned_m[2];
                if height < c.touchdown_height_m
                    && state.vel_ned_m_s[2].abs() < c.touchdown_speed_m_s
                {
                    self.enter(Phase::Landed);
                    MotorPolicy::Idle
                } else {
                    MotorPolicy::Fly(self.reference)
                }
            }
            Phase::Landed => {
                if in_phase_s >= c.disarm_after_landing_s {
                    self.enter(Phase::Disarmed);
                    MotorPolicy::Off
                } else {
                    MotorPolicy::Idle
                }
            }
        }
    }
}

/// A scripted flight on simulated time: arm at `arm_at_s`, take off to `altitude_m`, hold
/// `hold_s` after the take-off completes, then land (the vehicle disarms itself).
/// Used for headless runs, benchmarks and determinism checks without a ground station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoFlight {
    /// When to arm, s of simulated time.
    pub arm_at_s: f64,
    /// Take-off altitude, m.
    pub altitude_m: f64,
    /// Hold time once the take-off is complete, s.
    pub hold_s: f64,
}

/// Where an [`AutoFlight`] is.
#[derive(Debug, Clone, Copy, PartialEq)]
enum AutoStage {
    WaitArm,
    WaitHold,
    Holding { since_s: f64 },
    Done,
}

/// Runs an [`AutoFlight`] against a commander.
#[derive(Debug, Clone)]
pub struct AutoPilotScript {
    plan: AutoFlight,
    stage: AutoStage,
}

impl AutoPilotScript {
    /// A script that has not started.
    pub fn new(plan: AutoFlight) -> Self {
        Self {
            plan,
            stage: AutoStage::WaitArm,
        }
    }

    /// True when the landing command has been given.
    pub fn is_done(&self) -> bool {
        self.stage == AutoStage::Done
    }

    /// The commands due at `now_s` given the commander's phase.
    pub fn due(&mut self, now_s: f64, phase: Phase) -> Vec<Command> {
        match self.stage {
            AutoStage::WaitArm if now_s >= self.plan.arm_at_s => {
                self.stage = AutoStage::WaitHold;
                vec![
                    Command::Arm,
                    Command::Takeoff {
                        altitude_m: Some(self.plan.altitude_m),
                    },
                ]
            }
            AutoStage::WaitHold if phase == Phase::Hold => {
                self.stage = AutoStage::Holding { since_s: now_s };
                Vec::new()
            }
            AutoStage::Holding { since_s } if now_s - since_s >= self.plan.hold_s => {
                self.stage = AutoStage::Done;
                vec![Command::Land]
            }
            _ => Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(z: f64, vz: f64) -> VehicleState {
        VehicleState {
            pos_ned_m: [0.3, -0.2, z],
            vel_ned_m_s: [0.0, 0.0, vz],
            ..VehicleState::default()
        }
    }

    #[test]
    fn arming_needs_a_valid_estimate_and_takeoff_needs_arming() {
        let mut c = Commander::new(CommanderConfig::default());
        let s = at(0.0, 0.0);
        assert_eq!(
            c.command(Command::Takeoff { altitude_m: None }, &s, true),
            Err(Refusal::NotArmed)
        );
        assert_eq!(
            c.command(Command::Arm, &s, false),
            Err(Refusal::EstimateInvalid)
        );
        assert_eq!(c.command(Command::Arm, &s, true), Ok(()));
        assert_eq!(
            c.command(Command::Arm, &s, true),
            Err(Refusal::AlreadyThere)
        );
        assert_eq!(c.phase(), Phase::Idle);
        assert_eq!(c.update(0.005, &s), MotorPolicy::Idle);
    }

    #[test]
    fn takeoff_ramps_the_altitude_reference_at_the_climb_speed_and_switches_to_hold() {
        let mut c = Commander::new(CommanderConfig::default());
        let s = at(0.0, 0.0);
        c.command(Command::Arm, &s, true).unwrap();
        c.command(
            Command::Takeoff {
                altitude_m: Some(1.0),
            },
            &s,
            true,
        )
        .unwrap();
        assert!(c.take_flight_started());
        assert!(!c.take_flight_started());
        let mut t = 0.0;
        for _ in 0..200 {
            t += 0.005;
            c.update(t, &s);
        }
        // 1 s accelerating at 0.25 m/s²: 0.125 m up, climbing at 0.25 m/s.
        assert!(
            (c.reference().pos_ned_m[2] + 0.125).abs() < 0.01,
            "{:?}",
            c.reference()
        );
        assert!((c.reference().vel_ned_m_s[2] + 0.25).abs() < 1e-9);
        assert_eq!(c.reference().pos_ned_m[0], 0.3);
        let mut fastest_braking = 0.0f64;
        for _ in 0..800 {
            t += 0.005;
            c.update(t, &s);
            fastest_braking = fastest_braking.max(c.reference().acc_ned_m_s2[2]);
        }
        assert_eq!(c.reference().pos_ned_m[2], -1.0);
        assert_eq!(c.reference().vel_ned_m_s[2], 0.0);
        // The braking limit, within the discretisation of the last steps before the stop.
        assert!(fastest_braking <= 0.5, "braking {fastest_braking} m/s^2");
        assert_eq!(
            c.phase(),
            Phase::Takeoff,
            "not there yet: vehicle still at 0"
        );
        c.update(t + 0.005, &at(-0.97, -0.3));
        assert_eq!(c.phase(), Phase::Takeoff, "still climbing fast");
        c.update(t + 0.01, &at(-0.97, 0.0));
        assert_eq!(c.phase(), Phase::Hold);
    }

    #[test]
    fn landing_freezes_xy_descends_at_0_2_m_s_detects_touchdown_and_disarms_after_2_s() {
        let mut c = Commander::new(CommanderConfig::default());
        let ground = at(0.0, 0.0);
        c.command(Command::Arm, &ground, true).unwrap();
        c.command(
            Command::Takeoff {
                altitude_m: Some(1.0),
            },
            &ground,
            true,
        )
        .unwrap();
        let mut t = 0.0;
        let air = VehicleState {
            pos_ned_m: [0.5, 0.1, -1.0],
            ..VehicleState::default()
        };
        for _ in 0..1000 {
            t += 0.005;
            c.update(t, &air);
        }
        assert_eq!(c.phase(), Phase::Hold);
        c.command(Command::Land, &air, true).unwrap();
        for _ in 0..200 {
            t += 0.005;
            c.update(t, &air);
        }
        let r = *c.reference();
        assert_eq!([r.pos_ned_m[0], r.pos_ned_m[1]], [0.5, 0.1]);
        assert!(
            (r.pos_ned_m[2] + 0.8).abs() < 1e-9,
            "z_ref {}",
            r.pos_ned_m[2]
        );
        assert_eq!(
            c.command(Command::Disarm { force: false }, &air, true),
            Err(Refusal::NotLanded)
        );
        // Touchdown: 4 cm high, slow.
        assert_eq!(c.update(t + 0.005, &at(-0.04, 0.1)), MotorPolicy::Idle);
        assert_eq!(c.phase(), Phase::Landed);
        t += 0.005;
        c.update(t + 1.9, &ground);
        assert_eq!(c.phase(), Phase::Landed);
        assert_eq!(c.update(t + 2.01, &ground), MotorPolicy::Off);
        assert_eq!(c.phase(), Phase::Disarmed);
    }

    #[test]
    fn idle_without_takeoff_disarms_after_the_preflight_timeout_and_kill_disarms_in_flight() {
        let mut c = Commander::new(CommanderConfig::default());
        let s = at(0.0, 0.0);
        c.command(Command::Arm, &s, true).unwrap();
        c.update(9.9, &s);
        assert_eq!(c.phase(), Phase::Idle);
        c.update(10.01, &s);
        assert_eq!(c.phase(), Phase::Disarmed);
        c.command(Command::Arm, &s, true).unwrap();
        c.command(
            Command::Takeoff {
                altitude_m: Some(2.0),
            },
            &s,
            true,
        )
        .unwrap();
        assert_eq!(c.command(Command::Disarm { force: true }, &s, true), Ok(()));
        assert_eq!(c.phase(), Phase::Disarmed);
    }

    #[test]
    fn mis_takeoff_alt_is_the_lowest_take_off_and_none_given_means_it() {
        assert_eq!(
            takeoff_altitude(None, 1.0),
            (1.0, Some(TakeoffNote::Default))
        );
        assert_eq!(takeoff_altitude(Some(2.5), 1.0), (2.5, None));
        assert_eq!(takeoff_altitude(Some(1.0), 1.0), (1.0, None));
        // Within 10 cm below: raised without a word, as PX4.
        assert_eq!(takeoff_altitude(Some(0.95), 1.0), (1.0, None));
        assert_eq!(
            takeoff_altitude(Some(-487.0), 1.0),
            (1.0, Some(TakeoffNote::Raised))
        );
        let (nan, note) = takeoff_altitude(Some(f64::NAN), 1.0);
        assert!(
            nan.is_nan() && note.is_none(),
            "left for the commander to refuse"
        );
    }

    #[test]
    fn takeoff_altitude_out_of_range_is_refused() {
        let mut c = Commander::new(CommanderConfig::default());
        let s = at(0.0, 0.0);
        c.command(Command::Arm, &s, true).unwrap();
        for bad in [-1.0, 0.0, 50.0, f64::NAN] {
            assert_eq!(
                c.command(
                    Command::Takeoff {
                        altitude_m: Some(bad)
                    },
                    &s,
                    true
                ),
                Err(Refusal::BadParameter)
            );
        }
        assert_eq!(c.phase(), Phase::Idle);
    }

    #[test]
    fn auto_flight_arms_takes_off_holds_and_lands_on_simulated_time() {
        let mut script = AutoPilotScript::new(AutoFlight {
            arm_at_s: 1.0,
            altitude_m: 1.0,
            hold_s: 10.0,
        });
        assert!(script.due(0.5, Phase::Disarmed).is_empty());
        assert_eq!(script.due(1.0, Phase::Disarmed).len(), 2);
        assert!(script.due(3.0, Phase::Takeoff).is_empty());
        assert!(script.due(4.0, Phase::Hold).is_empty());
        assert!(script.due(13.9, Phase::Hold).is_empty());
        assert_eq!(script.due(14.0, Phase::Hold), vec![Command::Land]);
        assert!(script.is_done());
    }
}
