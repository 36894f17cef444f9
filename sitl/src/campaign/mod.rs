//! Robustness campaigns (`sitl campaign`): N in-process flights in parallel, each a pure
//! function of (scenario, controller, campaign seed, draw index), over drawn mass and inertia
//! errors, motor gains, winds and estimate errors. Per controller and error level it reports
//! the distribution of ISE and IAE and the fraction that diverged.
//!
//! Flight `i` is flown by `controllers[i % n]` on draw `i / n`, so every law meets the same
//! truths (a paired comparison). A campaign can be split into shards (`--shard k/n`: the
//! flights with `i % n == k − 1`); the shards' flight files merge into the summary the
//! unsharded campaign writes, byte for byte, since each flight is a pure function of its
//! inputs and the summary is computed from the flights sorted by index.

pub mod draw;
pub mod full;
pub mod plant;
pub mod plots;
pub mod setup;

use std::path::Path;

use autopilot::flight::control::mixer::Mixer;
use autopilot::{ControllerConfig, ControllerKind};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use simulator::environment::wind::{GustConfig, WindConfig, WindSection};

use self::draw::{Draw, DrawRanges, WindChoice};
pub use self::full::{FullStack, MissionOutcome, Stack};
use self::plant::{PerturbedMambo, PerturbedPaper};
use crate::harness::{self, PlantSpec, RunResult, RunSpec};
use crate::metrics::AxisValues;
use crate::paper::{Experiment, PlantChoice};

pub use self::setup::{CampaignRequest, SetupError, load};

/// Why a campaign could not run or merge.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// A bad setting.
    #[error("{0}")]
    Invalid(String),
    /// Shards that do not belong together or do not cover the campaign.
    #[error("cannot merge: {0}")]
    Merge(String),
}

/// What a campaign flies: everything its flights depend on (written into every output, and
/// compared when shards merge).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignSpec {
    /// The campaign seed.
    pub seed: u64,
    /// Number of flights.
    pub flights: usize,
    /// The laws, in the order flights cycle through them.
    pub controllers: Vec<ControllerKind>,
    /// The ranges of the draws.
    pub ranges: DrawRanges,
    /// Whether the scenario's §4.2 perturbation (pulses and attitude noise) acts as well.
    pub paper_perturbation: bool,
    /// The scenario's name.
    pub scenario: String,
    /// The truth ("paper" or "mambo" in the files).
    pub plant: PlantChoice,
    /// The parameter set's file name.
    pub params: String,
    /// Simulated length of each flight, s.
    pub duration_s: f64,
    /// A flight that did not diverge still failed when its RMS position error after the
    /// scenario's window start exceeds this, m (e.g. it never left the ground).
    pub fail_rms_m: f64,
    /// What flies: the harness (the default, not written) or the full flight stack.
    #[serde(default, skip_serializing_if = "Stack::is_harness")]
    pub stack: Stack,
}

impl CampaignSpec {
    /// Range checks.
    pub fn validate(&self) -> Result<(), CampaignError> {
        let bad = |m: String| Err(CampaignError::Invalid(m));
        if self.flights == 0 {
            return bad("--flights must be at least 1".into());
        }
        if self.controllers.is_empty() {
            return bad("no controller to fly".into());
        }
        let r = &self.ranges;
        if r.mass_inertia_levels.is_empty() {
            return bad("no mass/inertia level (give e.g. --levels 0.5,1.0)".into());
        }
        if let Some(p) = r
            .mass_inertia_levels
            .iter()
            .find(|p| !(p.is_finite() && (0.0..=1.0).contains(*p)))
        {
            return bad(format!(
                "mass/inertia level {p}: must be a fraction within [0, 1] (1 = ±100 %)"
            ));
        }
        if !(r.motor_spread.is_finite() && (0.0..1.0).contains(&r.motor_spread)) {
            return bad(format!(
                "--motor-spread {}: must be within [0, 1)",
                r.motor_spread
            ));
        }
        if r.winds.is_empty() {
            return bad("no wind to draw from (give e.g. --winds none)".into());
        }
        if r.noise_levels.is_empty()
            || r.noise_levels
                .iter()
                .any(|k| !(k.is_finite() && (0.0..=10.0).contains(k)))
        {
            return bad("--noise-levels: each must be within [0, 10]".into());
        }
        if !(self.fail_rms_m.is_finite() && self.fail_rms_m > 0.0) {
            return bad(format!("--fail-rms {}: must be positive", self.fail_rms_m));
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 3600.0) {
            return bad(format!(
                "--duration {}: must be within (0, 3600] s",
                self.duration_s
            ));
        }
        if self.stack == Stack::Full {
            if self.plant != PlantChoice::Mambo {
                return bad("--stack full flies the Mambo world: --plant must be mambo".into());
            }
            if self.paper_perturbation {
                return bad(
                    "--stack full: the Section 4.2 perturbation is the harness's (give the world's wind with --winds instead)"
                        .into(),
                );
            }
            if r.noise_levels.iter().any(|k| *k != 1.0) {
                return bad(
                    "--stack full: the EKF estimates the state from the world file's sensors, so the harness's estimate-error levels do not apply (leave --noise-levels out, or give 1)"
                        .into(),
                );
            }
        }
        Ok(())
    }

