//! Relative entropy policy search (thesis eqs. 2.17–2.19, 3.13): reweight the batch by
//! exp(R/η) with η from the dual, then refit the policy by weighted maximum likelihood.
//! With the exponential objective, REPS runs on its utility U(R) = −exp(−γR)/γ instead
//! of R (beyond the thesis, ch. 3.2.2's open question): it then maximises E[U(R)],
//! whose certainty equivalent is the exponential objective, under the KL bound — concave
//! in R for γ > 0, so risk-averse, where plain REPS can only be seeking.
//!
//! The dual g(η) = ηε + η log mean exp(R/η) is convex with g'(η) = ε − KL(p_η ‖ u), p_η
//! the normalised weights and u uniform: so η is the root of KL(p_η ‖ u) = ε, which falls
//! monotonically in η. It is found by Newton's method in log η (dKL/d log η = −Var_p(R)/η²)
//! inside a bisection bracket — a 1-D root no optimisation crate makes simpler, and one
//! where Adam on the dual is known to misbehave. Every exponential is shifted by the
//! best return, so no scale of R overflows.

use super::{Batch, PolicyUpdate, Update, UpdateError, utility_weights};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// The dual's solution for one batch.
#[derive(Clone, Debug, PartialEq)]
pub struct DualSolution {
    /// η, the dual's temperature.
    pub eta: f64,
    /// The normalised weights p_η (sum 1).
    pub weights: Vec<f64>,
    /// KL(p_η ‖ uniform): ε unless the bound cannot bind.
    pub kl: f64,
    /// g(η).
    pub dual: f64,
}

/// Solves the REPS dual for `returns` and KL bound `epsilon`.
pub fn solve_dual(returns: &[f64], epsilon: f64) -> Result<DualSolution, UpdateError> {
    if returns.is_empty() {
        return Err(UpdateError::Numerical("REPS needs at least one return"));
    }
    if let Some(r) = returns.iter().find(|r| !r.is_finite()) {
        return Err(UpdateError::NonFiniteReturn(*r));
    }
    if !(epsilon > 0.0 && epsilon.is_finite()) {
        return Err(UpdateError::Numerical("REPS: epsilon must be > 0"));
    }
    let best = returns.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let worst = returns.iter().copied().fold(f64::INFINITY, f64::min);
    let spread = best - worst;
    let mut weights = vec![0.0; returns.len()];
    if spread == 0.0 {
        // Every return the same: any η is optimal, the weights are uniform.
        weights.fill(1.0 / returns.len() as f64);
        return Ok(DualSolution {
            eta: f64::INFINITY,
            weights,
            kl: 0.0,
            dual: best,
        });
    }
    let dual = Dual {
        returns,
        best,
        epsilon,
    };
    let log_eta = dual.solve(spread, &mut weights);
    let (f, _) = dual.kl_excess(log_eta, &mut weights);
    let eta = log_eta.exp();
    let log_mean = returns
        .iter()
        .map(|r| ((r - best) / eta).exp())
        .sum::<f64>()
        .ln()
        - (returns.len() as f64).ln();
    Ok(DualSolution {
        eta,
        weights,
        kl: f + epsilon,
        dual: eta * epsilon + eta * log_mean + best,
    })
}

/// The REPS dual's KL condition in log η.
struct Dual<'r> {
    returns: &'r [f64],
    /// The best return: subtracted before exponentiating, so no weight overflows.
    best: f64,
    epsilon: f64,
}

impl Dual<'_> {
    /// KL(p_η ‖ uniform) − ε and its derivative in log η, with p_η's weights written to
    /// `weights`.
    fn kl_excess(&self, log_eta: f64, weights: &mut [f64]) -> (f64, f64) {
        let eta = log_eta.exp();
        let mut sum = 0.0;
        for (w, r) in weights.iter_mut().zip(self.returns) {
            *w = ((r - self.best) / eta).exp();
            sum += *w;
        }
        let (mut kl, mut mean, mut second) = (0.0, 0.0, 0.0);
        let n = self.returns.len() as f64;
        for (w, r) in weights.iter_mut().zip(self.returns) {
            *w /= sum;
            if *w > 0.0 {
                kl += *w * (*w * n).ln();
            }
            mean += *w * r;
            second += *w * r * r;
        }
        let variance = (second - mean * mean).max(0.0);
        (kl - self.epsilon, -variance / (eta * eta))
    }

    /// The log η at which the KL is ε: Newton's steps kept inside a bracket of
    /// 10⁻⁸–10⁸ × the returns' `spread`, bisecting where Newton would leave it.
    fn solve(&self, spread: f64, weights: &mut [f64]) -> f64 {
        let (mut lo, mut hi) = ((spread * 1e-8).ln(), (spread * 1e8).ln());
        if self.kl_excess(lo, weights).0 < 0.0 {
            // Even the greediest η keeps the KL below ε (ties at the best return).
            return lo;
        }
        let mut log_eta = spread.ln();
        for _ in 0..100 {
            let (f, slope) = self.kl_excess(log_eta, weights);
            if f.abs() < 1e-12 * self.epsilon.max(1e-3) {
                break;
            }
            if f > 0.0 {
                lo = log_eta;
            } else {
                hi = log_eta;
            }
            let newton = log_eta - f / slope;
            log_eta = if slope < 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo < 1e-14 {
                break;
            }
        }
        log_eta
    }
}

