//! `sitl`: the front door of the Mambo SITL.
//!
//! - `sitl paper`: reproduce the paper's §4.1/4.2 circle experiment (table, CSV, figures, JSON).
//! - `sitl run`: fly any scenario file with one or all laws and print its indices.
//! - `sitl up`: start the simulator and the autopilot (two processes, lockstep) until Ctrl-C;
//!   `--vehicles N` starts N such pairs (`sitl::multi`).
//! - `sitl fly hover`: start both, and over MAVLink take off to 1 m, hold, land; print the
//!   altitude error, the estimator error and the real-time factor.
//! - `sitl bench`: one table (or JSON) of the control, physics and world steps, the in-process
//!   and lockstep real-time factors, a mission upload, peak memory, pacing and RotorPy.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use autopilot::ControllerKind;
use clap::{Parser, Subcommand, ValueEnum};
use simulator::environment::perturbation::NoiseSpread;
use sitl::fly::{self, HoverPlan};
use sitl::launcher::{self, SitlOptions, Speed};
use sitl::paper::{Experiment, PlantChoice, format_table, json_report};
use sitl::paths::config_dir;
use sitl::report::{csv, plots};
use sitl::scenarios::{InitialStateSpec, Scenario};
use sitl::trace::RunTrace;
use sitl::{bench, harness};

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

impl PlantArg {
    /// "paper" or "mambo", as campaign files record it.
    fn name(self) -> &'static str {
        match self {
            PlantArg::Paper => "paper",
            PlantArg::Mambo => "mambo",
        }
    }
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
    /// Start the simulator and the autopilot (PX4 simulator API, lockstep) until Ctrl-C.
    Up(UpArgs),
    /// Start both processes and fly a flight over MAVLink.
    Fly(FlyArgs),
    /// Benchmarks: control/physics/world steps, in-process and lockstep flights, mission
    /// upload, peak memory, pacing, and RotorPy on the same scenario (one table or JSON).
    Bench(BenchArgs),
    /// A robustness campaign: N in-process flights in parallel over drawn mass/inertia errors,
    /// motor gains, winds and estimate errors; ISE/IAE distributions per law, plots, JSON.
    Campaign(CampaignArgs),
    /// Tune the APID learning rates and sliding constants (Nelder-Mead) against a campaign
    /// cost; write the best set as an autopilot parameter file.
    Tune(TuneArgs),
}

/// Flags shared by the two-process commands.
#[derive(clap::Args, Debug, Clone)]
struct PairArgs {
    /// Instance number (TCP 4560+i, UDP 18570+i); default: 0 for `up`, a free one otherwise.
    #[arg(long)]
    instance: Option<u16>,
    /// Simulator pacing: 1 = real time, N = N times faster, max = as fast as possible
    /// (default: 1 for `up`, 20 for `fly hover`, max for the other flights).
    #[arg(long)]
    speed: Option<String>,
    /// Seed of every random draw of the simulator.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Control law: apid, sta or tanh (default: the autopilot config's).
    #[arg(long)]
    controller: Option<ControllerKind>,
}

impl PairArgs {
    fn options(
        &self,
        cfg: &Path,
        default_instance: Option<u16>,
        default_speed: &str,
    ) -> Result<SitlOptions> {
        let mut o = SitlOptions::new(&std::path::absolute(cfg).unwrap_or(cfg.to_path_buf()));
        o.instance = match (self.instance, default_instance) {
            (Some(i), _) | (None, Some(i)) => i,
            (None, None) => launcher::free_instance()?,
        };
        o.speed = parse_speed(self.speed.as_deref().unwrap_or(default_speed))?;
        o.seed = self.seed;
        o.controller = self.controller.map(|c| c.name().to_string());
        Ok(o)
    }
}

fn parse_speed(s: &str) -> Result<Speed> {
    if s == "max" {
        return Ok(Speed::Max);
    }
    match s.parse::<f64>() {
        Ok(f) if f.is_finite() && f > 0.0 => Ok(Speed::Factor(f)),
        _ => bail!(UsageError(format!(
            "--speed `{s}`: expected a positive number or `max`"
        ))),
    }
}

