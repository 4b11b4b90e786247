//! A simulated tracker: the true flight sampled at the camera rate, with Gaussian noise,
//! dropped frames and gross outliers.

use nalgebra::Vector3;
use rand::{Rng, RngExt};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use super::Observation;
use crate::ball::{FlightModel, Throw, Vector7};

/// The tracker's error model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrackerNoise {
    /// Camera rate, Hz.
    pub rate: f64,
    /// Standard deviation of the position noise per axis, m.
    pub sigma: f64,
    /// Probability that a frame is missing.
    pub dropout: f64,
    /// Probability that a frame is an outlier.
    pub outlier: f64,
    /// An outlier jumps by up to this much on each axis (uniform in ±jump), m.
    pub outlier_jump: f64,
    /// Delay from capture to publication, s (the timestamp stays the capture time).
    #[serde(default)]
    pub latency: f64,
}

impl Default for TrackerNoise {
    /// A 120 Hz tracker with 3 mm noise per axis, no dropouts, no outliers.
    fn default() -> Self {
        Self {
            rate: 120.0,
            sigma: 0.003,
            dropout: 0.0,
            outlier: 0.0,
            outlier_jump: 0.5,
            latency: 0.0,
        }
    }
}

impl TrackerNoise {
    /// What the camera reports of a ball truly at `truth`: nothing (a dropped frame), or
    /// the position with Gaussian noise, sometimes thrown off as an outlier.
    pub fn observe(&self, truth: &Vector3<f64>, rng: &mut impl Rng) -> Option<Vector3<f64>> {
        if rng.random_bool(self.dropout.clamp(0.0, 1.0)) {
            return None;
        }
        let gaussian = Normal::new(0.0, self.sigma.max(0.0)).ok()?;
        let mut p = truth + Vector3::from_fn(|_, _| gaussian.sample(rng));
        if rng.random_bool(self.outlier.clamp(0.0, 1.0)) {
            let jump = self.outlier_jump;
            p += Vector3::from_fn(|_, _| rng.random_range(-jump..=jump));
        }
        Some(p)
    }
}

/// The observations a tracker makes of `throw` from launch until `until` seconds after
/// it, with `noise`, the first frame at a random phase of the camera period. Also returns
/// the true state at every frame, dropped ones included.
pub fn simulate_track(
    model: &FlightModel,
    throw: &Throw,
    until: f64,
    noise: &TrackerNoise,
    rng: &mut impl Rng,
) -> (Vec<Observation>, Vec<(f64, Vector7)>) {
    let period = 1.0 / noise.rate;
    let mut t = rng.random_range(0.0..period);
    let mut x = model.propagate(&throw.launch.to_vector(), t, 0.001);
    let mut observations = Vec::new();
    let mut truth = Vec::new();
    while t <= until {
        truth.push((t, x));
        if let Some(p) = noise.observe(&Vector3::new(x[0], x[1], x[2]), rng) {
            observations.push(Observation::new(t, p));
        }
        x = model.propagate(&x, period, 0.001);
        t += period;
    }
    (observations, truth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ball::ThrowDistribution;
    use rand::SeedableRng;
    use rand::rngs::SmallRng;

    /// Over 1000 throws the frames have the configured statistics: zero-mean errors of σ
    /// per axis and the dropout rate, within their sampling errors.
    #[test]
    fn a_thousand_throws_have_the_configured_noise() {
        let model = FlightModel::new(9.81);
        let noise = TrackerNoise {
            dropout: 0.02,
            ..TrackerNoise::default()
        };
        let mut rng = SmallRng::seed_from_u64(5);
        let (mut errors, mut frames, mut seen) = (Vec::new(), 0usize, 0usize);
        for _ in 0..1000 {
            let throw = ThrowDistribution::default().sample(&model, 0.11, &mut rng);
            let (observations, truth) = simulate_track(&model, &throw, 0.6, &noise, &mut rng);
            frames += truth.len();
            seen += observations.len();
            for o in &observations {
                let (_, x) = truth
                    .iter()
                    .find(|(t, _)| *t == o.t)
                    .expect("the frame's truth");
                errors.extend((0..3).map(|i| o.position[i] - x[i]));
            }
        }
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let sigma = (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt();
        assert!(mean.abs() < 4.0 * 0.003 / n.sqrt(), "mean {mean}");
        assert!(
            (sigma - 0.003).abs() < 4.0 * 0.003 / (2.0 * n).sqrt(),
            "σ {sigma}"
        );
        let dropped = 1.0 - seen as f64 / frames as f64;
        let spread = (0.02 * 0.98 / frames as f64).sqrt();
        assert!(
            (dropped - 0.02).abs() < 4.0 * spread,
            "dropped {dropped} of {frames}"
        );
    }
}
