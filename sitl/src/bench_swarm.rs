//! `sitl bench`'s swarm row: N vehicles (simulator/autopilot pairs, as `sitl up --vehicles N`)
//! at `--speed 1` for a fixed simulated time, the CPU they used per vehicle, and whether every
//! one held real time.
//!
//! CPU: the user + system time of the 2N processes, from this process's waited-for children
//! (`cutime` + `cstime` of `/proc/self/stat`, Linux, before and after), over the wall time
//! from the first start to the last exit (start-up included), per vehicle, as a percentage of
//! one core. Real time: each autopilot's closing line ([`crate::bench::parse_closing_line`]);
//! a vehicle held 1× when its simulated time over its wall time is at least
//! [`HELD_FACTOR`].

use std::path::Path;
use std::time::{Duration, Instant};

use crate::bench::{BenchError, parse_closing_line};
use crate::launcher::{Sitl, SitlOptions, Speed, free_instances};
use crate::multi;

/// The real-time factor a vehicle must reach to count as held at 1×.
pub const HELD_FACTOR: f64 = 0.99;

/// Clock ticks per second of `/proc` times (Linux's USER_HZ, 100 on every common build).
const CLOCK_TICKS_PER_S: f64 = 100.0;

/// One swarm run.
#[derive(Debug, Clone, PartialEq)]
pub struct SwarmRun {
    /// Vehicles started.
    pub vehicles: u16,
    /// Simulated time each flew, s.
    pub sim_s: f64,
    /// Wall time from the first start to the last exit, s.
    pub wall_s: f64,
    /// CPU of all 2N processes, s (user + system).
    pub cpu_s: f64,
    /// The vehicles' real-time factors, in vehicle order (None: no closing line).
    pub real_time_factors: Vec<Option<f64>>,
    /// The 1-minute load average at the start and at the end (None off Linux).
    pub load_avg: (Option<f64>, Option<f64>),
}

impl SwarmRun {
    /// CPU per vehicle, % of one core.
    pub fn cpu_per_vehicle_pct(&self) -> f64 {
        100.0 * self.cpu_s / self.wall_s.max(1e-9) / f64::from(self.vehicles.max(1))
    }

    /// How many vehicles held 1× ([`HELD_FACTOR`]).
    pub fn held(&self) -> usize {
        self.real_time_factors
            .iter()
            .filter(|r| r.is_some_and(|r| r >= HELD_FACTOR))
            .count()
    }

    /// The slowest vehicle's real-time factor (None if one gave none).
    pub fn min_real_time_factor(&self) -> Option<f64> {
        self.real_time_factors
            .iter()
            .try_fold(f64::INFINITY, |m, r| r.map(|r| m.min(r)))
    }
}

/// `cutime + cstime` of `/proc/self/stat`, s (the waited-for children's CPU).
fn children_cpu_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    parse_children_ticks(&stat).map(|t| t as f64 / CLOCK_TICKS_PER_S)
}

/// Fields 16 and 17 (`cutime`, `cstime`) of a `/proc/<pid>/stat` text, in clock ticks.
pub fn parse_children_ticks(stat: &str) -> Option<u64> {
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')')? + 1..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // rest starts at field 3 (state): field n is fields[n - 3].
    let cutime: u64 = fields.get(13)?.parse().ok()?;
    let cstime: u64 = fields.get(14)?.parse().ok()?;
    Some(cutime + cstime)
}

/// The 1-minute load average ([`crate::bench_report::load_average`]).
pub fn load_avg_1min() -> Option<f64> {
    crate::bench_report::load_average().map(|l| l[0])
}

