//! `rally exp timing` (thesis ch. 5.6): when to commit, per ball. Throws
//! from the launcher's distribution are tracked at 120 Hz with a noisy tracker and
//! filtered by the EKF; each timing rule commits at its moment with T = the predicted
//! time to go, the policy's mean stroke for that predicted state is played, and the true
//! ball meets it at the planned instant (the learner's kinematic contact model). Hit
//! rate and cost per rule and tracker noise, all rules on the very same tracks.

use std::path::PathBuf;

use anyhow::anyhow;
use nalgebra::Vector3;
use rally_core::ball::FlightModel;
use rally_core::ball::throw::state_at;
use rally_core::estimation::evaluation::{
    Commit, TrackedThrow, first_commit, simulate_tracked_throw,
};
use rally_core::estimation::{CrossingPredictor, EstimatorConfig};
use rally_core::hitting::{HittingTask, Incoming, Timing, context};
use rally_core::policy::GaussianPolicy;
use rally_core::tracking::TrackerNoise;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

use crate::learning;
use crate::report;
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_learner::config::LearnConfig;
use rally_program::failure::Failure;
use rally_program::progress;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The hitting policy (from `rally learn`).
    #[arg(long)]
    policy: PathBuf,
    /// The learner's config (the task, the sim's throws and ball).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value_t = 1000)]
    throws: usize,
    /// Tracker noise per axis, m.
    #[arg(long, value_delimiter = ',', default_values_t = [0.001, 0.003, 0.01, 0.02])]
    noises: Vec<f64>,
    /// The confident rule's σ targets, m.
    #[arg(long, value_delimiter = ',', default_values_t = [0.005, 0.01])]
    sigmas: Vec<f64>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    output: learning::OutputArgs,
}

/// One rule at one noise level.
#[derive(Clone, Debug, Serialize)]
struct Row {
    timing: String,
    noise: f64,
    throws: usize,
    /// Balls committed to (the rest were tracked too late or lost).
    committed: usize,
    hit_rate: f64,
    mean_cost: f64,
    /// Mean T at the commit, s.
    mean_horizon: f64,
    /// Mean distance of the predicted crossing from the true one in the plane, m.
    mean_prediction_error: f64,
    /// Mean predicted σ (the larger of y and z) at the commit, m.
    mean_predicted_sigma: f64,
}

/// What one rule did with one throw.
#[derive(Clone, Copy, Debug, Default)]
struct Outcome {
    committed: bool,
    hit: bool,
    cost: f64,
    horizon: f64,
    error: f64,
    sigma: f64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    if let Some(bad) = args.noises.iter().find(|n| !(**n >= 0.0 && n.is_finite())) {
        return Err(Failure::BadInput(anyhow!(
            "--noises must be ≥ 0: got {bad}"
        )));
    }
    let config = LearnConfig::load(args.config.as_deref())?;
    let task = rally_learner::task(&config)?;
    let policy: GaussianPolicy = rally_program::policy_file::read(&args.policy)?;
    let range = config.task.horizon;
    let mut timings = vec![
        Timing::Fixed { horizon: range[0] },
        Timing::Fixed { horizon: range[1] },
        Timing::Drawn,
    ];
    timings.extend(args.sigmas.iter().map(|&sigma| Timing::Confident { sigma }));
    for timing in &timings {
        timing
            .validate("--sigmas", range)
            .map_err(Failure::bad_input)?;
    }
    let world = task.world().clone();
    let model = FlightModel::new(world.gravity);
    let bar = progress::bar(
        (args.noises.len() * args.throws) as u64,
        args.output.quiet,
        "timing",
    );
    let mut rows = Vec::new();
    for &noise in &args.noises {
        // Gaussian noise alone: the default tracker drops and jumps nothing.
        let tracker = TrackerNoise {
            sigma: noise,
            ..TrackerNoise::default()
        };
        let mut estimator = EstimatorConfig {
            measurement_sigma: noise.max(1e-4),
            ..EstimatorConfig::rally()
        };
        estimator.drag_prior.mean = world.ball.drag;
        let outcomes: Vec<Vec<Outcome>> = (0..args.throws)
            .into_par_iter()
            .map(|i| {
                let mut rng = StdRng::seed_from_u64(args.seed * 1_000_003 + i as u64);
                let throw = simulate_tracked_throw(
                    &model,
                    world.ball.drag,
                    &world.throws,
                    &tracker,
                    &mut rng,
                );
                let drawn = rng.random_range(range[0]..=range[1]);
                bar.inc(1);
                timings
                    .iter()
                    .map(|t| play(&task, &policy, &estimator, &model, &throw, t, drawn))
                    .collect()
            })
            .collect();
        for (k, timing) in timings.iter().enumerate() {
            rows.push(summarise(timing, noise, outcomes.iter().map(|o| o[k])));
        }
    }
    bar.finish_and_clear();
    report::publish(
        &args.output,
        || learning::print_json_lines(&rows),
        || print_table(&rows),
        |folder| {
            learning::write_csv(&folder.join("timing.csv"), rows.iter())?;
            figure(&folder.join("timing.png"), &rows)
        },
    )
}

