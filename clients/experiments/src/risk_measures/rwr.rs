//! Weighted-ML updates on the exponential utility, on the equal-means portfolio (every
//! mean 4): the mean return cannot change, only the risk taken, so where the allocation
//! goes is the update's own risk attitude. Plain REPS (ε = 0.1) goes to the riskiest
//! assets (the thesis's Fig. 4.4); reward-weighted regression with the utility's
//! concave weights (γ > 0), and REPS on the utility, should go to the minimum-variance
//! allocation xᵢ ∝ 1/σᵢ², convex ones (γ < 0) away from it.

use std::path::Path;

use nalgebra::DVector;
use rally_core::policy_search::Algorithm;
use rally_core::risk::Objective;
use rally_core::tasks::{Portfolio, softmax};
use serde::Serialize;

use super::{Args, learn_all, publish_part};
use crate::learning::{self, RunOutcome, RunSpec};
use crate::portfolio::initial_policy;
use rally_figures::{self as plot, Chart, Scale};
use rally_program::failure::Failure;

/// REPS's KL bound in the contrast runs.
const REPS_EPSILON: f64 = 0.1;
/// The exploration floor of both weighted-ML fits.
const MIN_SIGMA: f64 = 0.05;

#[derive(Clone, Debug, Serialize)]
struct Row {
    part: &'static str,
    /// `rwr`, `reps` (on the utility) or `reps-neutral` (on R, the thesis's).
    algo: &'static str,
    /// γ of the utility (0 for `reps-neutral`).
    parameter: f64,
    seed: u64,
    #[serde(rename = "mean_R")]
    mean_r: f64,
    /// `Var[R]` of the learnt allocation softmax(μ).
    #[serde(rename = "var_R")]
    var_r: f64,
    /// The least variance on the simplex, and the equal allocation's (the start).
    #[serde(rename = "var_R_minimum")]
    var_minimum: f64,
    #[serde(rename = "var_R_start")]
    var_start: f64,
    sigma: f64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let portfolio = Portfolio::equal_means();
    let rwr = Algorithm::Rwr {
        min_sigma: MIN_SIGMA,
        ridge: 0.0,
    };
    let reps = Algorithm::Reps {
        epsilon: REPS_EPSILON,
        min_sigma: MIN_SIGMA,
        ridge: 0.0,
    };
    let runs = args
        .rwr_gammas
        .iter()
        .flat_map(|&gamma| {
            let utility = Objective::Exponential { gamma };
            [(rwr, utility), (reps, utility)]
        })
        .chain(std::iter::once((reps, Objective::Neutral)));
    let start = std::time::Instant::now();
    let outcomes = learn_all(&portfolio, runs, args.rwr_iterations, args, "rwr", || {
        initial_policy(&portfolio)
    })?;
    let rows: Vec<Row> = outcomes.iter().map(|o| evaluate(&portfolio, o)).collect();
    let csv = "risk_measures_rwr.csv";
    publish_part(
        &rows,
        args,
        csv,
        |rows| summary(rows, start.elapsed()),
        |dir| figure(dir, &outcomes),
    )
}

/// `Var[R]` of each batch, per algorithm and γ, over the iterations.
fn figure(dir: &Path, outcomes: &[RunOutcome]) -> Result<(), Failure> {
    let mut curves = Vec::new();
    for name in ["rwr", "reps", "reps-neutral"] {
        // Runs of another algorithm sweep NaN, which matches no γ.
        let swept = |spec: &RunSpec| {
            if algo(spec) == name {
                parameter(spec)
            } else {
                f64::NAN
            }
        };
        let mut gammas: Vec<f64> = outcomes
            .iter()
            .filter(|o| algo(&o.spec) == name)
            .map(|o| parameter(&o.spec))
            .collect();
        gammas.dedup();
        curves.extend(
            learning::mean_curves(outcomes, &gammas, swept, |it| it.variance_return, "γ")
                .into_iter()
                .map(|mut series| {
                    series.name = format!("{name}, {}", series.name);
                    series
                }),
        );
    }
    plot::lines(
        &dir.join("risk_measures_rwr.png"),
        &Chart {
            title: &format!(
                "Equal means: Var[R] of each batch (RWR, and REPS at ε = {REPS_EPSILON})"
            ),
            x_label: "iteration",
            y_label: "Var[R]",
            x_scale: Scale::Linear,
        },
        &curves,
    )
    .map_err(Failure::failed)
}

fn parameter(spec: &RunSpec) -> f64 {
    spec.objective.gamma()
}

fn algo(spec: &RunSpec) -> &'static str {
    match (spec.algorithm, spec.objective) {
        (Algorithm::Reps { .. }, Objective::Neutral) => "reps-neutral",
        (algorithm, _) => algorithm.name(),
    }
}

fn evaluate(portfolio: &Portfolio, outcome: &RunOutcome) -> Row {
    let mean_theta: Vec<f64> = outcome.policy.weights().row(0).iter().copied().collect();
    let (mean_r, var_r) = portfolio.moments(&softmax(&mean_theta));
    let equal = DVector::from_element(portfolio.assets(), 1.0 / portfolio.assets() as f64);
    Row {
        part: "rwr",
        algo: algo(&outcome.spec),
        parameter: parameter(&outcome.spec),
        seed: outcome.spec.seed,
        mean_r,
        var_r,
        var_minimum: portfolio
            .moments(&portfolio.minimum_variance_allocation())
            .1,
        var_start: portfolio.moments(&equal).1,
        sigma: outcome.policy.sigma().mean(),
    }
}

fn summary(rows: &[Row], elapsed: std::time::Duration) {
    let Some(first) = rows.first() else {
        return;
    };
    rally_program::outln!(
        "equal means: Var[R] of the learnt allocation (start {:.4}, least possible {:.6}):",
        first.var_start,
        first.var_minimum
    );
    rally_program::outln!(
        "{:>13} {:>8} {:>10} {:>12} {:>12} {:>12}",
        "algo",
        "γ",
        "E[R]",
        "Var[R]",
        "min Var",
        "max Var"
    );
    for ((algo, parameter), runs) in learning::grouped(rows, |r| (r.algo, r.parameter)) {
        let (mean, _) = learning::mean_std(runs.iter().map(|r| r.mean_r));
        let (var, _) = learning::mean_std(runs.iter().map(|r| r.var_r));
        let lo = runs.iter().map(|r| r.var_r).fold(f64::INFINITY, f64::min);
        let hi = runs
            .iter()
            .map(|r| r.var_r)
            .fold(f64::NEG_INFINITY, f64::max);
        rally_program::outln!(
            "{algo:>13} {parameter:>8} {mean:>10.4} {var:>12.6} {lo:>12.6} {hi:>12.6}"
        );
    }
    rally_program::outln!("in {:.1} s", elapsed.as_secs_f64());
}
