//! θ → ρ: the policy's output squashed into ±3σ of the ProMP at the hit (eqs. 5.6–5.7),
//! so a via point never leaves what the demonstrations cover.

use crate::movement::ViaPointConditioner;

/// ρ_min and ρ_max for ρ = [q; q̇] at the via point, for one duration.
#[derive(Clone, Debug, PartialEq)]
pub struct MetaParameterBounds {
    pub min: Vec<f64>,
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

    /// The ±`width`σ interval (the thesis takes 3) of `conditioner`'s ProMP at its phase
    /// for a movement of `duration`, positions kept inside the joint ranges, without
    /// allocating.
    pub fn update(&mut self, conditioner: &ViaPointConditioner, duration: f64, width: f64) {
        let dof = conditioner.dof();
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

/// ρ = (ρ_max − ρ_min)/(1 + e^(−θ)) + ρ_min, per component (eq. 5.7).
pub fn meta_parameters(theta: &[f64], bounds: &MetaParameterBounds, rho: &mut [f64]) {
    for (i, r) in rho.iter_mut().enumerate() {
        let sigmoid = 1.0 / (1.0 + (-theta[i]).exp());
        *r = (bounds.max[i] - bounds.min[i]) * sigmoid + bounds.min[i];
    }
}
