//! Scoring a ball estimator on a simulated throw against its true flight: the error of
//! the crossing predicted a given time ahead, and the worst error of any prediction
//! once enough of the track has been seen (to catch divergence).

use nalgebra::Vector3;
use rand::Rng;

use super::{BallEstimator, CrossingPredictor};
use crate::ball::crossing::predict_crossing;
use crate::ball::{Crossing, CrossingPlane, FlightModel, Integration, Throw, ThrowDistribution};
use crate::tracking::{Observation, TrackerNoise, simulate_track};

/// A simulated throw with what the tracker made of it and where it truly crossed.
#[derive(Clone, Debug)]
pub struct TrackedThrow {
    pub throw: Throw,
    pub observations: Vec<Observation>,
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
