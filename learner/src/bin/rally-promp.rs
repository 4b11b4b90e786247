//! `rally-promp` (run as `rally promp`): synthetic demonstrations, fitting a ProMP,
//! conditioning it on a hitting via point, and its figures.

use std::process::ExitCode;

use clap::Parser;
use rally_cli::program;

/// Movement primitives: demonstrations, fitting, conditioning, figures.
#[derive(Debug, Parser)]
#[command(name = "rally-promp", bin_name = "rally promp", version)]
struct Cli {
    #[command(subcommand)]
    command: rally_learner::promp::Command,
}

fn main() -> ExitCode {
    program::main(|cli: Cli| rally_learner::promp::run(&cli.command))
}
