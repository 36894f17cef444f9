//! The perturbed truths a campaign flies: the paper's Euler plant and the Mambo rigid body
//! with a drawn mass and inertia, per-motor gains, wind and estimate errors
//! (`docs/performance.md`, Robustness campaigns).
//!
//! Only the truth is perturbed: the controllers and the mixer keep the nominal model
//! (`spec/architecture.md`: "robustness runs perturb the truth only").

use autopilot::flight::control::mixer::Mixer;
use autopilot::flight::types::VehicleState;
use nalgebra::Vector3;
use simulator::airframe::{MamboAirframe, PaperAirframe};
use simulator::environment::Disturbance;
use simulator::environment::perturbation::BodyScale;
use simulator::environment::wind::{Wind, WindConfig};
use simulator::model::paper_plant::{PaperPlant, PaperState};
use simulator::model::rigid_body::{RigidBody, RigidBodyState};
use simulator::rng::GaussianSource;

use super::draw::Draw;
use crate::harness::{LoopPlant, measured_paper, measured_rigid_body};

/// One-σ estimate errors at noise level 1, with their correlation times. Level k scales every
/// σ by k. Level 1 is about what the SITL's EKF achieves in hover (`docs/sitl.md`, Measured:
/// position RMS 13–22 mm) and the simulated gyro's noise at 200 Hz.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Position error σ, m, and its correlation time, s.
    pub pos_m: (f64, f64),
    /// Velocity error σ, m/s, and its correlation time, s.
    pub vel_m_s: (f64, f64),
    /// Euler-angle error σ, rad, and its correlation time, s.
    pub euler_rad: (f64, f64),
    /// Euler-rate error σ, rad/s (white, redrawn every physics step).
    pub rate_rad_s: f64,
}

/// The level-1 estimate errors [E].
pub const NOISE_LEVEL_1: NoiseModel = NoiseModel {
    pos_m: (0.015, 1.0),
    vel_m_s: (0.02, 0.5),
    euler_rad: (0.005, 0.5),
    rate_rad_s: 0.0123,
};

/// First-order Gauss–Markov errors on what the controller sees (12 channels).
#[derive(Debug, Clone)]
struct EstimateError {
    sigma: [f64; 12],
    tau_s: [f64; 12],
    x: [f64; 12],
    rng: GaussianSource,
}

impl EstimateError {
    fn new(level: f64, seed: u64) -> Self {
        let m = NOISE_LEVEL_1;
        let mut sigma = [0.0; 12];
        let mut tau_s = [0.0; 12];
        for i in 0..3 {
            (sigma[i], tau_s[i]) = (m.pos_m.0 * level, m.pos_m.1);
            (sigma[3 + i], tau_s[3 + i]) = (m.vel_m_s.0 * level, m.vel_m_s.1);
            (sigma[6 + i], tau_s[6 + i]) = (m.euler_rad.0 * level, m.euler_rad.1);
            // Zero correlation time: white.
            (sigma[9 + i], tau_s[9 + i]) = (m.rate_rad_s * level, 0.0);
        }
        let mut rng = GaussianSource::new(seed, 0xE57);
        let mut x = [0.0; 12];
        for (xi, s) in x.iter_mut().zip(sigma) {
            *xi = s * rng.standard_normal();
        }
        Self {
            sigma,
            tau_s,
            x,
            rng,
        }
    }

    fn advance(&mut self, dt_s: f64) {
        if self.sigma.iter().all(|s| *s == 0.0) {
            return;
        }
        for i in 0..12 {
            let z = self.rng.standard_normal();
            if self.tau_s[i] > 0.0 {
                let phi = (-dt_s / self.tau_s[i]).exp();
                self.x[i] = phi * self.x[i] + self.sigma[i] * (1.0 - phi * phi).sqrt() * z;
            } else {
                self.x[i] = self.sigma[i] * z;
            }
        }
    }

    fn apply(&self, s: VehicleState) -> VehicleState {
        let mut out = s;
        for i in 0..3 {
            out.pos_ned_m[i] += self.x[i];
            out.vel_ned_m_s[i] += self.x[3 + i];
            out.euler_rad[i] += self.x[6 + i];
            out.euler_rate_rad_s[i] += self.x[9 + i];
        }
        out
    }
}

/// The paper's plant with a drawn mass and inertia, and estimate errors. Wind and motor gains
/// do not apply: the model has neither air nor rotors.
pub struct PerturbedPaper {
    plant: PaperPlant,
    u: [f64; 4],
    error: EstimateError,
    seen: VehicleState,
}

