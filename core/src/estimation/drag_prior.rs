//! The drag prior the balls themselves tell. A track starts from `[drag_prior]`, the
//! ball's preset k; the balls of a real day fly with their own (a worn or a new ball, the
//! air's density and humidity). Early in a flight the start has too few observations to
//! see the difference, so it keeps near the prior's k — and a crossing predicted 0.6 s
//! ahead on it is centimetres to decimetres off (8 cm rms with 27 % more drag, the test
//! below). A ball tracked to the hit ends with its k known to a few per cent: the median
//! of the last such balls, with their spread as its σ, is the prior of the next one.
//!
//! Fixed-size and allocation-free: the 500 Hz loop holds one and feeds it once a ball.

use super::Estimate;
use super::config::DragPrior;
use super::window::median;
use crate::ball::flight::DRAG;

/// The drag prior the last tracked balls tell, the configured one until enough have.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LearnedDragPrior {
    configured: DragPrior,
    /// The k the last balls' tracks ended with, a ring of the newest `len`.
    recent: [f64; Self::RECENT],
    len: usize,
    next: usize,
    /// The prior they give, made anew by each ball that told its k.
    current: DragPrior,
}

impl LearnedDragPrior {
    /// How many balls' k the prior is taken from: enough for a median that one odd track
    /// does not move, few enough that it follows a day that changes.
    pub const RECENT: usize = 16;
    /// Balls tracked before their median replaces the configured prior.
    pub const FIRST: usize = 5;
    /// A track whose k is less certain than this share of the configured σ told too little
    /// to teach the prior (a short one, or one that lost its ball).
    pub const TOLD: f64 = 0.5;
    /// The learned σ is at least this share of the learned k: balls differ, and a prior
    /// tighter than that would refuse to see a new one's.
    pub const SIGMA_FLOOR_SHARE: f64 = 0.04;

    /// A prior that starts as `configured`.
    pub fn new(configured: DragPrior) -> Self {
        Self {
            configured,
            recent: [0.0; Self::RECENT],
            len: 0,
            next: 0,
            current: configured,
        }
    }

    /// Takes the k a ball's track ended with, if the track told it (finite, positive and
    /// known to [`Self::TOLD`] of the configured σ); whether it did.
    pub fn learn(&mut self, ended: &Estimate) -> bool {
        let (k, variance) = (ended.x[DRAG], ended.p[(DRAG, DRAG)]);
        let told = k.is_finite()
            && k > 0.0
            && variance.is_finite()
            && variance.sqrt() <= Self::TOLD * self.configured.sigma;
        if told {
            self.recent[self.next] = k;
            self.next = (self.next + 1) % Self::RECENT;
            self.len = (self.len + 1).min(Self::RECENT);
            self.current = self.of_recent();
        }
        told
    }

    /// The prior the next track starts from: the median of the recent balls' k and 1.4826
    /// times their median absolute deviation (σ of a normal spread), floored at
    /// [`Self::SIGMA_FLOOR_SHARE`] of k and at most the configured σ; the configured prior
    /// until [`Self::FIRST`] balls have told theirs.
    pub fn prior(&self) -> DragPrior {
        self.current
    }

    fn of_recent(&self) -> DragPrior {
        if self.len < Self::FIRST {
            return self.configured;
        }
        let mut ks = self.recent;
        let mean = median(&mut ks[..self.len]);
        let mut deviations = [0.0; Self::RECENT];
        for (d, k) in deviations.iter_mut().zip(&self.recent[..self.len]) {
            *d = (k - mean).abs();
        }
        let spread = 1.4826 * median(&mut deviations[..self.len]);
        DragPrior {
            mean,
            sigma: spread
                .max(Self::SIGMA_FLOOR_SHARE * mean)
                .min(self.configured.sigma),
        }
    }

