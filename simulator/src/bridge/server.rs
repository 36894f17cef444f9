//! The PX4 simulator-API server: one autopilot over TCP, in lockstep, paced.
//!
//! 1. Listen on `bind:port` (127.0.0.1:4560 + instance by default) and accept one
//!    connection within `connect_timeout`; set `TCP_NODELAY`.
//! 2. Wait (up to `connect_timeout`) for the autopilot's first message (PX4 sends a
//!    HEARTBEAT), then send the t = 0 sensor messages.
//! 3. Repeat: wait up to `stall_timeout` for a `HIL_ACTUATOR_CONTROLS` (a
//!    `COMMAND_LONG SET_MESSAGE_INTERVAL` for `HIL_STATE_QUATERNION` sets the truth rate and
//!    is acknowledged; anything else is ignored), step the world with its controls, log the
//!    step, wait for the pacer, and send the step's messages in one write.
//!
//! Simulated time (`time_usec`) is the only clock the autopilot sees; the wall clock is read
//! for pacing and for the two timeouts only. The loop ends when the simulated `duration` is
//! reached ([`ServeEnd::Finished`]), the autopilot closes the link ([`ServeEnd::PeerClosed`])
//! or stops answering ([`ServeEnd::PeerStalled`]). Every wait is bounded.

use std::io::{ErrorKind, Read, Write};
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mavlink::MavlinkReader;
use mavlink::dialects::common::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult,
};
use mavlink::error::MessageReadError;

use super::pacer::{Pacer, Speed};
use super::{FrameEncoder, actuator_commands, frame_encoder, sensor_messages};
use crate::world::{SensorOutput, World};
use row_file::RowFile;
use sim_link_io::{Endpoint, Listener, SpinReader, Stream};

/// `HIL_STATE_QUATERNION`'s message id.
const HIL_STATE_QUATERNION_ID: f32 = 115.0;

/// Settings of one server run.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeOptions {
    /// Address to listen on.
    pub bind: IpAddr,
    /// TCP port.
    pub port: u16,
    /// Pacing.
    pub speed: Speed,
    /// Stop after this much simulated time, s (`None`: until the autopilot goes).
    pub duration_s: Option<f64>,
    /// Longest wall wait for an actuator message after sending sensors.
    pub stall_timeout: Duration,
    /// Longest wall wait for the connection and for the autopilot's first message.
    pub connect_timeout: Duration,
    /// CSV log of the truth and the commands, one row per step.
    pub log: Option<PathBuf>,
    /// After sending a step's sensors, poll for the answer without sleeping this long.
    pub spin_wait: Duration,
    /// Listen on this Unix-domain socket instead of TCP `bind`:`port` (same bytes, a cheaper
    /// round trip on one machine).
    pub unix: Option<PathBuf>,
}

impl ServeOptions {
    /// Where the server listens.
    pub fn endpoint(&self) -> Endpoint {
        match &self.unix {
            Some(p) => Endpoint::Unix(p.clone()),
            None => Endpoint::Tcp(SocketAddr::new(self.bind, self.port)),
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServeEnd {
    /// The requested simulated duration was reached.
    Finished,
    /// The autopilot closed the connection.
    PeerClosed,
    /// The autopilot sent no actuator message within the stall timeout.
    PeerStalled,
    /// A stop was requested ([`stop_flag`], set by Ctrl-C / SIGTERM in the binary).
    Stopped,
}

static STOP: std::sync::OnceLock<std::sync::Arc<std::sync::atomic::AtomicBool>> =
    std::sync::OnceLock::new();

/// The process-wide stop request: set it (e.g. from a signal handler) and the server ends
/// within one read poll, with [`ServeEnd::Stopped`], after flushing its log.
pub fn stop_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    STOP.get_or_init(Default::default).clone()
}

fn stop_requested() -> bool {
    STOP.get()
        .is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed))
}

/// Figures of a finished run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeReport {
    /// Why it ended.
    pub end: ServeEnd,
    /// Control steps simulated.
    pub steps: u64,
    /// Simulated time reached, s.
    pub sim_time_s: f64,
    /// Wall time since the t = 0 messages were sent, s.
    pub wall_time_s: f64,
}

