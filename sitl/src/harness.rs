//! The in-process closed loop: a plant and a controller on one simulated clock.
//! No sockets, no threads, no wall clock — a run is a pure function of its inputs.
//!
//! Each control step at t = k·Ts: read the plant state (truth), evaluate the reference,
//! run the controller once, mix (rigid body only), record the sample and the metrics,
//! then advance the plant by `physics_substeps` RK4 steps with the inputs held and the
//! disturbance evaluated at each sub-step's start.

use autopilot::flight::control::mixer::Mixer;
use autopilot::flight::control::wrap_pi;
use autopilot::flight::types::VehicleState;
use autopilot::{Controller, ControllerConfig, ControllerKind, NominalModel};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use simulator::airframe::{MamboAirframe, PaperAirframe};
use simulator::environment::Disturbance;
use simulator::environment::perturbation::{BodyScale, PaperPerturbation};
use simulator::model::paper_plant::{PaperPlant, PaperState};
use simulator::model::rigid_body::{RigidBody, RigidBodyState};

use crate::metrics::{MetricsAccumulator, RunMetrics};
use crate::scenarios::{InitialStateSpec, Scenario};
use crate::trace::{RunTrace, TraceSample};

/// Which plant is the truth: one name on the command line (`--plant`) and in campaign files
/// ("paper" or "mambo").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum PlantChoice {
    /// The paper's idealised Euler model (Eqs. 1-10).
    Paper,
    /// The 6-DOF Mambo rigid body, through the mixer and motor limits.
    Mambo,
}

impl PlantChoice {
    /// "paper" or "mambo", as the command line and campaign files name it.
    pub fn name(self) -> &'static str {
        match self {
            PlantChoice::Paper => "paper",
            PlantChoice::Mambo => "mambo",
        }
    }
}

impl std::fmt::Display for PlantChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Which plant is the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlantSpec {
    /// The paper's Euler-form model, driven by U1..U4 directly.
    Paper(PaperAirframe),
    /// The Mambo rigid body, driven through the mixer and its motor limits.
    Mambo(MamboAirframe),
}

impl PlantSpec {
    /// Mass and inertias of the truth, for disturbances given as forces or torques.
    pub fn body_scale(&self) -> BodyScale {
        match self {
            PlantSpec::Paper(a) => BodyScale {
                mass_kg: a.mass_kg,
                inertia_kg_m2: [a.inertia_xx_kg_m2, a.inertia_yy_kg_m2, a.inertia_zz_kg_m2],
            },
            PlantSpec::Mambo(a) => BodyScale {
                mass_kg: a.body.mass_kg,
                inertia_kg_m2: [
                    a.body.inertia_xx_kg_m2,
                    a.body.inertia_yy_kg_m2,
                    a.body.inertia_zz_kg_m2,
                ],
            },
        }
    }

    /// Which of the two plants this is.
    pub fn choice(&self) -> PlantChoice {
        match self {
            PlantSpec::Paper(_) => PlantChoice::Paper,
            PlantSpec::Mambo(_) => PlantChoice::Mambo,
        }
    }

    /// "paper" or "mambo".
    pub fn name(&self) -> &'static str {
        self.choice().name()
    }
}

/// Everything one run needs.
#[derive(Debug, Clone)]
pub struct RunSpec<'a> {
    /// The scenario (reference, timing, perturbation parameters, seed).
    pub scenario: &'a Scenario,
    /// The truth.
    pub plant: PlantSpec,
    /// The control law.
    pub controller: ControllerKind,
    /// The law's parameter set.
    pub controller_config: &'a ControllerConfig,
    /// What the controller and mixer assume about the airframe.
    pub nominal: NominalModel,
    /// Whether the §4.2 perturbation acts.
    pub perturbed: bool,
    /// Record a trace sample every step (false keeps only the metrics).
    pub record_trace: bool,
}

