//! The flight stack: estimator → commander → control law → mixer, stepped once per sensor
//! frame on simulated time. The autopilot process steps it for each `HIL_SENSOR`, and the
//! in-process harness (`sitl::harness`) steps the same code, so a SITL flight and an
//! in-process flight run one implementation.
//!
//! `FlightStack::step(sensors, now)` never reads a clock: `now` is the frame's simulated
//! time, and `dt` is the difference to the previous frame.

use std::path::{Path, PathBuf};

use config_loader::{ConfigError, Validator, load_toml};
use serde::{Deserialize, Serialize};

use super::battery::{Battery, BatteryModel, BatteryState};
use super::commander::{
    Command, Commander, CommanderConfig, MotorPolicy, Phase, Refusal, TakeoffNote, takeoff_altitude,
};
use super::control::mixer::Mixer;
use super::control::{Controller, ControllerConfig, ControllerKind};
use super::envelope::Envelope;
use super::estimation::{Estimate, Estimator, EstimatorConfig};
use super::failsafe::{self, Action, FailsafeConfig, Monitor, Observation};
use super::geofence::Geofence;
use super::guidance::{GuidanceConfig, HomeConfig};
use super::injection::{Injection, Mode as FailureMode, Sensor};
use super::journal::{Journal, Record};
use super::manual::Sticks;
use super::navigator::{
    MissionItem, MissionState, Mode, NavCommand, NavEvent, NavOutput, Navigator, Severity,
};
use super::nominal::NominalModel;

/// The state the ground-station links tell at once when it changes (a HEARTBEAT on a mode,
/// arming or failsafe change, MISSION_CURRENT, EXTENDED_SYS_STATE, HOME_POSITION) and
/// whether events (STATUSTEXT, MISSION_ITEM_REACHED) wait: the lockstep loop wakes the links
/// when it differs from the last step's or events wait, so the links need not poll the
/// stack between their due messages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkWatch {
    phase: Phase,
    mode: Mode,
    mission_state: MissionState,
    mission_current: u16,
    home_ned_m: [f64; 3],
    failsafes: failsafe::Active,
    failsafe_action: Option<Action>,
    /// Events wait for [`FlightStack::take_events`].
    pub events_waiting: bool,
}
use super::offboard::{self, AttitudeTarget, LocalFrame, LocalTarget, ProofOfLife, Rejection};
use super::readings::Readings;
use super::sensors::SensorFrame;
use super::types::{PositionReference, VehicleState};

/// The nominal control period, s (the paper's Ts); used for the first frame's dt.
pub const NOMINAL_PERIOD_S: f64 = 0.005;

/// The autopilot's configuration file (`config/autopilot/mambo.toml`).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutopilotFile {
    /// Control law: "apid", "sta" or "tanh".
    pub controller: ControllerKind,
    /// The law's parameter set, relative to this file's folder.
    pub params: PathBuf,
    /// The nominal airframe model, relative to this file's folder.
    pub nominal: PathBuf,
    /// Commander settings.
    #[serde(default)]
    pub commander: CommanderConfig,
    /// Estimator settings.
    #[serde(default)]
    pub estimator: EstimatorConfig,
    /// Guidance settings.
    #[serde(default)]
    pub guidance: GuidanceConfig,
    /// Failsafe settings.
    #[serde(default)]
    pub failsafe: FailsafeConfig,
    /// Where the local origin is on the Earth.
    #[serde(default)]
    pub home: HomeConfig,
    /// The APID's σ-modification in flight, 1/s: replaces the parameter set's
    /// `apid.leakage_1_s` (whose default, 0, is the paper's law). None = the set's value.
    #[serde(default)]
    pub apid_leakage_1_s: Option<f64>,
}