/// One throw under one rule: the EKF takes the observations in order; after each, the
/// rule may commit, with T the predicted time to the crossing.
fn play(
    task: &HittingTask,
    policy: &GaussianPolicy,
    estimator: &EstimatorConfig,
    model: &FlightModel,
    throw: &TrackedThrow,
    timing: &Timing,
    drawn: f64,
) -> Outcome {
    let world = task.world();
    let (range, plane_x) = (world.task.horizon, world.throws.plane_x);
    // Tracked too late (the stroke cannot start in time) or never committed: no stroke.
    let Some(commit) = first_commit(
        estimator,
        &throw.observations,
        plane_x,
        range,
        timing,
        drawn,
    ) else {
        return Outcome::default();
    };
    let Commit {
        estimate,
        crossing,
        to_go,
        sigma,
    } = commit;
    // The crossing's σ in the plane, with its covariance, if the rule did not ask.
    let sigma = sigma
        .unwrap_or_else(|| CrossingPredictor::new(estimator).hitting_sigma(&estimate, plane_x));
    let [x, y, _] = world.task.target;
    let s = context(&crossing, to_go, [x, y]);
    let theta = policy.mean_of(&s);
    // The true ball at the instant the stroke was planned to meet it.
    let truth = state_at(model, &throw.throw, crossing.time);
    let ball = Incoming {
        position: Vector3::new(truth[0], truth[1], truth[2]),
        velocity: Vector3::new(truth[3], truth[4], truth[5]),
        spin: throw.throw.spin,
    };
    let stroke = task.evaluate_against(&s, &theta, &ball);
    let error = ((crossing.position.y - throw.crossing.position.y).powi(2)
        + (crossing.position.z - throw.crossing.position.z).powi(2))
    .sqrt();
    Outcome {
        committed: true,
        hit: stroke.hit(),
        cost: stroke.cost,
        horizon: to_go,
        error,
        sigma,
    }
}

fn summarise(timing: &Timing, noise: f64, outcomes: impl Iterator<Item = Outcome>) -> Row {
    let outcomes: Vec<Outcome> = outcomes.collect();
    let committed: Vec<&Outcome> = outcomes.iter().filter(|o| o.committed).collect();
    let n = committed.len().max(1) as f64;
    let mean = |f: fn(&Outcome) -> f64| committed.iter().map(|o| f(o)).sum::<f64>() / n;
    Row {
        timing: name(timing),
        noise,
        throws: outcomes.len(),
        committed: committed.len(),
        hit_rate: outcomes.iter().filter(|o| o.hit).count() as f64 / outcomes.len().max(1) as f64,
        mean_cost: mean(|o| o.cost),
        mean_horizon: mean(|o| o.horizon),
        mean_prediction_error: mean(|o| o.error),
        mean_predicted_sigma: mean(|o| o.sigma),
    }
}

fn name(timing: &Timing) -> String {
    match timing {
        Timing::Drawn => "drawn".into(),
        Timing::Fixed { horizon } => format!("fixed {horizon} s"),
        Timing::Confident { sigma } => format!("confident σ ≤ {} mm", sigma * 1e3),
    }
}

fn print_table(rows: &[Row]) {
    rally_program::outln!(
        "{:>24} {:>8} {:>9} {:>8} {:>8} {:>7} {:>10} {:>9}",
        "timing",
        "noise mm",
        "committed",
        "hits %",
        "cost",
        "T s",
        "error mm",
        "σ mm"
    );
    for r in rows {
        rally_program::outln!(
            "{:>24} {:>8.1} {:>9} {:>8.1} {:>8.2} {:>7.3} {:>10.1} {:>9.1}",
            r.timing,
            r.noise * 1e3,
            r.committed,
            100.0 * r.hit_rate,
            r.mean_cost,
            r.mean_horizon,
            r.mean_prediction_error * 1e3,
            r.mean_predicted_sigma * 1e3
        );
    }
}

/// Hit rate against tracker noise, one line per rule.
fn figure(path: &std::path::Path, rows: &[Row]) -> Result<(), Failure> {
    let mut names: Vec<&str> = rows.iter().map(|r| r.timing.as_str()).collect();
    names.sort();
    names.dedup();
    let series: Vec<Series> = names
        .iter()
        .map(|&name| Series {
            name: name.to_owned(),
            points: rows
                .iter()
                .filter(|r| r.timing == name)
                .map(|r| (r.noise * 1e3, 100.0 * r.hit_rate))
                .collect(),
        })
        .collect();
    plot::lines(
        path,
        &Chart {
            title: "When to commit: hit rate against tracker noise (same tracks for every rule)",
            x_label: "tracker noise per axis, mm",
            y_label: "hit rate, %",
            x_scale: Scale::Linear,
        },
        &series,
    )
    .map_err(Failure::failed)
}