    /// The law and the draw index of flight `i`.
    pub fn flight(&self, i: usize) -> (ControllerKind, usize) {
        let n = self.controllers.len();
        (self.controllers[i % n], i / n)
    }
}

/// A shard `k/n` (1-based k): the flights whose index is `k − 1` modulo `n`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 1..=n.
    pub k: usize,
    /// How many shards.
    pub n: usize,
}

impl Shard {
    /// The whole campaign.
    pub const ALL: Shard = Shard { k: 1, n: 1 };

    /// Whether flight `i` is in this shard.
    pub fn holds(self, i: usize) -> bool {
        i % self.n == self.k - 1
    }
}

impl std::str::FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || format!("--shard `{s}`: expected k/n with 1 <= k <= n, e.g. 2/4");
        let (k, n) = s.split_once('/').ok_or_else(err)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().map_err(|_| err())?,
            n.trim().parse().map_err(|_| err())?,
        );
        if n == 0 || k == 0 || k > n {
            return Err(err());
        }
        Ok(Shard { k, n })
    }
}

/// A flight took off when its truth rose more than this above its starting point, m (a
/// tenth of the paper circle's 1 m altitude); one that never did stayed on the ground.
pub const TAKE_OFF_HEIGHT_M: f64 = 0.1;

/// The outcome of one flight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightRecord {
    /// The flight's index in the campaign.
    pub index: usize,
    /// The law that flew.
    pub controller: ControllerKind,
    /// The truth it flew.
    pub draw: Draw,
    /// Whether a divergence threshold was crossed (the flight then stopped).
    pub diverged: bool,
    /// Simulated time reached, s.
    pub t_end_s: f64,
    /// ∫ e² dt per axis (m² s, rad² s).
    pub ise: AxisValues,
    /// ∫ |e| dt per axis (m s, rad s).
    pub iae: AxisValues,
    /// ISE of x + y + z, m² s.
    pub ise_pos: f64,
    /// IAE of x + y + z, m s.
    pub iae_pos: f64,
    /// RMS 3-D position error after the scenario's window start, m (None when the flight
    /// ended before the window).
    pub rms_position_error_m: Option<f64>,
    /// The largest height the truth rose above its starting point, m (None in flight files
    /// written before it was recorded).
    #[serde(default)]
    pub max_height_m: Option<f64>,
    /// How the mission went (full-stack flights only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionOutcome>,
}

impl FlightRecord {
    /// Whether the flight never took off: its truth never rose more than
    /// [`TAKE_OFF_HEIGHT_M`] above its start (false when the height was not recorded).
    pub fn grounded(&self) -> bool {
        self.max_height_m.is_some_and(|h| h <= TAKE_OFF_HEIGHT_M)
    }
}

/// The flights of one shard (or of the whole campaign), as written to `flights.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightsFile {
    /// What was flown.
    pub campaign: CampaignSpec,
    /// Which part of it.
    pub shard: Shard,
    /// The flights, by index.
    pub flights: Vec<FlightRecord>,
}

/// A campaign ready to fly: the experiment (scenario, plant, parameters, nominal model) and
/// the world's wind models.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// What is flown.
    pub spec: CampaignSpec,
    /// The scenario, nominal plant, parameter set and nominal model.
    pub experiment: Experiment,
    /// The world file's wind section (Dryden and gust parameters).
    pub wind: WindSection,
    /// The world and autopilot configurations of full-stack flights.
    pub full: Option<FullStack>,
}

