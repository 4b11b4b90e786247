//! `rally exp returns` (thesis ch. 3 on the real task): what a risk-averse or a
//! risk-seeking return looks like. For each tracker noise the EKF tracks simulated throws
//! and commits as rallyd does; what it gets wrong at the commit (the true ball at the
//! planned hit less the predicted one) is kept as a pool of prediction errors. Every
//! rollout then meets the predicted ball of its state plus one error drawn from the
//! pool, so a stroke pays for the racket it left no margin on. From the contact-aware
//! prior, PPO learns once per γ of the exponential utility (γ > 0 averse, < 0 seeking,
//! 0 neutral); each policy's mean then plays the same fresh throws with the same errors.
//! The thesis expects a cautious return to be a high, slow clear and a bold one a flat,
//! fast drive: the rows say the outgoing speed and elevation, the net clearance, the
//! landing error and its spread.
//!
//! With `--world FILE` the question is asked where it matters: the prior is the model's,
//! but learning and judging play the world unlike it as far as the kinematic task can —
//! the strings' restitution, the ball's drag and the racket's mounting in every stroke,
//! the cameras' offset and latency in every track the EKF commits on, the command delay
//! as the ball the stroke meets that much further along its flight. The motors'
//! stiffness and torque are the simulated arm's alone (`rally demo --world`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::anyhow;
use nalgebra::{Vector2, Vector3};
use rally_core::ball::FlightModel;
use rally_core::ball::throw::state_at;
use rally_core::court::Fate;
use rally_core::estimation::EstimatorConfig;
use rally_core::estimation::evaluation::{first_commit, simulate_tracked_throw};
use rally_core::hitting::{HittingTask, Stroke, Timing, incoming_of};
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Algorithm, Pairing, Task};
use rally_core::risk::Objective;
use rally_core::scene::{WorldConfig, WorldFile};
use rally_core::tracking::TrackerNoise;
use rand::rngs::{SmallRng, StdRng};
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::learning::{self, RunSpec};
use crate::report;
use crate::sweep::{self, Source};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_learner::config::{AlgorithmName, LearnConfig};
use rally_learner::{fresh_policy, mean_actions};
use rally_program::failure::Failure;
use rally_program::progress;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// γ of the exponential utility, one policy each (0: risk-neutral, > 0: averse).
    #[arg(long, value_delimiter = ',', default_values_t = [-1.0, 0.0, 1.0, 10.0], allow_negative_numbers = true)]
    gammas: Vec<f64>,
    /// Tracker noise per axis, m: one pool of prediction errors each.
    #[arg(long, value_delimiter = ',', default_values_t = [0.003, 0.01])]
    noise: Vec<f64>,
    #[arg(long, value_enum, default_value_t = AlgorithmName::Ppo)]
    algo: AlgorithmName,
    /// Policy updates per γ.
    #[arg(long, default_value_t = 200)]
    iterations: usize,
    /// Episodes per update.
    #[arg(long, default_value_t = 100)]
    rollouts: usize,
    /// Random Fourier features of the policies (and of the prior they start from).
    #[arg(long, default_value_t = 1024)]
    features: usize,
    /// The exploration σ of θ the refinement starts with (the prior's fit residual when
    /// smaller).
    #[arg(long, default_value_t = 0.05)]
    sigma: f64,
    /// PPO's Adam step for the refinement (the config's suits learning from nothing; from
    /// the prior it walks the strokes away within a few updates).
    #[arg(long, default_value_t = 2e-5)]
    learning_rate: f64,
    /// Tracked throws per noise level whose prediction errors make the pool.
    #[arg(long, default_value_t = 4000)]
    tracks: usize,
    /// Fresh throws every policy's mean plays (the same for all).
    #[arg(long, default_value_t = 2000)]
    eval_balls: usize,
    /// The seed of the prior's features, the tracked throws and the first learning run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Learning runs per γ, seeded from `--seed` on (the prior and the errors stay).
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    #[arg(long)]
    config: Option<PathBuf>,
    /// A world unlike the model (config/worlds/) to learn and judge in; the prior stays
    /// the model's.
    #[arg(long)]
    world: Option<PathBuf>,
    #[command(flatten)]
    output: learning::OutputArgs,
    #[command(flatten)]
    pub sweep: sweep::ShardArgs,
}

