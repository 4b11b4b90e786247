//! `rally exp toy-contextual` (thesis ch. 4.2.4): the toy throw from a random start
//! s = [x₀, y₀], learnt by risk-sensitive PPO with a contextual policy N(Mᵀφ(s), Σ) on
//! random Fourier features; figures as Figs. 4.10 and A.5.

use nalgebra::DVector;
use rally_core::policy::{Features, GaussianPolicy, RandomFourierFeatures, mean_pairwise_distance};
use rally_core::policy_search::{Algorithm, Surrogate, Task};
use rally_core::tasks::ToyThrow;
use rand::SeedableRng;
use rand::rngs::SmallRng;

use crate::learning::{self, RunOutcome};
use crate::sweep::{self, Source};
use crate::toy::{self, RunResult};
use rally_program::failure::Failure;
use rally_program::progress;

const THESIS_GAMMAS: [f64; 12] = [
    -1000.0, -100.0, -10.0, -1.0, -0.1, -0.01, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0,
];

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Risk factors; negative is risk-seeking.
    #[arg(long, value_delimiter = ',', default_values_t = THESIS_GAMMAS, allow_negative_numbers = true)]
    gammas: Vec<f64>,
    #[arg(long, default_value_t = 5)]
    seeds: u64,
    #[arg(long, default_value_t = 300)]
    iterations: usize,
    /// Episodes per iteration.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Random Fourier features, the bias among them.
    #[arg(long, default_value_t = 50)]
    features: usize,
    /// Adam's step; with ten epochs per batch, larger steps collapse σ before the
    /// context mapping is found.
    #[arg(long, default_value_t = 0.003)]
    learning_rate: f64,
    #[command(flatten)]
    output: learning::OutputArgs,
    #[command(flatten)]
    pub sweep: sweep::ShardArgs,
}

pub fn run(args: &Args, source: Source) -> Result<(), Failure> {
    toy::check_sweep(&args.gammas, args.samples)?;
    if args.features == 0 {
        return Err(Failure::BadInput(anyhow::anyhow!(
            "--features must be at least 1 (the bias)"
        )));
    }
    // The folder is made before the learning, so a bad one fails at once.
    learning::out_dir(&args.output.out)?;
    let task = ToyThrow::contextual();
    let ppo = Algorithm::Ppo {
        surrogate: Surrogate::Clipped { epsilon: 0.2 },
        epochs: 10,
        learning_rate: args.learning_rate,
    };
    let specs = toy::gamma_sweep(ppo, &args.gammas, args.seeds, args.iterations, args.samples);
    let runs = toy::gather(&source, specs, |specs| {
        let bar = progress::bar(
            (specs.len() * args.iterations) as u64,
            args.output.quiet,
            "toy-contextual",
        );
        let outcomes = learning::run_all(
            &task,
            specs,
            |spec| initial_policy(&task, args.features, spec.seed),
            &bar,
        )?;
        bar.finish_and_clear();
        let results: Vec<RunResult> = outcomes.iter().map(|o| evaluate(&task, o)).collect();
        Ok((results, outcomes))
    })?;
    toy::publish(
        &args.output,
        "toy_contextual",
        "Contextual toy throw (PPO)",
        &runs,
        &args.gammas,
    )
}

/// u ~ N([3, 3], I) in every context, on `count` RFFs drawn from `seed` with the
/// bandwidth the thesis suggests: the mean pairwise distance of 200 sampled starts.
fn initial_policy(task: &ToyThrow, count: usize, seed: u64) -> GaussianPolicy {
    let mut rng = SmallRng::seed_from_u64(0xF0_u64 ^ seed);
    let starts: Vec<DVector<f64>> = (0..200)
        .map(|_| {
            let mut s = DVector::zeros(2);
            task.sample_context(&mut rng, s.as_mut_slice());
            s
        })
        .collect();
    let bandwidth = mean_pairwise_distance(&starts).unwrap_or(1.0);
    let features =
        Features::RandomFourier(RandomFourierFeatures::new(count, 2, bandwidth, &mut rng));
    GaussianPolicy::contextual(
        features,
        &DVector::from_row_slice(&[3.0, 3.0]),
        &DVector::from_element(2, 1.0),
    )
}

/// The final policy on 20 000 fresh starts and throws, exploration included. `v0` is the
/// mean launch speed |Mᵀφ(s)| over starts; `var_x1` the variance of x₁ with the mean
/// action, so it holds the system noise and the spread of the starts, not exploration.
fn evaluate(task: &ToyThrow, outcome: &RunOutcome) -> RunResult {
    let policy = &outcome.policy;
    let mut rng = SmallRng::seed_from_u64(0x70E ^ outcome.spec.seed);
    let n = 20_000;
    let mut phi = vec![0.0; policy.feature_count()];
    let (mut s, mut u, mut mean) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    let (mut x1s, mut costs, mut greedy_x1s, mut speeds) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for _ in 0..n {
        task.sample_context(&mut rng, &mut s);
        policy.features().evaluate(&s, &mut phi);
        policy.sample(&phi, &mut rng, &mut u);
        let x1 = task.sample_landing(&s, &u, &mut rng);
        x1s.push(x1);
        costs.push((task.target - x1).abs());
        policy.mean(&phi, &mut mean);
        greedy_x1s.push(task.sample_landing(&s, &mean, &mut rng));
        speeds.push(mean[0].hypot(mean[1]));
    }
    let (mean_x1, _) = learning::mean_variance(&x1s);
    let (cost, var_cost) = learning::mean_variance(&costs);
    RunResult {
        gamma: outcome.spec.objective.gamma(),
        seed: outcome.spec.seed,
        v0: learning::mean_variance(&speeds).0,
        error: task.target - mean_x1,
        cost,
        var_cost,
        var_x1: learning::mean_variance(&greedy_x1s).1,
    }
}
