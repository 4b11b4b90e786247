//! Feature maps φ(s) of a contextual policy's mean Mᵀφ(s) (thesis eq. 2.4).

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand::RngExt;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The features of a policy's mean. Both maps start with the bias φ₀ = 1, so the
/// episodic policy N(μ, Σ) is the contextual one with φ(s) = `[1]` and M = μᵀ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Features {
    /// φ(s) = `[1]`: the episodic upper-level policy (eq. 2.3), blind to the context.
    Bias,
    /// φ(s) = √(2/D)·cos(W s + b): random Fourier features of the context.
    RandomFourier(RandomFourierFeatures),
}

impl Features {
    /// The number of features, the bias included.
    pub fn len(&self) -> usize {
        match self {
            Features::Bias => 1,
            Features::RandomFourier(rff) => rff.len(),
        }
    }

    /// Whether there are no features (never: the bias is one).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The dimension of the context s the map expects (0 for [`Features::Bias`]).
    pub fn context_dim(&self) -> usize {
        match self {
            Features::Bias => 0,
            Features::RandomFourier(rff) => rff.context_dim(),
        }
    }

    /// The features of an affine map of the state: φ'(s) = φ(A·s + b), exactly, for a
    /// square A of the context's dimension (the bias map is blind to s: itself).
    pub fn precomposed(&self, map: &DMatrix<f64>, shift: &DVector<f64>) -> Self {
        match self {
            Features::Bias => Features::Bias,
            Features::RandomFourier(rff) => Features::RandomFourier(rff.precomposed(map, shift)),
        }
    }

    /// φ(s) into `out` (length [`Features::len`]).
    pub fn evaluate(&self, context: &[f64], out: &mut [f64]) {
        match self {
            Features::Bias => out[0] = 1.0,
            Features::RandomFourier(rff) => rff.evaluate(context, out),
        }
    }
}

/// Random Fourier features φᵢ(s) = cos(Σⱼ Wᵢⱼ sⱼ / ν + φᵢ) (eq. 2.5) with W ~ N(0, 1),
/// phases uniform in [0, 2π), and the bias φ₀ = 1 (W₀ = 0, φ₀ = 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomFourierFeatures {
    /// W, features × context dimensions; row 0 is zero.
    weights: DMatrix<f64>,
    phases: DVector<f64>,
    bandwidth: f64,
}

impl RandomFourierFeatures {
    /// `count` features in all (the bias among them) over contexts of `context_dim`
    /// dimensions, with bandwidth ν.
    pub fn new(count: usize, context_dim: usize, bandwidth: f64, rng: &mut impl Rng) -> Self {
        assert!(count >= 1, "at least the bias feature");
        assert!(
            bandwidth > 0.0 && bandwidth.is_finite(),
            "bandwidth must be > 0"
        );
        let mut weights = DMatrix::from_fn(count, context_dim, |_, _| StandardNormal.sample(rng));
        weights.row_mut(0).fill(0.0);
        let mut phases =
            DVector::from_fn(count, |_, _| rng.random_range(0.0..std::f64::consts::TAU));
        phases[0] = 0.0;
        Self {
            weights,
            phases,
            bandwidth,
        }
    }

    /// `count` features of the standardised state zⱼ = (sⱼ − μⱼ)/σⱼ with bandwidth ν in z,
    /// folded into W and the phases (Wᵢⱼ/σⱼ, φᵢ − Σⱼ Wᵢⱼ μⱼ/(σⱼ ν)) so that they are
    /// evaluated on s itself: a state whose dimensions vary on different scales (metres,
    /// m/s, a tenth of a second) is resolved along each. `scale` must be positive; an
    /// infinite one leaves the features blind to its dimension.
    pub fn standardized(
        count: usize,
        mean: &[f64],
        scale: &[f64],
        bandwidth: f64,
        rng: &mut impl Rng,
    ) -> Self {
        let mut features = Self::new(count, mean.len(), bandwidth, rng);
        for i in 1..count {
            let mut shift = 0.0;
            for (j, (m, s)) in mean.iter().zip(scale).enumerate() {
                features.weights[(i, j)] /= s;
                shift += features.weights[(i, j)] * m;
            }
            features.phases[i] -= shift / bandwidth;
        }
        features
    }

    /// Features from their parts: W (features × context, row 0 the bias's zeros),
    /// phases and bandwidth; None when they do not fit together or are not finite.
    pub fn from_parts(weights: DMatrix<f64>, phases: DVector<f64>, bandwidth: f64) -> Option<Self> {
        let fits = weights.nrows() == phases.len() && !phases.is_empty();
        let finite = weights.iter().chain(phases.iter()).all(|v| v.is_finite());
        (fits && finite && bandwidth > 0.0 && bandwidth.is_finite()).then_some(Self {
            weights,
            phases,
            bandwidth,
        })
    }

    /// The features of A·s + b evaluated on s: cos(W(As + b)/ν + φ) = cos((WA)s/ν +
    /// (φ + Wb/ν)), so W' = W·A and φ' = φ + W·b/ν — the same features, exactly, at no
    /// cost per evaluation (the bias row stays zero).
    pub fn precomposed(&self, map: &DMatrix<f64>, shift: &DVector<f64>) -> Self {
        assert_eq!(map.shape(), (self.context_dim(), self.context_dim()));
        assert_eq!(shift.len(), self.context_dim());
        Self {
            weights: &self.weights * map,
            phases: &self.phases + &self.weights * shift / self.bandwidth,
            bandwidth: self.bandwidth,
        }
    }

    /// W, features × context dimensions.
    pub fn projection(&self) -> &DMatrix<f64> {
        &self.weights
    }

    /// The phases b.
    pub fn phases(&self) -> &DVector<f64> {
        &self.phases
    }

