//! `sitl campaign`: a robustness campaign of in-process flights in parallel, one shard of
//! it, or the merge of its shards; the summary as a table or JSON, and its figures.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use autopilot::ControllerKind;
use sitl::campaign::draw::{DrawRanges, WindChoice};
use sitl::campaign::{self, CampaignRequest, FlightsFile, Shard};
use sitl::paper::PlantChoice;

use super::{UsageError, setup_error};

#[derive(clap::Args, Debug)]
pub struct CampaignArgs {
    /// Number of flights (flight i is flown by the i-th law of --controllers, cyclically, on
    /// draw i / (number of laws)).
    #[arg(long, default_value_t = 1000)]
    flights: usize,
    /// Campaign seed: every draw and every flight's random streams derive from it.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The laws, comma-separated.
    #[arg(long, default_value = "apid,sta,tanh", value_delimiter = ',')]
    controllers: Vec<ControllerKind>,
    /// Mass and inertia error levels as fractions (0.5 = ±50 %), cycled over the draws.
    #[arg(long, default_value = "0.5,1.0", value_delimiter = ',')]
    levels: Vec<f64>,
    /// Motor gain spread: each motor's gain is uniform in [1 - s, 1 + s] (0: off, so that
    /// the default campaign isolates the mass and inertia error).
    #[arg(long, default_value_t = 0.0)]
    motor_spread: f64,
    /// Winds drawn from: none, dryden, gust (comma-separated).
    #[arg(long, default_value = "none,dryden,gust", value_delimiter = ',')]
    winds: Vec<WindChoice>,
    /// Estimate-error levels drawn from (0 = the truth, 1 = about the SITL EKF's hover error;
    /// default 0,1,2). Harness only: under --stack full the EKF estimates from the world
    /// file's sensors, and only 1 is accepted (the default there).
    #[arg(long, value_delimiter = ',')]
    noise_levels: Option<Vec<f64>>,
    /// Add the scenario's Section 4.2 perturbation (pulses, attitude noise) to every flight.
    #[arg(long)]
    paper_perturbation: bool,
    /// Scenario file, or a name under <config>/scenarios/ (default paper-circle; harness
    /// only: the full stack flies the orbit mission).
    #[arg(long)]
    scenario: Option<String>,
    /// What flies: `harness` (the controllers on the true state, the scenario's reference)
    /// or `full` (the autopilot's flight stack, EKF on simulated sensors, commander and
    /// navigator, flying the orbit mission as `sitl fly orbit` does).
    #[arg(long, value_enum, default_value = "harness")]
    stack: campaign::Stack,
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "mambo")]
    plant: PlantChoice,
    /// Parameter set: a name under <config>/controllers/ or a path.
    #[arg(long, default_value = "table4")]
    params: String,
    /// Simulated length of each flight, s (default: the scenario's; full stack: at most
    /// 120 s, the mission ends at the disarm).
    #[arg(long)]
    duration: Option<f64>,
    /// A flight that did not diverge failed when its RMS position error after the scenario's
    /// transient window exceeds this, m.
    #[arg(long, default_value_t = 0.25)]
    fail_rms: f64,
    /// Fly only shard k of n (the flights with index % n == k - 1); merge with --merge.
    #[arg(long)]
    shard: Option<Shard>,
    /// Merge these shard files (flights-K-of-N.json) into the summary instead of flying.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    merge: Vec<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Output folder: flights JSON, summary.json, figures.
    #[arg(long, default_value = "out/campaign")]
    out: PathBuf,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Skip the figures.
    #[arg(long)]
    no_plots: bool,
}

impl CampaignArgs {
    /// What the flags ask the campaign to fly.
    fn request(&self) -> Result<CampaignRequest> {
        Ok(CampaignRequest {
            seed: self.seed,
            flights: self.flights,
            controllers: self.controllers.clone(),
            ranges: DrawRanges {
                mass_inertia_levels: self.levels.clone(),
                motor_spread: self.motor_spread,
                winds: self.winds.clone(),
                noise_levels: noise_levels(
                    self.stack,
                    self.noise_levels.as_deref(),
                    &[0.0, 1.0, 2.0],
                ),
            },
            paper_perturbation: self.paper_perturbation,
            // As given (a name under <config>, or a path), so that shards flown on other
            // machines compare equal.
            scenario: scenario(self.stack, self.scenario.as_deref(), "paper-circle")?,
            plant: self.plant,
            params: self.params.clone(),
            duration_s: self.duration,
            fail_rms_m: self.fail_rms,
            stack: self.stack,
        })
    }
}

