//! The toy throw under a variance budget: the exponential utility buys a lower variance
//! by undershooting the target (Fig. 4.8); max `E[R]` s.t. `Var[R]` ≤ b, with b the
//! variance the exponential reached, spends the same budget on hitting it. The truth
//! both are held to: the unbiased throw of least `Var[x₁]`, u_x = u_y = √(τg/2) (x₁ =
//! 2 u_x u_y/g from the ground, and `Var[x₁]` ∝ u_x² + u_y² + const at a fixed product).

use std::path::Path;

use rally_core::policy_search::Algorithm;
use rally_core::risk::Objective;
use rally_core::tasks::ToyThrow;
use serde::Serialize;

use super::{Args, learn_all, publish_part, variance_bound};
use crate::learning;
use crate::toy::{self as thesis_toy, RunResult};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;

#[derive(Clone, Debug, Serialize)]
struct Row {
    part: &'static str,
    /// `exponential`, `variance-bound` or `neutral`.
    objective: &'static str,
    /// The exponential's γ; for the bound, the γ whose variance set it.
    gamma: f64,
    /// The variance bound b (the bound's runs only).
    bound: Option<f64>,
    seed: u64,
    v0: f64,
    /// E[τ − x₁], m: positive undershoots.
    error: f64,
    cost: f64,
    var_cost: f64,
    var_x1: f64,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    let toy = ToyThrow::thesis();
    let npg = Algorithm::Npg {
        kl_bound: 0.02,
        damping: 1e-4,
    };
    let runs = |objectives: Vec<Objective>, what: &str| -> Result<Vec<RunResult>, Failure> {
        let runs = objectives.into_iter().map(|objective| (npg, objective));
        let outcomes = learn_all(&toy, runs, args.toy_iterations, args, what, || {
            thesis_toy::initial_policy()
        })?;
        Ok(outcomes
            .iter()
            .map(|o| thesis_toy::evaluate(&toy, o))
            .collect())
    };
    let start = std::time::Instant::now();
    let mut objectives: Vec<Objective> = args
        .toy_gammas
        .iter()
        .map(|&gamma| Objective::Exponential { gamma })
        .collect();
    objectives.push(Objective::Neutral);
    let first = runs(objectives, "toy exp")?;
    let bounds: Vec<f64> = args
        .toy_gammas
        .iter()
        .map(|&gamma| {
            learning::mean_std(
                first
                    .iter()
                    .filter(|r| r.gamma == gamma)
                    .map(|r| r.var_cost),
            )
            .0
        })
        .collect();
    let second = runs(
        bounds
            .iter()
            .map(|&b| variance_bound(b, args.multiplier_rate))
            .collect(),
        "toy bound",
    )?;
    let seeds = args.seeds as usize;
    let mut rows: Vec<Row> = first
        .iter()
        .map(|r| {
            let neutral = !args.toy_gammas.contains(&r.gamma);
            row(
                r,
                if neutral { "neutral" } else { "exponential" },
                r.gamma,
                None,
            )
        })
        .collect();
    rows.extend(second.iter().enumerate().map(|(k, r)| {
        let i = k / seeds;
        row(r, "variance-bound", args.toy_gammas[i], Some(bounds[i]))
    }));
    let show = |rows: &[Row]| summary(&toy, rows, &args.toy_gammas, start.elapsed());
    publish_part(&rows, args, "risk_measures_toy.csv", show, |dir| {
        figure(&dir.join("risk_measures_toy.png"), &rows)
    })
}

fn row(r: &RunResult, objective: &'static str, gamma: f64, bound: Option<f64>) -> Row {
    Row {
        part: "toy",
        objective,
        gamma,
        bound,
        seed: r.seed,
        v0: r.v0,
        error: r.error,
        cost: r.cost,
        var_cost: r.var_cost,
        var_x1: r.var_x1,
    }
}

/// The unbiased throw of least landing variance and that variance.
pub fn least_variance_unbiased_throw(toy: &ToyThrow) -> ([f64; 2], f64) {
    let u = (toy.target * toy.gravity / 2.0).sqrt();
    ([u, u], toy.landing_variance([u, u]))
}

fn summary(toy: &ToyThrow, rows: &[Row], gammas: &[f64], elapsed: std::time::Duration) {
    let (u, var) = least_variance_unbiased_throw(toy);
    rally_program::outln!(
        "toy throw (NPG), means over seeds; the unbiased throw of least variance: v0 {:.3} m/s, Var[x1] {var:.3} m²",
        (2.0 * u[0] * u[0]).sqrt()
    );
    rally_program::outln!(
        "{:>15} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "objective",
        "γ",
        "b",
        "v0",
        "error",
        "E[C]",
        "Var[C]",
        "Var[x1]"
    );
    let print = |objective: &str, gamma: f64| {
        let runs: Vec<&Row> = rows
            .iter()
            .filter(|r| r.objective == objective && r.gamma == gamma)
            .collect();
        let mean = |f: fn(&Row) -> f64| learning::mean_std(runs.iter().map(|r| f(r))).0;
        let bound = runs
            .first()
            .and_then(|r| r.bound)
            .map_or("-".to_owned(), |b| format!("{b:.3}"));
        rally_program::outln!(
            "{objective:>15} {gamma:>7} {bound:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
            mean(|r| r.v0),
            mean(|r| r.error),
            mean(|r| r.cost),
            mean(|r| r.var_cost),
            mean(|r| r.var_x1)
        );
    };
    print("neutral", 0.0);
    for &gamma in gammas {
        print("exponential", gamma);
        print("variance-bound", gamma);
    }
    rally_program::outln!("in {:.1} s", elapsed.as_secs_f64());
}

/// Error against `Var[C]`, one dot per run: the exponential left of zero, the bound on it.
fn figure(path: &Path, rows: &[Row]) -> Result<(), Failure> {
    let group = |name: &str, objective: &str| Series {
        name: name.into(),
        points: rows
            .iter()
            .filter(|r| r.objective == objective)
            .map(|r| (r.error, r.var_cost))
            .collect(),
    };
    plot::scatter_groups(
        path,
        &Chart {
            title: "Toy throw: error and cost variance, exponential vs variance bound",
            x_label: "error E[τ − x1], m (positive undershoots)",
            y_label: "Var[C], m²",
            x_scale: Scale::Linear,
        },
        &[
            group("exponential, γ > 0", "exponential"),
            group("Var[R] ≤ the exponential's", "variance-bound"),
            group("neutral", "neutral"),
        ],
    )
    .map_err(Failure::failed)
}
