//! `sitl`: the front door of the Mambo SITL.
//!
//! - `sitl paper`: reproduce the paper's §4.1/4.2 circle experiment (table, CSV, figures, JSON).
//! - `sitl run`: fly any scenario file with one or all laws and print its indices.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use autopilot::ControllerKind;
use clap::{Parser, Subcommand, ValueEnum};
use simulator::environment::perturbation::NoiseSpread;
use sitl::harness;
use sitl::paper::{Experiment, PlantChoice, format_table, json_report};
use sitl::paths::config_dir;
use sitl::report::{csv, plots};
use sitl::scenarios::{InitialStateSpec, Scenario};
use sitl::trace::RunTrace;

#[derive(Parser, Debug)]
#[command(
    name = "sitl",
    version,
    about = "Parrot Mambo SITL: the paper's experiments and closed-loop runs"
)]
struct Cli {
    /// Folder of the shipped configuration (default: ./config, else the source tree's).
    #[arg(long, global = true)]
    config_dir: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum PlantArg {
    /// The paper's idealised Euler model (Eqs. 1-10).
    Paper,
    /// The 6-DOF Mambo rigid body, through the mixer and motor limits.
    Mambo,
}

impl From<PlantArg> for PlantChoice {
    fn from(p: PlantArg) -> Self {
        match p {
            PlantArg::Paper => PlantChoice::Paper,
            PlantArg::Mambo => PlantChoice::Mambo,
        }
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Reproduce Section 4.1/4.2: 3 controllers x {without, with perturbation} on the circle.
    Paper(PaperArgs),
    /// Fly a scenario file with one law (or all) and print its indices.
    Run(RunArgs),
}

/// Command-line overrides of a scenario's engineering choices (`spec/control.md` §5).
#[derive(clap::Args, Debug, Clone)]
struct Overrides {
    /// Override the scenario's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Hold time of each attitude-noise sample, s (the spec's default is 0.1).
    #[arg(long)]
    noise_hold: Option<f64>,
    /// Read the 0.08 of N(0, 0.08) as a variance or as a standard deviation.
    #[arg(long, value_enum)]
    noise_spread: Option<SpreadArg>,
    /// Initial state: on the ground below the reference's start, or the paper's literal one.
    #[arg(long, value_enum)]
    initial_state: Option<InitialArg>,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum SpreadArg {
    /// 0.08 is the variance (sigma 0.283).
    Variance,
    /// 0.08 is the standard deviation.
    Sigma,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum InitialArg {
    /// (0, 1, 0) for the circle: on the ground below the reference at t = 0.
    BelowReferenceStart,
    /// The paper's literal (x, y, z, roll, pitch, yaw) = (0, 0, 0, 0, 0, 1).
    Literal,
}

impl Overrides {
    /// Apply to `scenario`, rejecting values out of range.
    fn apply(&self, scenario: &mut Scenario) -> Result<()> {
        if let Some(s) = self.seed {
            scenario.seed = s;
        }
        if let Some(h) = self.noise_hold {
            if !(h.is_finite() && h > 0.0) {
                bail!(UsageError(format!(
                    "--noise-hold must be a positive number of seconds, got {h}"
                )));
            }
            scenario.perturbation.noise_hold_s = h;
        }
        if let Some(sp) = self.noise_spread {
            scenario.perturbation.noise_spread = match sp {
                SpreadArg::Variance => NoiseSpread::Variance,
                SpreadArg::Sigma => NoiseSpread::Sigma,
            };
        }
        if let Some(i) = self.initial_state {
            scenario.initial_state = match i {
                InitialArg::BelowReferenceStart => InitialStateSpec::BelowReferenceStart,
                InitialArg::Literal => InitialStateSpec::Literal,
            };
        }
        Ok(())
    }
}

/// A bad command-line value (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct UsageError(String);

#[derive(clap::Args, Debug)]
struct PaperArgs {
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "paper")]
    plant: PlantArg,
    /// Print only the JSON report on stdout.
    #[arg(long)]
    json: bool,
    /// Output folder for CSV traces and figures.
    #[arg(long, default_value = "out/paper")]
    out: PathBuf,
    #[command(flatten)]
    overrides: Overrides,
    /// Scenario file (default: <config>/scenarios/paper-circle.toml).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Parameter set: a name under <config>/controllers/ (section4, table4) or a path.
    #[arg(long, default_value = "section4")]
    params: String,
    /// Skip the CSV traces and figures.
    #[arg(long)]
    no_files: bool,
}

#[derive(clap::Args, Debug)]
struct RunArgs {
    /// Scenario file, or a name under <config>/scenarios/ (e.g. mambo-hover).
    #[arg(long, default_value = "mambo-hover")]
    scenario: String,
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "mambo")]
    plant: PlantArg,
    /// apid, sta, tanh or all.
    #[arg(long, default_value = "all")]
    controller: String,
    /// Turn the Section 4.2 perturbation on.
    #[arg(long)]
    perturbed: bool,
    /// Parameter set: a name under <config>/controllers/ or a path.
    #[arg(long, default_value = "section4")]
    params: String,
    #[command(flatten)]
    overrides: Overrides,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// `name` as a path if it names a file, else `<dir>/<name>.toml`.
fn resolve(dir: &Path, name: &str) -> PathBuf {
    let p = PathBuf::from(name);
    if p.is_file() || name.ends_with(".toml") || name.contains('/') {
        p
    } else {
        dir.join(format!("{name}.toml"))
    }
}

fn write_outputs(out: &Path, traces: &[RunTrace]) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut written = Vec::new();
    for t in traces {
        let p = out.join(csv::trace_file_name(t));
        csv::write_trace_csv(&p, t)?;
        written.push(p);
    }
    written.extend(plots::write_figures(out, traces)?);
    Ok(written)
}

