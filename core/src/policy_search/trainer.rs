//! The learning loop: sample a batch from the policy, update, repeat.

use super::{Batch, Pairing, PolicyUpdate, Task, Update, UpdateError};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// What one iteration saw (on the batch it sampled, before its update) and did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iteration {
    /// The iteration's number, from 0.
    pub index: u64,
    /// The mean return of its batch.
    pub mean_return: f64,
    /// Their variance.
    pub variance_return: f64,
    /// The objective J on the batch.
    pub objective: f64,
    /// What the update did.
    pub update: Update,
    /// The mean exploration σ over θ's components after the update.
    pub exploration: f64,
}

/// One learning run of `policy` on `task`. Deterministic in `seed`, on any number of
/// threads.
///
/// On R = −(θ − 2)², every algorithm's mean goes to the optimum θ = 2 — here REPS, from
/// θ = −1:
///
/// ```
/// use nalgebra::DVector;
/// use rally_core::policy::GaussianPolicy;
/// use rally_core::policy_search::{Algorithm, Task, Trainer};
/// use rally_core::risk::Objective;
/// use rand::rngs::SmallRng;
///
/// struct Quadratic;
/// impl Task for Quadratic {
///     fn rollout(&self, _context: &[f64], theta: &[f64], _: &mut SmallRng) -> f64 {
///         -(theta[0] - 2.0).powi(2)
///     }
/// }
///
/// let start = GaussianPolicy::episodic(
///     &DVector::from_element(1, -1.0),
///     &DVector::from_element(1, 1.0),
/// );
/// let reps = Algorithm::Reps { epsilon: 0.5, min_sigma: 1e-3, ridge: 0.0 };
/// let rule = reps.build(Objective::Neutral).expect("REPS takes the mean");
/// let mut trainer = Trainer::new(&Quadratic, start, rule, 100, 7);
/// for _ in 0..60 {
///     trainer.step().expect("an update");
/// }
/// let mean = trainer.policy.weights()[(0, 0)];
/// assert!((mean - 2.0).abs() < 0.05, "mean {mean}");
/// ```
pub struct Trainer<'t, T: Task> {
    /// The task the episodes are played on.
    pub task: &'t T,
    /// The policy being learnt.
    pub policy: GaussianPolicy,
    update: Box<dyn PolicyUpdate>,
    batch: Batch,
    seed: u64,
    iteration: u64,
    /// Run each batch's rollouts on rayon's pool.
    pub parallel: bool,
    /// How each batch pairs its episodes ([`Pairing::Independent`] unless set).
    pub pairing: Pairing,
}

impl<'t, T: Task> Trainer<'t, T> {
    /// A trainer of `policy` on `task`, `episodes` per batch, updated by `update`, its
    /// rollouts seeded by `seed`.
    pub fn new(
        task: &'t T,
        policy: GaussianPolicy,
        update: Box<dyn PolicyUpdate>,
        episodes: usize,
        seed: u64,
    ) -> Self {
        let batch = Batch::new(task, &policy, episodes);
        Self {
            task,
            policy,
            update,
            batch,
            seed,
            iteration: 0,
            parallel: false,
            pairing: Pairing::Independent,
        }
    }

    /// Continues a run from its `iteration` (a checkpoint's): the batches drawn from
    /// here on are the ones the uninterrupted run would have drawn.
    pub fn resume_at(&mut self, iteration: u64) {
        self.iteration = iteration;
    }

    /// The objective the run maximises, as it stands after the last update.
    pub fn objective(&self) -> Objective {
        self.update.objective()
    }

    /// The last batch sampled.
    pub fn batch(&self) -> &Batch {
        &self.batch
    }

    /// One iteration: a fresh batch, one update.
    pub fn step(&mut self) -> Result<Iteration, UpdateError> {
        self.batch.collect(
            self.task,
            &self.policy,
            self.seed,
            self.iteration,
            self.parallel,
            self.update.draws(),
            self.pairing,
        );
        if let Some(r) = self.batch.returns.iter().find(|r| !r.is_finite()) {
            return Err(UpdateError::NonFiniteReturn(*r));
        }
        let returns = &self.batch.returns;
        let n = returns.len() as f64;
        let mean_return = returns.iter().sum::<f64>() / n;
        let variance_return = returns
            .iter()
            .map(|r| (r - mean_return) * (r - mean_return))
            .sum::<f64>()
            / n;
        let objective = self.update.objective().value(returns);
        let update = self.update.update(&mut self.policy, &self.batch)?;
        let iteration = Iteration {
            index: self.iteration,
            mean_return,
            variance_return,
            objective,
            update,
            exploration: self.policy.sigma().mean(),
        };
        self.iteration += 1;
        Ok(iteration)
    }
}
