//! `rally exp`: the experiments, one subcommand each.

pub mod prediction;

use crate::failure::Failure;

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Ball prediction accuracy and robustness of the EKF, the batch fit and the
    /// thesis-tuned filter on simulated throws.
    Prediction(prediction::Args),
}

pub fn run(command: &Command) -> Result<(), Failure> {
    match command {
        Command::Prediction(args) => prediction::run(args),
    }
}
