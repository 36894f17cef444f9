//! `sitl bench`: the lockstep real-time factor of the two-process SITL, and the pacing error
//! at `--speed 1`. A scripted flight (arm, take off to 1 m, hold, land) runs for a fixed
//! simulated duration; the autopilot times it from its first frame to its last and prints
//! the figures on its closing line, which is read back here.

use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::launcher::{LaunchError, Sitl, SitlOptions, Speed, free_instance};

/// Why a benchmark failed.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Starting the processes failed.
    #[error(transparent)]
    Launch(#[from] LaunchError),
    /// The run did not finish in time, or its closing line is missing.
    #[error("{0}")]
    Run(String),
}

/// One timed run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimedRun {
    /// Lockstep steps flown.
    pub steps: u64,
    /// Simulated time, s.
    pub sim_s: f64,
    /// Wall time from the first frame to the last, s.
    pub wall_s: f64,
    /// The autopilot's peak resident set (VmHWM), KiB, last read before it exited.
    pub autopilot_peak_kib: Option<u64>,
}

impl TimedRun {
    /// Simulated seconds per wall second.
    pub fn real_time_factor(&self) -> f64 {
        self.sim_s / self.wall_s
    }

    /// Wall time per step, µs.
    pub fn step_us(&self) -> f64 {
        self.wall_s * 1e6 / self.steps.max(1) as f64
    }
}

/// Parse the autopilot's closing line: "... after N steps, S s simulated in W s wall ...".
pub fn parse_closing_line(text: &str) -> Option<TimedRun> {
    let line = text.lines().rev().find(|l| l.contains(" steps, "))?;
    let after = line.split(" after ").nth(1)?;
    let mut words = after.split_whitespace();
    let steps = words.next()?.parse().ok()?;
    let rest: Vec<&str> = words.collect();
    let sim_s = rest.get(1)?.parse().ok()?;
    let wall_s = rest.get(5)?.parse().ok()?;
    Some(TimedRun {
        steps,
        sim_s,
        wall_s,
        autopilot_peak_kib: None,
    })
}

/// Fly the scripted flight for `duration_s` simulated seconds at `speed`; with `logs`, both
/// processes write their CSV logs into `out_dir`; with `unix`, the pair is linked over a
/// Unix-domain socket in `out_dir` instead of TCP.
pub fn timed_run(
    config_dir: &Path,
    out_dir: &Path,
    speed: Speed,
    duration_s: f64,
    seed: u64,
    logs: bool,
    unix: bool,
) -> Result<TimedRun, BenchError> {
    std::fs::create_dir_all(out_dir).map_err(|e| BenchError::Run(format!("{e}")))?;
    let stderr: PathBuf = out_dir.join("autopilot-stderr.txt");
    let mut o = SitlOptions::new(config_dir);
    o.instance = free_instance()?;
    o.speed = speed;
    o.seed = seed;
    o.autopilot_stderr = Some(stderr.clone());
    if unix {
        o.sim_unix =
            Some(std::path::absolute(out_dir.join("sim.sock")).unwrap_or(out_dir.join("sim.sock")));
    }
    if logs {
        o.autopilot_log = Some(out_dir.join("autopilot.csv"));
        o.sim_log = Some(out_dir.join("simulator.csv"));
    }
    o.autopilot_args = vec![
        "--auto-takeoff".into(),
        "1.0".into(),
        "--auto-hold".into(),
        format!("{}", (duration_s - 15.0).max(1.0)),
        "--duration".into(),
        format!("{duration_s}"),
    ];
    let mut sitl = Sitl::start(o)?;
    let wall_cap = Duration::from_secs_f64(duration_s * 3.0 + 30.0);
    let (status, peak) = wait_sampling_peak(&mut sitl.autopilot, wall_cap)?;
    drop(sitl);
    let Some(status) = status else {
        return Err(BenchError::Run(format!(
            "the run did not finish within {:.0} s of wall time",
            wall_cap.as_secs_f64()
        )));
    };
    let text = std::fs::read_to_string(&stderr).unwrap_or_default();
    if !status.success() {
        return Err(BenchError::Run(format!(
            "autopilot exited with {status}: {}",
            text.lines().last().unwrap_or("")
        )));
    }
    let mut run = parse_closing_line(&text)
        .ok_or_else(|| BenchError::Run(format!("no closing line in {}", stderr.display())))?;
    run.autopilot_peak_kib = peak;
    Ok(run)
}

