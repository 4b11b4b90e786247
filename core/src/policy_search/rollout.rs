//! Episodes: the task a policy is learned on, and a batch of sampled episodes.

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::rngs::SmallRng;
use rayon::prelude::*;

use crate::policy::GaussianPolicy;

/// Episodes per random stream. Each chunk of a batch draws from its own stream, seeded
/// from (seed, iteration, chunk), so a batch is the same whether it ran on one thread or
/// many.
const CHUNK: usize = 64;

/// An episodic task: a context distribution μ(s) and the stochastic return R(θ, s) of
/// one rollout with movement parameters θ (eq. 2.2).
pub trait Task: Sync {
    /// The dimension of s; 0 for a task with one situation.
    fn context_dim(&self) -> usize {
        0
    }

    /// s ~ μ(s) into `out`.
    fn sample_context(&self, _rng: &mut SmallRng, _out: &mut [f64]) {}

    /// One rollout's return.
    fn rollout(&self, context: &[f64], theta: &[f64], rng: &mut SmallRng) -> f64;
}

/// N episodes, one per column: context s, its features φ(s), θ ~ π(·|s), and R.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    pub contexts: DMatrix<f64>,
    pub features: DMatrix<f64>,
    pub actions: DMatrix<f64>,
    pub returns: Vec<f64>,
}

impl Batch {
    /// Room for `episodes` episodes of `task` under `policy`.
    pub fn new(task: &impl Task, policy: &GaussianPolicy, episodes: usize) -> Self {
        Self {
            contexts: DMatrix::zeros(task.context_dim(), episodes),
            features: DMatrix::zeros(policy.feature_count(), episodes),
            actions: DMatrix::zeros(policy.action_dim(), episodes),
            returns: vec![0.0; episodes],
        }
    }

    /// A batch of episodes played elsewhere — on a robot, by rallyd — with θ sampled
    /// from `policy`: each episode's context, θ and return.
    pub fn from_episodes<'a>(
        policy: &GaussianPolicy,
        episodes: impl ExactSizeIterator<Item = (&'a [f64], &'a [f64], f64)>,
    ) -> Self {
        let n = episodes.len();
        let mut episodes = episodes.peekable();
        let context_dim = episodes.peek().map_or(0, |(context, _, _)| context.len());
        let mut batch = Self {
            contexts: DMatrix::zeros(context_dim, n),
            features: DMatrix::zeros(policy.feature_count(), n),
            actions: DMatrix::zeros(policy.action_dim(), n),
            returns: vec![0.0; n],
        };
        for (i, (context, theta, ret)) in episodes.enumerate() {
            column_mut(&mut batch.contexts, i).copy_from_slice(context);
            policy
                .features()
                .evaluate(context, column_mut(&mut batch.features, i));
            column_mut(&mut batch.actions, i).copy_from_slice(theta);
            batch.returns[i] = ret;
        }
        batch
    }

    pub fn len(&self) -> usize {
        self.returns.len()
    }

    pub fn is_empty(&self) -> bool {
        self.returns.is_empty()
    }

    pub fn features_of(&self, episode: usize) -> &[f64] {
        column(&self.features, episode)
    }

    pub fn action_of(&self, episode: usize) -> &[f64] {
        column(&self.actions, episode)
    }

    /// Samples every episode afresh: contexts and θ from `policy`, then the rollouts,
    /// in parallel when `parallel`. Deterministic in (`seed`, `iteration`).
    pub fn collect(
        &mut self,
        task: &impl Task,
        policy: &GaussianPolicy,
        seed: u64,
        iteration: u64,
        parallel: bool,
    ) {
        let n = self.len();
        let chunks = n.div_ceil(CHUNK);
        // Contexts and θ first (cheap), one stream per chunk.
        for chunk in 0..chunks {
            let mut rng = SmallRng::seed_from_u64(stream_seed(seed, iteration, 2 * chunk as u64));
            for i in chunk * CHUNK..((chunk + 1) * CHUNK).min(n) {
                let context = column_mut(&mut self.contexts, i);
                task.sample_context(&mut rng, context);
                let (contexts, features) = (&self.contexts, &mut self.features);
                policy
                    .features()
                    .evaluate(column(contexts, i), column_mut(features, i));
                policy.sample(
                    column(&self.features, i),
                    &mut rng,
                    column_mut(&mut self.actions, i),
                );
            }
        }
        // Then the rollouts, the expensive part.
        let (contexts, actions) = (&self.contexts, &self.actions);
        let run_chunk = |(chunk, returns): (usize, &mut [f64])| {
            let mut rng =
                SmallRng::seed_from_u64(stream_seed(seed, iteration, 2 * chunk as u64 + 1));
            for (k, r) in returns.iter_mut().enumerate() {
                let i = chunk * CHUNK + k;
                *r = task.rollout(column(contexts, i), column(actions, i), &mut rng);
            }
        };
        if parallel {
            self.returns
                .par_chunks_mut(CHUNK)
                .enumerate()
                .for_each(run_chunk);
        } else {
            self.returns
                .chunks_mut(CHUNK)
                .enumerate()
                .for_each(run_chunk);
        }
    }
}

/// Column `i` of a column-major matrix as a slice.
pub fn column(m: &DMatrix<f64>, i: usize) -> &[f64] {
    let rows = m.nrows();
    &m.as_slice()[i * rows..(i + 1) * rows]
}

fn column_mut(m: &mut DMatrix<f64>, i: usize) -> &mut [f64] {
    let rows = m.nrows();
    &mut m.as_mut_slice()[i * rows..(i + 1) * rows]
}

/// SplitMix64 over the triple: independent, well-mixed seeds for every stream.
fn stream_seed(seed: u64, iteration: u64, stream: u64) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(iteration.wrapping_mul(0xD1B5_4A32_D192_ED03))
        .wrapping_add(stream.wrapping_mul(0x8CB9_2BA7_2F3D_8DD7));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