/// The fresh throws (and the errors they meet) every policy is judged on.
const EVALUATION_SEED: u64 = 0x7E7A_0B45;

/// The true ball at the planned hit less the predicted one: position and velocity.
type PredictionError = [f64; 6];

/// The hitting task seen through a tracker: a rollout meets its state's ball plus a
/// prediction error drawn from `errors` (none: the ball exactly as predicted).
struct Tracked<'t> {
    task: &'t HittingTask,
    errors: Vec<PredictionError>,
    /// The world's command delay, s: the racket meets the ball this much later.
    command_delay: f64,
}

impl Tracked<'_> {
    /// The stroke θ plays for the predicted ball of `context`, met by that ball plus an
    /// error drawn with `rng`.
    fn stroke(&self, context: &[f64], theta: &[f64], rng: &mut SmallRng) -> Stroke {
        let mut ball = incoming_of(context);
        if !self.errors.is_empty() {
            let error = &self.errors[rng.random_range(0..self.errors.len())];
            ball.position += Vector3::new(error[0], error[1], error[2]);
            ball.velocity += Vector3::new(error[3], error[4], error[5]);
        }
        ball.position += ball.velocity * self.command_delay;
        self.task.evaluate_against(context, theta, &ball)
    }
}

impl Tracked<'_> {
    /// How many errors the pool holds, and their RMS in position and velocity.
    fn pool_error(&self) -> PoolError {
        let n = self.errors.len().max(1) as f64;
        let rms = |range: std::ops::Range<usize>| {
            let squares = self
                .errors
                .iter()
                .map(|e| e[range.clone()].iter().map(|v| v * v).sum::<f64>());
            (squares.sum::<f64>() / n).sqrt()
        };
        PoolError {
            commits: self.errors.len(),
            position_rms_m: rms(0..3),
            velocity_rms_m_s: rms(3..6),
        }
    }
}

impl Task for Tracked<'_> {
    fn context_dim(&self) -> usize {
        self.task.context_dim()
    }

    fn sample_context(&self, rng: &mut SmallRng, out: &mut [f64]) {
        self.task.sample_context(rng, out);
    }

    fn rollout(&self, context: &[f64], theta: &[f64], rng: &mut SmallRng) -> f64 {
        -self.stroke(context, theta, rng).cost
    }

    fn admissible(&self, context: &[f64], theta: &[f64]) -> bool {
        self.task.admissible(context, theta)
    }
}

/// The prediction errors a noise level makes: on how many tracked throws the EKF
/// committed, and their RMS in position and velocity at the planned hit.
#[derive(Clone, Copy, Debug)]
struct PoolError {
    commits: usize,
    position_rms_m: f64,
    velocity_rms_m_s: f64,
}

/// A tracker noise and the prediction errors it makes.
#[derive(Clone, Copy, Debug)]
struct Level {
    noise: f64,
    prediction: PoolError,
}

/// Which policy a row judges.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Played {
    /// The contact-aware prior every run starts from.
    Prior,
    /// A learning run's policy.
    Learnt,
}

