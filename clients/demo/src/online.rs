//! `rally demo --online`: the online learner beside the stack, and how the run learnt.
//!
//! The learner is `rally learn --online` as a lab would run it: it sees rallyd's episode
//! reports only (never the sim's truth) and pushes policies as it goes. The demo judges
//! it by the sim's truth, per 25 balls: the learning curve.

use std::path::Path;

use anyhow::anyhow;
use rally_core::policy::GaussianPolicy;
use serde::Serialize;

use crate::Args;
use crate::ball::Ball;
use crate::stack::Stack;
use crate::summary::{Landings, median};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;

/// Which learner runs beside the stack.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Learner {
    /// The error-vector correction of the aim (`rally learn --algo aim`): a Newton step
    /// through the Jacobian of landing against aim fitted on the judged landings,
    /// every 10 balls; rallyd plays the policy's mean.
    Aim,
    /// The model's unknowns calibrated from the judged landings after 30 and 100 balls,
    /// the prior re-planned in the calibrated model, and the aim corrected on it
    /// (`--algo calibrate`).
    Calibrate,
    /// The calibration and the re-planned prior alone, the aim left as asked (`--algo
    /// replan`).
    Replan,
    /// Contextual REPS from the demo's policy (`--algo creps`), 25 episodes an update;
    /// rallyd explores (samples θ).
    Creps,
    /// Cost-regularised kernel regression from the demo's policy (`--algo crkr`).
    Crkr,
}

impl Learner {
    fn algo(self) -> &'static str {
        match self {
            Learner::Aim => "aim",
            Learner::Calibrate => "calibrate",
            Learner::Replan => "replan",
            Learner::Creps => "creps",
            Learner::Crkr => "crkr",
        }
    }

    /// Episodes per update.
    fn rollouts(self) -> usize {
        match self {
            Learner::Aim | Learner::Calibrate | Learner::Replan => 10,
            Learner::Creps | Learner::Crkr => 25,
        }
    }

    /// Whether rallyd must sample θ for it.
    pub fn explores(self) -> bool {
        !matches!(self, Learner::Aim | Learner::Calibrate | Learner::Replan)
    }
}

/// Starts the learner of `args` beside the stack from `policy` (the demo's, as pushed,
/// written to `policy.json` in `out`), with the learner's config `learn_config` (the
/// model it may calibrate).
pub fn start(
    stack: &mut Stack,
    args: &Args,
    policy: &GaussianPolicy,
    learn_config: &str,
    out: &Path,
) -> Result<(), Failure> {
    let start = out.join("policy.json");
    let text = serde_json::to_string(policy).map_err(|e| Failure::Failed(e.into()))?;
    std::fs::write(&start, text)
        .map_err(|e| Failure::Failed(anyhow!("writing {}: {e}", start.display())))?;
    spawn(stack, args.learner, &start, learn_config, out, args.throws)
}

/// Starts `learner` beside the stack from `policy`, for as many updates as `throws`
/// balls give; its policy goes to `learned.json` and its log to `rally-learn.log` in
/// `out`.
fn spawn(
    stack: &mut Stack,
    learner: Learner,
    policy: &Path,
    learn_config: &str,
    out: &Path,
    throws: usize,
) -> Result<(), Failure> {
    let rollouts = learner.rollouts();
    // More updates than the balls can give: the learner runs until the demo stops it.
    let iterations = (throws / rollouts + 2).to_string();
    let rollouts = rollouts.to_string();
    let (from, learned) = (
        policy.to_string_lossy().into_owned(),
        out.join("learned.json").to_string_lossy().into_owned(),
    );
    stack.run(
        "rally-learn",
        &[
            "--online",
            "--algo",
            learner.algo(),
            "--from",
            &from,
            "--out",
            &learned,
            "--rollouts",
            &rollouts,
            "--iterations",
            &iterations,
            "--episode-timeout",
            "600",
            "--config",
            learn_config,
            "--quiet",
        ],
    )
}

/// rallyd's config with `[hitting] explore = true`, written to `out` (its files named
/// where they are): the policy-search learners learn from the θ rallyd samples.
pub fn exploring_config(root: &Path, config: &str, out: &Path) -> Result<String, Failure> {
    let explore = ("hitting", "explore", toml::Value::Boolean(true));
    crate::derived::write(root, config, out, "rallyd-exploring.toml", &[explore])
}

/// How a window of balls went, by the sim's truth.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Window {
    /// Balls thrown up to the window's end.
    pub balls: usize,
    pub return_rate: f64,
    /// Of its returned balls: the landing's median distance from τ_des, m.
    pub landing_error_median_m: f64,
    pub within_20cm: f64,
    /// The policy version rallyd played its last swing with.
    pub policy_version: u64,
}

/// The balls a learning curve's entry covers.
pub const WINDOW: usize = 25;

impl Window {
    pub fn of(balls: &[Ball], end: usize) -> Self {
        let returned = balls.iter().filter(|b| b.returned).count();
        let landings = Landings::of(balls);
        Self {
            balls: end,
            return_rate: returned as f64 / balls.len().max(1) as f64,
            landing_error_median_m: median(&landings.errors),
            within_20cm: landings.within(0.2),
            policy_version: balls
                .iter()
                .rev()
                .find_map(|b| b.policy_version)
                .unwrap_or(0),
        }
    }
}

/// One entry per [`WINDOW`] balls (the last one may be shorter).
pub fn learning_curve(balls: &[Ball]) -> Vec<Window> {
    balls
        .chunks(WINDOW)
        .enumerate()
        .map(|(i, chunk)| Window::of(chunk, i * WINDOW + chunk.len()))
        .collect()
}

/// The last `n` balls (all, with fewer).
pub fn last(balls: &[Ball], n: usize) -> Window {
    Window::of(&balls[balls.len().saturating_sub(n)..], balls.len())
}

/// How many aims the learner took back, as its log says.
pub fn taken_back(out: &Path) -> usize {
    std::fs::read_to_string(out.join("rally-learn.log"))
        .map(|log| log.lines().filter(|l| l.ends_with("taken back")).count())
        .unwrap_or(0)
}

/// learning.png: the curve's median landing error and return rate against balls.
pub fn figure(out: &Path, curve: &[Window]) -> Result<(), Failure> {
    let series = |name: &str, value: fn(&Window) -> f64| Series {
        name: name.into(),
        points: curve
            .iter()
            .map(|w| (w.balls as f64, value(w)))
            .filter(|(_, v)| v.is_finite())
            .collect(),
    };
    plot::lines(
        &out.join("learning.png"),
        &Chart {
            title: "Learning online, per 25 balls",
            x_label: "balls",
            y_label: "median landing error (m) · share",
            x_scale: Scale::Linear,
        },
        &[
            series("median landing error, m", |w| w.landing_error_median_m),
            series("within 20 cm", |w| w.within_20cm),
            series("returned", |w| w.return_rate),
        ],
    )
    .map_err(Failure::failed)
}
