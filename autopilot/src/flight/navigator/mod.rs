//! The navigator: flight modes above the commander. It turns a mode (Hold, Takeoff, Land,
//! Mission, Return, Orbit) and a mission of local items into the commander's commands and,
//! while it guides, into the position reference of every step. Pure and clock-free: it is
//! stepped with the frame's simulated time, like the rest of the flight stack.
//!
//! The navigator never holds the commander. It reads a [`CommanderView`] (phase and
//! reference) and returns a [`NavOutput`]: the reference to track this step and at most one
//! commander command ([`Request`]). The flight stack hands both to the commander and gives
//! the command's result back through [`Navigator::outcome`], which finishes the transition
//! the request began (or reports the refusal).
//!
//! - `mod.rs` (this file): modes, commands, the stages that guide (legs, climbs, waits,
//!   orbits, landings) and their end conditions.
//! - [`mission`]: the mission sequencer, ArduPilot `AP_Mission`'s shape: `start_item` sets
//!   up the current item's stage, `verify_item` decides when a finished stage completes it,
//!   then the next item starts.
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

mod mission;
#[cfg(test)]
mod tests;

use super::commander::{Command, CommanderView, Phase, Refusal};
use super::control::wrap_pi;
use super::guidance::follow::{FollowSettings, Target, follow_point};
use super::guidance::{
    GuidanceConfig, OrbitFollower, OrbitTrim, ProfileLimits, SpeedProfile, TurnDirection,
    WaypointFollower,
};
use super::manual::{
    ManualLimits, ManualMode, ManualReference, POSITION_LEASH_M, Sticks, expo_deadzone,
    leash_horizontal,
};
use super::offboard::{self, AttitudeSetpoint, Trajectory};
use super::types::{AttitudeCommand, PositionReference, VehicleState};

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
    /// Fly the client's setpoints (PX4 OFFBOARD, [`crate::flight::offboard`]); the flight
    /// stack enters it only while the setpoint stream is alive.
    Offboard,
    /// PX4 POSCTL: the sticks ask for a velocity, the point is held when they are centred
    /// ([`crate::flight::manual`]).
    Position,
    /// PX4 ALTCTL: the sticks tilt, the altitude is held.
    Altitude,
    /// PX4 STABILIZED: the sticks tilt, the throttle is the thrust.
    Stabilized,
    /// PX4 AUTO.FOLLOW_TARGET: keep a point beside the target that FOLLOW_TARGET reports
    /// ([`crate::flight::guidance::follow`]).
    Follow,
}

impl Mode {
    /// The manual mode this is, if it is one (these need manual control input).
    pub fn manual(self) -> Option<ManualMode> {
        match self {
            Mode::Position => Some(ManualMode::Position),
            Mode::Altitude => Some(ManualMode::Altitude),
            Mode::Stabilized => Some(ManualMode::Stabilized),
            _ => None,
        }
    }
}

/// One mission item in the local frame (converted from MAVLink by the link).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NavItem {
    /// Take off to `altitude_m` above home (NAV_TAKEOFF).
    Takeoff {
        /// Height above home, m.
        altitude_m: f64,
    },
    /// Fly to a point, then wait (NAV_WAYPOINT, NAV_SPLINE_WAYPOINT flown straight,
    /// NAV_LOITER_TIME, NAV_LOITER_UNLIM with an infinite wait).
    Waypoint {
        /// Target, NED, m.
        pos_ned_m: [f64; 3],
        /// Time to wait there, s (infinite: until the mission is changed).
        hold_s: f64,
        /// Reached within this horizontal distance, m (None = the configured default).
        acceptance_m: Option<f64>,
        /// The heading to turn to on the leg, rad (None = keep the heading).
        yaw_rad: Option<f64>,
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
    /// Jump to item `target_seq`, `repeat` times; then go on past (DO_JUMP).
    Jump {
        /// The item to jump to (its MAVLink seq).
        target_seq: u16,
        /// How many times to jump.
        repeat: u16,
    },
    /// Turn where the vehicle is, then go on (CONDITION_YAW).
    Yaw {
        /// The heading (absolute) or the angle to turn (relative), rad.
        heading_rad: f64,
        /// The turn rate, rad/s (None = MPC_YAWRAUTO_MAX).
        rate_rad_s: Option<f64>,
        /// −1 counter-clockwise, 1 clockwise, 0 the shorter way.
        direction: i8,
        /// `heading_rad` is an angle to turn by.
        relative: bool,
    },
    /// Face a point from now on, or stop facing one (DO_SET_ROI_LOCATION, DO_SET_ROI_NONE).
    Roi {
        /// The point, NED, m (None: no ROI, the heading is kept).
        point_ned_m: Option<[f64; 3]>,
    },
    /// Where the mission's landing begins (DO_LAND_START): Return may fly from here.
    LandStart,
    /// A camera, gimbal or payload item for a device the Mambo does not have: flown past
    /// with a message where PX4 would act.
    NoDevice {
        /// "camera", "gimbal", "gripper" …
        device: &'static str,
    },
}

impl NavItem {
    /// Items that complete as they start (nothing to fly).
    pub fn is_immediate(&self) -> bool {
        matches!(
            self,
            NavItem::ChangeSpeed { .. }
                | NavItem::Jump { .. }
                | NavItem::Roi { .. }
                | NavItem::LandStart
                | NavItem::NoDevice { .. }
        )
    }
}

/// A heading the navigator steers the reference to.
#[derive(Debug, Clone, Copy, PartialEq)]
enum YawGoal {
    /// Turn to `rad` at `rate_rad_s` (−1 counter-clockwise, 1 clockwise, 0 the shorter way).
    Heading {
        rad: f64,
        rate_rad_s: f64,
        direction: i8,
    },
    /// Face this point, NED, m.
    Roi([f64; 3]),
}

impl YawGoal {
    fn heading(rad: f64, config: &GuidanceConfig) -> Self {
        YawGoal::Heading {
            rad: wrap_pi(rad),
            rate_rad_s: config.auto_yaw_rate_rad_s,
            direction: 0,
        }
    }
}

