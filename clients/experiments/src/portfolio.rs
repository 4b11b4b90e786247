//! `rally exp portfolio` (thesis ch. 4.1): learn a softmax allocation over 30 Gaussian
//! assets with PG, NPG or PPO on the exponential utility over γ, or with REPS on the
//! mean return over ε (every mean 4, from an equal allocation), and compare each final
//! policy with the analytic optimum.

use std::path::Path;

use nalgebra::DVector;
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Algorithm, Pairing, Surrogate, Task};
use rally_core::risk::{Objective, log_mean_exp};
use rally_core::tasks::{Portfolio, softmax};
use rand::SeedableRng;
use rand::rngs::SmallRng;
use serde::{Deserialize, Serialize};

use crate::learning::{self, RunOutcome, RunSpec};
use crate::report;
use crate::sweep::{self, Source};
use rally_figures::{self as plot, Chart, Scale, Series};
use rally_program::failure::Failure;
use rally_program::progress;

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Algo {
    Pg,
    Npg,
    Ppo,
    Reps,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    #[arg(long, value_enum, default_value_t = Algo::Pg)]
    algo: Algo,
    /// The risk objective of PG, NPG and PPO: the exponential utility (the thesis's), or
    /// mean-variance at the same γ — the same J for these Gaussian returns, estimated
    /// from a batch without the exponential's weights.
    #[arg(long, value_enum, default_value_t = RiskObjective::Exponential)]
    objective: RiskObjective,
    /// Risk factors of the objective (PG, NPG, PPO).
    #[arg(long, value_delimiter = ',', default_values_t = [0.1, 1.0, 5.0, 10.0], allow_negative_numbers = true)]
    gammas: Vec<f64>,
    /// KL bounds (REPS).
    #[arg(long, value_delimiter = ',', default_values_t = [0.3, 0.1, 0.01, 0.001])]
    epsilons: Vec<f64>,
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Iterations per run [default: pg 2000, npg 3000, ppo 2000, reps 800].
    #[arg(long)]
    iterations: Option<usize>,
    /// Adam's step for PG and PPO [default: 0.01].
    #[arg(long)]
    learning_rate: Option<f64>,
    /// NPG's KL bound per step [default: 0.1].
    #[arg(long)]
    kl_bound: Option<f64>,
    /// Exploration floor on every σ of the policy [default: npg 0.1, others 0]: the
    /// natural gradient moves a mean by σ² times its gradient, so a σ that collapses
    /// early freezes its asset's share.
    #[arg(long)]
    min_sigma: Option<f64>,
    /// Exploration ceiling on every σ (PG, NPG, PPO), 1 the initial σ: through the
    /// softmax, a σ that grows reaches the best asset by chance instead of through the
    /// mean, and the mean stops learning (at γ = 0.1 σ went to 100). Give `inf` for
    /// none.
    #[arg(long, default_value_t = 1.0)]
    max_sigma: f64,
    /// Episodes in independent draws or in mirrored pairs on common random numbers,
    /// which take the assets' noise out of the mean's gradient.
    #[arg(long, value_enum, default_value_t = PairingArg::Mirrored)]
    pairing: PairingArg,
    /// Episodes per iteration.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    #[command(flatten)]
    output: learning::OutputArgs,
    #[command(flatten)]
    pub sweep: sweep::ShardArgs,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum RiskObjective {
    Exponential,
    MeanVariance,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PairingArg {
    Independent,
    Mirrored,
}

impl From<PairingArg> for Pairing {
    fn from(arg: PairingArg) -> Self {
        match arg {
            PairingArg::Independent => Pairing::Independent,
            PairingArg::Mirrored => Pairing::Mirrored,
        }
    }
}

impl RiskObjective {
    fn at(self, gamma: f64) -> Objective {
        match self {
            RiskObjective::Exponential => Objective::Exponential { gamma },
            RiskObjective::MeanVariance => Objective::MeanVariance { gamma },
        }
    }
}

impl Algo {
    fn algorithm(self, epsilon: f64, args: &Args) -> Algorithm {
        let learning_rate = args.learning_rate.unwrap_or(0.01);
        match self {
            Algo::Pg => Algorithm::Pg { learning_rate },
            Algo::Npg => Algorithm::Npg {
                kl_bound: args.kl_bound.unwrap_or(0.1),
                damping: 1e-4,
            },
            Algo::Ppo => Algorithm::Ppo {
                surrogate: Surrogate::Clipped { epsilon: 0.2 },
                epochs: 10,
                learning_rate,
            },
            Algo::Reps => Algorithm::Reps {
                epsilon,
                min_sigma: 0.05,
                ridge: 0.0,
            },
        }
    }

    fn min_sigma(self) -> f64 {
        match self {
            Algo::Npg => 0.1,
            _ => 0.0,
        }
    }

    fn iterations(self) -> usize {
        match self {
            Algo::Pg | Algo::Ppo => 2000,
            Algo::Npg => 3000,
            Algo::Reps => 800,
        }
    }
}

/// One run's result, a JSON line.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunResult {
    pub algo: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gamma: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epsilon: Option<f64>,
    pub seed: u64,
    /// `E[R]` and `Var[R]` of the learnt allocation softmax(μ).
    #[serde(rename = "mean_R")]
    pub mean_r: f64,
    #[serde(rename = "var_R")]
    pub var_r: f64,
    /// Its objective: `E[R]` − γ/2·`Var[R]`, the exponential utility and mean-variance alike
    /// for Gaussian R (the mean for REPS).
    #[serde(rename = "J_risk")]
    pub j_risk: f64,
    /// The objective of the stochastic final policy, its exploration included.
    #[serde(rename = "J_policy")]
    pub j_policy: f64,
    /// The analytic optimum of that objective over allocations.
    #[serde(rename = "J_optimum")]
    pub j_optimum: f64,
    /// The final exploration, mean σ over θ's components.
    pub sigma: f64,
    /// The effective sample size of the objective's gradient weights on one batch of
    /// the final policy (`--samples` episodes): how many episodes its last steps rested
    /// on.
    pub ess: f64,
    /// The learnt allocation softmax(μ).
    pub allocation: Vec<f64>,
}

pub fn run(args: &Args, source: Source) -> Result<(), Failure> {
    let reps = args.algo == Algo::Reps;
    let portfolio = if reps {
        Portfolio::equal_means()
    } else {
        Portfolio::thesis()
    };
    let parameters = if reps { &args.epsilons } else { &args.gammas };
    if let Some(bad) = parameters
        .iter()
        .find(|p| !p.is_finite() || (reps && **p <= 0.0))
    {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "{} must be finite{}: got {bad}",
            if reps { "--epsilons" } else { "--gammas" },
            if reps { " and > 0" } else { "" }
        )));
    }
    let floor = args.min_sigma.unwrap_or(args.algo.min_sigma());
    if !(floor >= 0.0 && floor.is_finite() && args.max_sigma > floor) {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--min-sigma must be finite and ≥ 0, and --max-sigma above it: got {floor} and {}",
            args.max_sigma
        )));
    }
    if args
        .kl_bound
        .is_some_and(|kl| !(kl > 0.0 && kl.is_finite()))
    {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--kl-bound must be finite and > 0"
        )));
    }
    if args.samples < 2 {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--samples must be at least 2"
        )));
    }
    // The folder is made before the learning, so a bad one fails at once.
    learning::out_dir(&args.output.out)?;
    let iterations = args.iterations.unwrap_or(args.algo.iterations());
    let specs = run_specs(args, parameters, iterations);
    let runs = sweep::gather(
        &source,
        specs,
        swept,
        |r: &RunResult| sweep::key(parameter_of(r), r.seed),
        |specs| learn(args, &portfolio, specs, iterations, floor),
    )?;
    report::publish(
        &args.output,
        || runs.print_json(),
        || print_summary(&runs.rows, parameters, reps),
        |folder| {
            write_outputs(
                folder,
                runs.outcomes.as_deref(),
                &runs.rows,
                parameters,
                reps,
                &portfolio,
            )
        },
    )
}

