//! `sitl bench`: the control, physics and world steps, the in-process and lockstep flights,
//! a mission upload, pacing and RotorPy, as one table or JSON object.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use autopilot::ControllerKind;
use sitl::bench;
use sitl::launcher::Speed;

use super::UsageError;

#[derive(clap::Args, Debug)]
pub struct BenchArgs {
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
    /// Fly the in-process flight and the two two-process flights this many times, one after
    /// the other, for the median of their ratios (the other rows are the first round's).
    #[arg(long, default_value_t = 1)]
    rounds: u32,
    /// Vehicles of the swarm row: N pairs at --speed 1 (as `sitl up --vehicles N`), CPU per
    /// vehicle and how many held 1× (0 skips it).
    #[arg(long, default_value_t = 10)]
    swarm_vehicles: u16,
    /// Simulated (= wall) length of the swarm row, s.
    #[arg(long, default_value_t = 20.0)]
    swarm_duration: f64,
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

/// Run the benchmarks and print one table or JSON object.
pub fn run(cfg: &Path, args: &BenchArgs) -> Result<()> {
    use sitl::bench_report::{BenchReport, Outcome, Round, run_rotorpy};
    if !(args.duration.is_finite() && args.duration >= 20.0) {
        bail!(UsageError("--duration must be at least 20 s".into()));
    }
    if !(args.pace_duration.is_finite() && args.pace_duration >= 0.0) {
        bail!(UsageError("--pace-duration must be >= 0 s".into()));
    }
    if !(1..=50).contains(&args.rounds) {
        bail!(UsageError("--rounds must be 1 to 50".into()));
    }
    if !(args.swarm_duration.is_finite() && args.swarm_duration >= 5.0) {
        bail!(UsageError("--swarm-duration must be at least 5 s".into()));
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

    let load_before = sitl::bench_report::load_average();
    let inprocess_run =
        || match sitl::hover_circle::timed(world.clone(), stack.clone(), args.duration) {
            Ok(r) => Outcome::Done(r),
            Err(e) => Outcome::Failed(e.to_string()),
        };
    progress("in-process hover-and-circle");
    let inprocess = inprocess_run();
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
    let mut rounds = vec![Round::of(&inprocess, &lockstep, &lockstep_unix)];
    for k in 2..=args.rounds {
        progress(&format!(
            "round {k} of {}: the three timed flights",
            args.rounds
        ));
        let ip = inprocess_run();
        let (tcp, unix) = if args.no_lockstep {
            (
                Outcome::Skipped(String::new()),
                Outcome::Skipped(String::new()),
            )
        } else {
            let tcp = timed("max", Speed::Max, args.duration, false);
            let unix = if cfg!(unix) {
                timed("max-unix", Speed::Max, args.duration, true)
            } else {
                Outcome::Skipped(String::new())
            };
            (tcp, unix)
        };
        rounds.push(Round::of(&ip, &tcp, &unix));
    }
    let load_after = sitl::bench_report::load_average();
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
    let swarm = if args.swarm_vehicles == 0 {
        Outcome::Skipped("--swarm-vehicles 0".into())
    } else {
        progress(&format!(
            "{} vehicles at --speed 1 for {} s",
            args.swarm_vehicles, args.swarm_duration
        ));
        match sitl::bench_swarm::swarm_run(
            &cfg,
            &args.out.join("swarm"),
            args.swarm_vehicles,
            args.swarm_duration,
            args.seed,
        ) {
            Ok(r) => Outcome::Done(r),
            Err(e) => Outcome::Failed(e.to_string()),
        }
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
        rounds,
        load: [load_before, load_after],
        swarm,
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
