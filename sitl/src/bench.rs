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
    })
}

/// Fly the scripted flight for `duration_s` simulated seconds at `speed`; with `logs`, both
/// processes write their CSV logs into `out_dir`.
pub fn timed_run(
    config_dir: &Path,
    out_dir: &Path,
    speed: Speed,
    duration_s: f64,
    seed: u64,
    logs: bool,
) -> Result<TimedRun, BenchError> {
    std::fs::create_dir_all(out_dir).map_err(|e| BenchError::Run(format!("{e}")))?;
    let stderr: PathBuf = out_dir.join("autopilot-stderr.txt");
    let mut o = SitlOptions::new(config_dir);
    o.instance = free_instance()?;
    o.speed = speed;
    o.seed = seed;
    o.autopilot_stderr = Some(stderr.clone());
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
    let status = crate::launcher::wait_timeout(&mut sitl.autopilot, "autopilot", wall_cap)?;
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
    parse_closing_line(&text)
        .ok_or_else(|| BenchError::Run(format!("no closing line in {}", stderr.display())))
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
    }
}
