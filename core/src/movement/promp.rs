//! Probabilistic movement primitives (thesis ch. 2.3.2): a Gaussian over the basis
//! weights of every joint, learnt from demonstrations, evaluated at any phase, and
//! time-scaled to any duration.

use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::basis::{BasisValues, GaussianBasis};
use super::demonstration::{Demonstration, DemonstrationError, check_consistent};

/// A joint's name and range, carried by the model so that via points can be checked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointRange {
    /// The joint's name in the URDF.
    pub name: String,
    /// Its lower limit, rad.
    pub lower: f64,
    /// Its upper limit, rad.
    pub upper: f64,
}

/// A probabilistic movement primitive (Paraschos et al. 2013, eq. 2.29-2.32): a Gaussian
/// over the weights of every joint's basis functions, fitted on demonstrations, conditioned
/// on via points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProMp {
    /// The basis functions over the phase.
    pub basis: GaussianBasis,
    /// The joints, in the weights' order, with their ranges.
    pub joints: Vec<JointRange>,
    /// μ_w = [w₁; …; w_d], joint-major.
    pub mean: DVector<f64>,
    /// Σ_w with the cross-joint blocks.
    pub covariance: DMatrix<f64>,
    /// The demonstrations' mean duration, s.
    pub duration: f64,
    /// The phase of the hit in the demonstrations, when known.
    #[serde(default)]
    pub hit_phase: Option<f64>,
}

/// How a ProMP is fitted on demonstrations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitOptions {
    /// Basis functions per joint.
    pub basis_count: usize,
    /// λ of the per-demonstration ridge regression, relative to the mean diagonal of ΦᵀΦ.
    pub ridge: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            basis_count: 20,
            ridge: 1e-8,
        }
    }
}

/// Why a ProMP could not be fitted, conditioned or used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProMpError {
    /// A demonstration could not be read.
    #[error(transparent)]
    Demonstration(#[from] DemonstrationError),
    /// The demonstrations' joints are not the ranges'.
    #[error("the demonstrations have {demos} joints but {ranges} joint ranges were given")]
    JointRanges {
        /// Joints of the demonstrations.
        demos: usize,
        /// Joint ranges given.
        ranges: usize,
    },
    /// A demonstration has fewer samples than basis functions.
    #[error("{file}: {samples} samples cannot fit {bases} bases")]
    TooShort {
        /// The demonstration's file.
        file: String,
        /// Its samples.
        samples: usize,
        /// Basis functions to fit.
        bases: usize,
    },
    /// A via point outside a joint's range.
    #[error("the via point puts joint {joint} at {value:.4}, outside its range [{lower}, {upper}]")]
    OutOfRange {
        /// The joint.
        joint: String,
        /// The via point's value, rad.
        value: f64,
        /// The joint's lower limit, rad.
        lower: f64,
        /// Its upper limit, rad.
        upper: f64,
    },
    /// A value that must be finite and positive is not.
    #[error("{what} must be finite and positive, got {value}")]
    NotPositive {
        /// Which value.
        what: &'static str,
        /// What it was.
        value: f64,
    },
    /// A via point of another number of joints.
    #[error("the via point has {got} values per q and q̇, the model {expected} joints")]
    WrongLength {
        /// Its values per q and q̇.
        got: usize,
        /// The model's joints.
        expected: usize,
    },
    /// A linear solve failed: which.
    #[error("{0}")]
    Numerical(&'static str),
    #[error(
        "{file}: joint {joint} reaches {value:.3} rad at t = {t} s, outside its range [{lower}, {upper}] by more than {DEMO_TOLERANCE} rad"
    )]
    /// A demonstration leaves a joint's range by more than 0.05 rad (a measured one
    /// overshoots a hair; more is a wrong file).
    DemonstrationOutOfRange {
        /// The demonstration's file.
        file: String,
        /// The joint.
        joint: String,
        /// When, s.
        t: f64,
        /// Its value then, rad.
        value: f64,
        /// The joint's lower limit, rad.
        lower: f64,
        /// Its upper limit, rad.
        upper: f64,
    },
    /// The fitted model's values are not valid.
    #[error("the fitted model is not usable: {0}")]
    Invalid(#[from] crate::check::Invalid),
}

/// How far a demonstration may leave a joint's range (a measured one overshoots a hair).
pub(crate) const DEMO_TOLERANCE: f64 = 0.05;

