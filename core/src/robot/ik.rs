//! Damped-least-squares inverse kinematics for a frame's full pose.

use nalgebra::{DVector, Isometry3, Matrix6, Vector3, Vector6};

use super::model::{Arm, Frame};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOptions {
    /// Stop when the position error is below this, m...
    pub position_tolerance: f64,
    /// ...and the orientation error below this, rad.
    pub orientation_tolerance: f64,
    pub max_iterations: usize,
    /// λ of Δq = Jᵀ(JJᵀ + λ²I)⁻¹e: larger is steadier near singularities, slower.
    pub damping: f64,
    /// The largest joint step per iteration, rad.
    pub max_step: f64,
    /// Solutions keep this far inside every joint range, rad.
    pub limit_margin: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            position_tolerance: 1e-5,
            orientation_tolerance: 1e-5,
            max_iterations: 300,
            damping: 0.05,
            max_step: 0.2,
            limit_margin: 0.0,
        }
    }
}

/// Where IK ended.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSolution {
    pub q: DVector<f64>,
    pub position_error: f64,
    pub orientation_error: f64,
    pub iterations: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "no joint configuration within the limits reaches the pose: {position_error:.4} m and \
     {orientation_error:.4} rad off after {iterations} iterations"
)]
pub struct IkFailed {
    pub position_error: f64,
    pub orientation_error: f64,
    pub iterations: usize,
    pub best: DVector<f64>,
}

impl Arm {
    /// Joint angles, within the limits, that put `frame` at `target`, from `seed`.
    /// Written by hand: the Rust IK crates (k, …) bring their own URDF and math types,
    /// and damped least squares is twenty lines on nalgebra.
    pub fn inverse_kinematics(
        &self,
        frame: &Frame,
        target: &Isometry3<f64>,
        seed: &[f64],
        options: &IkOptions,
    ) -> Result<IkSolution, IkFailed> {
        let mut q = DVector::from_column_slice(seed);
        let margin = options.limit_margin;
        self.clamp(&mut q, margin);
        let lambda2 = options.damping * options.damping;
        let mut error = pose_error(&self.pose(q.as_slice(), frame), target);
        for iteration in 0..=options.max_iterations {
            let (position_error, orientation_error) = norms(&error);
            if position_error < options.position_tolerance
                && orientation_error < options.orientation_tolerance
            {
                return Ok(IkSolution {
                    q,
                    position_error,
                    orientation_error,
                    iterations: iteration,
                });
            }
            if iteration == options.max_iterations {
                break;
            }
            let mut jacobian = self.jacobian(q.as_slice(), frame);
            // Damping fades as the error does, so the last steps are Gauss–Newton.
            let damping = lambda2 * (position_error + orientation_error).min(1.0);
            let Some(mut step) = dls_step(&jacobian, &error, damping) else {
                break;
            };
            // A joint held at a limit that the step pushes further takes no part: the
            // others make up for it, instead of the clamp eating the step.
            let mut blocked = false;
            for (i, joint) in self.joints.iter().enumerate() {
                if (q[i] <= joint.lower + margin && step[i] < 0.0)
                    || (q[i] >= joint.upper - margin && step[i] > 0.0)
                {
                    jacobian.column_mut(i).fill(0.0);
                    blocked = true;
                }
            }
            if blocked {
                let Some(free) = dls_step(&jacobian, &error, damping) else {
                    break;
                };
                step = free;
            }
            let largest = step.amax();
            if largest > options.max_step {
                step *= options.max_step / largest;
            }
            q += step;
            self.clamp(&mut q, margin);
            error = pose_error(&self.pose(q.as_slice(), frame), target);
        }
        let (position_error, orientation_error) = norms(&error);
        Err(IkFailed {
            position_error,
            orientation_error,
            iterations: options.max_iterations,
            best: q,
        })
    }

    fn clamp(&self, q: &mut DVector<f64>, margin: f64) {
        for (value, joint) in q.iter_mut().zip(&self.joints) {
            *value = value.clamp(joint.lower + margin, joint.upper - margin);
        }
    }
}

/// Δq = Jᵀ(JJᵀ + λ²I)⁻¹e.
fn dls_step(
    jacobian: &nalgebra::Matrix6xX<f64>,
    error: &Vector6<f64>,
    damping: f64,
) -> Option<DVector<f64>> {
    let gram: Matrix6<f64> = jacobian * jacobian.transpose() + Matrix6::identity() * damping;
    let cholesky = gram.cholesky()?;
    Some(jacobian.transpose() * cholesky.solve(error))
}

/// [target position − position; rotation vector of target·currentᵀ], in the root frame.
fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp: Vector3<f64> = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn norms(error: &Vector6<f64>) -> (f64, f64) {
    (
        error.fixed_rows::<3>(0).norm(),
        error.fixed_rows::<3>(3).norm(),
    )
}
