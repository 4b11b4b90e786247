//! Loading config files named on the command line.

use std::path::Path;

use anyhow::Context;
use rally_core::estimation::EstimatorConfig;

use crate::failure::Failure;

/// The text of the config file named on the command line.
pub fn read(path: &Path) -> Result<String, Failure> {
    std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the config {}", path.display()))
        .map_err(Failure::BadInput)
}

/// The estimator config in `path`, or the built-in `rally` preset.
pub fn estimator_config(path: Option<&Path>) -> Result<EstimatorConfig, Failure> {
    let Some(path) = path else {
        return Ok(EstimatorConfig::rally());
    };
    let text = read(path)?;
    EstimatorConfig::from_toml_str(&text)
        .with_context(|| format!("config {}", path.display()))
        .map_err(Failure::BadInput)
}