/// Everything the stack needs, loaded and validated.
#[derive(Debug, Clone)]
pub struct StackConfig {
    /// Control law.
    pub controller: ControllerKind,
    /// Its parameters.
    pub controller_config: ControllerConfig,
    /// The nominal airframe model (controllers and mixer).
    pub nominal: NominalModel,
    /// Commander settings.
    pub commander: CommanderConfig,
    /// Estimator settings.
    pub estimator: EstimatorConfig,
    /// Guidance settings.
    pub guidance: GuidanceConfig,
    /// Failsafe settings.
    pub failsafe: FailsafeConfig,
    /// Where the local origin is on the Earth.
    pub home: HomeConfig,
}

impl StackConfig {
    /// Load `path` and the files it names.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file: AutopilotFile = load_toml(path)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut controller_config = ControllerConfig::load(&dir.join(&file.params))?;
        if let Some(leak) = file.apid_leakage_1_s {
            controller_config.apid.leakage_1_s = leak;
            controller_config.validate(path)?;
        }
        let nominal = NominalModel::load(&dir.join(&file.nominal))?;
        file.commander.validate(path)?;
        file.estimator.validate(path)?;
        file.guidance.validate(path)?;
        file.failsafe.validate(path)?;
        file.home.validate(path)?;
        if nominal.limits.is_none() {
            return Err(Validator::new(path).fail(
                "nominal",
                "names a model without [limits]; the Mambo stack needs its thrust limits",
            ));
        }
        Ok(Self {
            controller: file.controller,
            controller_config,
            nominal,
            commander: file.commander,
            estimator: file.estimator,
            guidance: file.guidance,
            failsafe: file.failsafe,
            home: file.home,
        })
    }
}

/// What the stack reports after each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    /// Simulated time of the step, µs.
    pub time_us: u64,
    /// The commander's phase.
    pub phase: Phase,
    /// The navigator's mode.
    pub mode: Mode,
    /// The state estimate.
    pub estimate: Estimate,
    /// The reference flown this step (None on the ground).
    pub reference: Option<PositionReference>,
    /// U1..U4 of the control law this step (zeros on the ground).
    pub u: [f64; 4],
    /// The attitude reference of this step (φd, θd of Eq. 12, ψd), rad; None on the ground.
    pub att_ref_rad: Option<[f64; 3]>,
    /// True when the mixer could not meet U within the rotor limits.
    pub saturated: bool,
    /// The battery estimate.
    pub battery: BatteryState,
    /// The failsafes whose condition holds.
    pub failsafes: failsafe::Active,
}

/// The output of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StackOutput {
    /// Normalised motor commands 0..1, Parrot rotor order.
    pub motor_cmd: [f64; 4],
    /// The status after the step.
    pub status: Status,
}

/// Eq. 12's roll and pitch references change at no more than this, rad/s [E]
/// ([`Controller::set_tilt_rate_limit`]).
const TILT_RATE_LIMIT_RAD_S: f64 = 2.0;

/// An Offboard rejection is said again only after this long, s.
const REJECTION_REPEAT_S: f64 = 10.0;

/// The flight stack.
#[derive(Debug, Clone)]
pub struct FlightStack {
    config: StackConfig,
    estimator: Estimator,
    commander: Commander,
    navigator: Navigator,
    battery: Battery,
    controller: Controller,
    mixer: Mixer,
    idle_cmd: f64,
    last_time_us: Option<u64>,
    last: Option<Status>,
    failsafes: Monitor,
    injection: Injection,
    /// Simulated time of the last ground-station heartbeat, s.
    gcs_heartbeat_s: Option<f64>,
    /// Failsafe messages not yet taken by the links.
    events: Vec<NavEvent>,
    /// The Offboard setpoint stream's proof of life.
    offboard_life: ProofOfLife,
    /// Offboard rejections said, with when (s): each is said at most once per
    /// [`REJECTION_REPEAT_S`].
    offboard_said: Vec<(String, f64)>,
    /// The manual-control stream's proof of life.
    manual_life: ProofOfLife,
    /// What the links did, for the flight log.
    journal: Journal,
    /// The flight log being written, relative to the log folder (`YYYY-MM-DD/HH_MM_SS.ulg`).
    flight_log: Option<String>,
    /// The fence plan's zones (checked with the simple fence).
    geofence: Geofence,
    /// The raw samples and motor commands of the last steps (for telemetry).
    readings: Readings,
    /// Home as DO_SET_HOME put it (NED, m): kept when the vehicle arms (PX4's manual home).
    manual_home: Option<[f64; 3]>,
}

