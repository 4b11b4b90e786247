//! `rally-exp` (run as `rally exp`): the experiments, one subcommand each.

mod gradient_field;
mod learning;
mod meta_learning;
mod portfolio;
mod prediction;
mod report;
mod returns;
mod risk_measures;
mod sweep;
mod targets;
mod timing;
mod toy;
mod toy_contextual;

use std::process::ExitCode;

use clap::Parser;
use rally_program::entry;
use rally_program::failure::Failure;

fn main() -> ExitCode {
    entry::main(|command: Command| run(&command))
}

/// The experiments.
#[derive(Debug, Parser)]
#[command(name = "rally-exp", bin_name = "rally exp", version)]
enum Command {
    /// Ball prediction accuracy and robustness of the EKF, the batch fit and the
    /// thesis-tuned filter on simulated throws.
    Prediction(prediction::Args),
    /// Portfolio management (thesis ch. 4.1): risk-sensitive PG/NPG/PPO over γ, REPS over ε.
    Portfolio(portfolio::Args),
    /// The badminton toy throw (thesis ch. 4.2.2): risk-sensitive NPG over ±γ.
    Toy(toy::Args),
    /// The toy throw from random starts (thesis ch. 4.2.4): risk-sensitive PPO with a
    /// contextual RFF policy over ±γ.
    ToyContextual(toy_contextual::Args),
    /// Where risk-sensitive PG and NPG point (thesis Figs. 3.4 and 4.9), as quiver plots.
    GradientField(gradient_field::Args),
    /// Beyond the thesis (ch. 3.2.2, 6.2.1): variance-bounded and CVaR policy gradients
    /// against their closed forms, the variance bound on the toy throw, and risk-averse
    /// reward-weighted regression.
    RiskMeasures(risk_measures::Args),
    /// When to commit (thesis ch. 5.6): fixed, drawn and covariance-driven horizons T
    /// across tracker noise, on the same tracks.
    Timing(timing::Args),
    /// Sample efficiency on the hitting task (thesis ch. 5.5): PPO, contextual REPS and
    /// cost-regularised kernel regression on one budget of episodes, the policy mean's
    /// hit rate along the way.
    MetaLearning(meta_learning::Args),
    /// τ_des in the state (thesis ch. 5.6): one policy learnt over a region of targets
    /// against one learnt for its centre, judged by where the returned balls land.
    Targets(targets::Args),
    /// Risk on the real task (thesis ch. 3, 5.6): returns learnt at several γ of the
    /// exponential utility, through the EKF's prediction errors at the tracker noise
    /// given — how high, fast, safe and precise each returns the ball.
    Returns(returns::Args),
    /// Joins the JSON lines of a sweep's shards (`--shard I/N`) into the table, JSON
    /// lines and figures the whole sweep gives: give the experiment and its options as
    /// the shards were run, after `--from`.
    Merge(MergeArgs),
}

#[derive(Debug, clap::Args)]
struct MergeArgs {
    /// The shards' `--json` output, one file each.
    #[arg(long, value_delimiter = ',', required = true)]
    from: Vec<std::path::PathBuf>,
    #[command(subcommand)]
    experiment: Sharded,
}

/// The experiments that shard.
#[derive(Debug, clap::Subcommand)]
enum Sharded {
    /// The portfolio sweep, with the options its shards were run with.
    Portfolio(portfolio::Args),
    /// The toy throw's sweep, with the options its shards were run with.
    Toy(toy::Args),
    /// The contextual toy throw's sweep, with the options its shards were run with.
    ToyContextual(toy_contextual::Args),
    /// The learners' sweep on the hitting task, with the options its shards were run
    /// with.
    MetaLearning(meta_learning::Args),
    /// The returns' sweep over noise, γ and seeds, with the options its shards were run
    /// with.
    Returns(returns::Args),
}

impl Sharded {
    fn shard(&self) -> Option<sweep::Shard> {
        match self {
            Sharded::Portfolio(args) => args.sweep.shard,
            Sharded::Toy(args) => args.sweep.shard,
            Sharded::ToyContextual(args) => args.sweep.shard,
            Sharded::MetaLearning(args) => args.sweep.shard,
            Sharded::Returns(args) => args.sweep.shard,
        }
    }
}

fn run(command: &Command) -> Result<(), Failure> {
    match command {
        Command::Prediction(args) => prediction::run(args),
        Command::Portfolio(args) => portfolio::run(args, sweep::Source::Run(args.sweep.shard)),
        Command::Toy(args) => toy::run(args, sweep::Source::Run(args.sweep.shard)),
        Command::ToyContextual(args) => {
            toy_contextual::run(args, sweep::Source::Run(args.sweep.shard))
        }
        Command::GradientField(args) => gradient_field::run(args),
        Command::RiskMeasures(args) => risk_measures::run(args),
        Command::Timing(args) => timing::run(args),
        Command::MetaLearning(args) => {
            meta_learning::run(args, sweep::Source::Run(args.sweep.shard))
        }
        Command::Targets(args) => targets::run(args),
        Command::Returns(args) => returns::run(args, sweep::Source::Run(args.sweep.shard)),
        Command::Merge(merge) => {
            let (shard, from) = (merge.experiment.shard(), sweep::Source::Merge(&merge.from));
            if shard.is_some() {
                return Err(Failure::BadInput(anyhow::anyhow!(
                    "rally exp merge joins all shards: give the experiment's options without \
                     --shard"
                )));
            }
            match &merge.experiment {
                Sharded::Portfolio(args) => portfolio::run(args, from),
                Sharded::Toy(args) => toy::run(args, from),
                Sharded::ToyContextual(args) => toy_contextual::run(args, from),
                Sharded::MetaLearning(args) => meta_learning::run(args, from),
                Sharded::Returns(args) => returns::run(args, from),
            }
        }
    }
}
