//! The objectives J(R) policy search maximises, estimated from the returns of one batch,
//! and the per-sample coefficients aᵢ of their likelihood-ratio gradients:
//! ∇ω J ≈ (1/N) Σ aᵢ ∇ω log π(θᵢ) (eqs. 3.8–3.11, baselines included).
//!
//! Beyond the thesis (its ch. 6.2.1 asks for them): CVaR_α, the mean of the worst α of
//! the returns, and the variance-constrained mean, max E[R] s.t. Var[R] ≤ b, learnt
//! through its Lagrangian with a multiplier that follows the constraint between batches.

use serde::{Deserialize, Serialize};

/// Below this |γ| the exponential utility is its γ → 0 limit, the mean.
const GAMMA_EPSILON: f64 = 1e-12;

/// What to maximise over the return R. γ > 0 is risk-averse, γ < 0 risk-seeking.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Objective {
    /// `E[R]`.
    Neutral,
    /// −1/γ · log E[exp(−γR)] (eq. 3.4 / 3.7).
    Exponential {
        /// γ: > 0 risk-averse, < 0 risk-seeking, 0 the mean.
        gamma: f64,
    },
    /// `E[R]` − γ/2 · `Var[R]` (eq. 3.6).
    MeanVariance {
        /// γ: > 0 penalises the variance, < 0 rewards it.
        gamma: f64,
    },
    /// CVaR_α(R) = E[R | R ≤ VaR_α], the mean of the worst α-fraction of returns, as
    /// sup_v {v − E[(v − R)⁺]/α} (Rockafellar and Uryasev); 0 < α ≤ 1, α = 1 is the mean.
    Cvar {
        /// α, the share of worst returns averaged, (0, 1].
        alpha: f64,
    },
    /// max `E[R]` subject to `Var[R]` ≤ `bound` (Tamar et al.'s variance-constrained policy
    /// gradient), through the Lagrangian `E[R]` − λ(`Var[R]` − b): the policy ascends it for
    /// the current λ = `multiplier` (start at 0: the plain mean), and
    /// [`Objective::adapt`] moves λ after each batch by projected dual ascent,
    /// λ ← max(0, λ + rate·(Var/b − 1)/√b): up while the batch's variance exceeds b,
    /// down to 0 while it does not. The relative violation is clamped to ≤ 1 so one wild
    /// batch cannot swing λ, and 1/√b gives λ the units of 1/R, so `rate` is scale-free.
    VarianceBound {
        /// b, the variance allowed.
        bound: f64,
        /// λ, the Lagrange multiplier now.
        multiplier: f64,
        /// λ's dual-ascent step.
        rate: f64,
    },
}

/// exp(−γRᵢ) up to one common factor: shifted by the largest exponent, so the largest
/// weight is 1 and nothing overflows whatever the scale of R.
fn exponential_weights(returns: &[f64], gamma: f64) -> impl Iterator<Item = f64> + '_ {
    let shift = returns
        .iter()
        .map(|r| -gamma * r)
        .fold(f64::NEG_INFINITY, f64::max);
    returns.iter().map(move |r| (-gamma * r - shift).exp())
}

/// The multiplier of [`Objective::VarianceBound`] stays below this.
const MULTIPLIER_MAX: f64 = 1e6;

impl Objective {
    /// The mean return: the neutral objective, or the exponential one at γ = 0.
    pub fn is_neutral(&self) -> bool {
        match *self {
            Objective::Neutral => true,
            Objective::Exponential { gamma } => gamma.abs() < GAMMA_EPSILON,
            _ => false,
        }
    }

