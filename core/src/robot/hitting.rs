//! Where the racket meets the ball: an area of the hitting plane x = `plane_x` (the ball
//! flies in −x towards the robot) and the racket pose that faces the ball there.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::ik::{IkOptions, IkSolution};
use super::model::{Arm, Frame};

/// The rolls about the face normal tried in turn when a pose is out of reach, rad.
const ROLLS: [f64; 9] = [0.0, 0.3, -0.3, 0.6, -0.6, 0.9, -0.9, 1.2, -1.2];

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
    /// from 0.35 to 0.85 m above it: all of it within reach with the racket facing +x.
    pub fn wam() -> Self {
        Self {
            plane_x: 0.6,
            centre: (0.0, 0.6),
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
        let mut facing = near.to_vec();
        if let Some(base) = facing.first_mut() {
            *base = (point.y - self.shoulder.y).atan2(point.x - self.shoulder.x);
        }
        let distance = |q: &nalgebra::DVector<f64>| {
            q.iter()
                .zip(near)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
        };
        [near, facing.as_slice()]
            .iter()
            .flat_map(|seed| {
                ROLLS.iter().filter_map(move |&roll| {
                    let pose = self.racket_pose(point, roll);
                    arm.inverse_kinematics(head, &pose, seed, options)
                        .ok()
                        .map(|solution| (pose, solution))
                })
            })
            .min_by(|a, b| distance(&a.1.q).total_cmp(&distance(&b.1.q)))
    }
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
