//! The lockstep loop over the simulator link: for each `HIL_SENSOR`, run the flight stack
//! once at the frame's simulated time and answer with `HIL_ACTUATOR_CONTROLS`.
//!
//! Failure behaviour: if the simulator closes the connection, or sends nothing for
//! `stall_timeout` of wall time, the loop ends with [`LinkEnd::SimulatorClosed`] or
//! [`LinkEnd::SimulatorStalled`]; the binary logs it and exits with code 3.
//!
//! A flight log that cannot be written (a full disk, a file-size limit) does not end the
//! flight, as PX4 flies on without its SD card (`src/modules/logger/log_writer_file.cpp`
//! stops its writer on a write error): that log stops, a CRITICAL STATUSTEXT says so once, and the
//! failure is in [`LinkReport::failed_logs`] (the binary exits with code 4 at the end).

use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use mavlink::MavlinkReader;
use mavlink::dialects::common::{HEARTBEAT_DATA, MavAutopilot, MavMessage, MavState, MavType};
use mavlink::error::MessageReadError;
use sim_link_io::{Endpoint, SpinGate, SpinReader, Stream};
use tokio_util::sync::CancellationToken;

use super::flight_log::FlightLog;
use super::gcs::{COMPONENT_ID, Encoder, LinkWake, SYSTEM_ID, lock};
use super::sim::{Assembled, FrameAssembler, actuator_message};
use super::ulog_recorder::{RecorderConfig, UlogRecorder};
use crate::flight::commander::{AutoPilotScript, Command, Refusal};
use crate::flight::navigator::Severity;
use crate::flight::sensors::SensorFrame;
use crate::flight::stack::{FlightStack, StackOutput};

/// Settings of the simulator link.
#[derive(Debug, Clone)]
pub struct LockstepOptions {
    /// The simulator: PX4's TCP address, or a Unix-domain socket (`--sim unix:PATH`).
    pub sim: Endpoint,
    /// Give up connecting after this long (wall time).
    pub connect_timeout: Duration,
    /// Declare the simulator stalled after this long without a message (wall time).
    pub stall_timeout: Duration,
    /// CSV flight log, one row per step, written at least every second
    /// ([`super::flight_log`]).
    pub log: Option<PathBuf>,
    /// Stop after this much simulated time, s (None: run until the simulator goes).
    pub duration_s: Option<f64>,
    /// Stop once a scripted flight has landed and disarmed.
    pub exit_when_script_done: bool,
    /// Before each blocking read, ask for the next frame without sleeping for this long
    /// (0: off; [`SpinReader`]), while the simulator answers within it ([`SpinGate`]: not
    /// when it is paced).
    pub spin_wait: Duration,
    /// ULog flight logs, one per flight ([`super::ulog_recorder`]); None writes none.
    pub ulog: Option<RecorderConfig>,
    /// Woken after a step that changed what the links tell at once
    /// ([`FlightStack::link_watch`]); None: no links listen.
    pub link_wake: Option<LinkWake>,
}

/// Why the loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkEnd {
    /// Shut down on request (Ctrl-C).
    Shutdown,
    /// The requested duration, or the scripted flight, is complete.
    Finished,
    /// The simulator closed the connection.
    SimulatorClosed,
    /// The simulator sent nothing for the stall timeout.
    SimulatorStalled,
}

/// Figures of a finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkReport {
    /// Why it ended.
    pub end: LinkEnd,
    /// Steps flown.
    pub steps: u64,
    /// Simulated time reached, s.
    pub sim_time_s: f64,
    /// Wall time from the first frame, s.
    pub wall_time_s: f64,
    /// The flight logs that could not be written, each "what, file: why" (empty when all
    /// were written).
    pub failed_logs: Vec<String>,
}

/// The flight logs of the loop, each dropped at its first write error (module doc).
struct Logs {
    csv: Option<FlightLog>,
    csv_path: Option<PathBuf>,
    ulog: Option<UlogRecorder>,
    ulog_dir: Option<PathBuf>,
    failed: Vec<String>,
}

