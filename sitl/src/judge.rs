//! `sitl tune --judge FILE`: fly an autopilot parameter file in two-process SITL (the real
//! `autopilot` and `simulator` processes, the orbit mission uploaded over MAVLink, exactly
//! `sitl fly orbit --params FILE --seed S`) over N seeds, beside a baseline set (the Table 4
//! set by default, written as a parameter file by the autopilot's own writer), and compare the
//! orbit's radius error RMS and IAE x + y + z seed by seed.

use std::path::{Path, PathBuf};

use autopilot::flight::guidance::HomeConfig;
use serde::Serialize;

use crate::fly::FlyError;
use crate::fly_mission::{Iae, fly_mission};
use crate::launcher::{self, SitlOptions, Speed};
use crate::missions::Mission;

/// One orbit flown in two-process SITL.
#[derive(Debug, Clone, Serialize)]
pub struct JudgedFlight {
    /// The simulator's seed.
    pub seed: u64,
    /// The orbit's radius error RMS once on the circle, m (None: never on it).
    pub radius_error_rms_m: Option<f64>,
    /// IAE per axis.
    pub iae: Iae,
    /// IAE x + y + z, m s.
    pub iae_pos_m_s: f64,
    /// The vehicle reported the mission complete.
    pub mission_finished: bool,
    /// It ended landed and disarmed.
    pub landed: bool,
}

/// Both sets on one seed.
#[derive(Debug, Clone, Serialize)]
pub struct JudgedSeed {
    /// The seed.
    pub seed: u64,
    /// The set judged.
    pub candidate: JudgedFlight,
    /// The baseline.
    pub baseline: JudgedFlight,
}

/// The judgement over all seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Judgement {
    /// The parameter file judged.
    pub candidate: PathBuf,
    /// The baseline's parameter file.
    pub baseline: PathBuf,
    /// Per seed.
    pub seeds: Vec<JudgedSeed>,
    /// Mean radius error RMS of the candidate and the baseline over the seeds, m (a flight
    /// that never reached the circle makes it None).
    pub mean_radius_error_rms_m: [Option<f64>; 2],
    /// Mean IAE x + y + z of the candidate and the baseline, m s.
    pub mean_iae_pos_m_s: [f64; 2],
    /// Seeds on which the candidate's radius error RMS is below the baseline's.
    pub radius_wins: usize,
    /// Seeds on which the candidate's IAE x + y + z is below the baseline's.
    pub iae_wins: usize,
    /// The candidate beats the baseline: lower mean radius error RMS and lower mean IAE,
    /// every one of its missions finished and landed.
    pub beats_baseline: bool,
}

