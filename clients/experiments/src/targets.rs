//! `rally exp targets` (thesis ch. 5.6): τ_des in the state, so one
//! hitting policy serves several targets. Two policies learn on the same throws: one
//! with τ_des drawn per episode from a region (and so in its state), one for the
//! region's centre alone. Both then play the same fresh throws for every target of a
//! grid over the region — the first told the target, the second the centre it knows —
//! and each is judged by where its returned balls land. A policy that reads τ_des moves
//! its landings with the target (slope 1 against the target); one that cannot stays put
//! (slope 0).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::anyhow;
use nalgebra::Vector2;
use rally_core::hitting::HittingTask;
use rally_core::policy::GaussianPolicy;
use rayon::prelude::*;
use serde::Serialize;

use crate::learning;
use crate::report;
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_learner::config::{AlgorithmName, LearnConfig};
use rally_learner::{default_features, fresh_trainer, mean_strokes};
use rally_program::args::finite_numbers;
use rally_program::failure::Failure;
use rally_program::progress;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[arg(long, value_enum, default_value_t = AlgorithmName::Ppo)]
    algo: AlgorithmName,
    /// Episodes each policy learns from (the thesis's PPO run: 800 × 100).
    #[arg(long, default_value_t = 80_000)]
    episodes: usize,
    /// Episodes per policy update.
    #[arg(long, default_value_t = 100)]
    rollouts: usize,
    /// The centre of the targets, x and y on the floor, m: within the arm's reach (the
    /// learnt policies return balls 1–2 m; the thesis's 5 m is beyond it).
    #[arg(long, value_parser = finite_numbers::<2>, default_value = "1.5,0", allow_hyphen_values = true)]
    centre: [f64; 2],
    /// τ_des spans centre ± this in x and y, m.
    #[arg(long, value_parser = finite_numbers::<2>, default_value = "0.5,0.5")]
    spread: [f64; 2],
    /// Targets per axis of the evaluation grid.
    #[arg(long, default_value_t = 3)]
    grid: usize,
    /// Fresh throws per target (the same throws for every target and both policies).
    #[arg(long, default_value_t = 500)]
    eval_balls: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long)]
    config: Option<PathBuf>,
    #[command(flatten)]
    output: learning::OutputArgs,
}

/// The fresh throws every target and both policies are played on.
const EVALUATION_SEED: u64 = 0x7A26_E75E;

/// Which of the two policies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
enum Learnt {
    /// τ_des drawn per episode over the region.
    Targets,
    /// The centre alone.
    Centre,
}

/// One policy at one target: a JSON line.
#[derive(Clone, Copy, Debug, Serialize)]
struct Cell {
    policy: Learnt,
    target: [f64; 2],
    hit_rate: f64,
    /// Mean distance of the hit balls' landings from the target, m.
    landing_error: f64,
    /// Where they landed on average, m.
    landing: [f64; 2],
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let (centre, spread) = (args.centre, args.spread);
    if args.rollouts < 2 || args.episodes < args.rollouts || args.grid < 2 {
        return Err(Failure::BadInput(anyhow!(
            "want --rollouts ≥ 2, --episodes ≥ --rollouts and --grid ≥ 2"
        )));
    }
    if spread.iter().any(|s| *s <= 0.0) {
        return Err(Failure::BadInput(anyhow!(
            "--spread {spread:?} must be > 0"
        )));
    }
    // Learnt from nothing, on the thesis's task.
    let base = LearnConfig::load(args.config.as_deref())?.thesis();
    let with_targets = |spread: [f64; 2]| {
        let mut config = base.clone();
        config.task.target[..2].copy_from_slice(&centre);
        config.task.target_spread = spread;
        config
    };
    let configs = [
        (Learnt::Targets, with_targets(spread)),
        (Learnt::Centre, with_targets([0.0, 0.0])),
    ];
    let iterations = args.episodes / args.rollouts;
    let bar = progress::bar(2 * iterations as u64, args.output.quiet, "targets");
    let started = Instant::now();
    let learnt: Vec<(Learnt, HittingTask, GaussianPolicy)> = configs
        .par_iter()
        .map(|(which, config)| {
            let task = rally_learner::task(config)?;
            let policy = learn(args, config, &task, iterations, &bar)?;
            Ok((*which, task, policy))
        })
        .collect::<Result<_, Failure>>()?;
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let targets = grid(centre, spread, args.grid);
    let cells: Vec<Cell> = learnt
        .iter()
        .flat_map(|(which, task, policy)| {
            targets
                .iter()
                .map(|&target| play(task, policy, *which, target, centre, args.eval_balls))
        })
        .collect();
    report::publish(
        &args.output,
        || learning::print_json_lines(&cells),
        || print_table(args, &cells, seconds),
        |folder| {
            learning::write_csv(
                &folder.join("targets.csv"),
                cells.iter().map(|c| Row {
                    policy: c.policy,
                    target_x: c.target[0],
                    target_y: c.target[1],
                    hit_rate: c.hit_rate,
                    landing_error: c.landing_error,
                    landing_x: c.landing[0],
                    landing_y: c.landing[1],
                }),
            )?;
            figure(&folder.join("targets.png"), &targets, &cells)
        },
    )
}

