//! Proximal policy optimisation on the upper-level policy (thesis eqs. 2.20–2.23):
//! several Adam epochs per batch on the clipped surrogate, or on the surrogate with an
//! adaptive KL penalty. The advantages are the objective's gradient coefficients (so
//! the exponential utility enters as in eq. 3.11), normalised per batch.

use serde::{Deserialize, Serialize};

use super::adam::Adam;
use super::{Batch, PolicyUpdate, Update, UpdateError};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// PPO's surrogate objective.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Surrogate {
    /// min(rA, clip(r, 1 − ε, 1 + ε)A) (eq. 2.22).
    Clipped {
        /// ε, the ratio's clip.
        epsilon: f64,
    },
    /// rA − β KL(old ‖ new), β doubled or halved towards the target KL δ (eq. 2.21).
    AdaptiveKl {
        /// The target KL δ.
        target: f64,
        /// β at the first batch.
        initial_beta: f64,
    },
}

/// Proximal policy optimisation (eq. 2.21-2.22): Adam epochs on a surrogate of the batch's
/// advantages.
#[derive(Clone, Debug)]
pub struct Ppo {
    /// The surrogate.
    pub surrogate: Surrogate,
    /// Adam epochs per batch.
    pub epochs: usize,
    adam: Adam,
    beta: f64,
    objective: Objective,
}

impl Ppo {
    /// PPO on `surrogate` for `epochs` Adam epochs of `learning_rate`, maximising
    /// `objective`.
    pub fn new(
        surrogate: Surrogate,
        epochs: usize,
        learning_rate: f64,
        objective: Objective,
    ) -> Self {
        let beta = match surrogate {
            Surrogate::AdaptiveKl { initial_beta, .. } => initial_beta,
            Surrogate::Clipped { .. } => 0.0,
        };
        Self {
            surrogate,
            epochs,
            adam: Adam::new(learning_rate),
            beta,
            objective,
        }
    }

    /// The current KL penalty β (0 for the clipped surrogate).
    pub fn beta(&self) -> f64 {
        self.beta
    }
}

impl PolicyUpdate for Ppo {
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        let n = batch.len();
        let mut advantages = vec![0.0; n];
        self.objective.advantages(&batch.returns, &mut advantages);
        self.objective.adapt(&batch.returns);
        let spread = (advantages.iter().map(|a| a * a).sum::<f64>() / n as f64).sqrt();
        if !(spread > 0.0 && spread.is_finite()) {
            return Ok(Update::default());
        }
        advantages.iter_mut().for_each(|a| *a /= spread);
        let old = policy.clone();
        // Batched: every epoch is two matrix products over the batch, so an 800-feature
        // policy with 14 actions updates in milliseconds.
        let mut old_log_density = vec![0.0; n];
        old.log_densities(
            &batch.actions,
            &old.means(&batch.features),
            &mut old_log_density,
        );
        let mut log_density = vec![0.0; n];
        let mut weights = vec![0.0; n];
        for _ in 0..self.epochs {
            let means = policy.means(&batch.features);
            policy.log_densities(&batch.actions, &means, &mut log_density);
            for i in 0..n {
                let ratio = (log_density[i] - old_log_density[i]).exp();
                let a = advantages[i];
                // The clipped term's gradient is zero where it binds.
                let binds = match self.surrogate {
                    Surrogate::Clipped { epsilon } => {
                        (a > 0.0 && ratio > 1.0 + epsilon) || (a < 0.0 && ratio < 1.0 - epsilon)
                    }
                    Surrogate::AdaptiveKl { .. } => false,
                };
                weights[i] = if binds { 0.0 } else { a * ratio };
            }
            let mut gradient =
                policy.weighted_score(&batch.features, &batch.actions, &means, &weights);
            if let Surrogate::AdaptiveKl { .. } = self.surrogate {
                let mut kl_gradient = vec![0.0; policy.parameter_count()];
                for i in 0..n {
                    policy.add_kl_gradient(&old, batch.features_of(i), &mut kl_gradient);
                }
                for (g, k) in gradient.iter_mut().zip(&kl_gradient) {
                    *g -= self.beta * k;
                }
            }
            gradient /= n as f64;
            let step = self.adam.step(&gradient);
            policy.step_parameters(&step)?;
        }
        let update = Update::measured(&old, policy, batch);
        if let Surrogate::AdaptiveKl { target, .. } = self.surrogate {
            if update.kl >= 1.5 * target {
                self.beta *= 2.0;
            } else if update.kl <= target / 1.5 {
                self.beta /= 2.0;
            }
        }
        Ok(update)
    }

    fn objective(&self) -> Objective {
        self.objective
    }
}
