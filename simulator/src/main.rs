//! `simulator`: the physics process of the two-process SITL.
//!
//! - `simulator serve [--config config/world/mambo.toml] [--seed N] [--speed 1|N|max] …`
//!   runs the world behind PX4's simulator API: a TCP server on 127.0.0.1:4560 + instance,
//!   one autopilot, lockstep (see `docs/simulator.md`). Exit codes: 0 the `--duration` was
//!   flown; 1 an I/O failure (port in use, log file); 2 a bad flag or config value; 3 the
//!   autopilot closed the link, stalled, or never came.
//! - `simulator check --airframe FILE` validates a rigid-body airframe and prints its
//!   derived limits (full thrust, thrust-to-weight, hover speed and command).
//! - `simulator hover --airframe FILE --seconds T` holds the hover command open loop in the
//!   air for T simulated seconds and prints the drift, a quick check of the model.

use std::net::IpAddr;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use nalgebra::Vector3;
use simulator::airframe::MamboAirframe;
use simulator::bridge::pacer::Speed;
use simulator::bridge::server::{ServeEnd, ServeOptions, serve};
use simulator::environment::Disturbance;
use simulator::environment::wind::WindKind;
use simulator::model::rigid_body::{RigidBody, RigidBodyState};
use simulator::world::{World, WorldConfig};

#[derive(Parser, Debug)]
#[command(
    name = "simulator",
    version,
    about = "Parrot Mambo simulator (6-DOF rigid body)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// `--wind` values: override the world file's wind kind.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum WindArg {
    /// Still air.
    None,
    /// The world file's constant wind.
    Constant,
    /// The world file's Dryden turbulence.
    Dryden,
    /// The world file's 1-cos gust.
    Gust,
    /// The paper's Section 4.2 pulse + noise perturbation.
    #[value(alias = "paper-pulse", alias = "paper_pulse")]
    Paper,
}

impl From<WindArg> for WindKind {
    fn from(w: WindArg) -> Self {
        match w {
            WindArg::None => WindKind::None,
            WindArg::Constant => WindKind::Constant,
            WindArg::Dryden => WindKind::Dryden,
            WindArg::Gust => WindKind::Gust,
            WindArg::Paper => WindKind::PaperPulse,
        }
    }
}

fn positive_seconds(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 && x < 1e9 => Ok(x),
        _ => Err(format!("must be a number of seconds > 0, got `{s}`")),
    }
}

/// Flags of `simulator serve`.
#[derive(clap::Args, Debug)]
struct ServeArgs {
    /// World file (default: config/world/mambo.toml under ./config, else the source tree's).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Vehicle instance: the default port is 4560 + instance.
    #[arg(long, default_value_t = 0)]
    instance: u16,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// TCP port (overrides 4560 + instance).
    #[arg(long)]
    port: Option<u16>,
    /// Pacing: 1 = wall clock, N = N times faster, max = unpaced.
    #[arg(long, default_value = "1")]
    speed: Speed,
    /// Run seed: fixes every random draw (sensor noise, turbulence).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Stop after this many simulated seconds (default: until the autopilot disconnects).
    #[arg(long, value_parser = positive_seconds)]
    duration: Option<f64>,
    /// Wall seconds to wait for an actuator message before declaring the autopilot stalled.
    #[arg(long, default_value = "1.0", value_parser = positive_seconds)]
    stall_timeout: f64,
    /// Wall seconds to wait for the autopilot to connect and speak.
    #[arg(long, default_value = "30", value_parser = positive_seconds)]
    connect_timeout: f64,
    /// Override the world file's wind kind.
    #[arg(long, value_enum)]
    wind: Option<WindArg>,
    /// CSV log: truth and motor commands, one row per step.
    #[arg(long)]
    log: Option<PathBuf>,
    /// After sending a step's sensors, poll for the answer without sleeping for up to this
    /// many µs (0 = always sleep in the blocking read). Waking a sleeping process costs
    /// more than a whole step on a small machine; the budget bounds the CPU spent.
    #[arg(long, default_value_t = 100)]
    spin_us: u64,
    /// Listen on this Unix-domain socket instead of TCP (the autopilot then runs with
    /// `--sim unix:PATH`): the same MAVLink bytes, about half the round trip on one machine.
    #[arg(long, value_name = "PATH")]
    unix: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the world behind PX4's simulator API for one autopilot (TCP, lockstep).
    Serve(ServeArgs),
    /// Validate a rigid-body airframe file and print its derived limits.
    Check {
        /// Airframe file (e.g. config/airframes/mambo.toml).
        #[arg(long)]
        airframe: PathBuf,
    },
    /// Hold the hover command open loop at 1 m and print the drift after some time.
    Hover {
        /// Airframe file (e.g. config/airframes/mambo.toml).
        #[arg(long)]
        airframe: PathBuf,
        /// Simulated seconds.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Physics step, s.
        #[arg(long, default_value_t = 0.001)]
        dt: f64,
    },
}

fn hover_command(a: &MamboAirframe) -> f64 {
    a.body.mass_kg * a.body.gravity_m_s2 / (4.0 * a.thrust_max_per_rotor_n())
}

fn check(path: &Path) -> Result<()> {
    let a = MamboAirframe::load(path).context("airframe")?;
    let hover_thrust = a.body.mass_kg * a.body.gravity_m_s2 / 4.0;
    let hover_omega = (hover_thrust / a.rotors.thrust_coefficient_n_per_rad2_s2).sqrt();
    println!("airframe {}", path.display());
    println!(
        "  mass {} kg, weight {:.4} N",
        a.body.mass_kg,
        a.body.mass_kg * a.body.gravity_m_s2
    );
    println!(
        "  full thrust {:.4} N per rotor at {:.0} rad/s; thrust-to-weight {:.2}",
        a.thrust_max_per_rotor_n(),
        a.omega_max_rad_s(),
        a.thrust_to_weight()
    );
    println!(
        "  hover: {:.4} N per rotor, {:.0} rad/s, normalised command {:.3} (Parrot command {:.0})",
        hover_thrust,
        hover_omega,
        hover_command(&a),
        hover_command(&a) * a.rotors.command_max
    );
    println!("  motor time constant {} s", a.rotors.motor_time_constant_s);
    Ok(())
}

