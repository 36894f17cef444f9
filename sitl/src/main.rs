//! `sitl`: the front door of the Mambo SITL.
//!
//! - `sitl paper`: reproduce the paper's §4.1/4.2 circle experiment (table, CSV, figures, JSON).
//! - `sitl run`: fly any scenario file with one or all laws and print its indices.
//! - `sitl up`: start the simulator and the autopilot (lockstep) until Ctrl-C; N pairs at once.
//! - `sitl fly`: start both and fly the hover, the orbit or the square over MAVLink, and report it.
//! - `sitl bench`: step, flight, upload, memory, pacing and RotorPy benchmarks (table or JSON).
//! - `sitl campaign`: a robustness campaign of in-process flights over drawn errors, in shards.
//! - `sitl tune`: tune the APID gains against a campaign and write them as a parameter file.
//!
//! Each subcommand is a module under `cli/`; this file only parses and dispatches.

mod cli;

use std::process::ExitCode;

use cli::{Cli, Command};

fn main() -> ExitCode {
    let preamble = cli_main::Preamble {
        error_prefix: "error: ",
        ansi_only_on_terminal: false,
    };
    preamble.run(
        |cli: Cli| {
            let cfg = sitl::paths::config_dir(cli.config_dir.as_deref());
            match &cli.command {
                Command::Paper(args) => cli::paper::run(&cfg, args)?,
                Command::Run(args) => cli::run::run(&cfg, args)?,
                Command::Up(args) => cli::up::run(&cfg, args)?,
                Command::Fly(args) => cli::fly::run(&cfg, args)?,
                Command::Bench(args) => cli::bench::run(&cfg, args)?,
                Command::Campaign(args) => cli::campaign::run(&cfg, args)?,
                Command::Tune(args) => cli::tune::run(&cfg, args)?,
            }
            Ok(ExitCode::SUCCESS)
        },
        cli::exit_code,
    )
}
