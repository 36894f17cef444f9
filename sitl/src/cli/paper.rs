//! `sitl paper`: the §4.1/4.2 circle experiment — table or JSON, CSV traces and figures.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sitl::paper::{Experiment, PlantChoice, format_table, json_report, resolve};
use sitl::trace::RunTrace;

use super::args::Overrides;

#[derive(clap::Args, Debug)]
pub struct PaperArgs {
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "paper")]
    plant: PlantChoice,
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

/// Fly the six runs and print and write their reports.
pub fn run(cfg: &Path, args: &PaperArgs) -> Result<()> {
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
    let mut exp = Experiment::load(cfg, plant, &scenario, &params)?;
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
        std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
        let files = sitl::report::write_traces_and_figures(out, &traces)?;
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