#[derive(clap::Args, Debug)]
struct UpArgs {
    #[command(flatten)]
    pair: PairArgs,
    /// Where the autopilot's GCS link sends unprompted (default 127.0.0.1:14550).
    #[arg(long)]
    gcs_remote: Option<std::net::SocketAddr>,
    /// Autopilot parameter file (loaded if present, saved on every change).
    #[arg(long)]
    params: Option<PathBuf>,
    /// MAVLink 2 signing key file for the autopilot's links (64 hex digits, 32 raw bytes or a
    /// one-line passphrase, SHA-256 like MAVProxy's `signing setup`): only signed frames are
    /// served, and everything the autopilot sends is signed.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Stop both after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Start this many simulator/autopilot pairs: vehicle j is instance --instance + j
    /// (system id 1+i, PX4's ports) with seed --seed + j, and `--params F` becomes
    /// F's `<stem>-<instance>.<ext>` for each when N > 1.
    #[arg(long, default_value_t = 1, value_name = "N")]
    vehicles: u16,
}

#[derive(clap::Args, Debug)]
struct FlyArgs {
    /// The flight: `hover` (take off, hold, land).
    #[arg(value_enum)]
    flight: FlightArg,
    #[command(flatten)]
    pair: PairArgs,
    /// Take-off altitude, m.
    #[arg(long, default_value_t = 1.0)]
    altitude: f64,
    /// Hold time at altitude, simulated s.
    #[arg(long, default_value_t = 10.0)]
    hold: f64,
    /// Folder for the autopilot and simulator logs (and the figures).
    #[arg(long, default_value = "out/fly")]
    out: PathBuf,
    /// Print the report of an orbit or square flight as one JSON object.
    #[arg(long)]
    json: bool,
    /// Autopilot parameter file to fly with (e.g. the one `sitl tune` writes); a copy is
    /// loaded, so the file itself is never rewritten.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
}

