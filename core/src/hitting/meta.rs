//! θ → ρ: the policy's output squashed into ±`WIDTH` σ of the ProMP at the hit
//! (eqs. 5.6–5.7), so a via point never leaves what the demonstrations cover.

use crate::movement::ViaPointConditioner;

/// ρ_min and ρ_max for ρ = [q; q̇] at the via point, for one duration.
#[derive(Clone, Debug, PartialEq)]
pub struct MetaParameterBounds {
    /// ρ_min, per component.
    pub min: Vec<f64>,
    /// ρ_max, per component.
    pub max: Vec<f64>,
    mean_q: Vec<f64>,
    sd_q: Vec<f64>,
    mean_qd: Vec<f64>,
    sd_qd: Vec<f64>,
}

impl MetaParameterBounds {
    /// Buffers for a ProMP of `dof` joints (allocated once).
    pub fn new(dof: usize) -> Self {
        Self {
            min: vec![0.0; 2 * dof],
            max: vec![0.0; 2 * dof],
            mean_q: vec![0.0; dof],
            sd_q: vec![0.0; dof],
            mean_qd: vec![0.0; dof],
            sd_qd: vec![0.0; dof],
        }
    }

    /// The ProMP's mean joint angles at the via point, as of the last update.
    pub fn mean_q(&self) -> &[f64] {
        &self.mean_q
    }

    /// The ±`WIDTH` σ interval of `conditioner`'s ProMP at its phase for a movement of
    /// `duration`, positions kept inside the joint ranges, without allocating.
    pub fn update(&mut self, conditioner: &ViaPointConditioner, duration: f64) {
        let (dof, width) = (conditioner.dof(), super::WIDTH);
        conditioner.prior(
            duration,
            &mut self.mean_q,
            &mut self.sd_q,
            &mut self.mean_qd,
            &mut self.sd_qd,
        );
        for (j, joint) in conditioner.joints().iter().enumerate().take(dof) {
            self.min[j] = (self.mean_q[j] - width * self.sd_q[j]).max(joint.lower);
            self.max[j] = (self.mean_q[j] + width * self.sd_q[j]).min(joint.upper);
            self.min[dof + j] = self.mean_qd[j] - width * self.sd_qd[j];
            self.max[dof + j] = self.mean_qd[j] + width * self.sd_qd[j];
        }
    }
}

/// θ for ρ: eq. 5.7 inverted, θ = ln(u / (1 − u)) with u = (ρ − ρ_min)/(ρ_max − ρ_min),
/// u kept within [10⁻³, 1 − 10⁻³] so that a ρ at or beyond an edge gets a finite θ.
pub fn meta_parameters_inverse(rho: &[f64], bounds: &MetaParameterBounds, theta: &mut [f64]) {
    for (i, t) in theta.iter_mut().enumerate() {
        let span = bounds.max[i] - bounds.min[i];
        let u = if span > 0.0 {
            ((rho[i] - bounds.min[i]) / span).clamp(1e-3, 1.0 - 1e-3)
        } else {
            0.5
        };
        *t = (u / (1.0 - u)).ln();
    }
}

/// ρ = (ρ_max − ρ_min)/(1 + e^(−θ)) + ρ_min, per component (eq. 5.7).
pub fn meta_parameters(theta: &[f64], bounds: &MetaParameterBounds, rho: &mut [f64]) {
    for (i, r) in rho.iter_mut().enumerate() {
        let sigmoid = 1.0 / (1.0 + (-theta[i]).exp());
        *r = (bounds.max[i] - bounds.min[i]) * sigmoid + bounds.min[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// θ → ρ → θ is the identity inside the bounds.
    #[test]
    fn the_inverse_undoes_equation_5_7() {
        let mut bounds = MetaParameterBounds::new(1);
        bounds.min.copy_from_slice(&[-1.0, 2.0]);
        bounds.max.copy_from_slice(&[3.0, 2.5]);
        let theta = [0.7, -2.0];
        let (mut rho, mut back) = ([0.0; 2], [0.0; 2]);
        meta_parameters(&theta, &bounds, &mut rho);
        meta_parameters_inverse(&rho, &bounds, &mut back);
        assert!((back[0] - theta[0]).abs() < 1e-9 && (back[1] - theta[1]).abs() < 1e-9);
        meta_parameters_inverse(&[5.0, 0.0], &bounds, &mut back);
        assert!(
            (back[0] - (999.0f64).ln()).abs() < 1e-9 && (back[1] + (999.0f64).ln()).abs() < 1e-9
        );
    }
}
