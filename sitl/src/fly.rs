//! `sitl fly hover`: start both processes, and over MAVLink arm, take off, hold on simulated
//! time, land and wait for the disarm; then read the logs back for the figures.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use mavlink::dialects::common::MavCmd;

use crate::flight_log::{HoverFigures, LogError, hover_figures};
use crate::gcs::{Gcs, GcsError, land_params, takeoff_params};
use crate::launcher::{LaunchError, Sitl, SitlOptions};

/// PX4's custom_mode of AUTO.LOITER (Hold).
const PX4_AUTO_LOITER: u32 = 0x0304_0000;

/// Why a flight failed.
#[derive(Debug, thiserror::Error)]
pub enum FlyError {
    /// Starting the processes failed.
    #[error(transparent)]
    Launch(#[from] LaunchError),
    /// The MAVLink exchange failed.
    #[error(transparent)]
    Gcs(#[from] GcsError),
    /// The logs could not be read.
    #[error(transparent)]
    Log(#[from] LogError),
    /// A process ended early.
    #[error("{0}")]
    Ended(String),
}

/// The hover flight's plan.
#[derive(Debug, Clone)]
pub struct HoverPlan {
    /// Take-off altitude, m.
    pub altitude_m: f64,
    /// Hold time after reaching the altitude, simulated s.
    pub hold_s: f64,
    /// Folder for the two logs.
    pub out_dir: PathBuf,
    /// Wall-clock cap of every wait, s (a safety net: waits are on simulated time).
    pub wall_cap_s: f64,
}

/// What a hover flight measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoverReport {
    /// Figures from the logs.
    pub figures: HoverFigures,
    /// When things happened, as seen by the ground station.
    pub times: FlightTimes,
}

/// When the steps of a flight happened, as the ground station saw them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightTimes {
    /// Simulated seconds per wall second, from the first telemetry to the disarm.
    pub real_time_factor: f64,
    /// Simulated time of the take-off command, s.
    pub takeoff_at_s: f64,
    /// Simulated time at which the altitude was reached, s.
    pub reached_at_s: f64,
    /// Simulated time of the land command, s.
    pub land_at_s: f64,
    /// Simulated time at which the disarm was seen, s.
    pub disarmed_at_s: f64,
}

/// The two log paths of a flight in `dir`.
pub fn log_paths(dir: &Path) -> (PathBuf, PathBuf) {
    (dir.join("autopilot.csv"), dir.join("simulator.csv"))
}

/// The autopilot's ULog folder of a flight logged into `dir`.
pub fn ulog_dir(dir: &Path) -> PathBuf {
    std::path::absolute(dir.join("log")).unwrap_or(dir.join("log"))
}

/// The ULog files in a log folder (PX4's `YYYY-MM-DD/HH_MM_SS.ulg`), sorted by name, which
/// is by the time of arming.
pub fn ulog_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|day| std::fs::read_dir(day.path()).ok())
        .flat_map(|files| files.flatten().map(|f| f.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ulg"))
        .collect();
    files.sort();
    files
}

/// Unless the children's output is shown, their stderr goes to `autopilot-stderr.txt` and
/// `simulator-stderr.txt` in `out_dir`: a process that ends at start (a port taken, a
/// refused parameter file) is then reported with its last words.
fn keep_stderr(options: &mut SitlOptions, out_dir: &Path) {
    if !options.show_output {
        options
            .autopilot_stderr
            .get_or_insert_with(|| out_dir.join("autopilot-stderr.txt"));
        options
            .simulator_stderr
            .get_or_insert_with(|| out_dir.join("simulator-stderr.txt"));
    }
}

/// Start the pair of `options` for a flight logged into `out_dir`, with a ground station
/// bound to a port the OS chose that the autopilot sends to. Returns the pair, the ground
/// station and the autopilot's and the simulator's log paths.
pub(crate) fn launch_logged(
    mut options: SitlOptions,
    out_dir: &Path,
) -> Result<(Sitl, Gcs, PathBuf, PathBuf), FlyError> {
    std::fs::create_dir_all(out_dir).map_err(|source| LogError::Io {
        path: out_dir.to_path_buf(),
        source,
    })?;
    let (ap_log, sim_log) = log_paths(out_dir);
    keep_stderr(&mut options, out_dir);
    let gcs = Gcs::bind(0, options.gcs_addr())?;
    options.gcs_remote = Some(gcs.local_addr()?);
    options.autopilot_log = Some(ap_log.clone());
    options.sim_log = Some(sim_log.clone());
    options.log_dir.get_or_insert_with(|| ulog_dir(out_dir));
    let sitl = Sitl::start(options)?;
    Ok((sitl, gcs, ap_log, sim_log))
}

/// Fly the hover with a started pair `sitl` and the GCS `gcs` (whose port the autopilot
/// was given as `--gcs-remote`).
pub fn fly_hover(
    sitl: &mut Sitl,
    gcs: &mut Gcs,
    plan: &HoverPlan,
) -> Result<FlightTimes, FlyError> {
    let cap = Duration::from_secs_f64(plan.wall_cap_s);
    // First telemetry: the lockstep loop runs and the estimator has had 0.5 s. A process
    // that ends meanwhile (a port taken) ends the flight at once, with its reason.
    crate::fly_mission::await_first_telemetry(sitl, gcs)?;
    // Simulated time is read from the streams: ask for them often.
    gcs.set_rate(32, 200.0)?;
    gcs.set_rate(30, 200.0)?;
    gcs.wait_until("HOME_POSITION", cap, |t| t.home_alt_amsl_m.is_some())?;
    let home_amsl = gcs.telemetry().home_alt_amsl_m.unwrap_or(0.0);
    let wall_start = Instant::now();
    let sim_start_s = sim_s(gcs);
    // Arm (retried while the estimator is not ready yet), then take off.
    gcs.arm_when_ready(cap)?;
    gcs.command_accepted(
        MavCmd::MAV_CMD_NAV_TAKEOFF,
        takeoff_params((home_amsl + plan.altitude_m) as f32),
    )?;
    let takeoff_at_s = sim_s(gcs);
    let reach = -(plan.altitude_m - 0.05) as f32;
    // The take-off is over when the vehicle switches itself from Takeoff to Hold (PX4
    // custom mode AUTO.LOITER), at the altitude.
    gcs.wait_until("the take-off altitude and Hold", cap, |t| {
        t.pos_ned_m.is_some_and(|p| p[2] <= reach) && t.custom_mode == Some(PX4_AUTO_LOITER)
    })?;
    let reached_at_s = sim_s(gcs);
    gcs.wait_sim_time(((reached_at_s + plan.hold_s) * 1000.0) as u32, cap)?;
    gcs.command_accepted(MavCmd::MAV_CMD_NAV_LAND, land_params())?;
    let land_at_s = sim_s(gcs);
    gcs.wait_until("the disarm after landing", cap, |t| t.armed == Some(false))?;
    let disarmed_at_s = sim_s(gcs);
    let wall = wall_start.elapsed().as_secs_f64();
    if let Some(status) = sitl.autopilot.try_wait().ok().flatten() {
        return Err(FlyError::Ended(format!("autopilot exited early: {status}")));
    }
    let rtf = if wall > 0.0 {
        (disarmed_at_s - sim_start_s) / wall
    } else {
        f64::NAN
    };
    Ok(FlightTimes {
        real_time_factor: rtf,
        takeoff_at_s,
        reached_at_s,
        land_at_s,
        disarmed_at_s,
    })
}

fn sim_s(gcs: &Gcs) -> f64 {
    f64::from(gcs.telemetry().time_boot_ms.unwrap_or(0)) * 1e-3
}

/// Start a pair with `options` (its logs go to `plan.out_dir`), fly the hover, stop both,
/// and read the figures from the logs.
pub fn hover(mut options: SitlOptions, plan: &HoverPlan) -> Result<HoverReport, FlyError> {
    std::fs::create_dir_all(&plan.out_dir).map_err(|source| LogError::Io {
        path: plan.out_dir.clone(),
        source,
    })?;
    let (ap_log, sim_log) = log_paths(&plan.out_dir);
    keep_stderr(&mut options, &plan.out_dir);
    let mut gcs = Gcs::bind(0, options.gcs_addr())?;
    options.gcs_remote = Some(gcs.local_addr()?);
    options.autopilot_log = Some(ap_log.clone());
    options.sim_log = Some(sim_log.clone());
    options
        .log_dir
        .get_or_insert_with(|| ulog_dir(&plan.out_dir));
    let mut sitl = Sitl::start(options)?;
    let flown = fly_hover(&mut sitl, &mut gcs, plan);
    // Stop both whatever happened, so the logs are flushed before they are read.
    sitl.stop()?;
    let times = flown?;
    let figures = hover_figures(&ap_log, Some(&sim_log), plan.altitude_m)?;
    Ok(HoverReport { figures, times })
}
