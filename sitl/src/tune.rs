//! `sitl tune`: search the APID learning rates (βp, βi, βd) and sliding constants (k1, k2) —
//! which the paper says "can be adjusted manually or with the optimization method" — with
//! argmin's Nelder–Mead against a campaign-based cost, starting from a parameter set (the
//! paper's Table 4 by default).
//!
//! The search has 8 coordinates, base-2 logarithms of multipliers: one for the three β and
//! one for (k1, k2) of each channel group {x and y, z, roll and pitch, yaw}. The cost of a set
//! is the mean, over the flights of a training campaign (APID only), of the paper-circle's
//! ISE x + y + z (Table 2's index); a flight that diverges costs [`DIVERGED_COST`]. The best
//! set is then flown on a held-out campaign (another seed), beside the starting set.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use argmin::core::{CostFunction, Error as ArgminError, Executor, State};
use argmin::solver::neldermead::NelderMead;
use autopilot::flight::control::apid::ApidChannelParams;
use autopilot::flight::stack::StackConfig;
use autopilot::params::file::ParamFileError;
use autopilot::{ControllerConfig, ControllerKind};
use config_loader::ConfigError;
use rayon::prelude::*;
use serde::Serialize;

use crate::campaign::draw::DrawRanges;
use crate::campaign::{Campaign, CampaignRequest, FlightRecord, Stack};
use crate::paper::PlantChoice;

/// The cost of a flight that diverged, m² s (a circle flown from the ground costs about 1).
pub const DIVERGED_COST: f64 = 1000.0;

/// Coordinates, each the base-2 logarithm of a multiplier, are kept within ±this (a factor
/// of 16 either way).
pub const MAX_LOG2: f64 = 4.0;

/// Names of the 8 coordinates.
pub const COORDINATES: [&str; 8] = [
    "xy_beta", "xy_k", "z_beta", "z_k", "rp_beta", "rp_k", "yaw_beta", "yaw_k",
];

/// The RMS position error above which a flight of a tuning campaign failed, m.
pub const FAIL_RMS_M: f64 = 0.25;

