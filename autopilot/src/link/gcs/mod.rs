//! The ground-station links, with PX4 SITL's port convention (`spec/mavlink.md` §3, §7):
//! - GCS link: binds 127.0.0.1:(18570 + i), speaks first to 127.0.0.1:14550 (QGroundControl,
//!   MAVProxy, pymavlink `udpin:0.0.0.0:14550`), PX4's "normal" stream rates;
//! - API link: binds 127.0.0.1:(14580 + i), speaks first to 127.0.0.1:(14540 + i) (MAVSDK
//!   `udpin://0.0.0.0:14540`), PX4's "onboard" stream rates; from instance 40 on, where PX4's
//!   layout would cross, 16500 + i and 15500 + i ([`ports`]).
//!
//! Each link answers a request to its sender, and sends its broadcasts (heartbeat,
//! telemetry) also to the peers that send it heartbeats or asked for a stream
//! ([`Service::telemetry_peers`]). Identity: system 1 + i, component 1,
//! `MAV_TYPE_QUADROTOR`, `MAV_AUTOPILOT_PX4`, PX4 custom modes. MAVLink 2 out; 1 and 2 in.
//! The services themselves are in [`service`]; this module only moves datagrams. With a
//! signing key ([`signing`]) it checks every incoming frame's signature before the services
//! see it and signs every outgoing frame (link id = the link's index: 0 GCS, 1 API).

pub mod budget;
pub mod calibration;
pub mod codec;
pub mod commands;
pub mod ftp;
pub mod log_handler;
pub mod mission_glue;
pub mod ports;
pub mod service;
pub mod setpoints;
pub mod signing;
pub mod signing_state;
pub mod telemetry;

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

use tokio::net::UdpSocket;
use tokio_util::sync::CancellationToken;

pub use codec::{COMPONENT_ID, Encoder, Inbound, SYSTEM_ID, decode_datagram, lock};
pub use service::{Dest, LinkSpec, Outgoing, Service, ServiceConfig};
pub use signing::{Signing, SigningKey};

use crate::flight::navigator::Severity;
use crate::flight::stack::{FlightStack, StackConfig};
use crate::params::file as param_file;

/// The links wake for their next due message ([`Service::next_tick_ms`]), when the lockstep
/// loop says the stack changed ([`LinkWake`]), and within [`TICK_MS`] of a received frame;
/// not on a fixed poll (a 2 ms poll of the stack cost more than the flight at 1×).
pub use service::TICK_MS;

/// Wakes the links when the flight stack has something to tell at once
/// ([`FlightStack::link_watch`]): the lockstep loop notifies it, [`run`] waits on it.
pub type LinkWake = Arc<tokio::sync::Notify>;

/// At most this many datagrams are read per 2 ms window ([`TICK_MS`]; 128 000 a second): a flood fills the
/// socket's buffer and the kernel drops the rest, instead of the links taking the stack's
/// lock from the control loop without end. Of these, only [`budget::FRAMES_PER_TICK`]
/// frames are decoded and served, [`budget::FRAMES_PER_PEER`] from one peer.
const DATAGRAMS_PER_TICK: u32 = 256;

/// Refused frames are logged (debug) at most this often, as counts.
const REJECT_LOG_PERIOD: Duration = Duration::from_secs(1);

/// The signing timestamp of the wall clock now.
fn wall_timestamp() -> u64 {
    signing::timestamp_since_unix(
        SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .unwrap_or_default(),
    )
}

/// Bind every link's socket, in `config.links` order; an address already taken is an error
/// naming the link and the address (the vehicle must not fly without its links).
pub async fn bind(config: &ServiceConfig) -> anyhow::Result<Vec<UdpSocket>> {
    let mut sockets = Vec::new();
    for l in &config.links {
        let s = UdpSocket::bind(l.bind)
            .await
            .map_err(|e| anyhow::anyhow!("{} link: cannot bind {}: {e}", l.name, l.bind))?;
        tracing::info!(link = l.name, bind = %l.bind, remote = %l.remote, "link up");
        sockets.push(s);
    }
    Ok(sockets)
}

/// The signing timestamp of the wall clock now (for [`signing_state::open`] at start).
pub fn wall_timestamp_now() -> u64 {
    wall_timestamp()
}