fn battery_model(config: &StackConfig) -> BatteryModel {
    BatteryModel {
        capacity_ah: config.failsafe.battery_capacity_mah / 1000.0,
        ..BatteryModel::default()
    }
}

impl FlightStack {
    /// A disarmed stack on the ground.
    pub fn new(config: StackConfig) -> Self {
        let idle_cmd =
            (config.nominal.rotor_thrust_min_n / config.nominal.rotor_thrust_max_n).clamp(0.0, 1.0);
        Self {
            estimator: Estimator::new(config.estimator),
            commander: Commander::new(config.commander),
            navigator: Navigator::new(config.guidance),
            battery: Battery::new(battery_model(&config)),
            controller: Controller::new(
                config.controller,
                &config.controller_config,
                config.nominal,
            ),
            mixer: Mixer::new(&config.nominal),
            idle_cmd,
            last_time_us: None,
            last: None,
            failsafes: Monitor::new(config.failsafe),
            injection: Injection::default(),
            gcs_heartbeat_s: None,
            events: Vec::new(),
            offboard_life: ProofOfLife::default(),
            offboard_said: Vec::new(),
            manual_life: ProofOfLife::default(),
            journal: Journal::default(),
            flight_log: None,
            geofence: Geofence::default(),
            readings: Readings::default(),
            manual_home: None,
            config,
        }
        .with_thrust_model()
    }

    fn with_thrust_model(mut self) -> Self {
        let n = &self.config.nominal;
        self.navigator
            .set_thrust_model(n.full_thrust_n(), n.hover_thrust());
        self
    }

    /// Note `record` in the journal of the flight log, at the time of the last step.
    pub fn journal(&mut self, record: Record) {
        let t = self.last_time_us.unwrap_or(0);
        self.journal.push(t, record);
    }

    /// Take the journal's records and the count of those lost ([`Journal::take`]).
    pub fn take_journal(&mut self) -> (Vec<(u64, Record)>, u64) {
        self.journal.take()
    }

    /// The flight log being written now (`YYYY-MM-DD/HH_MM_SS.ulg` in the log folder), set by
    /// the recorder at arming and cleared at disarming: log erasure spares it.
    pub fn set_flight_log(&mut self, name: Option<String>) {
        self.flight_log = name;
    }

    /// The flight log being written now ([`FlightStack::set_flight_log`]).
    pub fn flight_log(&self) -> Option<&str> {
        self.flight_log.as_deref()
    }

    /// Items in the mission flown.
    pub fn mission_len(&self) -> usize {
        self.navigator.mission_len()
    }

    /// The configuration.
    pub fn config(&self) -> &StackConfig {
        &self.config
    }

    /// The commander's phase.
    pub fn phase(&self) -> Phase {
        self.commander.phase()
    }

    /// The latest estimate.
    pub fn estimate(&self) -> Estimate {
        self.estimator.estimate()
    }

    /// The status of the last step (None before the first).
    pub fn status(&self) -> Option<Status> {
        self.last
    }

    /// The raw sensor samples the estimator received (after failure injection), the
    /// vibration levels and the last motor commands.
    pub fn readings(&self) -> Readings {
        self.readings
    }

    /// Simulated time of the last step, µs.
    pub fn time_us(&self) -> Option<u64> {
        self.last_time_us
    }

    /// Apply a command now; it takes effect at the next step.
    pub fn command(&mut self, cmd: Command) -> Result<(), Refusal> {
        self.navigate(NavCommand::Basic(cmd))
    }

