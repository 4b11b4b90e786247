//! The linear-Gaussian upper-level policy π(θ|s) = N(θ | Mᵀφ(s), diag(σ²)) (thesis eqs.
//! 2.3–2.4), with σ learned through log σ so that it stays positive under any step.
//!
//! Its parameter vector ω is [vec(M) column by column, log σ]: every algorithm sees
//! the policy only through ω, ∇ω log π (A.1–A.5) and the weighted ML fit (A.6–A.10).

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::Features;

/// ln(2π)/2
const HALF_LN_TAU: f64 = 0.918_938_533_204_672_8;

/// Why a policy's parameters, fit or features are not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// Parameters of another length.
    #[error("policy parameters: expected {expected} numbers, got {got}")]
    WrongLength {
        /// The policy's parameter count.
        expected: usize,
        /// The numbers given.
        got: usize,
    },
    /// A parameter is NaN or infinite.
    #[error("policy parameter {index} is not finite ({value})")]
    NonFinite {
        /// Its index.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The weighted fit failed: why.
    #[error("weighted fit: {0}")]
    Fit(&'static str),
    /// A σ is not finite and positive.
    #[error("σ of action {index} is {value}: every σ must be finite and > 0")]
    NonPositiveSigma {
        /// The action's index.
        index: usize,
        /// Its σ.
        value: f64,
    },
    /// The random Fourier features' projection, phases and bandwidth do not fit together.
    #[error("the random Fourier features do not fit together (projection rows, phases, bandwidth)")]
    BadFeatures,
    /// No features or no actions.
    #[error("the policy has no features or no actions (an episodic policy has the bias)")]
    Empty,
    #[error(
        "feature {feature} overflows for states within the task's bounds (|W·s|/ν up to {value:e}): its mean would be NaN"
    )]
    /// A feature overflows within the task's state bounds.
    FeatureOverflow {
        /// The feature.
        feature: usize,
        /// The largest |W·s|/ν it reaches.
        value: f64,
    },
    /// An action's mean can overflow within the task's state bounds.
    #[error("the mean of action {action} can reach {value:e} (Σ|M| over the features): not finite")]
    MeanOverflow {
        /// The action.
        action: usize,
        /// The largest Σ|M| over the features.
        value: f64,
    },
}

/// π(θ|s) = N(Mᵀφ(s), diag(σ²)): a Gaussian policy linear in the features of the state (the
/// episodic policy when φ = `[1]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaussianPolicy {
    features: Features,
    /// M: features × action dimensions.
    weights: DMatrix<f64>,
    log_sigma: DVector<f64>,
    /// The exploration floor: no σ goes below exp(this). Gradient methods on a
    /// risk-averse objective otherwise shrink exploration until learning stops (thesis
    /// Fig. 3.4); −∞ means no floor.
    /// JSON has no −∞: it is written as null, and null (or nothing) reads back as −∞.
    #[serde(default = "no_floor", deserialize_with = "floor_or_none")]
    min_log_sigma: f64,
    /// The exploration ceiling: no σ goes above exp(this). Through a softmax, a σ that
    /// grows reaches allocations the mean cannot, and the mean stops learning (see
    /// `rally exp portfolio`); +∞ (null in JSON) means no ceiling.
    #[serde(default = "no_ceiling", deserialize_with = "ceiling_or_none")]
    max_log_sigma: f64,
}

fn no_floor() -> f64 {
    f64::NEG_INFINITY
}

fn no_ceiling() -> f64 {
    f64::INFINITY
}

fn floor_or_none<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    let floor: Option<f64> = serde::Deserialize::deserialize(deserializer)?;
    Ok(floor.unwrap_or(f64::NEG_INFINITY))
}

fn ceiling_or_none<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
    let ceiling: Option<f64> = serde::Deserialize::deserialize(deserializer)?;
    Ok(ceiling.unwrap_or(f64::INFINITY))
}

