//! `sitl tune`: tune the APID learning rates and sliding constants against a training
//! campaign, judge the result on a held-out one, and write it as parameter files.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use sitl::campaign::draw::{DrawRanges, WindChoice};
use sitl::campaign::{self, Campaign};
use sitl::paper::PlantChoice;
use sitl::tune::{self, TuneError, TuneRun, TuneSettings};

use super::{UsageError, setup_error};

#[derive(clap::Args, Debug)]
pub struct TuneArgs {
    /// The starting parameter set (with --judge: the baseline): a name under
    /// <config>/controllers/ or a path.
    #[arg(long, default_value = "table4")]
    params: String,
    /// Scenario file, or a name under <config>/scenarios/ (default paper-circle; harness
    /// only: the full stack flies the orbit mission).
    #[arg(long)]
    scenario: Option<String>,
    /// What the cost flies: `harness` (the controllers on the true state, the paper circle's
    /// ISE) or `full` (the autopilot's flight stack on the orbit mission: IAE and radius
    /// error RMS; the Section 4.2 perturbation is the harness's and is off).
    #[arg(long, value_enum, default_value = "harness")]
    stack: campaign::Stack,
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
    /// Estimate-error levels of the draws (default 0,1; harness only, see `sitl campaign`).
    #[arg(long, value_delimiter = ',')]
    noise_levels: Option<Vec<f64>>,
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
    /// Instead of searching, judge this autopilot parameter file: fly the orbit in
    /// two-process SITL (`sitl fly orbit --params FILE --seed S`) on --seeds seeds, beside
    /// the --params set (Table 4 by default) written as a parameter file, and compare the
    /// radius error RMS and IAE x+y+z (judge.json in --out).
    #[arg(long, value_name = "FILE")]
    judge: Option<PathBuf>,
    /// Seeds 1..=N of the judgement.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
}

impl TuneArgs {
    /// What the training and the held-out campaigns share.
    fn settings(&self) -> Result<TuneSettings> {
        Ok(TuneSettings {
            scenario: super::campaign::scenario(
                self.stack,
                self.scenario.as_deref(),
                "paper-circle",
            )?,
            plant: self.plant,
            params: self.params.clone(),
            ranges: DrawRanges {
                mass_inertia_levels: self.levels.clone(),
                motor_spread: self.motor_spread,
                winds: self.winds.clone(),
                noise_levels: super::campaign::noise_levels(
                    self.stack,
                    self.noise_levels.as_deref(),
                    &[0.0, 1.0],
                ),
            },
            // On by default for the harness; the full stack has no such disturbance.
            paper_perturbation: !self.no_paper_perturbation
                && self.stack == campaign::Stack::Harness,
            duration_s: self.duration,
            stack: self.stack,
        })
    }
}

/// Search, judge the result on the held-out campaign, write and print it.
pub fn run(cfg: &Path, args: &TuneArgs) -> Result<()> {
    if let Some(file) = &args.judge {
        return judge(cfg, args, file);
    }
    let settings = args.settings()?;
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
        stack: args.stack,
    };
    let files = tune::write_outputs(cfg, &args.out, &run).map_err(|e| match e {
        TuneError::Config(c) => anyhow::Error::from(c),
        other => other.into(),
    })?;
    print!("{}", tune::format_report(&run, &files));
    Ok(())
}

/// Fly `file` and the --params set in two-process SITL on seeds 1..=--seeds; print and write
/// the judgement.
fn judge(cfg: &Path, args: &TuneArgs, file: &Path) -> Result<()> {
    use sitl::judge::{self, JudgedSeed};
    if !file.is_file() {
        bail!(UsageError(format!(
            "--judge {}: no such file",
            file.display()
        )));
    }
    if args.seeds == 0 {
        bail!(UsageError("--seeds must be at least 1".into()));
    }
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    // The candidate is flown from a copy: the autopilot may save parameters into its file.
    let candidate = out.join("candidate.params");
    std::fs::copy(file, &candidate)
        .with_context(|| format!("cannot copy {} to {}", file.display(), candidate.display()))?;
    let set = sitl::campaign::CampaignRequest {
        seed: 1,
        flights: 1,
        controllers: vec![autopilot::ControllerKind::Apid],
        ranges: DrawRanges {
            mass_inertia_levels: vec![0.0],
            motor_spread: 0.0,
            winds: vec![WindChoice::None],
            noise_levels: vec![0.0],
        },
        paper_perturbation: false,
        scenario: "paper-circle".into(),
        plant: PlantChoice::Mambo,
        params: args.params.clone(),
        duration_s: None,
        fail_rms_m: 1.0,
        stack: campaign::Stack::Harness,
    };
    let base_set = campaign::load(cfg, set.spec(cfg)?)
        .map_err(setup_error)?
        .experiment
        .controllers;
    let baseline = out.join(format!(
        "{}.params",
        Path::new(&args.params)
            .file_stem()
            .map_or("baseline".into(), |s| s.to_string_lossy())
    ));
    tune::write_params_file(cfg, &baseline, &base_set)?;
    let home = autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml"))?.home;
    let mut seeds = Vec::new();
    for seed in 1..=args.seeds {
        let fly = |params: &Path, name: &str| {
            judge::fly_orbit(
                cfg,
                params,
                seed,
                &out.join(name).join(format!("seed-{seed}")),
                &home,
            )
        };
        let c = fly(&candidate, "candidate")?;
        let b = fly(&baseline, "baseline")?;
        eprintln!(
            "seed {seed}: radius RMS {:.1} / {:.1} mm, IAE x+y+z {:.4} / {:.4} m s (candidate / baseline)",
            c.radius_error_rms_m.unwrap_or(f64::NAN) * 1e3,
            b.radius_error_rms_m.unwrap_or(f64::NAN) * 1e3,
            c.iae_pos_m_s,
            b.iae_pos_m_s
        );
        seeds.push(JudgedSeed {
            seed,
            candidate: c,
            baseline: b,
        });
    }
    let j = judge::judge(file, &baseline, seeds);
    let p = out.join("judge.json");
    campaign::write_json(&p, &j).with_context(|| format!("cannot write {}", p.display()))?;
    print!("{}", judge::format_judgement(&j));
    println!("wrote {}", p.display());
    Ok(())
}
