//! The navigator: flight modes above the commander. It turns a mode (Hold, Takeoff, Land,
//! Mission, Return, Orbit) and a mission of local items into the commander's commands and,
//! while it guides, into the position reference of every step. Pure and clock-free: it is
//! stepped with the frame's simulated time, like the rest of the flight stack.
//!
//! Guidance (`spec/control.md` §6): legs between points are flown with the UAV Waypoint
//! Follower, orbits with the UAV Orbit Follower. Their lookahead point is the position
//! reference, as in the paper's §4.3 flights; the reference moves towards it at no more
//! than the cruise speed horizontally and the vertical speed vertically (the speed limit),
//! with ψ_ref held at the take-off heading (§6.1: ψ_ref = 0 [E]).
//!
//! ```text
//!   Mission:  item k → (takeoff | leg | orbit | delay | land | return) → ITEM_REACHED(k) → k+1
//!             after the last item: COMPLETE (holding at the last point, or landed)
//!   Return:   climb to RTL_RETURN_ALT above home → leg to above home → land
//!   Orbit:    DO_ORBIT around a centre for n turns (or for ever) → Hold
//! ```

use super::commander::{Command, Commander, Phase, Refusal};
use super::guidance::{OrbitFollower, TurnDirection, WaypointFollower};
use super::navigation::GuidanceConfig;
use super::types::{PositionReference, VehicleState};

/// A flight mode, as a ground station selects it (PX4's auto sub-modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Hold position (PX4 AUTO.LOITER).
    Hold,
    /// Take off to MIS_TAKEOFF_ALT, then Hold.
    Takeoff,
    /// Land where the vehicle is.
    Land,
    /// Fly the uploaded mission.
    Mission,
    /// Return to launch and land.
    Return,
    /// Orbit a point (DO_ORBIT; PX4 shows it as POSCTL.ORBIT).
    Orbit,
}

/// One mission item in the local frame (converted from MAVLink by the link).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavItem {
    /// Take off to `altitude_m` above home (NAV_TAKEOFF).
    Takeoff {
        /// Height above home, m.
        altitude_m: f64,
    },
    /// Fly to a point, then wait (NAV_WAYPOINT).
    Waypoint {
        /// Target, NED, m.
        pos_ned_m: [f64; 3],
        /// Time to wait there, s.
        hold_s: f64,
        /// Reached within this horizontal distance, m (None = the configured default).
        acceptance_m: Option<f64>,
    },
    /// Orbit a centre for a number of turns (NAV_LOITER_TURNS).
    LoiterTurns {
        /// Centre, NED, m (z = the orbit's altitude).
        center_ned_m: [f64; 3],
        /// Radius, m.
        radius_m: f64,
        /// Clockwise seen from above.
        clockwise: bool,
        /// Turns to fly.
        turns: f64,
    },
    /// Land, at a point first if given (NAV_LAND).
    Land {
        /// Where to land, NED (x, y), m; None = where the vehicle is.
        pos_ne_m: Option<[f64; 2]>,
    },
    /// Return to launch and land (NAV_RETURN_TO_LAUNCH).
    ReturnToLaunch,
    /// Wait where the vehicle is (NAV_DELAY).
    Delay {
        /// How long, s.
        seconds: f64,
    },
    /// Change the cruise speed (DO_CHANGE_SPEED).
    ChangeSpeed {
        /// New horizontal speed, m/s; None = unchanged.
        speed_m_s: Option<f64>,
    },
}

/// A mission item with its MAVLink sequence number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    /// Sequence number in the uploaded mission.
    pub seq: u16,
    /// What to do.
    pub item: NavItem,
}

/// Where the mission is (MAVLink's MISSION_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionState {
    /// No mission uploaded.
    NoMission,
    /// A mission, not started.
    NotStarted,
    /// Being flown.
    Active,
    /// Started, then left for another mode.
    Paused,
    /// All items done.
    Complete,
}

/// How serious a message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Severity {
    /// For information.
    Info,
    /// Something was refused or went wrong.
    Warning,
    /// A failsafe acted.
    Critical,
    /// The vehicle cannot fly on (motors stopped).
    Emergency,
}

/// What the navigator tells the ground stations.
#[derive(Debug, Clone, PartialEq)]
pub enum NavEvent {
    /// A mission item was reached (MISSION_ITEM_REACHED).
    ItemReached(u16),
    /// The current mission item changed (MISSION_CURRENT).
    CurrentChanged(u16),
    /// The mode changed (HEARTBEAT).
    ModeChanged(Mode),
    /// A message for the operator (STATUSTEXT).
    Text(Severity, String),
}

/// A DO_ORBIT request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitRequest {
    /// Centre, NED, m; None = where the vehicle is. A NaN z keeps the current altitude.
    pub center_ned_m: Option<[f64; 3]>,
    /// Radius, m (> 0).
    pub radius_m: f64,
    /// Clockwise seen from above.
    pub clockwise: bool,
    /// Speed along the circle, m/s; None = the cruise speed.
    pub speed_m_s: Option<f64>,
    /// Turns to fly; None = for ever.
    pub turns: Option<f64>,
}