/// Learns the runs of `specs` and judges each.
fn learn(
    args: &Args,
    portfolio: &Portfolio,
    specs: &[RunSpec],
    iterations: usize,
    floor: f64,
) -> Result<(Vec<RunResult>, Vec<RunOutcome>), Failure> {
    let reps = args.algo == Algo::Reps;
    let bar = progress::bar(
        (specs.len() * iterations) as u64,
        args.output.quiet,
        "portfolio",
    );
    let start = std::time::Instant::now();
    let ceiling = if reps { f64::INFINITY } else { args.max_sigma };
    let outcomes = learning::run_all(
        portfolio,
        specs,
        |_| {
            initial_policy(portfolio)
                .with_min_sigma(floor)
                .with_max_sigma(ceiling)
        },
        &bar,
    )?;
    bar.finish_and_clear();
    if !args.output.quiet {
        rally_program::errln!(
            "{} runs in {:.1} s",
            specs.len(),
            start.elapsed().as_secs_f64()
        );
    }
    let results = outcomes
        .iter()
        .map(|o| evaluate(portfolio, o, reps))
        .collect();
    Ok((results, outcomes))
}

fn run_specs(args: &Args, parameters: &[f64], iterations: usize) -> Vec<RunSpec> {
    let reps = args.algo == Algo::Reps;
    parameters
        .iter()
        .flat_map(|&p| {
            (0..args.seeds).map(move |seed| RunSpec {
                algorithm: args.algo.algorithm(p, args),
                objective: if reps {
                    Objective::Neutral
                } else {
                    args.objective.at(p)
                },
                seed,
                iterations,
                episodes: args.samples,
                pairing: args.pairing.into(),
            })
        })
        .collect()
}

