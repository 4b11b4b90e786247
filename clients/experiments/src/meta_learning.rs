//! `rally exp meta-learning` (thesis ch. 5.5): how many episodes each
//! learner needs to hit. PPO with the thesis's settings, contextual REPS and
//! cost-regularised kernel regression learn the hitting policy on the same kinematic task
//! for the same budget of episodes; every `--eval-every` episodes the policy's mean is
//! played on one fixed set of fresh throws. The thesis's PPO needed 800 × 100 = 80 000
//! episodes for 95 %; the goal here is 95 % within a tenth of that.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::anyhow;
use rally_core::hitting::HittingTask;
use rally_core::policy_search::Trainer;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::learning;
use crate::report;
use crate::sweep::{self, Source};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_learner::config::{AlgorithmName, LearnConfig};
use rally_learner::{default_features, evaluate, fresh_trainer};
use rally_program::failure::Failure;
use rally_program::progress;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The learners, each with its settings from the config.
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [AlgorithmName::Ppo, AlgorithmName::Creps, AlgorithmName::Crkr])]
    algos: Vec<AlgorithmName>,
    /// Episodes each run may play: a tenth of the thesis's PPO run.
    #[arg(long, default_value_t = 8000)]
    episodes: usize,
    /// Episodes per policy update.
    #[arg(long, default_value_t = 100)]
    rollouts: usize,
    /// RFFs of the state per learner, in `--algos` order [default: `rally learn`'s, 800
    /// (the thesis's) but 200 for contextual REPS].
    #[arg(long, value_delimiter = ',')]
    features: Vec<usize>,
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Evaluate the policy's mean every this many episodes.
    #[arg(long, default_value_t = 1000)]
    eval_every: usize,
    /// Fresh throws of each evaluation (the same throws for every run).
    #[arg(long, default_value_t = 500)]
    eval_balls: usize,
    /// The hit rate whose first crossing is reported.
    #[arg(long, default_value_t = 0.95)]
    goal: f64,
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    output: learning::OutputArgs,
    #[command(flatten)]
    pub sweep: sweep::ShardArgs,
}

/// One evaluation of one run.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Point {
    episodes: usize,
    hit_rate: f64,
    mean_cost: f64,
}

/// One run: a learner, a seed, its curve.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Run {
    algo: AlgorithmName,
    seed: u64,
    features: usize,
    episodes: usize,
    /// The policy mean's hit rate after the whole budget.
    hit_rate: f64,
    mean_cost: f64,
    /// The first evaluation at or above the goal, in episodes (None: not within the
    /// budget).
    episodes_to_goal: Option<usize>,
    /// Wall time of the run (the one field a rerun does not repeat).
    seconds: f64,
    curve: Vec<Point>,
}

/// One CSV row of a curve.
#[derive(Serialize)]
struct CurveRow {
    algo: AlgorithmName,
    seed: u64,
    episodes: usize,
    hit_rate: f64,
    mean_cost: f64,
}

/// A run's identity in the sweep: its learner, its features and its seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct RunId {
    algo: AlgorithmName,
    features: usize,
    seed: u64,
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let Self {
            algo,
            features,
            seed,
        } = self;
        write!(f, "learner {algo:?} on {features} features, seed {seed}")
    }
}

pub fn run(args: &Args, source: Source) -> Result<(), Failure> {
    if args.rollouts < 2 || args.episodes < args.rollouts || args.eval_every == 0 {
        return Err(Failure::BadInput(anyhow!(
            "want --rollouts ≥ 2, --episodes ≥ --rollouts and --eval-every ≥ 1"
        )));
    }
    // The learners are compared from nothing, on the thesis's task.
    let config = LearnConfig::load(args.config.as_deref())?.thesis();
    let task = rally_learner::task(&config)?;
    let iterations = args.episodes / args.rollouts;
    let specs = specs(args)?;
    let gathered = sweep::gather_by(
        &source,
        specs,
        |&(algo, features, seed)| RunId {
            algo,
            features,
            seed,
        },
        |r: &Run| RunId {
            algo: r.algo,
            features: r.features,
            seed: r.seed,
        },
        |specs| {
            let bar = progress::bar(
                (specs.len() * iterations) as u64,
                args.output.quiet,
                "meta-learning",
            );
            let runs: Vec<Run> = specs
                .par_iter()
                .map(|&(algo, features, seed)| {
                    learn(args, &config, &task, algo, features, seed, &bar)
                })
                .collect::<Result<_, _>>()?;
            bar.finish_and_clear();
            Ok((runs, ()))
        },
    )?;
    let runs = &gathered.rows;
    report::publish(
        &args.output,
        || gathered.print_json(),
        || print_table(args, runs),
        // One CSV row per point of each run's curve, and the curves' figure.
        |folder| {
            learning::write_csv(
                &folder.join("meta_learning.csv"),
                runs.iter().flat_map(|r| {
                    r.curve.iter().map(|p| CurveRow {
                        algo: r.algo,
                        seed: r.seed,
                        episodes: p.episodes,
                        hit_rate: p.hit_rate,
                        mean_cost: p.mean_cost,
                    })
                }),
            )?;
            figure(&folder.join("meta_learning.png"), args, runs)
        },
    )
}

/// Every run of the comparison: each learner with its feature count, on each seed.
fn specs(args: &Args) -> Result<Vec<(AlgorithmName, usize, u64)>, Failure> {
    if !args.features.is_empty() && args.features.len() != args.algos.len() {
        return Err(Failure::BadInput(anyhow!(
            "--features gives {} counts for {} learners: one per --algos entry",
            args.features.len(),
            args.algos.len()
        )));
    }
    Ok(args
        .algos
        .iter()
        .enumerate()
        .flat_map(|(k, &algo)| {
            let features = args
                .features
                .get(k)
                .copied()
                .unwrap_or(default_features(algo));
            (1..=args.seeds).map(move |seed| (algo, features, seed))
        })
        .collect())
}