/// The outcome of one run.
#[derive(Debug, Clone)]
pub struct RunResult {
    /// The law that flew.
    pub controller: ControllerKind,
    /// Whether the perturbation acted.
    pub perturbed: bool,
    /// The indices.
    pub metrics: RunMetrics,
    /// True when a divergence threshold was crossed (the run then stopped early).
    pub diverged: bool,
    /// Simulated time reached, s.
    pub t_end_s: f64,
    /// The largest height the truth rose above its starting point, m (up, −z of NED).
    pub max_height_m: f64,
    /// The time series (empty unless `record_trace`).
    pub trace: RunTrace,
}

/// A plant the closed loop can fly: the harness reads it, drives it and steps it.
///
/// The two shipped plants implement it; tests implement it too (e.g. the paper's z-up
/// equations behind a mirror adapter, to check the NED implementation).
pub trait LoopPlant {
    /// What the controller sees (truth in the in-process harness). NED/FRD.
    fn measured(&self) -> VehicleState;
    /// Turn the controller's U into what the plant applies; returns the U actually applied
    /// (after the mixer and motor limits, where there are any).
    fn apply(&mut self, u: [f64; 4]) -> [f64; 4];
    /// Advance by `dt_s` with the last applied input and the disturbance `d` held.
    fn step(&mut self, d: &Disturbance, dt_s: f64);
    /// The truth's position, NED m (by default what the controller sees: the truth).
    fn truth_pos_ned_m(&self) -> [f64; 3] {
        self.measured().pos_ned_m
    }
}

/// What the controller sees of the paper plant: its state, which is already in Euler form.
pub fn measured_paper(s: &PaperState) -> VehicleState {
    VehicleState {
        pos_ned_m: s.pos_ned_m,
        vel_ned_m_s: s.vel_ned_m_s,
        euler_rad: s.euler_rad,
        euler_rate_rad_s: s.euler_rate_rad_s,
    }
}

/// What the controller sees of the rigid body: ZYX Euler angles and their rates from the
/// quaternion and the body rates.
pub fn measured_rigid_body(s: &RigidBodyState) -> VehicleState {
    VehicleState {
        pos_ned_m: s.pos_ned_m.into(),
        vel_ned_m_s: s.vel_ned_m_s.into(),
        euler_rad: s.euler_zyx_rad(),
        euler_rate_rad_s: s.euler_rates_rad_s(),
    }
}

struct PaperLoop {
    plant: PaperPlant,
    u: [f64; 4],
}

impl LoopPlant for PaperLoop {
    fn measured(&self) -> VehicleState {
        measured_paper(self.plant.state())
    }

    fn apply(&mut self, u: [f64; 4]) -> [f64; 4] {
        self.u = u;
        u
    }

    fn step(&mut self, d: &Disturbance, dt_s: f64) {
        self.plant.step(self.u, d, dt_s);
    }
}

struct MamboLoop {
    body: RigidBody,
    mixer: Mixer,
    motor_cmd: [f64; 4],
}

impl LoopPlant for MamboLoop {
    fn measured(&self) -> VehicleState {
        measured_rigid_body(self.body.state())
    }

    fn apply(&mut self, u: [f64; 4]) -> [f64; 4] {
        let m = self.mixer.mix(u);
        self.motor_cmd = m.motor_cmd;
        self.mixer.u_from_thrusts(m.thrust_n)
    }

    fn step(&mut self, d: &Disturbance, dt_s: f64) {
        self.body.step(self.motor_cmd, d, Vector3::zeros(), dt_s);
    }
}

/// The scenario's initial position (NED, m) and yaw (rad).
pub fn initial_pose(scenario: &Scenario) -> ([f64; 3], f64) {
    match scenario.initial_state {
        InitialStateSpec::BelowReferenceStart => {
            let r = scenario.reference.at(0.0);
            ([r.pos_ned_m[0], r.pos_ned_m[1], 0.0], r.yaw_rad)
        }
        InitialStateSpec::Literal => ([0.0, 0.0, 0.0], 1.0),
    }
}

