//! `autopilot`: the flight-stack process.
//!
//! `autopilot run --sim tcp:127.0.0.1:4560 [--instance i] [--config FILE] [--controller ..]`
//! connects to the simulator (PX4's simulator API, lockstep), steps the flight stack once per
//! `HIL_SENSOR` on simulated time, and serves a ground station on UDP
//! (127.0.0.1:18570+i → 127.0.0.1:14550). `--auto-takeoff ALT` flies a scripted
//! arm/take-off/hold/land without a ground station. Exit codes: 0 done, 2 bad flag or
//! config (a refused `--params` file among them), 3 simulator lost (closed or stalled),
//! 4 the run ended normally but a flight log (the CSV `--log`, or a ULog) could not be
//! written (the flight went on; the message names the log), 1 other errors.
//!
//! `autopilot check --nominal FILE --params FILE` loads the nominal model and a controller
//! parameter set, validates them, and prints what the controllers will use: Eq. 4's
//! coefficients, the hover point through the mixer, and each law's starting gains.

use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::{Context, Result};
use autopilot::ControllerKind;
use autopilot::NominalModel;
use autopilot::flight::commander::{AutoFlight, AutoPilotScript};
use autopilot::flight::control::mixer::Mixer;
use autopilot::flight::control::{Axis, ControllerConfig};
use autopilot::flight::stack::{FlightStack, StackConfig};
use autopilot::link::gcs::telemetry::LinkProfile;
use autopilot::link::gcs::{self, LinkSpec, ServiceConfig};
use autopilot::link::lockstep::{self, LinkEnd, LockstepOptions};
use autopilot::link::ulog_recorder::RecorderConfig;
use autopilot::params::file as param_file;
use clap::{Parser, Subcommand};
use sim_link_io::Endpoint;
use tokio_util::sync::CancellationToken;

#[derive(Parser, Debug)]
#[command(
    name = "autopilot",
    version,
    about = "Parrot Mambo autopilot (APID, SMC-STA, SMC-TanH)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Fly: connect to the simulator and serve a ground station.
    Run(Box<RunArgs>),
    /// Validate a nominal model and a parameter set and print what the controllers use.
    Check {
        /// Nominal-model file (e.g. config/autopilot/nominal-mambo.toml).
        #[arg(long)]
        nominal: PathBuf,
        /// Controller parameter set (e.g. config/controllers/table4.toml).
        #[arg(long)]
        params: PathBuf,
    },
}