/// REPS with the weighted ML fit of A.6–A.10.
#[derive(Clone, Debug)]
pub struct Reps {
    /// The KL bound ε of an update.
    pub epsilon: f64,
    /// No σ of the refitted policy falls below this: the weights of a tiny η sit on a
    /// handful of samples and would collapse exploration in one step.
    pub min_sigma: f64,
    /// Ridge of the contextual mean regression, relative to its largest diagonal entry.
    pub ridge: f64,
    /// The objective J the weights come from.
    pub objective: Objective,
}

impl PolicyUpdate for Reps {
    /// With the neutral objective REPS maximises the expected return, the thesis's
    /// experiment (risk-seeking by construction); with the exponential one, the expected
    /// utility, through an affine image of U (REPS's weights do not change under one,
    /// and this one cannot overflow). Other objectives are refused.
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        let solution = match self.objective {
            Objective::Neutral => solve_dual(&batch.returns, self.epsilon)?,
            _ => {
                let mut utilities = vec![0.0; batch.len()];
                utility_weights(&batch.returns, &self.objective, &mut utilities)?;
                solve_dual(&utilities, self.epsilon)?
            }
        };
        let update = Update::refit(policy, batch, &solution.weights, self.min_sigma, self.ridge);
        Ok(update?.with_eta(solution.eta))
    }

    fn objective(&self) -> Objective {
        self.objective
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dual_matches_the_known_solution() {
        let solution = solve_dual(&[1.0, 2.0, 3.0, 4.0, 5.0], 0.5).unwrap();
        assert!(
            (solution.eta - 1.16478).abs() < 1e-5,
            "η = {}",
            solution.eta
        );
        let expected = [0.01884, 0.04446, 0.10492, 0.24758, 0.58420];
        for (w, e) in solution.weights.iter().zip(expected) {
            assert!((w - e).abs() < 1e-5, "{w} vs {e}");
        }
        assert!((solution.kl - 0.5).abs() < 1e-9);
    }

    #[test]
    fn eta_minimises_the_dual() {
        let returns = [0.3, -1.0, 2.5, 2.4, 0.0, 1.1];
        let solution = solve_dual(&returns, 0.2).unwrap();
        let g = |eta: f64| {
            let best = 2.5;
            let mean = returns
                .iter()
                .map(|r| ((r - best) / eta).exp())
                .sum::<f64>()
                / 6.0;
            eta * 0.2 + eta * mean.ln() + best
        };
        assert!((g(solution.eta) - solution.dual).abs() < 1e-12);
        for factor in [0.9, 0.99, 1.01, 1.1] {
            assert!(g(solution.eta * factor) > solution.dual);
        }
    }

    #[test]
    fn no_scale_of_returns_overflows() {
        for scale in [1e-9, 1.0, 1e6, 1e12] {
            let returns: Vec<f64> = (0..1000).map(|i| scale * ((i * 37 % 101) as f64)).collect();
            let solution = solve_dual(&returns, 0.1).unwrap();
            assert!(solution.weights.iter().all(|w| w.is_finite()));
            assert!(
                (solution.kl - 0.1).abs() < 1e-9,
                "scale {scale}: KL {}",
                solution.kl
            );
            assert!(
                (solution.eta / scale
                    - solve_dual(&returns.iter().map(|r| r / scale).collect::<Vec<_>>(), 0.1)
                        .unwrap()
                        .eta)
                    .abs()
                    < 1e-6
            );
        }
        assert!(matches!(
            solve_dual(&[1.0, f64::NAN], 0.1),
            Err(UpdateError::NonFiniteReturn(_))
        ));
        let flat = solve_dual(&[2.0; 4], 0.1).unwrap();
        assert_eq!(flat.weights, vec![0.25; 4]);
    }
}
