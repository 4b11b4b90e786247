//! Conditioning a ProMP on a via point [q; q̇] at phase z (thesis eqs. 2.34–2.35):
//! L = Σ_wΨᵀ(Σ_y + ΨΣ_wΨᵀ)⁻¹, μ ← μ + L(y − Ψμ), Σ ← Σ − LΨΣ_w.
//!
//! The commit conditions at one phase (the hit's) for a new duration T each ball, so
//! everything but T is precomputed: with Ψ = [Ψ_q; Ψ_z/T] (Ψ_z the phase derivative),
//! Σ_wΨᵀ = [A_q, A_z/T] and ΨΣ_wΨᵀ has blocks S_qq, S_qz/T, S_zz/T². What is left per
//! call is a 2d × 2d Cholesky solve and a dn × 2d product, without allocation.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use super::basis::BasisValues;
use super::promp::{JointRange, ProMp, ProMpError};

/// A ProMP's conditioning on a via point at one phase, precomputed (module docs).
///
/// Conditioned without noise, the mean trajectory passes exactly through the via point
/// — here the shipped ProMP, moved one standard deviation off its mean at the hit:
///
/// ```
/// use nalgebra::DVector;
/// use rally_core::movement::{ProMp, ViaPointConditioner};
///
/// let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../config/promp.json");
/// let promp = ProMp::from_json(&std::fs::read_to_string(file).unwrap()).unwrap();
/// let (dof, duration) = (promp.dof(), 0.9);
/// let phase = promp.hit_phase_or(0.5);
/// let mut conditioner = ViaPointConditioner::new(&promp, phase);
///
/// let (mut q, mut sd_q, mut qd, mut sd_qd) =
///     (vec![0.0; dof], vec![0.0; dof], vec![0.0; dof], vec![0.0; dof]);
/// conditioner.prior(duration, &mut q, &mut sd_q, &mut qd, &mut sd_qd);
/// q[1] += sd_q[1];
/// qd[3] -= sd_qd[3];
///
/// let mut weights = vec![0.0; promp.mean.len()];
/// conditioner.condition_mean(&q, &qd, duration, 0.0, &mut weights).unwrap();
/// let mut stroke = promp.trajectory(&DVector::from_vec(weights), duration);
/// let (mut at_q, mut at_qd, mut at_qdd) = (vec![0.0; dof], vec![0.0; dof], vec![0.0; dof]);
/// stroke.setpoint(phase * duration, &mut at_q, &mut at_qd, &mut at_qdd);
/// for j in 0..dof {
///     assert!((at_q[j] - q[j]).abs() < 1e-8, "q{j}: {} against {}", at_q[j], q[j]);
///     assert!((at_qd[j] - qd[j]).abs() < 1e-6, "q̇{j}: {} against {}", at_qd[j], qd[j]);
/// }
/// ```
#[derive(Clone, Debug)]
pub struct ViaPointConditioner {
    phase: f64,
    joints: Vec<JointRange>,
    mean: DVector<f64>,
    /// Σ_wΨ_qᵀ and Σ_wΨ_zᵀ, dn × d.
    a_q: DMatrix<f64>,
    a_z: DMatrix<f64>,
    s_qq: DMatrix<f64>,
    s_qz: DMatrix<f64>,
    s_zz: DMatrix<f64>,
    /// Ψ_q μ and Ψ_z μ.
    m_q: DVector<f64>,
    m_z: DVector<f64>,
    // Scratch for one call.
    s: DMatrix<f64>,
    r: DVector<f64>,
}

impl ViaPointConditioner {
    /// Precomputes the conditioning of `promp` at phase `phase`.
    pub fn new(promp: &ProMp, phase: f64) -> Self {
        let (dof, n) = (promp.dof(), promp.basis_count());
        let mut values = BasisValues::new(n);
        promp.basis.evaluate(phase, &mut values);
        let (mut psi_q_t, mut psi_z_t) =
            (DMatrix::zeros(dof * n, dof), DMatrix::zeros(dof * n, dof));
        for j in 0..dof {
            for i in 0..n {
                psi_q_t[(j * n + i, j)] = values.phi[i];
                psi_z_t[(j * n + i, j)] = values.dphi[i];
            }
        }
        let a_q = &promp.covariance * &psi_q_t;
        let a_z = &promp.covariance * &psi_z_t;
        Self {
            phase,
            joints: promp.joints.clone(),
            mean: promp.mean.clone(),
            s_qq: psi_q_t.transpose() * &a_q,
            s_qz: psi_q_t.transpose() * &a_z,
            s_zz: psi_z_t.transpose() * &a_z,
            m_q: psi_q_t.transpose() * &promp.mean,
            m_z: psi_z_t.transpose() * &promp.mean,
            a_q,
            a_z,
            s: DMatrix::zeros(2 * dof, 2 * dof),
            r: DVector::zeros(2 * dof),
        }
    }

    /// The phase of the via point, z ∈ [0, 1].
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Joints of the ProMP conditioned.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The joints' names and ranges via points are checked against.
    pub fn joints(&self) -> &[JointRange] {
        &self.joints
    }

    /// The unconditioned ProMP at the via point for a movement of `duration`: mean and
    /// standard deviation of q and of q̇ (eq. 2.32), into the four slices.
    pub fn prior(
        &self,
        duration: f64,
        mean_q: &mut [f64],
        sd_q: &mut [f64],
        mean_qd: &mut [f64],
        sd_qd: &mut [f64],
    ) {
        let rate = 1.0 / duration;
        for j in 0..self.joints.len() {
            mean_q[j] = self.m_q[j];
            sd_q[j] = self.s_qq[(j, j)].max(0.0).sqrt();
            mean_qd[j] = self.m_z[j] * rate;
            sd_qd[j] = self.s_zz[(j, j)].max(0.0).sqrt() * rate;
        }
    }