/// Flags of `autopilot run`.
#[derive(clap::Args, Debug)]
struct RunArgs {
    /// Simulator address: `tcp:HOST:PORT` (PX4; default tcp:127.0.0.1:4560 + instance), or
    /// `unix:PATH` for a simulator started with `--unix PATH`.
    #[arg(long)]
    sim: Option<String>,
    /// Instance number: adds i to the simulator port and the GCS bind port (PX4 convention).
    #[arg(long, default_value_t = 0)]
    instance: u16,
    /// Autopilot configuration (controller, parameter set, nominal model, commander, estimator).
    #[arg(long, default_value = "config/autopilot/mambo.toml")]
    config: PathBuf,
    /// Override the configured control law: apid, sta or tanh.
    #[arg(long)]
    controller: Option<ControllerKind>,
    /// Address the ground-station links bind to (loopback unless told otherwise).
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// Where the GCS link sends unprompted (QGroundControl, MAVProxy, pymavlink).
    #[arg(long, default_value = "127.0.0.1:14550")]
    gcs_remote: SocketAddr,
    /// GCS link bind port (default 18570 + instance).
    #[arg(long)]
    gcs_port: Option<u16>,
    /// Where the API link sends unprompted (MAVSDK; default 127.0.0.1:14540 + instance, and
    /// 15500 + instance from instance 40 on).
    #[arg(long)]
    api_remote: Option<SocketAddr>,
    /// API link bind port (default 14580 + instance, and 16500 + instance from instance 40 on).
    #[arg(long)]
    api_port: Option<u16>,
    /// Parameter file: loaded at start if it exists, written after every accepted PARAM_SET.
    /// An empty, cut-short or corrupt file is refused (exit 2) unless --params-reset.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Start with the default parameters if the --params file is refused (empty, cut short,
    /// corrupt, or with a bad value): the file is kept aside as FILE.bad-<n> and a fresh one
    /// written. A file that loads is loaded as usual.
    #[arg(long, requires = "params")]
    params_reset: bool,
    /// MAVLink 2 signing key file (64 hex digits, 32 raw bytes, or a one-line passphrase
    /// hashed with SHA-256 like MAVProxy's `signing setup`). With it both links take only
    /// frames signed with the key (unsigned HEARTBEAT and RADIO_STATUS are tolerated but do
    /// nothing) and sign everything they send.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Where the newest signing timestamp is kept across restarts, so that a frame taken
    /// before a restart is refused after it (default: beside the key file, KEY.timestamp,
    /// or KEY-I.timestamp for instance I > 0).
    #[arg(long, value_name = "FILE", requires = "signing_key")]
    signing_state: Option<PathBuf>,
    /// Wall seconds without a simulator message before it is declared stalled.
    #[arg(long, default_value_t = 1.0)]
    stall_timeout: f64,
    /// Wall seconds to keep trying to connect to the simulator.
    #[arg(long, default_value_t = 30.0)]
    connect_timeout: f64,
    /// CSV flight log (estimate, reference, inputs, motors, truth), one row per step.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Flight logs (ULog, one per flight from arming to disarming, PX4's
    /// `YYYY-MM-DD/HH_MM_SS.ulg` names), served by the log download protocol and MAVLink FTP
    /// (default out/log, out/log-<i> for instance i > 0).
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// Write no ULog flight logs (the log download protocol still serves --log-dir).
    #[arg(long)]
    no_ulog: bool,
    /// The date and time of simulated time 0, as Unix seconds (default: the wall clock when
    /// the autopilot starts): it names the ULog files and stamps their UTC time.
    #[arg(long, value_name = "UNIX_S")]
    log_epoch: Option<u64>,
    /// A folder ground stations may read and write over MAVLink FTP, as /data (default
    /// out/data, out/data-<i> for instance i > 0).
    #[arg(long, value_name = "DIR")]
    data_dir: Option<PathBuf>,
    /// Stop after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Scripted flight: arm and take off to this altitude (m) without a ground station.
    #[arg(long)]
    auto_takeoff: Option<f64>,
    /// Scripted flight: hold this long (simulated s) after the take-off, then land.
    #[arg(long, default_value_t = 10.0)]
    auto_hold: f64,
    /// Scripted flight: arm at this simulated time, s.
    #[arg(long, default_value_t = 1.0)]
    auto_arm_at: f64,
    /// Scripted flight: exit once landed and disarmed.
    #[arg(long)]
    exit_after_landing: bool,
    /// After each answer to the simulator, poll for its next frame without sleeping for up
    /// to this many µs (0 = always sleep in the blocking read). Waking a sleeping process costs
    /// more than a whole step on a small machine; the budget bounds the CPU spent.
    #[arg(long, default_value_t = 100)]
    spin_us: u64,
}

fn positive_secs(name: &str, v: f64) -> Result<Duration, UsageError> {
    if v.is_finite() && v > 0.0 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(UsageError(format!(
            "--{name} must be a positive number of seconds, got {v}"
        )))
    }
}

/// A flag or configuration problem: exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct UsageError(String);

/// A flight log that could not be written, in a run that otherwise ended normally: exit
/// code 4.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct LogFailed(String);

/// A lost simulator: exit code 3.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct SimulatorLost(String);

fn parse_sim(arg: Option<&str>, instance: u16) -> Result<Endpoint, UsageError> {
    let port = 4560u16
        .checked_add(instance)
        .ok_or_else(|| UsageError("--instance too large".into()))?;
    let Some(a) = arg else {
        return Ok(Endpoint::Tcp(SocketAddr::from(([127, 0, 0, 1], port))));
    };
    if let Some(path) = a.strip_prefix("unix:") {
        if path.is_empty() {
            return Err(UsageError(format!(
                "--sim `{a}`: unix: needs a socket path"
            )));
        }
        return Ok(Endpoint::Unix(PathBuf::from(path)));
    }
    let rest = a.strip_prefix("tcp:").ok_or_else(|| {
        UsageError(format!(
            "--sim `{a}`: expected tcp:HOST:PORT (PX4's simulator API) or unix:PATH"
        ))
    })?;
    rest.parse()
        .map(Endpoint::Tcp)
        .map_err(|_| UsageError(format!("--sim `{a}`: HOST:PORT is not a socket address")))
}

