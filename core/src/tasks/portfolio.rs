//! Portfolio management (thesis ch. 4.1): a softmax allocation x(θ) over assets with
//! independent Gaussian returns r ~ N(μ_r, diag(σ_r²)); R = rᵀx.

use nalgebra::DVector;
use rand::rngs::SmallRng;
use rand_distr::{Distribution, StandardNormal};

use crate::policy_search::Task;

/// The thesis's portfolio (ch. 4.1): assets of Gaussian returns to invest in.
#[derive(Clone, Debug, PartialEq)]
pub struct Portfolio {
    /// The assets' mean returns.
    pub means: DVector<f64>,
    /// Their standard deviations.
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

    /// The number of assets.
    pub fn assets(&self) -> usize {
        self.means.len()
    }

    /// (`E[R]`, `Var[R]`) of allocation x (eq. 4.2).
    pub fn moments(&self, x: &DVector<f64>) -> (f64, f64) {
        let variance = x
            .iter()
            .zip(self.sigmas.iter())
            .map(|(x, s)| x * x * s * s)
            .sum();
        (self.means.dot(x), variance)
    }

    /// The exponential utility of allocation x: R is Gaussian, so it is exactly
    /// `E[R]` − γ/2·`Var[R]`.
    pub fn utility(&self, x: &DVector<f64>, gamma: f64) -> f64 {
        let (mean, variance) = self.moments(x);
        mean - 0.5 * gamma * variance
    }

    /// The allocation maximising `E[R]` − γ/2·`Var[R]` on the simplex. For γ > 0 the KKT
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