impl Campaign {
    /// Check `spec` against the experiment.
    pub fn new(
        spec: CampaignSpec,
        experiment: Experiment,
        wind: WindSection,
    ) -> Result<Self, CampaignError> {
        if spec.stack == Stack::Full {
            return Err(CampaignError::Invalid(
                "a full-stack campaign needs the world and autopilot configurations (Campaign::new_full)".into(),
            ));
        }
        Self::build(spec, experiment, wind, None)
    }

    /// A full-stack campaign (`spec.stack` full) flying from the configurations `full`.
    pub fn new_full(
        spec: CampaignSpec,
        experiment: Experiment,
        wind: WindSection,
        full: FullStack,
    ) -> Result<Self, CampaignError> {
        Self::build(spec, experiment, wind, Some(full))
    }

    fn build(
        spec: CampaignSpec,
        experiment: Experiment,
        wind: WindSection,
        full: Option<FullStack>,
    ) -> Result<Self, CampaignError> {
        spec.validate()?;
        let mut experiment = experiment;
        experiment.scenario.duration_s = spec.duration_s;
        Ok(Self {
            spec,
            experiment,
            wind,
            full,
        })
    }

    /// Draw `d` of this campaign.
    pub fn draw(&self, d: usize) -> Draw {
        draw::draw(self.spec.seed, d, &self.spec.ranges)
    }

    pub(crate) fn wind_config(&self, d: &Draw) -> WindConfig {
        match d.wind {
            WindChoice::None => WindConfig::None,
            WindChoice::Dryden => WindConfig::Dryden(self.wind.dryden),
            WindChoice::Gust => {
                let g = self.wind.gust;
                // The configured horizontal amplitude, turned to the drawn heading.
                let h = g.amplitude_m_s[0].hypot(g.amplitude_m_s[1]);
                let (s, c) = d.gust_heading_rad.sin_cos();
                WindConfig::Gust(GustConfig {
                    start_s: d.gust_start_s,
                    amplitude_m_s: [h * c, h * s, g.amplitude_m_s[2]],
                    ..g
                })
            }
        }
    }

    /// The outcome of flight `i` flown with the parameter set `params`: on the full stack
    /// for a full-stack campaign, else by the harness ([`Campaign::fly_with`]).
    pub fn record_with(&self, i: usize, params: &ControllerConfig) -> FlightRecord {
        match (self.spec.stack, &self.full) {
            (Stack::Full, Some(full)) => full::fly(self, full, i, params),
            // `new` refuses a full-stack spec without its configurations.
            _ => self.fly_with(i, params, false).0,
        }
    }

    /// Fly flight `i` by the harness (with its time series when `record_trace`).
    pub fn fly(&self, i: usize, record_trace: bool) -> (FlightRecord, RunResult) {
        self.fly_with(i, &self.experiment.controllers, record_trace)
    }

    /// Fly flight `i` with the parameter set `params` instead of the campaign's.
    pub fn fly_with(
        &self,
        i: usize,
        params: &ControllerConfig,
        record_trace: bool,
    ) -> (FlightRecord, RunResult) {
        let (controller, d) = self.spec.flight(i);
        let draw = self.draw(d);
        let exp = &self.experiment;
        let mut scenario = exp.scenario.clone();
        scenario.seed = draw.flight_seed;
        let spec = RunSpec {
            scenario: &scenario,
            plant: exp.plant,
            controller,
            controller_config: params,
            nominal: exp.nominal,
            perturbed: self.spec.paper_perturbation,
            record_trace,
        };
        let (pos, yaw) = harness::initial_pose(&scenario);
        let run = match exp.plant {
            PlantSpec::Paper(a) => harness::run_on(&spec, PerturbedPaper::new(a, &draw, pos, yaw)),
            PlantSpec::Mambo(a) => harness::run_on(
                &spec,
                PerturbedMambo::new(
                    a,
                    Mixer::new(&exp.nominal),
                    &self.wind_config(&draw),
                    &draw,
                    pos,
                    yaw,
                ),
            ),
        };
        let m = &run.metrics;
        let record = FlightRecord {
            index: i,
            controller,
            draw,
            diverged: run.diverged,
            t_end_s: run.t_end_s,
            ise: m.ise,
            iae: m.iae,
            ise_pos: m.ise.x + m.ise.y + m.ise.z,
            iae_pos: m.iae.x + m.iae.y + m.iae.z,
            rms_position_error_m: Some(m.rms_position_error_m).filter(|v| v.is_finite()),
            max_height_m: Some(run.max_height_m),
            mission: None,
        };
        (record, run)
    }

