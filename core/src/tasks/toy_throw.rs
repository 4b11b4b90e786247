//! The badminton toy system (thesis ch. 4.2.1): a ball launched from (x₀, y₀) with
//! velocity u + κ, κ ~ N(0, diag(σ_κ²)), lands at x₁ = x₀ + v_x t₁ with
//! t₁ = v_y/g + √(v_y²/g² + 2y₀/g) (eq. 4.8); the cost is |τ − x₁| (eq. 4.9), so the
//! return is −|τ − x₁|.

use rand::rngs::SmallRng;
use rand_distr::{Distribution, StandardNormal};

use crate::policy_search::Task;

/// Where the ball starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ToyStart {
    /// The same start every rollout.
    Fixed {
        /// x₀, m.
        x0: f64,
        /// y₀, m.
        y0: f64,
    },
    /// s = [x₀, y₀] ~ N(mean, diag(σ²)) each rollout, y₀ folded to ≥ 0 (eq. 4.8 needs it).
    Random {
        /// The mean of [x₀, y₀], m.
        mean: [f64; 2],
        /// Their standard deviations, m.
        sigma: [f64; 2],
    },
}

/// The thesis's badminton toy (ch. 4.2): a ball thrown with θ = [v_x, v_y] plus noise from
/// s = [x₀, y₀], its cost the distance from τ_des where it lands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToyThrow {
    /// Gravity, m/s².
    pub gravity: f64,
    /// σ_κ per velocity component, m/s.
    pub noise: [f64; 2],
    /// τ_des, m. The thesis does not give it; 5 m is a badminton-sized return.
    pub target: f64,
    /// Where the ball starts.
    pub start: ToyStart,
}

impl ToyThrow {
    /// The thesis's setting: σ_κ = 0.6 m/s, start at the origin.
    pub fn thesis() -> Self {
        Self {
            gravity: 9.81,
            noise: [0.6, 0.6],
            target: 5.0,
            start: ToyStart::Fixed { x0: 0.0, y0: 0.0 },
        }
    }

    /// The contextual variant of ch. 4.2.4.
    pub fn contextual() -> Self {
        Self {
            start: ToyStart::Random {
                mean: [0.0, 1.0],
                sigma: [0.5, 0.3],
            },
            ..Self::thesis()
        }
    }

    /// x₁ for launch point (x₀, y₀) and velocity (v_x, v_y) (eq. 4.8). A ball thrown
    /// downward from y₀ = 0 lands where it starts.
    pub fn landing(&self, x0: f64, y0: f64, vx: f64, vy: f64) -> f64 {
        let g = self.gravity;
        let t1 = vy / g + (vy * vy / (g * g) + 2.0 * y0.max(0.0) / g).sqrt();
        x0 + vx * t1.max(0.0)
    }

    fn start_of(&self, context: &[f64]) -> (f64, f64) {
        match self.start {
            ToyStart::Fixed { x0, y0 } => (x0, y0),
            ToyStart::Random { .. } => (context[0], context[1]),
        }
    }

    /// One noisy throw's x₁ for action u = θ in context s (v₀ = u + κ).
    pub fn sample_landing(&self, context: &[f64], u: &[f64], rng: &mut SmallRng) -> f64 {
        let (x0, y0) = self.start_of(context);
        let kx: f64 = StandardNormal.sample(rng);
        let ky: f64 = StandardNormal.sample(rng);
        self.landing(x0, y0, u[0] + self.noise[0] * kx, u[1] + self.noise[1] * ky)
    }

    /// `Var[x₁]` for the action u from the origin (eq. 4.12).
    pub fn landing_variance(&self, u: [f64; 2]) -> f64 {
        let [sx, sy] = self.noise;
        4.0 / self.gravity.powi(2)
            * (u[0] * u[0] * sy * sy + u[1] * u[1] * sx * sx + sx * sx * sy * sy)
    }
}

impl Task for ToyThrow {
    fn context_dim(&self) -> usize {
        match self.start {
            ToyStart::Fixed { .. } => 0,
            ToyStart::Random { .. } => 2,
        }
    }

    fn sample_context(&self, rng: &mut SmallRng, out: &mut [f64]) {
        if let ToyStart::Random { mean, sigma } = self.start {
            let zx: f64 = StandardNormal.sample(rng);
            let zy: f64 = StandardNormal.sample(rng);
            out[0] = mean[0] + sigma[0] * zx;
            out[1] = (mean[1] + sigma[1] * zy).abs();
        }
    }

    fn rollout(&self, context: &[f64], theta: &[f64], rng: &mut SmallRng) -> f64 {
        -(self.target - self.sample_landing(context, theta, rng)).abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn landing_is_the_parabola() {
        let toy = ToyThrow::thesis();
        // From the ground: x₁ = 2 v_x v_y / g.
        assert!((toy.landing(0.0, 0.0, 3.0, 4.0) - 24.0 / 9.81).abs() < 1e-12);
        // From height h, thrown flat: t₁ = √(2h/g).
        let t = (2.0 * 1.5 / 9.81f64).sqrt();
        assert!((toy.landing(1.0, 1.5, 2.0, 0.0) - (1.0 + 2.0 * t)).abs() < 1e-12);
    }

    #[test]
    fn landing_variance_matches_monte_carlo() {
        let toy = ToyThrow {
            target: 0.0,
            ..ToyThrow::thesis()
        };
        let mut rng = SmallRng::seed_from_u64(2);
        let n = 400_000;
        let u = [3.0, 4.0];
        // With τ = 0 the return is −|x₁| and x₁ > 0 here almost surely... not for all κ;
        // sample x₁ directly instead.
        let samples: Vec<f64> = (0..n)
            .map(|_| {
                let kx: f64 = StandardNormal.sample(&mut rng);
                let ky: f64 = StandardNormal.sample(&mut rng);
                2.0 * (u[0] + 0.6 * kx) * (u[1] + 0.6 * ky) / 9.81
            })
            .collect();
        let mean = samples.iter().sum::<f64>() / n as f64;
        let var = samples.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let exact = toy.landing_variance(u);
        assert!((var - exact).abs() < 0.01 * exact, "{var} vs {exact}");
    }
}