/// One policy at one noise level: a JSON line. A measurement of nothing (no return, no
/// ball over the net) is NaN, `null` in JSON.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Row {
    noise: f64,
    /// The EKF at the hit at this noise: commits, RMS position and velocity error.
    prediction_commits: usize,
    prediction_position_rms_m: f64,
    prediction_velocity_rms_m_s: f64,
    policy: Played,
    /// NaN for the prior.
    #[serde(deserialize_with = "learning::nan_if_null")]
    gamma: f64,
    /// Of the learning run (the prior's: `--seed`).
    seed: u64,
    return_rate: f64,
    hit_rate: f64,
    net_rate: f64,
    /// Of the balls that reached the net's line: the mean and the 10th percentile of
    /// how far they passed above it, m.
    #[serde(deserialize_with = "learning::nan_if_null")]
    clearance_mean_m: f64,
    #[serde(deserialize_with = "learning::nan_if_null")]
    clearance_p10_m: f64,
    /// Of the returns: the mean distance from τ_des and its standard deviation, m.
    #[serde(deserialize_with = "learning::nan_if_null")]
    landing_error_m: f64,
    #[serde(deserialize_with = "learning::nan_if_null")]
    landing_error_sd_m: f64,
    /// Of the returns: the RMS distance of landing − τ_des from its own mean, m.
    #[serde(deserialize_with = "learning::nan_if_null")]
    landing_spread_m: f64,
    /// Of the hits: the ball's speed and its elevation just after the racket.
    speed_m_s: f64,
    elevation_deg: f64,
    mean_cost: f64,
    cost_sd: f64,
    /// The policy's exploration: its mean σ over θ.
    exploration: f64,
}

pub fn run(args: &Args, source: Source) -> Result<(), Failure> {
    check(args)?;
    let objectives = objectives(&args.gammas)?;
    let config = LearnConfig::load(args.config.as_deref())?;
    let task = rally_learner::task(&config)?;
    let departures =
        rally_program::read_parsed_or_default(args.world.as_deref(), WorldFile::from_toml)
            .map_err(|e| Failure::BadInput(e.into()))?
            .world;
    let world_task = task
        .unlike_the_model(&departures)
        .map_err(|e| Failure::BadInput(anyhow!("--world: {e}")))?;
    let mut algorithm = config.algorithm(args.algo)?;
    if let Algorithm::Ppo { learning_rate, .. } = &mut algorithm {
        *learning_rate = args.learning_rate;
    }
    let started = Instant::now();
    let gathered = sweep::gather_by(
        &source,
        items(args, &objectives),
        |item| item.id(args.seed),
        Row::id,
        |items| {
            let prior = fresh_policy(&task, &config, &algorithm, args.features, args.seed)
                .with_max_sigma(args.sigma);
            let world = World {
                task: &world_task,
                departures: &departures,
                model_drag: task.world().ball.drag,
            };
            let rows = play_all(args, &world, &algorithm, &prior, items)?;
            Ok((rows, ()))
        },
    )?;
    let rows = &gathered.rows;
    if !args.output.quiet {
        rally_program::errln!(
            "{} rows in {:.0} s",
            rows.len(),
            started.elapsed().as_secs_f64()
        );
    }
    report::publish(
        &args.output,
        || gathered.print_json(),
        || print_table(args, rows),
        |folder| {
            learning::write_csv(&folder.join("returns.csv"), rows.iter())?;
            figure(&folder.join("returns.png"), args, rows)
        },
    )
}

/// The counts and scales the sweep needs, each named when wrong.
fn check(args: &Args) -> Result<(), Failure> {
    if args.rollouts < 2
        || args.iterations == 0
        || args.features == 0
        || args.eval_balls == 0
        || args.seeds == 0
    {
        return Err(Failure::BadInput(anyhow!(
            "want --rollouts ≥ 2 and --iterations, --features, --eval-balls, --seeds ≥ 1"
        )));
    }
    if !(args.learning_rate > 0.0 && args.learning_rate.is_finite()) {
        return Err(Failure::BadInput(anyhow!(
            "--learning-rate must be > 0: got {}",
            args.learning_rate
        )));
    }
    if !(args.sigma > 0.0 && args.sigma.is_finite()) {
        return Err(Failure::BadInput(anyhow!(
            "--sigma must be > 0: got {}",
            args.sigma
        )));
    }
    if let Some(bad) = args.noise.iter().find(|n| !(**n >= 0.0 && n.is_finite())) {
        return Err(Failure::BadInput(anyhow!("--noise must be ≥ 0: got {bad}")));
    }
    Ok(())
}

