//! The `rally learn` command: one learning run of the hitting policy.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow};
use rally_core::hitting::HittingTask;
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Algorithm, PolicyUpdate, Trainer};
use rally_core::risk::Objective;
use rally_ipc::messages::PolicyAnswer;
use serde::{Deserialize, Serialize};

use crate::config::{AlgorithmName, LearnConfig, Start};
use crate::evaluation::{self, Evaluation, evaluate};
use crate::prior::{ISOTROPIC, initial_policy, model_policy, prior_policy};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;
use rally_program::progress;

/// Learn the hitting policy on the fast kinematic task (thesis ch. 5.3), or with
/// `--online` from rallyd's episodes.
#[derive(Debug, Clone, clap::Parser)]
#[command(name = "rally-learn", bin_name = "rally learn", version)]
pub struct Args {
    #[arg(long, value_enum, default_value_t = AlgorithmName::Ppo)]
    pub algo: AlgorithmName,
    /// Policy updates (with `--online`: one per `--rollouts` episodes from rallyd).
    #[arg(long, default_value_t = 800)]
    pub iterations: u64,
    /// Episodes per iteration.
    #[arg(long, default_value_t = 100)]
    pub rollouts: usize,
    /// Random Fourier features of the state, the bias among them [default: 800, the
    /// thesis's; 200 for contextual REPS, whose weighted fit of 800 overfits].
    #[arg(long)]
    pub features: Option<usize>,
    /// Risk factor of the exponential utility (0: risk-neutral; > 0 averse, < 0 seeking).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub gamma: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Where the learned policy goes (JSON, what `rally policy push` and rallyd read).
    /// The checkpoint and the learning curve (CSV, PNG) go beside it.
    #[arg(long)]
    pub out: PathBuf,
    /// Continue from the checkpoint beside `--out`.
    #[arg(long)]
    pub resume: bool,
    /// Write a checkpoint every this many iterations.
    #[arg(long, default_value_t = 50)]
    pub checkpoint_every: u64,
    /// Fresh throws of the final evaluation of the policy's mean.
    #[arg(long, default_value_t = 1000)]
    pub eval_balls: usize,
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Push the learned policy to the running rallyd and print its answer.
    #[arg(long)]
    pub push: bool,
    /// End with one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Learn from the episodes the running rallyd plays (it must explore: `[hitting]
    /// explore = true`) instead of the fast kinematic task; each update is pushed to it.
    #[arg(long, conflicts_with = "resume")]
    pub online: bool,
    /// With `--online`: the policy to start from (e.g. one learnt offline) [default: a
    /// fresh one, θ = the ProMP's mean].
    #[arg(long, requires = "online")]
    pub from: Option<PathBuf>,
    /// With `--online`: fail when rallyd reports no episode for this long, s.
    #[arg(long, default_value_t = 60.0, requires = "online")]
    pub episode_timeout: f64,
    /// `--online` and `--push` with a stack on another machine, through its bridge.
    #[command(flatten)]
    pub remote: rally_cli::live::link::RemoteArgs,
}

impl Args {
    /// `--features`, or the learner's default.
    pub fn features(&self) -> usize {
        self.features.unwrap_or(default_features(self.algo))
    }
}

/// The RFFs a learner gets unless told: the thesis's 800, but 200 for contextual REPS,
/// whose weighted fit of 800 from a few thousand reweighted episodes overfits.
pub fn default_features(algo: AlgorithmName) -> usize {
    match algo {
        AlgorithmName::Creps => 200,
        _ => 800,
    }
}

/// One iteration of the learning curve, measured on the batch it sampled.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub iteration: u64,
    pub mean_cost: f64,
    pub hit_rate: f64,
    pub exploration: f64,
    pub kl: f64,
}

/// What a checkpoint holds: the run's settings, where it got to, its policy and curve.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    algo: AlgorithmName,
    seed: u64,
    rollouts: usize,
    features: usize,
    gamma: f64,
    iteration: u64,
    policy: GaussianPolicy,
    curve: Vec<CurvePoint>,
}

/// A finished run.
pub struct Learned {
    pub policy: GaussianPolicy,
    pub curve: Vec<CurvePoint>,
    pub evaluation: Evaluation,
    pub seconds: f64,
    pub episodes: u64,
}

/// `rally learn` on the fast task: learn, write the curve and the policy, evaluate, and
/// push if asked.
pub fn offline(args: &Args, config: &LearnConfig) -> Result<(), Failure> {
    let learned = learn(args, config)?;
    let figure = write_curve(&args.out, &learned.curve)?;
    let mut out = std::io::stdout().lock();
    if !args.json {
        print_learned(&mut out, args, &learned, &figure)?;
    }
    let answer = if args.push {
        Some(push(&mut out, args, &learned.policy)?)
    } else {
        None
    };
    if args.json {
        let line = learned_json(args, &learned, &figure, answer.as_ref());
        writeln!(out, "{line}")?;
    }
    match answer {
        Some(a) if !a.is_accepted() => Err(Failure::Rejected(anyhow!("{}", a.reason()))),
        _ => Ok(()),
    }
}