/// Run the links on `sockets` (from [`bind`]) until `shutdown` (they keep answering after
/// the lockstep loop has ended). With `signed` (from [`signing_state::open`]), both links
/// take only frames signed with its key and sign all they send, and the saver keeps the
/// newest timestamp in the state file (every second while it moves, and at the end).
pub async fn run(
    config: ServiceConfig,
    sockets: Vec<UdpSocket>,
    signed: Option<(Signing, Option<signing_state::StateSaver>)>,
    stack: Arc<Mutex<FlightStack>>,
    wake: LinkWake,
    shutdown: CancellationToken,
) -> anyhow::Result<()> {
    let remotes: Vec<SocketAddr> = config.links.iter().map(|l| l.remote).collect();
    let (mut signing, mut state_saver) = match signed {
        Some((s, saver)) => (Some(s), saver),
        None => (None, None),
    };
    if signing.is_some() {
        tracing::info!("MAVLink 2 signing on: unsigned and badly signed frames are dropped");
    }
    let mut logged = signing::Counters::default();
    let mut next_log = Instant::now();
    let (saver, save_errors) = ParamSaver::start();
    let mut service = Service::new(config, &lock(&stack));
    let start = tokio::time::Instant::now();
    let now_ms = || start.elapsed().as_secs_f64() * 1000.0;
    let tick_period = Duration::from_millis(TICK_MS);
    // The first tick at once (a heartbeat), then each when something is due.
    let mut next_tick = start;
    let mut last_tick: Option<tokio::time::Instant> = None;
    // The receive budget is per 2 ms window, whether ticks come or not.
    let mut window_end = start + tick_period;
    let mut bufs: Vec<Vec<u8>> = sockets.iter().map(|_| vec![0u8; 4096]).collect();
    let mut budget = DATAGRAMS_PER_TICK;
    let mut frame_budget = budget::RecvBudget::default();
    let mut next_drop_log = Instant::now();

    let send = |service: &Service,
                signing: &mut Option<Signing>,
                sockets: &[UdpSocket],
                out: Vec<Outgoing>| {
        for o in out {
            let Some(socket) = sockets.get(o.link) else {
                continue;
            };
            let bytes = match signing.as_mut() {
                Some(s) => s.sign(o.link as u8, &o.bytes, wall_timestamp()),
                None => o.bytes,
            };
            match o.dest {
                Dest::To(addr) => {
                    let _ = socket.try_send_to(&bytes, addr);
                }
                Dest::Broadcast => {
                    let remote = remotes[o.link];
                    let _ = socket.try_send_to(&bytes, remote);
                    for p in service.telemetry_peers(o.link).filter(|p| *p != remote) {
                        let _ = socket.try_send_to(&bytes, p);
                    }
                }
            }
        }
    };

    let result = loop {
        let now = tokio::time::Instant::now();
        if now >= window_end {
            budget = DATAGRAMS_PER_TICK;
            frame_budget.reset();
            window_end = now + tick_period;
            if Instant::now() >= next_drop_log {
                let dropped = frame_budget.take_dropped();
                if dropped > 0 {
                    tracing::debug!(dropped, "receive budget: datagrams dropped");
                }
                next_drop_log = Instant::now() + REJECT_LOG_PERIOD;
            }
        }
        let receiving = budget > 0 && frame_budget.open();
        // With the receive budget spent, wake when the next window opens it again.
        let wake_at = if receiving {
            next_tick
        } else {
            next_tick.min(window_end)
        };
        // Receive on whichever socket has a datagram (at most two links).
        let recv_any = async {
            match sockets.as_slice() {
                [a] => (0, a.recv_from(&mut bufs[0]).await),
                [a, b, ..] => {
                    let (b0, rest) = bufs.split_at_mut(1);
                    tokio::select! {
                        r = a.recv_from(&mut b0[0]) => (0, r),
                        r = b.recv_from(&mut rest[0]) => (1, r),
                    }
                }
                [] => std::future::pending().await,
            }
        };
        // Biased: a due tick (the telemetry) goes before more received datagrams.
        tokio::select! {
            biased;
            _ = shutdown.cancelled() => break Ok(()),
            () = tokio::time::sleep_until(wake_at) => {
                if tokio::time::Instant::now() < next_tick {
                    // Only the receive window opened.
                    continue;
                }
                last_tick = Some(tokio::time::Instant::now());
                let tick_ms = now_ms();
                let out = service.on_tick(tick_ms, &mut lock(&stack));
                send(&service, &mut signing, &sockets, out);
                while let Ok(e) = save_errors.try_recv() {
                    let out = service.text(Severity::Warning, &e);
                    send(&service, &mut signing, &sockets, out);
                }
                if let (Some(s), Some(saver)) = (&signing, state_saver.as_mut()) {
                    saver.tick(s.newest(), Instant::now());
                }
                if let Some(s) = &signing
                    && Instant::now() >= next_log
                    && s.counters().rejected() != logged.rejected()
                {
                    log_rejections(s.counters(), &logged);
                    logged = s.counters();
                    next_log = Instant::now() + REJECT_LOG_PERIOD;
                }
                let next_ms = service.next_tick_ms(tick_ms);
                next_tick = start + Duration::from_secs_f64(next_ms.max(0.0) / 1000.0);
            }
            () = wake.notified() => {
                // The stack has something to tell: a tick now, at most one per TICK_MS.
                let now = tokio::time::Instant::now();
                let soonest = last_tick.map_or(now, |t| (t + tick_period).max(now));
                next_tick = next_tick.min(soonest);
            }
            (link, received) = recv_any, if receiving => {
                let Ok((n, peer)) = received else { continue };
                budget -= 1;
                // A peer over its share of this tick: dropped before decoding.
                if !frame_budget.admit(peer) {
                    continue;
                }
                // Garbage, and on a signed link everything not signed with the key, is
                // dropped without touching the stack (no lock taken).
                let bytes = &bufs[link][..n];
                let mut frames = match signing.as_mut() {
                    Some(s) => s.decode(bytes, wall_timestamp()),
                    None => decode_datagram(bytes),
                };
                if frame_budget.charge(peer, &mut frames) == 0 {
                    continue;
                }
                let out = service.on_frames(link, peer, frames, now_ms(), &mut lock(&stack));
                send(&service, &mut signing, &sockets, out);
                // What the frames started (a list, a mode, a stream) goes out on a tick
                // within TICK_MS, as with the fixed 2 ms poll.
                next_tick = next_tick.min(tokio::time::Instant::now() + tick_period);
                if let Some(save) = service.take_save() {
                    saver.save(save);
                }
            }
        }
    };
    // Let the last accepted parameters reach the file before the process exits.
    saver.finish();
    if let (Some(s), Some(saver)) = (&signing, state_saver.take()) {
        saver.finish(s.newest());
    }
    if let Some(s) = &signing {
        let c = s.counters();
        tracing::info!(
            signed = c.signed,
            unsigned_allowed = c.unsigned_allowed,
            rejected = c.rejected(),
            unsigned = c.unsigned,
            bad_signature = c.bad_signature,
            replay = c.replay,
            stale = c.stale,
            too_many_streams = c.too_many_streams,
            unknown_flags = c.unknown_flags,
            "signing: frames received"
        );
    }
    result
}

