//! Ball state estimation: the generic EKF, the thesis's ball filter made robust, the
//! batch least-squares reference, each with and without the spin in its state, and
//! crossing prediction from any of them.

pub mod batch;
pub mod choice;
pub mod config;
pub mod drag_prior;
pub mod ekf;
pub mod estimate;
pub mod evaluation;
pub mod filter;
pub mod spin_filter;
pub mod state;
pub mod window;

pub use batch::{BatchEstimator, SpinBatchEstimator};
pub use choice::{ChosenFilter, FilterKind};
pub use config::{ConfigError, DragPrior, EstimatorConfig, StartMethod};
pub use drag_prior::LearnedDragPrior;
pub use estimate::{
    Accepted, BallEstimator, Counters, CrossingPredictor, Estimate, Rejection, SpinEstimate,
};
pub use filter::{BallFilter, SpinStateFilter};
pub use spin_filter::SpinFilter;