impl crate::check::Validate for ProMp {
    fn validate(&self) -> crate::check::Checked {
        use crate::check::{self, Invalid};
        self.basis.validate().map_err(|e| e.within("basis"))?;
        let (dof, n) = (self.joints.len(), self.basis.len());
        if dof == 0 {
            return Err(Invalid::new("joints", "[]", "must name at least one joint"));
        }
        for (j, joint) in self.joints.iter().enumerate() {
            check::ordered(
                &format!("joints[{j}] range"),
                [joint.lower, joint.upper],
                -100.0..=100.0,
                "rad",
            )?;
        }
        check::count("mean", self.mean.len(), dof * n, "weights (joints × bases)")?;
        check::all_finite("mean", self.mean.as_slice())?;
        let (rows, cols) = self.covariance.shape();
        if rows != dof * n || cols != dof * n {
            return Err(Invalid::new(
                "covariance",
                format!("{rows} × {cols}"),
                format!("must be {0} × {0} (joints × bases)", dof * n),
            ));
        }
        check::all_finite("covariance", self.covariance.as_slice())?;
        if (0..dof * n).any(|i| self.covariance[(i, i)] < 0.0) {
            return Err(Invalid::new(
                "covariance",
                "a negative variance",
                "must be positive semi-definite",
            ));
        }
        check::positive("duration", self.duration, 100.0, "s")?;
        if let Some(z) = self.hit_phase
            && !(z > 0.0 && z < 1.0)
        {
            return Err(Invalid::new("hit_phase", z, "must be inside (0, 1)"));
        }
        Ok(())
    }
}

/// The distribution of the joint state at one time (eq. 2.32), Σ_y = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct StateDistribution {
    /// The mean joint positions, rad.
    pub q: DVector<f64>,
    /// The mean joint velocities, rad/s.
    pub qd: DVector<f64>,
    /// The mean joint accelerations, rad/s².
    pub qdd: DVector<f64>,
    /// Covariance of [q; q̇; q̈].
    pub covariance: DMatrix<f64>,
}

impl ProMp {
    /// μ_w and Σ_w (eq. 2.33) from per-demonstration ridge regressions on the phase
    /// z = (t − t₀)/duration, with `joints` the ranges via points must respect.
    /// Positions only are regressed: the velocities then follow from the bases'
    /// derivatives exactly, where finite differences of the samples would add noise.
    pub fn fit(
        demos: &[Demonstration],
        joints: Vec<JointRange>,
        options: &FitOptions,
    ) -> Result<Self, ProMpError> {
        let dof = check_consistent(demos)?;
        if joints.len() != dof {
            return Err(ProMpError::JointRanges {
                demos: dof,
                ranges: joints.len(),
            });
        }
        for demo in demos {
            check_in_range(demo, &joints)?;
        }
        let basis = GaussianBasis::new(options.basis_count);
        let weights = demos
            .iter()
            .map(|demo| regress(&basis, demo, options.ridge))
            .collect::<Result<Vec<_>, _>>()?;
        let n = basis.len();
        let count = weights.len() as f64;
        let mean = weights
            .iter()
            .fold(DVector::zeros(dof * n), |acc, w| acc + w)
            / count;
        let mut covariance = DMatrix::zeros(dof * n, dof * n);
        for w in &weights {
            let d = w - &mean;
            covariance.ger(1.0 / count, &d, &d, 1.0);
        }
        // Fewer demonstrations than weights leave Σ_w singular. A jitter of 1e-6 of the
        // largest variance (a thousandth of its spread) keeps it positive definite and
        // well enough conditioned that a via point is met to 1e-9 even from 9 demos.
        let jitter = 1e-6 * covariance.diagonal().max().max(1e-12);
        for i in 0..dof * n {
            covariance[(i, i)] += jitter;
        }
        let duration = demos.iter().map(Demonstration::duration).sum::<f64>() / count;
        let model = Self {
            basis,
            joints,
            mean,
            covariance,
            duration,
            hit_phase: None,
        };
        crate::check::Validate::validate(&model)?;
        Ok(model)
    }

    /// A model from its JSON (as `rally promp fit` writes it), checked: unknown fields
    /// refused, sizes that fit together, finite values.
    pub fn from_json(text: &str) -> Result<Self, crate::check::ConfigError> {
        let model: Self =
            serde_json::from_str(text).map_err(|e| crate::check::ConfigError::Syntax {
                line: e.line(),
                message: e.to_string(),
            })?;
        crate::check::Validate::validate(&model)?;
        Ok(model)
    }

    /// The demonstrations' hit phase, or `default` when it is not known.
    pub fn hit_phase_or(&self, default: f64) -> f64 {
        self.hit_phase.unwrap_or(default)
    }

    /// Joints of the primitive.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Basis functions per joint.
    pub fn basis_count(&self) -> usize {
        self.basis.len()
    }

    /// The mean and covariance of [q; q̇; q̈] at phase z of a movement lasting `duration`.
    pub fn distribution(&self, z: f64, duration: f64) -> StateDistribution {
        let psi = self.observation_matrix(z, duration);
        let mean = &psi * &self.mean;
        let dof = self.dof();
        StateDistribution {
            q: mean.rows(0, dof).into_owned(),
            qd: mean.rows(dof, dof).into_owned(),
            qdd: mean.rows(2 * dof, dof).into_owned(),
            covariance: &psi * &self.covariance * psi.transpose(),
        }
    }

    /// Ψ_z: the 3d × dn map from weights to [q; q̇; q̈] at phase z.
    pub fn observation_matrix(&self, z: f64, duration: f64) -> DMatrix<f64> {
        let (dof, n) = (self.dof(), self.basis_count());
        let mut values = BasisValues::new(n);
        self.basis.evaluate(z, &mut values);
        let mut psi = DMatrix::zeros(3 * dof, dof * n);
        for j in 0..dof {
            for i in 0..n {
                psi[(j, j * n + i)] = values.phi[i];
                psi[(dof + j, j * n + i)] = values.dphi[i] / duration;
                psi[(2 * dof + j, j * n + i)] = values.ddphi[i] / (duration * duration);
            }
        }
        psi
    }

