//! `sitl up`: start the simulator and the autopilot (one pair, or N with `--vehicles`) until
//! Ctrl-C.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use super::UsageError;
use super::args::PairArgs;

#[derive(clap::Args, Debug)]
pub struct UpArgs {
    #[command(flatten)]
    pair: PairArgs,
    /// Where the autopilot's GCS link sends unprompted (default 127.0.0.1:14550).
    #[arg(long)]
    gcs_remote: Option<std::net::SocketAddr>,
    /// Autopilot parameter file (loaded if present, saved on every change).
    #[arg(long)]
    params: Option<PathBuf>,
    /// Start with the default parameters if a --params file is refused (empty, cut short,
    /// corrupt): it is kept aside as FILE.bad-<n> (`autopilot run --params-reset`).
    #[arg(long, requires = "params")]
    params_reset: bool,
    /// MAVLink 2 signing key file for the autopilot's links (64 hex digits, 32 raw bytes or a
    /// one-line passphrase, SHA-256 like MAVProxy's `signing setup`): only signed frames are
    /// served, and everything the autopilot sends is signed. The newest signing timestamp is
    /// kept beside it (FILE.timestamp, FILE-I.timestamp for instance I > 0) so that frames
    /// taken before a restart are refused after it.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Stop both after this many simulated seconds.
    #[arg(long)]
    duration: Option<f64>,
    /// Start this many simulator/autopilot pairs (up to 254 from instance 0): vehicle j is
    /// instance --instance + j (system id 1+i, PX4's ports below instance 40, API link
    /// 16500+i -> 15500+i from 40; docs/sitl.md) with seed --seed + j, and `--params F` becomes
    /// F's `<stem>-<instance>.<ext>` for each when N > 1.
    #[arg(long, default_value_t = 1, value_name = "N")]
    vehicles: u16,
    /// Write the simulator's truth (position, velocity, attitude, rates, motors at every
    /// step) to this CSV file; one vehicle only.
    #[arg(long, value_name = "FILE")]
    sim_log: Option<PathBuf>,
    /// The autopilot's flight-log folder (ULog; default out/log, out/log-<i> for instance
    /// i > 0); with --vehicles N, one subfolder per instance.
    #[arg(long, value_name = "DIR")]
    log_dir: Option<PathBuf>,
    /// The folder ground stations read and write over MAVLink FTP as /data (default
    /// out/data); with --vehicles N, one subfolder per instance.
    #[arg(long, value_name = "DIR")]
    data_dir: Option<PathBuf>,
}

/// Start the pairs and wait for Ctrl-C or for one to stop.
pub fn run(cfg: &Path, args: &UpArgs) -> Result<()> {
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
    let remote = o
        .gcs_remote
        .unwrap_or_else(|| std::net::SocketAddr::from(([127, 0, 0, 1], 14550)));
    sitl::multi::check_ports(&vehicles, remote).map_err(|e| UsageError(e.to_string()))?;
    if args.params_reset {
        o.autopilot_args.push("--params-reset".into());
    }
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
    if let Some(l) = &args.sim_log {
        if args.vehicles != 1 {
            bail!(UsageError(
                "--sim-log takes one vehicle (without --vehicles)".into()
            ));
        }
        o.sim_log = Some(std::path::absolute(l).unwrap_or(l.clone()));
    }
    let absolute = |d: &Option<PathBuf>| {
        d.as_ref()
            .map(|d| std::path::absolute(d).unwrap_or(d.clone()))
    };
    o.log_dir = absolute(&args.log_dir);
    o.data_dir = absolute(&args.data_dir);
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

/// An exit status, or "still running".
fn status_text(s: Option<std::process::ExitStatus>) -> String {
    s.map_or("still running".into(), |s| s.to_string())
}

/// One line per stopped pair.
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