/// The estimate-error levels: as given, or `harness_default` for the harness and level 1
/// (the world file's sensors) for the full stack.
pub(super) fn noise_levels(
    stack: campaign::Stack,
    given: Option<&[f64]>,
    harness_default: &[f64],
) -> Vec<f64> {
    match (given, stack) {
        (Some(v), _) => v.to_vec(),
        (None, campaign::Stack::Harness) => harness_default.to_vec(),
        (None, campaign::Stack::Full) => vec![1.0],
    }
}

/// The scenario: as given or `default` for the harness; the full stack flies the orbit
/// mission and refuses one.
pub(super) fn scenario(
    stack: campaign::Stack,
    given: Option<&str>,
    default: &str,
) -> Result<String> {
    match (given, stack) {
        (Some(s), campaign::Stack::Full) => bail!(UsageError(format!(
            "--scenario {s}: the full stack flies the orbit mission (leave --scenario out)"
        ))),
        (Some(s), campaign::Stack::Harness) => Ok(s.to_string()),
        (None, _) => Ok(default.to_string()),
    }
}

/// Fly the campaign (or one shard, or merge shards) and print and write its summary.
pub fn run(cfg: &Path, args: &CampaignArgs) -> Result<()> {
    let mut merged = None;
    if !args.merge.is_empty() {
        let mut files = Vec::new();
        for p in &args.merge {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            let f: FlightsFile = serde_json::from_str(&text).map_err(|e| {
                UsageError(format!("{}: not a campaign flights file: {e}", p.display()))
            })?;
            files.push(f);
        }
        merged = Some(campaign::merge(files).map_err(|e| UsageError(e.to_string()))?);
    }
    let spec = match &merged {
        // The merged files say what was flown (the figures fly its worst flights again).
        Some(m) => m.campaign.clone(),
        None => args.request()?.spec(cfg)?,
    };
    let c = campaign::load(cfg, spec).map_err(setup_error)?;
    if let Some(n) = args.threads {
        if n == 0 {
            bail!(UsageError("--threads must be at least 1".into()));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("starting the worker threads")?;
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let whole: FlightsFile = if let Some(m) = merged {
        m
    } else {
        let shard = args.shard.unwrap_or(Shard::ALL);
        let count = (0..c.spec.flights).filter(|&i| shard.holds(i)).count();
        let bar = indicatif::ProgressBar::new(count as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:40}] {pos}/{len} flights, {per_sec}, eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        bar.set_prefix("campaign");
        let t = std::time::Instant::now();
        let file = c.run(shard, || bar.inc(1));
        bar.finish_and_clear();
        let wall = t.elapsed().as_secs_f64();
        eprintln!(
            "campaign: {count} flights of {:.0} s in {wall:.1} s wall on {} threads: {:.1} flights/s, {:.0}x real time in all",
            c.spec.duration_s,
            rayon::current_num_threads(),
            count as f64 / wall,
            file.flights.iter().map(|f| f.t_end_s).sum::<f64>() / wall
        );
        if shard != Shard::ALL {
            let p = args
                .out
                .join(format!("flights-{}-of-{}.json", shard.k, shard.n));
            campaign::write_json(&p, &file)
                .with_context(|| format!("cannot write {}", p.display()))?;
            println!(
                "shard {}/{}: {} flights written to {}; merge all shards with --merge",
                shard.k,
                shard.n,
                file.flights.len(),
                p.display()
            );
            return Ok(());
        }
        file
    };
    let p = args.out.join("flights.json");
    campaign::write_json(&p, &whole).with_context(|| format!("cannot write {}", p.display()))?;
    let summary = campaign::summarise(&whole);
    let sp = args.out.join("summary.json");
    campaign::write_json(&sp, &summary)
        .with_context(|| format!("cannot write {}", sp.display()))?;
    let mut files = vec![p, sp];
    // The figures fly the worst flights again through the harness for their time series;
    // a full-stack campaign has none to draw.
    if !args.no_plots && c.spec.stack == campaign::Stack::Harness {
        files.extend(campaign::plots::write_figures(&args.out, &c, &summary)?);
    }
    let mut stdout = std::io::stdout().lock();
    if args.json {
        serde_json::to_writer(&mut stdout, &summary).context("cannot write JSON")?;
        writeln!(stdout)?;
    } else {
        write!(stdout, "{}", campaign::format_summary(&summary))?;
        for f in files {
            writeln!(stdout, "wrote {}", f.display())?;
        }
    }
    Ok(())
}