/// Each γ's objective: risk-neutral at 0, exponential otherwise.
fn objectives(gammas: &[f64]) -> Result<Vec<Objective>, Failure> {
    gammas
        .iter()
        .map(|&gamma| {
            if !gamma.is_finite() {
                return Err(Failure::BadInput(anyhow!(
                    "--gammas must be finite: got {gamma}"
                )));
            }
            let objective = if gamma == 0.0 {
                Objective::Neutral
            } else {
                Objective::Exponential { gamma }
            };
            objective
                .validate()
                .map(|()| objective)
                .map_err(|e| Failure::BadInput(anyhow!("--gammas {gamma}: {e}")))
        })
        .collect()
}

/// The sweep's rows in their order: per noise level the prior, then each γ's runs.
fn items(args: &Args, objectives: &[Objective]) -> Vec<Item> {
    args.noise
        .iter()
        .flat_map(|&noise| {
            let runs = args
                .gammas
                .iter()
                .zip(objectives)
                .flat_map(move |(&gamma, &objective)| {
                    (0..args.seeds).map(move |k| Item {
                        noise,
                        run: Some(Run {
                            gamma,
                            objective,
                            seed: args.seed + k,
                        }),
                    })
                });
            std::iter::once(Item { noise, run: None }).chain(runs)
        })
        .collect()
}

/// A row of the sweep: the prior (`run` None) or one learning run, at a noise level.
#[derive(Clone, Copy, Debug)]
struct Item {
    noise: f64,
    run: Option<Run>,
}

#[derive(Clone, Copy, Debug)]
struct Run {
    gamma: f64,
    objective: Objective,
    seed: u64,
}

/// A row's identity in the sweep: its noise level, and the prior or a run's γ and seed
/// (the values by their bits, as the rows' own are compared).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct RowId {
    noise: u64,
    gamma: Option<u64>,
    seed: u64,
}

impl std::fmt::Display for RowId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let noise = f64::from_bits(self.noise);
        match self.gamma {
            None => write!(f, "noise {noise} m, the prior (seed {})", self.seed),
            Some(gamma) => {
                let gamma = f64::from_bits(gamma);
                write!(f, "noise {noise} m, γ {gamma}, seed {}", self.seed)
            }
        }
    }
}

impl Item {
    /// Its id; the prior's seed is `--seed`.
    fn id(&self, prior_seed: u64) -> RowId {
        RowId {
            noise: self.noise.to_bits(),
            gamma: self.run.map(|r| r.gamma.to_bits()),
            seed: self.run.map_or(prior_seed, |r| r.seed),
        }
    }
}

impl Row {
    fn id(&self) -> RowId {
        RowId {
            noise: self.noise.to_bits(),
            gamma: (self.policy == Played::Learnt).then_some(self.gamma.to_bits()),
            seed: self.seed,
        }
    }
}

