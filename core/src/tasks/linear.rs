//! The 1-D deterministic linear system of thesis eq. 3.12: x = a·u + b, u ~ N(θ, σ²),
//! cost |x|, return −|x|. All its randomness is the policy's exploration.

use rand::rngs::SmallRng;

use crate::policy_search::Task;

/// x = a·u + b (eq. 3.12).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearSystem {
    /// The gain a.
    pub a: f64,
    /// The offset b.
    pub b: f64,
}

impl Task for LinearSystem {
    fn rollout(&self, _context: &[f64], theta: &[f64], _rng: &mut SmallRng) -> f64 {
        -(self.a * theta[0] + self.b).abs()
    }
}