    /// How many of the batch's returns the gradient estimate rests on: (Σwᵢ)²/Σwᵢ² of the
    /// exponential's weights wᵢ ∝ exp(−γRᵢ), which for a Gaussian R falls as
    /// N·exp(−`γ²Var[R]`) — a handful of 1000 at γ = 10 on the portfolio, where the
    /// estimate is then nearly the score of the worst episode —; α·N for CVaR, N for the
    /// rest.
    pub fn effective_sample_size(&self, returns: &[f64]) -> f64 {
        let n = returns.len() as f64;
        match *self {
            Objective::Exponential { gamma } if gamma.abs() >= GAMMA_EPSILON => {
                let (sum, squares) = exponential_weights(returns, gamma)
                    .fold((0.0, 0.0), |(s, q), w| (s + w, q + w * w));
                sum * sum / squares
            }
            Objective::Cvar { alpha } => (alpha * n).ceil().min(n),
            _ => n,
        }
    }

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
            Objective::Cvar { alpha } => {
                let var = value_at_risk(returns, alpha);
                var - returns.iter().map(|r| (var - r).max(0.0)).sum::<f64>()
                    / (alpha * returns.len() as f64)
            }
            Objective::VarianceBound {
                bound, multiplier, ..
            } => mean - multiplier * (variance(returns, mean) - bound),
        }
    }

    /// The gradient coefficients aᵢ, into `out`, such that (1/N) Σ aᵢ ∇log π(θᵢ)
    /// estimates ∇J:
    /// - neutral: Rᵢ − R̄ (the mean as baseline, eq. 2.12);
    /// - exponential: −(wᵢ − 1)/γ with wᵢ = exp(−γRᵢ)/mean exp(−γR), the exact gradient
    ///   (3.9) with the baseline of (3.11), computed as a softmax so nothing overflows;
    ///   it tends to Rᵢ − R̄ as γ → 0;
    /// - mean-variance: (Rᵢ − R̄) − γ/2·((Rᵢ − R̄)² − Var R) (3.8, baselined);
    /// - CVaR: (Rᵢ − v)/α on the worst α of the batch, 0 elsewhere, v = VaR_α (Tamar et
    ///   al. 2015, "Optimizing the CVaR via sampling"; v is its own baseline);
    /// - variance bound: the mean-variance coefficients with γ = 2λ.
    pub fn advantages(&self, returns: &[f64], out: &mut [f64]) {
        let mean = mean(returns);
        match *self {
            Objective::Neutral => centred(returns, mean, out),
            Objective::Exponential { gamma } if gamma.abs() < GAMMA_EPSILON => {
                centred(returns, mean, out)
            }
            Objective::Exponential { gamma } => {
                let mut sum = 0.0;
                for (a, w) in out.iter_mut().zip(exponential_weights(returns, gamma)) {
                    *a = w;
                    sum += w;
                }
                let n = returns.len() as f64;
                for a in out.iter_mut() {
                    *a = -(*a * n / sum - 1.0) / gamma;
                }
            }
            Objective::MeanVariance { gamma } => mean_variance_advantages(returns, gamma, out),
            Objective::VarianceBound { multiplier, .. } => {
                mean_variance_advantages(returns, 2.0 * multiplier, out)
            }
            Objective::Cvar { alpha } => {
                let var = value_at_risk(returns, alpha);
                for (a, r) in out.iter_mut().zip(returns) {
                    *a = if *r <= var { (r - var) / alpha } else { 0.0 };
                }
            }
        }
    }

    /// After a batch, what the objective learns from it: the variance bound's dual
    /// ascent step on λ (see [`Objective::VarianceBound`]); the others are fixed.
    pub fn adapt(&mut self, returns: &[f64]) {
        if let Objective::VarianceBound {
            bound,
            multiplier,
            rate,
        } = self
        {
            let violation = (variance(returns, mean(returns)) / *bound - 1.0).min(1.0);
            *multiplier =
                (*multiplier + *rate * violation / bound.sqrt()).clamp(0.0, MULTIPLIER_MAX);
        }
    }

    /// γ of the exponential and mean-variance objectives; the mean-variance γ = 2λ the
    /// variance bound currently trades at; zero for the neutral objective and CVaR.
    pub fn gamma(&self) -> f64 {
        match *self {
            Objective::Neutral | Objective::Cvar { .. } => 0.0,
            Objective::Exponential { gamma } | Objective::MeanVariance { gamma } => gamma,
            Objective::VarianceBound { multiplier, .. } => 2.0 * multiplier,
        }
    }

    /// Refuses a non-finite γ, α outside (0, 1], a variance bound or rate that is not
    /// positive and finite, and a negative multiplier.
    pub fn validate(&self) -> crate::check::Checked {
        use crate::check::{Invalid, finite, positive, within};
        match *self {
            Objective::Neutral => Ok(()),
            Objective::Exponential { gamma } | Objective::MeanVariance { gamma } => {
                finite("gamma", gamma)
            }
            Objective::Cvar { alpha } if alpha > 0.0 && alpha <= 1.0 => Ok(()),
            Objective::Cvar { alpha } => Err(Invalid::new("alpha", alpha, "must be in (0, 1]")),
            Objective::VarianceBound {
                bound,
                multiplier,
                rate,
            } => {
                positive("bound", bound, f64::MAX, "")?;
                positive("rate", rate, f64::MAX, "")?;
                within("multiplier", multiplier, 0.0..=f64::MAX, "")
            }
        }
    }
}

