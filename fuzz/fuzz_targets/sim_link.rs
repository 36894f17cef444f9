//! The simulator link, both directions, through the code the two processes run:
//!
//! - autopilot side: the bytes the simulator sends → `lockstep::read_next` (the loop's
//!   reader) → `FrameAssembler` → `lockstep::step_on_frame` (scripted arm and take-off, one
//!   stack step at the frame's simulated time) → the `HIL_ACTUATOR_CONTROLS` answer;
//! - simulator side: the bytes the autopilot sends → `server::receive` (the server's reader)
//!   → `server::on_autopilot_message` → `World::step` and `server::step_frames`, or the
//!   COMMAND_ACK and the new truth rate.
//!
//! First byte: bit 0 / bit 1 select the sides (neither = both); bits 2..7 the size of the
//! TCP reads (1..64 bytes). Second byte: bit 0 puts a "no data yet" (WouldBlock) between
//! reads. The rest is the stream. Checks: every read terminates (a stall would exhaust the
//! bounded loop and fail), motor commands stay in 0..1, the estimate stays finite, the world
//! stays finite, and every answer encodes to a frame that reads back.

#![no_main]

use std::io::{ErrorKind, Read};
use std::time::{Duration, Instant};

use autopilot::flight::commander::{AutoFlight, AutoPilotScript};
use autopilot::flight::stack::FlightStack;
use autopilot::link::gcs::{COMPONENT_ID, Encoder, SYSTEM_ID};
use autopilot::link::lockstep::{LockstepStep, SimRead, read_next, step_on_frame};
use autopilot::link::sim::{Assembled, FrameAssembler};
use libfuzzer_sys::fuzz_target;
use mambo_fuzz::{Input, check_motors, check_stack, stack_config, world_config};
use mavlink::MavlinkReader;
use mavlink::dialects::common::MavMessage;
use simulator::bridge::frame_encoder;
use simulator::bridge::server::{
    FromAutopilot, Received, on_autopilot_message, receive, step_frames,
};
use simulator::world::World;

/// A TCP stream as the readers see it: short reads, optional WouldBlock between them
/// (the socket's read timeout), then end of stream.
struct Stream<'a> {
    data: &'a [u8],
    pos: usize,
    chunk: usize,
    idle_between: bool,
    idle_now: bool,
}

impl Read for Stream<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.idle_between && self.idle_now {
            self.idle_now = false;
            return Err(ErrorKind::WouldBlock.into());
        }
        self.idle_now = true;
        let n = self.chunk.min(buf.len()).min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

/// Read calls a stream of `len` bytes can need: each returns a frame, consumes at least
/// one byte, or is one WouldBlock between two of those.
fn read_bound(len: usize) -> usize {
    3 * len + 16
}

fn autopilot_side(stream: Stream, len: usize) {
    let mut stack = FlightStack::new(stack_config().clone());
    let mut script = AutoPilotScript::new(AutoFlight {
        arm_at_s: 0.1,
        altitude_m: 1.5,
        hold_s: 0.5,
    });
    let mut assembler = FrameAssembler::new();
    let mut reader = MavlinkReader::new(stream);
    let mut encoder = Encoder::new(SYSTEM_ID, COMPONENT_ID);
    let mut closed = false;
    for _ in 0..read_bound(len) {
        match read_next(&mut reader) {
            SimRead::Message(msg) => {
                let Assembled::Frame(frame) = assembler.push(&msg) else {
                    continue;
                };
                let LockstepStep { output, answer, .. } =
                    step_on_frame(&mut stack, Some(&mut script), &frame);
                check_motors(&output.motor_cmd);
                check_stack(&stack);
                let bytes = encoder.encode(&answer);
                let mut back = MavlinkReader::new(&bytes[..]);
                match back.read_any_message::<MavMessage>() {
                    Ok((_, MavMessage::HIL_ACTUATOR_CONTROLS(d))) => {
                        assert_eq!(d.time_usec, frame.time_us);
                        assert!(d.controls.iter().all(|c| (0.0..=1.0).contains(c)));
                    }
                    other => panic!("answer does not read back: {other:?}"),
                }
            }
            SimRead::Idle | SimRead::Skipped => {}
            SimRead::Closed => {
                closed = true;
                break;
            }
        }
    }
    assert!(
        closed,
        "the autopilot's reader did not reach the end of the stream"
    );
}

fn simulator_side(stream: Stream, len: usize) {
    static WORLD: std::sync::OnceLock<World> = std::sync::OnceLock::new();
    let mut world = WORLD
        .get_or_init(|| match World::new(world_config().clone()) {
            Ok(w) => w,
            Err(e) => panic!("fuzz setup: world: {e}"),
        })
        .clone();
    let period_us = world.control_period_us();
    let mut reader = MavlinkReader::new(stream);
    let deadline = Instant::now() + Duration::from_secs(3600);
    let mut truth_rate = Some(1u64);
    let mut sim_encoder = frame_encoder();
    let mut buf = Vec::with_capacity(512);
    let mut closed = false;
    for _ in 0..read_bound(len) {
        match receive(&mut reader, deadline) {
            Ok(Received::Message(h, m)) => match on_autopilot_message(&h, &m, period_us) {
                FromAutopilot::Actuators(cmd) => {
                    check_motors(&cmd);
                    let out = world.step(cmd);
                    let t = world.truth();
                    assert!(
                        t.pos_ned_m
                            .iter()
                            .chain(&t.vel_ned_m_s)
                            .all(|v| v.is_finite()),
                        "world not finite: {t:?}"
                    );
                    let due = truth_rate.is_some_and(|n| world.step_count() % n == 0);
                    step_frames(&out, due, &mut sim_encoder, &mut buf);
                    assert!(!buf.is_empty());
                }
                FromAutopilot::Command { ack, truth_every } => {
                    if let Some(r) = truth_every {
                        assert!(r != Some(0), "a truth decimation of 0 steps");
                        truth_rate = r;
                    }
                    buf.clear();
                    sim_encoder.encode_into(&ack, &mut buf);
                    assert!(!buf.is_empty());
                }
                FromAutopilot::Ignored => {}
            },
            Ok(Received::Closed) => {
                closed = true;
                break;
            }
            Ok(other) => panic!("the server's reader gave {other:?} before the deadline"),
            Err(e) => panic!("the server's reader failed: {e}"),
        }
    }
    assert!(
        closed,
        "the simulator's reader did not reach the end of the stream"
    );
}

fn run(data: &[u8]) {
    let mut inp = Input::new(data);
    let mode = inp.u8();
    let idle = inp.u8() & 1 != 0;
    let bytes = inp.rest();
    let stream = || Stream {
        data: bytes,
        pos: 0,
        chunk: usize::from(mode >> 2) + 1,
        idle_between: idle,
        idle_now: false,
    };
    let (ap, sim) = match mode & 3 {
        1 => (true, false),
        2 => (false, true),
        _ => (true, true),
    };
    if ap {
        autopilot_side(stream(), bytes.len());
    }
    if sim {
        simulator_side(stream(), bytes.len());
    }
}

fuzz_target!(|data: &[u8]| run(data));
