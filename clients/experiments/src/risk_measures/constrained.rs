//! The constrained portfolio: max `E[R]` s.t. `Var[R]` ≤ b and max CVaR_α(R), learnt by PG
//! from the equal allocation and judged exactly (R is Gaussian given the allocation)
//! against the closed-form optima of `Portfolio`, which lie on the efficient frontier.

use std::path::Path;

use rally_core::policy_search::Algorithm;
use rally_core::risk::Objective;
use rally_core::tasks::{Portfolio, softmax};
use serde::Serialize;

use super::{Args, learn_all, publish_part, variance_bound};
use crate::learning::{self, RunOutcome};
use crate::portfolio::initial_policy;
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;

/// One run, a JSON line.
#[derive(Clone, Debug, Serialize)]
struct Row {
    part: &'static str,
    /// `variance-bound` or `cvar`.
    objective: &'static str,
    /// b or α.
    parameter: f64,
    seed: u64,
    /// `E[R]` and `Var[R]` of the learnt allocation softmax(μ).
    #[serde(rename = "mean_R")]
    mean_r: f64,
    #[serde(rename = "var_R")]
    var_r: f64,
    /// Its objective: `E[R]` under the bound, or CVaR_α.
    #[serde(rename = "J")]
    j: f64,
    /// The closed-form optimum of that objective, and its `E[R]` and `Var[R]`.
    #[serde(rename = "J_optimum")]
    j_optimum: f64,
    #[serde(rename = "mean_R_optimum")]
    mean_optimum: f64,
    #[serde(rename = "var_R_optimum")]
    var_optimum: f64,
    /// (J_optimum − J)/|J_optimum|, %.
    gap_percent: f64,
    /// The variance bound's final multiplier λ.
    multiplier: Option<f64>,
    /// The final exploration, mean σ.
    sigma: f64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let portfolio = Portfolio::thesis();
    let algorithm = Algorithm::Pg {
        learning_rate: 0.01,
    };
    let objectives = args
        .bounds
        .iter()
        .map(|&b| variance_bound(b, args.multiplier_rate))
        .chain(args.alphas.iter().map(|&alpha| Objective::Cvar { alpha }));
    let start = std::time::Instant::now();
    let outcomes = learn_all(
        &portfolio,
        objectives.map(|objective| (algorithm, objective)),
        args.portfolio_iterations,
        args,
        "constrained",
        || initial_policy(&portfolio),
    )?;
    let rows: Vec<Row> = outcomes.iter().map(|o| evaluate(&portfolio, o)).collect();
    let csv = "risk_measures_constrained.csv";
    publish_part(
        &rows,
        args,
        csv,
        |rows| summary(rows, start.elapsed()),
        |dir| frontier_figure(&dir.join("risk_measures_frontier.png"), &portfolio, &rows),
    )
}

fn evaluate(portfolio: &Portfolio, outcome: &RunOutcome) -> Row {
    let mean_theta: Vec<f64> = outcome.policy.weights().row(0).iter().copied().collect();
    let x = softmax(&mean_theta);
    let (mean_r, var_r) = portfolio.moments(&x);
    let (name, parameter, j, optimum, multiplier) = match outcome.objective {
        Objective::VarianceBound {
            bound, multiplier, ..
        } => (
            "variance-bound",
            bound,
            mean_r,
            portfolio.variance_bounded_allocation(bound),
            Some(multiplier),
        ),
        Objective::Cvar { alpha } => (
            "cvar",
            alpha,
            portfolio.cvar(&x, alpha),
            portfolio.cvar_optimal_allocation(alpha),
            None,
        ),
        _ => unreachable!("this experiment runs only the variance bound and CVaR"),
    };
    let (mean_optimum, var_optimum) = portfolio.moments(&optimum);
    let j_optimum = match outcome.objective {
        Objective::Cvar { alpha } => portfolio.cvar(&optimum, alpha),
        _ => mean_optimum,
    };
    Row {
        part: "constrained",
        objective: name,
        parameter,
        seed: outcome.spec.seed,
        mean_r,
        var_r,
        j,
        j_optimum,
        mean_optimum,
        var_optimum,
        gap_percent: 100.0 * (j_optimum - j) / j_optimum.abs(),
        multiplier,
        sigma: outcome.policy.sigma().mean(),
    }
}

fn summary(rows: &[Row], elapsed: std::time::Duration) {
    rally_program::outln!(
        "constrained portfolio (PG), the learnt allocation against the closed form:"
    );
    rally_program::outln!(
        "{:>15} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10}",
        "objective",
        "b | α",
        "E[R]",
        "Var[R]",
        "J",
        "optimum",
        "Var opt",
        "worst gap %"
    );
    for ((objective, parameter), runs) in learning::grouped(rows, |r| (r.objective, r.parameter)) {
        let mean = |f: fn(&Row) -> f64| learning::mean_std(runs.iter().map(|r| f(r))).0;
        let worst = runs
            .iter()
            .map(|r| r.gap_percent)
            .fold(f64::NEG_INFINITY, f64::max);
        rally_program::outln!(
            "{objective:>15} {parameter:>7} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {worst:>10.2}",
            mean(|r| r.mean_r),
            mean(|r| r.var_r),
            mean(|r| r.j),
            mean(|r| r.j_optimum),
            mean(|r| r.var_optimum),
        );
    }
    rally_program::outln!("{} runs in {:.1} s", rows.len(), elapsed.as_secs_f64());
}

/// Standard deviation against mean: the frontier, the closed-form optima and every
/// learnt allocation.
fn frontier_figure(path: &Path, portfolio: &Portfolio, rows: &[Row]) -> Result<(), Failure> {
    let frontier = Series {
        name: "efficient frontier (water-filling over γ)".into(),
        points: (0..=400)
            .map(|k| {
                let gamma = (-4.0 + 8.0 * k as f64 / 400.0f64).exp();
                let (m, v) = portfolio.moments(&portfolio.optimal_allocation(gamma));
                (v.sqrt(), m)
            })
            .collect(),
    };
    let group = |name: &str, objective: &str, optimum: bool| Series {
        name: name.into(),
        points: rows
            .iter()
            .filter(|r| r.objective == objective)
            .map(|r| {
                if optimum {
                    (r.var_optimum.sqrt(), r.mean_optimum)
                } else {
                    (r.var_r.sqrt(), r.mean_r)
                }
            })
            .collect(),
    };
    plot::scatter_groups(
        path,
        &Chart {
            title: "Portfolio: variance-bounded and CVaR allocations, learnt (PG) and exact",
            x_label: "standard deviation of R",
            y_label: "E[R]",
            x_scale: Scale::Linear,
        },
        &[
            frontier,
            group("Var ≤ b: closed form", "variance-bound", true),
            group("Var ≤ b: learnt", "variance-bound", false),
            group("CVaR: closed form", "cvar", true),
            group("CVaR: learnt", "cvar", false),
        ],
    )
    .map_err(Failure::failed)
}