    /// How many balls the prior is taken from now (0 while it is the configured one).
    pub fn balls(&self) -> usize {
        if self.len < Self::FIRST { 0 } else { self.len }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ball::FlightModel;
    use crate::ball::Throw;
    use crate::estimation::{BallEstimator, BallFilter, CrossingPredictor, EstimatorConfig};
    use crate::tracking::simulated::{TrackerNoise, simulate_track};
    use rand::rngs::SmallRng;
    use rand::{RngExt, SeedableRng};

    fn ended(k: f64, sigma: f64) -> Estimate {
        let mut e = Estimate::new(0.0, Default::default(), Default::default());
        e.x[DRAG] = k;
        e.p[(DRAG, DRAG)] = sigma * sigma;
        e
    }

    const CONFIGURED: DragPrior = DragPrior {
        mean: 0.11,
        sigma: 0.03,
    };

    /// Until five balls have told their k the prior is the configured one; then it is
    /// their median, with a spread that one odd ball does not widen past the floor.
    #[test]
    fn the_prior_is_the_median_of_the_balls_that_told_their_drag() {
        let mut prior = LearnedDragPrior::new(CONFIGURED);
        for k in [0.139, 0.141, 0.140, 0.138] {
            assert!(prior.learn(&ended(k, 0.003)));
        }
        assert_eq!(prior.prior(), CONFIGURED);
        // An odd ball (a track that held a bounce) is one of five: the median holds.
        assert!(prior.learn(&ended(0.30, 0.003)));
        let learned = prior.prior();
        assert_eq!(learned.mean, 0.140);
        // Deviations 0.001, 0.001, 0, 0.002, 0.16: MAD 0.001, under the 4 % floor.
        assert!((learned.sigma - 0.04 * 0.140).abs() < 1e-12, "{learned:?}");
        assert_eq!(prior.balls(), 5);
    }

    /// Tracks that did not tell their k — too uncertain, NaN, not positive — teach nothing.
    #[test]
    fn tracks_that_did_not_tell_their_drag_teach_nothing() {
        let mut prior = LearnedDragPrior::new(CONFIGURED);
        assert!(!prior.learn(&ended(0.14, 0.02)));
        assert!(!prior.learn(&ended(f64::NAN, 0.001)));
        assert!(!prior.learn(&ended(-0.01, 0.001)));
        assert!(!prior.learn(&ended(0.14, f64::NAN)));
        for _ in 0..10 {
            prior.learn(&ended(0.14, 0.02));
        }
        assert_eq!(prior.prior(), CONFIGURED);
        assert_eq!(prior.balls(), 0);
    }

    /// The ring keeps the newest sixteen: a day whose balls changed is followed.
    #[test]
    fn the_prior_follows_the_newest_balls() {
        let mut prior = LearnedDragPrior::new(CONFIGURED);
        for _ in 0..LearnedDragPrior::RECENT {
            prior.learn(&ended(0.12, 0.003));
        }
        for _ in 0..LearnedDragPrior::RECENT / 2 + 1 {
            prior.learn(&ended(0.16, 0.003));
        }
        assert_eq!(prior.prior().mean, 0.16);
        assert_eq!(prior.balls(), LearnedDragPrior::RECENT);
    }

    /// In a world whose balls fly with 27 % more drag than the preset, twenty balls
    /// tracked to the plane teach the prior their k, and a filter started from it predicts
    /// the next balls' crossings 0.2 s into their flight (0.6–0.85 s ahead) nearer the
    /// truth — the point each was thrown through with the world's drag — than one started
    /// from the preset.
    #[test]
    fn the_balls_drag_predicts_early_crossings_nearer_than_the_presets() {
        let config = EstimatorConfig::rally();
        let world_k = 1.27 * config.drag_prior.mean;
        let model = FlightModel::new(config.gravity);
        let noise = TrackerNoise::default();
        let mut rng = SmallRng::seed_from_u64(11);
        let throws = crate::ball::ThrowDistribution::default();
        let throw = |rng: &mut SmallRng| -> Throw { throws.sample(&model, world_k, rng) };
        let mut prior = LearnedDragPrior::new(config.drag_prior);
        for _ in 0..20 {
            let (observations, _) = simulate_track(&model, &throw(&mut rng), 0.8, &noise, &mut rng);
            let mut filter = BallFilter::new(&config);
            for o in &observations {
                let _ = filter.observe(o);
            }
            let ended_track = filter.estimate().expect("a tracked ball");
            assert!(
                prior.learn(&ended_track),
                "{:?}",
                ended_track.p[(DRAG, DRAG)]
            );
        }
        let learned = prior.prior();
        assert!(
            (learned.mean - world_k).abs() < 0.05 * world_k,
            "{learned:?}"
        );
        let predictor = CrossingPredictor::new(&config);
        let early_miss = |prior: DragPrior, throw: &Throw, rng: &mut SmallRng| -> f64 {
            let (observations, _) = simulate_track(&model, throw, 0.2, &noise, rng);
            let mut filter = BallFilter::new(&config);
            filter.set_drag_prior(prior);
            for o in &observations {
                let _ = filter.observe(o);
            }
            let predicted = filter
                .estimate()
                .and_then(|e| predictor.hitting_mean(&e, throws.plane_x))
                .expect("a crossing");
            (predicted.position - throw.target).norm()
        };
        let (mut preset, mut learnt) = (Vec::new(), Vec::new());
        for _ in 0..200 {
            let throw = throw(&mut rng);
            let seed = rng.random::<u64>();
            preset.push(early_miss(
                config.drag_prior,
                &throw,
                &mut SmallRng::seed_from_u64(seed),
            ));
            learnt.push(early_miss(
                learned,
                &throw,
                &mut SmallRng::seed_from_u64(seed),
            ));
        }
        let rms = |v: &[f64]| (v.iter().map(|m| m * m).sum::<f64>() / v.len() as f64).sqrt();
        let (preset, learnt) = (rms(&preset), rms(&learnt));
        println!(
            "crossings 0.2 s into the flight: preset prior {preset:.3} m rms, learnt {learnt:.3} m"
        );
        assert!(
            learnt < 0.6 * preset,
            "learnt {learnt:.3} m, preset {preset:.3} m"
        );
    }
}