    /// Apply a navigation command (mode, mission, orbit …) now. A reposition or an orbit
    /// that would leave the geofence is refused.
    pub fn navigate(&mut self, cmd: NavCommand) -> Result<(), Refusal> {
        let arming = cmd == NavCommand::Basic(Command::Arm);
        let target = match &cmd {
            NavCommand::Reposition {
                north_east_m,
                down_m,
            } => Some((*north_east_m, *down_m, 0.0)),
            NavCommand::Orbit(r) => r.center_ne_m.map(|c| (c, r.down_m, r.radius_m)),
            _ => None,
        };
        if let Some((ne, down, radius_m)) = target
            && !self.inside_fence(ne, down, radius_m)
        {
            return Err(Refusal::OutsideFence);
        }
        if cmd == NavCommand::SetMode(Mode::Offboard) && !self.offboard_life.ready(self.now_s()) {
            self.events.push(NavEvent::Text(
                Severity::Warning,
                "Offboard refused: no setpoint stream".to_string(),
            ));
            return Err(Refusal::NoSetpointStream);
        }
        if let NavCommand::SetMode(mode) = cmd
            && mode.manual().is_some()
            && !self.manual_life.ready(self.now_s())
        {
            self.events.push(NavEvent::Text(
                Severity::Warning,
                format!("{mode:?} mode refused: no manual control"),
            ));
            return Err(Refusal::NoManualInput);
        }
        if cmd == NavCommand::Basic(Command::Arm)
            && self.navigator.mode().manual().is_some()
            && !self.manual_life.ready(self.now_s())
        {
            self.events.push(NavEvent::Text(
                Severity::Warning,
                "Arming denied: no manual control input".to_string(),
            ));
            return Err(Refusal::NoManualInput);
        }
        if let Some(text) = self.envelope_refusal(&cmd) {
            self.events.push(NavEvent::Text(Severity::Warning, text));
            return Err(Refusal::BadParameter);
        }
        // PX4's take-off altitude: MIS_TAKEOFF_ALT is the minimum, and is said so.
        let (cmd, takeoff) = match cmd {
            NavCommand::Basic(Command::Takeoff { altitude_m }) => {
                let min_m = self.config.commander.takeoff_altitude_m;
                let (alt, note) = takeoff_altitude(altitude_m, min_m);
                if let Some(text) = self.envelope().refusal("Takeoff", Some(alt), None, None) {
                    self.events.push(NavEvent::Text(Severity::Warning, text));
                    return Err(Refusal::BadParameter);
                }
                let cmd = NavCommand::Basic(Command::Takeoff {
                    altitude_m: Some(alt),
                });
                (cmd, note.map(|n| (n, min_m)))
            }
            other => (other, None),
        };
        let est = self.estimator.estimate();
        let out = self
            .navigator
            .command(cmd, self.commander.view(), &est.state)?;
        self.hand_to_commander(out, &est.state, est.is_valid())?;
        // Arming sets home where the vehicle is, unless DO_SET_HOME put it somewhere.
        if arming && let Some(home) = self.manual_home {
            self.navigator.set_home_ned_m(home);
        }
        if let Some((note, min_m)) = takeoff {
            let severity = match note {
                TakeoffNote::Default => Severity::Info,
                TakeoffNote::Raised => Severity::Critical,
            };
            self.events.push(NavEvent::Text(
                severity,
                format!("Using minimum takeoff altitude: {min_m:.2} m"),
            ));
        }
        Ok(())
    }

    /// [`Self::navigate`], and whether the stack told the operator something on the way (a
    /// STATUSTEXT among its events): a link says a refusal's reason itself only when the
    /// stack did not, so that each refusal is said once.
    pub fn navigate_told(&mut self, cmd: NavCommand) -> (Result<(), Refusal>, bool) {
        self.events.extend(self.navigator.take_events());
        let before = self.events.len();
        let result = self.navigate(cmd);
        self.events.extend(self.navigator.take_events());
        let told = self.events[before..]
            .iter()
            .any(|e| matches!(e, NavEvent::Text(..)));
        (result, told)
    }

