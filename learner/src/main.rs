//! `rally-learn` (run as `rally learn`): learns the hitting policy on the fast kinematic
//! task (thesis ch. 5.3), or online from the episodes the running rallyd plays.

use std::process::ExitCode;

use clap::Parser;
use rally_cli::program;

/// Learn the hitting policy on the fast kinematic task (thesis ch. 5.3), or with
/// `--online` from rallyd's episodes.
#[derive(Debug, Parser)]
#[command(name = "rally-learn", bin_name = "rally learn", version)]
struct Cli {
    #[command(flatten)]
    args: rally_learner::Args,
}

fn main() -> ExitCode {
    program::main(|cli: Cli| rally_learner::run(&cli.args))
}
