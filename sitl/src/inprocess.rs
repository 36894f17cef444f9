//! The SITL loop in one process: the simulator's [`World`] and the autopilot's
//! [`FlightStack`] on one simulated clock, exchanging exactly the MAVLink frames the two
//! processes exchange over TCP (encoded to bytes and decoded again, so with the same f32
//! quantisation), in the same lockstep order:
//!
//! ```text
//! sensors(t=0) → stack → motors(0) → world.step → sensors(t=Ts) → stack → …
//! ```
//!
//! Given the same seed, the same world and autopilot configuration and the same scripted
//! flight, it commands the same motors, step for step, as `simulator serve` +
//! `autopilot run --auto-takeoff …` (checked by the end-to-end tests), and it does so without
//! sockets or wall-clock time.

use autopilot::flight::commander::{AutoFlight, AutoPilotScript};
use autopilot::flight::stack::{FlightStack, StackConfig, Status};
use autopilot::link::gcs::{COMPONENT_ID, Encoder, SYSTEM_ID};
use autopilot::link::lockstep::{command_due, step_on_frame_with};
use autopilot::link::sim::{Assembled, FrameAssembler};
use mavlink::dialects::common::MavMessage;
use simulator::bridge::{FrameEncoder, actuator_commands, frame_encoder, sensor_messages};
use simulator::world::{World, WorldConfig, WorldError};

/// One lockstep step as the simulator saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LockstepRecord {
    /// Simulated time of the sensor frame the autopilot answered, µs.
    pub time_us: u64,
    /// The motor commands the simulator decoded from the answer (f32 on the wire).
    pub motor_cmd: [f64; 4],
    /// True position after the world stepped with them, NED, m.
    pub pos_ned_m: [f64; 3],
    /// True attitude then, ZYX Euler angles (roll, pitch, yaw), rad.
    pub euler_rad: [f64; 3],
    /// The stack's status after the step.
    pub status: Status,
}

/// What to fly.
#[derive(Debug, Clone)]
pub struct InProcessSpec {
    /// The world (truth, sensors, wind, seed).
    pub world: WorldConfig,
    /// The autopilot.
    pub stack: StackConfig,
    /// The scripted flight (as `autopilot run --auto-takeoff`).
    pub flight: AutoFlight,
    /// Stop after this much simulated time, s.
    pub duration_s: Option<f64>,
    /// Stop once the scripted flight has landed and disarmed.
    pub exit_after_landing: bool,
    /// Hard cap on steps (a safety net for open-ended runs).
    pub max_steps: u64,
}

fn round_trip(
    msgs: &[MavMessage],
    encoder: &mut FrameEncoder,
    buf: &mut Vec<u8>,
) -> Vec<MavMessage> {
    buf.clear();
    encoder.encode_all_into(msgs, buf);
    // A read-ahead buffer of the bytes' size: the default (16 KiB, zeroed on creation) cost
    // a third of a step's instructions when made twice per step.
    let mut reader = mavlink::MavlinkReader::with_capacity(buf.len(), &buf[..]);
    let mut out = Vec::with_capacity(msgs.len());
    for _ in 0..msgs.len() {
        match reader.read_any_message::<MavMessage>() {
            Ok((_, m)) => out.push(m),
            Err(_) => break,
        }
    }
    out
}

/// Fly `spec` and return every step.
pub fn fly(spec: &InProcessSpec) -> Result<Vec<LockstepRecord>, WorldError> {
    let mut script = AutoPilotScript::new(spec.flight);
    let exit_after_landing = spec.exit_after_landing;
    let duration = spec.duration_s;
    fly_with(
        spec.world.clone(),
        spec.stack.clone(),
        spec.max_steps,
        |t_s, stack, status| {
            if let Some(status) = status {
                if duration.is_some_and(|d| t_s >= d) {
                    return false;
                }
                if exit_after_landing && script.is_done() && !status.phase.is_armed() {
                    return false;
                }
                return true;
            }
            // A refused command is logged by `command_due`, as in `autopilot run`.
            command_due(&mut script, t_s, stack);
            true
        },
    )
}

/// Fly with `hook` driving the stack: it is called before each step with `None` (to give
/// commands at simulated time `t_s`) and after it with the step's status (return false to
/// stop). At most `max_steps` steps.
pub fn fly_with(
    world: WorldConfig,
    stack: StackConfig,
    max_steps: u64,
    hook: impl FnMut(f64, &mut FlightStack, Option<&Status>) -> bool,
) -> Result<Vec<LockstepRecord>, WorldError> {
    fly_with_motor_gain(world, stack, max_steps, [1.0; 4], hook)
}

/// [`fly_with`] on a truth whose motors are not the nominal ones: a motor of gain `g` turns
/// the command `c` the autopilot sends into what a nominal motor does at `g·c` (clamped to
/// 0..1), as the harness's perturbed Mambo does (robustness campaigns, `--motor-spread`).
/// Gains of exactly 1 leave the commands untouched (the same flight as [`fly_with`]).
pub fn fly_with_motor_gain(
    world: WorldConfig,
    stack: StackConfig,
    max_steps: u64,
    motor_gain: [f64; 4],
    mut hook: impl FnMut(f64, &mut FlightStack, Option<&Status>) -> bool,
) -> Result<Vec<LockstepRecord>, WorldError> {
    let nominal_motors = motor_gain == [1.0; 4];
    let mut world = World::new(world)?;
    let mut stack = FlightStack::new(stack);
    let mut assembler = FrameAssembler::new();
    let mut records = Vec::new();
    let mut sim_encoder = frame_encoder();
    let mut ap_encoder = Encoder::new(SYSTEM_ID, COMPONENT_ID);
    let mut buf = Vec::with_capacity(512);
    let mut out = world.initial_output();
    for _ in 0..max_steps {
        let mut answer = None;
        for msg in round_trip(&sensor_messages(&out), &mut sim_encoder, &mut buf) {
            if let Assembled::Frame(frame) = assembler.push(&msg) {
                answer = Some(step_on_frame_with(&mut stack, &frame, |t_s, stack| {
                    hook(t_s, stack, None);
                }));
            }
        }
        let Some((output, reply)) = answer else { break };
        let time_us = output.status.time_us;
        buf.clear();
        ap_encoder.encode_into(&reply, &mut buf);
        let decoded = mavlink::MavlinkReader::with_capacity(buf.len(), &buf[..])
            .read_any_message::<MavMessage>();
        let motor_cmd = match decoded {
            Ok((_, MavMessage::HIL_ACTUATOR_CONTROLS(d))) => actuator_commands(&d),
            _ => [0.0; 4],
        };
        out = if nominal_motors {
            world.step(motor_cmd)
        } else {
            world.step(std::array::from_fn(|i| {
                (motor_cmd[i] * motor_gain[i]).clamp(0.0, 1.0)
            }))
        };
        records.push(LockstepRecord {
            time_us,
            motor_cmd,
            pos_ned_m: world.truth().pos_ned_m.into(),
            euler_rad: {
                let (r, p, y) = world.truth().att_body_to_ned.euler_angles();
                [r, p, y]
            },
            status: output.status,
        });
        if !hook(time_us as f64 * 1e-6, &mut stack, Some(&output.status)) {
            break;
        }
    }
    Ok(records)
}