    /// Weights drawn from N(μ_w, Σ_w).
    pub fn sample_weights(&self, rng: &mut impl Rng) -> Result<DVector<f64>, ProMpError> {
        let cholesky = self
            .covariance
            .clone()
            .cholesky()
            .ok_or(ProMpError::Numerical("Σ_w is not positive definite"))?;
        let z = DVector::from_fn(self.mean.len(), |_, _| StandardNormal.sample(rng));
        Ok(&self.mean + cholesky.l() * z)
    }

    /// The trajectory of `weights` played over `duration` seconds.
    pub fn trajectory(&self, weights: &DVector<f64>, duration: f64) -> Trajectory {
        Trajectory::new(self.basis.clone(), self.dof(), weights.as_slice(), duration)
    }
}

/// One weight vector played over a duration: setpoints at any time, no allocation.
#[derive(Clone, Debug)]
pub struct Trajectory {
    basis: GaussianBasis,
    dof: usize,
    weights: Vec<f64>,
    duration: f64,
    values: BasisValues,
}

impl Trajectory {
    /// The trajectory of `weights` (joint-major, `basis.len()` per joint) over `duration`
    /// s.
    pub fn new(basis: GaussianBasis, dof: usize, weights: &[f64], duration: f64) -> Self {
        let values = BasisValues::new(basis.len());
        Self {
            basis,
            dof,
            weights: weights.to_vec(),
            duration,
            values,
        }
    }

    /// Its duration, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Its weights, joint-major.
    pub fn weights(&self) -> &[f64] {
        &self.weights
    }

    /// Replaces the weights (same length) and duration, keeping the buffers.
    pub fn set(&mut self, weights: &[f64], duration: f64) {
        self.weights.copy_from_slice(weights);
        self.duration = duration;
    }

    /// q, q̇, q̈ at time t ∈ [0, duration] (clamped) into the three slices.
    pub fn setpoint(&mut self, t: f64, q: &mut [f64], qd: &mut [f64], qdd: &mut [f64]) {
        let z = (t / self.duration).clamp(0.0, 1.0);
        self.basis.evaluate(z, &mut self.values);
        let n = self.basis.len();
        let (rate, rate2) = (1.0 / self.duration, 1.0 / (self.duration * self.duration));
        for j in 0..self.dof {
            let w = &self.weights[j * n..(j + 1) * n];
            let (mut p, mut v, mut a) = (0.0, 0.0, 0.0);
            for (i, w) in w.iter().enumerate() {
                p += self.values.phi[i] * w;
                v += self.values.dphi[i] * w;
                a += self.values.ddphi[i] * w;
            }
            q[j] = p;
            qd[j] = v * rate;
            qdd[j] = a * rate2;
        }
    }
}

/// Every sample of `demo` within its joint's range (give or take DEMO_TOLERANCE).
fn check_in_range(demo: &Demonstration, joints: &[JointRange]) -> Result<(), ProMpError> {
    for (j, range) in joints.iter().enumerate() {
        for (k, value) in demo.positions.row(j).iter().enumerate() {
            if *value < range.lower - DEMO_TOLERANCE || *value > range.upper + DEMO_TOLERANCE {
                return Err(ProMpError::DemonstrationOutOfRange {
                    file: demo.source.clone(),
                    joint: range.name.clone(),
                    t: demo.times[k],
                    value: *value,
                    lower: range.lower,
                    upper: range.upper,
                });
            }
        }
    }
    Ok(())
}

/// One demonstration's weights: the ridge regression of its positions on the bases over
/// its phase, the ridge `ridge` × the Gram matrix's mean diagonal, stacked joint-major.
fn regress(
    basis: &GaussianBasis,
    demo: &Demonstration,
    ridge: f64,
) -> Result<DVector<f64>, ProMpError> {
    let n = basis.len();
    if demo.times.len() < n {
        return Err(ProMpError::TooShort {
            file: demo.source.clone(),
            samples: demo.times.len(),
            bases: n,
        });
    }
    let mut values = BasisValues::new(n);
    let mut phi = DMatrix::zeros(demo.times.len(), n);
    for (k, z) in demo.phases().enumerate() {
        basis.evaluate(z, &mut values);
        for i in 0..n {
            phi[(k, i)] = values.phi[i];
        }
    }
    let mut gram = phi.transpose() * &phi;
    let lambda = ridge * gram.trace() / n as f64;
    for i in 0..n {
        gram[(i, i)] += lambda;
    }
    let rhs = phi.transpose() * demo.positions.transpose(); // n × dof
    let solution = gram
        .cholesky()
        .ok_or(ProMpError::Numerical(
            "the regression's normal matrix is singular",
        ))?
        .solve(&rhs);
    // Joint-major stacking: column j of the n × dof solution is w_j.
    Ok(DVector::from_column_slice(solution.as_slice()))
}