/// One debug line with the refused frames since the last one, by reason (no key material,
/// no frame contents).
fn log_rejections(now: signing::Counters, before: &signing::Counters) {
    tracing::debug!(
        unsigned = now.unsigned - before.unsigned,
        bad_signature = now.bad_signature - before.bad_signature,
        replay = now.replay - before.replay,
        stale = now.stale - before.stale,
        too_many_streams = now.too_many_streams - before.too_many_streams,
        unknown_flags = now.unknown_flags - before.unknown_flags,
        total = now.rejected(),
        "signing: dropped frames"
    );
}

/// Writes the parameter file on a thread of its own, newest configuration first: a slow
/// disk (fsync) must hold neither the stack's lock nor the links.
struct ParamSaver {
    tx: Option<std::sync::mpsc::Sender<(PathBuf, StackConfig)>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl ParamSaver {
    fn start() -> (Self, std::sync::mpsc::Receiver<String>) {
        let (tx, rx) = std::sync::mpsc::channel::<(PathBuf, StackConfig)>();
        let (err_tx, err_rx) = std::sync::mpsc::channel();
        let thread = std::thread::Builder::new()
            .name("param-saver".into())
            .spawn(move || {
                while let Ok(mut job) = rx.recv() {
                    // Only the newest configuration matters.
                    while let Ok(newer) = rx.try_recv() {
                        job = newer;
                    }
                    if let Err(e) = param_file::save(&job.0, &job.1) {
                        tracing::warn!("saving parameters to {}: {e}", job.0.display());
                        let text = match e {
                            param_file::ParamFileError::ReadOnly { .. } => {
                                "parameter file is read-only: not saved"
                            }
                            _ => "parameter file could not be written",
                        };
                        let _ = err_tx.send(text.to_string());
                    }
                }
            })
            .ok();
        (
            Self {
                tx: Some(tx),
                thread,
            },
            err_rx,
        )
    }

    fn save(&self, job: (PathBuf, StackConfig)) {
        if let Some(tx) = &self.tx {
            let _ = tx.send(job);
        }
    }

    fn finish(mut self) {
        self.tx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
