//! The thesis's ball filter (ch. 5.4): an EKF on x = [p, v, k] with the drag flight as
//! process model and positions as measurements — or, as the spin filter, on
//! x = [p, v, k, ω] with the spinning flight — made robust:
//!
//! - asynchronous observations: the filter predicts to each one's capture time, then
//!   updates; out-of-order and non-finite ones are rejected with the reason;
//! - outliers are gated by their Mahalanobis distance and counted; after several in a
//!   row the filter has lost the ball and restarts from exactly those observations;
//! - the start is a least-squares fit over the first observations with the drag prior,
//!   and P0 is that fit's covariance, instead of the two-point difference whose poor
//!   velocity the thesis could not recover from (Fig. A.6); the two-point start is kept
//!   for the thesis preset.
//!
//! Nothing here allocates: the filter can run inside the 500 Hz tick.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::EstimatorConfig;
use super::batch::{FitProblem, Sample, could_be_one_ball, fit_state};
use super::config::{DragPrior, StartMethod};
use super::ekf::{Ekf, MeasurementModel, ProcessModel};
use super::estimate::{Accepted, BallEstimator, Counters, Estimate, Rejection, check_order};
use super::state::StateSpace;
use super::window::{START_CAPACITY, Window};
use crate::ball::flight::DRAG;
use crate::ball::{FlightModel, SpinFlight};
use crate::tracking::Observation;

/// The flight of state space `S` as the EKF's process model (eq. 5.12), integrated with
/// RK4.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallProcess<S, const N: usize> {
    /// The flight it integrates.
    pub space: S,
    /// Continuous-time noise density Q_c; Q = Q_c·dt.
    pub noise_density: SMatrix<f64, N, N>,
    /// Largest RK4 step of a time update, s.
    pub max_step: f64,
}

impl<S: StateSpace<N>, const N: usize> BallProcess<S, N> {
    /// The process `config` states.
    pub fn new(config: &EstimatorConfig) -> Self {
        Self {
            space: S::new(config),
            noise_density: S::process_noise_density(config),
            max_step: config.prediction.step,
        }
    }
}

impl<S: StateSpace<N>, const N: usize> ProcessModel<N> for BallProcess<S, N> {
    fn propagate(&self, x: &SVector<f64, N>, dt: f64) -> (SVector<f64, N>, SMatrix<f64, N, N>) {
        self.space.propagate_with_transition(x, dt, self.max_step)
    }

    fn noise(&self, dt: f64) -> SMatrix<f64, N, N> {
        self.noise_density * dt.abs()
    }
}

/// The tracker sees the ball's position (eq. 5.13).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PositionMeasurement {
    /// R's diagonal: σ² per axis, m².
    pub variance: Vector3<f64>,
}

impl<const N: usize> MeasurementModel<N, 3> for PositionMeasurement {
    fn predict(&self, x: &SVector<f64, N>) -> Vector3<f64> {
        x.fixed_rows::<3>(0).into()
    }

    fn jacobian(&self, _: &SVector<f64, N>) -> SMatrix<f64, 3, N> {
        let mut c = SMatrix::<f64, 3, N>::zeros();
        c.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        c
    }

    fn noise(&self) -> Matrix3<f64> {
        Matrix3::from_diagonal(&self.variance)
    }
}

/// The thesis's filter: 7 states, no spin.
pub type BallFilter = Filter<FlightModel, 7>;
/// The EKF with the spin in its state: 10 states, the spin estimated from the Magnus
/// bend of the path. [`SpinFilter`](super::SpinFilter) runs it beside the 7-state filter.
pub type SpinStateFilter = Filter<SpinFlight, 10>;