    /// Move home (DO_SET_HOME): to `home_ned_m` (NED, m), where it stays when the vehicle
    /// arms (PX4's manual home); or with None to where the vehicle is now, and arming moves
    /// it again (PX4's "use current position"). The geofence and returns follow home.
    pub fn set_home(&mut self, home_ned_m: Option<[f64; 3]>) {
        self.manual_home = home_ned_m;
        let home = home_ned_m.unwrap_or(self.estimator.estimate().state.pos_ned_m);
        self.navigator.set_home_ned_m(home);
    }

    /// A SET_POSITION_TARGET_LOCAL_NED (decoded by the link) in `frame`: checked and
    /// resolved against the estimate ([`offboard::resolve_local`]); a valid one keeps the
    /// stream alive and is flown in Offboard. A rejected one is said once (STATUSTEXT) and
    /// changes nothing.
    pub fn offboard_local(
        &mut self,
        frame: LocalFrame,
        target: &LocalTarget,
    ) -> Result<(), Rejection> {
        let est = self.estimator.estimate();
        let ctx = offboard::Context {
            state: &est.state,
            envelope: self.envelope(),
            home_down_m: self.navigator.home_ned_m()[2],
        };
        match offboard::resolve_local(frame, target, &ctx) {
            Ok(traj) => {
                self.offboard_life.heard(self.now_s());
                self.navigator.set_offboard_setpoint(traj);
                Ok(())
            }
            Err(r) => {
                self.offboard_refuse(&r);
                Err(r)
            }
        }
    }

    /// A SET_ATTITUDE_TARGET (decoded by the link): checked ([`offboard::resolve_attitude`]);
    /// a valid one keeps the stream alive and is flown in Offboard by the attitude laws.
    pub fn offboard_attitude(&mut self, target: &AttitudeTarget) -> Result<(), Rejection> {
        match offboard::resolve_attitude(target) {
            Ok(setpoint) => {
                self.offboard_life.heard(self.now_s());
                self.navigator.set_offboard_attitude(setpoint);
                Ok(())
            }
            Err(r) => {
                self.offboard_refuse(&r);
                Err(r)
            }
        }
    }

    /// A FOLLOW_TARGET (decoded by the link): the target's position, NED (z its altitude),
    /// and velocity (NaN: unknown), flown in Follow Me.
    pub fn follow_target(&mut self, pos_ned_m: [f64; 3], vel_ned_m_s: [f64; 3]) {
        let now = self.now_s();
        self.navigator
            .set_follow_target(pos_ned_m, vel_ned_m_s, now);
    }

    /// A MANUAL_CONTROL's sticks (decoded by the link): they keep the manual-control
    /// stream alive and are flown in the manual modes.
    pub fn manual_control(&mut self, sticks: Sticks) {
        self.manual_life.heard(self.now_s());
        self.navigator.set_sticks(sticks);
    }

    /// A setpoint that cannot be flown (decoded or checked): its reason is said
    /// (STATUSTEXT) at most once per [`REJECTION_REPEAT_S`], however fast the stream
    /// repeats it; nothing else changes.
    pub fn offboard_refuse(&mut self, r: &Rejection) {
        let now = self.now_s();
        self.offboard_said
            .retain(|(_, t)| now - t < REJECTION_REPEAT_S && now >= *t);
        let text = r.text();
        if !self.offboard_said.iter().any(|(said, _)| *said == text) {
            self.events
                .push(NavEvent::Text(Severity::Warning, text.clone()));
            self.offboard_said.push((text, now));
        }
    }

    /// Simulated time of the last step, s.
    fn now_s(&self) -> f64 {
        self.last_time_us.map_or(0.0, |t| t as f64 * 1e-6)
    }

