//! The likelihood-ratio policy gradient (thesis eqs. 2.6–2.13, 3.8–3.11) stepped with
//! Adam.

use nalgebra::{DMatrix, DVector};

use super::adam::Adam;
use super::{Batch, PolicyUpdate, Update, UpdateError};
use crate::policy::{Features, GaussianPolicy};
use crate::risk::Objective;

/// G: column i is ∇ω log π(θᵢ|sᵢ).
pub fn score_matrix(policy: &GaussianPolicy, batch: &Batch) -> DMatrix<f64> {
    let p = policy.parameter_count();
    let mut scores = DMatrix::zeros(p, batch.len());
    for (i, column) in scores.as_mut_slice().chunks_exact_mut(p).enumerate() {
        policy.score(batch.features_of(i), batch.action_of(i), column);
    }
    scores
}

/// ∇ω J ≈ (1/N) G a, with a the objective's gradient coefficients, summed batched
/// without forming G (the portfolio sweep takes 80 000 of these).
pub fn objective_gradient(
    policy: &GaussianPolicy,
    batch: &Batch,
    objective: &Objective,
) -> DVector<f64> {
    let mut a = vec![0.0; batch.len()];
    objective.advantages(&batch.returns, &mut a);
    let means = policy.means(&batch.features);
    policy.weighted_score(&batch.features, &batch.actions, &means, &a) / batch.len() as f64
}

/// Vanilla policy gradient with Adam.
#[derive(Clone, Debug)]
pub struct PolicyGradient {
    adam: Adam,
    objective: Objective,
}

impl PolicyGradient {
    /// The gradient of `objective`, stepped by `learning_rate`.
    pub fn new(learning_rate: f64, objective: Objective) -> Self {
        Self {
            adam: Adam::new(learning_rate),
            objective,
        }
    }
}

impl PolicyUpdate for PolicyGradient {
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        let gradient = objective_gradient(policy, batch, &self.objective);
        self.objective.adapt(&batch.returns);
        let step = self.adam.step(&gradient);
        let old = policy.clone();
        policy.step_parameters(&step)?;
        Ok(Update::measured(&old, policy, batch))
    }

    fn objective(&self) -> Objective {
        self.objective
    }
}

/// The mean KL(old ‖ new) over the batch's contexts.
pub fn mean_kl(old: &GaussianPolicy, new: &GaussianPolicy, batch: &Batch) -> f64 {
    if matches!(new.features(), Features::Bias) {
        // The same distribution in every context.
        return old.kl_divergence(new, &[1.0]);
    }
    (0..batch.len())
        .map(|i| old.kl_divergence(new, batch.features_of(i)))
        .sum::<f64>()
        / batch.len() as f64
}