/// What a ground station asks of the navigator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavCommand {
    /// A commander command (arm, disarm, take-off, land, hold).
    Basic(Command),
    /// Select a mode (DO_SET_MODE).
    SetMode(Mode),
    /// Start the mission at `first` (MISSION_START), or at the current item.
    StartMission {
        /// First item's sequence number.
        first: Option<u16>,
    },
    /// Make `seq` the current mission item (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT).
    SetCurrent(u16),
    /// Orbit (DO_ORBIT).
    Orbit(OrbitRequest),
    /// Fly to a point and hold there (DO_REPOSITION); a NaN z keeps the altitude.
    Reposition {
        /// Target, NED, m.
        pos_ned_m: [f64; 3],
    },
    /// Change the cruise speed (DO_CHANGE_SPEED); None = the default.
    ChangeSpeed(Option<f64>),
}

/// What the navigator is doing right now.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Nothing to guide: the commander flies on its own (hold, take-off, landing, ground).
    Idle,
    /// Waiting for the commander's take-off to complete.
    TakeoffWait,
    /// Climbing or descending at the current point to `target` (a take-off item in flight,
    /// or the first part of a return).
    Climb { target: [f64; 3], returning: bool },
    /// A leg from `start` to `target`.
    Leg {
        start: [f64; 3],
        target: [f64; 3],
        acceptance_m: f64,
        then: AfterLeg,
    },
    /// Holding at `point` until `until_s`.
    Wait { point: [f64; 3], until_s: f64 },
    /// Orbiting.
    Orbit {
        center: [f64; 3],
        radius_m: f64,
        clockwise: bool,
        turns: Option<f64>,
    },
    /// The commander lands; wait for touchdown.
    Landing,
    /// Holding at a point, nothing more to do.
    HoldAt { point: [f64; 3] },
}

/// What follows a leg.
#[derive(Debug, Clone, Copy, PartialEq)]
enum AfterLeg {
    /// Wait `hold_s` at the target, then the item is reached.
    Item { hold_s: f64 },
    /// Land (a NAV_LAND with a position, or the end of a return).
    Land,
    /// Hold there (DO_REPOSITION).
    Hold,
}

/// The navigator.
#[derive(Debug, Clone)]
pub struct Navigator {
    config: GuidanceConfig,
    mode: Mode,
    mission: Vec<MissionItem>,
    current: usize,
    state: MissionState,
    stage: Stage,
    /// The reference given to the commander last step (the speed-limited carrot).
    carrot: Option<[f64; 3]>,
    cruise_m_s: f64,
    orbit: OrbitFollower,
    waypoint: WaypointFollower,
    home_ned_m: [f64; 3],
    now_s: f64,
    events: Vec<NavEvent>,
    /// Orbit radius correction from the integral of the radius error, m.
    radius_trim_m: f64,
    /// Orbit centre correction from the integral of the radial error vector, NE, m.
    center_trim_ne_m: [f64; 2],
}

/// At most this many events wait to be taken (older ones are dropped first).
const MAX_EVENTS: usize = 256;

impl Navigator {
    /// A navigator in Hold with no mission, home at the origin.
    pub fn new(config: GuidanceConfig) -> Self {
        Self {
            config,
            mode: Mode::Hold,
            mission: Vec::new(),
            current: 0,
            state: MissionState::NoMission,
            stage: Stage::Idle,
            carrot: None,
            cruise_m_s: config.cruise_speed_m_s,
            orbit: OrbitFollower::new(config.min_orbit_radius_m, config.min_lookahead_m),
            waypoint: WaypointFollower::new(config.transition_radius_m, config.min_lookahead_m),
            home_ned_m: [0.0; 3],
            now_s: 0.0,
            events: Vec::new(),
            radius_trim_m: 0.0,
            center_trim_ne_m: [0.0; 2],
        }
    }

    /// The settings.
    pub fn config(&self) -> &GuidanceConfig {
        &self.config
    }

    /// Replace the settings (a parameter changed).
    pub fn set_config(&mut self, config: GuidanceConfig) {
        let default_speed = self.cruise_m_s == self.config.cruise_speed_m_s;
        self.config = config;
        if default_speed {
            self.cruise_m_s = config.cruise_speed_m_s;
        }
        self.cruise_m_s = self.cruise_m_s.min(config.max_speed_m_s);
    }

    /// The selected mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Where the mission is.
    pub fn mission_state(&self) -> MissionState {
        self.state
    }

    /// Sequence number of the current mission item (0 without a mission).
    pub fn current_seq(&self) -> u16 {
        self.mission.get(self.current).map_or(0, |i| i.seq)
    }

    /// Number of mission items.
    pub fn mission_len(&self) -> usize {
        self.mission.len()
    }

    /// Home, NED, m (set when the vehicle arms).
    pub fn home_ned_m(&self) -> [f64; 3] {
        self.home_ned_m
    }