/// The rows of `items` (all of the sweep's, or a shard's), in their order: per noise
/// level among them the EKF's errors on tracked throws, the runs learnt from the prior
/// through them, and every policy judged.
fn play_all(
    args: &Args,
    world: &World,
    algorithm: &Algorithm,
    prior: &GaussianPolicy,
    items: &[Item],
) -> Result<Vec<Row>, Failure> {
    let levels: Vec<f64> = args
        .noise
        .iter()
        .copied()
        .filter(|&noise| items.iter().any(|i| i.noise == noise))
        .collect();
    let runs = items.iter().filter(|i| i.run.is_some()).count();
    let bar = progress::bar(
        (levels.len() * args.tracks + runs * args.iterations) as u64,
        args.output.quiet,
        "returns",
    );
    let mut rows = Vec::with_capacity(items.len());
    for noise in levels {
        let tracked = tracked_at(world, noise, args, &bar)?;
        let level = Level {
            noise,
            prediction: tracked.pool_error(),
        };
        let here: Vec<&Item> = items.iter().filter(|i| i.noise == noise).collect();
        let specs: Vec<RunSpec> = here
            .iter()
            .filter_map(|i| i.run)
            .map(|run| RunSpec {
                algorithm: *algorithm,
                objective: run.objective,
                seed: run.seed,
                iterations: args.iterations,
                episodes: args.rollouts,
                pairing: Pairing::Mirrored,
            })
            .collect();
        let mut learnt = learning::run_all(&tracked, &specs, |_| prior.clone(), &bar)?.into_iter();
        for item in here {
            let (policy, played, gamma, seed) = match item.run {
                None => (prior.clone(), Played::Prior, f64::NAN, args.seed),
                Some(run) => {
                    let outcome = learnt.next().expect("one outcome per run");
                    (outcome.policy, Played::Learnt, run.gamma, run.seed)
                }
            };
            rows.push(judge(
                &tracked,
                &policy,
                level,
                played,
                gamma,
                seed,
                args.eval_balls,
            ));
        }
    }
    bar.finish_and_clear();
    Ok(rows)
}

/// The task as the tracker sees it at `noise` m: the EKF's crossing errors over
/// `args.tracks` throws (at least half of them committed on), and the command delay.
fn tracked_at<'w>(
    world: &World<'w>,
    noise: f64,
    args: &Args,
    bar: &indicatif::ProgressBar,
) -> Result<Tracked<'w>, Failure> {
    let tracked = Tracked {
        task: world.task,
        errors: prediction_errors(world, noise, args.tracks, args.seed, bar),
        command_delay: world.departures.command_delay_ms * 1e-3,
    };
    if noise > 0.0 && tracked.errors.len() < args.tracks / 2 {
        return Err(Failure::Failed(anyhow!(
            "at noise {noise} m the EKF committed on only {} of {} tracked throws",
            tracked.errors.len(),
            args.tracks
        )));
    }
    Ok(tracked)
}

/// The world the learners learn in and are judged in.
struct World<'w> {
    task: &'w HittingTask,
    departures: &'w WorldConfig,
    /// The drag the model believes: the EKF's prior.
    model_drag: f64,
}

/// The EKF's prediction errors at the commit on `count` tracked throws at `noise`: the
/// filter and the commit rule rallyd runs by default, the drag prior at the model's,
/// the observations as the world's cameras give them (offset, stamped early).
fn prediction_errors(
    world_of: &World,
    noise: f64,
    count: usize,
    seed: u64,
    bar: &indicatif::ProgressBar,
) -> Vec<PredictionError> {
    if noise == 0.0 {
        bar.inc(count as u64);
        return Vec::new();
    }
    let world = world_of.task.world();
    let model = FlightModel::new(world.gravity);
    let cameras = world_of.departures;
    let offset = nalgebra::Vector3::from(cameras.tracker_offset_m);
    let early = cameras.tracker_delay_ms * 1e-3;
    // Gaussian noise alone: the default tracker drops and jumps nothing.
    let tracker = TrackerNoise {
        sigma: noise,
        ..TrackerNoise::default()
    };
    let mut estimator = EstimatorConfig {
        measurement_sigma: noise,
        ..EstimatorConfig::rally()
    };
    estimator.drag_prior.mean = world_of.model_drag;
    let (range, plane_x) = (world.task.horizon, world.throws.plane_x);
    let timing = Timing::Confident { sigma: 0.04 };
    (0..count)
        .into_par_iter()
        .filter_map(|i| {
            let mut rng = StdRng::seed_from_u64(seed * 1_000_003 + i as u64);
            let throw =
                simulate_tracked_throw(&model, world.ball.drag, &world.throws, &tracker, &mut rng);
            bar.inc(1);
            let observations: Vec<_> = throw
                .observations
                .iter()
                .map(|o| rally_core::tracking::Observation::new(o.t - early, o.position + offset))
                .collect();
            let observations = &observations;
            let commit = first_commit(&estimator, observations, plane_x, range, &timing, range[0])?;
            let truth = state_at(&model, &throw.throw, commit.crossing.time);
            let (p, v) = (commit.crossing.position, commit.crossing.velocity);
            let predicted = [p.x, p.y, p.z, v.x, v.y, v.z];
            Some(std::array::from_fn(|k| truth[k] - predicted[k]))
        })
        .collect()
}

