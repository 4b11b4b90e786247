//! A generic extended Kalman filter (thesis ch. 2.4, eqs. 2.36–2.42) on nalgebra's static
//! matrices: no allocation, sizes checked at compile time.
//!
//! The update is split in two so that callers can gate: [`Ekf::innovation`] computes the
//! residual, its covariance and the Mahalanobis distance without touching the filter,
//! and [`Ekf::update`] applies it.

use nalgebra::{Cholesky, Const, SMatrix, SVector};

/// The process x_k = f(x_{k−1}) + w_k, w ~ N(0, Q).
pub trait ProcessModel<const N: usize> {
    /// The state `dt` seconds later, and the transition Jacobian ∂f/∂x.
    fn propagate(&self, x: &SVector<f64, N>, dt: f64) -> (SVector<f64, N>, SMatrix<f64, N, N>);

    /// The covariance Q of the process noise accumulated over `dt`.
    fn noise(&self, dt: f64) -> SMatrix<f64, N, N>;
}

/// The measurement y = h(x) + v, v ~ N(0, R).
pub trait MeasurementModel<const N: usize, const M: usize> {
    /// h(x): the measurement the state `x` would give.
    fn predict(&self, x: &SVector<f64, N>) -> SVector<f64, M>;
    /// C = ∂h/∂x at `x`.
    fn jacobian(&self, x: &SVector<f64, N>) -> SMatrix<f64, M, N>;
    /// R.
    fn noise(&self) -> SMatrix<f64, M, M>;
}

/// Mean and covariance of a Gaussian state estimate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ekf<const N: usize> {
    /// The mean.
    pub x: SVector<f64, N>,
    /// The covariance.
    pub p: SMatrix<f64, N, N>,
}

/// A measurement's residual against the filter's prediction, ready to gate or apply.
#[derive(Clone, Debug)]
pub struct Innovation<const N: usize, const M: usize> {
    /// y − h(x)
    pub residual: SVector<f64, M>,
    /// C
    pub jacobian: SMatrix<f64, M, N>,
    /// S = C P Cᵀ + R, factored.
    pub covariance: Cholesky<f64, Const<M>>,
    /// νᵀ S⁻¹ ν, χ²-distributed with M degrees of freedom for a consistent filter.
    pub mahalanobis_sq: f64,
}

impl<const N: usize> Ekf<N> {
    /// An estimate of mean `x` and covariance `p`.
    pub fn new(x: SVector<f64, N>, p: SMatrix<f64, N, N>) -> Self {
        Self { x, p }
    }

    /// The prediction step (eqs. 2.38–2.39) over `dt`.
    pub fn predict(&mut self, model: &impl ProcessModel<N>, dt: f64) {
        let (x, a) = model.propagate(&self.x, dt);
        self.x = x;
        self.p = a * self.p * a.transpose() + model.noise(dt);
    }

    /// The residual of measurement `y` and its statistics; None when S is not positive
    /// definite (a broken filter, never a normal outcome).
    pub fn innovation<const M: usize>(
        &self,
        model: &impl MeasurementModel<N, M>,
        y: &SVector<f64, M>,
    ) -> Option<Innovation<N, M>> {
        let c = model.jacobian(&self.x);
        let r = model.noise();
        let residual = y - model.predict(&self.x);
        let covariance = Cholesky::new(c * self.p * c.transpose() + r)?;
        let mahalanobis_sq = residual.dot(&covariance.solve(&residual));
        Some(Innovation {
            residual,
            jacobian: c,
            covariance,
            mahalanobis_sq,
        })
    }

    /// The correction step (eqs. 2.40–2.42). The covariance takes the form
    /// P − K(CP) = P − KSKᵀ, symmetrised: in f64 with S factored by Cholesky it stays
    /// positive definite for any well-posed filter, at a third of the Joseph form's cost.
    pub fn update<const M: usize>(&mut self, innovation: &Innovation<N, M>) {
        let cp = innovation.jacobian * self.p;
        // K = P Cᵀ S⁻¹ = (S⁻¹ C P)ᵀ since S and P are symmetric.
        let gain = innovation.covariance.solve(&cp).transpose();
        self.x += gain * innovation.residual;
        self.p -= gain * cp;
        self.p = 0.5 * (self.p + self.p.transpose());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};

    /// A 1-D constant-velocity model with piecewise-constant white acceleration of
    /// variance `q` and position measurements: the α–β tracker, whose steady-state gains
    /// have Kalata's closed form.
    struct ConstantVelocity {
        q: f64,
    }
    impl ProcessModel<2> for ConstantVelocity {
        fn propagate(&self, x: &Vector2<f64>, dt: f64) -> (Vector2<f64>, Matrix2<f64>) {
            let a = Matrix2::new(1.0, dt, 0.0, 1.0);
            (a * x, a)
        }
        fn noise(&self, dt: f64) -> Matrix2<f64> {
            let g = Vector2::new(dt * dt / 2.0, dt);
            self.q * g * g.transpose()
        }
    }
    struct Position {
        r: f64,
    }
    impl MeasurementModel<2, 1> for Position {
        fn predict(&self, x: &Vector2<f64>) -> Vector1<f64> {
            Vector1::new(x[0])
        }
        fn jacobian(&self, _: &Vector2<f64>) -> nalgebra::Matrix1x2<f64> {
            nalgebra::Matrix1x2::new(1.0, 0.0)
        }
        fn noise(&self) -> Matrix1<f64> {
            Matrix1::new(self.r)
        }
    }

    #[test]
    fn scalar_update_matches_the_closed_form() {
        let mut f = Ekf::new(Vector2::new(0.0, 1.0), Matrix2::new(4.0, 0.0, 0.0, 1.0));
        let innovation = f
            .innovation(&Position { r: 1.0 }, &Vector1::new(2.0))
            .unwrap();
        assert!((innovation.mahalanobis_sq - 4.0 / 5.0).abs() < 1e-15);
        f.update(&innovation);
        // S = 5, K = [4/5, 0], x = 4/5 · 2, P₁₁ = 4 − 16/5
        assert!((f.x[0] - 1.6).abs() < 1e-15);
        assert!((f.p[(0, 0)] - 0.8).abs() < 1e-15);
        assert!((f.p[(1, 1)] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn steady_state_gains_match_kalata() {
        let (q, r, dt) = (4.0_f64, 1e-4_f64, 0.01_f64);
        let (process, measurement) = (ConstantVelocity { q }, Position { r });
        let mut f = Ekf::new(Vector2::zeros(), Matrix2::identity());
        let mut gain = (0.0, 0.0);
        for _ in 0..5_000 {
            f.predict(&process, dt);
            let innovation = f.innovation(&measurement, &Vector1::new(0.0)).unwrap();
            let s = f.p[(0, 0)] + r;
            gain = (f.p[(0, 0)] / s, f.p[(1, 0)] / s);
            f.update(&innovation);
        }
        // Tracking index λ = σ_a dt² / σ_v; Kalata (1984).
        let lambda = q.sqrt() * dt * dt / r.sqrt();
        let root = (lambda * lambda + 8.0 * lambda).sqrt();
        let alpha = -(lambda * lambda + 8.0 * lambda - (lambda + 4.0) * root) / 8.0;
        let beta = (lambda * lambda + 4.0 * lambda - lambda * root) / 4.0;
        assert!((gain.0 - alpha).abs() < 1e-9, "α {} vs {alpha}", gain.0);
        assert!(
            (gain.1 * dt - beta).abs() < 1e-9,
            "β {} vs {beta}",
            gain.1 * dt
        );
    }
}
