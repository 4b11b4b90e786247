//! The spin filter: the 10-state EKF, whose spin the Magnus bend of the path reveals,
//! run beside the thesis's 7-state filter on the same observations; its estimate is the
//! one whose flight explains them better.
//!
//! Three more states cost accuracy when the ball does not spin: the 10-state filter
//! explains part of the tracker's noise as spin, and its crossing 0.3 s ahead scatters
//! several times wider than the 7-state one's. Each filter keeps the log-likelihood of its
//! innovations since its start — the evidence for its flight — and the spinning flight is
//! believed unless its evidence falls more than 2 nats below the drag flight's: the
//! Bayes decision between the two flights at prior odds of e² ≈ 7 : 1 that a ball spins
//! (real balls nearly all do), the Occam penalty being the spin prior's width. This is
//! the model choice of an interacting-multiple-model filter without the mixing (a ball
//! does not switch flight mid-air). Nothing here allocates.

use super::EstimatorConfig;
use super::config::DragPrior;
use super::estimate::{Accepted, BallEstimator, Counters, Estimate, Rejection};
use super::filter::{BallFilter, SpinStateFilter};
use crate::tracking::Observation;

/// The log Bayes factor (natural) of the spinning flight against the drag flight above
/// which the spinning one is believed: −2, prior odds of e² for spin. Measured on rally's
/// simulated throws and the recorded spinning tracks (docs/estimation.md).
pub const SPIN_EVIDENCE: f64 = -2.0;

/// The 10-state and the 7-state filter side by side (see the module).
#[derive(Clone, Debug)]
pub struct SpinFilter {
    spinning: SpinStateFilter,
    plain: BallFilter,
}

impl SpinFilter {
    /// A filter with no ball yet, set by `config`.
    pub fn new(config: &EstimatorConfig) -> Self {
        Self {
            spinning: SpinStateFilter::new(config),
            plain: BallFilter::new(config),
        }
    }

    /// Whether the spinning flight explains this ball's observations well enough against
    /// the drag flight's ([`SPIN_EVIDENCE`]).
    pub fn believes_spin(&self) -> bool {
        self.spinning.evidence() - self.plain.evidence() > SPIN_EVIDENCE
    }

    /// The drag prior both filters start the next track from.
    pub fn set_drag_prior(&mut self, prior: DragPrior) {
        self.spinning.set_drag_prior(prior);
        self.plain.set_drag_prior(prior);
    }

    /// The estimate predicted to `t`, from the filter believed.
    pub fn estimate_at(&self, t: f64) -> Option<Estimate> {
        if self.believes_spin() {
            self.spinning.estimate_at(t)
        } else {
            self.plain.estimate_at(t)
        }
    }
}

impl BallEstimator for SpinFilter {
    /// Both filters take the observation; the answer is the spinning filter's (the
    /// counters too), which gates against the flight that may spin. When either starts
    /// (a new ball, or one lost and found again), both count their evidence afresh, so
    /// that it always covers the same observations.
    fn observe(&mut self, observation: &Observation) -> Result<Accepted, Rejection> {
        let plain = self.plain.observe(observation);
        let spinning = self.spinning.observe(observation);
        if plain == Ok(Accepted::Started) || spinning == Ok(Accepted::Started) {
            self.plain.clear_evidence();
            self.spinning.clear_evidence();
        }
        spinning
    }

    fn estimate(&mut self) -> Option<Estimate> {
        if self.believes_spin() {
            self.spinning.estimate()
        } else {
            self.plain.estimate().or_else(|| self.spinning.estimate())
        }
    }

    fn reset(&mut self) {
        self.spinning.reset();
        self.plain.reset();
    }

    fn counters(&self) -> Counters {
        self.spinning.counters()
    }
}
