//! The episode's cost (thesis eq. 5.5).

use nalgebra::Vector3;

/// What an episode came to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HitOutcome {
    /// The ball at the planned hitting time.
    pub ball_at_hit: Vector3<f64>,
    /// The racket head at that time (forward kinematics of the measured joints).
    pub racket_at_hit: Vector3<f64>,
    /// Where the ball first touched the floor after a hit; None if it was not hit.
    pub landing: Option<Vector3<f64>>,
    /// Whether the hit ball cleared the net and landed in the opponent's half.
    pub returned: bool,
}

/// C = 100·Σ|x_b − x_r| + c_t, c_t = Σ|τ_des − x_landing| if hit, else 10.
pub fn cost(outcome: &HitOutcome, target: &Vector3<f64>) -> f64 {
    let miss: f64 = (outcome.ball_at_hit - outcome.racket_at_hit).abs().sum();
    let target_cost = match outcome.landing {
        Some(landing) => (target - landing).abs().sum(),
        None => 10.0,
    };
    100.0 * miss + target_cost
}

/// Eq. 5.5 with a return as what a hit was: c_t = Σ|τ_des − x_landing| if the ball was
/// returned (over the net and in), else 10.
pub fn return_cost(outcome: &HitOutcome, target: &Vector3<f64>) -> f64 {
    let miss: f64 = (outcome.ball_at_hit - outcome.racket_at_hit).abs().sum();
    let target_cost = match outcome.landing {
        Some(landing) if outcome.returned => (target - landing).abs().sum(),
        _ => 10.0,
    };
    100.0 * miss + target_cost
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cost_is_equation_5_5() {
        let hit = HitOutcome {
            ball_at_hit: Vector3::new(0.6, 0.1, 1.0),
            racket_at_hit: Vector3::new(0.6, 0.12, 0.99),
            landing: Some(Vector3::new(4.0, 0.5, 0.0)),
            returned: true,
        };
        let target = Vector3::new(5.0, 0.0, 0.0);
        assert!((cost(&hit, &target) - (100.0 * 0.03 + 1.5)).abs() < 1e-12);
        let miss = HitOutcome {
            landing: None,
            ..hit
        };
        assert!((cost(&miss, &target) - (3.0 + 10.0)).abs() < 1e-12);
        assert_eq!(return_cost(&hit, &target), cost(&hit, &target));
        let out = HitOutcome {
            returned: false,
            ..hit
        };
        assert!((return_cost(&out, &target) - (3.0 + 10.0)).abs() < 1e-12);
    }
}