/// VaR_α: the ⌈αN⌉-th smallest return, the v at which the Rockafellar–Uryasev supremum
/// is attained on a sample. Copies the batch (learning, not the control loop).
fn value_at_risk(returns: &[f64], alpha: f64) -> f64 {
    if returns.is_empty() {
        return f64::NAN;
    }
    let mut sorted = returns.to_vec();
    let k = ((alpha * returns.len() as f64).ceil() as usize).clamp(1, returns.len()) - 1;
    *sorted.select_nth_unstable_by(k, f64::total_cmp).1
}

fn mean_variance_advantages(returns: &[f64], gamma: f64, out: &mut [f64]) {
    let mean = mean(returns);
    let var = variance(returns, mean);
    for (a, r) in out.iter_mut().zip(returns) {
        let d = r - mean;
        *a = d - 0.5 * gamma * (d * d - var);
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

    /// `n` samples of N(μ, σ²).
    fn gaussian(seed: u64, mu: f64, sigma: f64, n: usize) -> Vec<f64> {
        Normal::new(mu, sigma)
            .unwrap()
            .sample_iter(SmallRng::seed_from_u64(seed))
            .take(n)
            .collect()
    }

    /// 400 000 returns from N(μ, σ²).
    fn gaussian_returns(seed: u64, mu: f64, sigma: f64) -> Vec<f64> {
        gaussian(seed, mu, sigma, 400_000)
    }

    /// (∂/∂μ, ∂/∂log σ) of J from the coefficients `a` of θ ~ N(μ, σ²): the
    /// likelihood-ratio estimate (1/N) Σ aᵢ ∇log π(θᵢ).
    fn score_gradient(thetas: &[f64], a: &[f64], mu: f64, sigma: f64) -> (f64, f64) {
        let (mut d_mu, mut d_log_sigma) = (0.0, 0.0);
        for (t, a) in thetas.iter().zip(a) {
            let z = (t - mu) / sigma;
            d_mu += a * z / sigma;
            d_log_sigma += a * (z * z - 1.0);
        }
        let n = thetas.len() as f64;
        (d_mu / n, d_log_sigma / n)
    }

    /// For Gaussian R the weights exp(−γR) are log-normal: E[w]²/E[w²] = exp(−γ²σ²).
    #[test]
    fn the_effective_sample_size_of_gaussian_returns_is_the_log_normal_one() {
        let (mu, sigma) = (3.0, 0.5);
        let returns = gaussian_returns(2, mu, sigma);
        let n = returns.len() as f64;
        for gamma in [-2.0, 1.0, 2.0] {
            let share = Objective::Exponential { gamma }.effective_sample_size(&returns) / n;
            let exact = (-(gamma * sigma).powi(2)).exp();
            assert!(
                (share / exact - 1.0).abs() < 0.02,
                "γ {gamma}: {share} vs {exact}"
            );
        }
        assert_eq!(Objective::Neutral.effective_sample_size(&returns), n);
        let far = [1e6, -1e6, 0.0];
        let one = Objective::Exponential { gamma: 1.0 }.effective_sample_size(&far);
        assert!((one - 1.0).abs() < 1e-12, "all weight on the worst: {one}");
    }

    #[test]
    fn exponential_utility_of_gaussian_returns_is_mean_minus_half_gamma_variance() {
        let (mu, sigma) = (3.0, 0.5);
        let returns = gaussian_returns(1, mu, sigma);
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
        let n = 1_000_000;
        let thetas = gaussian(5, mu, sigma, n);
        let returns: Vec<f64> = thetas.iter().map(|t| c * t).collect();
        for objective in [
            Objective::Neutral,
            Objective::Exponential { gamma: 2.0 },
            Objective::Exponential { gamma: -1.0 },
            Objective::MeanVariance { gamma: 2.0 },
            // Its Lagrangian at λ = 1 is the mean-variance objective at γ = 2.
            Objective::VarianceBound {
                bound: 0.1,
                multiplier: 1.0,
                rate: 0.05,
            },
        ] {
            let mut a = vec![0.0; n];
            objective.advantages(&returns, &mut a);
            let (d_mu, d_log_sigma) = score_gradient(&thetas, &a, mu, sigma);
            let gamma = objective.gamma();
            let (exact_mu, exact_sigma) = (c, -gamma * c * c * sigma * sigma);
            assert!((d_mu - exact_mu).abs() < 0.02, "{objective:?}: ∂μ {d_mu}");
            assert!(
                (d_log_sigma - exact_sigma).abs() < 0.03,
                "{objective:?}: ∂log σ {d_log_sigma} vs {exact_sigma}"
            );
        }
    }

    /// Φ⁻¹(0.1), from the normal tables, and φ there.
    const Z_TENTH: f64 = -1.281_551_565_544_600_4;
    fn density_at_z_tenth() -> f64 {
        (-0.5 * Z_TENTH * Z_TENTH).exp() / (2.0 * std::f64::consts::PI).sqrt()
    }

    /// R ~ N(μ, σ²): CVaR_α = μ − σ φ(Φ⁻¹(α))/α; CVaR₁ is the mean.
    #[test]
    fn cvar_of_gaussian_returns_is_the_closed_form() {
        let (mu, sigma) = (3.0, 0.5);
        let returns = gaussian_returns(3, mu, sigma);
        let cvar = Objective::Cvar { alpha: 0.1 }.value(&returns);
        let exact = mu - sigma * density_at_z_tenth() / 0.1;
        assert!((cvar - exact).abs() < 0.01, "{cvar} vs {exact}");
        let mean = returns.iter().sum::<f64>() / returns.len() as f64;
        let whole = Objective::Cvar { alpha: 1.0 }.value(&returns);
        assert!((whole - mean).abs() < 1e-9, "{whole} vs {mean}");
    }

    #[test]
    fn cvar_of_a_sample_is_the_mean_of_its_worst() {
        let returns = [7.0, 1.0, 9.0, 4.0, 2.0, 10.0, 3.0, 8.0, 6.0, 5.0];
        let cvar = Objective::Cvar { alpha: 0.3 }.value(&returns);
        assert!((cvar - 2.0).abs() < 1e-12, "{cvar}");
        // Between atoms the supremum interpolates: α = 0.25 is (1 + 2 + 0.5·3)/2.5.
        let cvar = Objective::Cvar { alpha: 0.25 }.value(&returns);
        assert!((cvar - 4.5 / 2.5).abs() < 1e-12, "{cvar}");
    }

    /// R = cθ, θ ~ N(μ, σ²): CVaR_α = cμ − |c|σφ(z_α)/α, so ∂/∂μ = c and
    /// ∂/∂log σ = −|c|σφ(z_α)/α.
    #[test]
    fn cvar_gradient_matches_the_closed_form() {
        let (c, mu, sigma, alpha) = (-1.5, 0.2, 0.4, 0.1);
        let n = 1_000_000;
        let thetas = gaussian(8, mu, sigma, n);
        let returns: Vec<f64> = thetas.iter().map(|t| c * t).collect();
        let mut a = vec![0.0; n];
        Objective::Cvar { alpha }.advantages(&returns, &mut a);
        let (d_mu, d_log_sigma) = score_gradient(&thetas, &a, mu, sigma);
        let exact_sigma = -c.abs() * sigma * density_at_z_tenth() / alpha;
        assert!((d_mu - c).abs() < 0.05, "∂μ {d_mu} vs {c}");
        assert!(
            (d_log_sigma - exact_sigma).abs() < 0.03,
            "∂log σ {d_log_sigma} vs {exact_sigma}"
        );
    }

    /// Dual ascent: λ rises while the variance exceeds the bound, falls to 0 while it
    /// does not, and stays below its cap.
    #[test]
    fn the_variance_multiplier_follows_the_constraint() {
        let returns = [0.0, 4.0]; // variance 4
        let run = |bound: f64, steps: usize| {
            let mut objective = Objective::VarianceBound {
                bound,
                multiplier: 1.0,
                rate: 0.1,
            };
            for _ in 0..steps {
                objective.adapt(&returns);
            }
            objective.gamma() / 2.0
        };
        assert!((run(2.0, 1) - (1.0 + 0.1 / 2f64.sqrt())).abs() < 1e-12);
        assert!((run(8.0, 1) - (1.0 - 0.05 / 8f64.sqrt())).abs() < 1e-12);
        assert!((run(4.0, 10) - 1.0).abs() < 1e-12);
        assert_eq!(run(1e-9, 1000), 1e6);
        assert_eq!(run(8.0, 1000), 0.0);
        assert!(
            Objective::VarianceBound {
                bound: 0.0,
                multiplier: 1.0,
                rate: 0.1
            }
            .validate()
            .unwrap_err()
            .key == "bound"
        );
        assert!(Objective::Cvar { alpha: 1.5 }.validate().is_err());
    }
}