    /// Fly the flights of `shard` in parallel on rayon's pool, calling `progress` after each.
    pub fn run(&self, shard: Shard, progress: impl Fn() + Sync) -> FlightsFile {
        let indices: Vec<usize> = (0..self.spec.flights).filter(|&i| shard.holds(i)).collect();
        let flights: Vec<FlightRecord> = indices
            .par_iter()
            .map(|&i| {
                let r = self.record_with(i, &self.experiment.controllers);
                progress();
                r
            })
            .collect();
        FlightsFile {
            campaign: self.spec.clone(),
            shard,
            flights,
        }
    }
}

/// The flights of shard files that together make one campaign, by index.
pub fn merge(files: Vec<FlightsFile>) -> Result<FlightsFile, CampaignError> {
    let bad = |m: String| Err(CampaignError::Merge(m));
    let Some(first) = files.first() else {
        return bad("no shard files".into());
    };
    let spec = first.campaign.clone();
    let n = first.shard.n;
    let mut seen_k = vec![false; n];
    for f in &files {
        if f.campaign != spec {
            return bad(format!(
                "shard {}/{} is of another campaign (its settings differ)",
                f.shard.k, f.shard.n
            ));
        }
        if f.shard.n != n {
            return bad(format!(
                "shard {}/{} does not split the campaign into {n}",
                f.shard.k, f.shard.n
            ));
        }
        let Some(slot) = seen_k.get_mut(f.shard.k.wrapping_sub(1)) else {
            return bad(format!("shard {}/{} is out of range", f.shard.k, f.shard.n));
        };
        if *slot {
            return bad(format!("shard {}/{n} given twice", f.shard.k));
        }
        *slot = true;
    }
    if let Some(k) = seen_k.iter().position(|s| !s) {
        return bad(format!("shard {}/{n} is missing", k + 1));
    }
    let mut flights: Vec<FlightRecord> = files.into_iter().flat_map(|f| f.flights).collect();
    flights.sort_by_key(|f| f.index);
    if flights.len() != spec.flights || flights.iter().enumerate().any(|(i, f)| f.index != i) {
        return bad(format!(
            "the shards hold {} flights, not the campaign's {} once each",
            flights.len(),
            spec.flights
        ));
    }
    Ok(FlightsFile {
        campaign: spec,
        shard: Shard::ALL,
        flights,
    })
}

/// Order statistics of a sample (nearest rank).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Distribution {
    /// Smallest.
    pub min: f64,
    /// 25th percentile.
    pub p25: f64,
    /// Median.
    pub median: f64,
    /// 75th percentile.
    pub p75: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Distribution {
    /// Of `values` (None when empty).
    pub fn of(values: &[f64]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Self {
            min: v[0],
            p25: at(0.25),
            median: at(0.5),
            p75: at(0.75),
            p95: at(0.95),
            max: v[v.len() - 1],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        })
    }
}

/// One law at one error level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LawSummary {
    /// The law.
    pub controller: ControllerKind,
    /// Flights flown.
    pub flights: usize,
    /// Of which diverged.
    pub diverged: usize,
    /// diverged / flights.
    pub diverged_fraction: f64,
    /// Flights that diverged, or whose RMS position error after the window start exceeded
    /// the campaign's `fail_rms_m` (or that ended before the window).
    pub failed: usize,
    /// failed / flights.
    pub failed_fraction: f64,
    /// Flights that never took off: the truth never rose more than [`TAKE_OFF_HEIGHT_M`]
    /// above its start (see [`FlightRecord::grounded`]).
    pub grounded: usize,
    /// ISE of x + y + z over the flights that did not diverge (full stack: that flew the
    /// mission to the end), m² s.
    pub ise_pos: Option<Distribution>,
    /// IAE of x + y + z over the same flights, m s.
    pub iae_pos: Option<Distribution>,
    /// The worst of those flights (largest IAE), by index.
    pub worst_flight: Option<usize>,
    /// The first flight that diverged, by index.
    pub first_diverged: Option<usize>,
    /// Full-stack flights: the orbit's radius error RMS over the flights that reached the
    /// circle, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orbit_radius_rms: Option<Distribution>,
    /// Full-stack flights: how many did not fly the mission to the end (finished, landed,
    /// on the circle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missions_unfinished: Option<usize>,
}

