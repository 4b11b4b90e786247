//! Episodic policy search on upper-level Gaussian policies (thesis ch. 2.2 and 3.2): PG,
//! NPG, PPO and REPS, each for the episodic and the contextual policy, each for any
//! risk objective (REPS aside: it is risk-neutral by definition and risk-seeking in
//! effect).

mod adam;
mod algorithm;
mod contextual_reps;
mod crkr;
mod gradient;
mod natural;
mod ppo;
mod reps;
mod rollout;
mod rwr;
mod trainer;

pub use adam::Adam;
pub use algorithm::Algorithm;
pub use contextual_reps::{
    Baseline, ContextualDual, ContextualReps, ContextualRepsState, baseline_features,
    solve_contextual_dual,
};
pub use crkr::{CostRegularizedKernelRegression, CrkrState};
pub use gradient::{PolicyGradient, mean_kl, objective_gradient, score_matrix};
pub use natural::{NaturalPolicyGradient, natural_direction};
pub use ppo::{Ppo, Surrogate};
pub use reps::{DualSolution, Reps, solve_dual};
pub use rollout::{Batch, Pairing, Task, column};
pub use rwr::{RewardWeightedRegression, utility_weights};
pub use trainer::{Iteration, Trainer};

use crate::policy::{GaussianPolicy, PolicyError};
use crate::risk::Objective;

/// What one policy update did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Update {
    /// The realised mean KL(old ‖ new) over the batch's contexts.
    pub kl: f64,
    /// REPS's Lagrange multiplier.
    pub eta: Option<f64>,
}

impl Update {
    fn measured(old: &GaussianPolicy, new: &GaussianPolicy, batch: &Batch) -> Self {
        Self {
            kl: mean_kl(old, new, batch),
            eta: None,
        }
    }

    /// The same update, made with REPS's multiplier `eta`.
    fn with_eta(self, eta: f64) -> Self {
        Self {
            eta: Some(eta),
            ..self
        }
    }

    /// Refits `policy` to `batch` by weighted maximum likelihood (A.6–A.10), the step of
    /// REPS and of reward-weighted regression, and measures it.
    fn refit(
        policy: &mut GaussianPolicy,
        batch: &Batch,
        weights: &[f64],
        min_sigma: f64,
        ridge: f64,
    ) -> Result<Self, UpdateError> {
        let old = policy.clone();
        policy.fit_weighted(&batch.features, &batch.actions, weights, min_sigma, ridge)?;
        Ok(Self::measured(&old, policy, batch))
    }
}

/// Why an update was not made (the policy is left as it was).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UpdateError {
    /// A return is NaN or infinite: the value.
    #[error("a rollout returned a non-finite return ({0})")]
    NonFiniteReturn(f64),
    /// The algorithm takes only the risk-neutral objective: its name.
    #[error("{0} is risk-neutral: use γ = 0 (or REPS / PPO for a risk objective)")]
    RiskNeutralOnly(&'static str),
    /// The objective is not a utility of one return.
    #[error("weighted-ML updates (RWR, REPS) take the neutral or exponential objective")]
    NotAUtility,
    /// A numerical step failed: which.
    #[error("{0}")]
    Numerical(&'static str),
    /// The updated policy is not valid.
    #[error(transparent)]
    Policy(#[from] PolicyError),
}

/// One policy-update rule, built for the objective it maximises
/// ([`Algorithm::build`]).
pub trait PolicyUpdate: Send {
    /// Improves `policy` from `batch`, sampled from it, for the rule's objective, and
    /// moves what of the objective follows the batches (a variance bound's multiplier).
    /// On an error the policy is left as it was.
    fn update(&mut self, policy: &mut GaussianPolicy, batch: &Batch)
    -> Result<Update, UpdateError>;

    /// The objective as it stands after the last update.
    fn objective(&self) -> Objective;

    /// How many times exploration may draw an episode's θ until the task admits it
    /// ([`Batch::collect`]): 1, θ ~ π exactly, for the rules whose update needs it.
    fn draws(&self) -> usize {
        1
    }
}

/// Refuses a risk objective for a rule (`rule` names it) that maximises the mean only.
fn neutral_only(objective: &Objective, rule: &'static str) -> Result<(), UpdateError> {
    if objective.is_neutral() {
        Ok(())
    } else {
        Err(UpdateError::RiskNeutralOnly(rule))
    }
}
