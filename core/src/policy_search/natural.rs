//! The natural policy gradient (thesis eqs. 2.14–2.16): the gradient premultiplied by the
//! inverse sample Fisher matrix, with the step sized so that the quadratic KL model
//! ½ δωᵀ F δω equals the bound.

use nalgebra::{DMatrix, DVector};

use super::gradient::{objective_gradient, score_matrix};
use super::{Batch, PolicyUpdate, Update, UpdateError};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// The natural policy gradient (eq. 2.14): the gradient through the inverse Fisher matrix,
/// scaled to a KL bound.
#[derive(Clone, Debug)]
pub struct NaturalPolicyGradient {
    /// The KL each step may move the policy, in the Fisher metric.
    pub kl_bound: f64,
    /// Added to F's diagonal, relative to its mean diagonal entry: keeps F invertible
    /// when there are fewer samples than parameters or a direction carries no score.
    pub damping: f64,
    /// The objective J.
    pub objective: Objective,
}

impl PolicyUpdate for NaturalPolicyGradient {
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        let scores = score_matrix(policy, batch);
        let gradient = objective_gradient(policy, batch, &self.objective);
        self.objective.adapt(&batch.returns);
        let direction = natural_direction(&scores, &gradient, self.damping)?;
        let curvature = gradient.dot(&direction);
        if !(curvature > 0.0 && curvature.is_finite()) {
            // A zero gradient: nothing to learn from this batch.
            return Ok(Update::default());
        }
        let step = (2.0 * self.kl_bound / curvature).sqrt();
        let old = policy.clone();
        policy.step_parameters(&(step * direction))?;
        Ok(Update::measured(&old, policy, batch))
    }

    fn objective(&self) -> Objective {
        self.objective
    }
}

/// F⁻¹g with the sample Fisher matrix F = G Gᵀ/N of the score columns G, damped by
/// `damping` times F's mean diagonal entry.
pub fn natural_direction(
    scores: &DMatrix<f64>,
    gradient: &DVector<f64>,
    damping: f64,
) -> Result<DVector<f64>, UpdateError> {
    let mut fisher: DMatrix<f64> = scores * scores.transpose() / scores.ncols() as f64;
    let damping = damping * fisher.diagonal().mean();
    for k in 0..fisher.nrows() {
        fisher[(k, k)] += damping.max(f64::MIN_POSITIVE);
    }
    Ok(fisher
        .cholesky()
        .ok_or(UpdateError::Numerical(
            "the Fisher matrix is not positive definite",
        ))?
        .solve(gradient))
}