/// The EKF ball filter.
///
/// Observations in, the ball's state and drag out; a [`CrossingPredictor`](super::CrossingPredictor) turns the
/// estimate into where and when the ball crosses the hitting plane, with covariance.
/// A third of a second of a noiseless throw predicts its crossing to the millimetre:
///
/// ```
/// use nalgebra::Vector3;
/// use rally_core::ball::BallState;
/// use rally_core::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
/// use rally_core::tracking::Observation;
///
/// let config = EstimatorConfig::rally();
/// let model = config.flight_model();
/// // Thrown from 4 m towards the hitting plane x = 0, with a table-tennis ball's drag.
/// let start = Vector3::new(4.0, 0.2, 1.0);
/// let launch = BallState::new(start, Vector3::new(-6.0, 0.0, 3.0), 0.11).to_vector();
/// let at = |t: f64| model.propagate(&launch, t, 1e-3);
///
/// let mut filter = BallFilter::new(&config);
/// for frame in 0..40 {
///     let t = frame as f64 / 120.0;
///     let x = at(t);
///     let seen = Observation::new(t, Vector3::new(x[0], x[1], x[2]));
///     filter.observe(&seen).expect("a clean observation is accepted");
/// }
/// let estimate = filter.estimate().expect("an estimate after 40 frames");
/// let predicted = CrossingPredictor::new(&config)
///     .hitting(&estimate, 0.0)
///     .expect("the ball crosses the plane");
///
/// // The truth: where the ball itself reaches x = 0 (bisection on its flight).
/// let (mut early, mut late) = (0.0, 2.0);
/// for _ in 0..60 {
///     let mid = 0.5 * (early + late);
///     if at(mid)[0] > 0.0 { early = mid } else { late = mid }
/// }
/// let truth = at(early);
/// let miss = (predicted.crossing.position - Vector3::new(truth[0], truth[1], truth[2])).norm();
/// assert!(miss < 1e-3, "predicted {:.4} m from the true crossing", miss);
/// assert!((predicted.crossing.time - early).abs() < 1e-3);
/// ```
#[derive(Clone, Debug)]
pub struct Filter<S, const N: usize> {
    config: EstimatorConfig,
    process: BallProcess<S, N>,
    measurement: PositionMeasurement,
    start: FitProblem<S, N>,
    /// The running filter and the time of its estimate; None until started.
    tracking: Option<(Ekf<N>, f64)>,
    /// Observations not yet in the filter: the start being gathered, or the outliers in
    /// a row since the last update (the next start, if the ball is lost).
    pending: Window<Sample, START_CAPACITY>,
    last_observation: Option<f64>,
    counters: Counters,
    /// The log-likelihood of the observations taken in since the start (less constants):
    /// the evidence for this filter's flight against another's on the same track.
    evidence: f64,
}

impl<S: StateSpace<N>, const N: usize> Filter<S, N> {
    /// A filter with no ball yet, set by `config`.
    pub fn new(config: &EstimatorConfig) -> Self {
        Self {
            config: config.clone(),
            process: BallProcess::new(config),
            measurement: PositionMeasurement {
                variance: config.measurement_variance(),
            },
            start: FitProblem::new(config),
            tracking: None,
            pending: Window::default(),
            last_observation: None,
            counters: Counters::default(),
            evidence: 0.0,
        }
    }

    /// The log-likelihood (less constants) of the observations the filter took in since
    /// its start: Σ −½(νᵀS⁻¹ν + ln det S) over its innovations.
    pub fn evidence(&self) -> f64 {
        self.evidence
    }

    /// Starts the evidence afresh from the next observation (two filters compared on a
    /// track must count the same observations).
    pub(crate) fn clear_evidence(&mut self) {
        self.evidence = 0.0;
    }