/// One learner, one seed, the whole budget, evaluated along the way.
fn learn(
    args: &Args,
    config: &LearnConfig,
    task: &HittingTask,
    algo: AlgorithmName,
    features: usize,
    seed: u64,
    bar: &indicatif::ProgressBar,
) -> Result<Run, Failure> {
    let mut trainer = fresh_trainer(task, config, algo, features, args.rollouts, seed);
    // The same fresh throws for every run and every evaluation.
    let eval_seed = 0xE7A1_5EED;
    let started = Instant::now();
    let mut curve = vec![];
    let mut evaluate_at = |episodes: usize, trainer: &Trainer<HittingTask>| {
        let e = evaluate(task, &trainer.policy, args.eval_balls, eval_seed);
        curve.push(Point {
            episodes,
            hit_rate: e.hit_rate,
            mean_cost: e.mean_cost,
        });
    };
    evaluate_at(0, &trainer);
    let iterations = args.episodes / args.rollouts;
    for iteration in 1..=iterations {
        trainer.step().map_err(|e| {
            Failure::Failed(anyhow!("{algo:?}, seed {seed}, iteration {iteration}: {e}"))
        })?;
        let episodes = iteration * args.rollouts;
        let previous = (iteration - 1) * args.rollouts;
        if episodes / args.eval_every > previous / args.eval_every || iteration == iterations {
            evaluate_at(episodes, &trainer);
        }
        bar.inc(1);
    }
    let seconds = started.elapsed().as_secs_f64();
    let last = *curve.last().expect("evaluated at least at the start");
    Ok(Run {
        algo,
        seed,
        features,
        episodes: iterations * args.rollouts,
        hit_rate: last.hit_rate,
        mean_cost: last.mean_cost,
        episodes_to_goal: curve
            .iter()
            .find(|p| p.hit_rate >= args.goal)
            .map(|p| p.episodes),
        seconds,
        curve,
    })
}

fn print_table(args: &Args, runs: &[Run]) {
    rally_program::outln!(
        "{:>6} {:>9} {:>16} {:>11} {:>14} {:>22} {:>9}",
        "algo",
        "features",
        "hit rate (mean)",
        "worst seed",
        "seeds at goal",
        "episodes to goal",
        "s / run"
    );
    for algo in learners(args, runs) {
        let of: Vec<&Run> = runs.iter().filter(|r| r.algo == algo).collect();
        let (mean, std) = learning::mean_std(of.iter().map(|r| r.hit_rate));
        let worst = of.iter().map(|r| r.hit_rate).fold(f64::INFINITY, f64::min);
        let reached: Vec<usize> = of.iter().filter_map(|r| r.episodes_to_goal).collect();
        let to_goal = if reached.is_empty() {
            "—".to_owned()
        } else {
            format!(
                "{}–{}",
                reached.iter().min().unwrap_or(&0),
                reached.iter().max().unwrap_or(&0)
            )
        };
        rally_program::outln!(
            "{:>6} {:>9} {:>10.1} ± {:>3.1}% {:>10.1}% {:>11}/{:<2} {:>22} {:>9.1}",
            format!("{algo:?}").to_lowercase(),
            of.first().map_or(0, |r| r.features),
            100.0 * mean,
            100.0 * std,
            100.0 * worst,
            of.iter().filter(|r| r.hit_rate >= args.goal).count(),
            of.len(),
            to_goal,
            of.iter().map(|r| r.seconds).sum::<f64>() / of.len().max(1) as f64
        );
    }
    rally_program::outln!(
        "\nhit rate of the policy's mean on {} fresh throws after {} episodes; goal {:.0} % \
         (the thesis's PPO: 95 % after 80 000)",
        args.eval_balls,
        args.episodes,
        100.0 * args.goal
    );
}

/// The learners of `--algos` that have runs here (a shard may hold none of one's).
fn learners<'a>(args: &'a Args, runs: &'a [Run]) -> impl Iterator<Item = AlgorithmName> + 'a {
    let ran = |algo: &AlgorithmName| runs.iter().any(|r| r.algo == *algo);
    args.algos.iter().copied().filter(ran)
}

/// Hit rate against episodes, averaged over seeds, one line per learner, and the goal.
fn figure(path: &std::path::Path, args: &Args, runs: &[Run]) -> Result<(), Failure> {
    let mut series: Vec<Series> = learners(args, runs)
        .map(|algo| {
            let of: Vec<&Run> = runs.iter().filter(|r| r.algo == algo).collect();
            let len = of.iter().map(|r| r.curve.len()).min().unwrap_or(0);
            Series {
                name: format!("{algo:?}").to_lowercase(),
                points: (0..len)
                    .map(|k| {
                        let mean =
                            of.iter().map(|r| r.curve[k].hit_rate).sum::<f64>() / of.len() as f64;
                        (of[0].curve[k].episodes as f64, 100.0 * mean)
                    })
                    .collect(),
            }
        })
        .collect();
    series.push(Series {
        name: format!("goal {:.0} %", 100.0 * args.goal),
        points: vec![
            (0.0, 100.0 * args.goal),
            (args.episodes as f64, 100.0 * args.goal),
        ],
    });
    let chart = Chart {
        title: "Hitting: the policy mean's hit rate against episodes",
        x_label: "episodes",
        y_label: "hit rate, %",
        x_scale: Scale::Linear,
    };
    plot::lines(path, &chart, &series).map_err(Failure::failed)
}
