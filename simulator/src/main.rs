//! `simulator`: the physics process. The PX4 simulator-API server arrives with the
//! two-process SITL; today it checks an airframe and drops it to show the plant.
//!
//! - `simulator check --airframe FILE` validates a rigid-body airframe and prints its
//!   derived limits (full thrust, thrust-to-weight, hover speed and command).
//! - `simulator hover --airframe FILE --seconds T` holds the hover command open loop in the
//!   air for T simulated seconds and prints the drift, a quick check of the model.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use nalgebra::Vector3;
use simulator::airframe::MamboAirframe;
use simulator::environment::Disturbance;
use simulator::model::rigid_body::{RigidBody, RigidBodyState};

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

#[derive(Subcommand, Debug)]
enum Command {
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

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    let result = match &cli.command {
        Command::Check { airframe } => check(airframe),
        Command::Hover {
            airframe,
            seconds,
            dt,
        } => hover(airframe, *seconds, *dt),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