    /// The flight envelope of the configuration.
    fn envelope(&self) -> Envelope {
        Envelope {
            max_height_m: self.config.commander.max_altitude_m,
            max_speed_m_s: self.config.guidance.max_speed_m_s,
        }
    }

    /// Why `cmd` asks for more than the flight envelope allows, as the operator's message.
    fn envelope_refusal(&self, cmd: &NavCommand) -> Option<String> {
        let envelope = self.envelope();
        let home_z = self.navigator.home_ned_m()[2];
        let height = |down: Option<f64>| down.map(|z| home_z - z);
        match cmd {
            NavCommand::Reposition { down_m, .. } => {
                envelope.refusal("Reposition", height(*down_m), None, None)
            }
            // An explicit speed too fast for the radius is refused, as PX4's orbit refuses a
            // velocity with v² ≥ a·r (FlightTaskOrbit::setVelocity).
            NavCommand::Orbit(r) => envelope.refusal(
                "Orbit",
                height(r.down_m),
                r.speed_m_s,
                Some(r.radius_m.abs()),
            ),
            NavCommand::ChangeSpeed(v) => envelope.refusal("Speed", None, *v, None),
            _ => None,
        }
    }

    /// Give the navigator's output to the commander: the track, then the request, whose
    /// result goes back to the navigator. Returns the result for the command that made it.
    fn hand_to_commander(
        &mut self,
        out: NavOutput,
        state: &VehicleState,
        estimate_valid: bool,
    ) -> Result<(), Refusal> {
        if let Some(r) = out.track {
            // Refused only before the take-off has completed, when there is nothing to track.
            let _ = self.commander.track(r);
        }
        match out.request {
            Some(request) => {
                let result = self
                    .commander
                    .command(request.command, state, estimate_valid);
                self.navigator.outcome(request, result)
            }
            None => Ok(()),
        }
    }