/// The peak resident set (`VmHWM`) of process `pid`, KiB (Linux; None elsewhere or once the
/// process has gone).
pub fn peak_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    parse_vm_hwm(&status)
}

/// The `VmHWM:` value of a `/proc/<pid>/status` text, KiB.
pub fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Wait at most `wall_cap` for `child`, reading its peak resident set every 10 ms (the high
/// water mark only grows, so the last reading is within 10 ms of the end).
fn wait_sampling_peak(
    child: &mut std::process::Child,
    wall_cap: Duration,
) -> Result<(Option<std::process::ExitStatus>, Option<u64>), BenchError> {
    let deadline = std::time::Instant::now() + wall_cap;
    let mut peak = None;
    loop {
        if let Some(kib) = peak_rss_kib(child.id()) {
            peak = Some(kib);
        }
        match child.try_wait() {
            Ok(Some(s)) => return Ok((Some(s), peak)),
            Ok(None) => {}
            Err(e) => return Err(BenchError::Run(format!("waiting for the autopilot: {e}"))),
        }
        if std::time::Instant::now() >= deadline {
            return Ok((None, peak));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A mission upload timed over loopback.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UploadRun {
    /// Items uploaded.
    pub items: usize,
    /// Wall time from MISSION_COUNT to the MISSION_ACK, s (the mission is downloaded
    /// again afterwards and compared, untimed).
    pub wall_s: f64,
    /// The autopilot's peak resident set after the upload, KiB.
    pub autopilot_peak_kib: Option<u64>,
}

/// `n` waypoints 1 m above home on a 1e-6° (about 0.1 m) grid of 25 × ⌈n/25⌉ points, on
/// the 1e-7° grid of MISSION_ITEM_INT so that they travel exactly.
pub fn grid_mission(
    n: usize,
    home_lat_deg: f64,
    home_lon_deg: f64,
) -> Vec<autopilot::mission::Item> {
    use mavlink::dialects::common::{MavCmd, MavFrame};
    let lat0 = (home_lat_deg * 1e7).round() as i64;
    let lon0 = (home_lon_deg * 1e7).round() as i64;
    (0..n)
        .map(|k| autopilot::mission::Item {
            seq: k as u16,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            command: MavCmd::MAV_CMD_NAV_WAYPOINT,
            current: k == 0,
            autocontinue: true,
            param: [0.0, 0.2, 0.0, f32::NAN],
            x: (lat0 + (k % 25) as i64 * 10) as f64 / 1e7,
            y: (lon0 + (k / 25) as i64 * 10) as f64 / 1e7,
            z: 1.0,
        })
        .collect()
}

/// Start the two processes at `--speed 1` (a simulation at full speed would take the CPU the
/// link needs on a small machine), upload `n` waypoints with [`crate::gcs::Gcs`] and time it
/// from MISSION_COUNT to the MISSION_ACK.
pub fn mission_upload(
    config_dir: &Path,
    out_dir: &Path,
    n: usize,
    seed: u64,
) -> Result<UploadRun, BenchError> {
    use mavlink::dialects::common::MavMissionResult;
    std::fs::create_dir_all(out_dir).map_err(|e| BenchError::Run(format!("{e}")))?;
    let stack =
        autopilot::flight::stack::StackConfig::load(&config_dir.join("autopilot/mambo.toml"))
            .map_err(|e| BenchError::Run(format!("{e}")))?;
    let items = grid_mission(n, stack.home.lat_deg, stack.home.lon_deg);
    let mut o = SitlOptions::new(config_dir);
    o.instance = free_instance()?;
    o.speed = Speed::Factor(1.0);
    o.seed = seed;
    o.autopilot_stderr = Some(out_dir.join("autopilot-stderr.txt"));
    let gcs_err = |e: crate::gcs::GcsError| BenchError::Run(format!("mission upload: {e}"));
    let mut gcs = crate::gcs::Gcs::bind(0, o.gcs_addr()).map_err(gcs_err)?;
    o.gcs_remote = Some(gcs.local_addr().map_err(gcs_err)?);
    let sitl = Sitl::start(o)?;
    gcs.heartbeat().map_err(gcs_err)?;
    gcs.wait_until("telemetry", Duration::from_secs(30), |t| {
        t.system_id.is_some()
    })
    .map_err(gcs_err)?;
    let t0 = std::time::Instant::now();
    let result = gcs
        .upload_mission(&items, Duration::from_secs(60))
        .map_err(gcs_err)?;
    let wall_s = t0.elapsed().as_secs_f64();
    if result != MavMissionResult::MAV_MISSION_ACCEPTED {
        return Err(BenchError::Run(format!(
            "the autopilot answered the {n}-item upload with {result:?}"
        )));
    }
    // The figure counts only if the autopilot stored exactly what was sent.
    let stored = gcs
        .download_mission(Duration::from_secs(60))
        .map_err(gcs_err)?;
    let peak = peak_rss_kib(sitl.autopilot.id());
    drop(sitl);
    if stored.len() != items.len() || !stored.iter().zip(&items).all(|(a, b)| a.same_bits(b)) {
        return Err(BenchError::Run(format!(
            "the mission downloaded after the upload differs ({} items stored)",
            stored.len()
        )));
    }
    Ok(UploadRun {
        items: n,
        wall_s,
        autopilot_peak_kib: peak,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closing_line_parses_steps_sim_and_wall_time() {
        let t =
            "autopilot: Finished after 12000 steps, 60.00 s simulated in 0.25 s wall (240.0x)\n";
        let r = parse_closing_line(t).unwrap();
        assert_eq!(r.steps, 12000);
        assert_eq!(r.sim_s, 60.0);
        assert_eq!(r.wall_s, 0.25);
        assert_eq!(r.real_time_factor(), 240.0);
        assert_eq!(r.autopilot_peak_kib, None);
    }

    #[test]
    fn vm_hwm_is_read_in_kib_from_a_proc_status_text() {
        let t = "Name:\tautopilot\nVmPeak:\t  812345 kB\nVmHWM:\t    6120 kB\nVmRSS:\t 6000 kB\n";
        assert_eq!(parse_vm_hwm(t), Some(6120));
        assert_eq!(parse_vm_hwm("Name: x\n"), None);
    }

    #[test]
    fn this_process_has_a_peak_resident_set() {
        if cfg!(target_os = "linux") {
            let kib = peak_rss_kib(std::process::id()).unwrap();
            assert!(kib > 100, "{kib} KiB");
        }
    }

    #[test]
    fn the_grid_mission_numbers_its_items_and_stays_within_a_few_metres_of_home() {
        let m = grid_mission(500, 47.397742, 8.545594);
        assert_eq!(m.len(), 500);
        assert!(m.iter().enumerate().all(|(k, i)| usize::from(i.seq) == k));
        let max_dlat = m
            .iter()
            .map(|i| (i.x - 47.397742).abs())
            .fold(0.0, f64::max);
        let max_dlon = m.iter().map(|i| (i.y - 8.545594).abs()).fold(0.0, f64::max);
        // 24 × 1e-6° ≈ 2.7 m north, 19 × 1e-6° ≈ 1.4 m east.
        assert!(
            max_dlat < 2.5e-5 && max_dlon < 2.0e-5,
            "{max_dlat} {max_dlon}"
        );
    }
}