    /// The current cruise speed, m/s.
    pub fn cruise_speed_m_s(&self) -> f64 {
        self.cruise_m_s
    }

    /// Take the events since the last call.
    pub fn take_events(&mut self) -> Vec<NavEvent> {
        std::mem::take(&mut self.events)
    }

    fn emit(&mut self, e: NavEvent) {
        if self.events.len() >= MAX_EVENTS {
            self.events.remove(0);
        }
        self.events.push(e);
    }

    fn text(&mut self, severity: Severity, text: impl Into<String>) {
        self.emit(NavEvent::Text(severity, text.into()));
    }

    fn set_mode(&mut self, mode: Mode) {
        if self.mode != mode {
            if self.mode == Mode::Mission && self.state == MissionState::Active {
                self.state = MissionState::Paused;
            }
            self.mode = mode;
            self.emit(NavEvent::ModeChanged(mode));
        }
    }

    /// Replace the mission (an upload completed, or a clear). A mission being flown stops:
    /// the vehicle holds where it is.
    pub fn set_mission(
        &mut self,
        items: Vec<MissionItem>,
        commander: &mut Commander,
        state: &VehicleState,
    ) {
        let was_flying_it = self.mode == Mode::Mission && self.state == MissionState::Active;
        self.mission = items;
        self.current = 0;
        self.state = if self.mission.is_empty() {
            MissionState::NoMission
        } else {
            MissionState::NotStarted
        };
        self.emit(NavEvent::CurrentChanged(self.current_seq()));
        if was_flying_it {
            self.text(Severity::Warning, "mission replaced in flight: holding");
            self.hold_here(commander, state);
            self.set_mode(Mode::Hold);
        }
    }

    /// Handle a command against the latest estimate.
    pub fn command(
        &mut self,
        cmd: NavCommand,
        commander: &mut Commander,
        state: &VehicleState,
        estimate_valid: bool,
    ) -> Result<(), Refusal> {
        match cmd {
            NavCommand::Basic(c) => self.basic(c, commander, state, estimate_valid),
            NavCommand::SetMode(mode) => self.select(mode, commander, state),
            NavCommand::StartMission { first } => {
                if let Some(seq) = first {
                    self.set_current(seq, commander, state)?;
                }
                self.select(Mode::Mission, commander, state)
            }
            NavCommand::SetCurrent(seq) => self.set_current(seq, commander, state),
            NavCommand::Orbit(req) => self.start_orbit(req, commander, state),
            NavCommand::Reposition { pos_ned_m } => {
                if !commander.phase().is_flying() || commander.phase() == Phase::Landing {
                    return Err(Refusal::NotFlying);
                }
                let mut target = pos_ned_m;
                if !target[2].is_finite() {
                    target[2] = self.carrot.unwrap_or(state.pos_ned_m)[2];
                }
                if target.iter().any(|v| !v.is_finite()) {
                    return Err(Refusal::BadParameter);
                }
                self.set_mode(Mode::Hold);
                self.begin_leg(
                    state,
                    target,
                    self.config.acceptance_radius_m,
                    AfterLeg::Hold,
                );
                Ok(())
            }
            NavCommand::ChangeSpeed(speed) => {
                self.change_speed(speed)?;
                Ok(())
            }
        }
    }

    fn change_speed(&mut self, speed: Option<f64>) -> Result<(), Refusal> {
        match speed {
            None => self.cruise_m_s = self.config.cruise_speed_m_s,
            Some(v) if v.is_finite() && v > 0.0 && v <= self.config.max_speed_m_s => {
                self.cruise_m_s = v;
            }
            Some(_) => return Err(Refusal::BadParameter),
        }
        Ok(())
    }

    fn basic(
        &mut self,
        c: Command,
        commander: &mut Commander,
        state: &VehicleState,
        estimate_valid: bool,
    ) -> Result<(), Refusal> {
        match c {
            Command::Arm => {
                commander.command(c, state, estimate_valid)?;
                self.home_ned_m = state.pos_ned_m;
                self.stage = Stage::Idle;
                self.carrot = None;
                Ok(())
            }
            Command::Disarm { .. } => {
                commander.command(c, state, estimate_valid)?;
                self.stage = Stage::Idle;
                Ok(())
            }
            Command::Takeoff { .. } => {
                commander.command(c, state, estimate_valid)?;
                self.stage = Stage::TakeoffWait;
                self.set_mode(Mode::Takeoff);
                Ok(())
            }
            Command::Land => {
                commander.command(c, state, estimate_valid)?;
                self.stage = Stage::Landing;
                self.set_mode(Mode::Land);
                Ok(())
            }
            Command::Hold => self.select(Mode::Hold, commander, state),
        }
    }