/// A heading within this of its goal is reached, rad (and the item of a CONDITION_YAW is
/// done when the vehicle's heading is within [`TURN_REACHED_RAD`]).
const YAW_GOAL_REACHED_RAD: f64 = 1e-3;
/// The yaw acceleration of the headings the navigator steers to, rad/s² (90°/s²) [E].
const YAW_ACCEL_RAD_S2: f64 = std::f64::consts::FRAC_PI_2;
/// A CONDITION_YAW is complete when the vehicle's heading is this close to it, rad (3°).
const TURN_REACHED_RAD: f64 = 0.052;
/// An ROI closer than this horizontally gives no heading: the heading is kept, m.
const ROI_MIN_DISTANCE_M: f64 = 0.3;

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
    /// Centre, north and east of the local origin, m; None = where the vehicle is.
    pub center_ne_m: Option<[f64; 2]>,
    /// The orbit's altitude as NED z (down), m; None = the current altitude.
    pub down_m: Option<f64>,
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
    /// Fly to a point and hold there (DO_REPOSITION).
    Reposition {
        /// Target, north and east of the local origin, m.
        north_east_m: [f64; 2],
        /// Target altitude as NED z (down), m; None = the current altitude.
        down_m: Option<f64>,
    },
    /// Change the cruise speed (DO_CHANGE_SPEED); None = the default.
    ChangeSpeed(Option<f64>),
}

/// What the navigator asks of the commander in one step or one command.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NavOutput {
    /// Fly this reference from this step on (the commander tracks it while it flies after
    /// its take-off; see [`Phase::accepts_track`]).
    pub track: Option<PositionReference>,
    /// A commander command to carry out after the track; its result goes back to
    /// [`Navigator::outcome`].
    pub request: Option<Request>,
}

/// A commander command the navigator needs, and why (what to do with its result).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Request {
    /// The command for the commander.
    pub command: Command,
    purpose: Purpose,
}

/// Why the navigator asked for a command: what [`Navigator::outcome`] does with the result.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Purpose {
    /// A ground station's arm, disarm, take-off or land; `home_ned_m` is where the vehicle
    /// was (home, if it arms). The result is the ground station's.
    Basic { home_ned_m: [f64; 3] },
    /// Hold where the vehicle is (a mode change or a replaced mission); the result does not
    /// matter.
    HoldHere,
    /// Takeoff mode selected on the ground; the result is the ground station's.
    TakeoffMode,
    /// Land mode selected in flight; the result is the ground station's.
    LandMode,
    /// Takeoff mode armed without a take-off yet: start it.
    TakeoffOnArming,
    /// A mission started on the ground without a take-off item first takes off.
    MissionTakeoff,
    /// A take-off item started on the ground.
    TakeoffItem,
    /// Land here (a land item, or the end of a leg that lands).
    LandNow,
    /// Offboard or a manual mode on the ground: the setpoint or the throttle asked to climb.
    SetpointTakeoff,
}

/// The commander's view and the output being built, passed through one call.
struct Cx {
    view: CommanderView,
    out: NavOutput,
}

impl Cx {
    fn new(view: CommanderView) -> Self {
        Self {
            view,
            out: NavOutput::default(),
        }
    }

    /// Track `reference`; later reads of the view see it as the commander will.
    fn track(&mut self, reference: PositionReference) {
        self.view = self.view.after_track(reference);
        self.out.track = Some(reference);
    }

    fn request(&mut self, command: Command, purpose: Purpose) {
        debug_assert!(self.out.request.is_none(), "one request per call");
        self.out.request = Some(Request { command, purpose });
    }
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
    /// Holding at `point` while the heading turns to `heading_rad` (CONDITION_YAW).
    Turn { point: [f64; 3], heading_rad: f64 },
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
    /// Following the Offboard setpoints.
    Offboard,
    /// Flying the sticks of a manual mode.
    Manual(ManualReference),
    /// Following the target (Follow Me).
    Follow,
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

/// A stage that ended, for the mission sequencer to verify against the current item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StageEnd {
    /// The commander's take-off completed (it holds).
    TakenOff,
    /// A climb, a leg with its wait, or a delay ended.
    Arrived,
    /// An orbit flew its turns.
    Orbited,
    /// The commander's landing touched down.
    Landed,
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
    /// The carrot's velocity, NED, m/s (non-zero only on a speed profile).
    carrot_vel_ned_m_s: [f64; 3],
    cruise_m_s: f64,
    orbit: OrbitFollower,
    orbit_trim: OrbitTrim,
    waypoint: WaypointFollower,
    home_ned_m: [f64; 3],
    now_s: f64,
    events: Vec<NavEvent>,
    /// The latest valid Offboard setpoint (kept in any mode: the stream starts before the
    /// switch).
    offboard: Option<OffboardSetpoint>,
    /// Time since that setpoint arrived, s.
    offboard_age_s: f64,
    /// The attitude reference that Offboard body rates turn (roll, pitch, yaw, rad); None
    /// until rates are flown.
    offboard_att_rad: Option<[f64; 3]>,
    /// The roll and pitch references of the last step with a given attitude, rad (None
    /// while the position loop flies): given attitudes are slewed from them.
    attitude_slew_rad: Option<[f64; 2]>,
    /// The latest sticks (centred until MANUAL_CONTROL comes).
    sticks: Sticks,
    /// Full collective thrust, N, and the hovering fraction of it.
    thrust: (f64, f64),
    /// How many times each mission item (by index) has jumped (DO_JUMP).
    jumps_done: Vec<u16>,
    /// The heading being steered to (CONDITION_YAW, a waypoint's yaw, an ROI).
    yaw_goal: Option<YawGoal>,
    /// The rate the heading is being turned at, rad/s.
    yaw_rate_rad_s: f64,
    /// The rally points, north/east, m.
    rally_points: Vec<[f64; 2]>,
    /// Where a return goes after its climb, north/east, m.
    return_ne_m: [f64; 2],
    /// The return flies the mission's landing from its DO_LAND_START.
    landing_by_mission: bool,
    /// The Follow Me target, as estimated from FOLLOW_TARGET.
    follow_target: Option<Target>,
    /// Follow Me said that it has no target (said once until one comes).
    follow_lost_said: bool,
}

/// An Offboard setpoint as the navigator keeps it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum OffboardSetpoint {
    /// SET_POSITION_TARGET_*: the position loop flies it.
    Trajectory(Trajectory),
    /// SET_ATTITUDE_TARGET: the attitude laws fly it.
    Attitude(AttitudeSetpoint),
}