fn run(args: &RunArgs) -> Result<()> {
    let sim = parse_sim(args.sim.as_deref(), args.instance)?;
    let stall = positive_secs("stall-timeout", args.stall_timeout)?;
    let connect = positive_secs("connect-timeout", args.connect_timeout)?;
    let key = match &args.signing_key {
        Some(path) => {
            let loaded =
                gcs::signing::load_key_file(path).map_err(|e| UsageError(format!("{e}")))?;
            if loaded.world_readable {
                tracing::warn!(
                    file = %path.display(),
                    "the signing key file is readable by other users: chmod 600 it"
                );
            }
            tracing::info!(file = %path.display(), format = %loaded.format, "signing key loaded");
            Some(loaded.key)
        }
        None => None,
    };
    let mut config = StackConfig::load(&args.config).map_err(|e| UsageError(format!("{e}")))?;
    if let Some(path) = &args.params {
        load_params(path, args.params_reset, &mut config)?;
    }
    if let Some(c) = args.controller {
        config.controller = c;
    }
    let script = match args.auto_takeoff {
        Some(alt) => {
            if !(alt.is_finite() && alt > 0.0 && alt <= config.commander.max_altitude_m) {
                return Err(UsageError(format!(
                    "--auto-takeoff {alt}: must be within (0, {}] m",
                    config.commander.max_altitude_m
                ))
                .into());
            }
            if !(args.auto_hold.is_finite()
                && args.auto_hold >= 0.0
                && args.auto_arm_at.is_finite()
                && args.auto_arm_at >= 0.0)
            {
                return Err(
                    UsageError("--auto-hold and --auto-arm-at must be >= 0 s".into()).into(),
                );
            }
            Some(AutoPilotScript::new(AutoFlight {
                arm_at_s: args.auto_arm_at,
                altitude_m: alt,
                hold_s: args.auto_hold,
            }))
        }
        None => None,
    };
    let offset = |base: u16| {
        base.checked_add(args.instance)
            .ok_or_else(|| UsageError("--instance too large".into()))
    };
    // System id 1 + i; 255 is the ground stations' own.
    let system_id = u8::try_from(args.instance + 1)
        .ok()
        .filter(|&s| s < 255)
        .ok_or_else(|| UsageError("--instance must be at most 253 (system id 1 + i)".into()))?;
    let gcs_port = match args.gcs_port {
        Some(p) => p,
        None => offset(18570)?,
    };
    // PX4's layout below instance 40, then one that does not cross (gcs::ports).
    let (api_bind_default, api_remote_default) = gcs::ports::api_ports(args.instance)
        .ok_or_else(|| UsageError("--instance too large for the API link's ports".into()))?;
    let api_port = args.api_port.unwrap_or(api_bind_default);
    let api_remote = args
        .api_remote
        .unwrap_or_else(|| SocketAddr::from(([127, 0, 0, 1], api_remote_default)));
    let per_instance = |base: &str| {
        PathBuf::from(match args.instance {
            0 => base.to_string(),
            i => format!("{base}-{i}"),
        })
    };
    let log_dir = args
        .log_dir
        .clone()
        .unwrap_or_else(|| per_instance("out/log"));
    let data_dir = args
        .data_dir
        .clone()
        .unwrap_or_else(|| per_instance("out/data"));
    let gcs = ServiceConfig {
        system_id,
        links: vec![
            LinkSpec {
                name: "gcs",
                bind: SocketAddr::new(args.bind, gcs_port),
                remote: args.gcs_remote,
                profile: LinkProfile::Normal,
            },
            LinkSpec {
                name: "api",
                bind: SocketAddr::new(args.bind, api_port),
                remote: api_remote,
                profile: LinkProfile::Onboard,
            },
        ],
        params_file: args.params.clone(),
        log_dir: Some(log_dir.clone()),
        data_dir: Some(data_dir),
    };
    let link_wake = gcs::LinkWake::default();
    let lockstep = LockstepOptions {
        sim: sim.clone(),
        connect_timeout: connect,
        stall_timeout: stall,
        log: args.log.clone(),
        duration_s: args.duration,
        exit_when_script_done: args.exit_after_landing,
        spin_wait: Duration::from_micros(args.spin_us),
        link_wake: Some(link_wake.clone()),
        ulog: (!args.no_ulog).then(|| RecorderConfig {
            dir: log_dir,
            epoch_unix_s: args.log_epoch.unwrap_or_else(|| {
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_secs())
            }),
            system_id,
        }),
    };
    tracing::info!(controller = %config.controller, %sim, "autopilot starting");
    // The newest signing timestamp of the last run: frames taken before are refused.
    let signed = match (key, &args.signing_key) {
        (Some(key), Some(key_file)) => {
            let state = args
                .signing_state
                .clone()
                .unwrap_or_else(|| gcs::signing_state::default_path(key_file, args.instance));
            Some(gcs::signing_state::open(
                key,
                Some(&state),
                gcs::wall_timestamp_now(),
            ))
        }
        _ => None,
    };
    let stack = Arc::new(Mutex::new(FlightStack::new(config)));
    // Set inside the signal handler itself, before tokio's signal task runs: a Ctrl-C in a
    // terminal interrupts both processes, and the simulator may close the link before that
    // task has cancelled the loop. The loop's end is then a shutdown, not a lost simulator.
    let interrupted = interrupt_flag();
    ignore_file_size_signal();
    // The GCS link runs on this one runtime thread; the lockstep loop has a thread of its own.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("tokio runtime")?;
    let report = runtime.block_on(async move {
        let shutdown = CancellationToken::new();
        let signal_token = shutdown.clone();
        tokio::spawn(async move {
            wait_for_signal().await;
            signal_token.cancel();
        });
        // Before the lockstep loop starts: a link that cannot bind ends the run (exit 1).
        let sockets = gcs::bind(&gcs).await?;
        let gcs_task = tokio::spawn(gcs::run(
            gcs,
            sockets,
            signed,
            stack.clone(),
            link_wake.clone(),
            shutdown.clone(),
        ));
        let stack_for_report = stack.clone();
        let lockstep_token = shutdown.clone();
        let result = tokio::task::spawn_blocking(move || {
            lockstep::run(lockstep, stack, script, lockstep_token)
        })
        .await
        .unwrap_or_else(|e| Err(anyhow::anyhow!("lockstep loop panicked: {e}")))
        .map(|mut r| {
            let lost = matches!(r.end, LinkEnd::SimulatorClosed | LinkEnd::SimulatorStalled);
            if lost && interrupted.load(Ordering::SeqCst) {
                r.end = LinkEnd::Shutdown;
            }
            r
        });
        // A lost simulator: tell the ground stations before going (the GCS task sends the
        // STATUSTEXT and an EMERGENCY heartbeat on its next ticks).
        let lost = match &result {
            Ok(r) if r.end == LinkEnd::SimulatorClosed => Some("connection closed"),
            Ok(r) if r.end == LinkEnd::SimulatorStalled => Some("no sensor data"),
            _ => None,
        };
        if let Some(why) = lost {
            gcs::lock(&stack_for_report).sensor_stream_lost(why);
            link_wake.notify_one();
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        shutdown.cancel();
        match tokio::time::timeout(Duration::from_secs(2), gcs_task).await {
            Ok(Ok(Err(e))) => tracing::warn!("GCS link: {e:#}"),
            Ok(_) => {}
            Err(_) => tracing::warn!("GCS link did not stop within 2 s"),
        }
        result
    })?;
    let rtf = if report.wall_time_s > 0.0 {
        report.sim_time_s / report.wall_time_s
    } else {
        0.0
    };
    let failed_logs = report.failed_logs.join("; ");
    match report.end {
        LinkEnd::Shutdown | LinkEnd::Finished => {
            eprintln!(
                "autopilot: {:?} after {} steps, {:.3} s simulated in {:.4} s wall ({:.1}x)",
                report.end, report.steps, report.sim_time_s, report.wall_time_s, rtf
            );
            if report.failed_logs.is_empty() {
                Ok(())
            } else {
                Err(LogFailed(format!("flight log write failed: {failed_logs}")).into())
            }
        }
        LinkEnd::SimulatorClosed => {
            tracing::error!("the simulator closed the connection");
            Err(SimulatorLost(format!(
                "simulator closed the connection at t = {:.3} s (simulated){}",
                report.sim_time_s,
                also_failed(&failed_logs)
            ))
            .into())
        }
        LinkEnd::SimulatorStalled => {
            tracing::error!("the simulator stalled");
            Err(SimulatorLost(format!(
                "simulator sent nothing for {:.1} s of wall time at t = {:.3} s (simulated){}",
                args.stall_timeout,
                report.sim_time_s,
                also_failed(&failed_logs)
            ))
            .into())
        }
    }
}

