//! Upper-level policies: the distributions over movement parameters θ that policy
//! search learns (thesis ch. 2.2.1).

mod features;
mod gaussian;

pub use features::{Features, RandomFourierFeatures, mean_pairwise_distance};
pub use gaussian::{GaussianPolicy, PolicyError, Sampler};
