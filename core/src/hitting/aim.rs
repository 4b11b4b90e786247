//! Aiming where this world puts the ball: the error-vector correction of τ_des.
//!
//! A hitting policy maps the state s = [ball at the plane; T; τ_des] to the stroke the
//! model says lands at τ_des. In a world unlike the model the ball lands elsewhere, and
//! the landings a robot sees say where: over a lab's episodes, the landing L against
//! the aim τ_aim the policy was given and the incoming ball b is close to linear,
//!
//!   L ≈ J·τ_aim + K·b + c,   the model's belief being J = I, K = 0, c = 0,
//!
//! fitted here by ridge regression of the error vector L − τ_aim (so every coefficient
//! is shrunk toward the model's belief: a few episodes move it little), under Huber's
//! loss (a mishit counts as a landing a little off). A Newton step through it asks the
//! policy for the aim that lands on τ_des:
//!
//!   τ_aim = J⁻¹(τ_des − K·b − c),
//!
//! an affine map of the state, which [`Aim::policy`] bakes exactly into the policy's
//! features — rallyd plays it as any other policy. Refitting on all episodes so far,
//! those played with earlier aims included, is iterative learning control with a learnt
//! Jacobian: the residual of one aim is the next fit's data. Written here by hand: it is
//! a 9-regressor ridge fit and a 2 × 2 inverse, no crate's concern.

use nalgebra::{DMatrix, DVector, Matrix2, SMatrix, Vector2};

use super::{CONTEXT_DIM, TARGET_INDICES};
use crate::policy::GaussianPolicy;

/// The state's entries that describe the incoming ball (position, velocity, T): all but
/// τ_des.
const BALL: usize = TARGET_INDICES.start;

/// The aim a policy is given for a state: τ_aim = A·s + a (τ_des itself at first).
#[derive(Clone, Debug, PartialEq)]
pub struct Aim {
    map: SMatrix<f64, 2, CONTEXT_DIM>,
    shift: Vector2<f64>,
}

/// One return a lab saw: the state rallyd reported (τ_des in it), the aim the policy
/// was given for it, and where the ball landed (the tracker's judgement), floor x, y.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landing {
    /// The ball's state s when the policy committed (its τ_des included).
    pub context: [f64; CONTEXT_DIM],
    /// The aim given for it, floor x, y, m.
    pub aim: [f64; 2],
    /// Where it landed, floor x, y, m.
    pub landing: [f64; 2],
}

/// How the landing model is fitted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AimFit {
    /// Ridge on the standardised coefficients: a slope is believed once this many
    /// episodes' worth of evidence says so.
    pub ridge: f64,
    /// Weight of an episode per episode since (1: all alike): a world that drifts (warm
    /// motors) is followed.
    pub forgetting: f64,
    /// The farthest an aim may lie from its τ_des, m: beyond it the correction is
    /// scaled back toward τ_des (the policy was fitted over a bounded region).
    pub max_shift: f64,
    /// J's singular values must lie within [1/this, this]: outside, the landings do not
    /// follow the aim and no Newton step is taken.
    pub max_gain: f64,
    /// A landing farther than this from the fitted model's, m, is weighted down to count
    /// as one this far off (Huber's loss, by reweighted refits): a mishit does not turn
    /// the aim.
    pub outlier_threshold: f64,
}

impl Default for AimFit {
    fn default() -> Self {
        Self {
            ridge: 4.0,
            forgetting: 0.995,
            max_shift: 1.5,
            max_gain: 3.0,
            outlier_threshold: 0.3,
        }
    }
}

/// Why no correction of the aim was fitted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AimError {
    /// There were no landings.
    #[error("no landing to learn from")]
    NoLanding,
    /// A landing, an aim or a state had a NaN or an infinity.
    #[error("a landing, aim or state is not finite")]
    NotFinite,
    #[error(
        "the landings do not follow the aim (its gain's singular values {0:.2} and {1:.2}): \
         no correction"
    )]
    /// The landings do not move with the aim: the fitted gain's two singular values.
    NoGain(f64, f64),
}

