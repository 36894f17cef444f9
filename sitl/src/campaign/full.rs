//! Campaign flights on the full flight stack (`sitl campaign --stack full`, `sitl tune
//! --stack full`): each flight is the orbit mission as `sitl fly orbit` flies it (take-off,
//! 3.5 turns of the 0.5 m circle, landing), flown in process by the autopilot's own
//! [`FlightStack`](autopilot::flight::stack::FlightStack) — the EKF on the simulated sensors,
//! the commander, the navigator — against the simulator's [`World`](simulator::world::World)
//! ([`crate::missions::fly_in_process_with`], the same lockstep loop as the two processes).
//!
//! The draw perturbs the truth only, as in the harness: the world's mass and inertia, each
//! motor's gain, the wind (none, Dryden or a gust from the world file), and the world's seed
//! (every sensor's noise and the turbulence). The autopilot keeps its nominal model. The
//! harness's estimate-error levels (`--noise-levels`) do not apply: the estimate is the EKF's,
//! from sensors whose noise is the world file's; a full-stack campaign accepts only level 1
//! (`docs/performance.md`, Robustness campaigns).

use autopilot::flight::commander::Phase;
use autopilot::flight::navigator::Mode;
use autopilot::flight::stack::StackConfig;
use autopilot::{ControllerConfig, ControllerKind};
use serde::{Deserialize, Serialize};
use simulator::world::{WorldConfig, WorldError};

use super::{Campaign, FlightRecord};
use crate::fly_mission::{orbit_radius_rms, tracking_integrals};
use crate::metrics::AxisValues;
use crate::missions::{self, Mission};
use crate::trace::TraceSample;

/// What a campaign's flights fly: the idealised harness (true state, no estimator, commander
/// or navigator; the scenario's reference) or the autopilot's whole flight stack on the orbit
/// mission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Stack {
    /// The controllers on the true state, tracking the scenario's reference.
    #[default]
    Harness,
    /// The autopilot's flight stack (EKF, commander, navigator) flying the orbit mission.
    Full,
}

impl Stack {
    /// "harness" or "full".
    pub fn name(self) -> &'static str {
        match self {
            Stack::Harness => "harness",
            Stack::Full => "full",
        }
    }

    /// Whether this is the harness (the default, left out of the campaign files so that
    /// they stay as before).
    pub fn is_harness(&self) -> bool {
        *self == Stack::Harness
    }
}

/// The simulated time a full-stack flight may take at most, s: the orbit mission lands and
/// disarms after about 60 s, and the flight ends there.
pub const MISSION_CAP_S: f64 = 120.0;

/// The name a full-stack campaign gives its scenario in its files.
pub const FULL_SCENARIO: &str = "orbit";

/// A full-stack flight diverged when the truth strayed this far from the reference, m
/// (the paper circle's threshold).
pub const MAX_POSITION_ERROR_M: f64 = 10.0;

/// …or tilted more than this, rad (the paper circle's threshold).
pub const MAX_TILT_RAD: f64 = 1.4;

/// How a full-stack flight's mission went.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MissionOutcome {
    /// The navigator reported the mission complete.
    pub finished: bool,
    /// The flight ended disarmed (after the landing).
    pub landed: bool,
    /// RMS of the orbit's radius error once on the circle, m (as `sitl fly orbit` reports
    /// it; None when the vehicle never reached the circle).
    pub orbit_radius_rms_m: Option<f64>,
}

impl MissionOutcome {
    /// Whether the mission was flown to the end: finished, landed, and on the circle.
    pub fn completed(&self) -> bool {
        self.finished && self.landed && self.orbit_radius_rms_m.is_some()
    }
}

/// The world file and the autopilot configuration the full-stack flights start from.
#[derive(Debug, Clone)]
pub struct FullStack {
    /// The nominal world (`config/world/mambo.toml`); each flight perturbs a copy.
    pub world: WorldConfig,
    /// The autopilot (`config/autopilot/mambo.toml`); each flight sets its law and gains.
    pub stack: StackConfig,
}

impl FullStack {
    /// The shipped world and autopilot configurations under `config_dir`.
    pub fn load(config_dir: &std::path::Path) -> Result<Self, super::SetupError> {
        let world = WorldConfig::load(&config_dir.join("world").join("mambo.toml"), 1)?;
        let stack = StackConfig::load(&config_dir.join("autopilot").join("mambo.toml"))?;
        Ok(Self { world, stack })
    }
}