/// Why tuning, or writing its result, failed.
#[derive(Debug, thiserror::Error)]
pub enum TuneError {
    /// The optimiser failed.
    #[error("optimiser: {0}")]
    Optimiser(String),
    /// The autopilot's configuration could not be read.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The autopilot parameter file could not be written or read back.
    #[error(transparent)]
    ParamFile(#[from] ParamFileError),
    /// The parameter file read back differs from the tuned set.
    #[error("{} does not read back as the tuned set", .0.display())]
    ReadBack(PathBuf),
    /// The tuned set could not be written as TOML.
    #[error("cannot write the parameter set as TOML")]
    Toml(#[from] toml::ser::Error),
    /// The output folder could not be created.
    #[error("cannot create {}", path.display())]
    CreateDir {
        /// The folder.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// An output file could not be written.
    #[error("cannot write {}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
}

/// What the training and the held-out campaigns of a tuning run share.
#[derive(Debug, Clone, PartialEq)]
pub struct TuneSettings {
    /// The scenario: a name under `<config>/scenarios/`, or a path.
    pub scenario: String,
    /// The truth.
    pub plant: PlantChoice,
    /// The starting parameter set: a name under `<config>/controllers/`, or a path.
    pub params: String,
    /// The ranges of the draws.
    pub ranges: DrawRanges,
    /// Whether the scenario's §4.2 perturbation acts as well.
    pub paper_perturbation: bool,
    /// Simulated length of each flight, s (None: the scenario's).
    pub duration_s: Option<f64>,
    /// What flies: the harness or the full flight stack.
    pub stack: Stack,
}

impl TuneSettings {
    /// The campaign of `flights` APID flights from `seed` (failed above [`FAIL_RMS_M`]).
    pub fn campaign(&self, seed: u64, flights: usize) -> CampaignRequest {
        CampaignRequest {
            seed,
            flights,
            controllers: vec![ControllerKind::Apid],
            ranges: self.ranges.clone(),
            paper_perturbation: self.paper_perturbation,
            scenario: self.scenario.clone(),
            plant: self.plant,
            params: self.params.clone(),
            duration_s: self.duration_s,
            fail_rms_m: FAIL_RMS_M,
            stack: self.stack,
        }
    }
}

/// The parameter set `base` with the multipliers 2^θ applied.
pub fn apply(base: &ControllerConfig, theta: &[f64]) -> ControllerConfig {
    let mut c = *base;
    let m = |i: usize| {
        2f64.powf(
            theta
                .get(i)
                .copied()
                .unwrap_or(0.0)
                .clamp(-MAX_LOG2, MAX_LOG2),
        )
    };
    let scale = |ch: &mut ApidChannelParams, beta: f64, k: f64| {
        ch.beta_p *= beta;
        ch.beta_i *= beta;
        ch.beta_d *= beta;
        ch.k1 *= k;
        ch.k2 *= k;
    };
    let ch = &mut c.apid.channels;
    scale(&mut ch.x, m(0), m(1));
    scale(&mut ch.y, m(0), m(1));
    scale(&mut ch.z, m(2), m(3));
    scale(&mut ch.roll, m(4), m(5));
    scale(&mut ch.pitch, m(4), m(5));
    scale(&mut ch.yaw, m(6), m(7));
    c
}

/// The full-stack cost's IAE scale, m s: IAE x + y + z of the orbit mission is divided by
/// this (about what the Table 4 set scores on the nominal vehicle).
pub const FULL_IAE_SCALE_M_S: f64 = 11.0;

/// The full-stack cost's radius scale, m: the orbit's radius error RMS is divided by this
/// (about what the Table 4 set scores on the nominal vehicle).
pub const FULL_RADIUS_SCALE_M: f64 = 0.03;

/// The cost of one flight. Harness: ISE x + y + z of the scenario. Full stack: the orbit
/// mission's IAE x + y + z over [`FULL_IAE_SCALE_M_S`] plus its radius error RMS over
/// [`FULL_RADIUS_SCALE_M`], so that both figures `sitl fly orbit` reports weigh alike (the
/// Table 4 set costs about 2 on the nominal vehicle). A flight that diverged, or (full
/// stack) did not fly the mission to the end, costs [`DIVERGED_COST`].
pub fn flight_cost(r: &FlightRecord) -> f64 {
    if r.diverged || !r.ise_pos.is_finite() {
        return DIVERGED_COST;
    }
    match r.mission {
        None => r.ise_pos,
        Some(m) => match m.orbit_radius_rms_m {
            Some(rms) if m.completed() && r.iae_pos.is_finite() => {
                r.iae_pos / FULL_IAE_SCALE_M_S + rms / FULL_RADIUS_SCALE_M
            }
            _ => DIVERGED_COST,
        },
    }
}

/// The cost of the set `params` over every flight of `campaign` (its flights in parallel):
/// the mean of [`flight_cost`].
pub fn cost(campaign: &Campaign, params: &ControllerConfig) -> f64 {
    let n = campaign.spec.flights;
    let costs: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|i| flight_cost(&campaign.record_with(i, params)))
        .collect();
    // Summed in flight order, so that the cost (and the search) is the same bit for bit on
    // any number of threads: rayon's own sum leaves the order of the additions open.
    costs.iter().sum::<f64>() / n.max(1) as f64
}

struct Problem<'a> {
    campaign: &'a Campaign,
    base: ControllerConfig,
    evaluations: AtomicU64,
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, theta: &Self::Param) -> Result<f64, ArgminError> {
        // Outside the box the set is not evaluated: a wall the simplex turns back from.
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        if theta.iter().any(|t| !t.is_finite() || t.abs() > MAX_LOG2) {
            return Ok(DIVERGED_COST * 10.0);
        }
        Ok(cost(self.campaign, &apply(&self.base, theta)))
    }
}

/// What a search found.
#[derive(Debug, Clone, Serialize)]
pub struct TuneResult {
    /// The best coordinates (log2 multipliers), in [`COORDINATES`] order.
    pub theta: Vec<f64>,
    /// The starting set's cost on the training campaign.
    pub start_cost: f64,
    /// The best set's cost on the training campaign.
    pub best_cost: f64,
    /// Nelder–Mead iterations run.
    pub iterations: u64,
    /// Cost evaluations (each a training campaign).
    pub evaluations: u64,
    /// The best set.
    #[serde(skip)]
    pub best: ControllerConfig,
}

/// Search from `base` on the training campaign `train` for at most `max_iters` iterations.
pub fn tune(
    train: &Campaign,
    base: &ControllerConfig,
    max_iters: u64,
) -> Result<TuneResult, TuneError> {
    let start_cost = cost(train, base);
    let dims = COORDINATES.len();
    // The start and one vertex a factor of 2 up along each coordinate.
    let mut simplex = vec![vec![0.0; dims]];
    for i in 0..dims {
        let mut v = vec![0.0; dims];
        v[i] = 1.0;
        simplex.push(v);
    }
    let solver = NelderMead::new(simplex)
        .with_sd_tolerance(1e-4)
        .map_err(|e| TuneError::Optimiser(e.to_string()))?;
    let problem = Problem {
        campaign: train,
        base: *base,
        evaluations: AtomicU64::new(0),
    };

    let res = Executor::new(problem, solver)
        .configure(|s| s.max_iters(max_iters))
        .run()
        .map_err(|e| TuneError::Optimiser(e.to_string()))?;
    let state = res.state();
    let theta = state
        .get_best_param()
        .cloned()
        .unwrap_or_else(|| vec![0.0; dims]);
    let best_cost = state.get_best_cost();
    let evaluations = res
        .problem
        .problem
        .as_ref()
        .map_or(0, |p| p.evaluations.load(Ordering::Relaxed));
    // Never worse than the start: Nelder–Mead keeps the best vertex, and the start is one.
    let (theta, best_cost) = if best_cost <= start_cost {
        (theta, best_cost)
    } else {
        (vec![0.0; dims], start_cost)
    };
    Ok(TuneResult {
        best: apply(base, &theta),
        theta,
        start_cost,
        best_cost,
        iterations: state.get_iter(),
        evaluations,
    })
}

