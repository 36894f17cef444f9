//! Shared set-up of the closed-loop tests: the shipped configuration.
#![allow(dead_code)]

use std::path::PathBuf;

use autopilot::flight::stack::StackConfig;
use simulator::world::WorldConfig;
use sitl::paper::{Experiment, PlantChoice};

/// The repository's `config/` folder.
pub fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("config")
}

/// The paper-circle experiment on `plant` with the `params` parameter set.
pub fn experiment(plant: PlantChoice, scenario: &str, params: &str) -> Experiment {
    let dir = config_dir();
    Experiment::load(
        &dir,
        plant,
        &dir.join("scenarios").join(format!("{scenario}.toml")),
        &dir.join("controllers").join(format!("{params}.toml")),
    )
    .unwrap_or_else(|e| panic!("shipped config must load: {e}"))
}

/// The shipped world (seed 3) and autopilot configurations, for in-process SITL flights.
pub fn sitl_config() -> (WorldConfig, StackConfig) {
    let root = config_dir();
    let world = WorldConfig::load(&root.join("world/mambo.toml"), 3).expect("world config");
    let stack = StackConfig::load(&root.join("autopilot/mambo.toml")).expect("autopilot config");
    (world, stack)
}
