//! The arm in the view: each link of the chain an entity whose pose follows the joint
//! angles (forward kinematics of the robot model), with the link's URDF visuals — the
//! cylinders, spheres and boxes config/wam7.urdf draws it with — logged once beneath it.

use crate::rerun;
use anyhow::{Context, anyhow};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rally_core::robot::{Arm, RACKET_HEAD};

/// One URDF visual of a link, in the link's frame.
enum Shape {
    Cylinder { radius: f64, length: f64 },
    Sphere { radius: f64 },
    Box { size: [f64; 3] },
}

struct Visual {
    origin: Isometry3<f64>,
    shape: Shape,
}

/// The chain and what each of its links looks like.
pub struct ArmModel {
    pub arm: Arm,
    /// Per frame of `arm.frames`, its visuals.
    visuals: Vec<Vec<Visual>>,
    /// The arm's root in the world.
    mount: Vector3<f64>,
}

impl ArmModel {
    /// The chain to the racket head of `urdf`, mounted at `mount` in the world. Meshes
    /// and capsules are not drawn (config/wam7.urdf has none).
    pub fn from_urdf(urdf: &str, mount: [f64; 3]) -> anyhow::Result<Self> {
        let arm = Arm::from_urdf(urdf, RACKET_HEAD).map_err(|e| anyhow!("the URDF: {e}"))?;
        let robot = urdf_rs::read_from_string(urdf).context("the URDF's visuals")?;
        let visuals = arm
            .frames
            .iter()
            .map(|frame| {
                robot
                    .links
                    .iter()
                    .find(|link| link.name == frame.name)
                    .map(|link| link.visual.iter().filter_map(visual).collect())
                    .unwrap_or_default()
            })
            .collect();
        Ok(Self {
            arm,
            visuals,
            mount: Vector3::from(mount),
        })
    }

    /// Logs every link's visuals under `prefix`/<link>, once, in `color`.
    pub fn log_shapes(
        &self,
        rec: &rerun::RecordingStream,
        prefix: &str,
        color: rerun::Color,
    ) -> anyhow::Result<()> {
        rec.log_static(
            prefix,
            &rerun::Transform3D::from_translation(vec3(&self.mount)),
        )?;
        for (frame, visuals) in self.arm.frames.iter().zip(&self.visuals) {
            for (i, v) in visuals.iter().enumerate() {
                let path = format!("{prefix}/{}/visual_{i}", frame.name);
                let center = [vec3(&v.origin.translation.vector)];
                let rotation = [quaternion(&v.origin.rotation)];
                match v.shape {
                    Shape::Cylinder { radius, length } => rec.log_static(
                        path,
                        &rerun::Cylinders3D::from_lengths_and_radii(
                            [length as f32],
                            [radius as f32],
                        )
                        .with_centers(center)
                        .with_quaternions(rotation)
                        .with_colors([color]),
                    )?,
                    Shape::Sphere { radius } => rec.log_static(
                        path,
                        &rerun::Ellipsoids3D::from_centers_and_radii(center, [radius as f32])
                            .with_colors([color]),
                    )?,
                    Shape::Box { size } => rec.log_static(
                        path,
                        &rerun::Boxes3D::from_centers_and_half_sizes(
                            center,
                            [[
                                0.5 * size[0] as f32,
                                0.5 * size[1] as f32,
                                0.5 * size[2] as f32,
                            ]],
                        )
                        .with_quaternions(rotation)
                        .with_colors([color]),
                    )?,
                }
            }
        }
        Ok(())
    }

    /// Logs the pose of every link at joint angles `q` under `prefix`/<link>, at the
    /// recording's current time.
    pub fn log_pose(
        &self,
        rec: &rerun::RecordingStream,
        prefix: &str,
        q: &[f64],
    ) -> anyhow::Result<()> {
        for frame in &self.arm.frames {
            let pose = self.arm.pose(q, frame);
            rec.log(
                format!("{prefix}/{}", frame.name),
                &rerun::Transform3D::from_translation_rotation(
                    vec3(&pose.translation.vector),
                    quaternion(&pose.rotation),
                ),
            )?;
        }
        Ok(())
    }

    /// The racket head's pose in the world at `q`.
    pub fn racket_in_world(&self, q: &[f64]) -> Option<Isometry3<f64>> {
        let head = self.arm.frame(RACKET_HEAD)?;
        let mut pose = self.arm.pose(q, head);
        pose.translation.vector += self.mount;
        Some(pose)
    }
}

fn visual(v: &urdf_rs::Visual) -> Option<Visual> {
    let shape = match v.geometry {
        urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder { radius, length },
        urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius },
        urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
        _ => return None,
    };
    let [x, y, z] = v.origin.xyz.0;
    let [roll, pitch, yaw] = v.origin.rpy.0;
    Some(Visual {
        origin: Isometry3::from_parts(
            Vector3::new(x, y, z).into(),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        ),
        shape,
    })
}

pub fn vec3(v: &Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

pub fn quaternion(q: &UnitQuaternion<f64>) -> rerun::Quaternion {
    let c = q.coords;
    rerun::Quaternion::from_xyzw([c.x as f32, c.y as f32, c.z as f32, c.w as f32])
}
