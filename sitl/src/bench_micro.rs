//! Micro-benchmarks for `sitl bench` (the criterion benches time the same calls): one
//! control step of each law, one RK4 step of the rigid body, one world step (physics
//! sub-steps, wind and every sensor). Each figure is the median over repeated timing loops.

use std::hint::black_box;
use std::time::Instant;

use autopilot::ControllerKind;
use autopilot::flight::control::Controller;
use autopilot::flight::stack::StackConfig;
use autopilot::flight::types::{PositionReference, VehicleState};
use nalgebra::Vector3;
use simulator::environment::Disturbance;
use simulator::model::rigid_body::{RigidBody, RigidBodyState};
use simulator::world::{World, WorldConfig, WorldError};

/// How long each timing loop runs and how many there are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Repeats {
    /// Calls per timing loop.
    pub calls: u32,
    /// Timing loops (the median is reported).
    pub loops: u32,
}

impl Default for Repeats {
    fn default() -> Self {
        Self {
            calls: 2000,
            loops: 21,
        }
    }
}

/// Median over `r.loops` loops of the time per call of `f`, µs.
pub fn median_us(r: Repeats, mut f: impl FnMut()) -> f64 {
    let calls = r.calls.max(1);
    let mut per_call: Vec<f64> = (0..r.loops.max(1))
        .map(|_| {
            let t = Instant::now();
            for _ in 0..calls {
                f();
            }
            t.elapsed().as_secs_f64() * 1e6 / f64::from(calls)
        })
        .collect();
    per_call.sort_by(f64::total_cmp);
    per_call[per_call.len() / 2]
}

/// A hover-like state 5 cm off the reference, tilted a little, for the control laws.
pub fn control_inputs() -> (VehicleState, PositionReference) {
    let state = VehicleState {
        pos_ned_m: [0.05, -0.03, -0.95],
        vel_ned_m_s: [0.01, 0.02, -0.01],
        euler_rad: [0.01, -0.02, 0.1],
        euler_rate_rad_s: [0.001, 0.002, -0.001],
    };
    let reference = PositionReference {
        pos_ned_m: [0.0, 0.0, -1.0],
        yaw_rad: 0.1,
        ..PositionReference::default()
    };
    (state, reference)
}

/// A fresh controller of `kind` from the stack configuration.
pub fn controller(stack: &StackConfig, kind: ControllerKind) -> Controller {
    Controller::new(kind, &stack.controller_config, stack.nominal)
}

/// One control step of `kind`, µs (the controller is rebuilt for each loop so that its
/// integrators start from the same state).
pub fn control_step_us(stack: &StackConfig, kind: ControllerKind, r: Repeats) -> f64 {
    let (state, reference) = control_inputs();
    let fresh = controller(stack, kind);
    let mut c = fresh.clone();
    let mut n = 0u32;
    median_us(r, || {
        if n % r.calls.max(1) == 0 {
            c = fresh.clone();
        }
        n = n.wrapping_add(1);
        black_box(c.update(black_box(&state), black_box(&reference), 0.005));
    })
}

/// One RK4 step of the rigid body (dt = the world's control period over its sub-steps) at
/// the hover command, µs.
pub fn physics_step_us(world: &WorldConfig, r: Repeats) -> f64 {
    let initial = RigidBodyState::at_rest(Vector3::new(0.0, 0.0, -1.0), 0.0);
    let mut body = RigidBody::new(world.airframe, initial);
    let hover = simulator::world::hover_command(&world.airframe);
    let dt = world.control_period_s / f64::from(world.physics_substeps.max(1));
    let d = Disturbance::default();
    let mut n = 0u32;
    median_us(r, || {
        if n % r.calls.max(1) == 0 {
            body = RigidBody::new(world.airframe, initial);
        }
        n = n.wrapping_add(1);
        body.step(black_box([hover; 4]), &d, Vector3::zeros(), dt);
        black_box(body.state());
    })
}

/// One world step (all physics sub-steps, wind, every sensor) at the hover command, µs.
pub fn world_step_us(world: &WorldConfig, r: Repeats) -> Result<f64, WorldError> {
    let mut w = World::new(world.clone())?;
    let hover = w.hover_command();
    Ok(median_us(r, || {
        black_box(w.step(black_box([hover; 4])));
    }))
}
