//! `rally exp toy` (thesis ch. 4.2.1–4.2.2): the 2-D badminton throw with velocity
//! noise σ_κ = 0.6 m/s and the absolute-error cost, learnt with risk-sensitive NPG over
//! γ; the figure is Fig. 4.8 (v₀, e, C, `Var[C]`, `Var[x₁]` against γ).

use std::path::Path;

use nalgebra::DVector;
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Algorithm, Pairing};
use rally_core::risk::Objective;
use rally_core::tasks::ToyThrow;
use rand::SeedableRng;
use rand::rngs::SmallRng;
use serde::{Deserialize, Serialize};

use crate::learning::{self, RunOutcome, RunSpec};
use crate::report;
use crate::sweep::{self, Gathered, Source};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;
use rally_program::progress;

const THESIS_GAMMAS: [f64; 14] = [
    -1000.0, -100.0, -10.0, -5.0, -1.0, -0.1, -0.01, 0.01, 0.1, 1.0, 5.0, 10.0, 100.0, 1000.0,
];

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Risk factors; negative is risk-seeking.
    #[arg(long, value_delimiter = ',', default_values_t = THESIS_GAMMAS, allow_negative_numbers = true)]
    gammas: Vec<f64>,
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// Episodes per iteration.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// NPG's KL bound per step.
    #[arg(long, default_value_t = 0.02)]
    kl_bound: f64,
    #[command(flatten)]
    output: learning::OutputArgs,
    #[command(flatten)]
    pub sweep: sweep::ShardArgs,
}

/// One run's final policy, judged on 20 000 fresh throws.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResult {
    pub gamma: f64,
    pub seed: u64,
    /// |μ_u|, the mean launch speed, m/s.
    pub v0: f64,
    /// E[τ − x₁], m: positive undershoots.
    pub error: f64,
    /// `E[C]` = E|τ − x₁|.
    pub cost: f64,
    pub var_cost: f64,
    /// The system's variance of x₁ at the mean action (eq. 4.12), exploration aside.
    pub var_x1: f64,
}

pub fn run(args: &Args, source: Source) -> Result<(), Failure> {
    check_sweep(&args.gammas, args.samples)?;
    // The folder is made before the learning, so a bad one fails at once.
    learning::out_dir(&args.output.out)?;
    let toy = ToyThrow::thesis();
    let npg = Algorithm::Npg {
        kl_bound: args.kl_bound,
        damping: 1e-4,
    };
    let specs = gamma_sweep(npg, &args.gammas, args.seeds, args.iterations, args.samples);
    let runs = gather(&source, specs, |specs| {
        let bar = progress::bar(
            (specs.len() * args.iterations) as u64,
            args.output.quiet,
            "toy",
        );
        let outcomes = learning::run_all(&toy, specs, |_| initial_policy(), &bar)?;
        bar.finish_and_clear();
        Ok((
            outcomes.iter().map(|o| evaluate(&toy, o)).collect(),
            outcomes,
        ))
    })?;
    publish(&args.output, "toy", "Toy throw (NPG)", &runs, &args.gammas)
}

/// The runs of a γ sweep from `source` (`learn` runs the specs given it).
pub fn gather(
    source: &Source,
    specs: Vec<RunSpec>,
    learn: impl FnOnce(&[RunSpec]) -> Result<(Vec<RunResult>, Vec<RunOutcome>), Failure>,
) -> Result<Gathered<RunResult>, Failure> {
    sweep::gather(
        source,
        specs,
        |s| s.objective.gamma(),
        |r: &RunResult| sweep::key(r.gamma, r.seed),
        learn,
    )
}

/// One run of `algorithm` on the exponential utility per γ and seed.
pub fn gamma_sweep(
    algorithm: Algorithm,
    gammas: &[f64],
    seeds: u64,
    iterations: usize,
    episodes: usize,
) -> Vec<RunSpec> {
    gammas
        .iter()
        .flat_map(|&gamma| {
            (0..seeds).map(move |seed| RunSpec {
                algorithm,
                objective: Objective::Exponential { gamma },
                seed,
                iterations,
                episodes,
                pairing: Pairing::Independent,
            })
        })
        .collect()
}

/// Refuses a zero or non-finite γ and batches too small for a variance.
pub fn check_sweep(gammas: &[f64], samples: usize) -> Result<(), Failure> {
    if let Some(bad) = gammas.iter().find(|g| !g.is_finite() || **g == 0.0) {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--gammas must be finite and non-zero: got {bad}"
        )));
    }
    if samples < 2 {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--samples must be at least 2"
        )));
    }
    Ok(())
}

/// A γ sweep of the toy throw, episodic or contextual: its runs, shown as a table of
/// the means over seeds, and written as `{prefix}_*.csv` and figures titled `title`.
pub fn publish(
    output: &learning::OutputArgs,
    prefix: &str,
    title: &str,
    runs: &Gathered<RunResult>,
    gammas: &[f64],
) -> Result<(), Failure> {
    report::publish(
        output,
        || runs.print_json(),
        || print_table(runs, gammas),
        |folder| write_outputs(folder, prefix, title, runs, gammas),
    )
}

/// The means over seeds, per γ.
fn print_table(runs: &Gathered<RunResult>, gammas: &[f64]) {
    let results = &runs.rows;
    rally_program::outln!(
        "{:>8} {:>8} {:>9} {:>8} {:>8} {:>8}",
        "γ",
        "v0",
        "error",
        "E[C]",
        "Var[C]",
        "Var[x1]"
    );
    for (gamma, row) in summary(gammas, results) {
        rally_program::outln!(
            "{gamma:>8} {:>8.3} {:>9.3} {:>8.3} {:>8.3} {:>8.3}",
            row.v0,
            row.error,
            row.cost,
            row.var_cost,
            row.var_x1
        );
    }
}