/// The learning curve at its reported iterations, the evaluation, and where the files
/// went, as text.
fn print_learned(
    out: &mut impl Write,
    args: &Args,
    learned: &Learned,
    figure: &Path,
) -> Result<(), Failure> {
    let e = &learned.evaluation;
    writeln!(out, "{:>10} {:>10} {:>10}", "iteration", "hit rate", "cost")?;
    for point in learned
        .curve
        .iter()
        .filter(|p| reported(p.iteration, args.iterations))
    {
        writeln!(
            out,
            "{:>10} {:>9.1}% {:>10.2}",
            point.iteration,
            100.0 * point.hit_rate,
            point.mean_cost
        )?;
    }
    writeln!(
        out,
        "\npolicy mean on {} fresh throws: hit rate {:.1} %, returned {:.1} % ({:.1} % into the net), \
         mean cost {:.2}, landing {:.2} m from τ_des;\n\
         {:.0} % of its strokes ask a motor for more than its torque limit before the hit",
        e.balls,
        100.0 * e.hit_rate,
        100.0 * e.return_rate,
        100.0 * e.net_rate,
        e.mean_cost,
        e.landing_error,
        100.0 * e.strained
    )?;
    writeln!(
        out,
        "{} episodes in {:.1} s; policy {}, learning curve {}",
        learned.episodes,
        learned.seconds,
        args.out.display(),
        figure.display()
    )?;
    Ok(())
}

/// `--push`: the learned policy to rallyd (here or `--remote`), and its answer.
fn push(
    out: &mut impl Write,
    args: &Args,
    policy: &GaussianPolicy,
) -> Result<PolicyAnswer, Failure> {
    let message = rally_ipc::messages::PolicyMessage::from_policy(policy)
        .map_err(|e| Failure::Failed(anyhow!("the learned policy does not fit a push: {e}")))?;
    let link = rally_cli::live::link::Link::open(&args.remote, "rally-learn")?;
    let answer = rally_cli::live::policy::push_via(&link, &message, 2.0)?;
    if !args.json {
        if answer.is_accepted() {
            writeln!(
                out,
                "rallyd accepted it as policy version {}",
                answer.version
            )?;
        } else {
            writeln!(out, "rallyd rejected it: {}", answer.reason())?;
        }
    }
    Ok(answer)
}

/// The `--json` line of a finished run.
fn learned_json(
    args: &Args,
    learned: &Learned,
    figure: &Path,
    answer: Option<&PolicyAnswer>,
) -> serde_json::Value {
    let e = &learned.evaluation;
    serde_json::json!({
        "algo": args.algo,
        "iterations": args.iterations,
        "rollouts": args.rollouts,
        "features": args.features(),
        "gamma": args.gamma,
        "seed": args.seed,
        "hit_rate": e.hit_rate,
        "return_rate": e.return_rate,
        "net_rate": e.net_rate,
        "mean_cost": e.mean_cost,
        "landing_error": e.landing_error,
        "strained": e.strained,
        "eval_balls": e.balls,
        "episodes": learned.episodes,
        "seconds": learned.seconds,
        "hit_rate_at": learned.curve.iter()
            .filter(|p| reported(p.iteration, args.iterations))
            .map(|p| (p.iteration.to_string(), serde_json::json!(p.hit_rate)))
            .collect::<serde_json::Map<_, _>>(),
        "policy": args.out,
        "curve": figure,
        "pushed": answer.map(|a| serde_json::json!({
            "accepted": a.is_accepted(), "version": a.version, "reason": a.reason(),
        })),
    })
}

/// `algorithm`'s rule for `objective`, refused before any rollout if it cannot take it
/// (contextual REPS and CrKR maximise the mean only).
pub fn rule(algorithm: &Algorithm, objective: Objective) -> Result<Box<dyn PolicyUpdate>, Failure> {
    algorithm
        .build(objective)
        .map_err(|e| Failure::BadInput(anyhow!("--algo {} with --gamma: {e}", algorithm.name())))
}

/// The exponential utility of `--gamma` (eq. 3.4; 0 is risk-neutral).
pub(super) fn objective(args: &Args) -> Result<Objective, Failure> {
    let objective = Objective::Exponential { gamma: args.gamma };
    objective
        .validate()
        .map_err(|e| Failure::BadInput(anyhow!("--gamma: {e}")))?;
    Ok(objective)
}