/// `policy`'s mean on `balls` fresh throws, each meeting a prediction error.
fn judge(
    tracked: &Tracked,
    policy: &GaussianPolicy,
    level: Level,
    played: Played,
    gamma: f64,
    seed: u64,
    balls: usize,
) -> Row {
    let Level { noise, prediction } = level;
    let strokes = mean_actions(
        policy,
        balls,
        EVALUATION_SEED,
        |rng, context| tracked.sample_context(rng, context),
        |context, theta, rng| tracked.stroke(context, theta, rng),
    );
    let n = balls as f64;
    let share =
        |f: &dyn Fn(&Stroke) -> bool| strokes.iter().filter(|(_, s)| f(s)).count() as f64 / n;
    let mut clearances: Vec<f64> = strokes
        .iter()
        .filter_map(|(_, s)| s.judged.map(|j| j.clearance))
        .filter(|c| c.is_finite())
        .collect();
    clearances.sort_by(f64::total_cmp);
    let offsets: Vec<Vector2<f64>> = strokes
        .iter()
        .filter(|(_, s)| s.returned())
        .filter_map(|(c, s)| {
            let target = tracked.task.target_of(c);
            s.outcome.landing.map(|at| (at - target).xy())
        })
        .collect();
    let errors: Vec<f64> = offsets.iter().map(|d| d.norm()).collect();
    let (error, error_variance) = learning::mean_variance(&errors);
    let centre = offsets.iter().sum::<Vector2<f64>>() / offsets.len().max(1) as f64;
    let spread = learning::mean_variance(
        &offsets
            .iter()
            .map(|d| (d - centre).norm())
            .collect::<Vec<_>>(),
    );
    let outgoing: Vec<(f64, f64)> = strokes
        .iter()
        .filter_map(|(_, s)| s.strike)
        .map(|s| {
            let v = s.velocity;
            (v.norm(), v.z.atan2(v.xy().norm()).to_degrees())
        })
        .collect();
    let costs: Vec<f64> = strokes.iter().map(|(_, s)| s.cost).collect();
    let (mean_cost, cost_variance) = learning::mean_variance(&costs);
    let nan_if_none = |values: &[f64], v: f64| if values.is_empty() { f64::NAN } else { v };
    Row {
        noise,
        prediction_commits: prediction.commits,
        prediction_position_rms_m: prediction.position_rms_m,
        prediction_velocity_rms_m_s: prediction.velocity_rms_m_s,
        policy: played,
        gamma,
        seed,
        return_rate: share(&|s| s.returned()),
        hit_rate: share(&|s| s.hit()),
        net_rate: share(&|s| s.judged.is_some_and(|j| j.fate == Fate::Net)),
        clearance_mean_m: nan_if_none(&clearances, learning::mean_variance(&clearances).0),
        clearance_p10_m: clearances
            .get(clearances.len() / 10)
            .copied()
            .unwrap_or(f64::NAN),
        landing_error_m: nan_if_none(&errors, error),
        landing_error_sd_m: nan_if_none(&errors, error_variance.sqrt()),
        landing_spread_m: nan_if_none(&errors, (spread.0.powi(2) + spread.1).sqrt()),
        speed_m_s: outgoing.iter().map(|o| o.0).sum::<f64>() / outgoing.len().max(1) as f64,
        elevation_deg: outgoing.iter().map(|o| o.1).sum::<f64>() / outgoing.len().max(1) as f64,
        mean_cost,
        cost_sd: cost_variance.sqrt(),
        exploration: policy.sigma().mean(),
    }
}