impl Aim {
    /// τ_aim = τ_des: the policy as it was learnt.
    pub fn as_asked() -> Self {
        let mut map = SMatrix::<f64, 2, CONTEXT_DIM>::zeros();
        map[(0, TARGET_INDICES.start)] = 1.0;
        map[(1, TARGET_INDICES.start + 1)] = 1.0;
        Self {
            map,
            shift: Vector2::zeros(),
        }
    }

    /// The aim for `context`.
    pub fn of(&self, context: &[f64; CONTEXT_DIM]) -> [f64; 2] {
        let s = SMatrix::<f64, CONTEXT_DIM, 1>::from_column_slice(context);
        (self.map * s + self.shift).into()
    }

    /// How far the aim lies from τ_des for `context`, m.
    pub fn shift_at(&self, context: &[f64; CONTEXT_DIM]) -> f64 {
        let [x, y] = self.of(context);
        (x - context[TARGET_INDICES.start]).hypot(y - context[TARGET_INDICES.start + 1])
    }

    /// `base` played with this aim: its mean at s is `base`'s at s with τ_des replaced by
    /// the aim — exactly, and at no cost per evaluation.
    pub fn policy(&self, base: &GaussianPolicy) -> GaussianPolicy {
        let mut map = DMatrix::<f64>::identity(CONTEXT_DIM, CONTEXT_DIM);
        let mut shift = DVector::<f64>::zeros(CONTEXT_DIM);
        for (row, target) in TARGET_INDICES.enumerate() {
            for j in 0..CONTEXT_DIM {
                map[(target, j)] = self.map[(row, j)];
            }
            shift[target] = self.shift[row];
        }
        base.on_mapped_state(&map, &shift)
    }

    /// (1 − α)·τ_des + α·this aim: the correction scaled by α.
    pub fn scaled(&self, alpha: f64) -> Self {
        let asked = Self::as_asked();
        Self {
            map: asked.map * (1.0 - alpha) + self.map * alpha,
            shift: self.shift * alpha,
        }
    }

    /// The Newton step through the landing model fitted on `landings` (oldest first):
    /// the aim that lands on τ_des as far as they tell, at most `fit.max_shift` from it
    /// at every state they saw.
    pub fn fitted(landings: &[Landing], fit: &AimFit) -> Result<Self, AimError> {
        // Huber's loss by iteratively reweighted least squares: a few refits settle it.
        let mut robust = vec![1.0; landings.len()];
        let mut model = LandingModel::fit(landings, fit, &robust)?;
        for _ in 0..REWEIGHTS {
            for (w, l) in robust.iter_mut().zip(landings) {
                let off = (Vector2::from(l.landing) - model.landing(l)).norm();
                *w = (fit.outlier_threshold / off).min(1.0);
            }
            model = LandingModel::fit(landings, fit, &robust)?;
        }
        let (sigma_max, sigma_min) = model.gain_singular_values();
        if sigma_min < 1.0 / fit.max_gain || sigma_max > fit.max_gain {
            return Err(AimError::NoGain(sigma_max, sigma_min));
        }
        let inverse = model
            .gain
            .try_inverse()
            .ok_or(AimError::NoGain(sigma_max, 0.0))?;
        let mut map = SMatrix::<f64, 2, CONTEXT_DIM>::zeros();
        map.fixed_columns_mut::<BALL>(0)
            .copy_from(&(-inverse * model.ball));
        map.fixed_columns_mut::<2>(TARGET_INDICES.start)
            .copy_from(&inverse);
        let aim = Self {
            map,
            shift: -inverse * model.offset,
        };
        let farthest = landings
            .iter()
            .map(|l| aim.shift_at(&l.context))
            .fold(0.0, f64::max);
        Ok(if farthest > fit.max_shift {
            aim.scaled(fit.max_shift / farthest)
        } else {
            aim
        })
    }
}

/// Huber's reweighted refits of the landing model.
const REWEIGHTS: usize = 3;

/// L ≈ J·τ_aim + K·b + c.
struct LandingModel {
    gain: Matrix2<f64>,
    ball: SMatrix<f64, 2, BALL>,
    offset: Vector2<f64>,
}

