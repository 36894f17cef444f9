//! `sitl run`: fly a scenario file with one law or all, and print its indices.

use std::io::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};
use autopilot::ControllerKind;
use sitl::harness;
use sitl::paper::{Experiment, PlantChoice, json_report, resolve};

use super::args::Overrides;

#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Scenario file, or a name under <config>/scenarios/ (e.g. mambo-hover).
    #[arg(long, default_value = "mambo-hover")]
    scenario: String,
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "mambo")]
    plant: PlantChoice,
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

/// Fly the runs and print their indices; an error if any diverged.
pub fn run(cfg: &Path, args: &RunArgs) -> Result<()> {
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
    let mut exp = Experiment::load(cfg, plant, &scenario, &params)?;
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