fn print_table(args: &Args, rows: &[Row]) {
    rally_program::outln!(
        "{:>8} {:>8} {:>9} {:>7} {:>7} {:>13} {:>15} {:>9} {:>8} {:>7} {:>11} {:>6}",
        "noise",
        "γ",
        "returned",
        "net",
        "hit",
        "clearance",
        "landing error",
        "spread",
        "speed",
        "elev.",
        "cost",
        "σ"
    );
    for r in rows {
        if r.gamma.is_nan() {
            rally_program::outln!(
                "{:>6.0}mm   EKF at the hit: {:.1} mm, {:.2} m/s RMS ({} commits)",
                r.noise * 1e3,
                r.prediction_position_rms_m * 1e3,
                r.prediction_velocity_rms_m_s,
                r.prediction_commits
            );
        }
        let gamma = match (r.gamma.is_nan(), args.seeds > 1) {
            (true, _) => "prior".to_string(),
            (false, false) => format!("{}", r.gamma),
            (false, true) => format!("{} s{}", r.gamma, r.seed),
        };
        rally_program::outln!(
            "{:>6.0}mm {gamma:>8} {:>8.1}% {:>6.1}% {:>6.1}% {:>6.2} ({:>4.2}) {:>8.2} ± {:>4.2} {:>7.2} m {:>4.1} m/s {:>5.1}° {:>5.2}±{:<5.2} {:>6.3}",
            r.noise * 1e3,
            100.0 * r.return_rate,
            100.0 * r.net_rate,
            100.0 * r.hit_rate,
            r.clearance_mean_m,
            r.clearance_p10_m,
            r.landing_error_m,
            r.landing_error_sd_m,
            r.landing_spread_m,
            r.speed_m_s,
            r.elevation_deg,
            r.mean_cost,
            r.cost_sd,
            r.exploration,
        );
    }
    rally_program::outln!(
        "\n{:?}, {} updates × {} episodes per γ from the contact-aware prior; \
         each policy's mean on {} fresh throws, each meeting a prediction error of the EKF \
         ({} tracked throws per noise); clearance: mean (10th percentile) above the net, m",
        args.algo,
        args.iterations,
        args.rollouts,
        args.eval_balls,
        args.tracks
    );
}

/// Per noise level: the return rate and the landing spread of the learnt policies
/// against γ.
fn figure(path: &std::path::Path, args: &Args, rows: &[Row]) -> Result<(), Failure> {
    let series = |value: fn(&Row) -> f64, what: &str| -> Vec<Series> {
        args.noise
            .iter()
            .map(|&noise| Series {
                name: format!("{what}, noise {:.0} mm", noise * 1e3),
                points: rows
                    .iter()
                    .filter(|r| r.noise == noise && !r.gamma.is_nan())
                    .map(|r| (r.gamma, value(r)))
                    .collect(),
            })
            .collect()
    };
    let mut all = series(|r| 100.0 * r.return_rate, "returned, %");
    all.extend(series(|r| 100.0 * r.landing_spread_m, "landing spread, cm"));
    all.extend(series(|r| r.elevation_deg, "elevation, °"));
    plot::lines(
        path,
        &Chart {
            title: "Risk on the real task: returns against γ of the exponential utility",
            x_label: "γ (> 0: risk-averse)",
            y_label: "%, cm, °",
            x_scale: Scale::Linear,
        },
        &all,
    )
    .map_err(Failure::failed)
}