impl PerturbedPaper {
    /// The nominal airframe `a` perturbed by `draw`, starting at rest at `pos`, `yaw`.
    pub fn new(a: PaperAirframe, draw: &Draw, pos: [f64; 3], yaw_rad: f64) -> Self {
        let mut a = a;
        draw.scale_body(
            &mut a.mass_kg,
            [
                &mut a.inertia_xx_kg_m2,
                &mut a.inertia_yy_kg_m2,
                &mut a.inertia_zz_kg_m2,
            ],
        );
        let plant = PaperPlant::new(
            a,
            PaperState {
                pos_ned_m: pos,
                euler_rad: [0.0, 0.0, yaw_rad],
                ..PaperState::default()
            },
        );
        let error = EstimateError::new(draw.noise_level, draw.flight_seed);
        let seen = error.apply(measured_paper(plant.state()));
        Self {
            plant,
            u: [0.0; 4],
            error,
            seen,
        }
    }
}

impl LoopPlant for PerturbedPaper {
    fn measured(&self) -> VehicleState {
        self.seen
    }

    fn apply(&mut self, u: [f64; 4]) -> [f64; 4] {
        self.u = u;
        u
    }

    fn step(&mut self, d: &Disturbance, dt_s: f64) {
        self.plant.step(self.u, d, dt_s);
        self.error.advance(dt_s);
        self.seen = self.error.apply(measured_paper(self.plant.state()));
    }

    fn truth_pos_ned_m(&self) -> [f64; 3] {
        self.plant.state().pos_ned_m
    }
}

/// The Mambo rigid body with a drawn mass and inertia, per-motor gains, wind and estimate
/// errors, flown through the nominal mixer.
pub struct PerturbedMambo {
    body: RigidBody,
    mixer: Mixer,
    motor_gain: [f64; 4],
    motor_cmd: [f64; 4],
    wind: Wind,
    t_s: f64,
    error: EstimateError,
    seen: VehicleState,
}

impl PerturbedMambo {
    /// The nominal airframe `a` perturbed by `draw`, in the wind `wind`, flown through `mixer`.
    pub fn new(
        a: MamboAirframe,
        mixer: Mixer,
        wind: &WindConfig,
        draw: &Draw,
        pos: [f64; 3],
        yaw_rad: f64,
    ) -> Self {
        let mut a = a;
        let b = &mut a.body;
        draw.scale_body(
            &mut b.mass_kg,
            [
                &mut b.inertia_xx_kg_m2,
                &mut b.inertia_yy_kg_m2,
                &mut b.inertia_zz_kg_m2,
            ],
        );
        let scale = BodyScale {
            mass_kg: a.body.mass_kg,
            inertia_kg_m2: [
                a.body.inertia_xx_kg_m2,
                a.body.inertia_yy_kg_m2,
                a.body.inertia_zz_kg_m2,
            ],
        };
        let body = RigidBody::new(a, RigidBodyState::at_rest(Vector3::from(pos), yaw_rad));
        let error = EstimateError::new(draw.noise_level, draw.flight_seed);
        let seen = error.apply(measured_rigid_body(body.state()));
        Self {
            body,
            mixer,
            motor_gain: draw.motor_gain,
            motor_cmd: [0.0; 4],
            wind: Wind::new(wind, draw.flight_seed, scale),
            t_s: 0.0,
            error,
            seen,
        }
    }
}

impl LoopPlant for PerturbedMambo {
    fn measured(&self) -> VehicleState {
        self.seen
    }

    fn apply(&mut self, u: [f64; 4]) -> [f64; 4] {
        let m = self.mixer.mix(u);
        // A motor of gain g turns the command c into what a nominal motor does at g·c. The U
        // returned (for the chatter index) is what the nominal motors would apply.
        for i in 0..4 {
            self.motor_cmd[i] = (m.motor_cmd[i] * self.motor_gain[i]).clamp(0.0, 1.0);
        }
        self.mixer.u_from_thrusts(m.thrust_n)
    }

    fn step(&mut self, d: &Disturbance, dt_s: f64) {
        let w = self.wind.sample(self.t_s, dt_s);
        let total = Disturbance {
            lin_acc_ned_m_s2: std::array::from_fn(|i| {
                d.lin_acc_ned_m_s2[i] + w.disturbance.lin_acc_ned_m_s2[i]
            }),
            ang_acc_rad_s2: std::array::from_fn(|i| {
                d.ang_acc_rad_s2[i] + w.disturbance.ang_acc_rad_s2[i]
            }),
        };
        self.body.step(self.motor_cmd, &total, w.vel_ned_m_s, dt_s);
        self.t_s += dt_s;
        self.error.advance(dt_s);
        self.seen = self.error.apply(measured_rigid_body(self.body.state()));
    }

    fn truth_pos_ned_m(&self) -> [f64; 3] {
        self.body.state().pos_ned_m.into()
    }
}
