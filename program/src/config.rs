//! Loading config files named on the command line.

use std::path::Path;

use anyhow::Context;
use rally_core::ball::BallKind;
use rally_core::estimation::EstimatorConfig;

use crate::failure::Failure;

/// The text of the config file named on the command line.
pub fn read(path: &Path) -> Result<String, Failure> {
    crate::read_text(path)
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

/// The ball a command runs with: its drag, and the configs of the stack for it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Ball {
    TableTennis,
    Shuttlecock,
}

impl Ball {
    pub fn kind(self) -> BallKind {
        match self {
            Ball::TableTennis => BallKind::TableTennis,
            Ball::Shuttlecock => BallKind::Shuttlecock,
        }
    }

    /// The true k of thrown balls, 1/m: a table-tennis ball's 0.10–0.13; a
    /// shuttlecock's from its terminal speed of 6.7–7 m/s, k = g/v_t².
    pub fn drag_range(self) -> [f64; 2] {
        match self {
            Ball::TableTennis => [0.10, 0.13],
            Ball::Shuttlecock => [0.20, 0.22],
        }
    }

    /// The config `name` (`sim.toml`, `rallyd.toml`, `learn.toml`) for this ball,
    /// relative to the repository: config/ for table tennis (the programs' defaults),
    /// config/shuttlecock/ for shuttlecocks.
    pub fn config_file(self, name: &str) -> String {
        match self {
            Ball::TableTennis => format!("config/{name}"),
            Ball::Shuttlecock => format!("config/shuttlecock/{name}"),
        }
    }
}