    /// Select a mode; what it does depends on where the vehicle is.
    fn select(
        &mut self,
        mode: Mode,
        commander: &mut Commander,
        state: &VehicleState,
    ) -> Result<(), Refusal> {
        let phase = commander.phase();
        match mode {
            Mode::Hold => {
                if phase.is_flying() {
                    self.hold_here(commander, state);
                }
                self.stage = Stage::Idle;
                self.set_mode(Mode::Hold);
                Ok(())
            }
            Mode::Takeoff => {
                if matches!(phase, Phase::Idle | Phase::Landed) {
                    commander.command(Command::Takeoff { altitude_m: None }, state, true)?;
                    self.stage = Stage::TakeoffWait;
                }
                self.set_mode(Mode::Takeoff);
                Ok(())
            }
            Mode::Land => {
                if phase == Phase::Landing {
                    self.set_mode(Mode::Land);
                    return Ok(());
                }
                if !phase.is_flying() {
                    return Err(Refusal::NotFlying);
                }
                commander.command(Command::Land, state, true)?;
                self.stage = Stage::Landing;
                self.set_mode(Mode::Land);
                Ok(())
            }
            Mode::Mission => {
                if self.mission.is_empty() {
                    self.text(Severity::Warning, "no mission uploaded");
                    return Err(Refusal::NoMission);
                }
                if self.mode == Mode::Mission && self.state == MissionState::Active {
                    return Ok(());
                }
                if self.state == MissionState::Complete {
                    self.current = 0;
                    self.emit(NavEvent::CurrentChanged(self.current_seq()));
                }
                self.set_mode(Mode::Mission);
                self.state = MissionState::Active;
                self.stage = Stage::Idle;
                if phase.is_armed() {
                    self.start_item(commander, state);
                }
                Ok(())
            }
            Mode::Return => {
                if !phase.is_flying() {
                    return Err(Refusal::NotFlying);
                }
                self.set_mode(Mode::Return);
                self.begin_return(commander, state);
                Ok(())
            }
            Mode::Orbit => self.start_orbit(
                OrbitRequest {
                    center_ned_m: None,
                    radius_m: 1.0,
                    clockwise: true,
                    speed_m_s: None,
                    turns: None,
                },
                commander,
                state,
            ),
        }
    }

    fn set_current(
        &mut self,
        seq: u16,
        commander: &mut Commander,
        state: &VehicleState,
    ) -> Result<(), Refusal> {
        let Some(index) = self.mission.iter().position(|i| i.seq == seq) else {
            return Err(Refusal::BadParameter);
        };
        self.current = index;
        if self.state == MissionState::Complete {
            self.state = MissionState::NotStarted;
        }
        self.emit(NavEvent::CurrentChanged(seq));
        if self.mode == Mode::Mission
            && self.state == MissionState::Active
            && commander.phase().is_armed()
        {
            self.start_item(commander, state);
        }
        Ok(())
    }

    fn start_orbit(
        &mut self,
        req: OrbitRequest,
        commander: &mut Commander,
        state: &VehicleState,
    ) -> Result<(), Refusal> {
        if !commander.phase().is_flying() || commander.phase() == Phase::Landing {
            return Err(Refusal::NotFlying);
        }
        if !(req.radius_m.is_finite() && req.radius_m > 0.0) {
            return Err(Refusal::BadParameter);
        }
        if let Some(t) = req.turns
            && !(t.is_finite() && t > 0.0)
        {
            return Err(Refusal::BadParameter);
        }
        if let Some(v) = req.speed_m_s {
            self.change_speed(Some(v))?;
        }
        let here = self.carrot.unwrap_or(state.pos_ned_m);
        let mut center = req.center_ned_m.unwrap_or(here);
        if !center[2].is_finite() {
            center[2] = here[2];
        }
        if center.iter().any(|v| !v.is_finite()) {
            return Err(Refusal::BadParameter);
        }
        self.orbit.reset_turns();
        self.radius_trim_m = 0.0;
        self.center_trim_ne_m = [0.0; 2];
        self.stage = Stage::Orbit {
            center,
            radius_m: req.radius_m,
            clockwise: req.clockwise,
            turns: req.turns,
        };
        self.begin_guiding(commander, state);
        self.set_mode(Mode::Orbit);
        Ok(())
    }

    /// Hold where the vehicle is.
    fn hold_here(&mut self, commander: &mut Commander, state: &VehicleState) {
        let _ = commander.command(Command::Hold, state, true);
        self.carrot = None;
        self.stage = Stage::Idle;
    }

    fn begin_guiding(&mut self, commander: &Commander, state: &VehicleState) {
        if self.carrot.is_none() {
            self.carrot = Some(if commander.phase().is_flying() {
                commander.reference().pos_ned_m
            } else {
                state.pos_ned_m
            });
        }
    }

    fn begin_leg(
        &mut self,
        state: &VehicleState,
        target: [f64; 3],
        acceptance_m: f64,
        then: AfterLeg,
    ) {
        let start = self.carrot.unwrap_or(state.pos_ned_m);
        self.waypoint.reset();
        self.carrot = Some(start);
        self.stage = Stage::Leg {
            start,
            target,
            acceptance_m,
            then,
        };
    }

