//! The ball filter a program runs, chosen by its config: the thesis's 7-state EKF or the
//! spin filter. An enum, not a trait object: the 500 Hz loop holds it in place.

use serde::{Deserialize, Serialize};

use super::EstimatorConfig;
use super::config::DragPrior;
use super::estimate::{Accepted, BallEstimator, Counters, Estimate, Rejection};
use super::filter::BallFilter;
use super::spin_filter::SpinFilter;
use crate::tracking::Observation;

/// Which ball filter, as config files name it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// The 7-state EKF: drag, no spin.
    #[default]
    Ekf,
    /// The spin filter ([`SpinFilter`]).
    EkfSpin,
}

/// A ball filter of either kind.
// The spin filter is the larger by a 7-state filter; a program holds one or two of these
// for its whole life, in place, so the unused bytes cost nothing and a box would only add
// a pointer chase to every observation.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum ChosenFilter {
    /// The 7-state EKF.
    Ekf(BallFilter),
    /// The spin filter.
    EkfSpin(SpinFilter),
}

impl ChosenFilter {
    /// A filter of `kind` set by `config`.
    pub fn new(kind: FilterKind, config: &EstimatorConfig) -> Self {
        match kind {
            FilterKind::Ekf => Self::Ekf(BallFilter::new(config)),
            FilterKind::EkfSpin => Self::EkfSpin(SpinFilter::new(config)),
        }
    }

    /// The estimate predicted forward (or back) to `t`, without changing the filter.
    pub fn estimate_at(&self, t: f64) -> Option<Estimate> {
        match self {
            Self::Ekf(f) => f.estimate_at(t),
            Self::EkfSpin(f) => f.estimate_at(t),
        }
    }

    /// The drag prior the next track starts from.
    pub fn set_drag_prior(&mut self, prior: DragPrior) {
        match self {
            Self::Ekf(f) => f.set_drag_prior(prior),
            Self::EkfSpin(f) => f.set_drag_prior(prior),
        }
    }

    fn inner(&mut self) -> &mut dyn BallEstimator {
        match self {
            Self::Ekf(f) => f,
            Self::EkfSpin(f) => f,
        }
    }
}

impl BallEstimator for ChosenFilter {
    fn observe(&mut self, observation: &Observation) -> Result<Accepted, Rejection> {
        self.inner().observe(observation)
    }

    fn estimate(&mut self) -> Option<Estimate> {
        self.inner().estimate()
    }

    fn reset(&mut self) {
        self.inner().reset()
    }

    fn counters(&self) -> Counters {
        match self {
            Self::Ekf(f) => f.counters(),
            Self::EkfSpin(f) => f.counters(),
        }
    }
}
