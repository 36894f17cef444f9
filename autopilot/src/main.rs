//! `autopilot`: the flight-stack process. The simulator and ground-station links arrive
//! with the two-process SITL; today it checks and explains a configuration.
//!
//! `autopilot check --nominal FILE --params FILE` loads the nominal model and a controller
//! parameter set, validates them, and prints what the controllers will use: Eq. 4's
//! coefficients, the hover point through the mixer, and each law's starting gains.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use autopilot::NominalModel;
use autopilot::flight::control::mixer::Mixer;
use autopilot::flight::control::{Axis, ControllerConfig};
use clap::{Parser, Subcommand};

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
        Command::Check { nominal, params } => check(nominal, params),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