/// Every law at one mass/inertia error level.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LevelSummary {
    /// The level p (fraction; 0.5 = ±50 %).
    pub mass_inertia_level: f64,
    /// Per law, in the campaign's order.
    pub laws: Vec<LawSummary>,
    /// The most robust law here: fewest failures (divergences included), then fewest
    /// divergences, then the lowest median IAE.
    pub most_robust: Option<ControllerKind>,
}

/// What `summary.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// What was flown.
    pub campaign: CampaignSpec,
    /// Per mass/inertia error level, in the campaign's order.
    pub levels: Vec<LevelSummary>,
    /// One sentence per level naming the most robust law.
    pub answer: Vec<String>,
}

fn law_summary(
    controller: ControllerKind,
    flights: &[&FlightRecord],
    fail_rms_m: f64,
) -> LawSummary {
    let mine: Vec<&&FlightRecord> = flights
        .iter()
        .filter(|f| f.controller == controller)
        .collect();
    let diverged = mine.iter().filter(|f| f.diverged).count();
    // Full-stack flights count only once they flew the mission to the end: one that never
    // took off has the IAE of its take-off attempt, not of an orbit.
    let ok: Vec<&&FlightRecord> = mine
        .iter()
        .copied()
        .filter(|f| !f.diverged && f.mission.is_none_or(|m| m.completed()))
        .collect();
    let failed = mine
        .iter()
        .filter(|f| f.diverged || f.rms_position_error_m.is_none_or(|e| e > fail_rms_m))
        .count();
    let fraction = |k: usize| {
        if mine.is_empty() {
            0.0
        } else {
            k as f64 / mine.len() as f64
        }
    };
    let ise: Vec<f64> = ok.iter().map(|f| f.ise_pos).collect();
    let iae: Vec<f64> = ok.iter().map(|f| f.iae_pos).collect();
    LawSummary {
        controller,
        flights: mine.len(),
        diverged,
        diverged_fraction: fraction(diverged),
        failed,
        failed_fraction: fraction(failed),
        grounded: mine.iter().filter(|f| f.grounded()).count(),
        ise_pos: Distribution::of(&ise),
        iae_pos: Distribution::of(&iae),
        worst_flight: ok
            .iter()
            .max_by(|a, b| a.iae_pos.total_cmp(&b.iae_pos))
            .map(|f| f.index),
        first_diverged: mine.iter().find(|f| f.diverged).map(|f| f.index),
        orbit_radius_rms: Distribution::of(
            &mine
                .iter()
                .filter_map(|f| f.mission.and_then(|m| m.orbit_radius_rms_m))
                .collect::<Vec<f64>>(),
        ),
        missions_unfinished: mine.iter().any(|f| f.mission.is_some()).then(|| {
            mine.iter()
                .filter(|f| !f.mission.is_some_and(|m| m.completed()))
                .count()
        }),
    }
}

/// The summary of a whole campaign's flights (sorted by index, as [`merge`] returns them).
pub fn summarise(file: &FlightsFile) -> Summary {
    let spec = &file.campaign;
    let mut levels = Vec::new();
    let mut answer = Vec::new();
    for &p in &spec.ranges.mass_inertia_levels {
        if levels
            .iter()
            .any(|l: &LevelSummary| l.mass_inertia_level == p)
        {
            continue;
        }
        let here: Vec<&FlightRecord> = file
            .flights
            .iter()
            .filter(|f| f.draw.mass_inertia_level == p)
            .collect();
        let laws: Vec<LawSummary> = spec
            .controllers
            .iter()
            .map(|&c| law_summary(c, &here, spec.fail_rms_m))
            .collect();
        let most_robust = laws
            .iter()
            .filter(|l| l.flights > 0)
            .min_by(|a, b| {
                let median = |l: &LawSummary| l.iae_pos.map_or(f64::INFINITY, |d| d.median);
                a.failed_fraction
                    .total_cmp(&b.failed_fraction)
                    .then(a.diverged_fraction.total_cmp(&b.diverged_fraction))
                    .then(median(a).total_cmp(&median(b)))
            })
            .map(|l| l.controller);
        if let Some(best) = most_robust.and_then(|c| laws.iter().find(|l| l.controller == c)) {
            answer.push(format!(
                "±{:.0} % mass/inertia error: {} is the most robust ({} of {} flights failed, {} of them diverged; median IAE {:.4} m s)",
                p * 100.0,
                best.controller.name().to_uppercase(),
                best.failed,
                best.flights,
                best.diverged,
                best.iae_pos.map_or(f64::NAN, |d| d.median)
            ));
        }
        levels.push(LevelSummary {
            mass_inertia_level: p,
            laws,
            most_robust,
        });
    }
    Summary {
        campaign: spec.clone(),
        levels,
        answer,
    }
}

