//! The objectives J(R) policy search maximises, estimated from the returns of one batch,
//! and the per-sample coefficients aᵢ of their likelihood-ratio gradients:
//! ∇ω J ≈ (1/N) Σ aᵢ ∇ω log π(θᵢ) (eqs. 3.8–3.11, baselines included).

use serde::{Deserialize, Serialize};

/// Below this |γ| the exponential utility is its γ → 0 limit, the mean.
const GAMMA_EPSILON: f64 = 1e-12;

/// What to maximise over the return R. γ > 0 is risk-averse, γ < 0 risk-seeking.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Objective {
    /// E[R].
    Neutral,
    /// −1/γ · log E[exp(−γR)] (eq. 3.4 / 3.7).
    Exponential { gamma: f64 },
    /// E[R] − γ/2 · Var[R] (eq. 3.6).
    MeanVariance { gamma: f64 },
}

impl Objective {
    /// J estimated from a batch of returns. Stable for any γ and scale of R: the
    /// exponential goes through a shifted log-sum-exp.
    pub fn value(&self, returns: &[f64]) -> f64 {
        let mean = mean(returns);
        match *self {
            Objective::Neutral => mean,
            Objective::Exponential { gamma } if gamma.abs() < GAMMA_EPSILON => mean,
            Objective::Exponential { gamma } => {
                -log_mean_exp(returns.iter().map(|r| -gamma * r)) / gamma
            }
            Objective::MeanVariance { gamma } => mean - 0.5 * gamma * variance(returns, mean),
        }
    }

    /// The gradient coefficients aᵢ, into `out`, such that (1/N) Σ aᵢ ∇log π(θᵢ)
    /// estimates ∇J:
    /// - neutral: Rᵢ − R̄ (the mean as baseline, eq. 2.12);
    /// - exponential: −(wᵢ − 1)/γ with wᵢ = exp(−γRᵢ)/mean exp(−γR), the exact gradient
    ///   (3.9) with the baseline of (3.11), computed as a softmax so nothing overflows;
    ///   it tends to Rᵢ − R̄ as γ → 0;
    /// - mean-variance: (Rᵢ − R̄) − γ/2·((Rᵢ − R̄)² − Var R) (3.8, baselined).
    pub fn advantages(&self, returns: &[f64], out: &mut [f64]) {
        let mean = mean(returns);
        match *self {
            Objective::Neutral => centred(returns, mean, out),
            Objective::Exponential { gamma } if gamma.abs() < GAMMA_EPSILON => {
                centred(returns, mean, out)
            }
            Objective::Exponential { gamma } => {
                let shift = returns
                    .iter()
                    .map(|r| -gamma * r)
                    .fold(f64::NEG_INFINITY, f64::max);
                let mut sum = 0.0;
                for (a, r) in out.iter_mut().zip(returns) {
                    *a = (-gamma * r - shift).exp();
                    sum += *a;
                }
                let n = returns.len() as f64;
                for a in out.iter_mut() {
                    *a = -(*a * n / sum - 1.0) / gamma;
                }
            }
            Objective::MeanVariance { gamma } => {
                let var = variance(returns, mean);
                for (a, r) in out.iter_mut().zip(returns) {
                    let d = r - mean;
                    *a = d - 0.5 * gamma * (d * d - var);
                }
            }
        }
    }

    /// γ, zero for the neutral objective.
    pub fn gamma(&self) -> f64 {
        match *self {
            Objective::Neutral => 0.0,
            Objective::Exponential { gamma } | Objective::MeanVariance { gamma } => gamma,
        }
    }

    /// Refuses a non-finite γ.
    pub fn validate(&self) -> Result<(), String> {
        if self.gamma().is_finite() {
            Ok(())
        } else {
            Err(format!(
                "objective: gamma must be finite, got {}",
                self.gamma()
            ))
        }
    }
}

