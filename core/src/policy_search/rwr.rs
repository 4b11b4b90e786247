//! Reward-weighted regression on a utility (thesis ch. 3.2.2's proposal): refit the
//! policy by weighted maximum likelihood with weights dᵢ = U(Rᵢ) − min U, the
//! exponential utility U(R) = −exp(−γR)/γ shifted to be non-negative (the thesis's
//! "dirty fix" for concave weights). Concave for γ > 0, so a low-variance sample counts
//! for more than a risky one with the same mean: risk-averse, which REPS (convex weights
//! exp(R/η), η > 0) can never be; convex and risk-seeking for γ < 0; linear (Rᵢ − min R)
//! for the neutral objective.

use super::{Batch, PolicyUpdate, Update, UpdateError};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// Weighted-ML refits, one per batch, weighted by the objective's utility.
#[derive(Clone, Debug)]
pub struct RewardWeightedRegression {
    /// No σ of the refitted policy falls below this.
    pub min_sigma: f64,
    /// Ridge of the contextual mean regression, relative to its largest diagonal entry.
    pub ridge: f64,
    /// The objective J the weights come from.
    pub objective: Objective,
}

/// γ of the utility a weighted-ML update weighs by: 0 for the neutral objective; no
/// other objective is a utility of one return.
pub(crate) fn utility_gamma(objective: &Objective) -> Result<f64, UpdateError> {
    match *objective {
        Objective::Neutral => Ok(0.0),
        Objective::Exponential { gamma } => Ok(gamma),
        _ => Err(UpdateError::NotAUtility),
    }
}

/// The weights dᵢ ∝ U(Rᵢ) − min U into `out`, scaled so the largest is 1 (an affine
/// image of the utility, so also what REPS maximises on the exponential objective), computed
/// without overflow for any γ and scale of R: for γ > 0, 1 − exp(−γ(Rᵢ − R_min)) up to a
/// factor; for γ < 0, exp(|γ|(Rᵢ − R_max)) − exp(|γ|(R_min − R_max)); for γ = 0,
/// Rᵢ − R_min. The worst sample always gets weight 0.
pub fn utility_weights(
    returns: &[f64],
    objective: &Objective,
    out: &mut [f64],
) -> Result<(), UpdateError> {
    let gamma = utility_gamma(objective)?;
    if let Some(r) = returns.iter().find(|r| !r.is_finite()) {
        return Err(UpdateError::NonFiniteReturn(*r));
    }
    let worst = returns.iter().copied().fold(f64::INFINITY, f64::min);
    let best = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for (d, r) in out.iter_mut().zip(returns) {
        *d = if gamma > 0.0 {
            -(-gamma * (r - worst)).exp_m1()
        } else if gamma < 0.0 {
            (-gamma * (r - best)).exp() - (-gamma * (worst - best)).exp()
        } else {
            r - worst
        };
    }
    let top = out.iter().copied().fold(0.0, f64::max);
    if top > 0.0 {
        out.iter_mut().for_each(|d| *d /= top);
    }
    Ok(())
}

impl PolicyUpdate for RewardWeightedRegression {
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        let mut weights = vec![0.0; batch.len()];
        utility_weights(&batch.returns, &self.objective, &mut weights)?;
        Update::refit(policy, batch, &weights, self.min_sigma, self.ridge)
    }

    fn objective(&self) -> Objective {
        self.objective
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The weights are U(R) − min U up to one factor, for either sign of γ.
    #[test]
    fn weights_are_the_shifted_utility() {
        let returns = [0.5, -1.0, 2.0, 1.25];
        for gamma in [-2.0, -0.1, 0.3, 4.0] {
            let mut d = [0.0; 4];
            utility_weights(&returns, &Objective::Exponential { gamma }, &mut d).unwrap();
            let u = |r: f64| -(-gamma * r).exp() / gamma;
            let shifted: Vec<f64> = returns.iter().map(|r| u(*r) - u(-1.0)).collect();
            let factor = shifted[2] / d[2];
            for (d, s) in d.iter().zip(&shifted) {
                assert!(
                    (d * factor - s).abs() < 1e-12 * s.abs().max(1.0),
                    "γ {gamma}"
                );
            }
            assert_eq!(d[1], 0.0);
        }
        let mut d = [0.0; 4];
        utility_weights(&returns, &Objective::Neutral, &mut d).unwrap();
        assert_eq!(d, [0.5, 0.0, 1.0, 0.75]);
        // A huge γ and huge returns stay finite.
        let big = [1e9, 2e9, 3e9];
        for gamma in [-1e3, 1e3] {
            let mut d = [0.0; 3];
            utility_weights(&big, &Objective::Exponential { gamma }, &mut d).unwrap();
            assert!(d.iter().all(|w| w.is_finite() && *w >= 0.0), "{d:?}");
        }
    }
}
