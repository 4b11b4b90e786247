//! `rally`: the operator CLI.

mod cli;
mod config;
mod demo;
mod exp;
mod failure;
mod learn;
mod live;
mod output;
mod plot;
mod policy_file;
mod predict;
mod progress;
mod promp;
mod track_csv;

use std::process::ExitCode;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};

/// rally — real-time robot badminton on a simulated Barrett WAM.
#[derive(Debug, Parser)]
#[command(name = "rally", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: the whole simulated stack, end to end.
    Demo(demo::Args),
    /// Learn the hitting policy on the fast kinematic task (thesis ch. 5.3).
    Learn(learn::Args),
    /// Predict a recorded track's hitting-plane crossing.
    Predict(predict::Args),
    /// The experiments.
    #[command(subcommand)]
    Exp(exp::Command),
    /// Ask the running sim to throw a ball and report its events.
    Launch(live::launch::Args),
    /// The tracker feed: the sim's ball through a noise model, or a recording replayed.
    Tracker(live::tracker::Args),
    /// Push a hitting policy to rallyd.
    #[command(subcommand)]
    Policy(live::policy::Command),
    /// Where rallyd returns the balls from its next commit on (τ_des, x y on the floor).
    Target(live::target::Args),
    /// rallyd's state, faults, policy version and loop timing.
    Status(live::status::StatusArgs),
    /// rallyd's episode reports, as JSON lines.
    Episodes(live::status::EpisodesArgs),
    /// Movement primitives: demonstrations, fitting, conditioning, figures.
    #[command(subcommand)]
    Promp(promp::Command),
}

fn main() -> ExitCode {
    // A reader that goes away (`rally episodes | head`) ends the command, as it ends any
    // Unix filter, instead of failing every later write.
    // SAFETY: restoring the default disposition of one signal, before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = match Cli::from_arg_matches(&lenient(Cli::command()).get_matches()) {
        Ok(cli) => cli,
        Err(e) => e.exit(),
    };
    let result = match &cli.command {
        Command::Demo(args) => demo::run(args),
        Command::Predict(args) => predict::run(args),
        Command::Learn(args) => learn::run(args),
        Command::Exp(command) => exp::run(command),
        Command::Promp(command) => promp::run(command),
        Command::Launch(args) => live::launch::run(args),
        Command::Tracker(args) => live::tracker::run(args),
        Command::Status(args) => live::status::status(args),
        Command::Policy(command) => live::policy::run(command),
        Command::Target(args) => live::target::run(args),
        Command::Episodes(args) => live::status::episodes(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            crate::errln!("rally: {:#}", failure.error());
            failure.exit_code()
        }
    }
}

/// Every option that takes a value takes one that starts with a minus — joint angles and
/// coordinates are negative half the time: `--q -1.0,0.5` as well as `--q=-1.0,0.5`.
fn lenient(command: clap::Command) -> clap::Command {
    command
        .mut_args(|arg| {
            if arg.get_action().takes_values() && !arg.is_positional() {
                arg.allow_hyphen_values(true)
            } else {
                arg
            }
        })
        .mut_subcommands(lenient)
}