/// Start `vehicles` pairs at `--speed 1` for `duration_s` simulated seconds, each flying
/// `sitl bench`'s scripted flight on its own (take off to 1 m, hold, land; no ground
/// station), wait for all, and measure ([`SwarmRun`]).
pub fn swarm_run(
    config_dir: &Path,
    out_dir: &Path,
    vehicles: u16,
    duration_s: f64,
    seed: u64,
) -> Result<SwarmRun, BenchError> {
    std::fs::create_dir_all(out_dir).map_err(|e| BenchError::Run(format!("{e}")))?;
    let (base, _locks) = free_instances(vehicles)?;
    let plan =
        multi::plan(base, vehicles, seed, None).map_err(|e| BenchError::Run(format!("{e}")))?;
    let mut common = SitlOptions::new(config_dir);
    common.speed = Speed::Factor(1.0);
    common.log_dir = Some(out_dir.join("log"));
    common.data_dir = Some(out_dir.join("data"));
    // A ground-station port no one listens on (the vehicles' own lock range covers it).
    common.gcs_remote = Some(std::net::SocketAddr::from(([127, 0, 0, 1], 24550 + base)));
    common.autopilot_args = vec![
        "--auto-takeoff".into(),
        "1.0".into(),
        "--auto-hold".into(),
        format!("{}", (duration_s - 15.0).max(1.0)),
        "--duration".into(),
        format!("{duration_s}"),
    ];
    let cpu0 = children_cpu_s();
    let load0 = load_avg_1min();
    let t0 = Instant::now();
    let mut pairs = Vec::with_capacity(plan.len());
    for v in &plan {
        let mut o = multi::vehicle_options(&common, v, plan.len());
        o.autopilot_stderr = Some(out_dir.join(format!("autopilot-{}.txt", v.instance)));
        o.simulator_stderr = Some(out_dir.join(format!("simulator-{}.txt", v.instance)));
        pairs.push(Sitl::start(o)?);
    }
    let wall_cap = Duration::from_secs_f64(duration_s * 3.0 + 60.0);
    for s in &mut pairs {
        let left = wall_cap.saturating_sub(t0.elapsed());
        let (a, sim) = s.wait_both(left)?;
        if a.is_none() || sim.is_none() {
            return Err(BenchError::Run(format!(
                "the swarm did not finish within {:.0} s of wall time",
                wall_cap.as_secs_f64()
            )));
        }
    }
    let wall_s = t0.elapsed().as_secs_f64();
    let cpu_s = match (cpu0, children_cpu_s()) {
        (Some(a), Some(b)) => b - a,
        _ => return Err(BenchError::Run("no /proc/self/stat: CPU unknown".into())),
    };
    drop(pairs);
    let real_time_factors = plan
        .iter()
        .map(|v| {
            let f = out_dir.join(format!("autopilot-{}.txt", v.instance));
            let text = std::fs::read_to_string(f).unwrap_or_default();
            parse_closing_line(&text).map(|r| r.real_time_factor())
        })
        .collect();
    Ok(SwarmRun {
        vehicles,
        sim_s: duration_s,
        wall_s,
        cpu_s,
        real_time_factors,
        load_avg: (load0, load_avg_1min()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_childrens_cpu_ticks_are_fields_16_and_17_even_with_spaces_in_the_name() {
        let stat = "123 (my prog) S 1 123 123 0 -1 4194560 100 0 0 0 7 3 25 17 20 0 1 0 5 0";
        assert_eq!(parse_children_ticks(stat), Some(42));
        assert_eq!(parse_children_ticks("garbage"), None);
    }

    #[test]
    fn cpu_per_vehicle_and_held_count_come_from_the_run() {
        let r = SwarmRun {
            vehicles: 4,
            sim_s: 10.0,
            wall_s: 10.0,
            cpu_s: 2.0,
            real_time_factors: vec![Some(1.0), Some(0.995), Some(0.9), None],
            load_avg: (None, None),
        };
        assert!((r.cpu_per_vehicle_pct() - 5.0).abs() < 1e-12);
        assert_eq!(r.held(), 2);
        assert_eq!(r.min_real_time_factor(), None);
    }
}
