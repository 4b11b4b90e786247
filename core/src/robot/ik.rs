//! Damped-least-squares inverse kinematics: for a frame's full pose, and for its
//! position and one axis with the roll about it left to the arm's redundancy.

use nalgebra::{
    DVector, Isometry3, Matrix3x2, Matrix5, Matrix5xX, Matrix6, Vector3, Vector5, Vector6,
};

use super::model::{Arm, Frame};

/// When damped least-squares IK stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkOptions {
    /// Stop when the position error is below this, m...
    pub position_tolerance: f64,
    /// ...and the orientation error below this, rad.
    pub orientation_tolerance: f64,
    /// Iterations at most.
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
    /// The joint positions, rad.
    pub q: DVector<f64>,
    /// The position error left, m.
    pub position_error: f64,
    /// The orientation error left, rad.
    pub orientation_error: f64,
    /// Iterations taken.
    pub iterations: usize,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "no joint configuration within the limits reaches the pose: {position_error:.4} m and \
     {orientation_error:.4} rad off after {iterations} iterations"
)]
/// IK found no joint configuration within the limits that reaches the pose.
pub struct IkFailed {
    /// The best configuration's position error, m.
    pub position_error: f64,
    /// Its orientation error, rad.
    pub orientation_error: f64,
    /// Iterations taken.
    pub iterations: usize,
    /// The best configuration found, rad.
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

    /// Joint angles, within the limits, that put `frame`'s origin at `point` with its z
    /// axis along `axis` (a unit vector), the roll about it free: of all such postures
    /// the one nearest `rest` (a local minimum of |q − rest|², reached from `seed`).
    /// Damped least squares on the five constrained directions, with the two left over
    /// (the roll and the elbow's self-motion) pulled towards `rest` in their null space.
    /// Being a minimum rather than wherever a path from the seed ended, the solution
    /// moves smoothly with the point and the axis, so neighbouring targets get
    /// neighbouring postures.
    pub fn inverse_kinematics_facing(
        &self,
        frame: &Frame,
        point: &Vector3<f64>,
        axis: &Vector3<f64>,
        rest: &[f64],
        seed: &[f64],
        options: &IkOptions,
    ) -> Result<IkSolution, IkFailed> {
        let n = self.dof();
        let mut q = DVector::from_column_slice(seed);
        let rest = DVector::from_column_slice(rest);
        let margin = options.limit_margin;
        self.clamp(&mut q, margin);
        let lambda2 = options.damping * options.damping;
        let (mut position_error, mut orientation_error) = (f64::NAN, f64::NAN);
        for iteration in 0..=options.max_iterations {
            let pose = self.pose(q.as_slice(), frame);
            let (error, basis) = facing_error(&pose, point, axis);
            position_error = error.fixed_rows::<3>(0).norm();
            orientation_error = error.fixed_rows::<2>(3).norm();
            let full = self.jacobian(q.as_slice(), frame);
            let mut jacobian = Matrix5xX::zeros(n);
            jacobian.rows_mut(0, 3).copy_from(&full.fixed_rows::<3>(0));
            jacobian
                .rows_mut(3, 2)
                .copy_from(&(basis.transpose() * full.fixed_rows::<3>(3)));
            let damping = lambda2 * (position_error + orientation_error).min(1.0);
            let gram: Matrix5<f64> = &jacobian * jacobian.transpose();
            let (Some(task), Some(exact)) = (
                (gram + Matrix5::identity() * damping).cholesky(),
                (gram + Matrix5::identity() * NULL_SPACE_REGULARISATION).cholesky(),
            ) else {
                break;
            };
            let mut step = jacobian.transpose() * task.solve(&error);
            // (I − J⁺J)(rest − q): the part of the way to rest that moves nothing constrained.
            let towards = &rest - &q;
            let null = &towards - jacobian.transpose() * exact.solve(&(&jacobian * &towards));
            step += null * NULL_SPACE_GAIN;
            let largest = step.amax();
            if largest > options.max_step {
                step *= options.max_step / largest;
            }
            let before = q.clone();
            q += step;
            self.clamp(&mut q, margin);
            let moved = (&q - before).amax();
            if position_error < options.position_tolerance
                && orientation_error < options.orientation_tolerance
                && moved < NULL_SPACE_TOLERANCE
            {
                return Ok(IkSolution {
                    q,
                    position_error,
                    orientation_error,
                    iterations: iteration,
                });
            }
        }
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

/// The share of the way to the rest posture the null-space pull takes per step.
const NULL_SPACE_GAIN: f64 = 0.5;

/// λ² of the null-space projector (I − Jᵀ(JJᵀ + λ²I)⁻¹J): small, only to keep it finite
/// at a singularity.
const NULL_SPACE_REGULARISATION: f64 = 1e-9;

/// A facing solve has settled when no joint moves more than this in a step, rad.
const NULL_SPACE_TOLERANCE: f64 = 1e-7;

/// [target − position; the rotation taking the frame's z axis onto `axis`, in two
/// directions across the z axis], and those two directions (as columns).
fn facing_error(
    current: &Isometry3<f64>,
    point: &Vector3<f64>,
    axis: &Vector3<f64>,
) -> (Vector5<f64>, Matrix3x2<f64>) {
    let dp = point - current.translation.vector;
    let z = current.rotation * Vector3::z();
    let u = z
        .cross(&Vector3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| z.cross(&Vector3::y()).normalize());
    let basis = Matrix3x2::from_columns(&[u, z.cross(&u)]);
    let cross = z.cross(axis);
    let angle = cross.norm().atan2(z.dot(axis));
    let rotation = match cross.try_normalize(1e-12) {
        Some(direction) => direction * angle,
        // Facing straight away, any turn across the axis will do; facing it, none.
        None if angle > 1.0 => u * angle,
        None => Vector3::zeros(),
    };
    let across = basis.transpose() * rotation;
    (Vector5::new(dp.x, dp.y, dp.z, across.x, across.y), basis)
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