fn paper(cfg: &Path, args: &PaperArgs) -> Result<()> {
    let PaperArgs {
        plant,
        json,
        ref out,
        ref overrides,
        ref scenario,
        ref params,
        no_files,
    } = *args;
    let scenario = scenario
        .clone()
        .unwrap_or_else(|| cfg.join("scenarios").join("paper-circle.toml"));
    let params = resolve(&cfg.join("controllers"), params);
    let mut exp = Experiment::load(cfg, plant.into(), &scenario, &params)?;
    overrides.apply(&mut exp.scenario)?;
    tracing::info!(
        plant = exp.plant.name(),
        seed = exp.scenario.seed,
        "flying 6 runs"
    );
    let runs = exp.run_all(!no_files);
    let mut stdout = std::io::stdout().lock();
    if json {
        let report = json_report(&exp.scenario.name, &exp.plant, &runs);
        serde_json::to_writer(&mut stdout, &report).context("cannot write JSON")?;
        writeln!(stdout)?;
    } else {
        write!(
            stdout,
            "{}",
            format_table(&exp.scenario.name, &exp.plant, &runs)
        )?;
    }
    if !no_files {
        let traces: Vec<RunTrace> = runs.into_iter().map(|r| r.trace).collect();
        let files = write_outputs(out, &traces)?;
        if json {
            tracing::info!(count = files.len(), folder = %out.display(), "wrote CSV traces and figures");
        } else {
            writeln!(
                stdout,
                "wrote {} files (CSV traces, SVG figures) to {}",
                files.len(),
                out.display()
            )?;
        }
    }
    Ok(())
}

fn run_cmd(cfg: &Path, args: &RunArgs) -> Result<()> {
    let RunArgs {
        ref scenario,
        plant,
        ref controller,
        perturbed,
        ref params,
        ref overrides,
        json,
    } = *args;
    let scenario = resolve(&cfg.join("scenarios"), scenario);
    let params = resolve(&cfg.join("controllers"), params);
    let mut exp = Experiment::load(cfg, plant.into(), &scenario, &params)?;
    overrides.apply(&mut exp.scenario)?;
    let kinds: Vec<ControllerKind> = if controller.eq_ignore_ascii_case("all") {
        ControllerKind::ALL.to_vec()
    } else {
        vec![controller.parse()?]
    };
    let runs: Vec<_> = kinds
        .iter()
        .map(|&k| harness::run(&exp.run_spec(k, perturbed, false)))
        .collect();
    let mut stdout = std::io::stdout().lock();
    if json {
        let report = json_report(&exp.scenario.name, &exp.plant, &runs);
        serde_json::to_writer(&mut stdout, &report.runs).context("cannot write JSON")?;
        writeln!(stdout)?;
    } else {
        writeln!(
            stdout,
            "{} on the {} plant{}",
            exp.scenario.name,
            exp.plant.name(),
            if perturbed { ", perturbed" } else { "" }
        )?;
        writeln!(
            stdout,
            "{:<6}{:>12}{:>12}{:>12}{:>16}{:>10}",
            "law", "ISE x", "ISE y", "ISE z", "RMS pos err m", "diverged"
        )?;
        for r in &runs {
            let m = &r.metrics;
            writeln!(
                stdout,
                "{:<6}{:>12.4e}{:>12.4e}{:>12.4e}{:>16.4}{:>10}",
                r.controller.name(),
                m.ise.x,
                m.ise.y,
                m.ise.z,
                m.rms_position_error_m,
                r.diverged
            )?;
        }
    }
    if runs.iter().any(|r| r.diverged) {
        bail!("at least one run diverged");
    }
    Ok(())
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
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
    let cfg = config_dir(cli.config_dir.as_deref());
    let result = match &cli.command {
        Command::Paper(args) => paper(&cfg, args),
        Command::Run(args) => run_cmd(&cfg, args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // A bad configuration file or value is a usage error (2); anything else is 1.
            let usage = e.downcast_ref::<config_loader::ConfigError>().is_some()
                || e.downcast_ref::<UsageError>().is_some()
                || e.downcast_ref::<autopilot::flight::control::UnknownController>()
                    .is_some();
            ExitCode::from(if usage { 2 } else { 1 })
        }
    }
}
