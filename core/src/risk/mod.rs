//! Risk-sensitive objectives over sampled returns (thesis ch. 3).

mod objective;

pub use objective::{Objective, log_mean_exp};
