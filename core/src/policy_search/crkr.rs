//! Cost-regularised kernel regression (Kober, Wilhelm, Oztop & Peters 2012; the thesis
//! ch. 5.5 names it as needing a fraction of PPO's rollouts for meta-parameters).
//!
//! CrKR treats every episode played so far as a noisy observation of the best θ for its
//! context, the noisier the costlier: θᵢ = θ*(sᵢ) + εᵢ, εᵢ ~ N(0, λcᵢ). The policy is the
//! Gaussian-process posterior of θ*, mean k(s)ᵀ(K + λC)⁻¹Θ and variance
//! k(s, s) + λ − k(s)ᵀ(K + λC)⁻¹k(s): it exploits where good episodes are dense and
//! explores where they are not, and, unlike a batch method, it never forgets one.
//!
//! The kernel here is the policy's own random Fourier features, k(s, s') = κ φ(s)ᵀφ(s')
//! (the thesis's RFF kernel, κ scaling the prior to a σ of `prior_sigma`), so the
//! kernel regression is the ridge regression M = (ΦC⁻¹Φᵀ + (λ/κ)I)⁻¹ΦC⁻¹Θᵀ in feature
//! space — the same posterior (Woodbury), a features × features solve however many
//! episodes there are, and a mean Mᵀφ(s) that rallyd plays as any other policy.
//! The cost of an episode is cᵢ = exp(−Rᵢ/τ) (R = −cost, eq. 5.5, for the hitting
//! task): a perfect episode is a sample of θ* with noise λ, one τ worse one of e·λ. The
//! reference is fixed, not the best so far: rescaling every cᵢ when a lucky episode
//! arrives would rescale λ against the prior and throw the evidence away at once.
//!
//! Three departures. Kober's σ²(s) is per context, the policy's σ one per θ component
//! (rallyd samples it), so the refitted σ is the posterior's averaged over the batch's
//! contexts, whose distribution the next batch's share. And it is kept at `min_sigma` or
//! above: on the hitting task the posterior's σ shrank to 0.04 long before the mean had
//! converged, and the mean stopped at 85–88 % hits; kept at 0.3, it reached 96 %. And
//! an exploring θ the task does not admit (a stroke beyond the motors) is drawn again,
//! up to `draws` times: the regression then learns from strokes the arm can play, and
//! its mean is one (on the hitting task, 48 % of the mean's strokes overdrew a motor
//! with plain draws, 5–12 % with 10).

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use super::{Batch, PolicyUpdate, Update, UpdateError, neutral_only};
use crate::policy::GaussianPolicy;
use crate::risk::Objective;

/// CrKR's settings (config/learn.toml's `[crkr]`): cost-regularised kernel regression
/// over every episode so far (Kober et al. 2012).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CostRegularizedKernelRegression {
    /// τ: how much worse a return must be to count e times noisier, in return units.
    pub temperature: f64,
    /// √λ: the noise σ of an episode of return 0, and so about the least exploration σ.
    pub noise_sigma: f64,
    /// √(κ φᵀφ): the prior's σ of θ far from every episode.
    pub prior_sigma: f64,
    /// Exploration never falls below this σ (see the module's note).
    pub min_sigma: f64,
    /// Draws of θ per episode until the task admits it ([`super::Task::admissible`]; see
    /// the module's note).
    pub draws: usize,
}

/// What CrKR has accumulated: every episode's evidence, weighted by 1/cᵢ, and the
/// posterior it gives.
#[derive(Clone, Debug)]
pub struct CrkrState {
    settings: CostRegularizedKernelRegression,
    /// Neutral: CrKR's costs are noise levels, not utilities.
    objective: Objective,
    /// Σᵢ φᵢφᵢᵀ/cᵢ, features × features.
    gram: DMatrix<f64>,
    /// Σᵢ φᵢθᵢᵀ/cᵢ, features × actions.
    cross: DMatrix<f64>,
    /// κ of the kernel κφᵀφ', set from the first batch's mean ‖φ‖².
    kappa: f64,
    /// M₀: the prior's mean, the policy's weights at the first update (zero for a fresh
    /// policy; a policy learnt before, with `rally learn --online --from`, is kept where
    /// no episode says otherwise).
    prior_mean: DMatrix<f64>,
    /// The factor of A = Σᵢ φᵢφᵢᵀ/cᵢ + (λ/κ)I and the posterior mean M = A⁻¹Σᵢ φᵢθᵢᵀ/cᵢ,
    /// after the last update.
    posterior: Option<(Cholesky<f64, Dyn>, DMatrix<f64>)>,
    episodes: u64,
}

