//! Scoring a ball estimator on a simulated throw against its true flight: the error of
//! the crossing predicted a given time ahead, and the worst error of any prediction
//! once enough of the track has been seen (to catch divergence).

use nalgebra::Vector3;
use rand::Rng;

use super::{BallEstimator, BallFilter, CrossingPredictor, Estimate, EstimatorConfig};
use crate::ball::crossing::predict_crossing;
use crate::ball::throw::Interval;
use crate::ball::{Crossing, CrossingPlane, FlightModel, Integration, Throw, ThrowDistribution};
use crate::hitting::Timing;
use crate::tracking::{Observation, TrackerNoise, simulate_track};

/// A simulated throw with what the tracker made of it and where it truly crossed.
#[derive(Clone, Debug)]
pub struct TrackedThrow {
    /// The throw as launched.
    pub throw: Throw,
    /// The tracker's noisy observations of its flight, in time order.
    pub observations: Vec<Observation>,
    /// Where it truly crossed the hitting plane.
    pub crossing: Crossing,
}

/// Draws a throw from `distribution` and tracks it with `noise` until it crosses the plane.
pub fn simulate_tracked_throw(
    model: &FlightModel,
    drag: f64,
    distribution: &ThrowDistribution,
    noise: &TrackerNoise,
    rng: &mut impl Rng,
) -> TrackedThrow {
    let throw = distribution.sample(model, drag, rng);
    let exact = Integration {
        step: 0.001,
        horizon: 10.0,
    };
    let plane = CrossingPlane::hitting(distribution.plane_x);
    let crossing = predict_crossing(model, 0.0, &throw.launch.to_vector(), plane, exact)
        .expect("an aimed throw crosses the plane");
    let (observations, _) = simulate_track(model, &throw, crossing.time, noise, rng);
    TrackedThrow {
        throw,
        observations,
        crossing,
    }
}

/// The moment a commit rule chose on a track, as rallyd chooses it.
#[derive(Clone, Debug)]
pub struct Commit {
    /// The estimate at the moment of the commit.
    pub estimate: Estimate,
    /// The crossing predicted then.
    pub crossing: Crossing,
    /// T: from the observation to the predicted crossing, s.
    pub to_go: f64,
    /// The prediction's σ in the plane, if the rule asked for it.
    pub sigma: Option<f64>,
}

/// The commit `timing` makes on `observations` with `range` the horizons the policy
/// learnt and `drawn` this ball's draw from it: the EKF of `estimator` takes the
/// observations in order and after each the rule may commit. None when it never does,
/// or when the ball was tracked too late for a stroke to start in time.
pub fn first_commit(
    estimator: &EstimatorConfig,
    observations: &[Observation],
    plane_x: f64,
    range: Interval,
    timing: &Timing,
    drawn: f64,
) -> Option<Commit> {
    let mut filter = BallFilter::new(estimator);
    let predictor = CrossingPredictor::new(estimator);
    for observation in observations {
        if filter.observe(observation).is_err() {
            continue;
        }
        let Some(estimate) = filter.estimate() else {
            continue;
        };
        let Some(crossing) = predictor.hitting_mean(&estimate, plane_x) else {
            continue;
        };
        let to_go = crossing.time - observation.t;
        if to_go < range[0] - 0.02 {
            return None;
        }
        let mut sigma = None;
        let plane_sigma = || *sigma.insert(predictor.hitting_sigma(&estimate, plane_x));
        if timing.commit_now(range, drawn, to_go, plane_sigma) {
            return Some(Commit {
                estimate,
                crossing,
                to_go,
                sigma,
            });
        }
    }
    None
}

/// What to score.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scoring {
    /// x of the hitting plane, m.
    pub plane_x: f64,
    /// The crossing is scored as predicted from the last observation at least this long
    /// before the true crossing, s.
    pub horizon: f64,
    /// If set, every prediction made once this much track (s) has been seen is checked,
    /// and the worst error kept. Costs a prediction per observation.
    pub divergence_after: Option<f64>,
}

/// Errors of one throw's predictions: predicted minus true.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrowScore {
    /// [t (s), y (m), z (m)] at the horizon; None if the estimator had no estimate then.
    pub error: Option<Vector3<f64>>,
    /// The predicted standard deviations of [t, y, z] at the horizon.
    pub sigma: Option<Vector3<f64>>,
    /// The largest crossing-point error |Δ(y, z)| over the checked predictions, m.
    pub worst_error: f64,
    /// Checked moments at which the estimator had no estimate at all.
    pub missing_predictions: usize,
}

/// Runs `estimator` causally through `tracked` and scores its predictions.
pub fn score_throw(
    estimator: &mut (impl BallEstimator + ?Sized),
    predictor: &CrossingPredictor,
    tracked: &TrackedThrow,
    scoring: &Scoring,
) -> ThrowScore {
    estimator.reset();
    let truth = &tracked.crossing;
    let scored_at = tracked
        .observations
        .iter()
        .rposition(|o| o.t <= truth.time - scoring.horizon);
    let first = tracked.observations.first().map_or(0.0, |o| o.t);
    let mut score = ThrowScore {
        error: None,
        sigma: None,
        worst_error: 0.0,
        missing_predictions: 0,
    };
    for (i, observation) in tracked.observations.iter().enumerate() {
        // Rejections are the estimator's business; it is scored on what it predicts.
        let _ = estimator.observe(observation);
        let checked = scoring
            .divergence_after
            .is_some_and(|after| observation.t - first >= after);
        if !checked && Some(i) != scored_at {
            continue;
        }
        let Some(estimate) = estimator.estimate() else {
            score.missing_predictions += usize::from(checked);
            continue;
        };
        // None here means the estimate is already on or past the plane: nothing ahead.
        let Some(prediction) = predictor.hitting(&estimate, scoring.plane_x) else {
            continue;
        };
        let c = prediction.crossing;
        let error = Vector3::new(
            c.time - truth.time,
            c.position.y - truth.position.y,
            c.position.z - truth.position.z,
        );
        if checked {
            score.worst_error = score.worst_error.max(error.fixed_rows::<2>(1).norm());
        }
        if Some(i) == scored_at {
            let cov = prediction.covariance;
            score.error = Some(error);
            score.sigma = Some(Vector3::new(cov[(0, 0)], cov[(2, 2)], cov[(3, 3)]).map(f64::sqrt));
        }
    }
    score
}
