//! Portfolio management (thesis ch. 4.1): a softmax allocation x(θ) over assets with
//! independent Gaussian returns r ~ N(μ_r, diag(σ_r²)); R = rᵀx.

use nalgebra::DVector;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, StandardNormal};

use crate::policy_search::Task;

#[derive(Clone, Debug, PartialEq)]
pub struct Portfolio {
    pub means: DVector<f64>,
    pub sigmas: DVector<f64>,
}

impl Portfolio {
    /// 30 assets, means evenly from 4 down to 0.5, standard deviations from 2 down to 0.01.
    pub fn thesis() -> Self {
        Self {
            means: linspace(4.0, 0.5, 30),
            sigmas: linspace(2.0, 0.01, 30),
        }
    }

    /// The REPS experiment: the same risks, every mean 4.
    pub fn equal_means() -> Self {
        Self {
            means: DVector::from_element(30, 4.0),
            sigmas: linspace(2.0, 0.01, 30),
        }
    }

    pub fn assets(&self) -> usize {
        self.means.len()
    }

    /// (E[R], Var[R]) of allocation x (eq. 4.2).
    pub fn moments(&self, x: &DVector<f64>) -> (f64, f64) {
        let variance = x
            .iter()
            .zip(self.sigmas.iter())
            .map(|(x, s)| x * x * s * s)
            .sum();
        (self.means.dot(x), variance)
    }

    /// The exponential utility of allocation x: R is Gaussian, so it is exactly
    /// E[R] − γ/2·Var[R].
    pub fn utility(&self, x: &DVector<f64>, gamma: f64) -> f64 {
        let (mean, variance) = self.moments(x);
        mean - 0.5 * gamma * variance
    }

    /// The allocation maximising E[R] − γ/2·Var[R] on the simplex. For γ > 0 the KKT
    /// conditions give water-filling, xᵢ = max(0, (μᵢ − λ)/(γσᵢ²)) with λ set by Σx = 1
    /// (found by bisection); for γ ≤ 0 the objective is convex and the best vertex wins.
    pub fn optimal_allocation(&self, gamma: f64) -> DVector<f64> {
        let n = self.assets();
        if gamma <= 0.0 {
            let best = (0..n)
                .max_by(|&i, &j| {
                    let u = |k: usize| self.means[k] - 0.5 * gamma * self.sigmas[k].powi(2);
                    u(i).total_cmp(&u(j))
                })
                .unwrap_or(0);
            let mut x = DVector::zeros(n);
            x[best] = 1.0;
            return x;
        }
        let fill = |lambda: f64| {
            DVector::from_fn(n, |i, _| {
                ((self.means[i] - lambda) / (gamma * self.sigmas[i].powi(2))).max(0.0)
            })
        };
        let top = self.means.imax();
        let (mut lo, mut hi) = (
            self.means[top] - gamma * self.sigmas[top].powi(2),
            self.means[top],
        );
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if fill(mid).sum() > 1.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let x = fill(0.5 * (lo + hi));
        let total = x.sum();
        x / total
    }
}

impl Task for Portfolio {
    fn rollout(&self, _context: &[f64], theta: &[f64], rng: &mut SmallRng) -> f64 {
        let x = softmax(theta);
        x.iter()
            .zip(self.means.iter().zip(self.sigmas.iter()))
            .map(|(x, (m, s))| {
                let z: f64 = StandardNormal.sample(rng);
                x * (m + s * z)
            })
            .sum()
    }
}

/// xᵢ = exp(θᵢ)/Σ exp(θⱼ) (eq. 4.4), shifted by the largest θ.
pub fn softmax(theta: &[f64]) -> DVector<f64> {
    let top = theta.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let x = DVector::from_iterator(theta.len(), theta.iter().map(|t| (t - top).exp()));
    let sum = x.sum();
    x / sum
}

fn linspace(from: f64, to: f64, n: usize) -> DVector<f64> {
    DVector::from_fn(n, |i, _| from + (to - from) * i as f64 / (n - 1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Water-filling against the KKT conditions checked directly: on the support
    /// μᵢ − γσᵢ²xᵢ is one λ, off it μᵢ ≤ λ.
    #[test]
    fn optimal_allocation_satisfies_kkt() {
        let portfolio = Portfolio::thesis();
        for gamma in [0.1, 1.0, 5.0, 10.0] {
            let x = portfolio.optimal_allocation(gamma);
            assert!((x.sum() - 1.0).abs() < 1e-12 && x.iter().all(|v| *v >= 0.0));
            let marginal: Vec<f64> = (0..30)
                .map(|i| portfolio.means[i] - gamma * portfolio.sigmas[i].powi(2) * x[i])
                .collect();
            let support: Vec<usize> = (0..30).filter(|&i| x[i] > 0.0).collect();
            let lambda = marginal[support[0]];
            for &i in &support {
                assert!((marginal[i] - lambda).abs() < 1e-9, "γ {gamma}, asset {i}");
            }
            for i in (0..30).filter(|i| x[*i] == 0.0) {
                assert!(portfolio.means[i] <= lambda + 1e-9);
            }
        }
    }

    #[test]
    fn softmax_sums_to_one_without_overflow() {
        let x = softmax(&[1000.0, 1000.0, -1000.0]);
        assert!((x[0] - 0.5).abs() < 1e-15 && x[2] == 0.0);
    }
}