/// One policy learnt on `config`'s task for the whole budget.
fn learn(
    args: &Args,
    config: &LearnConfig,
    task: &HittingTask,
    iterations: usize,
    bar: &indicatif::ProgressBar,
) -> Result<GaussianPolicy, Failure> {
    let features = default_features(args.algo);
    let mut trainer = fresh_trainer(task, config, args.algo, features, args.rollouts, args.seed);
    for iteration in 1..=iterations {
        trainer
            .step()
            .map_err(|e| Failure::Failed(anyhow!("iteration {iteration}: {e}")))?;
        bar.inc(1);
    }
    Ok(trainer.policy)
}

/// `per_axis` × `per_axis` targets evenly over centre ± spread.
fn grid(centre: [f64; 2], spread: [f64; 2], per_axis: usize) -> Vec<[f64; 2]> {
    let at = |axis: usize, k: usize| {
        centre[axis] - spread[axis] + 2.0 * spread[axis] * k as f64 / (per_axis - 1) as f64
    };
    (0..per_axis)
        .flat_map(|i| (0..per_axis).map(move |j| [at(0, i), at(1, j)]))
        .collect()
}

/// The policy's mean on `balls` fresh throws, each to be returned to `target`. The
/// policy that learnt the centre alone is told the centre: it knows no other.
fn play(
    task: &HittingTask,
    policy: &GaussianPolicy,
    which: Learnt,
    target: [f64; 2],
    centre: [f64; 2],
    balls: usize,
) -> Cell {
    let told = match which {
        Learnt::Targets => target,
        Learnt::Centre => centre,
    };
    let landed: Vec<Vector2<f64>> = mean_strokes(task, policy, balls, EVALUATION_SEED, Some(told))
        .into_iter()
        .filter_map(|(_, stroke)| stroke.strike.and(stroke.outcome.landing))
        .map(|at| at.xy())
        .collect();
    let n = landed.len().max(1) as f64;
    let mean = landed.iter().sum::<Vector2<f64>>() / n;
    let goal = Vector2::from(target);
    Cell {
        policy: which,
        target,
        hit_rate: landed.len() as f64 / balls.max(1) as f64,
        landing_error: landed.iter().map(|l| (l - goal).norm()).sum::<f64>() / n,
        landing: [mean.x, mean.y],
    }
}

/// The least-squares slope of the mean landing against the target along `axis`: 1 when
/// the landings follow the target, 0 when they ignore it.
fn slope(cells: &[&Cell], axis: usize) -> f64 {
    let n = cells.len() as f64;
    let mx = cells.iter().map(|c| c.target[axis]).sum::<f64>() / n;
    let my = cells.iter().map(|c| c.landing[axis]).sum::<f64>() / n;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for c in cells {
        sxy += (c.target[axis] - mx) * (c.landing[axis] - my);
        sxx += (c.target[axis] - mx).powi(2);
    }
    sxy / sxx
}

fn print_table(args: &Args, cells: &[Cell], seconds: f64) {
    rally_program::outln!(
        "{:>28} {:>10} {:>15} {:>11} {:>11}",
        "policy",
        "hit rate",
        "landing error",
        "slope in x",
        "slope in y"
    );
    for (which, name) in [
        (Learnt::Targets, "τ_des in the state"),
        (Learnt::Centre, "learnt for the centre alone"),
    ] {
        let of: Vec<&Cell> = cells.iter().filter(|c| c.policy == which).collect();
        let n = of.len().max(1) as f64;
        rally_program::outln!(
            "{name:>28} {:>9.1}% {:>13.2} m {:>11.2} {:>11.2}",
            100.0 * of.iter().map(|c| c.hit_rate).sum::<f64>() / n,
            of.iter().map(|c| c.landing_error).sum::<f64>() / n,
            slope(&of, 0),
            slope(&of, 1),
        );
    }
    rally_program::outln!(
        "\n{:?}, {} episodes each ({seconds:.0} s); targets: a {}×{} grid over ({}, {}) ± ({}, {}) m, \
         {} fresh throws each; slope: of the mean landing against the target (1: follows it)",
        args.algo,
        args.episodes,
        args.grid,
        args.grid,
        args.centre[0],
        args.centre[1],
        args.spread[0],
        args.spread[1],
        args.eval_balls
    );
}

#[derive(Serialize)]
struct Row {
    policy: Learnt,
    target_x: f64,
    target_y: f64,
    hit_rate: f64,
    landing_error: f64,
    landing_x: f64,
    landing_y: f64,
}

/// The targets and, for each policy, the mean landing per target, on the floor.
fn figure(path: &std::path::Path, targets: &[[f64; 2]], cells: &[Cell]) -> Result<(), Failure> {
    let of = |which: Learnt| -> Vec<(f64, f64)> {
        cells
            .iter()
            .filter(|c| c.policy == which)
            .map(|c| (c.landing[0], c.landing[1]))
            .collect()
    };
    plot::scatter_groups(
        path,
        &Chart {
            title: "Where the returned balls land, on average, per target",
            x_label: "x, m",
            y_label: "y, m",
            x_scale: Scale::Linear,
        },
        &[
            Series {
                name: "τ_des".into(),
                points: targets.iter().map(|t| (t[0], t[1])).collect(),
            },
            Series {
                name: "policy with τ_des in its state".into(),
                points: of(Learnt::Targets),
            },
            Series {
                name: "policy learnt for the centre alone".into(),
                points: of(Learnt::Centre),
            },
        ],
    )
    .map_err(Failure::failed)
}