/// The iterations the summary shows: the thesis's 0, 100, 400 and the last.
fn reported(iteration: u64, iterations: u64) -> bool {
    [0, 100, 400].contains(&iteration) || iteration + 1 == iterations
}

/// Learns a policy as `args` say, writing it (and checkpoints) to `args.out`.
pub fn learn(args: &Args, config: &LearnConfig) -> Result<Learned, Failure> {
    if args.rollouts < 2 || args.features() == 0 || args.iterations == 0 {
        return Err(Failure::BadInput(anyhow!(
            "--rollouts must be ≥ 2, --features and --iterations ≥ 1"
        )));
    }
    let objective = objective(args)?;
    if args.algo == AlgorithmName::Model {
        return model_only(args, config, &task(config)?);
    }
    let algorithm = config.algorithm(args.algo)?;
    // Refused before the task is built, which takes seconds.
    let rule = rule(&algorithm, objective)?;
    let task = task(config)?;
    let checkpoint_path = beside(&args.out, "checkpoint.json");
    let (policy, mut curve, start) = match resume(args, &checkpoint_path)? {
        Some(checkpoint) => (checkpoint.policy, checkpoint.curve, checkpoint.iteration),
        None => (
            fresh_policy(&task, config, &algorithm, args.features(), args.seed),
            Vec::new(),
            0,
        ),
    };
    let mut trainer = Trainer::new(&task, policy, rule, args.rollouts, args.seed);
    trainer.parallel = true;
    trainer.resume_at(start);
    let bar = progress::bar(args.iterations, args.quiet, "learning");
    bar.set_position(start);
    let started = Instant::now();
    for iteration in start..args.iterations {
        let step = trainer
            .step()
            .map_err(|e| Failure::Failed(anyhow!("iteration {iteration}: {e}")))?;
        let batch = evaluation::of_batch(&task, trainer.batch());
        curve.push(CurvePoint {
            iteration,
            mean_cost: batch.mean_cost,
            hit_rate: batch.hit_rate,
            exploration: step.exploration,
            kl: step.update.kl,
        });
        bar.set_message(format!("hit {:.0} %", 100.0 * batch.hit_rate));
        bar.inc(1);
        let done = iteration + 1;
        if done % args.checkpoint_every.max(1) == 0 && done < args.iterations {
            let checkpoint = Checkpoint {
                algo: args.algo,
                seed: args.seed,
                rollouts: args.rollouts,
                features: args.features(),
                gamma: args.gamma,
                iteration: done,
                policy: trainer.policy.clone(),
                curve: curve.clone(),
            };
            write_json(&checkpoint_path, &checkpoint)?;
        }
    }
    bar.finish_and_clear();
    let seconds = started.elapsed().as_secs_f64();
    let policy = trainer.policy;
    write_json(&args.out, &policy)?;
    let _ = std::fs::remove_file(&checkpoint_path);
    let evaluation = evaluate(&task, &policy, args.eval_balls, args.seed ^ 0xE7A1);
    Ok(Learned {
        episodes: (args.iterations - start) * args.rollouts as u64,
        policy,
        curve,
        evaluation,
        seconds,
    })
}

/// The hitting task of `config`: its world, the URDF and the ProMP it names.
pub fn task(config: &LearnConfig) -> Result<HittingTask, Failure> {
    let urdf = std::fs::read_to_string(&config.files.urdf)
        .with_context(|| format!("reading the robot {}", config.files.urdf.display()))
        .map_err(Failure::BadInput)?;
    let promp = crate::promp::files::read_model(&config.files.promp)?;
    HittingTask::new(config.world()?, &urdf, &promp)
        .map_err(|e| Failure::BadInput(anyhow!("the hitting task: {e}")))
}

/// A fresh risk-neutral run of `algo` (its settings from `config`) on `task`, from
/// `fresh_policy` on `features` RFFs, `rollouts` episodes per update: what the
/// experiments on the hitting task learn with.
pub fn fresh_trainer<'t>(
    task: &'t HittingTask,
    config: &LearnConfig,
    algo: AlgorithmName,
    features: usize,
    rollouts: usize,
    seed: u64,
) -> Trainer<'t, HittingTask> {
    let algorithm = config
        .algorithm(algo)
        .expect("the experiments run policy-search algorithms");
    let policy = fresh_policy(task, config, &algorithm, features, seed);
    let rule = algorithm
        .build(Objective::Neutral)
        .expect("every rule takes the mean");
    Trainer::new(task, policy, rule, rollouts, seed)
}