/// Fly the orbit once in two-process SITL with the parameter file `params` and `seed`; logs
/// go to `out`.
pub fn fly_orbit(
    config_dir: &Path,
    params: &Path,
    seed: u64,
    out: &Path,
    home: &HomeConfig,
) -> Result<JudgedFlight, FlyError> {
    let cfg = std::path::absolute(config_dir).unwrap_or(config_dir.to_path_buf());
    let mut o = SitlOptions::new(&cfg);
    o.instance = launcher::free_instance()?;
    o.speed = Speed::Max;
    o.seed = seed;
    o.autopilot_args.push("--params".into());
    o.autopilot_args.push(
        std::path::absolute(params)
            .unwrap_or(params.to_path_buf())
            .display()
            .to_string(),
    );
    let r = fly_mission(Mission::Orbit, o, home, out, 300.0)?;
    Ok(JudgedFlight {
        seed,
        radius_error_rms_m: r.radius_error_rms_m,
        iae_pos_m_s: r.iae.x + r.iae.y + r.iae.z,
        iae: r.iae,
        mission_finished: r.mission_finished,
        landed: r.landed,
    })
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// The judgement of the flights `seeds` (each flown with both sets).
pub fn judge(candidate: &Path, baseline: &Path, seeds: Vec<JudgedSeed>) -> Judgement {
    let radius = |pick: fn(&JudgedSeed) -> &JudgedFlight| {
        seeds
            .iter()
            .map(|s| pick(s).radius_error_rms_m)
            .collect::<Option<Vec<f64>>>()
            .map(|v| mean(v.into_iter()))
    };
    let mean_radius = [radius(|s| &s.candidate), radius(|s| &s.baseline)];
    let mean_iae = [
        mean(seeds.iter().map(|s| s.candidate.iae_pos_m_s)),
        mean(seeds.iter().map(|s| s.baseline.iae_pos_m_s)),
    ];
    let radius_wins = seeds
        .iter()
        .filter(|s| {
            match (
                s.candidate.radius_error_rms_m,
                s.baseline.radius_error_rms_m,
            ) {
                (Some(c), Some(b)) => c < b,
                (Some(_), None) => true,
                _ => false,
            }
        })
        .count();
    let iae_wins = seeds
        .iter()
        .filter(|s| s.candidate.iae_pos_m_s < s.baseline.iae_pos_m_s)
        .count();
    let all_flown = seeds
        .iter()
        .all(|s| s.candidate.mission_finished && s.candidate.landed);
    let beats_baseline = all_flown
        && !seeds.is_empty()
        && matches!(mean_radius, [Some(c), Some(b)] if c < b)
        && mean_iae[0] < mean_iae[1];
    Judgement {
        candidate: candidate.to_path_buf(),
        baseline: baseline.to_path_buf(),
        seeds,
        mean_radius_error_rms_m: mean_radius,
        mean_iae_pos_m_s: mean_iae,
        radius_wins,
        iae_wins,
        beats_baseline,
    }
}

/// The judgement as a text table.
pub fn format_judgement(j: &Judgement) -> String {
    use std::fmt::Write as _;
    let mm = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.1}", v * 1e3));
    let mut out = String::new();
    let _ = writeln!(
        out,
        "orbit in two-process SITL: {} (candidate) vs {} (baseline)",
        j.candidate.display(),
        j.baseline.display()
    );
    let _ = writeln!(
        out,
        "{:>6} {:>14} {:>14} {:>12} {:>12}  flown",
        "seed", "radius mm cand", "radius mm base", "IAE cand", "IAE base"
    );
    for s in &j.seeds {
        let flown = |f: &JudgedFlight| {
            if f.mission_finished && f.landed {
                "ok"
            } else {
                "NO"
            }
        };
        let _ = writeln!(
            out,
            "{:>6} {:>14} {:>14} {:>12.4} {:>12.4}  {}/{}",
            s.seed,
            mm(s.candidate.radius_error_rms_m),
            mm(s.baseline.radius_error_rms_m),
            s.candidate.iae_pos_m_s,
            s.baseline.iae_pos_m_s,
            flown(&s.candidate),
            flown(&s.baseline)
        );
    }
    let _ = writeln!(
        out,
        "{:>6} {:>14} {:>14} {:>12.4} {:>12.4}",
        "mean",
        mm(j.mean_radius_error_rms_m[0]),
        mm(j.mean_radius_error_rms_m[1]),
        j.mean_iae_pos_m_s[0],
        j.mean_iae_pos_m_s[1]
    );
    let _ = writeln!(
        out,
        "candidate lower on {}/{} seeds (radius RMS), {}/{} (IAE x+y+z): {}",
        j.radius_wins,
        j.seeds.len(),
        j.iae_wins,
        j.seeds.len(),
        if j.beats_baseline {
            "it beats the baseline on both means"
        } else {
            "it does NOT beat the baseline on both means"
        }
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flight(seed: u64, radius_mm: Option<f64>, iae: f64, flown: bool) -> JudgedFlight {
        JudgedFlight {
            seed,
            radius_error_rms_m: radius_mm.map(|r| r * 1e-3),
            iae: Iae::from_array([iae, 0.0, 0.0, 0.0, 0.0, 0.0]),
            iae_pos_m_s: iae,
            mission_finished: flown,
            landed: flown,
        }
    }

    fn seed(s: u64, cand: JudgedFlight, base: JudgedFlight) -> JudgedSeed {
        JudgedSeed {
            seed: s,
            candidate: cand,
            baseline: base,
        }
    }

    #[test]
    fn a_set_beats_the_baseline_only_on_both_means_with_every_mission_flown() {
        let p = Path::new("x");
        // Lower on both means, though not on every seed.
        let j = judge(
            p,
            p,
            vec![
                seed(
                    1,
                    flight(1, Some(30.0), 10.0, true),
                    flight(1, Some(33.0), 11.0, true),
                ),
                seed(
                    2,
                    flight(2, Some(36.0), 10.5, true),
                    flight(2, Some(34.0), 11.0, true),
                ),
            ],
        );
        assert!(j.beats_baseline);
        assert_eq!((j.radius_wins, j.iae_wins), (1, 2));
        assert!((j.mean_radius_error_rms_m[0].unwrap() - 0.033).abs() < 1e-12);
        assert!((j.mean_iae_pos_m_s[1] - 11.0).abs() < 1e-12);
        // Lower IAE but a larger mean radius error.
        let j = judge(
            p,
            p,
            vec![seed(
                1,
                flight(1, Some(34.0), 9.0, true),
                flight(1, Some(33.0), 11.0, true),
            )],
        );
        assert!(!j.beats_baseline);
        // Better figures, but a mission not flown to the end.
        let j = judge(
            p,
            p,
            vec![seed(
                1,
                flight(1, Some(20.0), 9.0, false),
                flight(1, Some(33.0), 11.0, true),
            )],
        );
        assert!(!j.beats_baseline);
        // Never on the circle: no mean radius, no win.
        let j = judge(
            p,
            p,
            vec![seed(
                1,
                flight(1, None, 9.0, true),
                flight(1, Some(33.0), 11.0, true),
            )],
        );
        assert_eq!(j.mean_radius_error_rms_m[0], None);
        assert!(!j.beats_baseline);
        assert!(format_judgement(&j).contains("does NOT beat"));
    }
}