impl LandingModel {
    /// Ridge regression of the error vector e = L − τ_aim on the standardised regressors
    /// x = [b; τ_aim] (weighted by recency times `robust`, intercept free), mapped back to
    /// J = I + ∂e/∂τ_aim, K = ∂e/∂b, c. A regressor that does not vary over the landings
    /// is left out (its coefficient the model's).
    fn fit(landings: &[Landing], fit: &AimFit, robust: &[f64]) -> Result<Self, AimError> {
        const X: usize = BALL + 2;
        if landings.is_empty() {
            return Err(AimError::NoLanding);
        }
        let finite = landings.iter().all(|l| {
            l.context
                .iter()
                .chain(&l.aim)
                .chain(&l.landing)
                .all(|v| v.is_finite())
        });
        if !finite {
            return Err(AimError::NotFinite);
        }
        let regressors = |l: &Landing| -> [f64; X] {
            std::array::from_fn(|j| {
                if j < BALL {
                    l.context[j]
                } else {
                    l.aim[j - BALL]
                }
            })
        };
        let n = landings.len();
        let weights: Vec<f64> = (0..n)
            .map(|i| fit.forgetting.powi((n - 1 - i) as i32) * robust[i])
            .collect();
        let total: f64 = weights.iter().sum();
        let mut mean_x = [0.0; X];
        let mut mean_e = Vector2::zeros();
        for (l, w) in landings.iter().zip(&weights) {
            let x = regressors(l);
            (0..X).for_each(|j| mean_x[j] += w * x[j] / total);
            mean_e += w / total * error(l);
        }
        let mut scale = [0.0; X];
        for (l, w) in landings.iter().zip(&weights) {
            let x = regressors(l);
            (0..X).for_each(|j| scale[j] += w * (x[j] - mean_x[j]).powi(2) / total);
        }
        // A regressor varying less than this (1 mm, 1 mm/s, 1 ms) carries no slope.
        let varies: [bool; X] = std::array::from_fn(|j| scale[j].sqrt() > 1e-3);
        let scale = scale.map(|v| v.sqrt().max(1e-3));
        // Normal equations of the centred, standardised problem: (ZᵀWZ + λI)β = ZᵀWE.
        let mut normal = DMatrix::<f64>::identity(X, X) * fit.ridge;
        let mut right = DMatrix::<f64>::zeros(X, 2);
        for (l, w) in landings.iter().zip(&weights) {
            let x = regressors(l);
            let z: [f64; X] = std::array::from_fn(|j| {
                if varies[j] {
                    (x[j] - mean_x[j]) / scale[j]
                } else {
                    0.0
                }
            });
            let e = error(l) - mean_e;
            for a in 0..X {
                for b in 0..X {
                    normal[(a, b)] += w * z[a] * z[b];
                }
                right[(a, 0)] += w * z[a] * e.x;
                right[(a, 1)] += w * z[a] * e.y;
            }
        }
        // Positive definite (λ > 0 on the diagonal): Cholesky always succeeds.
        let beta = normal
            .cholesky()
            .map(|c| c.solve(&right))
            .ok_or(AimError::NotFinite)?;
        // Back to the state's units: ∂e/∂xⱼ = βⱼ/σⱼ, c = ē − Σⱼ ∂e/∂xⱼ·x̄ⱼ.
        let slope = SMatrix::<f64, 2, X>::from_fn(|row, j| beta[(j, row)] / scale[j]);
        let offset = mean_e - slope * SMatrix::<f64, X, 1>::from_column_slice(&mean_x);
        Ok(Self {
            gain: Matrix2::identity() + slope.fixed_columns::<2>(BALL),
            ball: slope.fixed_columns::<BALL>(0).into_owned(),
            offset,
        })
    }

    /// Where the model says `l`'s ball lands.
    fn landing(&self, l: &Landing) -> Vector2<f64> {
        let ball = SMatrix::<f64, BALL, 1>::from_column_slice(&l.context[..BALL]);
        self.gain * Vector2::from(l.aim) + self.ball * ball + self.offset
    }