    /// The allocation of largest mean whose variance is at most `bound` (the
    /// variance-constrained problem). It is convex, so its KKT point is a water-filling
    /// x*(γ) of [`Portfolio::optimal_allocation`] with the bound active, and Var(x*(γ))
    /// falls as γ grows: γ is found by bisection in log γ. A bound at or above the best
    /// asset's variance gives that asset alone; one below the least variance any
    /// allocation reaches gives the minimum-variance allocation, xᵢ ∝ 1/σᵢ².
    pub fn variance_bounded_allocation(&self, bound: f64) -> DVector<f64> {
        let variance = |gamma: f64| self.moments(&self.optimal_allocation(gamma)).1;
        let (mut lo, mut hi) = FRONTIER_LOG_GAMMA;
        if variance(lo.exp()) <= bound {
            return self.optimal_allocation(0.0);
        }
        if variance(hi.exp()) > bound {
            return self.minimum_variance_allocation();
        }
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if variance(mid.exp()) > bound {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        self.optimal_allocation(hi.exp())
    }

    /// xᵢ ∝ 1/σᵢ², the least variance on the simplex.
    pub fn minimum_variance_allocation(&self) -> DVector<f64> {
        let x = self.sigmas.map(|s| 1.0 / (s * s));
        let total = x.sum();
        x / total
    }

    /// CVaR_α of R for allocation x: R is Gaussian, so μᵀx − √(xᵀΣx)·φ(Φ⁻¹(α))/α.
    pub fn cvar(&self, x: &DVector<f64>, alpha: f64) -> f64 {
        let (mean, variance) = self.moments(x);
        mean - variance.sqrt() * cvar_tail_factor(alpha)
    }

    /// The allocation maximising CVaR_α. CVaR is concave in x and, at a fixed variance,
    /// rises with the mean, so its maximum lies on the frontier x*(γ), γ ≥ 0 (the best
    /// asset alone at γ = 0): a grid over log γ, refined by golden section around the
    /// best point.
    pub fn cvar_optimal_allocation(&self, alpha: f64) -> DVector<f64> {
        let (from, to) = FRONTIER_LOG_GAMMA;
        let at = |log_gamma: f64| self.cvar(&self.optimal_allocation(log_gamma.exp()), alpha);
        let steps = 600;
        let grid = |k: usize| from + (to - from) * k as f64 / steps as f64;
        let best = (0..=steps)
            .max_by(|&i, &j| at(grid(i)).total_cmp(&at(grid(j))))
            .unwrap_or(0);
        let (mut a, mut b) = (grid(best.saturating_sub(1)), grid((best + 1).min(steps)));
        let ratio = (5f64.sqrt() - 1.0) / 2.0;
        for _ in 0..80 {
            let (c, d) = (b - ratio * (b - a), a + ratio * (b - a));
            if at(c) >= at(d) {
                b = d;
            } else {
                a = c;
            }
        }
        let refined = self.optimal_allocation((0.5 * (a + b)).exp());
        let vertex = self.optimal_allocation(0.0);
        if self.cvar(&vertex, alpha) > self.cvar(&refined, alpha) {
            vertex
        } else {
            refined
        }
    }
}

/// The range of log γ the frontier is searched over.
const FRONTIER_LOG_GAMMA: (f64, f64) = (-9.0, 14.0);

/// φ(Φ⁻¹(α))/α: CVaR_α of a Gaussian is its mean less this many standard deviations.
pub(crate) fn cvar_tail_factor(alpha: f64) -> f64 {
    use statrs::distribution::{Continuous, ContinuousCDF, Normal};
    let Ok(normal) = Normal::new(0.0, 1.0) else {
        return f64::NAN;
    };
    normal.pdf(normal.inverse_cdf(alpha)) / alpha
}

impl Task for Portfolio {
    /// R = Σ xᵢrᵢ with x = softmax(θ), in one pass and without allocating: the sweeps
    /// play 80 million of these.
    fn rollout(&self, _context: &[f64], theta: &[f64], rng: &mut SmallRng) -> f64 {
        let top = theta.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (mut weighted, mut total) = (0.0, 0.0);
        for (t, (m, s)) in theta.iter().zip(self.means.iter().zip(self.sigmas.iter())) {
            let z: f64 = StandardNormal.sample(rng);
            let e = (t - top).exp();
            weighted += e * (m + s * z);
            total += e;
        }
        weighted / total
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
    use rand::SeedableRng;

    /// R = rᵀx sampled against eq. 4.2's E[R] and Var[R].
    #[test]
    fn rollouts_have_the_closed_form_moments_of_their_allocation() {
        let portfolio = Portfolio::thesis();
        let theta: Vec<f64> = (0..30).map(|i| (i as f64 * 0.7).sin() * 3.0).collect();
        let (mean, variance) = portfolio.moments(&softmax(&theta));
        let mut rng = SmallRng::seed_from_u64(4);
        let n = 200_000;
        let returns: Vec<f64> = (0..n)
            .map(|_| portfolio.rollout(&[], &theta, &mut rng))
            .collect();
        let sample_mean = returns.iter().sum::<f64>() / n as f64;
        let sample_variance = returns
            .iter()
            .map(|r| (r - sample_mean).powi(2))
            .sum::<f64>()
            / (n - 1) as f64;
        // Standard errors: √(Var/n) for the mean, Var·√(2/n) for the variance.
        assert!((sample_mean - mean).abs() < 4.0 * (variance / n as f64).sqrt());
        assert!((sample_variance - variance).abs() < 4.0 * variance * (2.0 / n as f64).sqrt());
    }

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

    /// Random allocations, spread and sparse, as an independent check of the optima.
    fn random_allocations(count: usize) -> Vec<DVector<f64>> {
        use rand::RngExt;
        let mut rng = SmallRng::seed_from_u64(11);
        (0..count)
            .map(|k| {
                let support = 1 + k % 30;
                let x = DVector::from_fn(30, |i, _| {
                    if (i * 7 + k) % 30 < support {
                        -rng.random::<f64>().max(1e-300).ln()
                    } else {
                        0.0
                    }
                });
                let total = x.sum();
                x / total
            })
            .collect()
    }

    #[test]
    fn no_allocation_within_the_variance_bound_has_a_larger_mean() {
        let portfolio = Portfolio::thesis();
        let candidates = random_allocations(20_000);
        for bound in [0.02, 0.1, 0.5, 2.0] {
            let x = portfolio.variance_bounded_allocation(bound);
            let (mean, variance) = portfolio.moments(&x);
            assert!(
                (variance - bound).abs() < 1e-9 * bound,
                "{variance} vs {bound}"
            );
            for c in &candidates {
                let (m, v) = portfolio.moments(c);
                assert!(
                    v > bound || m <= mean + 1e-12,
                    "bound {bound}: {m} > {mean}"
                );
            }
        }
        // Beyond either end of the frontier.
        assert_eq!(portfolio.variance_bounded_allocation(10.0)[0], 1.0);
        let least = portfolio.minimum_variance_allocation();
        assert_eq!(portfolio.variance_bounded_allocation(1e-9), least);
    }

    #[test]
    fn no_allocation_has_a_larger_cvar() {
        let portfolio = Portfolio::thesis();
        let candidates = random_allocations(20_000);
        for alpha in [0.05, 0.2, 0.5] {
            let x = portfolio.cvar_optimal_allocation(alpha);
            let best = portfolio.cvar(&x, alpha);
            for c in &candidates {
                assert!(portfolio.cvar(c, alpha) <= best + 1e-12, "α {alpha}");
            }
            // Nor does a small step from it along any pair of assets.
            for (i, j) in [(0, 1), (1, 5), (3, 20), (10, 29)] {
                let mut y = x.clone();
                let step = 1e-4f64.min(y[i]);
                y[i] -= step;
                y[j] += step;
                assert!(
                    portfolio.cvar(&y, alpha) <= best + 1e-12,
                    "α {alpha}, {i}→{j}"
                );
            }
        }
        // Φ⁻¹(0.1) = −1.2815515655446004 from the tables.
        let z = -1.281_551_565_544_600_4f64;
        let factor = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt() / 0.1;
        assert!((cvar_tail_factor(0.1) - factor).abs() < 1e-9);
    }

    #[test]
    fn softmax_sums_to_one_without_overflow() {
        let x = softmax(&[1000.0, 1000.0, -1000.0]);
        assert!((x[0] - 0.5).abs() < 1e-15 && x[2] == 0.0);
    }
}