/// The failed logs, as a clause after a lost simulator's message ("" if none).
fn also_failed(failed_logs: &str) -> String {
    if failed_logs.is_empty() {
        String::new()
    } else {
        format!("; also, flight log write failed: {failed_logs}")
    }
}

/// Load the parameter file `path` over `config` at start: a stale `FILE.tmp` is removed, a
/// refused file is a usage error (exit 2) unless `reset` (then it is kept aside and the
/// defaults written in its place), and a file without an integrity record is rewritten
/// with one.
fn load_params(path: &Path, reset: bool, config: &mut StackConfig) -> Result<(), UsageError> {
    let usage = |e: &dyn std::fmt::Display| UsageError(format!("--params {}: {e}", path.display()));
    match param_file::remove_stale_tmp(path) {
        Ok(true) => tracing::warn!(
            file = %path.display(),
            "removed the temporary file of a save that did not finish (the parameter file is the last one saved)"
        ),
        Ok(false) => {}
        Err(e) => tracing::warn!("--params {}: {e}", path.display()),
    }
    let loaded = match param_file::load_checked(path, config) {
        Ok(l) => l,
        Err(e @ param_file::ParamFileError::Read { .. }) => return Err(usage(&e)),
        Err(e) if reset => {
            let aside = param_file::keep_aside(path).map_err(|e| usage(&e))?;
            tracing::warn!(
                "--params {}: {e}; --params-reset: starting with the default parameters, the refused file is kept as {}",
                path.display(),
                aside.display()
            );
            param_file::save(path, config).map_err(|e| usage(&e))?;
            return Ok(());
        }
        Err(e) => {
            return Err(UsageError(format!(
                "--params {}: {e} (refused; --params-reset starts with the defaults and keeps the file aside)",
                path.display()
            )));
        }
    };
    tracing::info!(applied = loaded.applied, file = %path.display(), "parameters loaded");
    if param_file::is_read_only(path) {
        tracing::warn!(
            file = %path.display(),
            "the parameter file is read-only: parameter changes will not be saved"
        );
    } else if loaded.integrity == param_file::Integrity::Unrecorded {
        tracing::warn!(
            file = %path.display(),
            "the parameter file has no integrity record (an earlier version's, or edited by hand): accepted, and rewritten with one"
        );
        if let Err(e) = param_file::save(path, config) {
            tracing::warn!("--params {}: {e}", path.display());
        }
    }
    Ok(())
}