/// log((1/N) Σ exp(xᵢ)), shifted by the largest xᵢ; −∞ for no values.
pub fn log_mean_exp(values: impl Iterator<Item = f64> + Clone) -> f64 {
    let shift = values.clone().fold(f64::NEG_INFINITY, f64::max);
    if !shift.is_finite() {
        return shift;
    }
    // expm1 and ln_1p keep the digits when every xᵢ is close to the shift (small γ).
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), x| (s + (x - shift).exp_m1(), n + 1));
    shift + (sum / n as f64).ln_1p()
}

fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len() as f64
}

fn variance(values: &[f64], mean: f64) -> f64 {
    values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / values.len() as f64
}

fn centred(returns: &[f64], mean: f64, out: &mut [f64]) {
    for (a, r) in out.iter_mut().zip(returns) {
        *a = r - mean;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn exponential_utility_of_gaussian_returns_is_mean_minus_half_gamma_variance() {
        let mut rng = SmallRng::seed_from_u64(1);
        let (mu, sigma) = (3.0, 0.5);
        let returns: Vec<f64> = Normal::new(mu, sigma)
            .unwrap()
            .sample_iter(&mut rng)
            .take(400_000)
            .collect();
        for gamma in [-2.0, 0.5, 4.0] {
            let j = Objective::Exponential { gamma }.value(&returns);
            let exact = mu - 0.5 * gamma * sigma * sigma;
            assert!((j - exact).abs() < 0.01, "γ {gamma}: {j} vs {exact}");
        }
    }

    #[test]
    fn gamma_to_zero_is_the_mean_and_huge_gamma_does_not_overflow() {
        let returns = [1.0, 2.0, 4.0, 8.0];
        let mean = 3.75;
        for gamma in [1e-13, 1e-9, -1e-9] {
            let j = Objective::Exponential { gamma }.value(&returns);
            assert!((j - mean).abs() < 1e-7, "γ {gamma}: {j}");
        }
        // γ → +∞ is the worst return, γ → −∞ the best.
        let averse = Objective::Exponential { gamma: 1e6 }.value(&returns);
        let seeking = Objective::Exponential { gamma: -1e6 }.value(&returns);
        assert!((averse - 1.0).abs() < 1e-5 && (seeking - 8.0).abs() < 1e-5);
        let mut a = [0.0; 4];
        Objective::Exponential { gamma: 1e6 }.advantages(&returns, &mut a);
        assert!(a.iter().all(|v| v.is_finite()));
    }

    /// R = cθ with θ ~ N(μ, σ²): J_exp = cμ − γc²σ²/2, so ∂J/∂μ = c, ∂J/∂log σ = −γc²σ².
    #[test]
    fn likelihood_ratio_gradients_match_the_analytic_ones() {
        let (c, mu, sigma) = (1.5, 0.2, 0.4);
        let mut rng = SmallRng::seed_from_u64(5);
        let n = 1_000_000;
        let thetas: Vec<f64> = Normal::new(mu, sigma)
            .unwrap()
            .sample_iter(&mut rng)
            .take(n)
            .collect();
        let returns: Vec<f64> = thetas.iter().map(|t| c * t).collect();
        for objective in [
            Objective::Neutral,
            Objective::Exponential { gamma: 2.0 },
            Objective::Exponential { gamma: -1.0 },
            Objective::MeanVariance { gamma: 2.0 },
        ] {
            let mut a = vec![0.0; n];
            objective.advantages(&returns, &mut a);
            let (mut d_mu, mut d_log_sigma) = (0.0, 0.0);
            for (t, a) in thetas.iter().zip(&a) {
                let z = (t - mu) / sigma;
                d_mu += a * z / sigma;
                d_log_sigma += a * (z * z - 1.0);
            }
            d_mu /= n as f64;
            d_log_sigma /= n as f64;
            let gamma = objective.gamma();
            let (exact_mu, exact_sigma) = (c, -gamma * c * c * sigma * sigma);
            assert!((d_mu - exact_mu).abs() < 0.02, "{objective:?}: ∂μ {d_mu}");
            assert!(
                (d_log_sigma - exact_sigma).abs() < 0.03,
                "{objective:?}: ∂log σ {d_log_sigma} vs {exact_sigma}"
            );
        }
    }
}