impl FlyArgs {
    /// The pair's options, with a copy of `--params` in the output folder.
    fn options(&self, cfg: &Path, default_speed: &str) -> Result<SitlOptions> {
        let mut o = self.pair.options(cfg, None, default_speed)?;
        if let Some(p) = &self.params {
            if !p.is_file() {
                bail!(UsageError(format!(
                    "--params {}: no such file",
                    p.display()
                )));
            }
            std::fs::create_dir_all(&self.out)
                .with_context(|| format!("cannot create {}", self.out.display()))?;
            let copy = std::path::absolute(self.out.join("params-used.params"))
                .unwrap_or(self.out.join("params-used.params"));
            std::fs::copy(p, &copy)
                .with_context(|| format!("cannot copy {} to {}", p.display(), copy.display()))?;
            o.autopilot_args.push("--params".into());
            o.autopilot_args.push(copy.display().to_string());
        }
        Ok(o)
    }
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum FlightArg {
    /// Take off to the altitude, hold, land, disarm.
    Hover,
    /// The paper's orbit mission (radius 0.5 m clockwise at 1 m), uploaded over MAVLink.
    Orbit,
    /// The paper's waypoint square (1.5 m × 1.5 m at 1 m), uploaded over MAVLink.
    Square,
}

#[derive(clap::Args, Debug)]
struct BenchArgs {
    /// Simulated length of the timed flight at --speed max, s.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Simulated length of the paced flight at --speed 1, s (0 skips it).
    #[arg(long, default_value_t = 10.0)]
    pace_duration: f64,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder for the runs' files.
    #[arg(long, default_value = "out/bench")]
    out: PathBuf,
    /// Also write both CSV logs (autopilot.csv, simulator.csv in each run's folder), to
    /// measure what logging costs.
    #[arg(long)]
    logs: bool,
    /// Print one JSON object on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Items of the timed mission upload (0 skips it).
    #[arg(long, default_value_t = 500)]
    upload_items: u16,
    /// Skip the two-process flight at --speed max.
    #[arg(long)]
    no_lockstep: bool,
    /// Skip the RotorPy peer run.
    #[arg(long)]
    no_rotorpy: bool,
    /// Python for the RotorPy script (default: the project's .venv/bin/python).
    #[arg(long)]
    python: Option<PathBuf>,
    /// The RotorPy hover-and-circle script (default: gcs-scripts/peers/rotorpy_hover_circle.py).
    #[arg(long)]
    rotorpy_script: Option<PathBuf>,
}

fn up(cfg: &Path, args: &UpArgs) -> Result<()> {
    let mut o = args.pair.options(cfg, Some(0), "1")?;
    o.show_output = true;
    o.gcs_remote = args.gcs_remote;
    // Checked before anything starts: one instance, seed and parameter file per vehicle.
    let params = args
        .params
        .as_ref()
        .map(|p| std::path::absolute(p).unwrap_or(p.clone()));
    let vehicles = sitl::multi::plan(o.instance, args.vehicles, o.seed, params.as_deref())
        .map_err(|e| UsageError(e.to_string()))?;
    if let Some(k) = &args.signing_key {
        // Refuse a bad key file here, before anything starts (the autopilot checks it again
        // and warns if other users can read it).
        autopilot::link::gcs::signing::load_key_file(k).map_err(|e| UsageError(e.to_string()))?;
        o.autopilot_args.push("--signing-key".into());
        o.autopilot_args.push(
            std::path::absolute(k)
                .unwrap_or(k.clone())
                .display()
                .to_string(),
        );
    }
    if let Some(d) = args.duration {
        o.autopilot_args.push("--duration".into());
        o.autopilot_args.push(d.to_string());
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    #[cfg(unix)]
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, stop.clone()).context("installing the Ctrl-C handler")?;
    }
    let gcs_remote = o
        .gcs_remote
        .map_or("127.0.0.1:14550".to_string(), |a| a.to_string());
    for v in &vehicles {
        eprintln!("sitl up: {}", sitl::multi::describe(v, &gcs_remote));
    }
    eprintln!(
        "sitl up: {} vehicle{}{}; Ctrl-C stops all",
        vehicles.len(),
        if vehicles.len() == 1 { "" } else { "s" },
        if args.signing_key.is_some() {
            ", MAVLink 2 signing on"
        } else {
            ""
        },
    );
    let mut fleet = sitl::multi::Fleet::start(&o, &vehicles)?;
    loop {
        if let Some(ended) = fleet.poll()? {
            let v = &ended.vehicle;
            eprintln!(
                "sitl up: vehicle {} (system {}) ended: autopilot {}, simulator {}; stopping all",
                v.index,
                v.system_id,
                status_text(ended.autopilot),
                status_text(ended.simulator)
            );
            report_stopped(&fleet.stop()?);
            if ended.is_normal() {
                return Ok(());
            }
            bail!(
                "vehicle {} (system {}, instance {}) stopped by itself",
                v.index,
                v.system_id,
                v.instance
            );
        }
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            eprintln!("sitl up: stopping all");
            report_stopped(&fleet.stop()?);
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

fn status_text(s: Option<std::process::ExitStatus>) -> String {
    s.map_or("still running".into(), |s| s.to_string())
}

fn report_stopped(exits: &[sitl::multi::PairExit]) {
    for e in exits {
        eprintln!(
            "sitl up: vehicle {} (system {}) stopped: autopilot {}, simulator {}",
            e.vehicle.index,
            e.vehicle.system_id,
            status_text(e.autopilot),
            status_text(e.simulator)
        );
    }
}

fn fly_scenario(cfg: &Path, args: &FlyArgs, s: sitl::scenario::Scenario) -> Result<()> {
    let o = args.options(cfg, "max")?;
    let stack = autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml"))?;
    let out = args.out.join(s.name());
    let r = sitl::fly_mission::fly_mission(s, o, &stack.home, &out, 300.0)?;
    if args.json {
        let v = serde_json::json!({
            "scenario": r.scenario,
            "iae": r.iae,
            "paper_table5": r.paper_table5,
            "mission_finished": r.mission_finished,
            "landed": r.landed,
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "{}: mission uploaded over MAVLink and flown in {:.1} s (simulated, {:.0}x real time)",
        r.scenario, r.flight_s, r.real_time_factor
    );
    println!(
        "  mission finished: {}, landed and disarmed: {}",
        r.mission_finished, r.landed
    );
    if let Some(rms) = r.radius_error_rms_m {
        println!(
            "  orbit radius error once on the circle: RMS {:.1} mm",
            rms * 1e3
        );
    }
    if let Some(c) = &r.corner_distances_m {
        let txt: Vec<String> = c.iter().map(|d| format!("{:.0} mm", d * 1e3)).collect();
        println!("  closest approach to the corners: {}", txt.join(", "));
    }
    println!("  IAE        x        y        z      roll     pitch      yaw");
    let row = |name: &str, i: &sitl::fly_mission::Iae| {
        println!(
            "  {name:<7}{:>8.4} {:>8.4} {:>8.4} {:>9.5} {:>9.5} {:>9.5}",
            i.x, i.y, i.z, i.roll, i.pitch, i.yaw
        )
    };
    row("ours", &r.iae);
    row("Table 5", &r.paper_table5);
    for f in &r.figures {
        println!("  wrote {}", f.display());
    }
    Ok(())
}

fn fly(cfg: &Path, args: &FlyArgs) -> Result<()> {
    let scenario = match args.flight {
        FlightArg::Hover => None,
        FlightArg::Orbit => Some(sitl::scenario::Scenario::Orbit),
        FlightArg::Square => Some(sitl::scenario::Scenario::Square),
    };
    if let Some(s) = scenario {
        return fly_scenario(cfg, args, s);
    }
    if !(args.altitude.is_finite() && args.altitude > 0.0 && args.altitude <= 10.0) {
        bail!(UsageError(format!(
            "--altitude {}: must be within (0, 10] m",
            args.altitude
        )));
    }
    if !(args.hold.is_finite() && args.hold >= 0.0) {
        bail!(UsageError(format!("--hold {}: must be >= 0 s", args.hold)));
    }
    // 20x real time by default: the hover is timed by the ground station, which sees simulated
    // time only at the telemetry's wall-clock rates (at --speed max, every few seconds).
    let o = args.options(cfg, "20")?;
    let plan = HoverPlan {
        altitude_m: args.altitude,
        hold_s: args.hold,
        out_dir: args.out.clone(),
        wall_cap_s: 120.0,
    };
    let r = fly::hover(o, &plan)?;
    let f = r.figures;
    println!(
        "hover at {:.2} m, hold {:.1} s (simulated)",
        args.altitude, args.hold
    );
    println!(
        "  as the ground station saw it: take-off at {:.2} s, altitude reached at {:.2} s, land at {:.2} s, disarmed at {:.2} s",
        r.times.takeoff_at_s, r.times.reached_at_s, r.times.land_at_s, r.times.disarmed_at_s
    );
    println!("  landing to disarm (flight log): {:.2} s", f.landing_s);
    println!(
        "  altitude error during the hold ({:.2}-{:.2} s): max {:.1} mm, RMS {:.1} mm",
        f.hold_window_s.0,
        f.hold_window_s.1,
        f.hold_max_alt_error_m * 1e3,
        f.hold_rms_alt_error_m * 1e3
    );
    println!(
        "  estimator position error while armed: RMS {:.1} mm, max {:.1} mm",
        f.estimator_rms_m * 1e3,
        f.estimator_max_m * 1e3
    );
    println!("  real-time factor: {:.0}x", r.times.real_time_factor);
    println!("  logs: {}", args.out.display());
    Ok(())
}

fn bench_cmd(cfg: &Path, args: &BenchArgs) -> Result<()> {
    use sitl::bench_report::{BenchReport, Outcome, run_rotorpy};
    if !(args.duration.is_finite() && args.duration >= 20.0) {
        bail!(UsageError("--duration must be at least 20 s".into()));
    }
    if !(args.pace_duration.is_finite() && args.pace_duration >= 0.0) {
        bail!(UsageError("--pace-duration must be >= 0 s".into()));
    }
    if args.upload_items > 1000 {
        bail!(UsageError(
            "--upload-items: the autopilot stores at most 1000 mission items".into()
        ));
    }
    let cfg = std::path::absolute(cfg).unwrap_or(cfg.to_path_buf());
    let root = cfg.parent().unwrap_or(Path::new(".")).to_path_buf();
    let world = simulator::world::WorldConfig::load(&cfg.join("world/mambo.toml"), args.seed)?;
    let stack = autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml"))?;
    let progress = |what: &str| eprintln!("sitl bench: {what}");

    progress("micro-benchmarks");
    let reps = sitl::bench_micro::Repeats::default();
    let control_us = [
        ControllerKind::Apid,
        ControllerKind::Sta,
        ControllerKind::Tanh,
    ]
    .into_iter()
    .map(|k| {
        (
            k.name().to_string(),
            sitl::bench_micro::control_step_us(&stack, k, reps),
        )
    })
    .collect();
    let physics_step_us = sitl::bench_micro::physics_step_us(&world, reps);
    let world_step_us = sitl::bench_micro::world_step_us(&world, reps)?;

    progress("in-process hover-and-circle");
    let inprocess = match sitl::hover_circle::timed(world.clone(), stack.clone(), args.duration) {
        Ok(r) => Outcome::Done(r),
        Err(e) => Outcome::Failed(e.to_string()),
    };
    let timed = |dir: &str, speed: Speed, duration_s: f64, unix: bool| match bench::timed_run(
        &cfg,
        &args.out.join(dir),
        speed,
        duration_s,
        args.seed,
        args.logs,
        unix,
    ) {
        Ok(r) => Outcome::Done(r),
        Err(e) => Outcome::Failed(e.to_string()),
    };
    let lockstep = if args.no_lockstep {
        Outcome::Skipped("--no-lockstep".into())
    } else {
        progress("two-process flight at --speed max");
        timed("max", Speed::Max, args.duration, false)
    };
    let lockstep_unix = if args.no_lockstep {
        Outcome::Skipped("--no-lockstep".into())
    } else if !cfg!(unix) {
        Outcome::Skipped("Unix-domain sockets need a Unix system".into())
    } else {
        progress("two-process flight at --speed max over a Unix socket");
        timed("max-unix", Speed::Max, args.duration, true)
    };
    let upload = if args.upload_items == 0 {
        Outcome::Skipped("--upload-items 0".into())
    } else {
        progress("mission upload");
        match bench::mission_upload(
            &cfg,
            &args.out.join("upload"),
            usize::from(args.upload_items),
            args.seed,
        ) {
            Ok(r) => Outcome::Done(r),
            Err(e) => Outcome::Failed(e.to_string()),
        }
    };
    let pacing = if args.pace_duration > 0.0 {
        progress("paced flight at --speed 1");
        timed("paced", Speed::Factor(1.0), args.pace_duration, false)
    } else {
        Outcome::Skipped("--pace-duration 0".into())
    };
    let rotorpy = if args.no_rotorpy {
        Outcome::Skipped("--no-rotorpy".into())
    } else {
        progress("RotorPy");
        let python = args
            .python
            .clone()
            .unwrap_or_else(|| root.join(".venv/bin/python"));
        let script = args
            .rotorpy_script
            .clone()
            .unwrap_or_else(|| root.join("gcs-scripts/peers/rotorpy_hover_circle.py"));
        run_rotorpy(
            &python,
            &script,
            args.duration,
            std::time::Duration::from_secs(1800),
        )
    };
    let report = BenchReport {
        control_us,
        physics_step_us,
        physics_substeps: world.physics_substeps,
        world_step_us,
        inprocess,
        lockstep,
        lockstep_unix,
        upload,
        pacing,
        rotorpy,
    };
    if args.json {
        println!("{}", report.to_json());
    } else {
        print!("{}", report.table());
    }
    if report.any_failed() {
        bail!("at least one benchmark failed (see the table)");
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
struct CampaignArgs {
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
    winds: Vec<sitl::campaign::draw::WindChoice>,
    /// Estimate-error levels drawn from (0 = the truth, 1 = about the SITL EKF's hover error).
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    noise_levels: Vec<f64>,
    /// Add the scenario's Section 4.2 perturbation (pulses, attitude noise) to every flight.
    #[arg(long)]
    paper_perturbation: bool,
    /// Scenario file, or a name under <config>/scenarios/.
    #[arg(long, default_value = "paper-circle")]
    scenario: String,
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "mambo")]
    plant: PlantArg,
    /// Parameter set: a name under <config>/controllers/ or a path.
    #[arg(long, default_value = "table4")]
    params: String,
    /// Simulated length of each flight, s (default: the scenario's).
    #[arg(long)]
    duration: Option<f64>,
    /// A flight that did not diverge failed when its RMS position error after the scenario's
    /// transient window exceeds this, m.
    #[arg(long, default_value_t = 0.25)]
    fail_rms: f64,
    /// Fly only shard k of n (the flights with index % n == k - 1); merge with --merge.
    #[arg(long)]
    shard: Option<sitl::campaign::Shard>,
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

#[derive(clap::Args, Debug)]
struct TuneArgs {
    /// The starting parameter set: a name under <config>/controllers/ or a path.
    #[arg(long, default_value = "table4")]
    params: String,
    /// Scenario file, or a name under <config>/scenarios/.
    #[arg(long, default_value = "paper-circle")]
    scenario: String,
    /// Which plant is the truth.
    #[arg(long, value_enum, default_value = "mambo")]
    plant: PlantArg,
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
    winds: Vec<sitl::campaign::draw::WindChoice>,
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

fn tune_cmd(cfg: &Path, args: &TuneArgs) -> Result<()> {
    use sitl::campaign::{CampaignSpec, draw::DrawRanges};
    use sitl::tune;
    let scenario =
        sitl::scenarios::Scenario::load(&resolve(&cfg.join("scenarios"), &args.scenario))?;
    let spec = |seed: u64, flights: usize| CampaignSpec {
        seed,
        flights,
        controllers: vec![ControllerKind::Apid],
        ranges: DrawRanges {
            mass_inertia_levels: args.levels.clone(),
            motor_spread: args.motor_spread,
            winds: args.winds.clone(),
            noise_levels: args.noise_levels.clone(),
        },
        paper_perturbation: !args.no_paper_perturbation,
        scenario: args.scenario.clone(),
        plant: args.plant.name().into(),
        params: args.params.clone(),
        duration_s: args.duration.unwrap_or(scenario.duration_s),
        fail_rms_m: 0.25,
    };
    let train = load_campaign(cfg, spec(args.train_seed, args.train_flights))?;
    let held_out = load_campaign(cfg, spec(args.held_out_seed, args.held_out_flights))?;
    if args.iterations == 0 {
        bail!(UsageError("--iterations must be at least 1".into()));
    }
    let base = train.experiment.controllers;
    let t = std::time::Instant::now();
    let r = tune::tune(&train, &base, args.iterations)?;
    let wall = t.elapsed().as_secs_f64();
    let held_start = tune::cost(&held_out, &base);
    let held_best = tune::cost(&held_out, &r.best);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    // The autopilot's parameter file: its default configuration with the APID law and the
    // tuned set, read back to check that the autopilot accepts every value.
    let mut stack =
        autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot").join("mambo.toml"))?;
    stack.controller = ControllerKind::Apid;
    stack.controller_config = r.best;
    let params_file = args.out.join("apid-tuned.params");
    autopilot::params::file::save(&params_file, &stack)?;
    let mut check =
        autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot").join("mambo.toml"))?;
    autopilot::params::file::load(&params_file, &mut check)?;
    if autopilot::params::file::render(&check) != autopilot::params::file::render(&stack) {
        bail!(
            "{} does not read back as the tuned set",
            params_file.display()
        );
    }
    let toml_file = args.out.join("apid-tuned.toml");
    let text = toml::to_string(&r.best).context("cannot write the parameter set as TOML")?;
    std::fs::write(
        &toml_file,
        format!(
            "# APID set tuned by `sitl tune` from {} (Nelder-Mead, {} iterations).\n{text}",
            args.params, r.iterations
        ),
    )
    .with_context(|| format!("cannot write {}", toml_file.display()))?;
    let report = serde_json::json!({
        "start": args.params,
        "coordinates": tune::COORDINATES,
        "theta_log2": r.theta,
        "multipliers": r.theta.iter().map(|t| 2f64.powf(*t)).collect::<Vec<_>>(),
        "train": {"seed": args.train_seed, "flights": args.train_flights,
                  "start_cost": r.start_cost, "best_cost": r.best_cost},
        "held_out": {"seed": args.held_out_seed, "flights": args.held_out_flights,
                     "start_cost": held_start, "best_cost": held_best},
        "iterations": r.iterations,
        "evaluations": r.evaluations,
        "wall_s": wall,
    });
    let json_file = args.out.join("tune.json");
    sitl::campaign::write_json(&json_file, &report)
        .with_context(|| format!("cannot write {}", json_file.display()))?;
    println!(
        "tuned APID from {} in {} iterations ({} cost evaluations, {wall:.1} s wall)",
        args.params, r.iterations, r.evaluations
    );
    println!(
        "  cost = mean ISE x+y+z of the paper circle per flight (m^2 s; diverged = {})",
        tune::DIVERGED_COST
    );
    println!(
        "  training campaign (seed {}, {} flights): {:.4} -> {:.4} ({:+.1} %)",
        args.train_seed,
        args.train_flights,
        r.start_cost,
        r.best_cost,
        (r.best_cost / r.start_cost - 1.0) * 100.0
    );
    println!(
        "  held-out campaign (seed {}, {} flights): {:.4} -> {:.4} ({:+.1} %)",
        args.held_out_seed,
        args.held_out_flights,
        held_start,
        held_best,
        (held_best / held_start - 1.0) * 100.0
    );
    let mults: Vec<String> = tune::COORDINATES
        .iter()
        .zip(&r.theta)
        .map(|(n, t)| format!("{n} x{:.3}", 2f64.powf(*t)))
        .collect();
    println!("  multipliers: {}", mults.join(", "));
    for f in [&params_file, &toml_file, &json_file] {
        println!("  wrote {}", f.display());
    }
    Ok(())
}

/// The campaign `spec` flies, with its scenario, plant and parameter set from `cfg`.
fn load_campaign(
    cfg: &Path,
    spec: sitl::campaign::CampaignSpec,
) -> Result<sitl::campaign::Campaign> {
    let plant = match spec.plant.as_str() {
        "paper" => PlantChoice::Paper,
        "mambo" => PlantChoice::Mambo,
        other => bail!(UsageError(format!("unknown plant `{other}`"))),
    };
    let exp = Experiment::load(
        cfg,
        plant,
        &resolve(&cfg.join("scenarios"), &spec.scenario),
        &resolve(&cfg.join("controllers"), &spec.params),
    )?;
    let world: simulator::world::WorldFile =
        config_loader::load_toml(&cfg.join("world").join("mambo.toml"))?;
    sitl::campaign::Campaign::new(spec, exp, world.wind)
        .map_err(|e| UsageError(e.to_string()).into())
}

fn campaign_cmd(cfg: &Path, args: &CampaignArgs) -> Result<()> {
    use sitl::campaign::{self, CampaignSpec, FlightsFile, Shard, draw::DrawRanges};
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
        None => {
            let scenario_path = resolve(&cfg.join("scenarios"), &args.scenario);
            let scenario = sitl::scenarios::Scenario::load(&scenario_path)?;
            CampaignSpec {
                seed: args.seed,
                flights: args.flights,
                controllers: args.controllers.clone(),
                ranges: DrawRanges {
                    mass_inertia_levels: args.levels.clone(),
                    motor_spread: args.motor_spread,
                    winds: args.winds.clone(),
                    noise_levels: args.noise_levels.clone(),
                },
                paper_perturbation: args.paper_perturbation,
                // As given (a name under <config>, or a path), so shards flown on other
                // machines compare equal.
                scenario: args.scenario.clone(),
                plant: args.plant.name().into(),
                params: args.params.clone(),
                duration_s: args.duration.unwrap_or(scenario.duration_s),
                fail_rms_m: args.fail_rms,
            }
        }
    };
    let c = load_campaign(cfg, spec)?;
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
    if !args.no_plots {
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
    let preamble = cli_main::Preamble {
        error_prefix: "error: ",
        ansi_only_on_terminal: false,
    };
    preamble.run(
        |cli: Cli| {
            let cfg = config_dir(cli.config_dir.as_deref());
            match &cli.command {
                Command::Paper(args) => paper(&cfg, args)?,
                Command::Run(args) => run_cmd(&cfg, args)?,
                Command::Up(args) => up(&cfg, args)?,
                Command::Fly(args) => fly(&cfg, args)?,
                Command::Bench(args) => bench_cmd(&cfg, args)?,
                Command::Campaign(args) => campaign_cmd(&cfg, args)?,
                Command::Tune(args) => tune_cmd(&cfg, args)?,
            }
            Ok(ExitCode::SUCCESS)
        },
        |e| {
            // A bad configuration file or value is a usage error (2); anything else is 1.
            let usage = e.downcast_ref::<config_loader::ConfigError>().is_some()
                || e.downcast_ref::<UsageError>().is_some()
                || e.downcast_ref::<autopilot::flight::control::UnknownController>()
                    .is_some();
            if usage { 2 } else { 1 }
        },
    )
}
