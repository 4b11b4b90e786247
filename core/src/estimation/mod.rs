//! Ball state estimation: the generic EKF, the thesis's ball filter made robust, the
//! batch least-squares reference, and crossing prediction from either.

pub mod batch;
pub mod config;
pub mod ekf;
pub mod estimate;
pub mod evaluation;
pub mod filter;
pub mod window;

pub use batch::BatchEstimator;
pub use config::{ConfigError, EstimatorConfig, StartMethod};
pub use estimate::{Accepted, BallEstimator, Counters, CrossingPredictor, Estimate, Rejection};
pub use filter::BallFilter;