/// The summary as a text table.
pub fn format_summary(s: &Summary) -> String {
    use std::fmt::Write as _;
    let c = &s.campaign;
    let mut out = String::new();
    if c.stack == Stack::Full {
        let _ = writeln!(
            out,
            "campaign: {} flights of the {} mission on the full flight stack (EKF, commander, navigator; at most {:.0} s each, params {}), seed {}",
            c.flights, c.scenario, c.duration_s, c.params, c.seed
        );
    } else {
        let _ = writeln!(
            out,
            "campaign: {} flights of {} on the {} plant ({:.0} s each, params {}), seed {}",
            c.flights, c.scenario, c.plant, c.duration_s, c.params, c.seed
        );
    }
    let winds: Vec<&str> = c.ranges.winds.iter().map(|w| w.name()).collect();
    let _ = writeln!(
        out,
        "  failed = diverged, or RMS position error after the transient above {:.2} m; IAE and ISE (x + y + z) over the flights that did not diverge",
        c.fail_rms_m
    );
    let _ = writeln!(
        out,
        "  grounded = never took off: the truth never rose more than {TAKE_OFF_HEIGHT_M:.2} m above its start"
    );
    let _ = writeln!(
        out,
        "  draws: motor gains ±{:.0} %, winds {}, estimate-error levels {:?}{}",
        c.ranges.motor_spread * 100.0,
        winds.join("/"),
        c.ranges.noise_levels,
        if c.paper_perturbation {
            ", with the §4.2 perturbation"
        } else {
            ""
        }
    );
    if c.stack == Stack::Full {
        let _ = writeln!(
            out,
            "  full stack: failed also = mission not flown to the end (finished, landed, on the circle), or orbit radius error RMS above the --fail-rms; IAE and ISE over the missions flown to the end; sensors as the world file"
        );
    }
    for l in &s.levels {
        let _ = writeln!(
            out,
            "mass/inertia ±{:.0} %: {:<6}{:>8}{:>10}{:>10}{:>10}{:>12}{:>12}{:>12}{:>12}{:>12}",
            l.mass_inertia_level * 100.0,
            "law",
            "flights",
            "diverged",
            "failed",
            "grounded",
            "IAE p25",
            "IAE median",
            "IAE p95",
            "ISE median",
            "ISE p95"
        );
        for law in &l.laws {
            let d = |x: Option<Distribution>, f: fn(&Distribution) -> f64| {
                x.map_or("-".to_string(), |d| format!("{:.4}", f(&d)))
            };
            let _ = writeln!(
                out,
                "{:>22}{:<6}{:>8}{:>9.1}%{:>9.1}%{:>10}{:>12}{:>12}{:>12}{:>12}{:>12}",
                "",
                law.controller.name(),
                law.flights,
                law.diverged_fraction * 100.0,
                law.failed_fraction * 100.0,
                law.grounded,
                d(law.iae_pos, |d| d.p25),
                d(law.iae_pos, |d| d.median),
                d(law.iae_pos, |d| d.p95),
                d(law.ise_pos, |d| d.median),
                d(law.ise_pos, |d| d.p95),
            );
            if let (Some(unfinished), r) = (law.missions_unfinished, law.orbit_radius_rms) {
                let mm = |f: fn(&Distribution) -> f64| {
                    r.map_or("-".to_string(), |d| format!("{:.1} mm", f(&d) * 1e3))
                };
                let _ = writeln!(
                    out,
                    "{:>22}{:<6}missions unfinished {unfinished}; orbit radius error RMS median {}, p95 {}, max {}",
                    "",
                    "",
                    mm(|d| d.median),
                    mm(|d| d.p95),
                    mm(|d| d.max)
                );
            }
        }
    }
    for a in &s.answer {
        let _ = writeln!(out, "{a}");
    }
    out
}

/// Write `value` as pretty JSON to `path` (via a temporary file and a rename).
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(std::io::Error::other)?;
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, text + "\n")?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
pub(crate) mod tests;