    /// The number of features D.
    pub fn len(&self) -> usize {
        self.phases.len()
    }

    /// Whether there are none (never).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The context's dimension.
    pub fn context_dim(&self) -> usize {
        self.weights.ncols()
    }

    /// The kernel bandwidth ν.
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth
    }

    /// φ(`context`) into `out` (no allocation).
    pub fn evaluate(&self, context: &[f64], out: &mut [f64]) {
        debug_assert_eq!(context.len(), self.context_dim());
        for (i, value) in out.iter_mut().enumerate().take(self.len()) {
            let projection: f64 = (0..context.len())
                .map(|j| self.weights[(i, j)] * context[j])
                .sum();
            *value = (projection / self.bandwidth + self.phases[i]).cos();
        }
        out[0] = 1.0;
    }
}

/// The bandwidth the thesis suggests (after Rajeswaran et al.): the mean pairwise
/// Euclidean distance of sampled states. None for fewer than two states or when all
/// coincide.
pub fn mean_pairwise_distance(states: &[DVector<f64>]) -> Option<f64> {
    let n = states.len();
    if n < 2 {
        return None;
    }
    let mut sum = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            sum += (&states[i] - &states[j]).norm();
        }
    }
    let mean = sum / (n * (n - 1) / 2) as f64;
    (mean > 0.0 && mean.is_finite()).then_some(mean)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Standardised features of s are the plain features of (s − μ)/σ.
    #[test]
    fn standardised_features_are_those_of_the_standardised_state() {
        use rand::SeedableRng;
        let (mean, scale) = ([1.0, -4.0, 0.65], [0.3, 2.0, 0.05]);
        let standardized = RandomFourierFeatures::standardized(
            6,
            &mean,
            &scale,
            1.5,
            &mut rand::rngs::SmallRng::seed_from_u64(2),
        );
        let plain =
            RandomFourierFeatures::new(6, 3, 1.5, &mut rand::rngs::SmallRng::seed_from_u64(2));
        let s = [1.2, -3.0, 0.61];
        let z: Vec<f64> = (0..3).map(|j| (s[j] - mean[j]) / scale[j]).collect();
        let (mut a, mut b) = ([0.0; 6], [0.0; 6]);
        standardized.evaluate(&s, &mut a);
        plain.evaluate(&z, &mut b);
        assert!(
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12),
            "{a:?} {b:?}"
        );
    }

    /// A dimension of infinite scale is one the features do not see: moving it by any
    /// finite amount (a spin of 500 rad/s, where the fit saw none) changes no feature,
    /// while the same move in a finite dimension does.
    #[test]
    fn an_infinite_scale_leaves_the_features_blind_to_its_dimension() {
        let (mean, scale) = ([1.0, 0.0], [0.3, f64::INFINITY]);
        let rff = RandomFourierFeatures::standardized(
            8,
            &mean,
            &scale,
            1.5,
            &mut rand::rngs::SmallRng::seed_from_u64(4),
        );
        let features = |s: [f64; 2]| {
            let mut out = [0.0; 8];
            rff.evaluate(&s, &mut out);
            out
        };
        assert_eq!(features([1.1, 0.0]), features([1.1, 500.0]));
        assert!(
            features([1.1, 0.0])
                .iter()
                .zip(features([1.6, 0.0]))
                .any(|(a, b)| (a - b).abs() > 1e-3)
        );
    }

    use rand::SeedableRng;
    use rand::rngs::SmallRng;

    #[test]
    fn first_feature_is_the_bias_and_the_rest_are_cosines() {
        let mut rng = SmallRng::seed_from_u64(3);
        let rff = RandomFourierFeatures::new(50, 2, 0.7, &mut rng);
        let mut phi = vec![0.0; 50];
        rff.evaluate(&[0.3, -1.2], &mut phi);
        assert_eq!(phi[0], 1.0);
        assert!(phi.iter().all(|v| v.abs() <= 1.0));
        // At s = 0 each feature is the cosine of its phase.
        rff.evaluate(&[0.0, 0.0], &mut phi);
        for (value, phase) in phi.iter().zip(rff.phases.iter()).skip(1) {
            assert!((value - phase.cos()).abs() < 1e-15);
        }
    }

    /// φ'(s) = φ(As + b) at any s.
    #[test]
    fn precomposed_features_are_those_of_the_mapped_state() {
        let mut rng = SmallRng::seed_from_u64(5);
        let rff = RandomFourierFeatures::new(20, 3, 0.8, &mut rng);
        let map = DMatrix::from_row_slice(3, 3, &[1.0, 0.0, 0.0, 0.2, 0.9, -0.1, 0.0, 0.3, 1.1]);
        let shift = DVector::from_row_slice(&[0.0, 0.4, -0.25]);
        let mapped = rff.precomposed(&map, &shift);
        let s = DVector::from_row_slice(&[0.7, -1.3, 2.1]);
        let (mut a, mut b) = ([0.0; 20], [0.0; 20]);
        mapped.evaluate(s.as_slice(), &mut a);
        rff.evaluate((&map * &s + &shift).as_slice(), &mut b);
        assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12));
        assert_eq!(a[0], 1.0);
    }

    #[test]
    fn mean_pairwise_distance_of_a_square() {
        let corners = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]
            .map(|c| DVector::from_row_slice(&c))
            .to_vec();
        // Four sides of 1 and two diagonals of √2 over six pairs.
        let expected = (4.0 + 2.0 * 2f64.sqrt()) / 6.0;
        assert!((mean_pairwise_distance(&corners).unwrap() - expected).abs() < 1e-15);
        assert_eq!(mean_pairwise_distance(&corners[..1]), None);
    }
}