impl GaussianPolicy {
    /// The episodic policy N(μ, diag(σ²)).
    pub fn episodic(mean: &DVector<f64>, sigma: &DVector<f64>) -> Self {
        assert_eq!(mean.len(), sigma.len());
        Self {
            features: Features::Bias,
            weights: DMatrix::from_row_slice(1, mean.len(), mean.as_slice()),
            log_sigma: sigma.map(f64::ln),
            min_log_sigma: f64::NEG_INFINITY,
            max_log_sigma: f64::INFINITY,
        }
    }

    /// The contextual policy N(Mᵀφ(s), diag(σ²)) starting from M = 0 but for the bias
    /// row, which holds `mean`: at first every context gets the same θ distribution.
    pub fn contextual(features: Features, mean: &DVector<f64>, sigma: &DVector<f64>) -> Self {
        assert_eq!(mean.len(), sigma.len());
        let mut weights = DMatrix::zeros(features.len(), mean.len());
        weights.row_mut(0).copy_from(&mean.transpose());
        Self {
            features,
            weights,
            log_sigma: sigma.map(f64::ln),
            min_log_sigma: f64::NEG_INFINITY,
            max_log_sigma: f64::INFINITY,
        }
    }

    /// A policy from its parts: M (features × actions) and σ; refused when the sizes do
    /// not fit or a value is not finite, or a σ is not positive.
    pub fn from_parts(
        features: Features,
        weights: DMatrix<f64>,
        sigma: &DVector<f64>,
    ) -> Result<Self, PolicyError> {
        if weights.nrows() != features.len() || weights.ncols() != sigma.len() {
            return Err(PolicyError::WrongLength {
                expected: features.len() * sigma.len(),
                got: weights.len(),
            });
        }
        let policy = Self {
            features,
            weights,
            log_sigma: sigma.map(f64::ln),
            min_log_sigma: f64::NEG_INFINITY,
            max_log_sigma: f64::INFINITY,
        };
        if let Some((index, &value)) = sigma
            .iter()
            .enumerate()
            .find(|(_, s)| !(**s > 0.0 && s.is_finite()))
        {
            return Err(PolicyError::NonPositiveSigma { index, value });
        }
        policy.validate()?;
        Ok(policy)
    }

    /// This policy played on an affine map of the state, A·s + b: the mean at s is this
    /// policy's mean at As + b, σ the same — exactly, by precomposing the features
    /// ([`Features::precomposed`]).
    pub fn on_mapped_state(&self, map: &DMatrix<f64>, shift: &DVector<f64>) -> Self {
        Self {
            features: self.features.precomposed(map, shift),
            ..self.clone()
        }
    }

    /// A policy from its JSON (as `rally learn` writes it), checked: unknown fields
    /// refused, sizes that fit together, finite values.
    pub fn from_json(text: &str) -> Result<Self, crate::check::ConfigError> {
        let policy: Self =
            serde_json::from_str(text).map_err(|e| crate::check::ConfigError::Syntax {
                line: e.line(),
                message: e.to_string(),
            })?;
        policy
            .validate()
            .map_err(|e| crate::check::ConfigError::Refused(e.to_string()))?;
        Ok(policy)
    }