/// Fly one run on the plant of `spec.plant`.
pub fn run(spec: &RunSpec<'_>) -> RunResult {
    let (pos, yaw) = initial_pose(spec.scenario);
    match spec.plant {
        PlantSpec::Paper(a) => run_on(
            spec,
            PaperLoop {
                plant: PaperPlant::new(
                    a,
                    PaperState {
                        pos_ned_m: pos,
                        euler_rad: [0.0, 0.0, yaw],
                        ..PaperState::default()
                    },
                ),
                u: [0.0; 4],
            },
        ),
        PlantSpec::Mambo(a) => run_on(
            spec,
            MamboLoop {
                body: RigidBody::new(a, RigidBodyState::at_rest(Vector3::from(pos), yaw)),
                mixer: Mixer::new(&spec.nominal),
                motor_cmd: [0.0; 4],
            },
        ),
    }
}

/// Fly one run on `plant` (its initial state is the plant's own; `spec.plant` only names it).
pub fn run_on<P: LoopPlant>(spec: &RunSpec<'_>, mut plant: P) -> RunResult {
    let sc = spec.scenario;
    let dt = sc.control_period_s;
    let substeps = sc.physics_substeps.max(1);
    let h = dt / f64::from(substeps);
    let steps = sc.steps();
    let mut controller = Controller::new(spec.controller, spec.controller_config, spec.nominal);
    let mut perturbation =
        PaperPerturbation::new(sc.perturbation, sc.seed, spec.plant.body_scale());
    let mut metrics = MetricsAccumulator::new(sc.rms_window_start_s);
    let mut samples = Vec::with_capacity(if spec.record_trace { steps } else { 0 });
    let mut diverged = false;
    let mut t_end = 0.0;
    // The state after each step is measured once, for the divergence check and as the next
    // step's input.
    let mut state = plant.measured();
    let start_down_m = plant.truth_pos_ned_m()[2];
    let mut max_height_m = 0.0_f64;

    for k in 0..steps {
        let t = k as f64 * dt;
        let reference = sc.reference.at(t);
        let out = controller.update(&state, &reference, dt);
        let u_applied = plant.apply(out.u);
        let mut errors = [0.0; 6];
        for i in 0..3 {
            errors[i] = reference.pos_ned_m[i] - state.pos_ned_m[i];
            errors[3 + i] = out.att_ref_rad[i] - state.euler_rad[i];
        }
        errors[5] = wrap_pi(errors[5]);
        metrics.add(t, dt, errors, u_applied);
        if spec.record_trace {
            samples.push(TraceSample {
                t_s: t,
                pos_ned_m: state.pos_ned_m,
                pos_ref_ned_m: reference.pos_ned_m,
                att_rad: state.euler_rad,
                att_ref_rad: out.att_ref_rad,
                u: u_applied,
            });
        }

        for j in 0..substeps {
            let ts = t + f64::from(j) * h;
            let d = if spec.perturbed {
                perturbation.at(ts)
            } else {
                Disturbance::default()
            };
            plant.step(&d, h);
        }
        t_end = t + dt;
        let height_m = start_down_m - plant.truth_pos_ned_m()[2];
        if height_m > max_height_m {
            max_height_m = height_m;
        }

        let next = plant.measured();
        let pos_err = (0..3)
            .map(|i| (reference.pos_ned_m[i] - next.pos_ned_m[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let finite = next
            .pos_ned_m
            .iter()
            .chain(next.euler_rad.iter())
            .chain(next.vel_ned_m_s.iter())
            .all(|v| v.is_finite());
        if !finite
            || pos_err > sc.divergence.max_position_error_m
            || next.euler_rad[0].abs() > sc.divergence.max_tilt_rad
            || next.euler_rad[1].abs() > sc.divergence.max_tilt_rad
        {
            diverged = true;
            break;
        }
        state = next;
    }

    RunResult {
        controller: spec.controller,
        perturbed: spec.perturbed,
        metrics: metrics.finish(),
        diverged,
        t_end_s: t_end,
        max_height_m,
        trace: RunTrace {
            controller: spec.controller.name().to_string(),
            perturbed: spec.perturbed,
            samples,
        },
    }
}
