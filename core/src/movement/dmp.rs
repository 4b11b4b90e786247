//! Hitting DMPs (thesis eqs. 2.25–2.29, after Kober et al.): a critically damped spring
//! towards a goal that moves with the desired final velocity, shaped by a learnt forcing
//! term, so the movement arrives at g with velocity ġ at time T.
//!
//! With the rate τ = 1/T and the phase z = exp(−α_z t/T), per joint:
//!   ÿ = (1 − z) τ² (α(β(g_m − y) + (ġ − ẏ)/τ) + a f(z)),
//!   g_m = g − ġT − ġ ln(z)/(τ α_h) = g + ġ(t − T)   (α_h = α_z),
//!   f(z) = z Σᵢψᵢ(z)wᵢ / Σᵢψᵢ(z),  ψᵢ = exp(−hᵢ(z − cᵢ)²).
//! The thesis prints the damping term as −(ġ − ẏ)/τ; with that sign it would push ẏ away
//! from ġ, so the code uses +(ġ − ẏ)/τ as Kober does. The amplitude a is 1: the usual
//! a = g − y₀ vanishes for a joint whose stroke returns to its start.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A dynamic movement primitive for hitting (Kober et al. 2010, eq. 2.24-2.27): a
/// transformation system per joint that reaches a moving goal with its velocity at T, its
/// forcing term learnt from one demonstration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HittingDmp {
    /// α of the transformation system's spring.
    pub alpha: f64,
    /// β of its damper.
    pub beta: f64,
    /// α_z of the canonical system.
    pub alpha_z: f64,
    centres: Vec<f64>,
    widths: Vec<f64>,
    /// Basis count × dof.
    weights: DMatrix<f64>,
    /// The demonstration's start (y₀, ẏ₀), goal, final velocity and duration.
    pub start: DVector<f64>,
    /// ẏ₀.
    pub start_velocity: DVector<f64>,
    /// The goal g.
    pub goal: DVector<f64>,
    /// The goal's velocity ġ, the velocity at T.
    pub goal_velocity: DVector<f64>,
    /// T, s.
    pub duration: f64,
}

/// A rolled-out movement: samples every `dt`, the last at T.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollout {
    /// Sample times, s.
    pub times: Vec<f64>,
    /// dof × samples.
    pub positions: DMatrix<f64>,
    /// dof × samples.
    pub velocities: DMatrix<f64>,
}

impl HittingDmp {
    /// Learns the forcing term from one demonstration (times, dof × samples positions)
    /// by least squares on the accelerations (eq. 2.27, rearranged so the (1 − z) factor
    /// never divides); velocities and accelerations by central differences.
    pub fn fit(times: &[f64], positions: &DMatrix<f64>, basis_count: usize) -> Self {
        let (alpha, beta, alpha_z) = (25.0, 6.25, 3.0);
        let k = times.len();
        let dof = positions.nrows();
        let t0 = times[0];
        let duration = times[k - 1] - t0;
        let (velocities, accelerations) = differentiate(times, positions);
        let centres: Vec<f64> = (0..basis_count)
            .map(|i| (-alpha_z * i as f64 / (basis_count - 1) as f64).exp())
            .collect();
        let widths: Vec<f64> = (0..basis_count)
            .map(|i| {
                let next = if i + 1 < basis_count {
                    centres[i + 1]
                } else {
                    centres[i] * (-alpha_z / (basis_count - 1) as f64).exp()
                };
                1.0 / (centres[i] - next).powi(2)
            })
            .collect();
        let mut dmp = Self {
            alpha,
            beta,
            alpha_z,
            centres,
            widths,
            weights: DMatrix::zeros(basis_count, dof),
            start: positions.column(0).into_owned(),
            start_velocity: velocities.column(0).into_owned(),
            goal: positions.column(k - 1).into_owned(),
            goal_velocity: velocities.column(k - 1).into_owned(),
            duration,
        };
        let tau = 1.0 / duration;
        let mut design = DMatrix::zeros(k, basis_count);
        let mut targets = DMatrix::zeros(k, dof);
        let mut psi = vec![0.0; basis_count];
        for s in 0..k {
            let t = times[s] - t0;
            let z = dmp.phase(t, duration);
            let gain = (1.0 - z) * tau * tau;
            dmp.forcing_basis(z, &mut psi);
            for i in 0..basis_count {
                design[(s, i)] = gain * psi[i];
            }
            for j in 0..dof {
                let g_m = dmp.goal[j] + dmp.goal_velocity[j] * (t - duration);
                let spring = alpha
                    * (beta * (g_m - positions[(j, s)])
                        + (dmp.goal_velocity[j] - velocities[(j, s)]) / tau);
                targets[(s, j)] = accelerations[(j, s)] - gain * spring;
            }
        }
        let mut gram = design.transpose() * &design;
        let ridge = 1e-10 * gram.trace() / basis_count as f64;
        for i in 0..basis_count {
            gram[(i, i)] += ridge;
        }
        if let Some(cholesky) = gram.cholesky() {
            dmp.weights = cholesky.solve(&(design.transpose() * targets));
        }
        dmp
    }