    /// Checks what deserialisation does not: sizes that fit and finite values.
    pub fn validate(&self) -> Result<(), PolicyError> {
        if self.features.is_empty() || self.log_sigma.is_empty() {
            return Err(PolicyError::Empty);
        }
        if self.weights.nrows() != self.features.len()
            || self.weights.ncols() != self.log_sigma.len()
        {
            return Err(PolicyError::WrongLength {
                expected: self.features.len() * self.log_sigma.len(),
                got: self.weights.len(),
            });
        }
        if let Some((index, &value)) = self
            .weights
            .iter()
            .chain(self.log_sigma.iter())
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(PolicyError::NonFinite { index, value });
        }
        if let Features::RandomFourier(rff) = &self.features {
            let inner = rff
                .projection()
                .iter()
                .chain(rff.phases().iter())
                .all(|v| v.is_finite());
            let fits = rff.projection().nrows() == rff.phases().len();
            if !(inner && fits && rff.bandwidth() > 0.0 && rff.bandwidth().is_finite()) {
                return Err(PolicyError::BadFeatures);
            }
        }
        Ok(())
    }

    /// Checks that the mean and σ are finite for every state s with |sⱼ| ≤ `bound[j]`:
    /// each feature's argument |W·s|/ν stays well inside f64 (cos of an overflow is NaN),
    /// the mean Mᵀφ cannot overflow (|φ| ≤ 1), and σ = exp(log σ) is finite. A policy
    /// that passes [`Self::validate`] can still fail this: huge but finite numbers.
    pub fn check_bounded(&self, bound: &[f64]) -> Result<(), PolicyError> {
        // Beyond 1e12 the cosine's argument has lost its fractional part to rounding.
        const MAX_ARGUMENT: f64 = 1e12;
        if let Features::RandomFourier(rff) = &self.features {
            for (feature, row) in rff.projection().row_iter().enumerate() {
                let reach: f64 = row.iter().zip(bound).map(|(w, b)| w.abs() * b).sum();
                let value = reach / rff.bandwidth();
                // NaN is refused too: it compares false.
                if value.is_nan() || value > MAX_ARGUMENT {
                    return Err(PolicyError::FeatureOverflow { feature, value });
                }
            }
        }
        for (action, column) in self.weights.column_iter().enumerate() {
            let value: f64 = column.iter().map(|m| m.abs()).sum();
            if !value.is_finite() {
                return Err(PolicyError::MeanOverflow { action, value });
            }
        }
        if let Some((index, &value)) = self
            .log_sigma
            .iter()
            .enumerate()
            .find(|(_, l)| !l.exp().is_finite())
        {
            return Err(PolicyError::NonPositiveSigma {
                index,
                value: value.exp(),
            });
        }
        Ok(())
    }

    /// Keeps every σ at or above `min_sigma` from now on (0 for no floor).
    pub fn with_min_sigma(mut self, min_sigma: f64) -> Self {
        self.min_log_sigma = min_sigma.ln();
        self.bound_sigma();
        self
    }

    /// Keeps every σ at or below `max_sigma` from now on (∞ for no ceiling).
    pub fn with_max_sigma(mut self, max_sigma: f64) -> Self {
        self.max_log_sigma = max_sigma.ln();
        self.bound_sigma();
        self
    }

    /// Clamps every log σ into [floor, ceiling] (the floor wins should they cross).
    fn bound_sigma(&mut self) {
        let (floor, ceiling) = (self.min_log_sigma, self.max_log_sigma);
        self.log_sigma.apply(|l| *l = l.min(ceiling).max(floor));
    }

    /// The features φ.
    pub fn features(&self) -> &Features {
        &self.features
    }

    /// The dimension of θ.
    pub fn action_dim(&self) -> usize {
        self.log_sigma.len()
    }

    /// The number of features.
    pub fn feature_count(&self) -> usize {
        self.weights.nrows()
    }

    /// The dimension of ω.
    pub fn parameter_count(&self) -> usize {
        self.weights.len() + self.log_sigma.len()
    }

    /// M, features × actions.
    pub fn weights(&self) -> &DMatrix<f64> {
        &self.weights
    }

    /// σ, per action.
    pub fn sigma(&self) -> DVector<f64> {
        self.log_sigma.map(f64::exp)
    }

    /// The parameters as one vector: M column-major, then log σ.
    pub fn parameters(&self) -> DVector<f64> {
        DVector::from_iterator(
            self.parameter_count(),
            self.weights.iter().chain(self.log_sigma.iter()).copied(),
        )
    }

    /// Sets ω, refusing a vector of the wrong length or with a non-finite entry.
    pub fn set_parameters(&mut self, omega: &[f64]) -> Result<(), PolicyError> {
        if omega.len() != self.parameter_count() {
            return Err(PolicyError::WrongLength {
                expected: self.parameter_count(),
                got: omega.len(),
            });
        }
        if let Some((index, &value)) = omega.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PolicyError::NonFinite { index, value });
        }
        let (m, s) = omega.split_at(self.weights.len());
        self.weights.as_mut_slice().copy_from_slice(m);
        self.log_sigma.as_mut_slice().copy_from_slice(s);
        self.bound_sigma();
        Ok(())
    }

    /// ω ← ω + δω, refused like [`Self::set_parameters`].
    pub fn step_parameters(&mut self, delta: &DVector<f64>) -> Result<(), PolicyError> {
        self.set_parameters((self.parameters() + delta).as_slice())
    }

    /// The mean Mᵀφ into `out`.
    pub fn mean(&self, phi: &[f64], out: &mut [f64]) {
        for (j, value) in out.iter_mut().enumerate() {
            *value = self.mean_at(phi, j);
        }
    }

    /// The mean at state `context`, features and all, in new buffers: for callers off
    /// the control loop (which evaluates into buffers of its own).
    pub fn mean_of(&self, context: &[f64]) -> Vec<f64> {
        let mut phi = vec![0.0; self.feature_count()];
        self.features().evaluate(context, &mut phi);
        let mut theta = vec![0.0; self.action_dim()];
        self.mean(&phi, &mut theta);
        theta
    }

    /// θ ~ π(·|φ) into `out`.
    pub fn sample(&self, phi: &[f64], rng: &mut impl Rng, out: &mut [f64]) {
        self.sample_scaled(phi, self.log_sigma.iter().map(|l| l.exp()), rng, out);
    }

    /// A sampler for many draws (a batch's): it takes σ = exp(log σ) once. Its draws
    /// are [`Self::sample`]'s, from the same random stream.
    pub fn sampler(&self) -> Sampler<'_> {
        Sampler {
            policy: self,
            sigma: self.sigma(),
        }
    }

    /// The exploration of one draw, θ less its mean (σ·z per action), into `out`: what
    /// [`Self::sample`] adds to the mean, from the same random stream.
    pub fn exploration(&self, rng: &mut impl Rng, out: &mut [f64]) {
        for (value, log_sigma) in out.iter_mut().zip(self.log_sigma.iter()) {
            let z: f64 = StandardNormal.sample(rng);
            *value = log_sigma.exp() * z;
        }
    }

    fn sample_scaled(
        &self,
        phi: &[f64],
        sigma: impl Iterator<Item = f64>,
        rng: &mut impl Rng,
        out: &mut [f64],
    ) {
        self.mean(phi, out);
        for (value, sigma) in out.iter_mut().zip(sigma) {
            let z: f64 = StandardNormal.sample(rng);
            *value += sigma * z;
        }
    }

    /// log π(`theta` | s), given φ(s) as `phi`.
    pub fn log_density(&self, phi: &[f64], theta: &[f64]) -> f64 {
        (0..self.action_dim())
            .map(|j| {
                let z = (theta[j] - self.mean_at(phi, j)) / self.log_sigma[j].exp();
                -0.5 * z * z - self.log_sigma[j] - HALF_LN_TAU
            })
            .sum()
    }

    /// ∇ω log π(θ|φ) into `out` (length [`Self::parameter_count`]):
    /// ∂/∂M_fj = φ_f (θ_j − μ_j)/σ_j² (A.4) and ∂/∂log σ_j = (θ_j − μ_j)²/σ_j² − 1 (A.3
    /// times σ_j).
    pub fn score(&self, phi: &[f64], theta: &[f64], out: &mut [f64]) {
        let features = self.feature_count();
        let (m, s) = out.split_at_mut(self.weights.len());
        for j in 0..self.action_dim() {
            let inv_var = (-2.0 * self.log_sigma[j]).exp();
            let residual = theta[j] - self.mean_at(phi, j);
            for (f, value) in m[j * features..(j + 1) * features].iter_mut().enumerate() {
                *value = phi[f] * residual * inv_var;
            }
            s[j] = residual * residual * inv_var - 1.0;
        }
    }

    /// The means Mᵀφ of every episode at once: `features` is features × N, the result
    /// actions × N (one matrix product instead of N·actions dot products).
    pub fn means(&self, features: &DMatrix<f64>) -> DMatrix<f64> {
        self.weights.tr_mul(features)
    }

    /// log π(θᵢ|φᵢ) of every episode into `out`, from the θs (actions × N) and their
    /// means from [`Self::means`].
    pub fn log_densities(&self, actions: &DMatrix<f64>, means: &DMatrix<f64>, out: &mut [f64]) {
        let inv_sigma = self.log_sigma.map(|l| (-l).exp());
        let normaliser = self.log_sigma.sum() + HALF_LN_TAU * self.action_dim() as f64;
        for (i, value) in out.iter_mut().enumerate() {
            let mut quadratic = 0.0;
            for j in 0..self.action_dim() {
                let z = (actions[(j, i)] - means[(j, i)]) * inv_sigma[j];
                quadratic += z * z;
            }
            *value = -0.5 * quadratic - normaliser;
        }
    }

    /// Σᵢ wᵢ ∇ω log π(θᵢ|φᵢ) over a batch, batched: the M block is Φ·Cᵀ with
    /// Cⱼᵢ = wᵢ(θⱼᵢ − μⱼᵢ)/σⱼ², one matrix product.
    pub fn weighted_score(
        &self,
        features: &DMatrix<f64>,
        actions: &DMatrix<f64>,
        means: &DMatrix<f64>,
        weights: &[f64],
    ) -> DVector<f64> {
        let inv_var = self.log_sigma.map(|l| (-2.0 * l).exp());
        let mut c = actions - means;
        let mut log_sigma_part = DVector::zeros(self.action_dim());
        for (i, w) in weights.iter().enumerate() {
            for j in 0..self.action_dim() {
                let residual = c[(j, i)];
                log_sigma_part[j] += w * (residual * residual * inv_var[j] - 1.0);
                c[(j, i)] = w * residual * inv_var[j];
            }
        }
        // Φ·Cᵀ, transposing the smaller of the two (both are N columns wide): C for
        // hundreds of features, Φ for the episodic policy's one.
        let m_part = if features.nrows() < self.action_dim() {
            (c * features.transpose()).transpose()
        } else {
            features * c.transpose()
        };
        DVector::from_iterator(
            self.parameter_count(),
            m_part.iter().chain(log_sigma_part.iter()).copied(),
        )
    }

    /// KL(self ‖ other) of the two θ distributions at features φ.
    pub fn kl_divergence(&self, other: &Self, phi: &[f64]) -> f64 {
        (0..self.action_dim())
            .map(|j| {
                let (mu_p, mu_q) = (self.mean_at(phi, j), other.mean_at(phi, j));
                let ratio = (2.0 * (self.log_sigma[j] - other.log_sigma[j])).exp();
                let shift = (mu_p - mu_q) * (mu_p - mu_q) * (-2.0 * other.log_sigma[j]).exp();
                other.log_sigma[j] - self.log_sigma[j] + 0.5 * (ratio + shift - 1.0)
            })
            .sum()
    }

    /// Adds ∇ω of KL(old ‖ self) at φ, with respect to this policy's parameters, to `out`.
    pub fn add_kl_gradient(&self, old: &Self, phi: &[f64], out: &mut [f64]) {
        let features = self.feature_count();
        let (m, s) = out.split_at_mut(self.weights.len());
        for j in 0..self.action_dim() {
            let (mu_old, mu_new) = (old.mean_at(phi, j), self.mean_at(phi, j));
            let inv_var = (-2.0 * self.log_sigma[j]).exp();
            let old_var = (2.0 * old.log_sigma[j]).exp();
            for (f, value) in m[j * features..(j + 1) * features].iter_mut().enumerate() {
                *value += phi[f] * (mu_new - mu_old) * inv_var;
            }
            s[j] += 1.0 - (old_var + (mu_old - mu_new) * (mu_old - mu_new)) * inv_var;
        }
    }

    /// The weighted maximum-likelihood fit (A.6–A.10) to θs (columns of `actions`) with
    /// features (columns of `features`) and weights d ≥ 0: M by weighted ridge
    /// regression (ridge relative to the largest diagonal entry, so that 800 features
    /// and a few hundred samples stay solvable), σ² by the unbiased weighted variance
    /// (A.8), each σ kept at least `min_sigma` so that exploration never collapses.
    pub fn fit_weighted(
        &mut self,
        features: &DMatrix<f64>,
        actions: &DMatrix<f64>,
        weights: &[f64],
        min_sigma: f64,
        ridge: f64,
    ) -> Result<(), PolicyError> {
        let n = weights.len();
        let sum: f64 = weights.iter().sum();
        let sum_sq: f64 = weights.iter().map(|d| d * d).sum();
        if !(sum > 0.0 && sum.is_finite()) {
            return Err(PolicyError::Fit(
                "the weights sum to zero or are not finite",
            ));
        }
        let z = (sum * sum - sum_sq) / sum;
        if z <= 0.0 {
            return Err(PolicyError::Fit("all weight on one sample"));
        }
        // Φᵀ D Φ and Φᵀ D Θ, with samples as columns: A = Σ dᵢ φᵢφᵢᵀ, B = Σ dᵢ φᵢθᵢᵀ.
        let scaled = DMatrix::from_fn(features.nrows(), n, |f, i| features[(f, i)] * weights[i]);
        let mut a = &scaled * features.transpose();
        let b = &scaled * actions.transpose();
        let scale = a.diagonal().max();
        for f in 0..a.nrows() {
            a[(f, f)] += ridge * scale;
        }
        let cholesky = a
            .cholesky()
            .ok_or(PolicyError::Fit("the weighted feature matrix is singular"))?;
        let weights_m = cholesky.solve(&b);
        if weights_m.iter().any(|v| !v.is_finite()) {
            return Err(PolicyError::Fit("the mean came out non-finite"));
        }
        self.weights = weights_m;
        let mut mean = vec![0.0; self.action_dim()];
        let mut variance = vec![0.0; self.action_dim()];
        for i in 0..n {
            self.mean(features.column(i).as_slice(), &mut mean);
            for j in 0..self.action_dim() {
                let r = actions[(j, i)] - mean[j];
                variance[j] += weights[i] * r * r;
            }
        }
        for (j, v) in variance.iter().enumerate() {
            self.log_sigma[j] = (v / z).sqrt().max(min_sigma).ln();
        }
        self.bound_sigma();
        Ok(())
    }

    fn mean_at(&self, phi: &[f64], j: usize) -> f64 {
        // Column j of the column-major M as a slice, a plain dot product: the batch
        // sampler takes one per action and episode.
        let features = self.weights.nrows();
        self.weights.as_slice()[j * features..(j + 1) * features]
            .iter()
            .zip(phi)
            .map(|(m, p)| m * p)
            .sum()
    }
}

