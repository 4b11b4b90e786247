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

    /// Whether the system plays θ as planned in `context` (within its motors' limits,
    /// say); every θ unless the task says otherwise. Exploration may draw θ again when
    /// not ([`Batch::collect`]).
    fn admissible(&self, _context: &[f64], _theta: &[f64]) -> bool {
        true
    }
}

/// How a batch draws its episodes' θ.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Pairing {
    /// Every θ on its own from π.
    #[default]
    Independent,
    /// Antithetic pairs (PGPE's symmetric sampling, Sehnke et al. 2010): θ and its
    /// mirror 2μ(s) − θ in the same context, both rolled out on the same random stream
    /// (common random numbers). Each θ still follows π, so every estimator stays what it
    /// was; but in a pair's likelihood-ratio terms the task's own noise cancels, as the
    /// pair's returns differ only by what θ changed. The mean's gradient then no longer
    /// grows noisier as σ shrinks.
    Mirrored,
}

/// N episodes, one per column: context s, its features φ(s), θ ~ π(·|s), and R.
#[derive(Clone, Debug, PartialEq)]
pub struct Batch {
    /// The contexts s, one column each.
    pub contexts: DMatrix<f64>,
    /// Their features φ(s).
    pub features: DMatrix<f64>,
    /// The θ played.
    pub actions: DMatrix<f64>,
    /// The returns R.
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

    /// Episodes in the batch.
    pub fn len(&self) -> usize {
        self.returns.len()
    }

    /// Whether it has none.
    pub fn is_empty(&self) -> bool {
        self.returns.is_empty()
    }

    /// φ(s) of `episode`.
    pub fn features_of(&self, episode: usize) -> &[f64] {
        column(&self.features, episode)
    }

    /// θ of `episode`.
    pub fn action_of(&self, episode: usize) -> &[f64] {
        column(&self.actions, episode)
    }

    /// Samples every episode afresh: contexts and θ from `policy`, then the rollouts,
    /// in parallel when `parallel`. Deterministic in (`seed`, `iteration`).
    ///
    /// θ is drawn up to `draws` times until the task admits it ([`Task::admissible`]);
    /// the last draw is kept either way. With more than one draw, θ follows π truncated
    /// to what the task admits, which the regression methods take as it is but a
    /// likelihood-ratio gradient does not: those keep `draws` = 1. With
    /// [`Pairing::Mirrored`] the first of a pair is redrawn so, and its mirror kept as
    /// it comes.
    #[allow(clippy::too_many_arguments)]
    pub fn collect(
        &mut self,
        task: &impl Task,
        policy: &GaussianPolicy,
        seed: u64,
        iteration: u64,
        parallel: bool,
        draws: usize,
        pairing: Pairing,
    ) {
        let chunks = self.len().div_ceil(CHUNK);
        let work: Vec<Chunk> = chunk_blocks(&mut self.contexts, chunks)
            .into_iter()
            .zip(chunk_blocks(&mut self.features, chunks))
            .zip(chunk_blocks(&mut self.actions, chunks))
            .zip(self.returns.chunks_mut(CHUNK))
            .enumerate()
            .map(
                |(index, (((contexts, features), actions), returns))| Chunk {
                    index: index as u64,
                    contexts,
                    features,
                    actions,
                    returns,
                },
            )
            .collect();
        let play = |chunk: Chunk| chunk.play(task, policy, seed, iteration, draws, pairing);
        if parallel {
            work.into_par_iter().for_each(play);
        } else {
            work.into_iter().for_each(play);
        }
    }
}

/// [`CHUNK`] episodes of a batch: their columns, and their own two random streams.
/// [`CHUNK`] is even, so mirrored pairs never straddle two chunks.
struct Chunk<'b> {
    index: u64,
    contexts: &'b mut [f64],
    features: &'b mut [f64],
    actions: &'b mut [f64],
    returns: &'b mut [f64],
}

impl Chunk<'_> {
    fn play(
        self,
        task: &impl Task,
        policy: &GaussianPolicy,
        seed: u64,
        iteration: u64,
        draws: usize,
        pairing: Pairing,
    ) {
        let (context_dim, feature_count, action_dim) = (
            task.context_dim(),
            policy.feature_count(),
            policy.action_dim(),
        );
        let mirrored = |k: usize| pairing == Pairing::Mirrored && k % 2 == 1;
        let sampler = policy.sampler();
        // Contexts and θ from one stream, the rollouts from another.
        let mut rng = SmallRng::seed_from_u64(stream_seed(seed, iteration, 2 * self.index));
        for k in 0..self.returns.len() {
            if mirrored(k) {
                copy_partner_column(self.contexts, context_dim, k);
                copy_partner_column(self.features, feature_count, k);
                let (before, this) = self.actions.split_at_mut(k * action_dim);
                let partner = &before[(k - 1) * action_dim..];
                let theta = &mut this[..action_dim];
                policy.mean(
                    &self.features[k * feature_count..(k + 1) * feature_count],
                    theta,
                );
                for (t, p) in theta.iter_mut().zip(partner) {
                    *t = 2.0 * *t - p;
                }
                continue;
            }
            let context = &mut self.contexts[k * context_dim..(k + 1) * context_dim];
            task.sample_context(&mut rng, context);
            let phi = &mut self.features[k * feature_count..(k + 1) * feature_count];
            policy.features().evaluate(context, phi);
            let theta = &mut self.actions[k * action_dim..(k + 1) * action_dim];
            for _ in 0..draws.max(1) {
                sampler.sample(phi, &mut rng, theta);
                if draws <= 1 || task.admissible(context, theta) {
                    break;
                }
            }
        }
        let mut rng = SmallRng::seed_from_u64(stream_seed(seed, iteration, 2 * self.index + 1));
        let mut partner_stream = rng.clone();
        for (k, r) in self.returns.iter_mut().enumerate() {
            if mirrored(k) {
                // The mirror replays its partner's stream.
                rng = partner_stream.clone();
            } else if pairing == Pairing::Mirrored {
                partner_stream = rng.clone();
            }
            let context = &self.contexts[k * context_dim..(k + 1) * context_dim];
            let theta = &self.actions[k * action_dim..(k + 1) * action_dim];
            *r = task.rollout(context, theta, &mut rng);
        }
    }
}

/// Copies column k − 1 of a chunk's column-major block (`rows` high) into column k:
/// the context of a mirrored pair and its features.
fn copy_partner_column(block: &mut [f64], rows: usize, k: usize) {
    block.copy_within((k - 1) * rows..k * rows, k * rows);
}

/// The columns of `m` in blocks of [`CHUNK`], one per chunk of the batch (empty blocks
/// for a matrix of no rows, such as the contexts of a task with one situation).
fn chunk_blocks(m: &mut DMatrix<f64>, chunks: usize) -> Vec<&mut [f64]> {
    let rows = m.nrows();
    if rows == 0 {
        return (0..chunks).map(|_| <&mut [f64]>::default()).collect();
    }
    m.as_mut_slice().chunks_mut(rows * CHUNK).collect()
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