impl Logs {
    /// The CSV log failed with `e`: stop it and say so.
    fn csv_failed(&mut self, stack: &Mutex<FlightStack>, e: &std::io::Error) {
        let file = self
            .csv_path
            .as_ref()
            .map_or_else(String::new, |p| p.display().to_string());
        tracing::error!("CSV flight log {file}: {e}; no more rows are written");
        lock(stack).tell(Severity::Critical, "CSV flight log write failed".into());
        self.failed.push(format!("CSV flight log {file}: {e}"));
        self.csv = None;
    }

    /// The ULog failed with `e`: stop it and say so.
    fn ulog_failed(&mut self, stack: &Mutex<FlightStack>, e: &std::io::Error) {
        let file = self
            .ulog
            .as_ref()
            .and_then(|r| r.files().last().cloned())
            .or_else(|| self.ulog_dir.clone())
            .map_or_else(String::new, |p| p.display().to_string());
        tracing::error!("ULog flight log {file}: {e}; no more ULog is written");
        {
            let mut stack = lock(stack);
            // No file is being written any more: the log list may serve the part written.
            stack.set_flight_log(None);
            stack.tell(Severity::Critical, "Flight log write failed".into());
        }
        self.failed.push(format!("ULog flight log {file}: {e}"));
        self.ulog = None;
    }

    /// Write everything buffered to the OS.
    fn flush(&mut self, stack: &Mutex<FlightStack>) {
        if let Some(Err(e)) = self.csv.as_mut().map(FlightLog::flush) {
            self.csv_failed(stack, &e);
        }
        if let Some(Err(e)) = self.ulog.as_mut().map(UlogRecorder::flush) {
            self.ulog_failed(stack, &e);
        }
    }
}