    /// True when the point north and east `north_east_m` (m) at NED z `down_m` (m; None is
    /// not checked vertically), widened by `radius_m`, lies inside the geofence around home.
    pub fn inside_fence(&self, north_east_m: [f64; 2], down_m: Option<f64>, radius_m: f64) -> bool {
        let f = &self.config.failsafe;
        let home = self.navigator.home_ned_m();
        let d = (north_east_m[0] - home[0]).hypot(north_east_m[1] - home[1]) + radius_m;
        let horizontal_ok =
            f.fence_max_horizontal_m <= 0.0 || d.is_nan() || d <= f.fence_max_horizontal_m;
        let vertical_ok = f.fence_max_vertical_m <= 0.0
            || down_m.is_none_or(|z| {
                let h = home[2] - z;
                h.is_nan() || h <= f.fence_max_vertical_m
            });
        // The zones: the point, and for an orbit its circle.
        let zones_ok = if radius_m > 0.0 {
            (0..32).all(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 32.0;
                let p = [
                    north_east_m[0] + radius_m * a.cos(),
                    north_east_m[1] + radius_m * a.sin(),
                ];
                self.geofence.breach(p).is_none()
            })
        } else {
            self.geofence.breach(north_east_m).is_none()
        };
        horizontal_ok && vertical_ok && zones_ok
    }

    /// Replace the fence plan's zones (an upload or a clear of the fence plan).
    pub fn set_geofence(&mut self, fence: Geofence) {
        self.geofence = fence;
    }

    /// The fence plan's zones.
    pub fn geofence(&self) -> &Geofence {
        &self.geofence
    }

    /// Replace the rally points (north/east, m) Return may go to.
    pub fn set_rally_points(&mut self, points: Vec<[f64; 2]>) {
        self.navigator.set_rally_points(points);
    }

    /// Replace the mission (local items).
    pub fn set_mission(&mut self, items: Vec<MissionItem>) {
        let est = self.estimator.estimate();
        let out = self.navigator.set_mission(items, self.commander.view());
        let _ = self.hand_to_commander(out, &est.state, est.is_valid());
    }

    /// The navigator's mode.
    pub fn mode(&self) -> Mode {
        self.navigator.mode()
    }

    /// Where the mission is.
    pub fn mission_state(&self) -> MissionState {
        self.navigator.mission_state()
    }

    /// Sequence number of the current mission item.
    pub fn mission_current(&self) -> u16 {
        self.navigator.current_seq()
    }

    /// Home, NED, m.
    pub fn home_ned_m(&self) -> [f64; 3] {
        self.navigator.home_ned_m()
    }

    /// What the ground-station links tell as soon as it changes ([`LinkWatch`]).
    pub fn link_watch(&self) -> LinkWatch {
        LinkWatch {
            phase: self.phase(),
            mode: self.mode(),
            mission_state: self.mission_state(),
            mission_current: self.mission_current(),
            home_ned_m: self.home_ned_m(),
            failsafes: self.failsafes(),
            failsafe_action: self.failsafe_action(),
            events_waiting: !self.events.is_empty() || self.navigator.has_events(),
        }
    }

    /// The navigator's and the failsafes' events since the last call.
    pub fn take_events(&mut self) -> Vec<NavEvent> {
        let mut events = std::mem::take(&mut self.events);
        events.extend(self.navigator.take_events());
        events
    }

    /// A ground-station heartbeat arrived now (the data-link-loss failsafe counts the
    /// simulated time since the last one).
    pub fn note_gcs_heartbeat(&mut self) {
        self.gcs_heartbeat_s = Some(self.last_time_us.unwrap_or(0) as f64 * 1e-6);
    }

    /// Fail (or restore, with `FailureMode::Ok`) a sensor from the next step on.
    pub fn inject_failure(&mut self, sensor: Sensor, mode: FailureMode) {
        self.injection.set(sensor, mode);
    }

    /// Tell the operator `text` (a STATUSTEXT on the links' next tick).
    pub fn tell(&mut self, severity: Severity, text: String) {
        self.events.push(NavEvent::Text(severity, text));
    }

    /// The sensor frames stopped coming (the simulator closed or stalled): no step will
    /// follow, the motors get no more commands. Tells the operator and marks the failsafe.
    pub fn sensor_stream_lost(&mut self, why: &str) {
        self.failsafes.sensor_stream_lost();
        self.events.push(NavEvent::Text(
            Severity::Emergency,
            format!("simulator lost: {why}"),
        ));
    }

    /// The failsafes whose condition holds.
    pub fn failsafes(&self) -> failsafe::Active {
        self.failsafes.active()
    }

    /// The most severe failsafe action taken since arming.
    pub fn failsafe_action(&self) -> Option<Action> {
        self.failsafes.taken()
    }

    /// The running control law (to read the APID's adapted gains).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Replace the configuration (a parameter changed). The control law and its gains take
    /// the new values at the next take-off; the commander's and the navigator's settings at
    /// once.
    pub fn set_config(&mut self, config: StackConfig) {
        self.commander.set_config(config.commander);
        self.navigator.set_config(config.guidance);
        self.failsafes.set_config(config.failsafe);
        if config.failsafe.battery_capacity_mah != self.config.failsafe.battery_capacity_mah {
            self.battery
                .set_capacity(battery_model(&config).capacity_ah);
        }
        self.config = config;
    }

    /// One step on the frame `sensors` taken at simulated time `now_us` (µs).
    pub fn step(&mut self, sensors: &SensorFrame, now_us: u64) -> StackOutput {
        let dt = match self.last_time_us {
            Some(prev) if now_us > prev => (now_us - prev) as f64 * 1e-6,
            _ => NOMINAL_PERIOD_S,
        };
        self.last_time_us = Some(now_us);
        let now_s = now_us as f64 * 1e-6;
        let landed = self.commander.on_ground();
        let sensors = &self.injection.apply(sensors);
        self.readings.record(sensors, dt);
        let estimate = self.estimator.update(sensors, dt, landed);
        self.check_failsafes(now_s, sensors.imu.is_plausible(), &estimate);
        let nav = self
            .navigator
            .update(now_s, &estimate.state, self.commander.view());
        let _ = self.hand_to_commander(nav, &estimate.state, estimate.is_valid());
        // No horizontal estimate in flight: fly level with the heading and the altitude held,
        // the adaptation frozen, and land (if the failsafe says so) at the blind speed.
        let blind = self.commander.phase().is_flying() && !estimate.status.horizontal_valid;
        self.commander.set_blind(blind);
        let policy = self.commander.update(now_s, &estimate.state);
        if self.commander.take_flight_started() {
            self.controller = Controller::new(
                self.config.controller,
                &self.config.controller_config,
                self.config.nominal,
            );
            self.controller
                .set_tilt_rate_limit(Some(TILT_RATE_LIMIT_RAD_S));
        }
        if blind != self.controller.is_level() {
            self.controller.set_level(blind);
        }
        let (motor_cmd, u, reference, saturated, att_ref_rad) = match policy {
            MotorPolicy::Off => ([0.0; 4], [0.0; 4], None, false, None),
            MotorPolicy::Idle => ([self.idle_cmd; 4], [0.0; 4], None, false, None),
            MotorPolicy::Fly(r) => {
                let out = self.controller.update(&estimate.state, &r, dt);
                let m = self.mixer.mix(out.u);
                (
                    m.motor_cmd,
                    out.u,
                    Some(r),
                    m.saturated,
                    Some(out.att_ref_rad),
                )
            }
        };
        self.battery
            .update(u[0], self.commander.phase().is_armed(), dt);
        let status = Status {
            time_us: now_us,
            phase: self.commander.phase(),
            mode: self.navigator.mode(),
            estimate,
            reference,
            u,
            att_ref_rad,
            saturated,
            battery: self.battery.state(),
            failsafes: self.failsafes.active(),
        };
        self.last = Some(status);
        self.readings.motor_cmd = motor_cmd;
        StackOutput { motor_cmd, status }
    }

    /// Run the failsafe monitor on this step's estimate and carry out what fired.
    fn check_failsafes(&mut self, now_s: f64, imu_ok: bool, estimate: &Estimate) {
        let phase = self.commander.phase();
        let pos = estimate.state.pos_ned_m;
        let home = self.navigator.home_ned_m();
        let obs = Observation {
            now_s,
            armed: phase.is_armed(),
            airborne: phase.is_flying() && phase != Phase::Landing,
            imu_ok,
            estimate_valid: estimate.is_valid(),
            battery_remaining: self.battery.state().remaining,
            home_distance_m: (pos[0] - home[0]).hypot(pos[1] - home[1]),
            home_height_m: home[2] - pos[2],
            zone_breach: self.geofence.breach([pos[0], pos[1]]),
            gcs_heartbeat_s: self.gcs_heartbeat_s,
            adaptation_stopped: self.controller.take_adaptation_stopped(),
            offboard_silence_s: (self.navigator.mode() == Mode::Offboard && phase.is_armed())
                .then(|| self.offboard_life.silence_s(now_s)),
            manual_silence_s: (self.navigator.mode().manual().is_some() && phase.is_armed())
                .then(|| self.manual_life.silence_s(now_s)),
        };
        for t in self.failsafes.update(&obs) {
            self.events.push(NavEvent::Text(t.severity, t.text));
            let cmd = match t.action {
                None | Some(Action::Warn) => continue,
                Some(Action::Hold) => NavCommand::SetMode(Mode::Hold),
                Some(Action::Return) => NavCommand::SetMode(Mode::Return),
                Some(Action::Land) => NavCommand::SetMode(Mode::Land),
                Some(Action::Terminate) => NavCommand::Basic(Command::Disarm { force: true }),
            };
            // On the ground (or already landing) a mode change may be refused: nothing to do.
            let _ = self.navigate(cmd);
        }
    }
}
