//! Helpers shared by several test modules.

use rfs::scenario::Scenario;
use std::path::{Path, PathBuf};

/// `config/NAME` of the workspace.
pub fn config(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(name)
}

/// Loads `config/NAME` with `--set`-style overrides.
pub fn load(name: &str, set: &[&str]) -> rfs::Result<Scenario> {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    Scenario::load(&config(name), &set)
}
