//! The `sitl` command line: the clap tree, one module per subcommand (its flags and a thin
//! `run` over the library), the flags they share, and the exit codes.

pub mod args;
pub mod bench;
pub mod campaign;
pub mod fly;
pub mod paper;
pub mod run;
pub mod tune;
pub mod up;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "sitl",
    version,
    about = "Parrot Mambo SITL: the paper's experiments and closed-loop runs"
)]
pub struct Cli {
    /// Folder of the shipped configuration (default: ./config, else the source tree's).
    #[arg(long, global = true)]
    pub config_dir: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Reproduce Section 4.1/4.2: 3 controllers x {without, with perturbation} on the circle.
    Paper(paper::PaperArgs),
    /// Fly a scenario file with one law (or all) and print its indices.
    Run(run::RunArgs),
    /// Start the simulator and the autopilot (PX4 simulator API, lockstep) until Ctrl-C.
    Up(up::UpArgs),
    /// Start both processes and fly a flight over MAVLink.
    Fly(fly::FlyArgs),
    /// Benchmarks: control/physics/world steps, in-process and lockstep flights, mission
    /// upload, peak memory, pacing, and RotorPy on the same scenario (one table or JSON).
    Bench(bench::BenchArgs),
    /// A robustness campaign: N in-process flights in parallel over drawn mass/inertia errors,
    /// motor gains, winds and estimate errors; ISE/IAE distributions per law, plots, JSON.
    Campaign(campaign::CampaignArgs),
    /// Tune the APID learning rates and sliding constants (Nelder-Mead) against a campaign
    /// cost; write the best set as an autopilot parameter file.
    Tune(tune::TuneArgs),
}

/// A bad command-line value (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// The exit code of a failed command: 2 for a bad configuration file or value (a usage
/// error), 1 for anything else.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    let usage = e.downcast_ref::<config_loader::ConfigError>().is_some()
        || e.downcast_ref::<UsageError>().is_some()
        || e.downcast_ref::<autopilot::flight::control::UnknownController>()
            .is_some();
    if usage { 2 } else { 1 }
}

/// A campaign that could not be set up, as the command line reports it: a bad file as the
/// configuration error it is, a bad setting as a usage error.
pub fn setup_error(e: sitl::campaign::SetupError) -> anyhow::Error {
    match e {
        sitl::campaign::SetupError::Config(c) => c.into(),
        sitl::campaign::SetupError::Campaign(c) => UsageError(c.to_string()).into(),
        sitl::campaign::SetupError::World(w) => w.into(),
    }
}
