//! `sitl tune`: tune the APID learning rates and sliding constants against a training
//! campaign, judge the result on a held-out one, and write it as parameter files.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use sitl::campaign::draw::{DrawRanges, WindChoice};
use sitl::campaign::{self, Campaign};
use sitl::paper::PlantChoice;
use sitl::tune::{self, TuneError, TuneRun, TuneSettings};

use super::{UsageError, setup_error};

#[derive(clap::Args, Debug)]
pub struct TuneArgs {
    /// The starting parameter set: a name under <config>/controllers/ or a path.
    #[arg(long, default_value = "table4")]
    params: String,
    /// Scenario file, or a name under <config>/scenarios/.
    #[arg(long, default_value = "paper-circle")]
    scenario: String,
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "mambo")]
    plant: PlantChoice,
    /// Seed of the training campaign.
    #[arg(long, default_value_t = 1)]
    train_seed: u64,
    /// Flights of the training campaign (each cost evaluation flies them all).
    #[arg(long, default_value_t = 12)]
    train_flights: usize,
    /// Seed of the held-out campaign the result is judged on.
    #[arg(long, default_value_t = 1001)]
    held_out_seed: u64,
    /// Flights of the held-out campaign.
    #[arg(long, default_value_t = 48)]
    held_out_flights: usize,
    /// Nelder-Mead iterations at most.
    #[arg(long, default_value_t = 60)]
    iterations: u64,
    /// Mass and inertia error levels of the draws (fractions).
    #[arg(long, default_value = "0.25", value_delimiter = ',')]
    levels: Vec<f64>,
    /// Motor gain spread of the draws.
    #[arg(long, default_value_t = 0.0)]
    motor_spread: f64,
    /// Winds of the draws.
    #[arg(long, default_value = "none,dryden", value_delimiter = ',')]
    winds: Vec<WindChoice>,
    /// Estimate-error levels of the draws.
    #[arg(long, default_value = "0,1", value_delimiter = ',')]
    noise_levels: Vec<f64>,
    /// Fly without the scenario's Section 4.2 perturbation (it is on by default).
    #[arg(long)]
    no_paper_perturbation: bool,
    /// Simulated length of each flight, s (default: the scenario's).
    #[arg(long)]
    duration: Option<f64>,
    /// Output folder: apid-tuned.params (autopilot --params), apid-tuned.toml (sitl --params),
    /// tune.json.
    #[arg(long, default_value = "out/tune")]
    out: PathBuf,
}

impl TuneArgs {
    /// What the training and the held-out campaigns share.
    fn settings(&self) -> TuneSettings {
        TuneSettings {
            scenario: self.scenario.clone(),
            plant: self.plant,
            params: self.params.clone(),
            ranges: DrawRanges {
                mass_inertia_levels: self.levels.clone(),
                motor_spread: self.motor_spread,
                winds: self.winds.clone(),
                noise_levels: self.noise_levels.clone(),
            },
            paper_perturbation: !self.no_paper_perturbation,
            duration_s: self.duration,
        }
    }
}

/// Search, judge the result on the held-out campaign, write and print it.
pub fn run(cfg: &Path, args: &TuneArgs) -> Result<()> {
    let settings = args.settings();
    let load = |seed: u64, flights: usize| -> Result<Campaign> {
        let spec = settings.campaign(seed, flights).spec(cfg)?;
        campaign::load(cfg, spec).map_err(setup_error)
    };
    let train = load(args.train_seed, args.train_flights)?;
    let held_out = load(args.held_out_seed, args.held_out_flights)?;
    if args.iterations == 0 {
        bail!(UsageError("--iterations must be at least 1".into()));
    }
    let base = train.experiment.controllers;
    let t = std::time::Instant::now();
    let result = tune::tune(&train, &base, args.iterations)?;
    let wall_s = t.elapsed().as_secs_f64();
    let run = TuneRun {
        start: args.params.clone(),
        train: (args.train_seed, args.train_flights),
        held_out: (args.held_out_seed, args.held_out_flights),
        held_out_start_cost: tune::cost(&held_out, &base),
        held_out_best_cost: tune::cost(&held_out, &result.best),
        result,
        wall_s,
    };
    let files = tune::write_outputs(cfg, &args.out, &run).map_err(|e| match e {
        TuneError::Config(c) => anyhow::Error::from(c),
        other => other.into(),
    })?;
    print!("{}", tune::format_report(&run, &files));
    Ok(())
}