    fn begin_return(&mut self, commander: &mut Commander, state: &VehicleState) {
        let here = self.carrot.unwrap_or(commander.reference().pos_ned_m);
        let return_z = (self.home_ned_m[2] - self.config.rtl_return_alt_m).min(here[2]);
        self.carrot = Some(here);
        self.stage = Stage::Climb {
            target: [here[0], here[1], return_z],
            returning: true,
        };
        let _ = state;
    }

    /// Set up the current mission item.
    fn start_item(&mut self, commander: &mut Commander, state: &VehicleState) {
        let Some(item) = self.mission.get(self.current).copied() else {
            self.finish_mission(commander);
            return;
        };
        let phase = commander.phase();
        // A mission started on the ground without a take-off first takes off.
        if matches!(phase, Phase::Idle | Phase::Landed)
            && !matches!(
                item.item,
                NavItem::Takeoff { .. } | NavItem::ChangeSpeed { .. } | NavItem::Delay { .. }
            )
        {
            match commander.command(Command::Takeoff { altitude_m: None }, state, true) {
                Ok(()) => self.stage = Stage::TakeoffWait,
                Err(e) => self.text(Severity::Warning, format!("mission take-off refused: {e}")),
            }
            return;
        }
        match item.item {
            NavItem::Takeoff { altitude_m } => {
                if matches!(phase, Phase::Idle | Phase::Landed) {
                    let above_ground = altitude_m - (commander_ground_above_home(self, state));
                    match commander.command(
                        Command::Takeoff {
                            altitude_m: Some(above_ground.max(0.1)),
                        },
                        state,
                        true,
                    ) {
                        Ok(()) => self.stage = Stage::TakeoffWait,
                        Err(e) => {
                            self.text(Severity::Warning, format!("take-off refused: {e}"));
                        }
                    }
                } else if phase == Phase::Takeoff {
                    self.stage = Stage::TakeoffWait;
                } else {
                    let here = self.carrot.unwrap_or(commander.reference().pos_ned_m);
                    self.carrot = Some(here);
                    self.stage = Stage::Climb {
                        target: [here[0], here[1], self.home_ned_m[2] - altitude_m],
                        returning: false,
                    };
                }
            }
            NavItem::Waypoint {
                pos_ned_m,
                hold_s,
                acceptance_m,
            } => {
                self.begin_guiding(commander, state);
                let acc = acceptance_m.unwrap_or(self.config.acceptance_radius_m);
                self.begin_leg(state, pos_ned_m, acc, AfterLeg::Item { hold_s });
            }
            NavItem::LoiterTurns {
                center_ned_m,
                radius_m,
                clockwise,
                turns,
            } => {
                self.begin_guiding(commander, state);
                self.orbit.reset_turns();
                self.radius_trim_m = 0.0;
                self.center_trim_ne_m = [0.0; 2];
                self.stage = Stage::Orbit {
                    center: center_ned_m,
                    radius_m,
                    clockwise,
                    turns: Some(turns),
                };
            }
            NavItem::Land { pos_ne_m } => match pos_ne_m {
                Some([x, y]) => {
                    self.begin_guiding(commander, state);
                    let z = self.carrot.unwrap_or(state.pos_ned_m)[2];
                    self.begin_leg(
                        state,
                        [x, y, z],
                        self.config.acceptance_radius_m,
                        AfterLeg::Land,
                    );
                }
                None => self.land_now(commander, state),
            },
            NavItem::ReturnToLaunch => {
                self.begin_guiding(commander, state);
                self.begin_return(commander, state);
            }
            NavItem::Delay { seconds } => {
                let point = self.carrot.unwrap_or(commander.reference().pos_ned_m);
                self.stage = Stage::Wait {
                    point,
                    until_s: self.now_s + seconds,
                };
            }
            NavItem::ChangeSpeed { speed_m_s } => {
                if speed_m_s.is_some() && self.change_speed(speed_m_s).is_err() {
                    self.text(Severity::Warning, "speed out of range: unchanged");
                }
                self.item_reached(commander, state);
            }
        }
    }

    fn land_now(&mut self, commander: &mut Commander, state: &VehicleState) {
        match commander.command(Command::Land, state, true) {
            Ok(()) | Err(Refusal::AlreadyThere) => self.stage = Stage::Landing,
            Err(e) => self.text(Severity::Warning, format!("landing refused: {e}")),
        }
        self.carrot = None;
    }

    fn item_reached(&mut self, commander: &mut Commander, state: &VehicleState) {
        if self.mode != Mode::Mission || self.state != MissionState::Active {
            return;
        }
        let seq = self.current_seq();
        self.emit(NavEvent::ItemReached(seq));
        self.current += 1;
        if self.current >= self.mission.len() {
            self.current = self.mission.len().saturating_sub(1);
            self.finish_mission(commander);
        } else {
            self.emit(NavEvent::CurrentChanged(self.current_seq()));
            self.start_item(commander, state);
        }
    }

    fn finish_mission(&mut self, commander: &mut Commander) {
        self.state = MissionState::Complete;
        self.text(Severity::Info, "mission complete");
        if commander.phase().is_flying() && commander.phase() != Phase::Landing {
            let point = self.carrot.unwrap_or(commander.reference().pos_ned_m);
            self.stage = Stage::HoldAt { point };
        }
    }

