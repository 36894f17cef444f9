//! `sitl fly`: start both processes and fly the hover, the orbit or the square over MAVLink.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::ValueEnum;
use sitl::fly::{self, HoverPlan};
use sitl::launcher::SitlOptions;
use sitl::missions::Mission;

use super::UsageError;
use super::args::PairArgs;

#[derive(clap::Args, Debug)]
pub struct FlyArgs {
    /// The flight: `hover` (take off, hold, land), `orbit` or `square` (the paper's §4.3
    /// missions, uploaded over MAVLink).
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
    /// Print the flight's report as one JSON object (with the ULog file it wrote).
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
    /// A scripted Offboard session over MAVLink: 5 m up, a 5 m position square, a 1 m/s
    /// velocity leg, ±8° attitude steps, back to Hold, land (default --speed 5).
    Offboard,
}

/// Fly the orbit or the square mission and print its report.
fn mission_flight(cfg: &Path, args: &FlyArgs, s: Mission) -> Result<()> {
    let o = args.options(cfg, "max")?;
    let stack = autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml"))?;
    let out = args.out.join(s.name());
    let before = fly::ulog_files(&fly::ulog_dir(&out));
    let r = sitl::fly_mission::fly_mission(s, o, &stack.home, &out, 300.0)?;
    let ulogs = new_ulogs(&out, &before);
    if args.json {
        let v = serde_json::json!({
            "scenario": r.scenario,
            "iae": r.iae,
            "paper_table5": r.paper_table5,
            "mission_finished": r.mission_finished,
            "landed": r.landed,
            "ulog": ulogs,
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
    for f in r.figures.iter().chain(&ulogs) {
        println!("  wrote {}", f.display());
    }
    Ok(())
}

/// The ULog files of the flight just flown into `out` (those not in `before`).
fn new_ulogs(out: &Path, before: &[PathBuf]) -> Vec<PathBuf> {
    fly::ulog_files(&fly::ulog_dir(out))
        .into_iter()
        .filter(|f| !before.contains(f))
        .collect()
}

/// Fly the Offboard session and print its report.
fn offboard_flight(cfg: &Path, args: &FlyArgs) -> Result<()> {
    // The setpoints are streamed on the ground station's clock: 5x real time keeps them at
    // 10 Hz of vehicle time.
    let o = args.options(cfg, "5")?;
    let stack = autopilot::flight::stack::StackConfig::load(&cfg.join("autopilot/mambo.toml"))?;
    let out = args.out.join("offboard");
    let before = fly::ulog_files(&fly::ulog_dir(&out));
    let r = sitl::fly_offboard::fly_offboard(
        o,
        stack.controller.name().to_string(),
        stack.nominal.hover_thrust(),
        &out,
        300.0,
    )?;
    let ulogs = new_ulogs(&out, &before);
    if args.json {
        let mut v = serde_json::to_value(&r)?;
        if let Some(m) = v.as_object_mut() {
            m.insert("ulog".into(), serde_json::json!(ulogs));
        }
        println!("{v}");
        return Ok(());
    }
    println!(
        "offboard: {} segments flown over MAVLink in {:.1} s (simulated, {:.0}x real time)",
        r.segments.len(),
        r.flight_s,
        r.real_time_factor
    );
    println!(
        "  Offboard refused before any setpoint: {}; landed and disarmed: {}",
        r.refused_without_stream, r.landed
    );
    for s in &r.segments {
        use sitl::fly_offboard::{Command as C, Tracking as T};
        let commanded = match s.segment.command {
            C::Position { ned_m } => format!("position NED {ned_m:?} m"),
            C::Velocity { ne_m_s, down_m } => {
                format!("velocity NE {ne_m_s:?} m/s at NED z {down_m} m")
            }
            C::Attitude { roll_pitch_deg } => format!("roll, pitch {roll_pitch_deg:?} deg"),
        };
        let error = match s.tracking {
            Some(T::Position { max_m, rms_m }) => {
                format!("last 3 s: max {max_m:.3} m, RMS {rms_m:.3} m")
            }
            Some(T::Velocity {
                mean_ne_m_s,
                max_error_m_s,
            }) => format!(
                "after 1 s: mean ({:.2}, {:.2}) m/s, max error {max_error_m_s:.2} m/s",
                mean_ne_m_s[0], mean_ne_m_s[1]
            ),
            Some(T::Attitude { max_deg }) => format!("after 0.5 s: max error {max_deg:.2} deg"),
            None => "not in the log".to_string(),
        };
        println!(
            "  {:>6.1} s  {:<14} {commanded:<42} {error}",
            s.start_s, s.segment.name
        );
    }
    for f in r.figures.iter().chain(&ulogs) {
        println!("  wrote {}", f.display());
    }
    Ok(())
}

/// Fly the hover, a mission or the Offboard session, and print its report.
pub fn run(cfg: &Path, args: &FlyArgs) -> Result<()> {
    let mission = match args.flight {
        FlightArg::Hover => None,
        FlightArg::Orbit => Some(Mission::Orbit),
        FlightArg::Square => Some(Mission::Square),
        FlightArg::Offboard => return offboard_flight(cfg, args),
    };
    if let Some(s) = mission {
        return mission_flight(cfg, args, s);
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
    let before = fly::ulog_files(&fly::ulog_dir(&args.out));
    let r = fly::hover(o, &plan)?;
    let ulogs = new_ulogs(&args.out, &before);
    let f = r.figures;
    if args.json {
        let v = serde_json::json!({
            "scenario": "hover",
            "altitude_m": args.altitude,
            "hold_s": args.hold,
            "hold_max_alt_error_m": f.hold_max_alt_error_m,
            "hold_rms_alt_error_m": f.hold_rms_alt_error_m,
            "estimator_rms_m": f.estimator_rms_m,
            "estimator_max_m": f.estimator_max_m,
            "landing_s": f.landing_s,
            "ulog": ulogs,
        });
        println!("{v}");
        return Ok(());
    }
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
    for u in &ulogs {
        println!("  flight log (ULog): {}", u.display());
    }
    Ok(())
}