impl CostRegularizedKernelRegression {
    /// A learner for `objective` with no episodes yet (the state one run accumulates), or
    /// the refusal of a risk objective.
    pub fn start(self, objective: Objective) -> Result<CrkrState, UpdateError> {
        neutral_only(&objective, "CrKR")?;
        Ok(CrkrState {
            settings: self,
            objective,
            gram: DMatrix::zeros(0, 0),
            cross: DMatrix::zeros(0, 0),
            kappa: 0.0,
            prior_mean: DMatrix::zeros(0, 0),
            posterior: None,
            episodes: 0,
        })
    }
}

impl CrkrState {
    /// Episodes learnt from so far.
    pub fn episodes(&self) -> u64 {
        self.episodes
    }

    /// The posterior at features φ: its mean θ into `mean` (Kober's
    /// m(s) + k(s)ᵀ(K + λC)⁻¹(Θ − m(S)), m the prior's mean), and its variance
    /// σ²(s) = λ + λφᵀA⁻¹φ (k(s, s) + λ − k(s)ᵀ(K + λC)⁻¹k(s)); None before the first
    /// update.
    pub fn predict(&self, phi: &[f64], mean: &mut [f64]) -> Option<f64> {
        let (cholesky, weights) = self.posterior.as_ref()?;
        for (j, m) in mean.iter_mut().enumerate() {
            *m = weights.column(j).iter().zip(phi).map(|(w, p)| w * p).sum();
        }
        let whitened = cholesky
            .l()
            .solve_lower_triangular(&DVector::from_column_slice(phi))?;
        Some(self.lambda() * (1.0 + whitened.norm_squared()))
    }

    fn lambda(&self) -> f64 {
        self.settings.noise_sigma.powi(2)
    }

    /// Adds `batch`'s episodes, played by `policy`, to the evidence.
    fn absorb(&mut self, policy: &GaussianPolicy, batch: &Batch) -> Result<(), UpdateError> {
        let (features, actions) = (batch.features.nrows(), batch.actions.nrows());
        if self.episodes == 0 {
            self.prior_mean = policy.weights().clone();
            self.gram = DMatrix::zeros(features, features);
            self.cross = DMatrix::zeros(features, actions);
            // κ puts the prior σ of θ at prior_sigma for the typical ‖φ‖².
            let norm = batch.features.norm_squared() / batch.len() as f64;
            self.kappa = self.settings.prior_sigma.powi(2) / norm;
        } else if self.gram.nrows() != features || self.cross.ncols() != actions {
            return Err(UpdateError::Numerical(
                "CrKR: the batch's features or θ changed size mid-run",
            ));
        }
        let tau = self.settings.temperature;
        let scaled = DMatrix::from_fn(features, batch.len(), |f, i| {
            batch.features[(f, i)] * (batch.returns[i] / tau).exp()
        });
        if scaled.iter().any(|v| !v.is_finite()) {
            return Err(UpdateError::Numerical(
                "CrKR: a return over τ overflows exp(R/τ): raise the temperature",
            ));
        }
        self.gram
            .gemm(1.0, &scaled, &batch.features.transpose(), 1.0);
        self.cross
            .gemm(1.0, &scaled, &batch.actions.transpose(), 1.0);
        self.episodes += batch.len() as u64;
        Ok(())
    }

    /// Solves for the posterior given the evidence so far: A M = Σᵢ φᵢθᵢᵀ/cᵢ + (λ/κ)M₀,
    /// the ridge pulling towards the prior's mean. Returns M and the posterior's variance
    /// averaged over the contexts of `features` (λ + λ‖L⁻¹φ‖², one triangular solve).
    fn refit(&mut self, features: &DMatrix<f64>) -> Result<(&DMatrix<f64>, f64), UpdateError> {
        let mut a = self.gram.clone();
        let ridge = self.lambda() / self.kappa;
        for f in 0..a.nrows() {
            a[(f, f)] += ridge;
        }
        let cholesky = a.cholesky().ok_or(UpdateError::Numerical(
            "CrKR: the regularised Gram matrix is singular",
        ))?;
        let mean = cholesky.solve(&(&self.cross + &self.prior_mean * ridge));
        if mean.iter().any(|v| !v.is_finite()) {
            return Err(UpdateError::Numerical(
                "CrKR: the posterior mean is not finite",
            ));
        }
        let whitened = cholesky
            .l()
            .solve_lower_triangular(features)
            .ok_or(UpdateError::Numerical("CrKR: triangular solve failed"))?;
        let variance =
            self.lambda() * (1.0 + whitened.norm_squared() / features.ncols().max(1) as f64);
        Ok((&self.posterior.insert((cholesky, mean)).1, variance))
    }
}