/// The policy a run of `algorithm` starts from: `[policy]`'s start (the contact-aware
/// prior's strokes, or θ = the ProMP's mean), its σ and floor — or the algorithm's own
/// floor when that is higher (a first batch below it would be spent exploring less than
/// the rule ever will).
pub fn fresh_policy(
    task: &HittingTask,
    config: &LearnConfig,
    algorithm: &Algorithm,
    features: usize,
    seed: u64,
) -> GaussianPolicy {
    let sigma = config
        .policy
        .sigma
        .max(algorithm.min_sigma().unwrap_or(0.0));
    let policy = match config.policy.start {
        Start::Model => model_policy(task, features, sigma, config.policy.model_states, seed).0,
        Start::PrompMean => initial_policy(task, features, sigma, seed, &ISOTROPIC),
    };
    policy.with_min_sigma(config.policy.min_sigma)
}

/// `--algo model`: the prior fitted, at the exploration floor, written and evaluated.
fn model_only(args: &Args, config: &LearnConfig, task: &HittingTask) -> Result<Learned, Failure> {
    let started = Instant::now();
    let states = config.policy.model_states;
    let (policy, fit) = prior_policy(task, config, args.features(), args.seed);
    let seconds = started.elapsed().as_secs_f64();
    write_json(&args.out, &policy)?;
    if !args.quiet {
        rally_program::errln!(
            "the contact-aware prior planned {} of {states} states and was fitted on {} \
             features in {seconds:.1} s (the ProMP's edge at ±{}σ); {}",
            fit.planned,
            args.features(),
            rally_core::hitting::WIDTH,
            fit.edge_choice(),
        );
    }
    let evaluation = evaluate(task, &policy, args.eval_balls, args.seed ^ 0xE7A1);
    Ok(Learned {
        episodes: 0,
        policy,
        curve: Vec::new(),
        evaluation,
        seconds,
    })
}

fn resume(args: &Args, path: &Path) -> Result<Option<Checkpoint>, Failure> {
    if !args.resume {
        return Ok(None);
    }
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Failure::BadInput(anyhow!(
                "--resume: there is no checkpoint {}",
                path.display()
            )));
        }
        Err(e) => return Err(Failure::Failed(anyhow!("reading {}: {e}", path.display()))),
    };
    let checkpoint: Checkpoint = serde_json::from_str(&text)
        .map_err(|e| Failure::BadInput(anyhow!("checkpoint {}: {e}", path.display())))?;
    checkpoint
        .policy
        .validate()
        .map_err(|e| Failure::BadInput(anyhow!("checkpoint {}: {e}", path.display())))?;
    let same = checkpoint.algo == args.algo
        && checkpoint.seed == args.seed
        && checkpoint.rollouts == args.rollouts
        && checkpoint.features == args.features()
        && checkpoint.gamma == args.gamma;
    if !same {
        return Err(Failure::BadInput(anyhow!(
            "checkpoint {} is of another run ({:?}, seed {}, {} rollouts, {} features, γ = {}): \
             resume with the same settings",
            path.display(),
            checkpoint.algo,
            checkpoint.seed,
            checkpoint.rollouts,
            checkpoint.features,
            checkpoint.gamma
        )));
    }
    Ok(Some(checkpoint))
}

/// `out` with its extension replaced by `suffix`: policy.json → policy.checkpoint.json.
pub fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{stem}.{suffix}"))
}

pub(super) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), Failure> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(Failure::failed)?;
    }
    let text = serde_json::to_string(value).map_err(|e| Failure::Failed(e.into()))?;
    // Write then rename: an interrupted run never leaves half a file.
    let partial = beside(path, "partial");
    std::fs::write(&partial, text)
        .and_then(|()| std::fs::rename(&partial, path))
        .with_context(|| format!("writing {}", path.display()))
        .map_err(Failure::failed)
}

/// The learning curve as CSV and PNG beside the policy; returns the PNG's path.
pub(super) fn write_curve(out: &Path, curve: &[CurvePoint]) -> Result<PathBuf, Failure> {
    rally_program::write_csv(&beside(out, "curve.csv"), curve)?;
    let png = beside(out, "curve.png");
    let series = [
        Series {
            name: "hit rate, %".into(),
            points: curve
                .iter()
                .map(|p| (p.iteration as f64, 100.0 * p.hit_rate))
                .collect(),
        },
        Series {
            name: "mean cost (eq. 5.5)".into(),
            points: curve
                .iter()
                .map(|p| (p.iteration as f64, p.mean_cost))
                .collect(),
        },
    ];
    let chart = Chart {
        title: "Learning to hit (thesis Fig. 5.6)",
        x_label: "iteration",
        y_label: "hit rate % / cost",
        x_scale: Scale::Linear,
    };
    plot::lines(&png, &chart, &series).map_err(Failure::failed)?;
    Ok(png)
}
