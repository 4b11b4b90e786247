//! Calibrating the model's unknowns from a robot's own episodes.
//!
//! Each episode a lab sees is a trial of the world: the ball's state s, the stroke θ the
//! robot played and where the ball landed. The fast task replays θ on s in a world w
//! (the strings' restitution and friction, the racket as mounted, the ball's drag:
//! [`HittingTask::unlike_the_model`]) and says where it lands, L(s, θ; w). The
//! calibration is the maximum a posteriori w,
//!
//!   min_w Σᵢ H(‖L(sᵢ, θᵢ; w) − Lᵢ‖ / σ_L) + Σₖ ((wₖ − 1·or·0) / σₖ)²,
//!
//! H Huber's loss (the square up to a threshold, linear beyond: a mishit among the
//! trials does not drag the unknowns after it), by Levenberg–Marquardt on finite
//! differences (the task is a program, not a formula),
//! the prior pulling each unknown toward the model's value by the spread a lab's
//! departures have (docs/sim.md). What the model cannot play (motors, delays, cameras)
//! lands in the unknowns it can as effective values: the calibration is of the model
//! that predicts the landings best, not of the lab. [`HittingTask::replanned`] then plans
//! the prior's strokes in it. Written by hand: a nine-parameter least-squares problem
//! whose residuals are rollouts; the batch estimator's Levenberg–Marquardt is the same
//! idea on a flight.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use super::{ACTION_DIM, CONTEXT_DIM, HittingTask};
use crate::check::Validate;
use crate::scene::WorldConfig;

/// The unknowns: restitution and friction factors, the racket's tilt (roll, pitch, yaw,
/// °) and offset (m), the drag factor.
pub const UNKNOWNS: usize = 9;

/// One episode as a lab saw it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trial {
    /// The ball's state s when the stroke was chosen.
    pub context: [f64; CONTEXT_DIM],
    /// The stroke played.
    pub theta: [f64; ACTION_DIM],
    /// Where the ball landed, floor x, y, m (the tracker's judgement).
    pub landing: [f64; 2],
}

/// How the calibration is fitted.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationFit {
    /// The landings' scatter about the model's, m (σ_L).
    pub landing_scatter: f64,
    /// Each unknown's prior spread about the model's value (σₖ): the factors', the
    /// tilt's in degrees, the offset's in metres.
    pub prior_spread: [f64; UNKNOWNS],
    /// A landing farther than this many σ_L from its prediction counts by its distance,
    /// not its square (Huber's loss): a mishit, or a ball the tracker lost, then moves
    /// the unknowns no more than a landing this far off would.
    pub outlier_threshold: f64,
    /// Levenberg–Marquardt iterations at most.
    pub iterations: usize,
}

impl Default for CalibrationFit {
    fn default() -> Self {
        Self {
            landing_scatter: 0.1,
            prior_spread: [0.15, 0.5, 2.0, 2.0, 2.0, 0.01, 0.01, 0.01, 0.3],
            outlier_threshold: 3.0,
            iterations: 20,
        }
    }
}

/// Why no calibration came out.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Fewer trials than unknowns whose strokes the model has land.
    #[error("{0} trials whose strokes land in the model: too few to calibrate {UNKNOWNS} unknowns")]
    TooFewTrials(usize),
    /// A trial had a NaN or an infinity.
    #[error("a trial's state, stroke or landing is not finite")]
    NotFinite,
}

/// The calibrated world and how well it explains the trials.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibrated {
    /// The model's unknowns as calibrated.
    pub world: WorldConfig,
    /// The trials' median landing error in the model before and in the calibrated
    /// model after, m.
    pub median_error: [f64; 2],
    /// Trials used (those whose stroke lands in the model).
    pub trials: usize,
}

/// The world of unknowns `x`.
fn world_of(x: &DVector<f64>) -> WorldConfig {
    WorldConfig {
        racket_restitution_factor: x[0],
        racket_friction_factor: x[1],
        racket_tilt_deg: [x[2], x[3], x[4]],
        racket_offset_m: [x[5], x[6], x[7]],
        drag_factor: x[8],
        ..WorldConfig::default()
    }
}

