//! Where the racket meets the ball: an area of the hitting plane x = `plane_x` (the ball
//! flies in −x towards the robot) and the racket pose that faces the ball there.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::ik::{IkOptions, IkSolution};
use super::model::{Arm, Frame};

/// The rolls about the face normal tried in turn when a pose is out of reach, rad.
const ROLLS: [f64; 9] = [0.0, 0.3, -0.3, 0.6, -0.6, 0.9, -0.9, 1.2, -1.2];

/// Where the arm hits: a rectangle of the hitting plane, and the racket poses that face a
/// ball there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HittingArea {
    /// The plane x = plane_x in the arm's root frame, m.
    pub plane_x: f64,
    /// The area's centre (y, z) on the plane, m.
    pub centre: (f64, f64),
    /// Its width along y and height along z, m.
    pub size: (f64, f64),
    /// Where the shoulder is: the handle points from it towards the head.
    pub shoulder: Point3<f64>,
}

impl HittingArea {
    /// 1 m × 0.5 m, 0.6 m in front of the WAM's shoulder (the root of config/wam7.urdf),
    /// from 0.45 m below it to 0.05 m above: the launcher's area when the shoulder is mounted
    /// 1.3 m above the floor, where the arm can tilt the face up by the 40–50° a return
    /// over the net needs (above the shoulder it cannot tilt it past about 25°).
    pub fn wam() -> Self {
        Self {
            plane_x: 0.6,
            centre: (0.0, -0.2),
            size: (1.0, 0.5),
            shoulder: Point3::origin(),
        }
    }

    /// The point at fractions (u, v) ∈ [0, 1]² of the area's width and height.
    pub fn point(&self, u: f64, v: f64) -> Point3<f64> {
        Point3::new(
            self.plane_x,
            self.centre.0 + (u - 0.5) * self.size.0,
            self.centre.1 + (v - 0.5) * self.size.1,
        )
    }

    /// The racket-head pose at `point`: face normal (z) towards the incoming ball (+x),
    /// handle-to-tip (x) pointing away from the shoulder within the face's plane, then
    /// turned by `roll` about the normal.
    pub fn racket_pose(&self, point: &Point3<f64>, roll: f64) -> Isometry3<f64> {
        let normal = Vector3::x();
        let outward = point - self.shoulder;
        let mut along = outward - normal * normal.dot(&outward);
        if along.norm() < 1e-9 {
            along = Vector3::z();
        }
        let x = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll) * along.normalize();
        let y = normal.cross(&x);
        let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, normal]));
        Isometry3::from_parts(
            Translation3::from(point.coords),
            UnitQuaternion::from_rotation_matrix(&rotation),
        )
    }

    /// The same with the face's normal along `normal` (a unit vector): the pose facing
    /// +x tilted by the least rotation that takes +x onto `normal`, so that a stroke
    /// sending the ball up or sideways holds the racket as the one sending it back does.
    pub fn racket_pose_facing(
        &self,
        point: &Point3<f64>,
        normal: &Vector3<f64>,
        roll: f64,
    ) -> Isometry3<f64> {
        let mut pose = self.racket_pose(point, roll);
        let tilt = UnitQuaternion::rotation_between(&Vector3::x(), normal).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
        });
        pose.rotation = tilt * pose.rotation;
        pose
    }
}

impl HittingArea {
    /// A racket pose facing the ball at `point` that the arm reaches, and its joint
    /// angles. The roll about the normal is free: of the `ROLLS` IK solves, from
    /// `near` and from `near` with the base turned towards the point, the solution
    /// closest to `near` wins, so neighbouring points get neighbouring postures. None if
    /// none is reached.
    pub fn reach(
        &self,
        arm: &Arm,
        head: &Frame,
        point: &Point3<f64>,
        near: &[f64],
        options: &IkOptions,
    ) -> Option<(Isometry3<f64>, IkSolution)> {
        self.reach_facing(arm, head, point, &Vector3::x(), near, options)
    }

    /// The same with the face's normal along `normal`.
    pub fn reach_facing(
        &self,
        arm: &Arm,
        head: &Frame,
        point: &Point3<f64>,
        normal: &Vector3<f64>,
        near: &[f64],
        options: &IkOptions,
    ) -> Option<(Isometry3<f64>, IkSolution)> {
        let mut facing = near.to_vec();
        if let Some(base) = facing.first_mut() {
            *base = (point.y - self.shoulder.y).atan2(point.x - self.shoulder.x);
        }
        let mut solutions = self.solutions(arm, head, point, normal, near, options);
        solutions.extend(self.solutions(arm, head, point, normal, &facing, options));
        solutions
            .into_iter()
            .min_by(|a, b| distance(&a.1.q, near).total_cmp(&distance(&b.1.q, near)))
    }

    /// The `ROLLS` IK solves from `seed` for the face along `normal` at `point`: each
    /// pose reached and its joint angles.
    pub fn solutions(
        &self,
        arm: &Arm,
        head: &Frame,
        point: &Point3<f64>,
        normal: &Vector3<f64>,
        seed: &[f64],
        options: &IkOptions,
    ) -> Vec<(Isometry3<f64>, IkSolution)> {
        ROLLS
            .iter()
            .filter_map(|&roll| {
                let pose = self.racket_pose_facing(point, normal, roll);
                arm.inverse_kinematics(head, &pose, seed, options)
                    .ok()
                    .map(|solution| (pose, solution))
            })
            .collect()
    }
}

/// The squared distance between two postures.
fn distance(q: &nalgebra::DVector<f64>, near: &[f64]) -> f64 {
    q.iter().zip(near).map(|(a, b)| (a - b).powi(2)).sum()
}

impl HittingArea {
    /// Where and when a joint trajectory (times, dof × samples) first carries the racket
    /// head forward (+x) through the hitting plane, interpolated between samples.
    pub fn crossing(
        &self,
        arm: &Arm,
        head: &Frame,
        times: &[f64],
        positions: &nalgebra::DMatrix<f64>,
    ) -> Option<(f64, Point3<f64>)> {
        let at = |k: usize| {
            Point3::from(
                arm.pose(positions.column(k).as_slice(), head)
                    .translation
                    .vector,
            )
        };
        let mut before = at(0);
        for k in 1..times.len() {
            let now = at(k);
            if before.x < self.plane_x && now.x >= self.plane_x {
                let s = (self.plane_x - before.x) / (now.x - before.x);
                let t = times[k - 1] + s * (times[k] - times[k - 1]);
                return Some((t, before + (now - before) * s));
            }
            before = now;
        }
        None
    }
}