/// u ~ N([3, 3], I): short of the 5 m target, so learning has somewhere to go.
pub fn initial_policy() -> GaussianPolicy {
    GaussianPolicy::episodic(
        &DVector::from_row_slice(&[3.0, 3.0]),
        &DVector::from_element(2, 1.0),
    )
}

pub fn evaluate(toy: &ToyThrow, outcome: &RunOutcome) -> RunResult {
    let policy = &outcome.policy;
    let mut rng = SmallRng::seed_from_u64(0x70E ^ outcome.spec.seed);
    let mut u = [0.0; 2];
    let n = 20_000;
    let (mut x1s, mut costs) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for _ in 0..n {
        policy.sample(&[1.0], &mut rng, &mut u);
        let x1 = toy.sample_landing(&[], &u, &mut rng);
        x1s.push(x1);
        costs.push((toy.target - x1).abs());
    }
    let (mean_x1, _) = learning::mean_variance(&x1s);
    let (cost, var_cost) = learning::mean_variance(&costs);
    let mean = policy.weights().row(0);
    let var_x1 = toy.landing_variance([mean[0], mean[1]]);
    RunResult {
        gamma: outcome.spec.objective.gamma(),
        seed: outcome.spec.seed,
        v0: mean.norm(),
        error: toy.target - mean_x1,
        cost,
        var_cost,
        var_x1,
    }
}

/// The mean over seeds of every field, per γ.
pub fn summary(gammas: &[f64], results: &[RunResult]) -> Vec<(f64, RunResult)> {
    gammas
        .iter()
        // A shard may hold none of a γ's runs.
        .filter(|&&gamma| results.iter().any(|r| r.gamma == gamma))
        .map(|&gamma| {
            let runs: Vec<&RunResult> = results.iter().filter(|r| r.gamma == gamma).collect();
            let mean = |f: fn(&RunResult) -> f64| learning::mean_std(runs.iter().map(|r| f(r))).0;
            (
                gamma,
                RunResult {
                    gamma,
                    seed: 0,
                    v0: mean(|r| r.v0),
                    error: mean(|r| r.error),
                    cost: mean(|r| r.cost),
                    var_cost: mean(|r| r.var_cost),
                    var_x1: mean(|r| r.var_x1),
                },
            )
        })
        .collect()
}

/// `{prefix}_runs.csv`, `{prefix}_convergence.csv` and the figures of Fig. 4.8 / 4.10
/// (quantities against γ) and A.5 (objective and exploration per iteration).
/// The runs' CSV and figures; the learning curves only for runs learnt here.
fn write_outputs(
    dir: &Path,
    prefix: &str,
    title: &str,
    runs: &Gathered<RunResult>,
    gammas: &[f64],
) -> Result<(), Failure> {
    let gamma_of = |s: &RunSpec| s.objective.gamma();
    let results = &runs.rows;
    learning::write_csv(&dir.join(format!("{prefix}_runs.csv")), results.iter())?;
    let rows = summary(gammas, results);
    let series = |name: &str, f: fn(&RunResult) -> f64| Series {
        name: name.to_owned(),
        points: rows.iter().map(|(g, r)| (*g, f(r))).collect(),
    };
    fn against_gamma(title: &str) -> Chart<'_> {
        Chart {
            title,
            x_label: "γ (symmetric log scale)",
            y_label: "",
            x_scale: Scale::SymLog,
        }
    }
    fn per_iteration<'a>(title: &'a str, y_label: &'a str) -> Chart<'a> {
        Chart {
            title,
            x_label: "iteration",
            y_label,
            x_scale: Scale::Linear,
        }
    }
    let figure = |name: &str| dir.join(format!("{prefix}_{name}.png"));
    plot::lines(
        &figure("velocity_error"),
        &against_gamma(&format!("{title}: launch speed v0 and error e against γ")),
        &[series("v0 m/s", |r| r.v0), series("e m", |r| r.error)],
    )
    .map_err(Failure::failed)?;
    plot::lines(
        &figure("variance"),
        &against_gamma(&format!("{title}: cost and variances against γ")),
        &[
            series("E[C]", |r| r.cost),
            series("Var[C]", |r| r.var_cost),
            series("Var[x1]", |r| r.var_x1),
        ],
    )
    .map_err(Failure::failed)?;
    let Some(outcomes) = runs.outcomes.as_deref() else {
        return Ok(());
    };
    learning::write_csv(
        &dir.join(format!("{prefix}_convergence.csv")),
        learning::curve_rows(outcomes, gamma_of),
    )?;
    // A shard's folder shows the γ it ran.
    let gammas: Vec<f64> = rows.iter().map(|(g, _)| *g).collect();
    plot::lines(
        &figure("convergence"),
        &per_iteration(
            &format!("{title}: objective on each batch, mean over seeds"),
            "J = -1/γ log E[exp(-γR)]",
        ),
        &learning::mean_curves(outcomes, &gammas, gamma_of, |it| it.objective, "γ"),
    )
    .map_err(Failure::failed)?;
    plot::lines(
        &figure("exploration"),
        &per_iteration(
            &format!("{title}: exploration, mean over seeds"),
            "mean σ, m/s",
        ),
        &learning::mean_curves(outcomes, &gammas, gamma_of, |it| it.exploration, "γ"),
    )
    .map_err(Failure::failed)?;
    Ok(())
}