    /// The conditioned mean weights into `out` for via point (q, q̇) at time
    /// phase·`duration`, with observation noise of standard deviation `noise` on every
    /// value (0: pass exactly through it). No allocation unless it fails.
    pub fn condition_mean(
        &mut self,
        q: &[f64],
        qd: &[f64],
        duration: f64,
        noise: f64,
        out: &mut [f64],
    ) -> Result<(), ProMpError> {
        self.factorise(q, qd, duration, noise)?;
        let dof = self.joints.len();
        let cholesky = self.take_cholesky()?;
        cholesky.solve_mut(&mut self.r);
        self.s = cholesky.unpack();
        // out = μ + A_q x_q + A_z x_z / T.
        out.copy_from_slice(self.mean.as_slice());
        let mut out = nalgebra::DVectorViewMut::from_slice(out, self.mean.len());
        out.gemv(1.0, &self.a_q, &self.r.rows(0, dof), 1.0);
        out.gemv(1.0 / duration, &self.a_z, &self.r.rows(dof, dof), 1.0);
        Ok(())
    }

    /// The conditioned ProMP, mean and covariance, kept symmetric positive definite.
    pub fn condition(
        &mut self,
        promp: &ProMp,
        q: &[f64],
        qd: &[f64],
        duration: f64,
        noise: f64,
    ) -> Result<ProMp, ProMpError> {
        let mut mean = DVector::zeros(self.mean.len());
        self.condition_mean(q, qd, duration, noise, mean.as_mut_slice())?;
        self.factorise(q, qd, duration, noise)?;
        let dof = self.joints.len();
        let mut a = DMatrix::zeros(self.mean.len(), 2 * dof);
        a.columns_mut(0, dof).copy_from(&self.a_q);
        a.columns_mut(dof, dof).copy_from(&(&self.a_z / duration));
        let cholesky = self.take_cholesky()?;
        let b = cholesky.solve(&a.transpose());
        self.s = cholesky.unpack();
        let mut covariance = &promp.covariance - &a * b;
        // The subtraction loses symmetry to rounding and, with no noise, leaves exactly
        // 2d directions at zero variance: symmetrise and add a relative jitter.
        let jitter = 1e-10 * covariance.diagonal().max().max(1e-300);
        let size = covariance.nrows();
        for i in 0..size {
            for j in 0..i {
                let v = 0.5 * (covariance[(i, j)] + covariance[(j, i)]);
                covariance[(i, j)] = v;
                covariance[(j, i)] = v;
            }
            covariance[(i, i)] = covariance[(i, i)].max(0.0) + jitter;
        }
        Ok(ProMp {
            basis: promp.basis.clone(),
            joints: promp.joints.clone(),
            mean,
            covariance,
            duration,
            hit_phase: promp.hit_phase,
        })
    }

    /// Checks the via point and fills S and r.
    fn factorise(
        &mut self,
        q: &[f64],
        qd: &[f64],
        duration: f64,
        noise: f64,
    ) -> Result<(), ProMpError> {
        let dof = self.joints.len();
        if q.len() != dof || qd.len() != dof {
            return Err(ProMpError::WrongLength {
                got: q.len().max(qd.len()),
                expected: dof,
            });
        }
        if !(duration > 0.0 && duration.is_finite()) {
            return Err(ProMpError::NotPositive {
                what: "the duration",
                value: duration,
            });
        }
        if !(noise >= 0.0 && noise.is_finite()) {
            return Err(ProMpError::NotPositive {
                what: "the observation noise",
                value: noise,
            });
        }
        for (j, joint) in self.joints.iter().enumerate() {
            if !(q[j] >= joint.lower && q[j] <= joint.upper) {
                return Err(ProMpError::OutOfRange {
                    joint: joint.name.clone(),
                    value: q[j],
                    lower: joint.lower,
                    upper: joint.upper,
                });
            }
            if !qd[j].is_finite() {
                return Err(ProMpError::NotPositive {
                    what: "every q̇ (finite)",
                    value: qd[j],
                });
            }
        }
        let rate = 1.0 / duration;
        let variance = noise * noise;
        for i in 0..dof {
            for j in 0..dof {
                self.s[(i, j)] = self.s_qq[(i, j)];
                self.s[(i, dof + j)] = self.s_qz[(i, j)] * rate;
                self.s[(dof + j, i)] = self.s_qz[(i, j)] * rate;
                self.s[(dof + i, dof + j)] = self.s_zz[(i, j)] * rate * rate;
            }
            self.s[(i, i)] += variance;
            self.s[(dof + i, dof + i)] += variance;
            self.r[i] = q[i] - self.m_q[i];
            self.r[dof + i] = qd[i] - self.m_z[i] * rate;
        }
        Ok(())
    }

    /// Factorises S in place (the buffer moves into the factor and back).
    fn take_cholesky(&mut self) -> Result<Cholesky<f64, Dyn>, ProMpError> {
        let size = self.s.nrows();
        let s = std::mem::replace(&mut self.s, DMatrix::zeros(0, 0));
        Cholesky::new(s).ok_or_else(|| {
            self.s = DMatrix::zeros(size, size);
            ProMpError::Numerical("ΨΣ_wΨᵀ + Σ_y is not positive definite")
        })
    }
}
