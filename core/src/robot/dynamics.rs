//! Inverse dynamics of an [`Arm`]: the joint torques that make it follow (q, q̇, q̈).
//!
//! Newton–Euler in the root frame: a forward pass carries every joint frame's angular
//! velocity and acceleration and its origin's linear acceleration out along the chain; each
//! link's inertial force and moment follow, and a joint's torque is the moment about its
//! axis of everything beyond it. Written here because the learner needs only this one
//! function on the arm model it already has, for seven joints and a handful of bodies; the
//! Rust rigid-body-dynamics crates are young and bring their own models.

use nalgebra::{Isometry3, Vector3};

use super::model::Arm;

/// Buffers for [`Arm::inverse_dynamics`], one slot per joint, so that it allocates nothing.
#[derive(Clone, Debug)]
pub struct DynamicsScratch {
    poses: Vec<Isometry3<f64>>,
    motion: Vec<FrameMotion>,
}

/// How joint i's frame moves, in the root frame.
#[derive(Clone, Copy, Debug, Default)]
struct FrameMotion {
    /// The joint's axis.
    axis: Vector3<f64>,
    /// The frame's origin, on the axis.
    origin: Vector3<f64>,
    /// Of the link the joint turns (the frame after its rotation).
    angular_velocity: Vector3<f64>,
    angular_acceleration: Vector3<f64>,
    /// Of the frame's origin, with the base accelerating up at g in place of gravity.
    origin_acceleration: Vector3<f64>,
}

impl DynamicsScratch {
    /// Room for `arm`'s recursive Newton–Euler pass.
    pub fn new(arm: &Arm) -> Self {
        Self {
            poses: vec![Isometry3::identity(); arm.dof()],
            motion: vec![FrameMotion::default(); arm.dof()],
        }
    }
}

impl Arm {
    /// τ = M(q) q̈ + C(q, q̇) q̇ − g(q) into `torque`, N·m: the torques that give the joints
    /// acceleration `qdd` at (`q`, `qd`) under `gravity` (the root frame's gravitational
    /// acceleration, m/s²; zero for the inertial torques alone).
    pub fn inverse_dynamics(
        &self,
        q: &[f64],
        qd: &[f64],
        qdd: &[f64],
        gravity: &Vector3<f64>,
        scratch: &mut DynamicsScratch,
        torque: &mut [f64],
    ) {
        let n = self.dof();
        debug_assert!(q.len() == n && qd.len() == n && qdd.len() == n && torque.len() == n);
        self.joint_poses(q, &mut scratch.poses);
        // The root at rest, accelerating up at g: gravity on every link at once.
        let mut before = FrameMotion {
            origin_acceleration: -gravity,
            ..FrameMotion::default()
        };
        for i in 0..n {
            let pose = &scratch.poses[i];
            let axis = pose.rotation * self.joints[i].axis.into_inner();
            let origin = pose.translation.vector;
            let lever = origin - before.origin;
            let spin = axis * qd[i];
            let motion = FrameMotion {
                axis,
                origin,
                angular_velocity: before.angular_velocity + spin,
                angular_acceleration: before.angular_acceleration
                    + axis * qdd[i]
                    + before.angular_velocity.cross(&spin),
                origin_acceleration: before.origin_acceleration
                    + before.angular_acceleration.cross(&lever)
                    + before
                        .angular_velocity
                        .cross(&before.angular_velocity.cross(&lever)),
            };
            scratch.motion[i] = motion;
            before = motion;
        }
        torque.fill(0.0);
        for body in &self.bodies {
            let link = &scratch.motion[body.after];
            let frame = scratch.poses[body.after] * body.offset;
            let centre = frame.translation.vector;
            let rotation = frame.rotation.to_rotation_matrix();
            let inertia = rotation * body.inertia * rotation.transpose();
            let (w, dw) = (&link.angular_velocity, &link.angular_acceleration);
            let arm = centre - link.origin;
            let acceleration = link.origin_acceleration + dw.cross(&arm) + w.cross(&w.cross(&arm));
            let force = acceleration * body.mass;
            let moment = inertia * dw + w.cross(&(inertia * w));
            for (tau, joint) in torque.iter_mut().zip(&scratch.motion).take(body.after + 1) {
                *tau += joint
                    .axis
                    .dot(&(moment + (centre - joint.origin).cross(&force)));
            }
        }
    }
}