    /// Joints of the primitive.
    pub fn dof(&self) -> usize {
        self.goal.len()
    }

    fn phase(&self, t: f64, duration: f64) -> f64 {
        (-self.alpha_z * t / duration).exp()
    }

    /// z ψ(z)/Σψ(z): f(z) = this · w.
    fn forcing_basis(&self, z: f64, out: &mut [f64]) {
        let mut sum = 0.0;
        for ((o, c), h) in out.iter_mut().zip(&self.centres).zip(&self.widths) {
            *o = (-h * (z - c).powi(2)).exp();
            sum += *o;
        }
        let scale = z / sum.max(1e-300);
        out.iter_mut().for_each(|o| *o *= scale);
    }

    /// Plays the movement from the demonstration's start to `goal`, arriving with
    /// `goal_velocity` after `duration` seconds; RK4 steps of `dt`.
    pub fn rollout(
        &self,
        goal: &DVector<f64>,
        goal_velocity: &DVector<f64>,
        duration: f64,
        dt: f64,
    ) -> Rollout {
        let dof = self.dof();
        let steps = (duration / dt).ceil() as usize;
        let h = duration / steps as f64;
        let mut times = Vec::with_capacity(steps + 1);
        let mut positions = DMatrix::zeros(dof, steps + 1);
        let mut velocities = DMatrix::zeros(dof, steps + 1);
        let mut psi = vec![0.0; self.centres.len()];
        // The start velocity scales with the tempo like every other velocity.
        let speed = self.duration / duration;
        for j in 0..dof {
            let w = self.weights.column(j);
            let acceleration = |t: f64, y: f64, v: f64, psi: &mut [f64]| {
                let tau = 1.0 / duration;
                let z = self.phase(t, duration);
                self.forcing_basis(z, psi);
                let f: f64 = psi.iter().zip(w.iter()).map(|(p, w)| p * w).sum();
                let g_m = goal[j] + goal_velocity[j] * (t - duration);
                (1.0 - z)
                    * tau
                    * tau
                    * (self.alpha * (self.beta * (g_m - y) + (goal_velocity[j] - v) / tau) + f)
            };
            let (mut y, mut v) = (self.start[j], self.start_velocity[j] * speed);
            positions[(j, 0)] = y;
            velocities[(j, 0)] = v;
            // RK4 on the state (y, v), whose slope is (v, acceleration).
            let mut slope = |t: f64, (y, v): (f64, f64)| (v, acceleration(t, y, v, &mut psi));
            for s in 0..steps {
                let t = s as f64 * h;
                let along = |k: (f64, f64), by: f64| (y + by * k.0, v + by * k.1);
                let k1 = slope(t, (y, v));
                let k2 = slope(t + 0.5 * h, along(k1, 0.5 * h));
                let k3 = slope(t + 0.5 * h, along(k2, 0.5 * h));
                let k4 = slope(t + h, along(k3, h));
                y += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
                positions[(j, s + 1)] = y;
                velocities[(j, s + 1)] = v;
            }
        }
        for s in 0..=steps {
            times.push(s as f64 * h);
        }
        Rollout {
            times,
            positions,
            velocities,
        }
    }
}

/// Central differences (one-sided at the ends) for velocity and acceleration.
fn differentiate(times: &[f64], positions: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
    let derivative = |m: &DMatrix<f64>| {
        let k = times.len();
        DMatrix::from_fn(m.nrows(), k, |j, s| {
            let (a, b) = match s {
                0 => (0, 1),
                s if s == k - 1 => (k - 2, k - 1),
                s => (s - 1, s + 1),
            };
            (m[(j, b)] - m[(j, a)]) / (times[b] - times[a])
        })
    };
    let velocities = derivative(positions);
    let accelerations = derivative(&velocities);
    (velocities, accelerations)
}