fn connect(
    options: &LockstepOptions,
    shutdown: &CancellationToken,
) -> anyhow::Result<Option<Stream>> {
    let deadline = Instant::now() + options.connect_timeout;
    // Bounded by the deadline; PX4 retries the same way until the simulator is up.
    loop {
        if shutdown.is_cancelled() {
            return Ok(None);
        }
        match Stream::connect(&options.sim, Duration::from_millis(200)) {
            Ok(s) => return Ok(Some(s)),
            Err(e) if Instant::now() >= deadline => {
                return Err(e).with_context(|| {
                    format!(
                        "no simulator at {} after {:.1} s",
                        options.sim,
                        options.connect_timeout.as_secs_f64()
                    )
                });
            }
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

/// What one read from the simulator link gave.
// Short-lived: each message is handled as soon as it is read.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum SimRead {
    /// A message of the common dialect.
    Message(MavMessage),
    /// Nothing arrived within the socket's read timeout.
    Idle,
    /// The simulator closed the connection, or the socket failed.
    Closed,
    /// A CRC-valid frame the dialect cannot parse: skipped (the reader has consumed it).
    Skipped,
}

/// The next message from the simulator link. Generic over the byte source so that the
/// fuzzer and the tests drive the loop's own reading with bytes.
pub fn read_next<R: std::io::Read>(reader: &mut MavlinkReader<R>) -> SimRead {
    match reader.read_any_message::<MavMessage>() {
        Ok((_, msg)) => SimRead::Message(msg),
        Err(MessageReadError::Io(e))
            if matches!(
                e.kind(),
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
            ) =>
        {
            SimRead::Idle
        }
        Err(MessageReadError::Io(_)) => SimRead::Closed,
        // A corrupt frame: skip it (the reader resynchronises on the next magic byte).
        Err(_) => SimRead::Skipped,
    }
}

/// A scripted command the stack refused, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefusedCommand {
    /// The command.
    pub command: Command,
    /// The stack's reason.
    pub why: Refusal,
}

/// Give `stack` the commands of `script` due at simulated time `now_s`; each refused one is
/// logged (`tracing::warn!`) and returned.
pub fn command_due(
    script: &mut AutoPilotScript,
    now_s: f64,
    stack: &mut FlightStack,
) -> Vec<RefusedCommand> {
    let mut refused = Vec::new();
    for command in script.due(now_s, stack.phase()) {
        if let Err(why) = stack.command(command) {
            tracing::warn!(cmd = ?command, %why, "scripted command refused");
            refused.push(RefusedCommand { command, why });
        }
    }
    refused
}

/// One lockstep step on a complete sensor frame: `before` at the frame's simulated time (s,
/// to give the stack its commands), the stack stepped at that time, and the
/// `HIL_ACTUATOR_CONTROLS` to answer with.
pub fn step_on_frame_with(
    stack: &mut FlightStack,
    frame: &SensorFrame,
    before: impl FnOnce(f64, &mut FlightStack),
) -> (StackOutput, MavMessage) {
    let now_us = frame.time_us;
    before(now_us as f64 * 1e-6, stack);
    let output = stack.step(frame, now_us);
    let answer = actuator_message(now_us, output.motor_cmd, output.status.phase.is_armed());
    (output, answer)
}

/// What one lockstep step of [`step_on_frame`] gave.
#[derive(Debug, Clone)]
pub struct LockstepStep {
    /// The stack's output.
    pub output: StackOutput,
    /// The `HIL_ACTUATOR_CONTROLS` to answer with.
    pub answer: MavMessage,
    /// The scripted commands due this step that the stack refused.
    pub refused: Vec<RefusedCommand>,
}

/// One lockstep step on a complete sensor frame: the scripted commands due at the frame's
/// simulated time ([`command_due`]), the stack stepped at that time, and the answer.
pub fn step_on_frame(
    stack: &mut FlightStack,
    script: Option<&mut AutoPilotScript>,
    frame: &SensorFrame,
) -> LockstepStep {
    let mut refused = Vec::new();
    let (output, answer) = step_on_frame_with(stack, frame, |now_s, stack| {
        if let Some(s) = script {
            refused = command_due(s, now_s, stack);
        }
    });
    LockstepStep {
        output,
        answer,
        refused,
    }
}

/// How long one blocking read waits before the loop checks for a shutdown request.
const POLL: Duration = Duration::from_millis(100);

/// Connect to the simulator and fly in lockstep until the simulator goes, the run is
/// complete, or `shutdown`. This is the hot loop of the process: it runs on a thread of its
/// own with blocking socket calls (a step's read, compute and write never wait on a
/// scheduler), while the GCS link runs on the tokio runtime and reaches the stack through its
/// mutex (it reads the latest status there on its own wall-clock ticks).
pub fn run(
    options: LockstepOptions,
    stack: Arc<Mutex<FlightStack>>,
    mut script: Option<AutoPilotScript>,
    shutdown: CancellationToken,
) -> anyhow::Result<LinkReport> {
    let Some(stream) = connect(&options, &shutdown)? else {
        return Ok(LinkReport {
            end: LinkEnd::Shutdown,
            steps: 0,
            sim_time_s: 0.0,
            wall_time_s: 0.0,
            failed_logs: Vec::new(),
        });
    };
    tracing::info!(sim = %options.sim, "connected to the simulator");
    stream.set_read_timeout(Some(POLL.min(options.stall_timeout)))?;
    let mut write_half = stream.try_clone()?;
    // Each read spins first for the next frame (`--spin-us`): the simulator answers within
    // microseconds at --speed max.
    let mut reader = MavlinkReader::new(SpinReader::new(stream, options.spin_wait));
    // A log that cannot even be created is a start-up error: nothing has flown yet.
    let mut logs = Logs {
        csv: match &options.log {
            Some(p) => Some(FlightLog::create(p)?),
            None => None,
        },
        csv_path: options.log.clone(),
        ulog: options.ulog.clone().map(UlogRecorder::new),
        ulog_dir: options.ulog.as_ref().map(|u| u.dir.clone()),
        failed: Vec::new(),
    };
    let mut encoder = Encoder::new(SYSTEM_ID, COMPONENT_ID);
    let mut out = Vec::with_capacity(256);
    // PX4 speaks first: a HEARTBEAT starts the simulator's sensor stream.
    encoder.encode_into(
        &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode: mavlink::dialects::common::MavModeFlag::empty(),
            system_status: MavState::MAV_STATE_STANDBY,
            mavlink_version: 3,
        }),
        &mut out,
    );
    write_half.write_all(&out)?;

    let mut assembler = FrameAssembler::new();
    let mut steps = 0u64;
    let mut sim_time_s = 0.0;
    let mut started: Option<Instant> = None;
    let mut last_message = Instant::now();
    let mut spin_gate = SpinGate::new(options.spin_wait);
    let mut wait_began: Option<Instant> = None;
    let mut last_watch = None;

    let end = loop {
        if shutdown.is_cancelled() {
            break LinkEnd::Shutdown;
        }
        let msg = match read_next(&mut reader) {
            SimRead::Message(msg) => {
                last_message = Instant::now();
                if let Some(t) = wait_began.take() {
                    spin_gate.waited(last_message - t);
                }
                msg
            }
            SimRead::Idle => {
                if last_message.elapsed() >= options.stall_timeout {
                    break LinkEnd::SimulatorStalled;
                }
                // Idle for a read poll: the rows of the last steps go to the OS now.
                logs.flush(&stack);
                continue;
            }
            SimRead::Closed => break LinkEnd::SimulatorClosed,
            SimRead::Skipped => continue,
        };
        let Assembled::Frame(frame) = assembler.push(&msg) else {
            continue;
        };
        started.get_or_insert_with(Instant::now);
        let now_us = frame.time_us;
        let (output, answer, laws) = {
            let mut stack = lock(&stack);
            let LockstepStep { output, answer, .. } =
                step_on_frame(&mut stack, script.as_mut(), &frame);
            let laws = logs.csv.is_some().then(|| stack.controller().law_states());
            let watch = stack.link_watch();
            if let Some(w) = &options.link_wake
                && (last_watch != Some(watch) || watch.events_waiting)
            {
                w.notify_one();
            }
            last_watch = Some(watch);
            (output, answer, laws)
        };
        out.clear();
        encoder.encode_into(&answer, &mut out);
        if write_half.write_all(&out).is_err() {
            break LinkEnd::SimulatorClosed;
        }
        // Spin for the next frame only while the simulator answers within the budget (not
        // when it is paced).
        reader.get_mut().set_spin(spin_gate.spin_now());
        wait_began = Some(Instant::now());
        // After the answer went out, before the next read: the simulator steps on while the
        // logs are written (they are off the step's round trip). A full disk must not end the
        // flight: the log stops, the flight goes on.
        if let (Some(l), Some(laws)) = (logs.csv.as_mut(), laws)
            && let Err(e) = l.row(&output, assembler.truth(), &laws)
        {
            logs.csv_failed(&stack, &e);
        }
        // The stack's guard must be gone before a failure is told: `lock` inside an `if let`
        // condition would hold it through the block, and the telling locks it again (that
        // deadlocked the loop at the first ULog write error).
        let recorded = logs
            .ulog
            .as_mut()
            .map(|r| r.record(&mut lock(&stack), &output, assembler.truth()));
        if let Some(Err(e)) = recorded {
            logs.ulog_failed(&stack, &e);
        }
        steps += 1;
        sim_time_s = now_us as f64 * 1e-6;
        if options.duration_s.is_some_and(|d| sim_time_s >= d) {
            break LinkEnd::Finished;
        }
        if options.exit_when_script_done
            && script.as_ref().is_some_and(|s| s.is_done())
            && !output.status.phase.is_armed()
        {
            break LinkEnd::Finished;
        }
    };
    // Under a Ctrl-C both processes stop: the simulator leaving is then expected.
    let end = match end {
        LinkEnd::SimulatorClosed | LinkEnd::SimulatorStalled if shutdown.is_cancelled() => {
            LinkEnd::Shutdown
        }
        e => e,
    };
    logs.flush(&stack);
    Ok(LinkReport {
        end,
        steps,
        sim_time_s,
        wall_time_s: started.map_or(0.0, |s| s.elapsed().as_secs_f64()),
        failed_logs: logs.failed,
    })
}
