//! `rally promp`: synthetic demonstrations, fitting a ProMP, conditioning it on a hitting
//! via point, and its figures.

mod condition;
mod demos;
pub mod files;
mod fit;
mod plot;

use rally_program::failure::Failure;

/// Movement primitives: demonstrations, fitting, conditioning, figures.
#[derive(Debug, clap::Parser)]
#[command(name = "rally-promp", bin_name = "rally promp", version)]
pub enum Command {
    /// Write synthetic forehand demonstrations (CSV `t,q1..q7` at 500 Hz).
    Demos(demos::Args),
    /// Learn a ProMP from a folder of demonstrations.
    Fit(fit::Args),
    /// Condition a ProMP on a via point and print its mean trajectory at 500 Hz.
    Condition(condition::Args),
    /// The demonstrations with the ProMP's mean ± 2σ per joint, and the hitting points.
    Plot(plot::Args),
}

pub fn run(command: &Command) -> Result<(), Failure> {
    match command {
        Command::Demos(args) => demos::run(args),
        Command::Fit(args) => fit::run(args),
        Command::Condition(args) => condition::run(args),
        Command::Plot(args) => plot::run(args),
    }
}
