//! Adam (Kingma & Ba; thesis eqs. 2.8–2.11), as gradient *ascent*. Written out here: it
//! is a dozen lines on nalgebra vectors, and the ML crates that have it bring their own
//! tensor types.

use nalgebra::DVector;

/// Adam (Kingma & Ba 2015): gradient steps scaled by running moments, for PPO's epochs.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    /// The step size α.
    pub learning_rate: f64,
    /// β₁, the first moment's decay.
    pub beta1: f64,
    /// β₂, the second moment's decay.
    pub beta2: f64,
    /// ε, against a zero second moment.
    pub epsilon: f64,
    m: DVector<f64>,
    v: DVector<f64>,
    t: i32,
}

impl Adam {
    /// Adam of step size `learning_rate` with the paper's β₁, β₂ and ε.
    pub fn new(learning_rate: f64) -> Self {
        Self {
            learning_rate,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            m: DVector::zeros(0),
            v: DVector::zeros(0),
            t: 0,
        }
    }

    /// The step to add to the parameters for `gradient` (of the objective to maximise).
    pub fn step(&mut self, gradient: &DVector<f64>) -> DVector<f64> {
        if self.m.len() != gradient.len() {
            self.m = DVector::zeros(gradient.len());
            self.v = DVector::zeros(gradient.len());
            self.t = 0;
        }
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        self.m = b1 * &self.m + (1.0 - b1) * gradient;
        self.v = b2 * &self.v + (1.0 - b2) * gradient.component_mul(gradient);
        let m_hat = 1.0 / (1.0 - b1.powi(self.t));
        let v_hat = 1.0 / (1.0 - b2.powi(self.t));
        self.m.zip_map(&self.v, |m, v| {
            self.learning_rate * m * m_hat / ((v * v_hat).sqrt() + self.epsilon)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_step_is_the_learning_rate_along_the_gradient_sign() {
        // After bias correction m̂ = g and v̂ = g², so the step is α·g/|g|.
        let mut adam = Adam::new(0.01);
        let step = adam.step(&DVector::from_row_slice(&[3.0, -0.2]));
        assert!((step[0] - 0.01).abs() < 1e-9 && (step[1] + 0.01).abs() < 1e-9);
    }

    #[test]
    fn climbs_a_concave_quadratic_to_its_top() {
        let mut adam = Adam::new(0.05);
        let mut x = DVector::from_row_slice(&[4.0, -3.0]);
        let top = DVector::from_row_slice(&[1.0, 2.0]);
        for _ in 0..3000 {
            let gradient = -(&x - &top);
            x += adam.step(&gradient);
        }
        assert!((&x - &top).norm() < 1e-3);
    }
}