/// A finished tuning run: the search and the held-out judgement.
#[derive(Debug, Clone)]
pub struct TuneRun {
    /// The starting parameter set, as given.
    pub start: String,
    /// The training campaign's seed and flights.
    pub train: (u64, usize),
    /// The held-out campaign's seed and flights.
    pub held_out: (u64, usize),
    /// What the search found.
    pub result: TuneResult,
    /// The starting set's cost on the held-out campaign.
    pub held_out_start_cost: f64,
    /// The best set's cost on the held-out campaign.
    pub held_out_best_cost: f64,
    /// Wall-clock length of the search, s.
    pub wall_s: f64,
    /// What flew.
    pub stack: Stack,
}

/// The files [`write_outputs`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct TunedFiles {
    /// `apid-tuned.params`, for the autopilot's `--params`.
    pub params: PathBuf,
    /// `apid-tuned.toml`, a parameter set for `sitl --params`.
    pub toml: PathBuf,
    /// `tune.json`, the search's report.
    pub json: PathBuf,
}

impl TunedFiles {
    /// The three files, in the order written.
    pub fn all(&self) -> [&Path; 3] {
        [&self.params, &self.toml, &self.json]
    }
}

/// Write `set` as an autopilot parameter file at `path`: the autopilot's configuration from
/// `config_dir` with the APID law and `set`, by the autopilot's own writer (with its
/// integrity record), then read back through the autopilot's loader to check that it
/// accepts every value.
pub fn write_params_file(
    config_dir: &Path,
    path: &Path,
    set: &ControllerConfig,
) -> Result<(), TuneError> {
    let stack_file = config_dir.join("autopilot").join("mambo.toml");
    let mut stack = StackConfig::load(&stack_file)?;
    stack.controller = ControllerKind::Apid;
    stack.controller_config = *set;
    autopilot::params::file::save(path, &stack)?;
    let mut check = StackConfig::load(&stack_file)?;
    autopilot::params::file::load(path, &mut check)?;
    if autopilot::params::file::render(&check) != autopilot::params::file::render(&stack) {
        return Err(TuneError::ReadBack(path.to_path_buf()));
    }
    Ok(())
}

/// Write the result of `run` into `out`: the autopilot's parameter file (its configuration
/// from `config_dir` with the APID law and the tuned set, read back to check that the
/// autopilot accepts every value), the set as TOML and the JSON report.
pub fn write_outputs(
    config_dir: &Path,
    out: &Path,
    run: &TuneRun,
) -> Result<TunedFiles, TuneError> {
    let r = &run.result;
    std::fs::create_dir_all(out).map_err(|source| TuneError::CreateDir {
        path: out.to_path_buf(),
        source,
    })?;
    let params_file = out.join("apid-tuned.params");
    write_params_file(config_dir, &params_file, &r.best)?;
    let toml_file = out.join("apid-tuned.toml");
    let text = toml::to_string(&r.best)?;
    std::fs::write(
        &toml_file,
        format!(
            "# APID set tuned by `sitl tune{}` from {} (Nelder-Mead, {} iterations).\n{text}",
            if run.stack == Stack::Full {
                " --stack full"
            } else {
                ""
            },
            run.start,
            r.iterations
        ),
    )
    .map_err(|source| TuneError::Write {
        path: toml_file.clone(),
        source,
    })?;
    let mut report = serde_json::json!({
        "start": run.start,
        "coordinates": COORDINATES,
        "theta_log2": r.theta,
        "multipliers": r.theta.iter().map(|t| 2f64.powf(*t)).collect::<Vec<_>>(),
        "train": {"seed": run.train.0, "flights": run.train.1,
                  "start_cost": r.start_cost, "best_cost": r.best_cost},
        "held_out": {"seed": run.held_out.0, "flights": run.held_out.1,
                     "start_cost": run.held_out_start_cost, "best_cost": run.held_out_best_cost},
        "iterations": r.iterations,
        "evaluations": r.evaluations,
        "wall_s": run.wall_s,
    });
    if run.stack == Stack::Full {
        report["stack"] = run.stack.name().into();
    }
    let json_file = out.join("tune.json");
    crate::campaign::write_json(&json_file, &report).map_err(|source| TuneError::Write {
        path: json_file.clone(),
        source,
    })?;
    Ok(TunedFiles {
        params: params_file,
        toml: toml_file,
        json: json_file,
    })
}

