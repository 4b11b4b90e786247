//! `rally exp risk-measures`: the objectives the thesis asks for in ch. 3.2.2 and 6.2.1
//! but did not build, each against an independent truth.
//! - `constrained`: on the portfolio, max `E[R]` s.t. `Var[R]` ≤ b by its Lagrangian, and
//!   CVaR_α, both by PG, against their closed-form optima on the efficient frontier.
//! - `toy`: on the toy throw, the exponential utility (which undershoots the target when
//!   averse, Fig. 4.8) against the variance bound set to the variance the exponential
//!   reached: the same budget, spent on hitting the target.
//! - `rwr`: reward-weighted regression with the exponential utility's concave weights,
//!   shifted positive, on the equal-means portfolio: risk-averse where REPS is seeking,
//!   against the minimum-variance allocation xᵢ ∝ 1/σᵢ².

mod constrained;
mod rwr;
mod toy;

use std::path::Path;

use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Algorithm, Pairing, Task};
use rally_core::risk::Objective;

use crate::learning::{self, RunOutcome, RunSpec};
use crate::report;
use rally_program::failure::Failure;
use rally_program::progress;
use serde::Serialize;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Part {
    Constrained,
    Toy,
    Rwr,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which parts to run [default: all].
    #[arg(long, value_enum, value_delimiter = ',')]
    parts: Vec<Part>,
    /// Variance bounds b of the constrained portfolio.
    #[arg(long, value_delimiter = ',', default_values_t = [0.05, 0.2, 1.0])]
    bounds: Vec<f64>,
    /// CVaR levels α of the portfolio.
    #[arg(long, value_delimiter = ',', default_values_t = [0.05, 0.2, 0.5])]
    alphas: Vec<f64>,
    /// Risk factors of the toy's exponential runs (each sets one variance bound).
    #[arg(long, value_delimiter = ',', default_values_t = [10.0, 100.0, 1000.0])]
    toy_gammas: Vec<f64>,
    /// Risk factors of the reward-weighted regression; negative is risk-seeking.
    #[arg(long, value_delimiter = ',', default_values_t = [-1.0, 1.0, 10.0], allow_negative_numbers = true)]
    rwr_gammas: Vec<f64>,
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    /// Episodes per iteration.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Iterations of each portfolio run (PG).
    #[arg(long, default_value_t = 2000)]
    portfolio_iterations: usize,
    /// Iterations of each toy run (NPG).
    #[arg(long, default_value_t = 300)]
    toy_iterations: usize,
    /// Iterations of each reward-weighted regression run.
    #[arg(long, default_value_t = 300)]
    rwr_iterations: usize,
    /// How fast the variance bound's multiplier moves per batch.
    #[arg(long, default_value_t = 0.05)]
    multiplier_rate: f64,
    #[command(flatten)]
    output: learning::OutputArgs,
}

pub fn run(args: &Args) -> Result<(), Failure> {
    check(args)?;
    // The folder is made before the learning, so a bad one fails at once.
    learning::out_dir(&args.output.out)?;
    let parts = if args.parts.is_empty() {
        vec![Part::Constrained, Part::Toy, Part::Rwr]
    } else {
        args.parts.clone()
    };
    for part in parts {
        match part {
            Part::Constrained => constrained::run(args)?,
            Part::Toy => toy::run(args)?,
            Part::Rwr => rwr::run(args)?,
        }
    }
    Ok(())
}

fn check(args: &Args) -> Result<(), Failure> {
    let bad =
        |what: &str, value: f64| Err(Failure::BadInput(anyhow::anyhow!("{what}: got {value}")));
    if let Some(b) = args.bounds.iter().find(|b| !(**b > 0.0 && b.is_finite())) {
        return bad("--bounds must be > 0 and finite", *b);
    }
    if let Some(a) = args.alphas.iter().find(|a| !(**a > 0.0 && **a < 1.0)) {
        return bad("--alphas must be in (0, 1)", *a);
    }
    if let Some(g) = args
        .toy_gammas
        .iter()
        .find(|g| !(**g > 0.0 && g.is_finite()))
    {
        return bad("--toy-gammas must be > 0 and finite (risk-averse)", *g);
    }
    if let Some(g) = args.rwr_gammas.iter().find(|g| !g.is_finite()) {
        return bad("--rwr-gammas must be finite", *g);
    }
    if !(args.multiplier_rate > 0.0 && args.multiplier_rate.is_finite()) {
        return bad(
            "--multiplier-rate must be > 0 and finite",
            args.multiplier_rate,
        );
    }
    if args.samples < 2 {
        return bad("--samples must be at least 2", args.samples as f64);
    }
    Ok(())
}

/// Every (algorithm, objective) of `runs` over `args.seeds` seeds, `iterations` each,
/// from `initial`, in parallel under one progress bar named `what`.
fn learn_all<T: Task>(
    task: &T,
    runs: impl IntoIterator<Item = (Algorithm, Objective)>,
    iterations: usize,
    args: &Args,
    what: &str,
    initial: impl Fn() -> GaussianPolicy + Sync,
) -> Result<Vec<RunOutcome>, Failure> {
    let specs: Vec<RunSpec> = runs
        .into_iter()
        .flat_map(|(algorithm, objective)| {
            (0..args.seeds).map(move |seed| RunSpec {
                algorithm,
                objective,
                seed,
                iterations,
                episodes: args.samples,
                pairing: Pairing::Independent,
            })
        })
        .collect();
    let bar = progress::bar((specs.len() * iterations) as u64, args.output.quiet, what);
    let outcomes = learning::run_all(task, &specs, |_| initial(), &bar)?;
    bar.finish_and_clear();
    Ok(outcomes)
}

/// Shows a part's `rows` (JSON lines, or its `summary`) and, given an output folder,
/// writes them to `csv` there with the part's `figures`.
fn publish_part<R: Serialize>(
    rows: &[R],
    args: &Args,
    csv: &str,
    summary: impl FnOnce(&[R]),
    figures: impl FnOnce(&Path) -> Result<(), Failure>,
) -> Result<(), Failure> {
    report::publish(
        &args.output,
        || learning::print_json_lines(rows),
        || summary(rows),
        |folder| {
            learning::write_csv(&folder.join(csv), rows.iter())?;
            figures(folder)
        },
    )
}

/// The variance bound, from the plain mean (λ = 0).
fn variance_bound(bound: f64, rate: f64) -> Objective {
    Objective::VarianceBound {
        bound,
        multiplier: 0.0,
        rate,
    }
}