/// θ ~ N(0, I): the equal allocation on average, with room to explore.
pub fn initial_policy(portfolio: &Portfolio) -> GaussianPolicy {
    let n = portfolio.assets();
    GaussianPolicy::episodic(&DVector::zeros(n), &DVector::from_element(n, 1.0))
}

/// The learnt allocation x = softmax(μ) of the final policy, judged exactly: R is
/// Gaussian given x, so `E[R]`, `Var[R]` and the exponential utility are closed forms. Also
/// the stochastic policy's own utility (exploration included), from 20 000 allocations
/// it samples: E[exp(−γR)] = E_θ[exp(−γm(θ) + γ²v(θ)/2)].
pub fn evaluate(portfolio: &Portfolio, outcome: &RunOutcome, reps: bool) -> RunResult {
    let policy = &outcome.policy;
    let gamma = outcome.spec.objective.gamma();
    let mean_theta: Vec<f64> = policy.weights().row(0).iter().copied().collect();
    let allocation = softmax(&mean_theta);
    let (mean_r, var_r) = portfolio.moments(&allocation);
    let mut rng = SmallRng::seed_from_u64(0xE7A1 ^ outcome.spec.seed);
    let mut theta = vec![0.0; portfolio.assets()];
    let batch: Vec<f64> = (0..outcome.spec.episodes)
        .map(|_| {
            policy.sample(&[1.0], &mut rng, &mut theta);
            portfolio.rollout(&[], &theta, &mut rng)
        })
        .collect();
    let ess = outcome.objective.effective_sample_size(&batch);
    // (E[R | x], Var[R | x]) of allocations the stochastic policy samples.
    let sampled: Vec<(f64, f64)> = (0..20_000)
        .map(|_| {
            policy.sample(&[1.0], &mut rng, &mut theta);
            portfolio.moments(&softmax(&theta))
        })
        .collect();
    let n = sampled.len() as f64;
    let (j_risk, j_policy, j_optimum) = if reps || gamma == 0.0 {
        let policy_mean = sampled.iter().map(|(m, _)| m).sum::<f64>() / n;
        (mean_r, policy_mean, portfolio.means.max())
    } else {
        let optimum = portfolio.optimal_allocation(gamma);
        let j_policy = match outcome.spec.objective {
            // E[exp(−γR)] = E_θ[exp(−γm(θ) + γ²v(θ)/2)].
            Objective::Exponential { .. } => {
                -log_mean_exp(
                    sampled
                        .iter()
                        .map(|(m, v)| -gamma * m + 0.5 * gamma * gamma * v),
                ) / gamma
            }
            // Var[R] = E_θ[v(θ)] + Var_θ[m(θ)].
            _ => {
                let mean = sampled.iter().map(|(m, _)| m).sum::<f64>() / n;
                let spread = sampled.iter().map(|(m, _)| (m - mean).powi(2)).sum::<f64>() / n;
                let within = sampled.iter().map(|(_, v)| v).sum::<f64>() / n;
                mean - 0.5 * gamma * (within + spread)
            }
        };
        (
            portfolio.utility(&allocation, gamma),
            j_policy,
            portfolio.utility(&optimum, gamma),
        )
    };
    RunResult {
        algo: outcome.spec.algorithm.name().to_owned(),
        gamma: (!reps).then_some(gamma),
        epsilon: reps.then(|| swept(&outcome.spec)),
        seed: outcome.spec.seed,
        mean_r,
        var_r,
        j_risk,
        j_policy,
        j_optimum,
        sigma: policy.sigma().mean(),
        ess,
        allocation: allocation.iter().copied().collect(),
    }
}