/// Highest roll or pitch that Offboard body rates may turn the reference to, rad (the
/// controller clamps it again to its tilt limit).
const RATES_MAX_TILT_RAD: f64 = 0.6;
/// A given roll or pitch (Offboard attitude, Altitude and Stabilized sticks) is slewed at
/// this rate, rad/s [E]: a 16° step put straight into the APID roll law saturated the rotors
/// and drove its gains to their bound (PX4 limits the rates its attitude loop asks for
/// too, MC_ROLLRATE_MAX).
const ATTITUDE_SLEW_RAD_S: f64 = 1.0;

/// Horizontal speed of an Offboard position step, m/s [E].
const OFFBOARD_SPEED_M_S: f64 = 2.0;
/// Acceleration of an Offboard horizontal velocity step, m/s² (PX4's MPC_ACC_HOR default,
/// 3; at the missions' 2 m/s² a 1 m/s step was still 0.3 m/s short 1 s after it).
const OFFBOARD_VELOCITY_STEP_M_S2: f64 = 3.0;
/// Vertical speed of an Offboard position step, m/s (the envelope's descent limit).
const OFFBOARD_VERTICAL_SPEED_M_S: f64 = super::envelope::MAX_DESCENT_M_S;

/// Stabilized mode's thrust at zero throttle, fraction of full (PX4 MPC_MANTHR_MIN).
const MANUAL_THRUST_MIN: f64 = 0.08;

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
            carrot_vel_ned_m_s: [0.0; 3],
            cruise_m_s: config.cruise_speed_m_s,
            orbit: OrbitFollower::new(config.min_orbit_radius_m, config.min_lookahead_m),
            orbit_trim: OrbitTrim::default(),
            waypoint: WaypointFollower::new(config.transition_radius_m, config.min_lookahead_m),
            home_ned_m: [0.0; 3],
            now_s: 0.0,
            events: Vec::new(),
            offboard: None,
            offboard_age_s: 0.0,
            offboard_att_rad: None,
            attitude_slew_rad: None,
            sticks: Sticks::default(),
            thrust: (1.0, 0.5),
            jumps_done: Vec::new(),
            yaw_goal: None,
            yaw_rate_rad_s: 0.0,
            rally_points: Vec::new(),
            return_ne_m: [0.0; 2],
            landing_by_mission: false,
            follow_target: None,
            follow_lost_said: false,
        }
    }

    /// A FOLLOW_TARGET sample at `now_s`: the target's position and velocity, NED (z its
    /// altitude, NaN if unknown).
    pub fn set_follow_target(&mut self, pos_ned_m: [f64; 3], vel_ned_m_s: [f64; 3], now_s: f64) {
        self.follow_target = Target::sample(
            self.follow_target,
            pos_ned_m,
            vel_ned_m_s,
            now_s,
            self.config.follow_responsiveness,
        );
        self.follow_lost_said = false;
    }

    fn follow_settings(&self) -> FollowSettings {
        let c = &self.config;
        FollowSettings {
            height_m: c.follow_height_m,
            distance_m: c.follow_distance_m,
            angle_rad: c.follow_angle_rad,
            track_target_altitude: c.follow_altitude_mode == 2,
        }
    }

    /// The rally points Return may go to (RTL_TYPE 1 and 3), north/east, m.
    pub fn set_rally_points(&mut self, points: Vec<[f64; 2]>) {
        self.rally_points = points;
    }

    /// The thrust model of the airframe: full collective thrust, N, and the fraction of it
    /// that hovers; Offboard and Stabilized thrusts (0..1) are fractions of the first.
    pub fn set_thrust_model(&mut self, full_thrust_n: f64, hover_fraction: f64) {
        self.thrust = (full_thrust_n, hover_fraction);
    }

    /// The latest manual-control sticks (checked by the flight stack).
    pub fn set_sticks(&mut self, sticks: Sticks) {
        self.sticks = sticks;
    }

    /// The manual modes' limits from the settings and the thrust model.
    fn manual_limits(&self) -> ManualLimits {
        let c = &self.config;
        ManualLimits {
            speed_m_s: c.manual_speed_m_s,
            climb_m_s: c.manual_climb_m_s,
            descent_m_s: c.manual_descent_m_s,
            yaw_rate_rad_s: c.manual_yaw_rate_rad_s,
            tilt_rad: c.manual_tilt_rad,
            deadzone: c.manual_deadzone,
            expo: c.manual_expo,
            accel_m_s2: c.manual_accel_m_s2,
            vertical_accel_m_s2: c.vertical_accel_m_s2,
            thrust_min: MANUAL_THRUST_MIN,
            thrust_hover: self.thrust.1,
            full_thrust_n: self.thrust.0,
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

    /// Move home to `home_ned_m` (NED, m; DO_SET_HOME); arming sets it again.
    pub fn set_home_ned_m(&mut self, home_ned_m: [f64; 3]) {
        self.home_ned_m = home_ned_m;
    }

    /// The current cruise speed, m/s.
    pub fn cruise_speed_m_s(&self) -> f64 {
        self.cruise_m_s
    }

    /// The latest Offboard setpoint (checked by the flight stack), flown in Offboard.
    pub fn set_offboard_setpoint(&mut self, traj: Trajectory) {
        self.offboard = Some(OffboardSetpoint::Trajectory(traj));
        self.offboard_age_s = 0.0;
    }

    /// The latest Offboard attitude setpoint (checked by the flight stack).
    pub fn set_offboard_attitude(&mut self, setpoint: AttitudeSetpoint) {
        self.offboard = Some(OffboardSetpoint::Attitude(setpoint));
        self.offboard_age_s = 0.0;
    }

    /// Take the events since the last call.
    pub fn take_events(&mut self) -> Vec<NavEvent> {
        std::mem::take(&mut self.events)
    }

    /// Whether events wait for [`Self::take_events`].
    pub fn has_events(&self) -> bool {
        !self.events.is_empty()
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
            self.yaw_goal = None;
            self.landing_by_mission = false;
            self.emit(NavEvent::ModeChanged(mode));
        }
    }

    /// Replace the mission (an upload completed, or a clear). A mission being flown stops:
    /// the vehicle holds where it is.
    pub fn set_mission(&mut self, items: Vec<MissionItem>, view: CommanderView) -> NavOutput {
        let mut cx = Cx::new(view);
        let was_flying_it = self.mode == Mode::Mission && self.state == MissionState::Active;
        self.mission = items;
        self.current = 0;
        self.jumps_done = vec![0; self.mission.len()];
        self.state = if self.mission.is_empty() {
            MissionState::NoMission
        } else {
            MissionState::NotStarted
        };
        self.emit(NavEvent::CurrentChanged(self.current_seq()));
        if was_flying_it {
            self.text(Severity::Warning, "mission replaced in flight: holding");
            self.hold_here(&mut cx);
            self.set_mode(Mode::Hold);
        }
        cx.out
    }

    /// Handle a command against the latest estimate. A refusal here is the navigator's own
    /// (no mission, a bad parameter, not flying); a refusal of the request it returns comes
    /// from [`Navigator::outcome`].
    pub fn command(
        &mut self,
        cmd: NavCommand,
        view: CommanderView,
        state: &VehicleState,
    ) -> Result<NavOutput, Refusal> {
        let mut cx = Cx::new(view);
        match cmd {
            NavCommand::Basic(Command::Hold) => self.select(Mode::Hold, &mut cx, state)?,
            NavCommand::Basic(c) => cx.request(
                c,
                Purpose::Basic {
                    home_ned_m: state.pos_ned_m,
                },
            ),
            NavCommand::SetMode(mode) => self.select(mode, &mut cx, state)?,
            NavCommand::StartMission { first } => {
                if let Some(seq) = first {
                    self.set_current(seq, &mut cx, state)?;
                }
                self.select(Mode::Mission, &mut cx, state)?;
            }
            NavCommand::SetCurrent(seq) => self.set_current(seq, &mut cx, state)?,
            NavCommand::Orbit(req) => self.start_orbit(req, &mut cx, state)?,
            NavCommand::Reposition {
                north_east_m,
                down_m,
            } => {
                let phase = cx.view.phase;
                if !phase.is_flying() || phase == Phase::Landing {
                    return Err(Refusal::NotFlying);
                }
                let down_m = down_m.unwrap_or(self.carrot.unwrap_or(state.pos_ned_m)[2]);
                let target = [north_east_m[0], north_east_m[1], down_m];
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
            }
            NavCommand::ChangeSpeed(speed) => self.change_speed(speed)?,
        }
        Ok(cx.out)
    }

    /// The commander's result for `request` (returned by this navigator's last call):
    /// finish the transition it began, or report the refusal. Returns the result a ground
    /// station gets for the command that made the request.
    pub fn outcome(
        &mut self,
        request: Request,
        result: Result<(), Refusal>,
    ) -> Result<(), Refusal> {
        match request.purpose {
            Purpose::Basic { home_ned_m } => {
                result?;
                match request.command {
                    Command::Arm => {
                        self.home_ned_m = home_ned_m;
                        self.stage = Stage::Idle;
                        self.clear_carrot();
                    }
                    Command::Disarm { .. } => self.stage = Stage::Idle,
                    Command::Takeoff { .. } => {
                        self.stage = Stage::TakeoffWait;
                        self.set_mode(Mode::Takeoff);
                    }
                    Command::Land => {
                        self.stage = Stage::Landing;
                        self.set_mode(Mode::Land);
                    }
                    Command::Hold => {}
                }
                Ok(())
            }
            Purpose::HoldHere => Ok(()),
            Purpose::TakeoffMode => {
                result?;
                self.stage = Stage::TakeoffWait;
                self.set_mode(Mode::Takeoff);
                Ok(())
            }
            Purpose::LandMode => {
                result?;
                self.stage = Stage::Landing;
                self.set_mode(Mode::Land);
                Ok(())
            }
            Purpose::TakeoffOnArming => {
                if result.is_ok() {
                    self.stage = Stage::TakeoffWait;
                }
                Ok(())
            }
            Purpose::MissionTakeoff | Purpose::TakeoffItem => {
                match result {
                    Ok(()) => self.stage = Stage::TakeoffWait,
                    Err(e) => {
                        let what = if request.purpose == Purpose::MissionTakeoff {
                            "mission take-off"
                        } else {
                            "take-off"
                        };
                        self.text(Severity::Warning, format!("{what} refused: {e}"));
                    }
                }
                Ok(())
            }
            Purpose::SetpointTakeoff => {
                match result {
                    Ok(()) => self.stage = Stage::TakeoffWait,
                    Err(e) => self.text(Severity::Warning, format!("take-off refused: {e}")),
                }
                Ok(())
            }
            Purpose::LandNow => {
                match result {
                    Ok(()) | Err(Refusal::AlreadyThere) => self.stage = Stage::Landing,
                    Err(e) => self.text(Severity::Warning, format!("landing refused: {e}")),
                }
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

    /// Select a mode; what it does depends on where the vehicle is.
    fn select(&mut self, mode: Mode, cx: &mut Cx, state: &VehicleState) -> Result<(), Refusal> {
        let phase = cx.view.phase;
        match mode {
            Mode::Hold => {
                if phase.is_flying() {
                    self.hold_here(cx);
                }
                self.stage = Stage::Idle;
                self.set_mode(Mode::Hold);
                Ok(())
            }
            Mode::Takeoff => {
                if matches!(phase, Phase::Idle | Phase::Landed) {
                    cx.request(Command::Takeoff { altitude_m: None }, Purpose::TakeoffMode);
                } else {
                    self.set_mode(Mode::Takeoff);
                }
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
                cx.request(Command::Land, Purpose::LandMode);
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
                if self.current == 0 {
                    // A mission flown from its start jumps its full counts again.
                    self.jumps_done = vec![0; self.mission.len()];
                }
                self.set_mode(Mode::Mission);
                self.state = MissionState::Active;
                self.stage = Stage::Idle;
                if phase.is_armed() {
                    self.start_item(cx, state);
                }
                Ok(())
            }
            Mode::Return => {
                if !phase.is_flying() {
                    return Err(Refusal::NotFlying);
                }
                self.set_mode(Mode::Return);
                self.begin_return(cx);
                Ok(())
            }
            Mode::Offboard => {
                match phase {
                    Phase::Hold | Phase::Track => {
                        self.clear_carrot();
                        self.stage = Stage::Offboard;
                    }
                    // On the ground it lifts off when a setpoint asks to climb; a take-off
                    // under way goes on to the setpoints once it completes.
                    Phase::Disarmed | Phase::Idle | Phase::Landed => self.stage = Stage::Idle,
                    Phase::Takeoff => {}
                    Phase::Landing => return Err(Refusal::NotFlying),
                }
                self.set_mode(Mode::Offboard);
                Ok(())
            }
            Mode::Position | Mode::Altitude | Mode::Stabilized => {
                match phase {
                    Phase::Hold | Phase::Track => {
                        self.clear_carrot();
                        self.stage = Stage::Manual(ManualReference::start(&cx.view.reference));
                    }
                    // On the ground it takes off when the throttle is pushed up; a take-off
                    // under way goes on to the sticks once it completes.
                    Phase::Disarmed | Phase::Idle | Phase::Landed => self.stage = Stage::Idle,
                    Phase::Takeoff => {}
                    Phase::Landing => return Err(Refusal::NotFlying),
                }
                self.set_mode(mode);
                Ok(())
            }
            Mode::Follow => {
                if !phase.is_flying() || phase == Phase::Landing {
                    return Err(Refusal::NotFlying);
                }
                self.begin_guiding(cx, state);
                self.stage = Stage::Follow;
                self.set_mode(Mode::Follow);
                Ok(())
            }
            Mode::Orbit => self.start_orbit(
                OrbitRequest {
                    center_ne_m: None,
                    down_m: None,
                    radius_m: 1.0,
                    clockwise: true,
                    speed_m_s: None,
                    turns: None,
                },
                cx,
                state,
            ),
        }
    }

    fn start_orbit(
        &mut self,
        req: OrbitRequest,
        cx: &mut Cx,
        state: &VehicleState,
    ) -> Result<(), Refusal> {
        let phase = cx.view.phase;
        if !phase.is_flying() || phase == Phase::Landing {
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
        let [north, east] = req.center_ne_m.unwrap_or([here[0], here[1]]);
        let center = [north, east, req.down_m.unwrap_or(here[2])];
        if center.iter().any(|v| !v.is_finite()) {
            return Err(Refusal::BadParameter);
        }
        self.orbit.reset_turns();
        self.orbit_trim.reset();
        self.stage = Stage::Orbit {
            center,
            radius_m: req.radius_m,
            clockwise: req.clockwise,
            turns: req.turns,
        };
        self.begin_guiding(cx, state);
        self.set_mode(Mode::Orbit);
        Ok(())
    }

    /// Hold where the vehicle is.
    fn hold_here(&mut self, cx: &mut Cx) {
        cx.request(Command::Hold, Purpose::HoldHere);
        self.clear_carrot();
        self.stage = Stage::Idle;
    }

    fn begin_guiding(&mut self, cx: &Cx, state: &VehicleState) {
        if self.carrot.is_none() {
            self.carrot = Some(if cx.view.phase.is_flying() {
                cx.view.reference.pos_ned_m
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

    fn begin_return(&mut self, cx: &Cx) {
        let here = self.carrot.unwrap_or(cx.view.reference.pos_ned_m);
        let return_z = (self.home_ned_m[2] - self.config.rtl_return_alt_m).min(here[2]);
        let (to, by_mission) = self.return_destination(here);
        self.return_ne_m = to;
        self.landing_by_mission = by_mission;
        if by_mission {
            self.text(Severity::Info, "return: flying the mission landing");
        } else if to != [self.home_ned_m[0], self.home_ned_m[1]] {
            self.text(Severity::Info, "return: to the closest rally point");
        }
        self.carrot = Some(here);
        self.stage = Stage::Climb {
            target: [here[0], here[1], return_z],
            returning: true,
        };
    }

    /// Where a return from `here` goes (north/east, m), and whether it flies the mission's
    /// landing, by RTL_TYPE (as PX4's `RTL_TYPE`, the landing reached directly): 0 home;
    /// 1 the closest of the mission landing and the rally points, else home; 2 the mission
    /// landing if there is one, else home; 3 the closest of home, the mission landing and
    /// the rally points.
    fn return_destination(&self, here: [f64; 3]) -> ([f64; 2], bool) {
        let home = [self.home_ned_m[0], self.home_ned_m[1]];
        let dist = |p: [f64; 2]| (p[0] - here[0]).hypot(p[1] - here[1]);
        let landing = self.land_start_ne_m().map(|p| (p, true));
        let rally = self
            .rally_points
            .iter()
            .map(|&p| (p, false))
            .min_by(|a, b| dist(a.0).total_cmp(&dist(b.0)));
        let closest = |options: &[Option<([f64; 2], bool)>]| {
            options
                .iter()
                .flatten()
                .copied()
                .min_by(|a, b| dist(a.0).total_cmp(&dist(b.0)))
        };
        match self.config.rtl_type {
            1 => closest(&[landing, rally]).unwrap_or((home, false)),
            2 => landing.unwrap_or((home, false)),
            3 => closest(&[Some((home, false)), landing, rally]).unwrap_or((home, false)),
            _ => (home, false),
        }
    }

    fn land_now(&mut self, cx: &mut Cx) {
        cx.request(Command::Land, Purpose::LandNow);
        self.clear_carrot();
    }

    /// Advance to simulated time `now_s` with the latest estimate; the stack hands the
    /// output to the commander before the commander's `update` of the same step.
    pub fn update(&mut self, now_s: f64, state: &VehicleState, view: CommanderView) -> NavOutput {
        let mut cx = Cx::new(view);
        self.step(now_s, state, &mut cx);
        cx.out
    }

    fn step(&mut self, now_s: f64, state: &VehicleState, cx: &mut Cx) {
        let dt = (now_s - self.now_s).clamp(0.0, 0.1);
        self.guide(now_s, dt, state, cx);
        self.steer_yaw(cx, state, dt);
        self.slew_attitude(cx, state, dt);
    }

    /// Turn this step's reference heading towards the yaw goal at its rate (from the
    /// heading the commander holds); a reached heading goal is dropped (the commander then
    /// holds it).
    fn steer_yaw(&mut self, cx: &mut Cx, state: &VehicleState, dt: f64) {
        let Some(goal) = self.yaw_goal else {
            self.yaw_rate_rad_s = 0.0;
            return;
        };
        let Some(mut r) = cx.out.track else {
            return;
        };
        if r.attitude.is_some() {
            return;
        }
        let prev = cx.view.reference.yaw_rad;
        let (target, rate, direction) = match goal {
            YawGoal::Heading {
                rad,
                rate_rad_s,
                direction,
            } => (rad, rate_rad_s, direction),
            YawGoal::Roi(p) => {
                let dn = p[0] - state.pos_ned_m[0];
                let de = p[1] - state.pos_ned_m[1];
                if dn.hypot(de) < ROI_MIN_DISTANCE_M {
                    return;
                }
                (de.atan2(dn), self.config.auto_yaw_rate_rad_s, 0)
            }
        };
        let mut err = wrap_pi(target - prev);
        if err.abs() > 10.0 * YAW_GOAL_REACHED_RAD {
            let t = std::f64::consts::TAU;
            if direction > 0 && err < 0.0 {
                err += t;
            } else if direction < 0 && err > 0.0 {
                err -= t;
            }
        }
        // A trapezoid in rate: up at YAW_ACCEL_RAD_S2, at most `rate`, braking to stop at
        // the heading (a rate step put straight into the APID yaw law drove its gains to
        // their bound).
        let braking = (2.0 * YAW_ACCEL_RAD_S2 * err.abs()).sqrt();
        let want = err.signum() * rate.min(braking);
        let dv = YAW_ACCEL_RAD_S2 * dt;
        let rate_now = self.yaw_rate_rad_s + (want - self.yaw_rate_rad_s).clamp(-dv, dv);
        let step = (rate_now * dt).clamp(-err.abs(), err.abs());
        self.yaw_rate_rad_s = rate_now;
        r.yaw_rad = wrap_pi(prev + step);
        r.yaw_rate_rad_s = rate_now;
        if matches!(goal, YawGoal::Heading { .. }) && (err - step).abs() <= YAW_GOAL_REACHED_RAD {
            r.yaw_rad = target;
            r.yaw_rate_rad_s = 0.0;
            self.yaw_rate_rad_s = 0.0;
            self.yaw_goal = None;
        }
        cx.track(r);
    }

    /// Slew a given roll and pitch of this step's reference at [`ATTITUDE_SLEW_RAD_S`] from
    /// the last step's (from the vehicle's attitude when the first comes).
    fn slew_attitude(&mut self, cx: &mut Cx, state: &VehicleState, dt: f64) {
        let Some(mut r) = cx.out.track else {
            return;
        };
        let Some(mut a) = r.attitude else {
            self.attitude_slew_rad = None;
            return;
        };
        let prev = self
            .attitude_slew_rad
            .unwrap_or([state.euler_rad[0], state.euler_rad[1]]);
        let max = ATTITUDE_SLEW_RAD_S * dt;
        a.roll_rad = prev[0] + (a.roll_rad - prev[0]).clamp(-max, max);
        a.pitch_rad = prev[1] + (a.pitch_rad - prev[1]).clamp(-max, max);
        self.attitude_slew_rad = Some([a.roll_rad, a.pitch_rad]);
        r.attitude = Some(a);
        cx.track(r);
    }

    fn guide(&mut self, now_s: f64, dt: f64, state: &VehicleState, cx: &mut Cx) {
        self.now_s = now_s;
        let phase = cx.view.phase;

        // The vehicle disarmed (landed, or killed): nothing to guide.
        if !phase.is_armed() {
            self.stage = Stage::Idle;
            self.clear_carrot();
            return;
        }
        // A mission selected before arming starts when the vehicle is armed.
        if phase == Phase::Idle
            && self.mode == Mode::Mission
            && self.state == MissionState::Active
            && self.stage == Stage::Idle
        {
            self.start_item(cx, state);
            return;
        }
        if phase == Phase::Idle && self.mode == Mode::Offboard && self.stage == Stage::Idle {
            let climb = match self.offboard {
                Some(OffboardSetpoint::Trajectory(t)) => climb_request(&t, state),
                Some(OffboardSetpoint::Attitude(a)) => {
                    (a.thrust() > self.thrust.1 + THRUST_CLIMB_MARGIN).then_some(None)
                }
                None => None,
            };
            if let Some(height_m) = climb {
                cx.request(
                    Command::Takeoff {
                        altitude_m: height_m,
                    },
                    Purpose::SetpointTakeoff,
                );
            }
            return;
        }
        if phase == Phase::Idle && self.mode.manual().is_some() && self.stage == Stage::Idle {
            let l = self.manual_limits();
            if expo_deadzone(self.sticks.throttle, l.expo, l.deadzone) > THROTTLE_CLIMB {
                cx.request(
                    Command::Takeoff { altitude_m: None },
                    Purpose::SetpointTakeoff,
                );
            }
            return;
        }
        if phase == Phase::Idle && self.mode == Mode::Takeoff && self.stage == Stage::Idle {
            cx.request(
                Command::Takeoff { altitude_m: None },
                Purpose::TakeoffOnArming,
            );
            return;
        }

        match self.stage {
            Stage::Idle => {}
            Stage::Offboard => match self.offboard {
                Some(OffboardSetpoint::Trajectory(traj)) => {
                    self.offboard_att_rad = None;
                    self.offboard_age_s += dt;
                    let traj = offboard::extrapolate(&traj, self.offboard_age_s);
                    let r = self.offboard_reference(&cx.view.reference, &traj, state, dt);
                    cx.track(r);
                }
                Some(OffboardSetpoint::Attitude(a)) => {
                    let r = self.attitude_reference(&a, state, dt);
                    cx.track(r);
                }
                None => {}
            },
            Stage::Manual(mut m) => {
                if let Some(mode) = self.mode.manual() {
                    let l = self.manual_limits();
                    let r = m.step(mode, &self.sticks, &l, state, dt);
                    self.stage = Stage::Manual(m);
                    cx.track(r);
                }
            }
            Stage::TakeoffWait => {
                if phase == Phase::Hold {
                    self.carrot = Some(cx.view.reference.pos_ned_m);
                    self.stage = Stage::Idle;
                    if self.mode == Mode::Takeoff {
                        self.set_mode(Mode::Hold);
                    } else if self.mode == Mode::Offboard {
                        self.clear_carrot();
                        self.stage = Stage::Offboard;
                    } else if self.mode.manual().is_some() {
                        self.clear_carrot();
                        self.stage = Stage::Manual(ManualReference::start(&cx.view.reference));
                    } else {
                        self.verify_item(StageEnd::TakenOff, cx, state);
                    }
                } else if !matches!(phase, Phase::Takeoff) {
                    self.stage = Stage::Idle;
                }
            }
            Stage::Climb { target, returning } => {
                let r = self.step_carrot(target, dt);
                self.track(cx, r);
                if (state.pos_ned_m[2] - target[2]).abs() < 0.05
                    && self.carrot.is_some_and(|c| c == target)
                {
                    if returning && self.landing_by_mission {
                        match self.land_start_index() {
                            Some(i) => {
                                self.current = i;
                                self.state = MissionState::Active;
                                self.emit(NavEvent::CurrentChanged(self.current_seq()));
                                self.start_item(cx, state);
                            }
                            None => self.landing_by_mission = false,
                        }
                    }
                    if returning && !self.landing_by_mission {
                        let to = [self.return_ne_m[0], self.return_ne_m[1], target[2]];
                        self.begin_leg(state, to, self.config.acceptance_radius_m, AfterLeg::Land);
                    } else if !returning {
                        self.stage = Stage::HoldAt { point: target };
                        self.verify_item(StageEnd::Arrived, cx, state);
                    }
                }
            }
            Stage::Leg {
                start,
                target,
                acceptance_m,
                then,
            } => {
                if self.cruise_m_s > self.config.follower_max_speed_m_s {
                    self.step_profile(cx, target, self.cruise_m_s, dt);
                } else {
                    let course = state.vel_ned_m_s[1].atan2(state.vel_ned_m_s[0]);
                    let out = self.waypoint.update(
                        state.pos_ned_m,
                        course,
                        &[start, target],
                        self.config.waypoint_lookahead_m,
                    );
                    let r = self.step_carrot(out.lookahead_ned, dt);
                    self.track(cx, r);
                }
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
                        AfterLeg::Land => self.land_now(cx),
                        AfterLeg::Hold => self.stage = Stage::HoldAt { point: target },
                    }
                }
            }
            Stage::Turn { point, heading_rad } => {
                let r = self.step_carrot(point, dt);
                self.track(cx, r);
                let off = wrap_pi(state.euler_rad[2] - heading_rad).abs();
                if self.yaw_goal.is_none() && off <= TURN_REACHED_RAD {
                    self.stage = Stage::HoldAt { point };
                    self.verify_item(StageEnd::Arrived, cx, state);
                }
            }
            Stage::Wait { point, until_s } => {
                let r = self.step_carrot(point, dt);
                self.track(cx, r);
                if now_s >= until_s {
                    self.stage = Stage::HoldAt { point };
                    self.verify_item(StageEnd::Arrived, cx, state);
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
                self.orbit_trim.update(
                    state.pos_ned_m,
                    center,
                    radius_m,
                    self.config.orbit_radius_trim_gain_1_s,
                    self.config.orbit_center_trim_gain_1_s,
                    dt,
                );
                let out = self.orbit.update(
                    state.pos_ned_m,
                    course,
                    center,
                    radius_m,
                    dir,
                    self.config.orbit_lookahead_m,
                );
                let lp = self.orbit_trim.apply(out.lookahead_ned, center, radius_m);
                let r = self.step_carrot(lp, dt);
                self.track(cx, r);
                if let Some(goal) = turns
                    && self.orbit.turns() >= goal
                {
                    let point = self.carrot.unwrap_or(state.pos_ned_m);
                    self.stage = Stage::HoldAt { point };
                    if self.mode == Mode::Orbit {
                        self.set_mode(Mode::Hold);
                    } else {
                        self.verify_item(StageEnd::Orbited, cx, state);
                    }
                }
            }
            Stage::Landing => {
                if matches!(phase, Phase::Landed) {
                    self.stage = Stage::Idle;
                    self.verify_item(StageEnd::Landed, cx, state);
                } else if phase != Phase::Landing {
                    self.stage = Stage::Idle;
                }
            }
            Stage::HoldAt { point } => {
                let r = self.step_carrot(point, dt);
                self.track(cx, r);
            }
            Stage::Follow => self.follow(cx, state, dt),
        }
    }

    /// Follow Me: fly the speed profile to the point beside the target (at most
    /// FLW_TGT_MAX_VEL), facing the target; without a live target, hold.
    fn follow(&mut self, cx: &mut Cx, state: &VehicleState, dt: f64) {
        let target = self.follow_target.filter(|t| !t.is_lost(self.now_s));
        let Some(target) = target else {
            if !self.follow_lost_said {
                self.follow_lost_said = true;
                self.text(Severity::Warning, "Follow: no target position, holding");
            }
            let point = self.carrot.unwrap_or(state.pos_ned_m);
            let r = self.step_carrot(point, dt);
            self.track(cx, r);
            return;
        };
        let settings = self.follow_settings();
        let mut goal = follow_point(&target, &settings, self.now_s, self.home_ned_m[2]);
        // Never above the envelope's height.
        let ceiling = self.home_ned_m[2] - super::envelope::MAX_HEIGHT_M;
        goal[2] = goal[2].max(ceiling);
        let speed_m_s = self
            .config
            .follow_max_speed_m_s
            .min(self.config.max_speed_m_s);
        self.step_profile(cx, goal, speed_m_s, dt);
        self.yaw_goal = Some(YawGoal::Roi(target.position_at(self.now_s)));
    }

    /// The reference of an Offboard step ([`offboard::advance`]). A position on every axis
    /// without a velocity is a point to go to: the reference flies there on the speed
    /// profile at up to the envelope's speed (`max_speed_m_s`) and 1 m/s vertically, as
    /// PX4's position controller limits the velocity a position step asks for.
    fn offboard_reference(
        &mut self,
        from: &PositionReference,
        traj: &Trajectory,
        state: &VehicleState,
        dt: f64,
    ) -> PositionReference {
        let limits = offboard::VelocityStepLimits {
            horizontal_m_s2: OFFBOARD_VELOCITY_STEP_M_S2,
            vertical_m_s2: self.config.vertical_accel_m_s2,
        };
        let mut r = offboard::advance(from, traj, &limits, dt);
        r.attitude = None;
        // North and east flown as velocities: the point they move leads the vehicle by at
        // most the manual modes' leash, so a lag is not caught up with an overshoot.
        if traj.pos_ned_m[0].is_none() && traj.vel_ned_m_s[0].is_some() {
            leash_horizontal(&mut r.pos_ned_m, &state.pos_ned_m, POSITION_LEASH_M);
        }
        if let ([Some(x), Some(y), Some(z)], [None, None, None]) =
            (traj.pos_ned_m, traj.vel_ned_m_s)
        {
            let c = &self.config;
            let limits = ProfileLimits {
                speed_h_m_s: c.max_speed_m_s.min(OFFBOARD_SPEED_M_S),
                speed_v_m_s: OFFBOARD_VERTICAL_SPEED_M_S,
                accel_h_m_s2: c.accel_m_s2,
                accel_v_m_s2: c.vertical_accel_m_s2,
            };
            let start = self.carrot.unwrap_or(from.pos_ned_m);
            let p = SpeedProfile::step(start, self.carrot_vel_ned_m_s, [x, y, z], limits, dt);
            self.carrot = Some(p.pos_ned_m);
            self.carrot_vel_ned_m_s = p.vel_ned_m_s;
            r.pos_ned_m = p.pos_ned_m;
            r.vel_ned_m_s = p.vel_ned_m_s;
            r.acc_ned_m_s2 = p.acc_ned_m_s2;
        } else {
            self.clear_carrot();
        }
        r
    }

    /// The reference of an Offboard attitude step: the attitude (or the one the body rates
    /// turn, small-angle: Euler rates = body rates) and the thrust go straight to the
    /// attitude laws; the position part is where the vehicle is, so that a mode taking over
    /// holds there.
    fn attitude_reference(
        &mut self,
        a: &AttitudeSetpoint,
        state: &VehicleState,
        dt: f64,
    ) -> PositionReference {
        self.clear_carrot();
        let (euler, yaw_rate, thrust) = match *a {
            AttitudeSetpoint::Attitude {
                euler_rad,
                yaw_rate_rad_s,
                thrust,
            } => {
                self.offboard_att_rad = None;
                (euler_rad, yaw_rate_rad_s.unwrap_or(0.0), thrust)
            }
            AttitudeSetpoint::Rates {
                rates_frd_rad_s,
                thrust,
            } => {
                let att = self.offboard_att_rad.get_or_insert(state.euler_rad);
                for i in 0..2 {
                    att[i] = (att[i] + rates_frd_rad_s[i] * dt)
                        .clamp(-RATES_MAX_TILT_RAD, RATES_MAX_TILT_RAD);
                }
                att[2] = super::control::wrap_pi(att[2] + rates_frd_rad_s[2] * dt);
                (*att, rates_frd_rad_s[2], thrust)
            }
        };
        PositionReference {
            pos_ned_m: state.pos_ned_m,
            vel_ned_m_s: state.vel_ned_m_s,
            yaw_rad: euler[2],
            yaw_rate_rad_s: yaw_rate,
            attitude: Some(AttitudeCommand {
                roll_rad: euler[0],
                pitch_rad: euler[1],
                thrust_n: Some(thrust * self.thrust.0),
            }),
            ..PositionReference::default()
        }
    }

    /// Forget the carrot (the next stage starts from the reference or the vehicle).
    fn clear_carrot(&mut self) {
        self.carrot = None;
        self.carrot_vel_ned_m_s = [0.0; 3];
    }

    /// Fly the carrot to `goal` on the speed profile of fast legs ([`SpeedProfile`]) at up to
    /// `speed_h_m_s` horizontally, and track it with its velocity and acceleration.
    fn step_profile(&mut self, cx: &mut Cx, goal: [f64; 3], speed_h_m_s: f64, dt: f64) {
        let c = &self.config;
        let limits = ProfileLimits {
            speed_h_m_s,
            speed_v_m_s: c.vertical_speed_m_s,
            accel_h_m_s2: c.accel_m_s2,
            accel_v_m_s2: c.vertical_accel_m_s2,
        };
        let from = self.carrot.unwrap_or(goal);
        let p = SpeedProfile::step(from, self.carrot_vel_ned_m_s, goal, limits, dt);
        self.carrot = Some(p.pos_ned_m);
        self.carrot_vel_ned_m_s = p.vel_ned_m_s;
        let yaw_rad = cx.view.reference.yaw_rad;
        cx.track(PositionReference {
            pos_ned_m: p.pos_ned_m,
            vel_ned_m_s: p.vel_ned_m_s,
            acc_ned_m_s2: p.acc_ned_m_s2,
            yaw_rad,
            ..PositionReference::default()
        });
    }

    /// Move the carrot towards `goal` at no more than the speed limits; returns it.
    fn step_carrot(&mut self, goal: [f64; 3], dt: f64) -> [f64; 3] {
        self.carrot_vel_ned_m_s = [0.0; 3];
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

    /// Track the point `pos` with the heading the commander holds.
    fn track(&mut self, cx: &mut Cx, pos: [f64; 3]) {
        let yaw_rad = cx.view.reference.yaw_rad;
        cx.track(PositionReference {
            pos_ned_m: pos,
            yaw_rad,
            ..PositionReference::default()
        });
    }
}

/// On the ground in Offboard, an attitude setpoint asks to climb with this much thrust above
/// the hover fraction.
const THRUST_CLIMB_MARGIN: f64 = 0.05;
/// On the ground in a manual mode, the shaped throttle stick above this takes off.
const THROTTLE_CLIMB: f64 = 0.3;

/// On the ground in Offboard: the take-off a setpoint asks for, as the height above the
/// vehicle (None = `MIS_TAKEOFF_ALT`), when it asks to climb: a position 0.3 m or more above
/// the vehicle, or an upward velocity or acceleration.
fn climb_request(traj: &Trajectory, state: &VehicleState) -> Option<Option<f64>> {
    const CLIMB_M: f64 = 0.3;
    if let Some(z) = traj.pos_ned_m[2] {
        let height = state.pos_ned_m[2] - z;
        return (height >= CLIMB_M).then_some(Some(height));
    }
    let up = traj.vel_ned_m_s[2].is_some_and(|v| v < -0.1)
        || traj.acc_ned_m_s2[2].is_some_and(|a| a < -0.1);
    up.then_some(None)
}