/// A flag raised by SIGINT or SIGTERM (never raised where signals cannot be hooked).
fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    #[cfg(unix)]
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, flag.clone()) {
            tracing::warn!("cannot hook signal {sig}: {e}");
        }
    }
    flag
}

/// A file grown past the process's size limit (`ulimit -f`) must fail the write (EFBIG,
/// reported as a flight log failure) rather than end the flight: SIGXFSZ's default action
/// kills the process. A handler that only sets a flag nobody reads turns it off.
fn ignore_file_size_signal() {
    #[cfg(unix)]
    if let Err(e) = signal_hook::flag::register(
        signal_hook::consts::SIGXFSZ,
        Arc::new(AtomicBool::new(false)),
    ) {
        tracing::warn!("cannot hook SIGXFSZ: {e}");
    }
}

async fn wait_for_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        if let Ok(mut term) = signal(SignalKind::terminate()) {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            return;
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}

fn check(nominal: &Path, params: &Path) -> Result<()> {
    let model = NominalModel::load(nominal).context("nominal model")?;
    let config = ControllerConfig::load(params).context("parameter set")?;
    let c = model.coefficients();
    println!("nominal model {}", nominal.display());
    println!(
        "  m = {} kg, m*g = {:.5} N, l = {} m, d/b = {:.4e} m",
        model.mass_kg,
        model.weight_n(),
        model.torque_arm_m,
        model.yaw_torque_per_thrust_m()
    );
    println!(
        "  Eq. 4: a1 = {:.6}, a2 = {:.6e}, a3 = {:.6}, a4 = {:.6e}, a5 = {:.6}",
        c.a1, c.a2, c.a3, c.a4, c.a5
    );
    println!(
        "         b1 = {:.3}, b2 = {:.3}, b3 = {:.1}",
        c.b1, c.b2, c.b3
    );
    let hover = Mixer::new(&model).mix([model.weight_n(), 0.0, 0.0, 0.0]);
    println!(
        "  hover through the mixer: {:.4} N per rotor, motor command {:.3} of full{}",
        hover.thrust_n[0],
        hover.motor_cmd[0],
        if hover.saturated { " (SATURATED)" } else { "" }
    );
    match model.limits {
        Some(l) => println!(
            "  limits: |U1 - m*g| <= {} N, cos(roll)cos(pitch) >= {}",
            l.u1_max_deviation_n, l.min_tilt_cosine
        ),
        None => println!("  limits: none (idealised plant)"),
    }
    let a = &config.apid;
    println!("parameter set {}", params.display());
    println!(
        "  APID: mapping {:?}, initial gains {:?}, eta sign {:?}, projection {}",
        a.mapping, a.initial_gains, a.eta_sign_policy, a.gain_projection
    );
    for (axis, name) in Axis::ALL
        .iter()
        .zip(["x", "y", "z", "roll", "pitch", "yaw"])
    {
        let g = a.initial_gains.gains(*axis, a.mapping);
        let p = a.channels.get(*axis);
        println!(
            "  {name:<5} kp0 {:<8} ki0 {:<8} kd0 {:<8} beta ({}, {}, {}) k1 {} k2 {} eta_r {}",
            g.kp, g.ki, g.kd, p.beta_p, p.beta_i, p.beta_d, p.k1, p.k2, p.eta_r
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let preamble = cli_main::Preamble {
        error_prefix: "autopilot: error: ",
        ansi_only_on_terminal: false,
    };
    preamble.run(
        |cli: Cli| {
            match &cli.command {
                Command::Check { nominal, params } => {
                    check(nominal, params).map_err(|e| UsageError(format!("{e:#}")))?
                }
                Command::Run(args) => run(args)?,
            }
            Ok(ExitCode::SUCCESS)
        },
        |e| {
            if e.downcast_ref::<UsageError>().is_some() {
                2
            } else if e.downcast_ref::<SimulatorLost>().is_some() {
                3
            } else if e.downcast_ref::<LogFailed>().is_some() {
                4
            } else {
                1
            }
        },
    )
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    fn run_args(argv: &[&str]) -> RunArgs {
        let cli = Cli::try_parse_from(argv).unwrap();
        let Command::Run(args) = cli.command else {
            panic!("not run")
        };
        *args
    }

    #[test]
    fn the_links_bind_to_loopback_and_sign_nothing_unless_told_otherwise() {
        let args = run_args(&["autopilot", "run"]);
        assert_eq!(args.bind, IpAddr::from([127, 0, 0, 1]));
        assert!(args.signing_key.is_none());
    }

    #[test]
    fn a_missing_or_malformed_key_file_is_a_usage_error_naming_the_file() {
        let args = run_args(&["autopilot", "run", "--signing-key", "/nonexistent/gcs.key"]);
        let e = run(&args).unwrap_err();
        assert!(e.downcast_ref::<UsageError>().is_some(), "{e:#}");
        let text = format!("{e:#}");
        assert!(text.contains("/nonexistent/gcs.key"), "{text}");
        let path = std::env::temp_dir().join(format!("ap-main-key-{}", std::process::id()));
        std::fs::write(&path, "0123456789abcdef0123456789abcdef0123").unwrap();
        let p = path.display().to_string();
        let e = run(&run_args(&["autopilot", "run", "--signing-key", &p])).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        let text = format!("{e:#}");
        assert!(
            text.contains(&p) && text.contains("36 hex digits"),
            "{text}"
        );
        assert!(!text.contains("0123456789abcdef"), "{text}");
    }
}