/// The swept value of a run: ε for REPS, γ otherwise.
fn swept(spec: &RunSpec) -> f64 {
    match spec.algorithm {
        Algorithm::Reps { epsilon, .. } => epsilon,
        _ => spec.objective.gamma(),
    }
}

fn parameter_of(result: &RunResult) -> f64 {
    result.gamma.or(result.epsilon).unwrap_or(0.0)
}

fn print_summary(results: &[RunResult], parameters: &[f64], reps: bool) {
    let name = if reps { "ε" } else { "γ" };
    rally_program::outln!(
        "{:>8} {:>14} {:>14} {:>14} {:>10} {:>10} {:>9}",
        name,
        "E[R]",
        "Var[R]",
        "J_risk",
        "optimum",
        "gap %",
        "ESS"
    );
    for &p in parameters {
        let runs: Vec<&RunResult> = results.iter().filter(|r| parameter_of(r) == p).collect();
        // A shard may hold none of a parameter's runs.
        if runs.is_empty() {
            continue;
        }
        let (mean, mean_sd) = learning::mean_std(runs.iter().map(|r| r.mean_r));
        let (var, var_sd) = learning::mean_std(runs.iter().map(|r| r.var_r));
        let (j, j_sd) = learning::mean_std(runs.iter().map(|r| r.j_risk));
        let optimum = runs.first().map_or(f64::NAN, |r| r.j_optimum);
        let worst_gap = runs
            .iter()
            .map(|r| 100.0 * (r.j_optimum - r.j_risk) / r.j_optimum.abs())
            .fold(f64::NEG_INFINITY, f64::max);
        let (ess, _) = learning::mean_std(runs.iter().map(|r| r.ess));
        rally_program::outln!(
            "{p:>8} {mean:>8.4}±{mean_sd:<5.3} {var:>8.4}±{var_sd:<5.3} {j:>8.4}±{j_sd:<5.3} {optimum:>10.4} {:>10} {ess:>9.1}",
            if reps {
                "-".to_owned()
            } else {
                format!("{worst_gap:.3}")
            }
        );
    }
    if !reps {
        rally_program::outln!(
            "gap: the worst seed's distance below the optimum; ESS: the episodes of a batch \
             the final gradient rests on, mean over seeds"
        );
    }
}

#[derive(Serialize)]
struct RunRow<'a> {
    algo: &'a str,
    parameter: f64,
    seed: u64,
    mean_r: f64,
    var_r: f64,
    j_risk: f64,
    j_optimum: f64,
    allocation: String,
}

/// The runs' CSV and figures; the learning curves only with `outcomes` (runs learnt
/// here: merged shards bring their results, and their curves stay in each shard's own
/// `--out` folder).
fn write_outputs(
    dir: &Path,
    outcomes: Option<&[RunOutcome]>,
    results: &[RunResult],
    parameters: &[f64],
    reps: bool,
    portfolio: &Portfolio,
) -> Result<(), Failure> {
    let algo = results.first().map_or("pg", |r| r.algo.as_str());
    // A shard's folder shows the parameters it ran.
    let parameters: Vec<f64> = parameters
        .iter()
        .copied()
        .filter(|&p| results.iter().any(|r| parameter_of(r) == p))
        .collect();
    let figures = Figures {
        dir,
        prefix: format!("portfolio_{algo}"),
        algo,
        name: if reps { "ε" } else { "γ" },
        parameters: &parameters,
        results,
    };
    figures.runs_csv()?;
    figures.returns()?;
    figures.moments()?;
    figures.allocations(portfolio.assets())?;
    if let Some(outcomes) = outcomes {
        figures.convergence(outcomes, reps)?;
    }
    Ok(())
}

/// The portfolio sweep's files in `dir`, each named `<prefix>_<what>`.
struct Figures<'a> {
    dir: &'a std::path::Path,
    prefix: String,
    algo: &'a str,
    /// The swept parameter's symbol.
    name: &'static str,
    parameters: &'a [f64],
    results: &'a [RunResult],
}