impl ServeReport {
    /// Achieved real-time factor: simulated seconds per wall second.
    pub fn real_time_factor(&self) -> f64 {
        if self.wall_time_s > 0.0 {
            self.sim_time_s / self.wall_time_s
        } else {
            f64::INFINITY
        }
    }
}

/// Why the server could not run.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The listening socket could not be opened.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: Endpoint,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// No autopilot connected in time.
    #[error("no autopilot connected to {addr} within {timeout_s} s")]
    NoConnection {
        /// The listening address.
        addr: Endpoint,
        /// The connect timeout, s.
        timeout_s: f64,
    },
    /// The autopilot connected but sent nothing (or left) before the first step.
    #[error("the autopilot sent nothing within {timeout_s} s of connecting")]
    NoHello {
        /// The connect timeout, s.
        timeout_s: f64,
    },
    /// A stop was requested before an autopilot connected.
    #[error("stopped on request before an autopilot connected")]
    StoppedBeforeConnection,
    /// A socket operation failed.
    #[error("autopilot link: {0}")]
    Io(#[source] std::io::Error),
    /// The CSV log could not be written.
    #[error("cannot write the log {path}: {source}")]
    Log {
        /// The log file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}

impl BridgeError {
    /// Process exit code: 3 when the autopilot never came, 0 when stopped on request before
    /// it did, 1 for other failures.
    pub fn exit_code(&self) -> u8 {
        match self {
            BridgeError::NoConnection { .. } | BridgeError::NoHello { .. } => 3,
            BridgeError::StoppedBeforeConnection => 0,
            _ => 1,
        }
    }
}

/// The CSV log: per step the simulated time, the truth after the step and the commands
/// that produced it, every float in its shortest round-trip form. Written in whole rows at
/// least once per simulated and per wall second ([`row_file`]), so a `kill -9` loses
/// at most the last second.
pub struct TruthLog {
    path: PathBuf,
    out: RowFile,
}

/// Header of the CSV log.
pub const LOG_HEADER: &str = "time_us,pos_n_m,pos_e_m,pos_d_m,vel_n_m_s,vel_e_m_s,vel_d_m_s,\
q_w,q_x,q_y,q_z,rate_p_rad_s,rate_q_rad_s,rate_r_rad_s,m1,m2,m3,m4";

impl TruthLog {
    /// Create (truncate) the log at `path` and write its header.
    pub fn create(path: &Path) -> Result<Self, BridgeError> {
        let out = RowFile::create(path, LOG_HEADER).map_err(|source| BridgeError::Log {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            out,
        })
    }

    fn err(&self, source: std::io::Error) -> BridgeError {
        BridgeError::Log {
            path: self.path.clone(),
            source,
        }
    }

    /// One row: the output of a step and the commands it was stepped with.
    pub fn row(&mut self, out: &SensorOutput, motor_cmd: &[f64; 4]) -> Result<(), BridgeError> {
        let t = &out.truth;
        let line = self.out.row();
        // Writing into a Vec cannot fail.
        let _ = write!(line, "{}", out.time_us);
        let mut num = zmij::Buffer::new();
        for v in t
            .pos_ned_m
            .iter()
            .chain(&t.vel_ned_m_s)
            .chain(&t.att_body_to_ned_wxyz)
            .chain(&t.rate_frd_rad_s)
            .chain(motor_cmd)
        {
            line.push(b',');
            line.extend_from_slice(num.format(*v).as_bytes());
        }
        line.push(b'\n');
        self.out.end_row(out.time_us).map_err(|e| self.err(e))
    }

    /// Write every buffered row to the OS now.
    pub fn flush(&mut self) -> Result<(), BridgeError> {
        self.out.flush().map_err(|e| self.err(e))
    }
}

/// Open the listening socket of `options`.
pub fn bind(options: &ServeOptions) -> Result<Listener, BridgeError> {
    let addr = options.endpoint();
    Listener::bind(&addr).map_err(|source| BridgeError::Bind { addr, source })
}

/// Accept one connection within `timeout` (polling a non-blocking listener).
fn accept(listener: &Listener, timeout: Duration) -> Result<Stream, BridgeError> {
    let addr = listener.endpoint().map_err(BridgeError::Io)?;
    listener.set_nonblocking(true).map_err(BridgeError::Io)?;
    let deadline = Instant::now() + timeout;
    loop {
        match listener.accept() {
            Ok((stream, peer)) => {
                tracing::info!(%peer, "autopilot connected");
                stream.set_nonblocking(false).map_err(BridgeError::Io)?;
                stream
                    .set_read_timeout(Some(READ_POLL))
                    .map_err(BridgeError::Io)?;
                return Ok(stream);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                if stop_requested() {
                    return Err(BridgeError::StoppedBeforeConnection);
                }
                if Instant::now() >= deadline {
                    return Err(BridgeError::NoConnection {
                        addr: addr.clone(),
                        timeout_s: timeout.as_secs_f64(),
                    });
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => return Err(BridgeError::Io(e)),
        }
    }
}

/// What waiting for a message gave (short-lived: its size does not matter).
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Received {
    /// A message of the common dialect.
    Message(mavlink::MavHeader, MavMessage),
    /// The autopilot closed the connection.
    Closed,
    /// Nothing decodable before the deadline.
    TimedOut,
    /// A stop was requested.
    Stopped,
}

fn is_disconnect(kind: ErrorKind) -> bool {
    matches!(
        kind,
        ErrorKind::UnexpectedEof
            | ErrorKind::ConnectionReset
            | ErrorKind::ConnectionAborted
            | ErrorKind::BrokenPipe
            | ErrorKind::NotConnected
    )
}

/// How long one blocking read waits before the deadline is checked again.
const READ_POLL: Duration = Duration::from_millis(20);

/// The next decodable message before `deadline` (undecodable frames are skipped). Generic
/// over the byte source so that the fuzzer drives the server's own reading with bytes.
pub fn receive<R: Read>(
    reader: &mut MavlinkReader<R>,
    deadline: Instant,
) -> Result<Received, BridgeError> {
    loop {
        if stop_requested() {
            return Ok(Received::Stopped);
        }
        let now = Instant::now();
        if now >= deadline {
            return Ok(Received::TimedOut);
        }
        // The socket's read timeout (READ_POLL, set once at accept) bounds each read; the
        // deadline is checked between reads, so a stall is seen within READ_POLL of it.
        match reader.read_any_message::<MavMessage>() {
            Ok((h, m)) => return Ok(Received::Message(h, m)),
            Err(MessageReadError::Parse(_)) => continue,
            Err(MessageReadError::Io(e)) => match e.kind() {
                ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted => continue,
                k if is_disconnect(k) => return Ok(Received::Closed),
                _ => return Err(BridgeError::Io(e)),
            },
        }
    }
}

/// Steps between truth messages for a requested interval (µs; ≤ −1 disables, 0 = default).
fn truth_every(interval_us: f32, period_us: u64) -> Option<u64> {
    if interval_us.is_nan() || interval_us < -0.5 {
        None
    } else if interval_us < 0.5 {
        Some(1)
    } else {
        Some(((f64::from(interval_us) / period_us as f64).round() as u64).max(1))
    }
}

/// The answer to a `COMMAND_LONG`, and the new truth decimation if it set one.
fn handle_command(
    c: &COMMAND_LONG_DATA,
    from: &mavlink::MavHeader,
    period_us: u64,
) -> Option<(MavMessage, Option<Option<u64>>)> {
    if c.command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
        return None;
    }
    let (result, rate) = if c.param1 == HIL_STATE_QUATERNION_ID {
        (
            MavResult::MAV_RESULT_ACCEPTED,
            Some(truth_every(c.param2, period_us)),
        )
    } else {
        (MavResult::MAV_RESULT_UNSUPPORTED, None)
    };
    let ack = MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command: c.command,
        result,
        progress: 0,
        result_param2: 0,
        target_system: u8::try_from(from.system_id).unwrap_or(0),
        target_component: from.component_id,
    });
    Some((ack, rate))
}

/// What the server does with one message from the autopilot (short-lived: its size does
/// not matter).
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum FromAutopilot {
    /// `HIL_ACTUATOR_CONTROLS`: step the world with these motor commands (0..1, NaN → 0).
    Actuators([f64; 4]),
    /// A `COMMAND_LONG` to answer with `ack`; `truth_every` is the new truth decimation
    /// (steps between `HIL_STATE_QUATERNION`s, `None` = off) if the command set one.
    Command {
        /// The COMMAND_ACK to send.
        ack: MavMessage,
        /// The new truth decimation, if the command set one.
        truth_every: Option<Option<u64>>,
    },
    /// Anything else: ignored.
    Ignored,
}

/// The meaning of one message from the autopilot (pure: the loop acts on it).
pub fn on_autopilot_message(
    from: &mavlink::MavHeader,
    msg: &MavMessage,
    period_us: u64,
) -> FromAutopilot {
    match msg {
        MavMessage::HIL_ACTUATOR_CONTROLS(d) => FromAutopilot::Actuators(actuator_commands(d)),
        MavMessage::COMMAND_LONG(c) => match handle_command(c, from, period_us) {
            Some((ack, truth_every)) => FromAutopilot::Command { ack, truth_every },
            None => FromAutopilot::Ignored,
        },
        _ => FromAutopilot::Ignored,
    }
}

/// One step's messages, without the truth when it is not due.
pub fn step_frames(
    out: &SensorOutput,
    send_truth: bool,
    encoder: &mut FrameEncoder,
    buf: &mut Vec<u8>,
) {
    let mut msgs = sensor_messages(out);
    if !send_truth {
        msgs.retain(|m| !matches!(m, MavMessage::HIL_STATE_QUATERNION(_)));
    }
    buf.clear();
    encoder.encode_all_into(&msgs, buf);
}

/// Write `buf` in one call; `Ok(false)` if the autopilot has gone.
fn send(stream: &mut Stream, buf: &[u8]) -> Result<bool, BridgeError> {
    match stream.write_all(buf) {
        Ok(()) => Ok(true),
        Err(e) if is_disconnect(e.kind()) => Ok(false),
        Err(e) => Err(BridgeError::Io(e)),
    }
}

/// Serve one autopilot on `listener` with `world` until the run ends (module doc).
pub fn serve_on(
    listener: &Listener,
    mut world: World,
    options: &ServeOptions,
) -> Result<ServeReport, BridgeError> {
    let mut log = options.log.as_deref().map(TruthLog::create).transpose()?;
    let stream = accept(listener, options.connect_timeout)?;
    let mut writer = stream.try_clone().map_err(BridgeError::Io)?;
    let mut reader = MavlinkReader::new(SpinReader::new(stream, Duration::ZERO));
    let period_us = world.control_period_us();
    let duration_us = options.duration_s.map(|d| (d * 1e6).round() as u64);

    // PX4 speaks first (a HEARTBEAT); answer any early command.
    let mut truth_rate = Some(1u64);
    let hello_deadline = Instant::now() + options.connect_timeout;
    match receive(&mut reader, hello_deadline)? {
        Received::Message(h, m) => {
            tracing::debug!(id = mavlink::Message::message_id(&m), "first message");
            if let FromAutopilot::Command {
                ack,
                truth_every: rate,
            } = on_autopilot_message(&h, &m, period_us)
            {
                if let Some(r) = rate {
                    truth_rate = r;
                }
                let mut buf = Vec::new();
                frame_encoder().encode_into(&ack, &mut buf);
                let _ = send(&mut writer, &buf)?;
            }
        }
        Received::Stopped => {
            return Ok(ServeReport {
                end: ServeEnd::Stopped,
                steps: 0,
                sim_time_s: 0.0,
                wall_time_s: 0.0,
            });
        }
        Received::Closed | Received::TimedOut => {
            return Err(BridgeError::NoHello {
                timeout_s: options.connect_timeout.as_secs_f64(),
            });
        }
    }

    let mut encoder = frame_encoder();
    let mut buf = Vec::with_capacity(512);
    let pacer = Pacer::new(options.speed, Instant::now());
    let report = |world: &World, end: ServeEnd| ServeReport {
        end,
        steps: world.step_count(),
        sim_time_s: world.time_us() as f64 * 1e-6,
        wall_time_s: pacer.start().elapsed().as_secs_f64(),
    };
    let first = world.initial_output();
    step_frames(&first, truth_rate.is_some(), &mut encoder, &mut buf);
    if !send(&mut writer, &buf)? {
        return Ok(report(&world, ServeEnd::PeerClosed));
    }

    // From the first step on, each read spins first for the autopilot's answer (`--spin-us`),
    // only at `--speed max`: at a paced speed the answer's latency does not matter, and a
    // spin would burn its budget (also when behind: the CPU is short then). The hello above
    // waited for a process that was still starting.
    if matches!(options.speed, Speed::Max) {
        reader.get_mut().set_spin(options.spin_wait);
    }
    let end = loop {
        // Paced: sleep until the next step is due before reading the answer (it has come
        // by then), so a step wakes the simulator once, not twice (for the answer, then for
        // the deadline). The step's result is the same, only computed later.
        pacer.wait_for(world.time_us() + period_us);
        let deadline = Instant::now() + options.stall_timeout;
        let cmd = loop {
            match receive(&mut reader, deadline)? {
                Received::Message(h, m) => match on_autopilot_message(&h, &m, period_us) {
                    FromAutopilot::Actuators(cmd) => break Ok(cmd),
                    FromAutopilot::Command { ack, truth_every } => {
                        if let Some(r) = truth_every {
                            tracing::info!(every_steps = ?r, "truth rate set");
                            truth_rate = r;
                        }
                        let mut ack_buf = Vec::new();
                        encoder.encode_into(&ack, &mut ack_buf);
                        if !send(&mut writer, &ack_buf)? {
                            break Err(ServeEnd::PeerClosed);
                        }
                    }
                    FromAutopilot::Ignored => {}
                },
                // Under a Ctrl-C both processes stop: the autopilot leaving is then expected.
                Received::Closed if stop_requested() => break Err(ServeEnd::Stopped),
                Received::Closed => break Err(ServeEnd::PeerClosed),
                Received::TimedOut => break Err(ServeEnd::PeerStalled),
                Received::Stopped => break Err(ServeEnd::Stopped),
            }
        };
        let cmd = match cmd {
            Ok(c) => c,
            Err(end) => break end,
        };
        let out = world.step(cmd);
        let finished = duration_us.is_some_and(|d| out.time_us >= d);
        // No pacer wait before sending: the loop's top waited for the time before the step
        // plus one period, which is `out.time_us` (the world steps by exactly one period).
        let sent = finished || {
            let due = truth_rate.is_some_and(|n| world.step_count() % n == 0);
            step_frames(&out, due, &mut encoder, &mut buf);
            send(&mut writer, &buf)?
        };
        // After the sensors went out: the autopilot computes while the row is written.
        if let Some(l) = log.as_mut() {
            l.row(&out, &cmd)?;
        }
        if finished {
            break ServeEnd::Finished;
        }
        if !sent {
            break ServeEnd::PeerClosed;
        }
    };
    if let Some(l) = log.as_mut() {
        l.flush()?;
    }
    Ok(report(&world, end))
}

/// Bind, then [`serve_on`].
pub fn serve(world: World, options: &ServeOptions) -> Result<ServeReport, BridgeError> {
    let listener = bind(options)?;
    // The bound address: with port 0, the one the OS chose.
    let addr = listener.endpoint().unwrap_or_else(|_| options.endpoint());
    tracing::info!(%addr, "waiting for the autopilot");
    serve_on(&listener, world, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_interval_maps_to_whole_steps() {
        assert_eq!(truth_every(5000.0, 5000), Some(1));
        assert_eq!(truth_every(20_000.0, 5000), Some(4));
        assert_eq!(truth_every(1000.0, 5000), Some(1));
        assert_eq!(truth_every(0.0, 5000), Some(1));
        assert_eq!(truth_every(-1.0, 5000), None);
    }

    #[test]
    fn only_set_message_interval_for_the_truth_is_accepted() {
        let from = mavlink::MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: 0,
        };
        let c = COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: 115.0,
            param2: 10_000.0,
            ..Default::default()
        };
        let (ack, rate) = handle_command(&c, &from, 5000).expect("answered");
        assert_eq!(rate, Some(Some(2)));
        let MavMessage::COMMAND_ACK(a) = ack else {
            panic!("not an ack");
        };
        assert_eq!(a.result, MavResult::MAV_RESULT_ACCEPTED);
        let other = COMMAND_LONG_DATA {
            param1: 33.0,
            ..c.clone()
        };
        let (ack, rate) = handle_command(&other, &from, 5000).expect("answered");
        assert_eq!(rate, None);
        assert!(
            matches!(ack, MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_UNSUPPORTED)
        );
        let arm = COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            ..c
        };
        assert!(handle_command(&arm, &from, 5000).is_none());
    }
}
