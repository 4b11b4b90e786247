//! What a ball tracker delivers, and a simulated tracker with a noise model.

/// An observation: a ball's position and when.
pub mod observation;
pub mod simulated;

pub use observation::Observation;
pub use simulated::{TrackerNoise, simulate_track};
