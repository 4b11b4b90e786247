//! `rally learn --online`: learning from rallyd's episode reports, as on the robot (thesis
//! Algorithm 1). The learner pushes its policy, collects `--rollouts` committed episodes
//! that rallyd played with that version — rallyd samples θ itself (`[hitting] explore`) —
//! updates the policy on them with the chosen algorithm and pushes the result, for
//! `--iterations` updates. The policy is written after every update, so stopping the run
//! (Ctrl-C) loses at most the batch being collected.

use std::io::Write;
use std::time::{Duration, Instant};

use anyhow::anyhow;
use rally_core::hitting::AimFit;
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Batch, PolicyUpdate};
use rally_ipc::messages::{EpisodeReason, EpisodeReport, PolicyMessage, ReturnFate};
use rally_ipc::services;

use crate::config::{AlgorithmName, LearnConfig};
use crate::run::{Args, CurvePoint, fresh_policy, objective, rule, task, write_curve, write_json};
use rally_cli::live::link::{Feed, Link};
use rally_ipc::poll;
use rally_program::failure::Failure;
use rally_program::progress;

/// One committed episode rallyd played with the policy being learnt.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Episode {
    pub context: [f64; rally_core::hitting::CONTEXT_DIM],
    pub theta: [f64; 14],
    pub cost: f64,
    pub hit: bool,
    /// Over the net and in, as rallyd judged it from its tracker.
    pub returned: bool,
    /// Where rallyd judged it lands, floor x, y: only for a ball it saw pass the net's
    /// line (None: not judged, into the net, or short of it — a ball that drops off the
    /// net's mesh looks short to the tracker, and where it comes down says nothing of
    /// where its flight would have landed).
    pub landing: Option<[f64; 2]>,
}

