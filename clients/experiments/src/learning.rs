//! What the policy-search experiments share: running many seeded learning runs in
//! parallel with one progress bar, and writing their outputs.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::ProgressBar;
use rally_core::policy::GaussianPolicy;
use rally_core::policy_search::{Algorithm, Iteration, Pairing, Task, Trainer};
use rally_core::risk::Objective;
use rayon::prelude::*;
use serde::Serialize;

use rally_figures::Series;
use rally_program::failure::Failure;

/// Where an experiment's results go.
#[derive(Debug, clap::Args)]
pub struct OutputArgs {
    /// Write the CSV and the figures into this folder.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// One JSON object per row (a run, an estimator, a cell) on stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// One learning run to do.
#[derive(Clone, Debug)]
pub struct RunSpec {
    pub algorithm: Algorithm,
    pub objective: Objective,
    pub seed: u64,
    pub iterations: usize,
    pub episodes: usize,
    pub pairing: Pairing,
}

/// A finished run: its final policy and its learning curve.
pub struct RunOutcome {
    pub spec: RunSpec,
    pub policy: GaussianPolicy,
    /// The objective at the end: an adaptive one (the variance bound's λ) has moved.
    pub objective: Objective,
    pub curve: Vec<Iteration>,
}

/// Runs every spec from `initial(spec)`, the runs in parallel (each run's batches
/// serially, which is the better split when runs outnumber cores).
pub fn run_all<T: Task>(
    task: &T,
    specs: &[RunSpec],
    initial: impl Fn(&RunSpec) -> GaussianPolicy + Sync,
    bar: &ProgressBar,
) -> Result<Vec<RunOutcome>, Failure> {
    specs
        .par_iter()
        .map(|spec| {
            let policy = initial(spec);
            let rule = spec.algorithm.build(spec.objective).map_err(|e| {
                Failure::BadInput(anyhow::anyhow!("{}: {e}", spec.algorithm.name()))
            })?;
            let mut trainer = Trainer::new(task, policy, rule, spec.episodes, spec.seed);
            trainer.pairing = spec.pairing;
            let mut curve = Vec::with_capacity(spec.iterations);
            for _ in 0..spec.iterations {
                let iteration = trainer.step().map_err(|e| {
                    Failure::Failed(anyhow::anyhow!(
                        "{} run with seed {}: {e}",
                        spec.algorithm.name(),
                        spec.seed
                    ))
                })?;
                curve.push(iteration);
                bar.inc(1);
            }
            Ok(RunOutcome {
                spec: spec.clone(),
                objective: trainer.objective(),
                policy: trainer.policy,
                curve,
            })
        })
        .collect()
}

/// Creates the output folder.
pub fn out_dir(out: &Option<PathBuf>) -> Result<Option<&Path>, Failure> {
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating {}", dir.display()))
            .map_err(Failure::failed)?;
    }
    Ok(out.as_deref())
}

/// One JSON object per line on stdout.
pub fn print_json_lines<R: Serialize>(rows: &[R]) -> Result<(), Failure> {
    let mut stdout = std::io::stdout().lock();
    for row in rows {
        let line = serde_json::to_string(row).map_err(|e| Failure::Failed(e.into()))?;
        writeln!(stdout, "{line}").map_err(|e| Failure::Failed(e.into()))?;
    }
    Ok(())
}

pub use rally_program::write_csv;

/// Mean and (population) variance.
pub fn mean_variance(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    (
        mean,
        values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n,
    )
}

/// Mean and standard deviation over seeds.
pub fn mean_std(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mean, variance) = mean_variance(&values.collect::<Vec<_>>());
    (mean, variance.sqrt())
}

/// One row of a learning curve, for CSV.
#[derive(Serialize)]
pub struct CurveRow<'a> {
    pub algo: &'a str,
    pub parameter: f64,
    pub seed: u64,
    pub iteration: u64,
    pub objective: f64,
    pub mean_return: f64,
    pub variance_return: f64,
    pub kl: f64,
    pub exploration: f64,
}

pub fn curve_rows<'a>(
    outcomes: &'a [RunOutcome],
    parameter: impl Fn(&RunSpec) -> f64 + 'a,
) -> impl Iterator<Item = CurveRow<'a>> + 'a {
    outcomes.iter().flat_map(move |o| {
        let p = parameter(&o.spec);
        o.curve.iter().map(move |it| CurveRow {
            algo: o.spec.algorithm.name(),
            parameter: p,
            seed: o.spec.seed,
            iteration: it.index,
            objective: it.objective,
            mean_return: it.mean_return,
            variance_return: it.variance_return,
            kl: it.update.kl,
            exploration: it.exploration,
        })
    })
}

/// One series per swept value (`name` = value): `value` of each iteration, averaged
/// over that value's seeds.
pub fn mean_curves(
    outcomes: &[RunOutcome],
    swept_values: &[f64],
    swept: impl Fn(&RunSpec) -> f64,
    value: impl Fn(&Iteration) -> f64,
    name: &str,
) -> Vec<Series> {
    swept_values
        .iter()
        .map(|&p| {
            let runs: Vec<&RunOutcome> = outcomes.iter().filter(|o| swept(&o.spec) == p).collect();
            let len = runs.iter().map(|o| o.curve.len()).min().unwrap_or(0);
            let points = (0..len)
                .map(|k| {
                    let sum: f64 = runs.iter().map(|o| value(&o.curve[k])).sum();
                    (k as f64, sum / runs.len() as f64)
                })
                .collect();
            Series {
                name: format!("{name} = {p}"),
                points,
            }
        })
        .collect()
}

/// serde_json writes a NaN as `null`: read it back as the NaN it was (a measurement of
/// nothing), so that a sweep's shards merge.
pub fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    use serde::Deserialize as _;
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// `rows` in groups of one `key` each, in the order the keys first come (a sweep's rows
/// of one setting are next to each other; a key that comes back joins its group).
pub fn grouped<R, K: PartialEq>(rows: &[R], key: impl Fn(&R) -> K) -> Vec<(K, Vec<&R>)> {
    let mut groups: Vec<(K, Vec<&R>)> = Vec::new();
    for row in rows {
        let k = key(row);
        match groups.iter_mut().find(|(g, _)| *g == k) {
            Some((_, members)) => members.push(row),
            None => groups.push((k, vec![row])),
        }
    }
    groups
}