impl Figures<'_> {
    fn path(&self, file: &str) -> std::path::PathBuf {
        self.dir.join(format!("{}_{file}", self.prefix))
    }

    fn by_parameter(&self, p: f64) -> impl Iterator<Item = &RunResult> {
        self.results.iter().filter(move |r| parameter_of(r) == p)
    }

    /// `series` drawn to `<prefix>_<file>.png`, titled "Portfolio (`algo`): `what`".
    fn plot(
        &self,
        file: &str,
        what: &str,
        (x_label, y_label, x_scale): (&str, &str, Scale),
        series: &[Series],
    ) -> Result<(), Failure> {
        let title = format!("Portfolio ({}): {what}", self.algo);
        let chart = Chart {
            title: &title,
            x_label,
            y_label,
            x_scale,
        };
        plot::lines(&self.path(&format!("{file}.png")), &chart, series).map_err(Failure::failed)
    }

    fn runs_csv(&self) -> Result<(), Failure> {
        learning::write_csv(
            &self.path("runs.csv"),
            self.results.iter().map(|r| RunRow {
                algo: &r.algo,
                parameter: parameter_of(r),
                seed: r.seed,
                mean_r: r.mean_r,
                var_r: r.var_r,
                j_risk: r.j_risk,
                j_optimum: r.j_optimum,
                allocation: r
                    .allocation
                    .iter()
                    .map(|x| format!("{x:.6}"))
                    .collect::<Vec<_>>()
                    .join(" "),
            }),
        )
    }

    /// Return distributions: the mixture over seeds of each run's N(E\[R\], Var\[R\]).
    fn returns(&self) -> Result<(), Failure> {
        let distributions: Vec<Series> = self
            .parameters
            .iter()
            .map(|&p| Series {
                name: format!("{} = {p}", self.name),
                points: mixture_density(&self.by_parameter(p).collect::<Vec<_>>()),
            })
            .collect();
        self.plot(
            "returns",
            "distribution of R of the final policy",
            ("R", "density", Scale::Linear),
            &distributions,
        )
    }

    fn moments(&self) -> Result<(), Failure> {
        let moments = |f: fn(&RunResult) -> f64| {
            self.parameters
                .iter()
                .map(|&p| (p, learning::mean_std(self.by_parameter(p).map(f)).0))
                .collect::<Vec<_>>()
        };
        let series = [
            Series {
                name: "E[R]".into(),
                points: moments(|r| r.mean_r),
            },
            Series {
                name: "Var[R]".into(),
                points: moments(|r| r.var_r),
            },
        ];
        self.plot(
            "mean_variance",
            &format!("E[R] and Var[R] against {}", self.name),
            (self.name, "", Scale::SymLog),
            &series,
        )
    }

    fn allocations(&self, assets: usize) -> Result<(), Failure> {
        let allocations: Vec<Series> = self
            .parameters
            .iter()
            .map(|&p| {
                let runs: Vec<&RunResult> = self.by_parameter(p).collect();
                let points = (0..assets)
                    .map(|i| {
                        let x =
                            runs.iter().map(|r| r.allocation[i]).sum::<f64>() / runs.len() as f64;
                        ((i + 1) as f64, x)
                    })
                    .collect();
                Series {
                    name: format!("{} = {p}", self.name),
                    points,
                }
            })
            .collect();
        self.plot(
            "allocation",
            "allocation (asset 1 riskiest)",
            ("asset", "share of capital", Scale::Linear),
            &allocations,
        )
    }

    fn convergence(&self, outcomes: &[RunOutcome], reps: bool) -> Result<(), Failure> {
        learning::write_csv(
            &self.path("convergence.csv"),
            learning::curve_rows(outcomes, swept),
        )?;
        let convergence = learning::mean_curves(
            outcomes,
            self.parameters,
            swept,
            |it| it.objective,
            self.name,
        );
        let objective = if reps { "E[R]" } else { "J_risk" };
        self.plot(
            "convergence",
            "objective on each batch, mean over seeds",
            ("iteration", objective, Scale::Linear),
            &convergence,
        )
    }
}

/// The density of the equal mixture of the runs' N(E\[R\], Var\[R\]) at 301 points over
/// ±4 σ of them all.
fn mixture_density(runs: &[&RunResult]) -> Vec<(f64, f64)> {
    let lo = runs
        .iter()
        .map(|r| r.mean_r - 4.0 * r.var_r.sqrt())
        .fold(f64::INFINITY, f64::min);
    let hi = runs
        .iter()
        .map(|r| r.mean_r + 4.0 * r.var_r.sqrt())
        .fold(f64::NEG_INFINITY, f64::max);
    (0..=300)
        .map(|k| {
            let x = lo + (hi - lo) * k as f64 / 300.0;
            let density = runs
                .iter()
                .map(|r| {
                    let s = r.var_r.sqrt().max(1e-9);
                    (-(x - r.mean_r).powi(2) / (2.0 * s * s)).exp()
                        / (s * (std::f64::consts::TAU).sqrt())
                })
                .sum::<f64>()
                / runs.len() as f64;
            (x, density)
        })
        .collect()
}
