//! What rally's benchmarks share: realistic inputs built once, outside the timing (here),
//! a mirroring backend, latency summaries and the CPU time a VM's host steals meanwhile.
//! The processes the end-to-end benchmarks start come from rally-testkit.

pub mod latencies;
pub mod mirror;
pub mod rallyd;
pub mod rounds;
pub mod steal;

use rally_core::ball::{FlightModel, ThrowDistribution};
use rally_core::estimation::evaluation::{TrackedThrow, simulate_tracked_throw};
use rally_core::estimation::{BallEstimator, BallFilter, Estimate, EstimatorConfig};
use rally_core::tracking::TrackerNoise;
use rand::{SeedableRng, rngs::StdRng};

/// A default throw tracked by the default 120 Hz, 3 mm tracker.
pub fn tracked_throw(seed: u64) -> TrackedThrow {
    let config = EstimatorConfig::rally();
    let model = FlightModel::new(config.gravity);
    let mut rng = StdRng::seed_from_u64(seed);
    simulate_tracked_throw(
        &model,
        0.11,
        &ThrowDistribution::default(),
        &TrackerNoise::default(),
        &mut rng,
    )
}

/// The filter's estimate after the observations up to `ahead` seconds before the crossing.
pub fn estimate_ahead(tracked: &TrackedThrow, ahead: f64) -> Estimate {
    let mut filter = BallFilter::new(&EstimatorConfig::rally());
    for o in tracked
        .observations
        .iter()
        .filter(|o| o.t <= tracked.crossing.time - ahead)
    {
        let _ = filter.observe(o);
    }
    filter.estimate().expect("the filter is tracking")
}
