//! Shared set-up of the closed-loop tests: the shipped configuration.
#![allow(dead_code)]

use std::path::PathBuf;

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
