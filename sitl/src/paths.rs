//! Where the shipped configuration lives: `./config` when run from the repository root,
//! else the `config/` folder of the source tree this binary was built from.

use std::path::{Path, PathBuf};

/// The configuration folder: `explicit` if given, else `./config` if it exists, else the
/// workspace's `config/` (known at build time).
pub fn config_dir(explicit: Option<&Path>) -> PathBuf {
    if let Some(p) = explicit {
        return p.to_path_buf();
    }
    let local = PathBuf::from("config");
    if local.is_dir() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("config")
}