    /// The settings it was made with (its drag prior as last set).
    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The drag prior the next track starts from (a [`super::LearnedDragPrior`]'s, say);
    /// the track under way keeps its own.
    pub fn set_drag_prior(&mut self, prior: DragPrior) {
        self.config.drag_prior = prior;
        self.start.prior_mean[DRAG] = prior.mean;
        self.start.prior_precision[DRAG] = prior.sigma.powi(-2);
    }

    /// The estimate predicted forward (or back) to `t`, without changing the filter.
    pub fn estimate_at(&self, t: f64) -> Option<Estimate> {
        let (mut ekf, t0) = self.tracking?;
        ekf.predict(&self.process, t - t0);
        Some(S::estimate(t, &ekf.x, &ekf.p))
    }

    fn accept(&mut self, observation: &Observation) -> Result<Accepted, Rejection> {
        check_order(observation, self.last_observation)?;
        if self
            .last_observation
            .is_none_or(|last| observation.t - last > self.config.gating.max_gap)
        {
            self.reset();
            self.counters.tracks += 1;
        }
        self.last_observation = Some(observation.t);
        let Some((mut ekf, t)) = self.tracking else {
            self.pending.push(Sample::from(*observation));
            return Ok(self.try_start());
        };
        ekf.predict(&self.process, observation.t - t);
        self.tracking = Some((ekf, observation.t));
        let y = observation.position;
        let Some(innovation) = ekf.innovation(&self.measurement, &y) else {
            // S lost definiteness: the filter is broken; start over from this one.
            self.restart_from(observation);
            return Ok(Accepted::Buffered);
        };
        if innovation.mahalanobis_sq > self.config.gating.chi2 {
            self.pending.push(Sample::from(*observation));
            if self.pending.len() >= self.config.gating.max_consecutive_outliers {
                // Lost: the filter's ball is not the one being seen. Start over from it.
                self.tracking = None;
                self.counters.restarts += 1;
                if self.try_start() == Accepted::Started {
                    return Ok(Accepted::Started);
                }
            }
            return Err(Rejection::Outlier {
                t: observation.t,
                mahalanobis_sq: innovation.mahalanobis_sq,
                gate: self.config.gating.chi2,
            });
        }
        // The observation's log-likelihood under the filter's prediction, less the
        // constant: −½(νᵀS⁻¹ν + ln det S).
        // ln det S = 2 ln Π L_ii, one logarithm (the product of three σ-sized terms
        // stays far inside f64's range).
        let log_det = 2.0 * innovation.covariance.l_dirty().diagonal().product().ln();
        self.evidence -= 0.5 * (innovation.mahalanobis_sq + log_det);
        ekf.update(&innovation);
        self.tracking = Some((ekf, observation.t));
        self.pending.clear();
        Ok(Accepted::Updated)
    }

    fn restart_from(&mut self, observation: &Observation) {
        self.tracking = None;
        self.pending.clear();
        self.pending.push(Sample::from(*observation));
    }

    /// Starts the filter from the pending observations once there are enough.
    fn try_start(&mut self) -> Accepted {
        let start = self.config.start;
        if self.pending.len() < start.observations {
            return Accepted::Buffered;
        }
        let started = match start.method {
            StartMethod::LeastSquares => self.least_squares_start(),
            StartMethod::TwoPoint => self.two_point_start(),
        };
        match started {
            Some((t, ekf)) => {
                self.tracking = Some((ekf, t));
                self.evidence = 0.0;
                self.pending.clear();
                Accepted::Started
            }
            None => {
                // Not enough consistent observations yet: slide the start window on.
                self.pending.pop_front();
                Accepted::Buffered
            }
        }
    }

    fn least_squares_start(&mut self) -> Option<(f64, Ekf<N>)> {
        // Two observations inside the gate lie up to 2σ√χ² from where the ball was.
        let tolerance = 2.0 * self.config.measurement_sigma * self.config.gating.chi2.sqrt();
        if !could_be_one_ball(&self.pending, self.config.gating.max_speed, tolerance) {
            return None;
        }
        let (t, x, p) = fit_state(&self.start, &mut self.pending, None)?;
        Some((t, Ekf::new(x, p)))
    }

    fn two_point_start(&self) -> Option<(f64, Ekf<N>)> {
        let n = self.pending.len();
        let (a, b) = (
            self.pending.get(n - 2)?.observation,
            self.pending.get(n - 1)?.observation,
        );
        let velocity = (b.position - a.position) / (b.t - a.t);
        let x = S::kinematic(&self.start.prior_mean, &b.position, &velocity);
        let p = SMatrix::from_diagonal(&S::initial_variance(&self.config));
        Some((b.t, Ekf::new(x, p)))
    }
}

impl<S: StateSpace<N>, const N: usize> BallEstimator for Filter<S, N> {
    fn observe(&mut self, observation: &Observation) -> Result<Accepted, Rejection> {
        let result = self.accept(observation);
        self.counters.count(&result);
        result
    }

    fn estimate(&mut self) -> Option<Estimate> {
        let (ekf, t) = self.tracking?;
        Some(S::estimate(t, &ekf.x, &ekf.p))
    }

    fn reset(&mut self) {
        self.tracking = None;
        self.pending.clear();
        self.last_observation = None;
    }

    fn counters(&self) -> Counters {
        self.counters
    }
}
