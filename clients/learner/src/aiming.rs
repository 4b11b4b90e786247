//! `rally learn --online --algo aim`: correcting the aim from the landings rallyd judges.
//!
//! The policy (`--from`) is kept as learnt; what changes is the aim it is given. Every
//! `--rollouts` episodes played with the aim in force, their judged landings join all
//! before them, the landing model is fitted again and the Newton step through it gives
//! the next aim ([`rally_core::hitting::Aim`]), pushed baked into the policy. The robot
//! plays its mean all along (rallyd's `[hitting] explore = false`): it plays to win
//! while it learns. An aim whose round returns fewer balls or lands farther than the
//! standing one's is taken back — the standing aim is pushed again — and the learner
//! says so; its landings still teach the next fit. `--algo calibrate` and `replan`
//! ([`crate::calibrating`]) run this loop too, swapping the policy itself for one
//! re-planned in a calibrated model.

use std::io::Write;
use std::time::Instant;

use anyhow::anyhow;
use rally_core::hitting::{Aim, AimFit, Landing};
use rally_core::policy::GaussianPolicy;
use rally_ipc::services;
use serde::Serialize;

use crate::config::LearnConfig;
use crate::online::{Episode, PUSH_TIMEOUT, check_rounds, collect, push};
use crate::run::{Args, write_json};
use rally_cli::live::link::Link;
use rally_program::failure::Failure;
use rally_program::progress;

/// How one round's episodes went, by rallyd's judgement.
#[derive(Clone, Copy, Debug, Serialize)]
struct Round {
    /// The policy version rallyd played them with.
    policy_version: u64,
    episodes: usize,
    return_rate: f64,
    /// The judged landings' median distance from τ_des, m (NaN: none landed).
    landing_error_median_m: f64,
    /// This round's aim was worse than the standing one's and was taken back.
    taken_back: bool,
    /// After this round the model was calibrated and its prior re-planned.
    replanned: bool,
}

impl Round {
    fn of(batch: &[Episode], policy_version: u64) -> Self {
        let returned = batch.iter().filter(|e| e.returned).count();
        let mut errors: Vec<f64> = batch
            .iter()
            .filter(|e| e.returned)
            .filter_map(|e| {
                let [x, y] = e.landing?;
                let target = &e.context[rally_core::hitting::TARGET_INDICES];
                Some((x - target[0]).hypot(y - target[1]))
            })
            .collect();
        errors.sort_by(f64::total_cmp);
        Self {
            policy_version,
            episodes: batch.len(),
            return_rate: returned as f64 / batch.len().max(1) as f64,
            landing_error_median_m: errors.get(errors.len() / 2).copied().unwrap_or(f64::NAN),
            taken_back: false,
            replanned: false,
        }
    }

    /// Worse than `standing`: more than one ball in ten fewer returned, or a median
    /// landing error a quarter and 3 cm above its (a round of ten balls is noisy; the
    /// margins keep a change the noise made from being taken back).
    fn worse_than(&self, standing: &Round) -> bool {
        let fewer = self.return_rate < standing.return_rate - 0.1 - 1e-9;
        // A round with no landing is farther than any that had one.
        let limit = 1.25 * standing.landing_error_median_m + 0.03;
        let farther = standing.landing_error_median_m.is_finite()
            && (self.landing_error_median_m.is_nan() || self.landing_error_median_m > limit);
        fewer || farther
    }
}

pub fn run(args: &Args, _config: &LearnConfig) -> Result<(), Failure> {
    correct(args, base(args)?, Some(AimFit::default()), |_| Ok(None))
}

/// The policy `--from` names, whose aim is corrected.
pub(crate) fn base(args: &Args) -> Result<GaussianPolicy, Failure> {
    check_rounds(args)?;
    let Some(from) = &args.from else {
        return Err(Failure::BadInput(anyhow!(
            "--algo aim, calibrate and replan correct a policy: give it with --from (one \
             from `rally learn --algo model`, or the demo's)"
        )));
    };
    rally_program::policy_file::read(from)
}

/// The aim's loop from `base`, the aim fitted with `fit` (None: it stays as asked, and
/// only `replan` changes the policy). After each round `replan` is shown every episode so
/// far that landed; a policy it returns replaces the base (the aim starts again as asked on
/// it, its landings set aside: they were of the old strokes) — and is taken back, the old
/// base and aim restored, when its first round is worse than the round before it.
pub(crate) fn correct(
    args: &Args,
    base: GaussianPolicy,
    fit: Option<AimFit>,
    mut replan: impl FnMut(&[Episode]) -> Result<Option<GaussianPolicy>, Failure>,
) -> Result<(), Failure> {
    let link = Link::open(&args.remote, "rally-learn")?;
    let episodes = link.subscribe(&services::EPISODES)?;
    let bar = progress::bar(args.iterations, args.quiet, "correcting the aim");
    let started = Instant::now();
    let mut rounds: Vec<Round> = Vec::new();
    let mut landed: Vec<Episode> = Vec::new();
    let mut correction = Correction::new(base, fit);
    let mut version = push(&link, &correction.base, args.episode_timeout)?;
    for _ in 0..args.iterations {
        let batch = collect(&episodes, version, args, &bar)?;
        let mut round = Round::of(&batch, version);
        landed.extend(batch.iter().filter(|e| e.landing.is_some()).copied());
        let replanned = match correction.replaced {
            None => bar.suspend(|| replan(&landed))?,
            Some(_) => None,
        };
        let next = match replanned {
            Some(replanned) => correction.replan(&mut round, replanned),
            None => bar.suspend(|| correction.after(&mut round, &batch)),
        };
        rounds.push(round);
        let policy = next.policy(&correction.base);
        write_json(&args.out, &policy)?;
        version = push(&link, &policy, PUSH_TIMEOUT)?;
        correction.playing = next;
        bar.set_message(format!(
            "returned {:.0} %, median {:.2} m; policy version {version}",
            100.0 * round.return_rate,
            round.landing_error_median_m
        ));
        bar.inc(1);
    }
    bar.finish_and_clear();
    report(args, &rounds, version, started)
}