/// [`GaussianPolicy::sampler`].
pub struct Sampler<'p> {
    policy: &'p GaussianPolicy,
    sigma: DVector<f64>,
}

impl Sampler<'_> {
    /// θ ~ π(·|φ) into `out`.
    pub fn sample(&self, phi: &[f64], rng: &mut impl Rng, out: &mut [f64]) {
        self.policy
            .sample_scaled(phi, self.sigma.iter().copied(), rng, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::RandomFourierFeatures;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;

    fn contextual() -> (GaussianPolicy, Vec<f64>, Vec<f64>) {
        let mut rng = SmallRng::seed_from_u64(7);
        let rff = RandomFourierFeatures::new(5, 2, 0.8, &mut rng);
        let mut policy = GaussianPolicy::contextual(
            Features::RandomFourier(rff),
            &DVector::from_row_slice(&[1.0, -2.0]),
            &DVector::from_row_slice(&[0.5, 1.5]),
        );
        let omega = policy.parameters().map(|v| v + 0.3 * (v * 13.0).sin());
        policy.set_parameters(omega.as_slice()).unwrap();
        let mut phi = vec![0.0; 5];
        policy.features().evaluate(&[0.4, -0.3], &mut phi);
        (policy, phi, vec![0.7, -1.1])
    }

    #[test]
    fn a_draw_is_its_mean_plus_its_exploration_from_the_same_stream() {
        let (policy, phi, _) = contextual();
        let (mut drawn, mut mean, mut exploration) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        policy.sample(&phi, &mut SmallRng::seed_from_u64(3), &mut drawn);
        policy.mean(&phi, &mut mean);
        policy.exploration(&mut SmallRng::seed_from_u64(3), &mut exploration);
        for j in 0..2 {
            assert_eq!(drawn[j], mean[j] + exploration[j]);
        }
        assert!(exploration.iter().all(|e| *e != 0.0));
    }

    #[test]
    fn score_matches_finite_differences_of_the_log_density() {
        let (policy, phi, theta) = contextual();
        let mut score = vec![0.0; policy.parameter_count()];
        policy.score(&phi, &theta, &mut score);
        let omega = policy.parameters();
        for k in 0..omega.len() {
            let h = 1e-6;
            let mut p = policy.clone();
            let mut plus = omega.clone();
            plus[k] += h;
            p.set_parameters(plus.as_slice()).unwrap();
            let up = p.log_density(&phi, &theta);
            let mut minus = omega.clone();
            minus[k] -= h;
            p.set_parameters(minus.as_slice()).unwrap();
            let down = p.log_density(&phi, &theta);
            let fd = (up - down) / (2.0 * h);
            assert!((score[k] - fd).abs() < 1e-7, "ω[{k}]: {} vs {fd}", score[k]);
        }
    }

    #[test]
    fn the_batched_densities_and_score_equal_the_per_episode_ones() {
        use rand::RngExt;
        let (policy, _, _) = contextual();
        let mut rng = SmallRng::seed_from_u64(3);
        let n = 9;
        let mut features = DMatrix::zeros(5, n);
        let mut actions = DMatrix::zeros(2, n);
        let weights: Vec<f64> = (0..n).map(|i| (i as f64 - 4.0) * 0.3).collect();
        let mut expected = DVector::zeros(policy.parameter_count());
        let mut score = vec![0.0; policy.parameter_count()];
        let mut densities = Vec::new();
        for (i, weight) in weights.iter().enumerate() {
            let s = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            let mut phi = vec![0.0; 5];
            policy.features().evaluate(&s, &mut phi);
            let mut theta = vec![0.0; 2];
            policy.sample(&phi, &mut rng, &mut theta);
            features.column_mut(i).copy_from_slice(&phi);
            actions.column_mut(i).copy_from_slice(&theta);
            policy.score(&phi, &theta, &mut score);
            expected += DVector::from_column_slice(&score) * *weight;
            densities.push(policy.log_density(&phi, &theta));
        }
        let means = policy.means(&features);
        let mut batched = vec![0.0; n];
        policy.log_densities(&actions, &means, &mut batched);
        for (a, b) in batched.iter().zip(&densities) {
            assert!((a - b).abs() < 1e-12, "{a} vs {b}");
        }
        let got = policy.weighted_score(&features, &actions, &means, &weights);
        assert!((got - expected).amax() < 1e-12);
    }

    #[test]
    fn kl_gradient_matches_finite_differences() {
        let (policy, phi, _) = contextual();
        let mut old = policy.clone();
        let shifted = policy.parameters().map(|v| v * 0.9 + 0.05);
        old.set_parameters(shifted.as_slice()).unwrap();
        let mut gradient = vec![0.0; policy.parameter_count()];
        policy.add_kl_gradient(&old, &phi, &mut gradient);
        let omega = policy.parameters();
        for k in 0..omega.len() {
            let h = 1e-6;
            let kl_at = |delta: f64| {
                let mut p = policy.clone();
                let mut o = omega.clone();
                o[k] += delta;
                p.set_parameters(o.as_slice()).unwrap();
                old.kl_divergence(&p, &phi)
            };
            let fd = (kl_at(h) - kl_at(-h)) / (2.0 * h);
            assert!(
                (gradient[k] - fd).abs() < 1e-7,
                "ω[{k}]: {} vs {fd}",
                gradient[k]
            );
        }
        assert!(policy.kl_divergence(&policy, &phi).abs() < 1e-15);
    }

    #[test]
    fn sample_fisher_matrix_matches_the_closed_form() {
        // For N(μ, σ²) in (μ, log σ) the Fisher matrix is diag(1/σ², 2).
        let sigma = [0.5, 2.0];
        let policy = GaussianPolicy::episodic(
            &DVector::from_row_slice(&[1.0, -3.0]),
            &DVector::from_row_slice(&sigma),
        );
        let mut rng = SmallRng::seed_from_u64(11);
        let n = 200_000;
        let mut fisher = DMatrix::<f64>::zeros(4, 4);
        let (mut theta, mut score) = (vec![0.0; 2], vec![0.0; 4]);
        for _ in 0..n {
            policy.sample(&[1.0], &mut rng, &mut theta);
            policy.score(&[1.0], &theta, &mut score);
            let g = DVector::from_row_slice(&score);
            fisher += &g * g.transpose();
        }
        fisher /= n as f64;
        let expected = DMatrix::from_diagonal(&DVector::from_row_slice(&[
            1.0 / (sigma[0] * sigma[0]),
            1.0 / (sigma[1] * sigma[1]),
            2.0,
            2.0,
        ]));
        // Monte-Carlo error of a 4th moment over 2e5 samples: about 1 %.
        for i in 0..4 {
            for j in 0..4 {
                let tolerance = 0.03 * expected[(i, i)].max(expected[(j, j)]);
                assert!(
                    (fisher[(i, j)] - expected[(i, j)]).abs() < tolerance,
                    "F[{i},{j}] = {} vs {}",
                    fisher[(i, j)],
                    expected[(i, j)]
                );
            }
        }
    }

    #[test]
    fn weighted_fit_with_equal_weights_is_the_sample_mean_and_unbiased_variance() {
        let actions = DMatrix::from_row_slice(1, 4, &[1.0, 2.0, 4.0, 7.0]);
        let features = DMatrix::from_element(1, 4, 1.0);
        let mut policy = GaussianPolicy::episodic(
            &DVector::from_element(1, 0.0),
            &DVector::from_element(1, 1.0),
        );
        policy
            .fit_weighted(&features, &actions, &[2.0; 4], 1e-9, 0.0)
            .unwrap();
        assert!((policy.weights()[(0, 0)] - 3.5).abs() < 1e-12);
        // Unbiased sample variance of [1, 2, 4, 7]: 7.
        assert!((policy.sigma()[0] - 7f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn exploration_stays_between_its_floor_and_ceiling() {
        let mut policy = GaussianPolicy::episodic(
            &DVector::from_element(2, 0.0),
            &DVector::from_row_slice(&[0.01, 5.0]),
        )
        .with_min_sigma(0.1)
        .with_max_sigma(2.0);
        let bounded = |p: &GaussianPolicy| {
            (p.sigma()[0] - 0.1).abs() < 1e-12 && (p.sigma()[1] - 2.0).abs() < 1e-12
        };
        assert!(bounded(&policy));
        // A step far past either bound lands on it.
        let mut omega = policy.parameters();
        omega[2] = -30.0;
        omega[3] = 30.0;
        policy.set_parameters(omega.as_slice()).unwrap();
        assert!(bounded(&policy));
        // So does a fit to samples spread wider than the ceiling.
        let actions = DMatrix::from_row_slice(2, 4, &[0.0, 0.0, 0.0, 0.0, -9.0, 9.0, -9.0, 9.0]);
        let features = DMatrix::from_element(1, 4, 1.0);
        policy
            .fit_weighted(&features, &actions, &[1.0; 4], 1e-9, 0.0)
            .unwrap();
        assert!(bounded(&policy));
        // The bounds are part of the policy file; an unbounded policy reads back as one.
        let unbounded =
            GaussianPolicy::episodic(&DVector::zeros(1), &DVector::from_element(1, 1.0));
        for p in [&policy, &unbounded] {
            let read: GaussianPolicy =
                serde_json::from_str(&serde_json::to_string(p).unwrap()).unwrap();
            assert_eq!(&read, p);
        }
    }

    #[test]
    fn bad_parameters_are_refused_by_name() {
        let (mut policy, _, _) = contextual();
        let before = policy.clone();
        assert_eq!(
            policy.set_parameters(&[0.0; 3]),
            Err(PolicyError::WrongLength {
                expected: 12,
                got: 3
            })
        );
        let mut omega = policy.parameters();
        omega[4] = f64::NAN;
        assert!(matches!(
            policy.set_parameters(omega.as_slice()),
            Err(PolicyError::NonFinite { index: 4, .. })
        ));
        assert_eq!(policy, before);
    }
}