fn hover(path: &Path, seconds: f64, dt: f64) -> Result<()> {
    anyhow::ensure!(
        seconds.is_finite() && seconds > 0.0,
        "--seconds must be > 0, got {seconds}"
    );
    anyhow::ensure!(
        dt.is_finite() && dt > 0.0 && dt <= 0.01,
        "--dt must be in (0, 0.01] s, got {dt}"
    );
    let a = MamboAirframe::load(path).context("airframe")?;
    let start = Vector3::new(0.0, 0.0, -1.0);
    let mut initial = RigidBodyState::at_rest(start, 0.0);
    let c = hover_command(&a);
    let omega = (a.rotors.command_to_omega_sq_gain * a.rotors.command_max * c).sqrt();
    initial.rotor_speed_rad_s = [omega; 4];
    let mut body = RigidBody::new(a, initial);
    let steps = (seconds / dt).round() as u64;
    for _ in 0..steps {
        body.step([c; 4], &Disturbance::default(), Vector3::zeros(), dt);
    }
    let s = body.state();
    println!(
        "after {seconds} s at the hover command {c:.4}: drift {:.3e} m, tilt {:.3e} rad",
        (s.pos_ned_m - start).norm(),
        s.euler_zyx_rad()[0].abs().max(s.euler_zyx_rad()[1].abs())
    );
    Ok(())
}

/// The default world file: `./config/world/mambo.toml` when run from the repository root,
/// else the one of the source tree this binary was built from.
fn default_world_file() -> PathBuf {
    let local = Path::new("config");
    let root = if local.is_dir() {
        local.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join("config")
    };
    root.join("world").join("mambo.toml")
}

fn run_serve(args: &ServeArgs) -> ExitCode {
    let path = args.config.clone().unwrap_or_else(default_world_file);
    let world = match WorldConfig::load_with_wind(&path, args.seed, args.wind.map(Into::into))
        .map_err(anyhow::Error::from)
        .and_then(|cfg| World::new(cfg).map_err(anyhow::Error::from))
    {
        Ok(w) => w,
        Err(e) => {
            eprintln!("error: world config: {e:#}");
            return ExitCode::from(2);
        }
    };
    let Some(port) = args.port.or_else(|| 4560u16.checked_add(args.instance)) else {
        eprintln!(
            "error: --instance {} gives a port above 65535",
            args.instance
        );
        return ExitCode::from(2);
    };
    let options = ServeOptions {
        bind: args.bind,
        port,
        speed: args.speed,
        duration_s: args.duration,
        stall_timeout: Duration::from_secs_f64(args.stall_timeout),
        connect_timeout: Duration::from_secs_f64(args.connect_timeout),
        log: args.log.clone(),
        spin_wait: Duration::from_micros(args.spin_us),
        unix: args.unix.clone(),
    };
    tracing::info!(world = %path.display(), seed = args.seed, speed = %args.speed, "simulator");
    #[cfg(unix)]
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, simulator::bridge::server::stop_flag()) {
            tracing::warn!("cannot install the Ctrl-C handler: {e}");
        }
    }
    match serve(world, &options) {
        Ok(r) => {
            let figures = format!(
                "{} steps, {:.3} s simulated in {:.3} s wall, real-time factor {:.2}",
                r.steps,
                r.sim_time_s,
                r.wall_time_s,
                r.real_time_factor()
            );
            match r.end {
                ServeEnd::Finished => {
                    tracing::info!(%figures, "duration reached");
                    eprintln!("simulator: finished: {figures}");
                    ExitCode::SUCCESS
                }
                ServeEnd::PeerClosed => {
                    tracing::error!(%figures, "the autopilot closed the connection");
                    eprintln!(
                        "simulator: the autopilot closed the connection at t = {:.3} s ({figures}); exiting with code 3",
                        r.sim_time_s
                    );
                    ExitCode::from(3)
                }
                ServeEnd::Stopped => {
                    tracing::info!(%figures, "stopped on request");
                    eprintln!("simulator: stopped on request ({figures})");
                    ExitCode::SUCCESS
                }
                ServeEnd::PeerStalled => {
                    tracing::error!(%figures, stall_timeout_s = args.stall_timeout, "the autopilot stalled");
                    eprintln!(
                        "simulator: the autopilot stalled: no HIL_ACTUATOR_CONTROLS within {} s at t = {:.3} s ({figures}); exiting with code 3",
                        args.stall_timeout, r.sim_time_s
                    );
                    ExitCode::from(3)
                }
            }
        }
        Err(e) => {
            let code = e.exit_code();
            tracing::error!(error = %e, "simulator stopped");
            eprintln!("simulator: {e}; exiting with code {code}");
            ExitCode::from(code)
        }
    }
}

fn main() -> ExitCode {
    let preamble = cli_main::Preamble {
        error_prefix: "error: ",
        ansi_only_on_terminal: true,
    };
    preamble.run(
        |cli: Cli| {
            match &cli.command {
                Command::Serve(args) => return Ok(run_serve(args)),
                Command::Check { airframe } => check(airframe)?,
                Command::Hover {
                    airframe,
                    seconds,
                    dt,
                } => hover(airframe, *seconds, *dt)?,
            }
            Ok(ExitCode::SUCCESS)
        },
        |_| 2,
    )
}