/// Fly flight `i` of `c` on the full stack with the law's parameter set `params`.
pub fn fly(c: &Campaign, full: &FullStack, i: usize, params: &ControllerConfig) -> FlightRecord {
    let (controller, d) = c.spec.flight(i);
    let draw = c.draw(d);
    let mut world = full.world.clone();
    world.seed = draw.flight_seed;
    world.wind = c.wind_config(&draw);
    let b = &mut world.airframe.body;
    draw.scale_body(
        &mut b.mass_kg,
        [
            &mut b.inertia_xx_kg_m2,
            &mut b.inertia_yy_kg_m2,
            &mut b.inertia_zz_kg_m2,
        ],
    );
    let origin = world.initial_pos_ned_m;
    let mut stack = full.stack.clone();
    stack.controller = controller;
    stack.controller_config = *params;
    let flown = missions::fly_in_process_with(
        Mission::Orbit,
        world,
        stack,
        c.spec.duration_s,
        draw.motor_gain,
    );
    record(i, controller, draw, origin, flown)
}

fn record(
    index: usize,
    controller: ControllerKind,
    draw: super::draw::Draw,
    origin: [f64; 3],
    flown: Result<missions::InProcessMission, WorldError>,
) -> FlightRecord {
    let zero = AxisValues::from_array([0.0; 6]);
    let Ok(flown) = flown else {
        // The draws keep the body's mass and inertia positive, so the world always builds;
        // were it not to, the flight did not fly and counts as diverged.
        return FlightRecord {
            index,
            controller,
            draw,
            diverged: true,
            t_end_s: 0.0,
            ise: zero,
            iae: zero,
            ise_pos: 0.0,
            iae_pos: 0.0,
            rms_position_error_m: None,
            max_height_m: None,
            mission: None,
        };
    };
    let rec = &flown.records;
    // Step k's status answers the sensor frame of its time: the truth then is the one after
    // step k − 1 (the autopilot's log pairs them so, from the truth it received).
    let mut samples = Vec::with_capacity(rec.len());
    let mut orbiting = Vec::new();
    let mut diverged = false;
    let mut end = rec.len();
    let mut max_height_m: f64 = 0.0;
    let mut truth = [0.0; 3];
    let mut att = [0.0; 3];
    for (k, r) in rec.iter().enumerate() {
        if k > 0 {
            let p = rec[k - 1].pos_ned_m;
            truth = std::array::from_fn(|j| p[j] - origin[j]);
            att = rec[k - 1].euler_rad;
        }
        max_height_m = max_height_m.max(-truth[2]);
        let s = &r.status;
        if att[0].abs() > MAX_TILT_RAD || att[1].abs() > MAX_TILT_RAD {
            diverged = true;
        }
        if let (Some(reference), Some(att_ref)) = (s.reference, s.att_ref_rad) {
            let e: [f64; 3] = std::array::from_fn(|j| reference.pos_ned_m[j] - truth[j]);
            let err = e.iter().map(|v| v * v).sum::<f64>().sqrt();
            if err > MAX_POSITION_ERROR_M {
                diverged = true;
            }
            samples.push(TraceSample {
                t_s: s.time_us as f64 * 1e-6,
                pos_ned_m: truth,
                pos_ref_ned_m: reference.pos_ned_m,
                att_rad: att,
                att_ref_rad: att_ref,
                u: s.u,
            });
            if s.phase == Phase::Track && s.mode == Mode::Mission {
                orbiting.push(truth);
            }
        }
        if diverged {
            end = k + 1;
            break;
        }
    }
    let (iae, ise) = tracking_integrals(&samples);
    let t_end_s = rec[..end].last().map_or(0.0, |r| r.time_us as f64 * 1e-6);
    let landed = !diverged
        && rec.iter().any(|r| r.status.phase.is_armed())
        && rec.last().is_some_and(|r| !r.status.phase.is_armed());
    let mission = MissionOutcome {
        finished: flown.mission_complete && !diverged,
        landed,
        orbit_radius_rms_m: orbit_radius_rms(orbiting),
    };
    FlightRecord {
        index,
        controller,
        draw,
        diverged,
        t_end_s,
        ise,
        iae,
        ise_pos: ise.x + ise.y + ise.z,
        iae_pos: iae.x + iae.y + iae.z,
        // The orbit's radius error (the 3-D error to the reference holds the follower's
        // 0.195 m lookahead); None (a failed flight) unless the mission was flown to the end.
        rms_position_error_m: mission
            .orbit_radius_rms_m
            .filter(|v| mission.completed() && v.is_finite()),
        max_height_m: Some(max_height_m),
        mission: Some(mission),
    }
}