    /// Advance to simulated time `now_s` with the latest estimate; call before the
    /// commander's `update` of the same step.
    pub fn update(&mut self, now_s: f64, state: &VehicleState, commander: &mut Commander) {
        let dt = (now_s - self.now_s).clamp(0.0, 0.1);
        self.now_s = now_s;
        let phase = commander.phase();

        // The vehicle disarmed (landed, or killed): nothing to guide.
        if !phase.is_armed() {
            self.stage = Stage::Idle;
            self.carrot = None;
            return;
        }
        // A mission selected before arming starts when the vehicle is armed.
        if phase == Phase::Idle
            && self.mode == Mode::Mission
            && self.state == MissionState::Active
            && self.stage == Stage::Idle
        {
            self.start_item(commander, state);
            return;
        }
        if phase == Phase::Idle && self.mode == Mode::Takeoff && self.stage == Stage::Idle {
            if commander
                .command(Command::Takeoff { altitude_m: None }, state, true)
                .is_ok()
            {
                self.stage = Stage::TakeoffWait;
            }
            return;
        }

        match self.stage {
            Stage::Idle => {}
            Stage::TakeoffWait => {
                if phase == Phase::Hold {
                    self.carrot = Some(commander.reference().pos_ned_m);
                    self.stage = Stage::Idle;
                    if self.mode == Mode::Takeoff {
                        self.set_mode(Mode::Hold);
                    } else if self.mode == Mode::Mission && self.state == MissionState::Active {
                        let is_takeoff = matches!(
                            self.mission.get(self.current).map(|i| i.item),
                            Some(NavItem::Takeoff { .. })
                        );
                        if is_takeoff {
                            self.item_reached(commander, state);
                        } else {
                            self.start_item(commander, state);
                        }
                    }
                } else if !matches!(phase, Phase::Takeoff) {
                    self.stage = Stage::Idle;
                }
            }
            Stage::Climb { target, returning } => {
                let r = self.step_carrot(target, dt);
                self.track(commander, r);
                if (state.pos_ned_m[2] - target[2]).abs() < 0.05
                    && self.carrot.is_some_and(|c| c == target)
                {
                    if returning {
                        let home = [self.home_ned_m[0], self.home_ned_m[1], target[2]];
                        self.begin_leg(
                            state,
                            home,
                            self.config.acceptance_radius_m,
                            AfterLeg::Land,
                        );
                    } else {
                        self.stage = Stage::HoldAt { point: target };
                        self.item_reached(commander, state);
                    }
                }
            }
            Stage::Leg {
                start,
                target,
                acceptance_m,
                then,
            } => {
                let course = state.vel_ned_m_s[1].atan2(state.vel_ned_m_s[0]);
                let out = self.waypoint.update(
                    state.pos_ned_m,
                    course,
                    &[start, target],
                    self.config.waypoint_lookahead_m,
                );
                let r = self.step_carrot(out.lookahead_ned, dt);
                self.track(commander, r);
                let dx = state.pos_ned_m[0] - target[0];
                let dy = state.pos_ned_m[1] - target[1];
                let dz = state.pos_ned_m[2] - target[2];
                let reached = dx.hypot(dy) <= acceptance_m && dz.abs() <= acceptance_m.max(0.1);
                if reached {
                    self.carrot = Some(target);
                    match then {
                        AfterLeg::Item { hold_s } => {
                            self.stage = Stage::Wait {
                                point: target,
                                until_s: now_s + hold_s,
                            };
                        }
                        AfterLeg::Land => self.land_now(commander, state),
                        AfterLeg::Hold => self.stage = Stage::HoldAt { point: target },
                    }
                }
            }
            Stage::Wait { point, until_s } => {
                let r = self.step_carrot(point, dt);
                self.track(commander, r);
                if now_s >= until_s {
                    self.stage = Stage::HoldAt { point };
                    self.item_reached(commander, state);
                }
            }
            Stage::Orbit {
                center,
                radius_m,
                clockwise,
                turns,
            } => {
                let course = state.vel_ned_m_s[1].atan2(state.vel_ned_m_s[0]);
                let dir = if clockwise {
                    TurnDirection::Clockwise
                } else {
                    TurnDirection::CounterClockwise
                };
                // The lookahead point chases the vehicle round the circle, so the vehicle
                // flies a steady circle that is off by the chord geometry (inwards,
                // √(R² − L²)) and by the error its position loop needs for the centripetal
                // acceleration (outwards). An integral of the estimated radius error trims
                // the lookahead point's radius until the flown radius is R.
                let dn = state.pos_ned_m[0] - center[0];
                let de = state.pos_ned_m[1] - center[1];
                let d = dn.hypot(de);
                let limit = 0.5 * radius_m;
                if (d - radius_m).abs() < 0.5 * radius_m && d > 1e-6 {
                    let k = self.config.orbit_radius_trim_gain_1_s * (d - radius_m) * dt;
                    self.radius_trim_m = (self.radius_trim_m + k).clamp(-limit, limit);
                    // The same error along the radial direction, integrated, is where the
                    // flown circle's centre lies off the commanded one (a steady force, e.g.
                    // a small attitude-estimate bias): shift the circle back by it.
                    let kc = self.config.orbit_center_trim_gain_1_s * (d - radius_m) * dt;
                    self.center_trim_ne_m[0] =
                        (self.center_trim_ne_m[0] + kc * dn / d).clamp(-limit, limit);
                    self.center_trim_ne_m[1] =
                        (self.center_trim_ne_m[1] + kc * de / d).clamp(-limit, limit);
                }
                let out = self.orbit.update(
                    state.pos_ned_m,
                    course,
                    center,
                    radius_m,
                    dir,
                    self.config.orbit_lookahead_m,
                );
                // The trim moves the lookahead point radially (the follower keeps R, so its
                // turn count is not reset).
                let scale = (radius_m - self.radius_trim_m) / radius_m;
                let lp = [
                    center[0] + (out.lookahead_ned[0] - center[0]) * scale
                        - self.center_trim_ne_m[0],
                    center[1] + (out.lookahead_ned[1] - center[1]) * scale
                        - self.center_trim_ne_m[1],
                    out.lookahead_ned[2],
                ];
                let r = self.step_carrot(lp, dt);
                self.track(commander, r);
                if let Some(goal) = turns
                    && self.orbit.turns() >= goal
                {
                    let point = self.carrot.unwrap_or(state.pos_ned_m);
                    self.stage = Stage::HoldAt { point };
                    if self.mode == Mode::Orbit {
                        self.set_mode(Mode::Hold);
                    } else {
                        self.item_reached(commander, state);
                    }
                }
            }
            Stage::Landing => {
                if matches!(phase, Phase::Landed) {
                    self.stage = Stage::Idle;
                    let is_land_item = matches!(
                        self.mission.get(self.current).map(|i| i.item),
                        Some(NavItem::Land { .. } | NavItem::ReturnToLaunch)
                    );
                    if self.mode == Mode::Mission && is_land_item {
                        self.item_reached(commander, state);
                    }
                } else if phase != Phase::Landing {
                    self.stage = Stage::Idle;
                }
            }
            Stage::HoldAt { point } => {
                let r = self.step_carrot(point, dt);
                self.track(commander, r);
            }
        }
    }

