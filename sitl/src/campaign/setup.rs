//! Building a campaign from what a user asks for (`sitl campaign`, `sitl tune`): the spec,
//! with the scenario's own flight length unless one is given, and the campaign it flies, with
//! its scenario, plant, parameter set and wind models read from the configuration folder.

use std::path::Path;

use autopilot::ControllerKind;
use config_loader::ConfigError;

use super::draw::DrawRanges;
use super::full::{self, FullStack, Stack};
use super::{Campaign, CampaignError, CampaignSpec};
use crate::paper::{Experiment, PlantChoice, resolve};
use crate::scenarios::Scenario;

/// Why a campaign could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A configuration file is missing or invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A setting is out of range.
    #[error(transparent)]
    Campaign(#[from] CampaignError),
    /// The world file of a full-stack campaign is invalid.
    #[error(transparent)]
    World(#[from] simulator::world::WorldError),
}

/// What a user asks a campaign to fly; [`CampaignRequest::spec`] fills in the rest.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignRequest {
    /// The campaign seed.
    pub seed: u64,
    /// Number of flights.
    pub flights: usize,
    /// The laws, in the order flights cycle through them.
    pub controllers: Vec<ControllerKind>,
    /// The ranges of the draws.
    pub ranges: DrawRanges,
    /// Whether the scenario's §4.2 perturbation acts as well.
    pub paper_perturbation: bool,
    /// The scenario: a name under `<config>/scenarios/`, or a path, kept as given so that
    /// shards flown on other machines compare equal.
    pub scenario: String,
    /// The truth.
    pub plant: PlantChoice,
    /// The parameter set: a name under `<config>/controllers/`, or a path.
    pub params: String,
    /// Simulated length of each flight, s (None: the scenario file's).
    pub duration_s: Option<f64>,
    /// The RMS position error above which a flight that did not diverge failed, m.
    pub fail_rms_m: f64,
    /// What flies (the full stack flies the orbit mission, whatever the scenario).
    pub stack: Stack,
}

impl CampaignRequest {
    /// The spec asked for, reading the scenario file under `config_dir` for its length when
    /// none is given.
    pub fn spec(&self, config_dir: &Path) -> Result<CampaignSpec, ConfigError> {
        if self.stack == Stack::Full {
            return Ok(CampaignSpec {
                seed: self.seed,
                flights: self.flights,
                controllers: self.controllers.clone(),
                ranges: self.ranges.clone(),
                paper_perturbation: self.paper_perturbation,
                scenario: full::FULL_SCENARIO.into(),
                plant: self.plant,
                params: self.params.clone(),
                duration_s: self.duration_s.unwrap_or(full::MISSION_CAP_S),
                fail_rms_m: self.fail_rms_m,
                stack: self.stack,
            });
        }
        let scenario = Scenario::load(&resolve(&config_dir.join("scenarios"), &self.scenario))?;
        Ok(CampaignSpec {
            seed: self.seed,
            flights: self.flights,
            controllers: self.controllers.clone(),
            ranges: self.ranges.clone(),
            paper_perturbation: self.paper_perturbation,
            scenario: self.scenario.clone(),
            plant: self.plant,
            params: self.params.clone(),
            duration_s: self.duration_s.unwrap_or(scenario.duration_s),
            fail_rms_m: self.fail_rms_m,
            stack: self.stack,
        })
    }
}

/// The campaign `spec` flies, with its scenario, plant and parameter set from `config_dir`
/// and the wind models of its world file; the spec's settings are checked.
pub fn load(config_dir: &Path, spec: CampaignSpec) -> Result<Campaign, SetupError> {
    // A full-stack campaign flies the orbit mission, not a scenario: the experiment (nominal
    // model, parameter set) is loaded around the paper circle's file, which it does not fly.
    let scenario = match spec.stack {
        Stack::Harness => spec.scenario.as_str(),
        Stack::Full => "paper-circle",
    };
    let exp = Experiment::load(
        config_dir,
        spec.plant,
        &resolve(&config_dir.join("scenarios"), scenario),
        &resolve(&config_dir.join("controllers"), &spec.params),
    )?;
    let world: simulator::world::WorldFile =
        config_loader::load_toml(&config_dir.join("world").join("mambo.toml"))?;
    Ok(match spec.stack {
        Stack::Harness => Campaign::new(spec, exp, world.wind)?,
        Stack::Full => {
            spec.validate()?;
            Campaign::new_full(spec, exp, world.wind, FullStack::load(config_dir)?)?
        }
    })
}