    /// J's largest and smallest singular values.
    fn gain_singular_values(&self) -> (f64, f64) {
        let values = self.gain.singular_values();
        (values.max(), values.min())
    }
}

/// The error vector of a landing: where it landed less where it was aimed.
fn error(l: &Landing) -> Vector2<f64> {
    Vector2::new(l.landing[0] - l.aim[0], l.landing[1] - l.aim[1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{Features, RandomFourierFeatures};
    use rand::rngs::SmallRng;
    use rand::{RngExt, SeedableRng};

    /// A fit without shrinkage, forgetting or a bound on the shift: exact in an affine
    /// world.
    fn exact() -> AimFit {
        AimFit {
            max_shift: 5.0,
            forgetting: 1.0,
            ridge: 1e-9,
            ..AimFit::default()
        }
    }

    /// A world whose landing is an affine function of the aim and the ball.
    fn world(aim: [f64; 2], context: &[f64; CONTEXT_DIM]) -> [f64; 2] {
        let (j, k_vy, c) = (
            Matrix2::new(0.8, 0.05, -0.02, 0.85),
            0.1,
            Vector2::new(0.3, -0.2),
        );
        let l = j * Vector2::from(aim) + Vector2::new(0.0, k_vy * context[4]) + c;
        l.into()
    }

    fn context(rng: &mut SmallRng) -> [f64; CONTEXT_DIM] {
        [
            0.6,
            rng.random_range(-0.5..0.5),
            rng.random_range(0.9..1.3),
            -4.0 + rng.random_range(-0.3..0.3),
            rng.random_range(-0.5..0.5),
            -4.5 + rng.random_range(-0.5..0.5),
            0.4,
            5.35 + rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            0.0,
            0.0,
            0.0,
        ]
    }

    /// In an affine world one round of landings identifies it (10 landings, 8 unknowns
    /// per axis), and the next aims land on τ_des exactly: the Newton step through the
    /// learnt Jacobian is the exact inverse. The ridge's shrinkage toward the model is
    /// what keeps it from being exact with the default setting, and it fades with n.
    #[test]
    fn in_an_affine_world_the_corrected_aim_lands_on_target() {
        let mut rng = SmallRng::seed_from_u64(11);
        let exact = exact();
        let shrunk = AimFit {
            max_shift: 5.0,
            ..AimFit::default()
        };
        let rounds = |fit: &AimFit, rng: &mut SmallRng| -> Vec<f64> {
            let (mut aim, mut landings) = (Aim::as_asked(), Vec::new());
            let mut errors = Vec::new();
            for _round in 0..6 {
                let mut round = Vec::new();
                for _ in 0..10 {
                    let s = context(rng);
                    let played = aim.of(&s);
                    let landing = world(played, &s);
                    round.push((landing[0] - s[7]).hypot(landing[1] - s[8]));
                    landings.push(Landing {
                        context: s,
                        aim: played,
                        landing,
                    });
                }
                errors.push(round.iter().sum::<f64>() / round.len() as f64);
                aim = Aim::fitted(&landings, fit).unwrap();
            }
            errors
        };
        let errors = rounds(&exact, &mut rng);
        assert!(errors[0] > 0.3, "the uncorrected aim is off: {errors:?}");
        assert!(
            errors[1] < 1e-6,
            "the second round lands on target: {errors:?}"
        );
        let errors = rounds(&shrunk, &mut rng);
        assert!(
            errors[5] < 0.05 && errors.windows(2).all(|w| w[1] < w[0] + 0.01),
            "shrunk, it closes in round by round: {errors:?}"
        );
    }

    /// A tenth of the landings far off (balls that dropped off the net, mishits) barely
    /// turn the aim; fitted by least squares alone, they would.
    #[test]
    fn landings_far_off_barely_turn_the_aim() {
        let mut rng = SmallRng::seed_from_u64(12);
        let landings: Vec<Landing> = (0..60)
            .map(|i| {
                let s = context(&mut rng);
                let aim = [s[7], s[8]];
                let landing = if i % 10 == 3 {
                    [1.85, s[8]]
                } else {
                    world(aim, &s)
                };
                Landing {
                    context: s,
                    aim,
                    landing,
                }
            })
            .collect();
        let miss = |fit: &AimFit| {
            let aim = Aim::fitted(&landings, fit).unwrap();
            let mut rng = SmallRng::seed_from_u64(13);
            (0..100)
                .map(|_| {
                    let s = context(&mut rng);
                    let l = world(aim.of(&s), &s);
                    (l[0] - s[7]).hypot(l[1] - s[8])
                })
                .sum::<f64>()
                / 100.0
        };
        let exact = exact();
        let (robust, squares) = (
            miss(&exact),
            miss(&AimFit {
                outlier_threshold: f64::INFINITY,
                ..exact
            }),
        );
        assert!(
            robust < 0.1 && squares > 0.3,
            "{robust:.3} m off with Huber's loss, {squares:.3} m with least squares"
        );
    }

    /// The aim stays within max_shift of τ_des at the states seen.
    #[test]
    fn a_far_correction_is_scaled_back() {
        let mut rng = SmallRng::seed_from_u64(3);
        let landings: Vec<Landing> = (0..30)
            .map(|_| {
                let s = context(&mut rng);
                let aim = [s[7], s[8]];
                Landing {
                    context: s,
                    aim,
                    landing: [aim[0] - 2.0, aim[1]],
                }
            })
            .collect();
        let fit = AimFit {
            max_shift: 0.5,
            ..AimFit::default()
        };
        let aim = Aim::fitted(&landings, &fit).unwrap();
        let farthest = landings
            .iter()
            .map(|l| aim.shift_at(&l.context))
            .fold(0.0, f64::max);
        assert!((farthest - 0.5).abs() < 1e-9, "{farthest}");
    }

    /// Landings that do not move with the aim have no gain to invert.
    #[test]
    fn landings_blind_to_the_aim_give_no_correction() {
        let mut rng = SmallRng::seed_from_u64(4);
        let landings: Vec<Landing> = (0..200)
            .map(|_| {
                let s = context(&mut rng);
                Landing {
                    context: s,
                    aim: [s[7], s[8]],
                    landing: [5.0, 0.0],
                }
            })
            .collect();
        let fit = AimFit {
            ridge: 0.01,
            ..AimFit::default()
        };
        assert!(matches!(
            Aim::fitted(&landings, &fit),
            Err(AimError::NoGain(..))
        ));
        let mut bad = landings[0];
        bad.landing[0] = f64::NAN;
        assert_eq!(Aim::fitted(&[bad], &fit), Err(AimError::NotFinite));
        assert_eq!(Aim::fitted(&[], &fit), Err(AimError::NoLanding));
    }

    /// The policy with an aim is the base policy at the state with τ_des replaced by
    /// the aim.
    #[test]
    fn the_aimed_policy_is_the_base_policy_at_the_aim() {
        let mut rng = SmallRng::seed_from_u64(8);
        let features =
            Features::RandomFourier(RandomFourierFeatures::new(40, CONTEXT_DIM, 2.0, &mut rng));
        let mut base = GaussianPolicy::contextual(
            features,
            &DVector::from_element(3, 0.1),
            &DVector::from_element(3, 0.2),
        );
        let omega: Vec<f64> = (0..base.parameter_count())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        base.set_parameters(&omega).unwrap();
        let mut aim = Aim::as_asked();
        aim.map[(0, 4)] = 0.3;
        aim.map[(1, 8)] = 1.2;
        aim.shift = Vector2::new(0.7, -0.1);
        let aimed = aim.policy(&base);
        let s = context(&mut rng);
        let mut replaced = s;
        replaced[7..9].copy_from_slice(&aim.of(&s));
        let (a, b) = (aimed.mean_of(&s), base.mean_of(&replaced));
        assert!(
            a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-12),
            "{a:?} {b:?}"
        );
        assert_eq!(Aim::as_asked().of(&s), [s[7], s[8]]);
    }
}