    /// Move the carrot towards `goal` at no more than the speed limits; returns it.
    fn step_carrot(&mut self, goal: [f64; 3], dt: f64) -> [f64; 3] {
        let c = self.carrot.unwrap_or(goal);
        let dx = goal[0] - c[0];
        let dy = goal[1] - c[1];
        let dz = goal[2] - c[2];
        let dh = dx.hypot(dy);
        let max_h = self.cruise_m_s * dt;
        let k = if dh > max_h { max_h / dh } else { 1.0 };
        let max_v = self.config.vertical_speed_m_s * dt;
        let next = [c[0] + dx * k, c[1] + dy * k, c[2] + dz.clamp(-max_v, max_v)];
        self.carrot = Some(next);
        next
    }

    fn track(&mut self, commander: &mut Commander, pos: [f64; 3]) {
        let yaw_rad = commander.reference().yaw_rad;
        let _ = commander.track(PositionReference {
            pos_ned_m: pos,
            yaw_rad,
            ..PositionReference::default()
        });
    }
}

/// Height of the ground under the vehicle above home, m (0 on flat ground at home).
fn commander_ground_above_home(nav: &Navigator, state: &VehicleState) -> f64 {
    nav.home_ned_m[2] - state.pos_ned_m[2]
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::flight::commander::{CommanderConfig, MotorPolicy};

    /// A vehicle that is exactly where its reference was last step (perfect tracking), so
    /// these tests check the navigation logic alone.
    struct Rig {
        nav: Navigator,
        cmd: Commander,
        state: VehicleState,
        t: f64,
        events: Vec<NavEvent>,
    }

    impl Rig {
        fn new() -> Self {
            Self {
                nav: Navigator::new(GuidanceConfig::default()),
                cmd: Commander::new(CommanderConfig::default()),
                state: VehicleState::default(),
                t: 0.0,
                events: Vec::new(),
            }
        }

        fn step(&mut self) {
            self.t += 0.005;
            self.nav.update(self.t, &self.state, &mut self.cmd);
            let prev = self.state.pos_ned_m;
            if let MotorPolicy::Fly(r) = self.cmd.update(self.t, &self.state) {
                self.state.pos_ned_m = r.pos_ned_m;
            } else if self.cmd.phase() == Phase::Landed {
                self.state.pos_ned_m[2] = 0.0;
            }
            for (v, (p, q)) in self
                .state
                .vel_ned_m_s
                .iter_mut()
                .zip(self.state.pos_ned_m.iter().zip(prev))
            {
                *v = (p - q) / 0.005;
            }
            self.events.extend(self.nav.take_events());
        }

        fn run_until(&mut self, max_s: f64, mut done: impl FnMut(&Self) -> bool) {
            while self.t < max_s && !done(self) {
                self.step();
            }
        }

        fn command(&mut self, c: NavCommand) -> Result<(), Refusal> {
            self.nav.command(c, &mut self.cmd, &self.state, true)
        }

        fn reached(&self) -> Vec<u16> {
            self.events
                .iter()
                .filter_map(|e| match e {
                    NavEvent::ItemReached(s) => Some(*s),
                    _ => None,
                })
                .collect()
        }
    }

    #[test]
    fn mission_mode_without_a_mission_is_refused() {
        let mut r = Rig::new();
        assert_eq!(
            r.command(NavCommand::SetMode(Mode::Mission)),
            Err(Refusal::NoMission)
        );
        assert_eq!(r.nav.mission_state(), MissionState::NoMission);
    }

    #[test]
    fn a_mission_takes_off_flies_its_waypoint_lands_and_reports_every_item() {
        let mut r = Rig::new();
        let items = vec![
            MissionItem {
                seq: 0,
                item: NavItem::Takeoff { altitude_m: 1.0 },
            },
            MissionItem {
                seq: 1,
                item: NavItem::Waypoint {
                    pos_ned_m: [1.0, 0.5, -1.0],
                    hold_s: 0.5,
                    acceptance_m: Some(0.1),
                },
            },
            MissionItem {
                seq: 2,
                item: NavItem::Land { pos_ne_m: None },
            },
        ];
        let state = r.state;
        r.nav.set_mission(items, &mut r.cmd, &state);
        assert_eq!(r.nav.mission_state(), MissionState::NotStarted);
        r.command(NavCommand::Basic(Command::Arm)).unwrap();
        r.command(NavCommand::SetMode(Mode::Mission)).unwrap();
        r.run_until(60.0, |r| r.cmd.phase() == Phase::Disarmed);
        assert_eq!(r.reached(), vec![0, 1, 2]);
        assert_eq!(r.nav.mission_state(), MissionState::Complete);
        assert!(
            (r.state.pos_ned_m[0] - 1.0).abs() < 0.15 && (r.state.pos_ned_m[1] - 0.5).abs() < 0.15,
            "landed at {:?}",
            r.state.pos_ned_m
        );
        assert!(r.t < 40.0, "took {} s", r.t);
    }

    #[test]
    fn return_climbs_to_the_return_altitude_flies_home_and_lands() {
        let mut r = Rig::new();
        r.command(NavCommand::Basic(Command::Arm)).unwrap();
        r.command(NavCommand::Basic(Command::Takeoff {
            altitude_m: Some(1.0),
        }))
        .unwrap();
        r.run_until(20.0, |r| r.cmd.phase() == Phase::Hold);
        r.command(NavCommand::Reposition {
            pos_ned_m: [2.0, -1.0, -1.0],
        })
        .unwrap();
        r.run_until(40.0, |r| {
            (r.state.pos_ned_m[0] - 2.0).abs() < 0.05 && (r.state.pos_ned_m[1] + 1.0).abs() < 0.05
        });
        r.command(NavCommand::SetMode(Mode::Return)).unwrap();
        let mut highest = 0.0f64;
        let mut reached_home_high = false;
        while r.t < 120.0 && r.cmd.phase() != Phase::Disarmed {
            r.step();
            highest = highest.max(-r.state.pos_ned_m[2]);
            let [n, e, d] = r.state.pos_ned_m;
            reached_home_high |= n.hypot(e) < 0.25 && -d > 1.4;
        }
        let rtl = GuidanceConfig::default().rtl_return_alt_m;
        assert!((highest - rtl).abs() < 0.05, "climbed to {highest} m");
        assert!(reached_home_high, "did not come home at altitude");
        assert_eq!(r.cmd.phase(), Phase::Disarmed);
        assert!(r.state.pos_ned_m[0].hypot(r.state.pos_ned_m[1]) < 0.25);
    }

    #[test]
    fn an_orbit_counts_its_turns_and_then_holds() {
        let mut r = Rig::new();
        r.command(NavCommand::Basic(Command::Arm)).unwrap();
        r.command(NavCommand::Basic(Command::Takeoff {
            altitude_m: Some(1.0),
        }))
        .unwrap();
        r.run_until(20.0, |r| r.cmd.phase() == Phase::Hold);
        r.command(NavCommand::Orbit(OrbitRequest {
            center_ned_m: Some([0.5, 0.0, -1.0]),
            radius_m: 0.5,
            clockwise: true,
            speed_m_s: Some(0.5),
            turns: Some(2.0),
        }))
        .unwrap();
        assert_eq!(r.nav.mode(), Mode::Orbit);
        r.run_until(120.0, |r| r.nav.mode() == Mode::Hold);
        assert_eq!(r.nav.mode(), Mode::Hold, "orbit never ended");
        // Two turns of a 0.5 m circle at up to 0.5 m/s take at least 12.6 s.
        assert!(r.t > 12.0, "ended after {} s", r.t);
    }
}
