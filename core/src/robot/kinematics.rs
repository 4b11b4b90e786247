//! Forward kinematics and the geometric Jacobian of an [`Arm`].

use nalgebra::{Isometry3, Matrix6xX, UnitQuaternion, Vector3, Vector6};

use super::model::{Arm, Frame};

impl Arm {
    /// The root-frame pose of every joint's frame (after its rotation) into `out`.
    pub fn joint_poses(&self, q: &[f64], out: &mut [Isometry3<f64>]) {
        debug_assert_eq!(q.len(), self.dof());
        let mut pose = Isometry3::identity();
        for ((joint, angle), slot) in self.joints.iter().zip(q).zip(out.iter_mut()) {
            pose = pose * joint.origin * rotation(joint.axis.as_ref(), *angle);
            *slot = pose;
        }
    }

    /// The root-frame pose of `frame` at `q`.
    pub fn pose(&self, q: &[f64], frame: &Frame) -> Isometry3<f64> {
        let mut pose = Isometry3::identity();
        let last = frame.after.map_or(0, |i| i + 1);
        for (joint, angle) in self.joints.iter().zip(q).take(last) {
            pose = pose * joint.origin * rotation(joint.axis.as_ref(), *angle);
        }
        pose * frame.offset
    }

    /// The geometric Jacobian of `frame` at `q`: [v; ω] = J q̇, with v the velocity of the
    /// frame's origin and ω its angular velocity, both in the root frame.
    pub fn jacobian(&self, q: &[f64], frame: &Frame) -> Matrix6xX<f64> {
        let n = self.dof();
        let mut jacobian = Matrix6xX::zeros(n);
        let tip = self.pose(q, frame).translation.vector;
        let moving = frame.after.map_or(0, |i| i + 1);
        let mut pose = Isometry3::identity();
        for (i, (joint, angle)) in self.joints.iter().zip(q).enumerate().take(moving) {
            pose = pose * joint.origin * rotation(joint.axis.as_ref(), *angle);
            let axis = pose.rotation * joint.axis.into_inner();
            let lever = tip - pose.translation.vector;
            let column =
                Vector6::from_iterator(axis.cross(&lever).iter().chain(axis.iter()).copied());
            jacobian.set_column(i, &column);
        }
        jacobian
    }

    /// The least-norm joint velocities that move `frame`'s origin at `velocity` (world
    /// axes), its turning left free: q̇ = J_vᵀ (J_v J_vᵀ)⁻¹ v. None at a singularity.
    pub fn joint_velocities(
        &self,
        q: &[f64],
        frame: &Frame,
        velocity: &nalgebra::Vector3<f64>,
    ) -> Option<nalgebra::DVector<f64>> {
        let jacobian = self.jacobian(q, frame);
        let linear = jacobian.fixed_rows::<3>(0);
        let gram = linear * linear.transpose() + nalgebra::Matrix3::identity() * 1e-9;
        Some(linear.transpose() * gram.cholesky()?.solve(velocity))
    }

    /// The twist [v; ω] of `frame` at joint state (q, q̇).
    pub fn twist(&self, q: &[f64], qd: &[f64], frame: &Frame) -> Vector6<f64> {
        self.jacobian(q, frame) * nalgebra::DVector::from_column_slice(qd)
    }
}

fn rotation(axis: &Vector3<f64>, angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        nalgebra::Translation3::identity(),
        UnitQuaternion::from_scaled_axis(axis * angle),
    )
}