pub fn run(args: &Args, config: &LearnConfig) -> Result<(), Failure> {
    match args.algo {
        AlgorithmName::Aim => return crate::aiming::run(args, config),
        AlgorithmName::Calibrate => {
            return crate::calibrating::run(args, config, Some(AimFit::default()));
        }
        AlgorithmName::Replan => return crate::calibrating::run(args, config, None),
        _ => {}
    }
    check_rounds(args)?;
    let objective = objective(args)?;
    let mut algorithm = rule(&config.algorithm(args.algo)?, objective)?;
    let mut policy = starting_policy(args, config)?;
    let link = Link::open(&args.remote, "rally-learn")?;
    let episodes = link.subscribe(&services::EPISODES)?;
    let bar = progress::bar(args.iterations, args.quiet, "learning online");
    let started = Instant::now();
    let mut curve = Vec::new();
    // rallyd may still be starting: the first push waits for it as long as an episode.
    let mut version = push(&link, &policy, args.episode_timeout)?;
    for iteration in 0..args.iterations {
        let batch = collect(&episodes, version, args, &bar)?;
        if iteration == 0 {
            check_exploring(&policy, &batch)?;
        }
        let hits = batch.iter().filter(|e| e.hit).count();
        let mean_cost = batch.iter().map(|e| e.cost).sum::<f64>() / batch.len() as f64;
        let update = improve(&mut policy, algorithm.as_mut(), &batch)
            .map_err(|e| Failure::Failed(anyhow!("update {iteration}: {e}")))?;
        curve.push(CurvePoint {
            iteration,
            mean_cost,
            hit_rate: hits as f64 / batch.len() as f64,
            exploration: policy.sigma().mean(),
            kl: update.kl,
        });
        write_json(&args.out, &policy)?;
        version = push(&link, &policy, PUSH_TIMEOUT)?;
        bar.set_message(format!(
            "hit {:.0} %, policy version {version}",
            100.0 * hits as f64 / batch.len() as f64
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let figure = write_curve(&args.out, &curve)?;
    let seconds = started.elapsed().as_secs_f64();
    report(args, &curve, version, &figure, seconds)
}

/// The run's learning curve and where it went: a JSON line or a table.
fn report(
    args: &Args,
    curve: &[CurvePoint],
    version: u64,
    figure: &std::path::Path,
    seconds: f64,
) -> Result<(), Failure> {
    let last = curve.last().copied();
    let mut out = std::io::stdout().lock();
    if args.json {
        let line = serde_json::json!({
            "online": true,
            "algo": args.algo,
            "updates": curve.len(),
            "rollouts": args.rollouts,
            "gamma": args.gamma,
            "episodes": curve.len() * args.rollouts,
            "hit_rate": last.map(|p| p.hit_rate),
            "mean_cost": last.map(|p| p.mean_cost),
            "hit_rate_per_update": curve.iter().map(|p| p.hit_rate).collect::<Vec<_>>(),
            "seconds": seconds,
            "policy": args.out,
            "policy_version": version,
            "curve": figure,
        });
        writeln!(out, "{line}")?;
        return Ok(());
    }
    writeln!(out, "{:>8} {:>10} {:>10}", "update", "hit rate", "cost")?;
    for p in curve {
        writeln!(
            out,
            "{:>8} {:>9.1}% {:>10.2}",
            p.iteration,
            100.0 * p.hit_rate,
            p.mean_cost
        )?;
    }
    writeln!(
        out,
        "{} episodes from rallyd in {seconds:.1} s; policy {} (rallyd runs it as version {version}), \
         learning curve {}",
        curve.len() * args.rollouts,
        args.out.display(),
        figure.display()
    )?;
    Ok(())
}

/// `--rollouts`, `--iterations` and `--episode-timeout` say how to collect episodes.
pub(crate) fn check_rounds(args: &Args) -> Result<(), Failure> {
    if args.rollouts < 2 || args.iterations == 0 {
        return Err(Failure::BadInput(anyhow!(
            "--rollouts must be ≥ 2 and --iterations ≥ 1"
        )));
    }
    if !(args.episode_timeout > 0.0 && args.episode_timeout.is_finite()) {
        return Err(Failure::BadInput(anyhow!(
            "--episode-timeout must be a positive number of seconds"
        )));
    }
    Ok(())
}

/// `--from`, or a fresh policy as offline learning starts from (θ = the ProMP's mean).
pub(crate) fn starting_policy(
    args: &Args,
    config: &LearnConfig,
) -> Result<GaussianPolicy, Failure> {
    let Some(path) = &args.from else {
        let task = task(config)?;
        let algorithm = config.algorithm(args.algo)?;
        return Ok(fresh_policy(
            &task,
            config,
            &algorithm,
            args.features(),
            args.seed,
        ));
    };
    Ok(rally_program::policy_file::read(path)?.with_min_sigma(config.policy.min_sigma))
}

/// How long rallyd has to answer a push, s.
pub(crate) const PUSH_TIMEOUT: f64 = 2.0;

/// Pushes `policy` to rallyd, again and again for up to `within` s while it does not
/// answer (a request sent before its server is up is lost); its version there.
pub(crate) fn push(link: &Link, policy: &GaussianPolicy, within: f64) -> Result<u64, Failure> {
    let message = PolicyMessage::from_policy(policy)
        .map_err(|e| Failure::BadInput(anyhow!("the policy does not fit a push: {e}")))?;
    let until = Instant::now() + Duration::from_secs_f64(within);
    let answer = loop {
        match rally_cli::live::policy::push_via(link, &message, PUSH_TIMEOUT.min(within)) {
            Err(Failure::Failed(_)) if Instant::now() < until => {
                std::thread::sleep(Duration::from_millis(100))
            }
            other => break other?,
        }
    };
    if !answer.is_accepted() {
        return Err(Failure::Rejected(anyhow!(
            "rallyd rejected the policy: {}",
            answer.reason()
        )));
    }
    Ok(answer.version)
}

/// The next `--rollouts` swings played with policy `version`; reports of earlier versions
/// (a swing under way when the push came), balls let go and swings a fault cut short
/// are skipped.
pub(crate) fn collect(
    subscriber: &Feed<EpisodeReport>,
    version: u64,
    args: &Args,
    bar: &indicatif::ProgressBar,
) -> Result<Vec<Episode>, Failure> {
    let mut batch = Vec::with_capacity(args.rollouts);
    while batch.len() < args.rollouts {
        let timeout = Duration::from_secs_f64(args.episode_timeout);
        let report = poll(timeout, || {
            subscriber.receive("receiving an episode report")
        })?
        .ok_or_else(|| {
            Failure::Failed(anyhow!(
                "no episode report from rallyd for {} s: is it running, and are balls \
                 being thrown (`rally launch`, or a tracker of a real launcher)?",
                args.episode_timeout
            ))
        })?;
        let usable = report.reason() == Some(EpisodeReason::Committed)
            && report.policy_version == version
            && report.cost.is_finite()
            && report
                .context
                .iter()
                .chain(&report.theta)
                .all(|v| v.is_finite());
        if usable {
            batch.push(Episode {
                context: report.context,
                theta: report.theta,
                cost: report.cost,
                hit: report.was_hit(),
                returned: report.is_returned(),
                landing: (matches!(report.fate(), Some(ReturnFate::In | ReturnFate::Out))
                    && report.judged_landing[..2].iter().all(|v| v.is_finite()))
                .then(|| [report.judged_landing[0], report.judged_landing[1]]),
            });
            bar.set_message(format!(
                "{} of {} episodes of version {version}",
                batch.len(),
                args.rollouts
            ));
        }
    }
    Ok(batch)
}

/// rallyd must sample θ for the learner to learn: with `explore = false` every θ is the
/// policy's mean at its context.
fn check_exploring(policy: &GaussianPolicy, batch: &[Episode]) -> Result<(), Failure> {
    let sampled = batch.iter().any(|e| {
        policy
            .mean_of(&e.context)
            .iter()
            .zip(&e.theta)
            .any(|(m, t)| (m - t).abs() > 1e-9)
    });
    if sampled {
        Ok(())
    } else {
        Err(Failure::BadInput(anyhow!(
            "rallyd plays the policy's mean, not samples of it: set `[hitting] explore = true` \
             in its config for online learning"
        )))
    }
}

/// One update of `policy` from `batch` (return = −cost).
fn improve(
    policy: &mut GaussianPolicy,
    algorithm: &mut dyn PolicyUpdate,
    batch: &[Episode],
) -> Result<rally_core::policy_search::Update, rally_core::policy_search::UpdateError> {
    let batch = Batch::from_episodes(
        policy,
        batch
            .iter()
            .map(|e| (&e.context[..], &e.theta[..], -e.cost)),
    );
    algorithm.update(policy, &batch)
}