/// The aim's correction as it stands: the base policy, the aim in play, the standing one
/// (the last not taken back) with its round, and the landings the aim is fitted on.
struct Correction {
    base: GaussianPolicy,
    playing: Aim,
    standing: Option<(Aim, Round)>,
    landings: Vec<Landing>,
    /// How the aim is fitted (None: it is not).
    fit: Option<AimFit>,
    /// What a re-planned base replaced — the old base, its aim and landings, and the
    /// last round played with them — until the new base's first round is judged.
    replaced: Option<(GaussianPolicy, Aim, Vec<Landing>, Round)>,
}

impl Correction {
    fn new(base: GaussianPolicy, fit: Option<AimFit>) -> Self {
        Self {
            base,
            playing: Aim::as_asked(),
            standing: None,
            landings: Vec::new(),
            fit,
            replaced: None,
        }
    }

    /// `replanned` takes the base's place after `round`; the aim to play on it.
    fn replan(&mut self, round: &mut Round, replanned: GaussianPolicy) -> Aim {
        round.replanned = true;
        let base = std::mem::replace(&mut self.base, replanned);
        let landings = std::mem::take(&mut self.landings);
        self.replaced = Some((base, self.playing.clone(), landings, *round));
        self.standing = None;
        Aim::as_asked()
    }

    /// The aim to play after `round`, whose episodes are `batch`.
    fn after(&mut self, round: &mut Round, batch: &[Episode]) -> Aim {
        if let Some((base, aim, landings, before)) = self.replaced.take()
            && round.worse_than(&before)
        {
            round.taken_back = true;
            say_taken_back("the re-planned prior", round, &before);
            (self.base, self.landings) = (base, landings);
            self.standing = Some((aim.clone(), before));
            return aim;
        }
        let Some(fit) = &self.fit else {
            return Aim::as_asked();
        };
        self.landings.extend(batch.iter().filter_map(|e| {
            Some(Landing {
                context: e.context,
                aim: self.playing.of(&e.context),
                landing: e.landing?,
            })
        }));
        // A standing aim played again after a take-back is judged by itself alone.
        if let Some((aim, best)) = &self.standing
            && *aim != self.playing
            && round.worse_than(best)
        {
            round.taken_back = true;
            say_taken_back(
                &format!("policy version {}", round.policy_version),
                round,
                best,
            );
            return aim.clone();
        }
        self.standing = Some((self.playing.clone(), *round));
        match Aim::fitted(&self.landings, fit) {
            Ok(aim) => aim,
            Err(e) => {
                rally_program::errln!("rally learn: {e}; the aim stays");
                self.playing.clone()
            }
        }
    }
}

/// Says on stderr that `what` is taken back: its round against the standing one.
fn say_taken_back(what: &str, round: &Round, standing: &Round) {
    rally_program::errln!(
        "rally learn: {what} returned {:.0} %, landing a median {:.2} m off, against {:.0} % \
         and {:.2} m: taken back",
        100.0 * round.return_rate,
        round.landing_error_median_m,
        100.0 * standing.return_rate,
        standing.landing_error_median_m
    );
}

fn report(args: &Args, rounds: &[Round], version: u64, started: Instant) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    let taken_back = rounds.iter().filter(|r| r.taken_back).count();
    let episodes: usize = rounds.iter().map(|r| r.episodes).sum();
    if args.json {
        let line = serde_json::json!({
            "online": true,
            "algo": args.algo,
            "rounds": rounds,
            "taken_back": taken_back,
            "episodes": episodes,
            "seconds": started.elapsed().as_secs_f64(),
            "policy": args.out,
            "policy_version": version,
        });
        writeln!(out, "{line}")?;
        return Ok(());
    }
    writeln!(
        out,
        "{:>8} {:>9} {:>9} {:>11}",
        "version", "returned", "median", ""
    )?;
    for r in rounds {
        writeln!(
            out,
            "{:>8} {:>8.0}% {:>7.2} m {:>11}",
            r.policy_version,
            100.0 * r.return_rate,
            r.landing_error_median_m,
            if r.taken_back {
                "taken back"
            } else if r.replanned {
                "re-planned"
            } else {
                ""
            }
        )?;
    }
    writeln!(
        out,
        "{episodes} episodes from rallyd in {:.1} s, {taken_back} aims taken back; policy {} \
         (rallyd runs it as version {version})",
        started.elapsed().as_secs_f64(),
        args.out.display()
    )?;
    Ok(())
}