/// The model's own unknowns.
fn nominal() -> DVector<f64> {
    DVector::from_column_slice(&[1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
}

/// Finite-difference steps per unknown.
const STEPS: [f64; UNKNOWNS] = [0.005, 0.02, 0.1, 0.1, 0.1, 0.001, 0.001, 0.001, 0.01];

/// A landing the model does not predict counts this far off, m (it rejects the step).
const NO_LANDING: f64 = 2.0;

/// Calibrates `task`'s unknowns on `trials` (see the module's doc).
pub fn calibrate(
    task: &HittingTask,
    trials: &[Trial],
    fit: &CalibrationFit,
) -> Result<Calibrated, CalibrationError> {
    let finite = trials.iter().all(|t| {
        t.context
            .iter()
            .chain(&t.theta)
            .chain(&t.landing)
            .all(|v| v.is_finite())
    });
    if !finite {
        return Err(CalibrationError::NotFinite);
    }
    let x0 = nominal();
    // Only trials the model's stroke lands for: a miss says little of the unknowns.
    let (usable, errors): (Vec<Trial>, Vec<f64>) = trials
        .iter()
        .zip(landings(task, &x0, trials))
        .filter_map(|(t, p)| {
            let [x, y] = p?;
            Some((*t, (x - t.landing[0]).hypot(y - t.landing[1])))
        })
        .unzip();
    if usable.len() < UNKNOWNS {
        return Err(CalibrationError::TooFewTrials(usable.len()));
    }
    let before = median(errors);
    let x = levenberg_marquardt(task, &usable, fit, x0);
    Ok(Calibrated {
        median_error: [before, median_error(task, &x, &usable)],
        world: world_of(&x),
        trials: usable.len(),
    })
}

/// Where the trials' strokes land in the world of `x` (None: not hit, into the net, or
/// a world outside the documented ranges or refused by the task — so the search never
/// ends in one).
fn landings(task: &HittingTask, x: &DVector<f64>, trials: &[Trial]) -> Vec<Option<[f64; 2]>> {
    let departures = world_of(x);
    let world = match departures.validate() {
        Ok(()) => task.unlike_the_model(&departures).ok(),
        Err(_) => None,
    };
    let Some(world) = world else {
        return vec![None; trials.len()];
    };
    trials
        .par_iter()
        .map(|t| {
            let stroke = world.evaluate(&t.context, &t.theta);
            stroke.outcome.landing.map(|l| [l.x, l.y])
        })
        .collect()
}

/// The whitened residuals at `x`: the landings' errors over σ_L, each trial's pair
/// shortened so that its square is Huber's loss of its length, then the prior's.
fn residuals(
    task: &HittingTask,
    trials: &[Trial],
    fit: &CalibrationFit,
    x: &DVector<f64>,
) -> DVector<f64> {
    let predicted = landings(task, x, trials);
    let prior = nominal();
    let mut r = DVector::zeros(2 * trials.len() + UNKNOWNS);
    for (i, (t, p)) in trials.iter().zip(&predicted).enumerate() {
        let [x, y] = p.unwrap_or([t.landing[0] + NO_LANDING, t.landing[1] + NO_LANDING]);
        let (dx, dy) = (x - t.landing[0], y - t.landing[1]);
        let length = dx.hypot(dy) / fit.landing_scatter;
        // ‖r‖² = Huber(‖r‖): quadratic within the threshold δ, 2δ‖r‖ − δ² beyond.
        let delta = fit.outlier_threshold;
        let shorten = if length > delta {
            (2.0 * delta * length - delta * delta).sqrt() / length
        } else {
            1.0
        };
        r[2 * i] = shorten * dx / fit.landing_scatter;
        r[2 * i + 1] = shorten * dy / fit.landing_scatter;
    }
    for k in 0..UNKNOWNS {
        r[2 * trials.len() + k] = (x[k] - prior[k]) / fit.prior_spread[k];
    }
    r
}

/// The trials' median landing error in the world of `x` (a landing it does not predict
/// counts [`NO_LANDING`]).
fn median_error(task: &HittingTask, x: &DVector<f64>, trials: &[Trial]) -> f64 {
    let predicted = landings(task, x, trials);
    median(
        predicted
            .iter()
            .zip(trials)
            .map(|(p, t)| {
                p.map_or(NO_LANDING, |[x, y]| {
                    (x - t.landing[0]).hypot(y - t.landing[1])
                })
            })
            .collect(),
    )
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Levenberg–Marquardt with Marquardt's diagonal scaling, the Jacobian by forward
/// differences.
fn levenberg_marquardt(
    task: &HittingTask,
    trials: &[Trial],
    fit: &CalibrationFit,
    mut x: DVector<f64>,
) -> DVector<f64> {
    let mut r = residuals(task, trials, fit, &x);
    let mut cost = r.norm_squared();
    let mut lambda = 1e-2;
    for _ in 0..fit.iterations {
        let mut jacobian = DMatrix::zeros(r.len(), UNKNOWNS);
        for (k, step) in STEPS.iter().enumerate() {
            let mut moved = x.clone();
            moved[k] += step;
            let column = (residuals(task, trials, fit, &moved) - &r) / *step;
            jacobian.set_column(k, &column);
        }
        let information = jacobian.transpose() * &jacobian;
        let gradient = jacobian.transpose() * &r;
        let mut improved = false;
        while lambda < 1e8 {
            let damped = &information + DMatrix::from_diagonal(&information.diagonal()) * lambda;
            let Some(step) = damped.cholesky().map(|c| -c.solve(&gradient)) else {
                lambda *= 10.0;
                continue;
            };
            let trial = &x + &step;
            let trial_r = residuals(task, trials, fit, &trial);
            let trial_cost = trial_r.norm_squared();
            if trial_cost < cost {
                let small = step.iter().zip(&STEPS).all(|(d, h)| d.abs() < 0.1 * h);
                (x, r, cost) = (trial, trial_r, trial_cost);
                lambda = (lambda * 0.1).max(1e-9);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy_search::Task;
    use rand::rngs::SmallRng;
    use rand::{RngExt, SeedableRng};

    /// A lab's world as far as the fast task plays one.
    fn lab() -> WorldConfig {
        WorldConfig {
            racket_restitution_factor: 0.9,
            racket_friction_factor: 0.5,
            racket_tilt_deg: [1.0, 2.0, 0.0],
            racket_offset_m: [0.0, 0.005, 0.01],
            drag_factor: 1.27,
            ..WorldConfig::default()
        }
    }

    /// `n` trials in `world`: the model's prior strokes, each a little perturbed (a
    /// robot's strokes are not the plan's exactly), landing as `world` says, ±`noise`.
    fn trials(task: &HittingTask, world: &HittingTask, n: usize, seed: u64) -> Vec<Trial> {
        let mut rng = SmallRng::seed_from_u64(seed);
        let mut out = Vec::new();
        while out.len() < n {
            let mut context = [0.0; CONTEXT_DIM];
            task.sample_context(&mut rng, &mut context);
            let mut theta = [0.0; ACTION_DIM];
            if task.model(&context, &mut theta).is_err() {
                continue;
            }
            theta
                .iter_mut()
                .for_each(|t| *t += 0.02 * rng.random_range(-1.0..1.0));
            if let Some(l) = world.evaluate(&context, &theta).outcome.landing {
                let noise = |rng: &mut SmallRng| 0.03 * rng.random_range(-1.0..1.0);
                out.push(Trial {
                    context,
                    theta,
                    landing: [l.x + noise(&mut rng), l.y + noise(&mut rng)],
                });
            }
        }
        out
    }

    /// The median distance from τ_des of the prior's strokes in `world`.
    fn prior_miss(planner: &HittingTask, world: &HittingTask) -> f64 {
        let mut rng = SmallRng::seed_from_u64(5);
        let mut errors = Vec::new();
        for _ in 0..60 {
            let mut context = [0.0; CONTEXT_DIM];
            planner.sample_context(&mut rng, &mut context);
            let mut theta = [0.0; ACTION_DIM];
            if planner.model(&context, &mut theta).is_err() {
                continue;
            }
            let landing = world.evaluate(&context, &theta).outcome.landing;
            let target = planner.target_of(&context);
            errors.push(landing.map_or(10.0, |l| (l.x - target.x).hypot(l.y - target.y)));
        }
        errors.sort_by(f64::total_cmp);
        errors[errors.len() / 2]
    }

    /// Forty of a lab's landings calibrate a model that predicts fresh ones to within
    /// their scatter, and the prior re-planned in it returns the lab's balls to τ_des:
    /// the truth here is the lab's world itself.
    #[test]
    fn a_labs_landings_calibrate_a_model_whose_strokes_land_on_target() {
        let task = super::super::task::tests::task();
        let world = task.unlike_the_model(&lab()).unwrap();
        let calibrated = calibrate(
            &task,
            &trials(&task, &world, 40, 1),
            &CalibrationFit::default(),
        )
        .unwrap();
        let [before, after] = calibrated.median_error;
        assert!(before > 0.3 && after < 0.05, "{before:.3} → {after:.3} m");
        let model = task.unlike_the_model(&calibrated.world).unwrap();
        let fresh = trials(&task, &world, 40, 2);
        let unseen = median_error(&model, &nominal(), &fresh);
        assert!(unseen < 0.05, "fresh landings predicted {unseen:.3} m off");
        let replanned = task.replanned(&calibrated.world).unwrap();
        let (model_miss, replanned_miss) =
            (prior_miss(&task, &world), prior_miss(&replanned, &world));
        assert!(
            model_miss > 0.3 && replanned_miss < 0.08,
            "the prior misses by {model_miss:.3} m, re-planned by {replanned_miss:.3} m"
        );
    }

    /// A tenth of the landings far off (balls that dropped off the net, mishits) leave
    /// the calibration where the rest put it; by least squares alone they pull it away.
    #[test]
    fn landings_far_off_do_not_pull_the_calibration() {
        let task = super::super::task::tests::task();
        let world = task.unlike_the_model(&lab()).unwrap();
        let mut trials = trials(&task, &world, 40, 1);
        for (i, t) in trials.iter_mut().enumerate().filter(|(i, _)| i % 10 == 3) {
            t.landing = [1.85, 0.3 * i as f64 / 40.0];
        }
        // How far the calibrated restitution and drag lie from the lab's, in units of
        // 0.03 and 0.1.
        let off = |fit: &CalibrationFit| {
            let w = calibrate(&task, &trials, fit).unwrap().world;
            let e = (w.racket_restitution_factor - 0.9).abs() / 0.03;
            let drag = (w.drag_factor - 1.27).abs() / 0.1;
            (e.max(drag), w)
        };
        let (robust, w) = off(&CalibrationFit::default());
        assert!(robust < 1.0, "{w:?}");
        let (squares, w) = off(&CalibrationFit {
            outlier_threshold: f64::INFINITY,
            ..CalibrationFit::default()
        });
        assert!(squares > 1.0, "least squares stayed near the lab: {w:?}");
    }

    /// The nominal world's landings calibrate to the model itself (within the noise),
    /// and bad trials are refused by name.
    #[test]
    fn the_models_own_landings_leave_it_as_it_is() {
        let task = super::super::task::tests::task();
        let nominal_trials = trials(&task, &task, 30, 3);
        let calibrated = calibrate(&task, &nominal_trials, &CalibrationFit::default()).unwrap();
        let w = calibrated.world;
        assert!((w.racket_restitution_factor - 1.0).abs() < 0.03, "{w:?}");
        assert!((w.drag_factor - 1.0).abs() < 0.1, "{w:?}");
        assert!(w.racket_tilt_deg.iter().all(|t| t.abs() < 0.5), "{w:?}");
        let mut bad = nominal_trials[0];
        bad.landing[1] = f64::NAN;
        assert_eq!(
            calibrate(&task, &[bad], &CalibrationFit::default()),
            Err(CalibrationError::NotFinite)
        );
        assert_eq!(
            calibrate(&task, &nominal_trials[..3], &CalibrationFit::default()),
            Err(CalibrationError::TooFewTrials(3))
        );
    }
}