impl PolicyUpdate for CrkrState {
    /// Risk-neutral only: CrKR's costs are noise levels, not utilities.
    fn update(
        &mut self,
        policy: &mut GaussianPolicy,
        batch: &Batch,
    ) -> Result<Update, UpdateError> {
        if let Some(r) = batch.returns.iter().find(|r| !r.is_finite()) {
            return Err(UpdateError::NonFiniteReturn(*r));
        }
        if batch.is_empty() {
            return Err(UpdateError::Numerical("CrKR needs at least one episode"));
        }
        self.absorb(policy, batch)?;
        let min_sigma = self.settings.min_sigma;
        // The posterior's σ over the batch's contexts, whose distribution the next
        // batch's share.
        let (mean, variance) = self.refit(&batch.features)?;
        let sigma = variance.sqrt().max(min_sigma);
        let old = policy.clone();
        let omega: Vec<f64> = mean
            .iter()
            .copied()
            .chain(std::iter::repeat_n(sigma.ln(), policy.action_dim()))
            .collect();
        policy.set_parameters(&omega)?;
        Ok(Update::measured(&old, policy, batch))
    }

    fn objective(&self) -> Objective {
        self.objective
    }

    fn draws(&self) -> usize {
        self.settings.draws
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{Features, RandomFourierFeatures};
    use crate::policy_search::{Task, Trainer};
    use rand::rngs::SmallRng;
    use rand::{RngExt, SeedableRng};

    const SETTINGS: CostRegularizedKernelRegression = CostRegularizedKernelRegression {
        temperature: 2.0,
        noise_sigma: 0.1,
        prior_sigma: 0.8,
        min_sigma: 0.01,
        draws: 1,
    };

    fn policy(features: usize, seed: u64) -> GaussianPolicy {
        let mut rng = SmallRng::seed_from_u64(seed);
        let rff = RandomFourierFeatures::new(features, 2, 0.7, &mut rng);
        GaussianPolicy::contextual(
            Features::RandomFourier(rff),
            &DVector::zeros(2),
            &DVector::from_element(2, 0.5),
        )
    }

    fn random_batch(policy: &GaussianPolicy, n: usize, rng: &mut SmallRng) -> Batch {
        let contexts = DMatrix::from_fn(2, n, |_, _| rng.random_range(-1.0..1.0));
        let actions = DMatrix::from_fn(2, n, |_, _| rng.random_range(-1.0..1.0));
        let returns: Vec<f64> = (0..n).map(|_| rng.random_range(-6.0..0.0)).collect();
        let episodes: Vec<(Vec<f64>, Vec<f64>, f64)> = (0..n)
            .map(|i| {
                let column = |m: &DMatrix<f64>| m.column(i).iter().copied().collect();
                (column(&contexts), column(&actions), returns[i])
            })
            .collect();
        Batch::from_episodes(
            policy,
            episodes
                .iter()
                .map(|(s, theta, r)| (s.as_slice(), theta.as_slice(), *r)),
        )
    }

    /// The feature-space posterior equals the kernel regression of the paper, mean
    /// m(s) + k(s)ᵀ(K + λC)⁻¹(Θ − m(S)) and variance k(s, s) + λ − k(s)ᵀ(K + λC)⁻¹k(s)
    /// with k(s, s') = κφ(s)ᵀφ(s'), C = diag(exp(−Rᵢ/τ)) and the prior's mean m the
    /// starting policy's, over two batches' episodes.
    #[test]
    fn the_posterior_is_kobers_kernel_regression() {
        let mut policy = policy(9, 3);
        let start: Vec<f64> = (0..policy.parameter_count())
            .map(|i| {
                if i < 18 {
                    0.3 * (i as f64 * 1.7).sin()
                } else {
                    0.5f64.ln()
                }
            })
            .collect();
        policy.set_parameters(&start).unwrap();
        let prior = policy.clone();
        let mut rng = SmallRng::seed_from_u64(4);
        let (first, second) = (
            random_batch(&policy, 7, &mut rng),
            random_batch(&policy, 5, &mut rng),
        );
        let mut crkr = SETTINGS.start(Objective::Neutral).unwrap();
        crkr.update(&mut policy, &first).unwrap();
        crkr.update(&mut policy, &second).unwrap();
        assert_eq!(crkr.episodes(), 12);

        let kappa = SETTINGS.prior_sigma.powi(2) / (first.features.norm_squared() / 7.0);
        let lambda = SETTINGS.noise_sigma.powi(2);
        let phi = DMatrix::from_fn(9, 12, |f, i| {
            if i < 7 {
                first.features[(f, i)]
            } else {
                second.features[(f, i - 7)]
            }
        });
        let theta = DMatrix::from_fn(12, 2, |i, j| {
            if i < 7 {
                first.actions[(j, i)]
            } else {
                second.actions[(j, i - 7)]
            }
        });
        let returns: Vec<f64> = first
            .returns
            .iter()
            .chain(&second.returns)
            .copied()
            .collect();
        let mut regularised = phi.tr_mul(&phi) * kappa;
        for (i, r) in returns.iter().enumerate() {
            regularised[(i, i)] += lambda * (-r / SETTINGS.temperature).exp();
        }
        let inverse = regularised.try_inverse().unwrap();
        let mut phi_new = vec![0.0; 9];
        policy.features().evaluate(&[0.3, -0.55], &mut phi_new);
        let phi_new = DVector::from_vec(phi_new);
        let k = phi.tr_mul(&phi_new) * kappa;
        let prior_at = |phi: &[f64]| {
            let mut m = [0.0; 2];
            prior.mean(phi, &mut m);
            DVector::from_row_slice(&m)
        };
        let mut residuals = theta.clone();
        for i in 0..12 {
            let m = prior_at(phi.column(i).as_slice());
            for j in 0..2 {
                residuals[(i, j)] -= m[j];
            }
        }
        let expected_mean = prior_at(phi_new.as_slice()) + residuals.tr_mul(&(&inverse * &k));
        let expected_variance =
            kappa * phi_new.norm_squared() + lambda - (k.transpose() * &inverse * &k)[0];

        let mut mean = [0.0; 2];
        let variance = crkr.predict(phi_new.as_slice(), &mut mean).unwrap();
        for j in 0..2 {
            assert!(
                (mean[j] - expected_mean[j]).abs() < 1e-9,
                "{mean:?} vs {expected_mean}"
            );
        }
        assert!((variance - expected_variance).abs() < 1e-9 * expected_variance);
        // The policy plays the posterior mean.
        let mut played = [0.0; 2];
        policy.mean(phi_new.as_slice(), &mut played);
        assert!((played[0] - mean[0]).abs() < 1e-12 && (played[1] - mean[1]).abs() < 1e-12);
    }

    /// θ*(s) = As + b, R = −10‖θ − θ*(s)‖²: CrKR's mean converges to the optimum.
    struct Linear;

    impl Linear {
        fn optimum(s: &[f64]) -> [f64; 2] {
            [0.8 * s[0] - 0.3 * s[1] + 0.2, 0.5 * s[1] - 0.4]
        }
    }

    impl Task for Linear {
        fn context_dim(&self) -> usize {
            2
        }

        fn sample_context(&self, rng: &mut SmallRng, out: &mut [f64]) {
            out.iter_mut()
                .for_each(|s| *s = rng.random_range(-1.0..1.0));
        }

        fn rollout(&self, context: &[f64], theta: &[f64], _rng: &mut SmallRng) -> f64 {
            let best = Self::optimum(context);
            -10.0 * ((theta[0] - best[0]).powi(2) + (theta[1] - best[1]).powi(2))
        }
    }

    #[test]
    fn it_learns_a_linear_optimum() {
        let settings = CostRegularizedKernelRegression {
            temperature: 0.1,
            noise_sigma: 0.05,
            prior_sigma: 1.0,
            min_sigma: 0.05,
            draws: 1,
        };
        let mut trainer = Trainer::new(
            &Linear,
            policy(60, 8),
            Box::new(settings.start(Objective::Neutral).unwrap()),
            50,
            9,
        );
        for _ in 0..40 {
            trainer.step().unwrap();
        }
        let mut rng = SmallRng::seed_from_u64(10);
        let (mut phi, mut theta) = (vec![0.0; 60], [0.0; 2]);
        let mut worst: f64 = 0.0;
        for _ in 0..50 {
            let s = [rng.random_range(-0.9..0.9), rng.random_range(-0.9..0.9)];
            trainer.policy.features().evaluate(&s, &mut phi);
            trainer.policy.mean(&phi, &mut theta);
            let best = Linear::optimum(&s);
            worst = worst.max((theta[0] - best[0]).abs().max((theta[1] - best[1]).abs()));
        }
        assert!(worst < 0.06, "the mean is {worst} from θ*");
        // A risk objective is refused by name, by the rule and before any episode.
        let averse = Objective::Exponential { gamma: 1.0 };
        let error = settings.start(averse).unwrap_err();
        assert_eq!(error, UpdateError::RiskNeutralOnly("CrKR"));
        assert!(error.to_string().contains("risk-neutral"));
        let algorithm = crate::policy_search::Algorithm::Crkr(settings);
        assert_eq!(algorithm.build(averse).err(), Some(error));
    }
}