/// The text `sitl tune` prints: the costs before and after, the multipliers, the files.
pub fn format_report(run: &TuneRun, files: &TunedFiles) -> String {
    use std::fmt::Write as _;
    let r = &run.result;
    let (held_start, held_best) = (run.held_out_start_cost, run.held_out_best_cost);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "tuned APID from {} in {} iterations ({} cost evaluations, {:.1} s wall)",
        run.start, r.iterations, r.evaluations, run.wall_s
    );
    match run.stack {
        Stack::Harness => {
            let _ = writeln!(
                out,
                "  cost = mean ISE x+y+z of the paper circle per flight (m^2 s; diverged = {DIVERGED_COST})"
            );
        }
        Stack::Full => {
            let _ = writeln!(
                out,
                "  cost = mean per full-stack orbit mission of IAE x+y+z / {FULL_IAE_SCALE_M_S} m s + radius error RMS / {} mm (diverged or unfinished = {DIVERGED_COST})",
                FULL_RADIUS_SCALE_M * 1e3
            );
        }
    }
    let _ = writeln!(
        out,
        "  training campaign (seed {}, {} flights): {:.4} -> {:.4} ({:+.1} %)",
        run.train.0,
        run.train.1,
        r.start_cost,
        r.best_cost,
        (r.best_cost / r.start_cost - 1.0) * 100.0
    );
    let _ = writeln!(
        out,
        "  held-out campaign (seed {}, {} flights): {:.4} -> {:.4} ({:+.1} %)",
        run.held_out.0,
        run.held_out.1,
        held_start,
        held_best,
        (held_best / held_start - 1.0) * 100.0
    );
    let mults: Vec<String> = COORDINATES
        .iter()
        .zip(&r.theta)
        .map(|(n, t)| format!("{n} x{:.3}", 2f64.powf(*t)))
        .collect();
    let _ = writeln!(out, "  multipliers: {}", mults.join(", "));
    for f in files.all() {
        let _ = writeln!(out, "  wrote {}", f.display());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table4() -> ControllerConfig {
        let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../config/controllers/table4.toml");
        ControllerConfig::load(&p).unwrap()
    }

    #[test]
    fn the_cost_is_the_same_bit_for_bit_on_any_number_of_threads() {
        use crate::campaign::CampaignSpec;
        use crate::campaign::draw::{DrawRanges, WindChoice};
        let spec = CampaignSpec {
            seed: 3,
            flights: 7,
            controllers: vec![autopilot::ControllerKind::Apid],
            ranges: DrawRanges {
                mass_inertia_levels: vec![0.25],
                motor_spread: 0.0,
                winds: vec![WindChoice::None, WindChoice::Dryden],
                noise_levels: vec![0.0, 1.0],
            },
            paper_perturbation: true,
            scenario: "paper-circle".into(),
            plant: crate::paper::PlantChoice::Mambo,
            params: "table4".into(),
            duration_s: 2.0,
            fail_rms_m: 0.25,
            stack: crate::campaign::Stack::Harness,
        };
        let c = crate::campaign::tests::campaign(spec);
        let base = table4();
        let on = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| cost(&c, &base))
        };
        let one = on(1);
        assert!(one.is_finite() && one > 0.0);
        assert_eq!(one.to_bits(), on(3).to_bits());
        assert_eq!(one.to_bits(), on(2).to_bits());
    }

    #[test]
    fn multipliers_scale_the_learning_rates_and_sliding_constants_of_their_group_only() {
        let base = table4();
        let t = apply(&base, &[1.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 2.0]);
        let (b, c) = (&base.apid.channels, &t.apid.channels);
        assert_eq!(c.x.beta_p, 2.0 * b.x.beta_p);
        assert_eq!(c.y.beta_d, 2.0 * b.y.beta_d);
        assert_eq!(c.x.k1, b.x.k1);
        assert_eq!(c.z.k2, 0.5 * b.z.k2);
        assert_eq!(c.z.beta_i, b.z.beta_i);
        assert_eq!(c.yaw.k1, 4.0 * b.yaw.k1);
        assert_eq!(c.roll, b.roll);
        assert_eq!(c.x.eta_r, b.x.eta_r);
        assert_eq!(t.sta, base.sta);
        // Clamped to the box.
        let big = apply(&base, &[100.0]);
        assert_eq!(big.apid.channels.x.beta_p, 16.0 * b.x.beta_p);
    }
}
