//! Shared set-up of the end-to-end tests: the shipped configuration, a fresh output folder
//! per test, and a started SITL pair with a ground station.
//!
//! The tests start the real `simulator` and `autopilot` binaries of the same build (cargo
//! builds them for the `autopilot` and `simulator` packages' own integration tests, into the
//! folder above this test's executable). Run them through `cargo test --workspace`, as the
//! README's test command does; `cargo test -p e2e` alone would use whatever binaries were
//! built last.

use std::path::PathBuf;

use sitl::gcs::Gcs;
use sitl::launcher::{Sitl, SitlOptions, Speed, free_instance};

/// The repository's `config/` folder.
pub fn config_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("config")
}

/// An empty folder for one test's files.
pub fn out_dir(test: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("target")
        .join("e2e")
        .join(test);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

/// Options for a pair at a free instance, `--speed max`, seed `seed`, logs in `dir`.
pub fn options(seed: u64, dir: &std::path::Path) -> SitlOptions {
    let mut o = SitlOptions::new(&config_dir());
    o.instance = free_instance().unwrap_or_else(|e| panic!("{e}"));
    o.speed = Speed::Max;
    o.seed = seed;
    o.sim_log = Some(dir.join("simulator.csv"));
    o.autopilot_log = Some(dir.join("autopilot.csv"));
    o
}

/// A ground station for `o`, with the autopilot told to send to it.
pub fn gcs_for(o: &mut SitlOptions) -> Gcs {
    let gcs = Gcs::bind(0, o.gcs_addr()).unwrap_or_else(|e| panic!("{e}"));
    o.gcs_remote = Some(gcs.local_addr().unwrap_or_else(|e| panic!("{e}")));
    gcs
}

/// Start a pair.
pub fn start(o: SitlOptions) -> Sitl {
    Sitl::start(o).unwrap_or_else(|e| panic!("{e}"))
}
