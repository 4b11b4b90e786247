//! `rally`: the operator CLI. Its own commands talk to the running stack; the heavier
//! ones are programs of their own, found beside it and run in its place (`rally demo` is
//! `rally-demo`, as `git foo` is `git-foo`), so a user who wants the daemon and the CLI
//! builds no plotting, learning or experiments.

use std::ffi::OsString;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use rally_cli::{live, predict};
use rally_program::entry;

/// rally — real-time robot badminton on a simulated Barrett WAM.
#[derive(Debug, Parser)]
#[command(name = "rally", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: the whole simulated stack, end to end (runs rally-demo).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    Demo(Forwarded),
    /// Learn the hitting policy on the fast kinematic task, or online from rallyd's
    /// episodes (runs rally-learn).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    Learn(Forwarded),
    /// The experiments (runs rally-exp).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    Exp(Forwarded),
    /// Movement primitives: demonstrations, fitting, conditioning, figures (runs
    /// rally-promp).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    Promp(Forwarded),
    /// The tracker feed: the sim's ball through a noise model, a recording replayed, or
    /// OptiTrack (runs rally-tracker).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    Tracker(Forwarded),
    /// The running stack in 3-D, in Rerun: live, or saved to an .rrd file (runs
    /// rally-view).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    View(Forwarded),
    /// Chosen services of this domain to and from other machines, through Zenoh;
    /// commands only from peers that authenticate (runs rally-bridge).
    #[command(disable_help_flag = true, disable_version_flag = true)]
    Bridge(Forwarded),
    /// Predict a recorded track's hitting-plane crossing.
    Predict(predict::Args),
    /// Ask the running sim to throw a ball and report its events.
    Launch(live::launch::Args),
    /// Push a hitting policy to rallyd.
    #[command(subcommand)]
    Policy(live::policy::Command),
    /// Where rallyd returns the balls from its next commit on (τ_des, x y on the floor).
    Target(live::target::Args),
    /// rallyd's state, faults, policy version and loop timing.
    Status(live::status::StatusArgs),
    /// rallyd's episode reports, as JSON lines.
    Episodes(live::status::EpisodesArgs),
}

/// The arguments of a command that is a program of its own, passed on untouched (its
/// own `--help` describes them).
#[derive(Debug, clap::Args)]
struct Forwarded {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    args: Vec<OsString>,
}

fn main() -> ExitCode {
    entry::main(|cli: Cli| match cli.command {
        Command::Demo(f) => entry::exec("rally-demo", &f.args),
        Command::Learn(f) => entry::exec("rally-learn", &f.args),
        Command::Exp(f) => entry::exec("rally-exp", &f.args),
        Command::Promp(f) => entry::exec("rally-promp", &f.args),
        Command::Tracker(f) => entry::exec("rally-tracker", &f.args),
        Command::View(f) => entry::exec("rally-view", &f.args),
        Command::Bridge(f) => entry::exec("rally-bridge", &f.args),
        Command::Predict(args) => predict::run(&args),
        Command::Launch(args) => live::launch::run(&args),
        Command::Status(args) => live::status::status(&args),
        Command::Policy(command) => live::policy::run(&command),
        Command::Target(args) => live::target::run(&args),
        Command::Episodes(args) => live::status::episodes(&args),
    })
}
