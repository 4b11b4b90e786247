//! The WAM in the rapier3d world: one multibody (reduced coordinates, like the real arm's
//! joint space) built from config/wam7.urdf, each joint driven by an implicit PD motor
//! within its torque limit.
//!
//! Built from urdf-rs and the core's chain rather than rapier3d-urdf: that crate targets
//! the f32 rapier3d, and the ball's flight needs f64 (1 mm over 1 s against the core's
//! model). Gravity on the links is cancelled exactly, as an ideal gravity feed-forward
//! from the arm's model would; the motors then only supply the inertial and tracking
//! torques, and those are what the torque limits bound.

use nalgebra::{Isometry3, Matrix3, UnitQuaternion};
use rally_core::robot::{Arm, ModelError};
use rapier3d_f64::glamx::{DMat3, DQuat, DVec3};
use rapier3d_f64::prelude::*;

use rally_core::scene::ArmConfig;

/// The joint-space state of the arm.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointState {
    pub q: [f64; 7],
    pub qd: [f64; 7],
}

pub struct SimArm {
    pub model: Arm,
    /// The root body and one body per moving link.
    bodies: Vec<RigidBodyHandle>,
    joints: Vec<MultibodyJointHandle>,
    /// The racket head's collider, on the last link.
    pub head_collider: ColliderHandle,
    /// The head frame in the last link's body frame.
    pub head_in_link: Isometry3<f64>,
    stiffness: Vec<f64>,
    damping: Vec<f64>,
}

#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("the URDF arm has {0} joints; the sim drives 7")]
    Dof(usize),
    #[error("link `{0}` is in the chain but not in the URDF")]
    MissingLink(String),
    #[error("arm.rest[{joint}] = {value} rad is outside joint {joint}'s range [{lower}, {upper}]")]
    RestOutOfRange {
        joint: usize,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error(transparent)]
    Config(#[from] rally_core::check::Invalid),
}

/// The racket as this world has it: what its head is made of, and how it is mounted on
/// the flange against the URDF (a world unlike the model).
#[derive(Clone, Copy, Debug)]
pub struct Racket {
    pub restitution: f64,
    pub friction: f64,
    /// The racket's frames (and colliders, and mass) moved by this in the flange frame.
    pub mounting: Isometry3<f64>,
}

/// What rides on one body of the multibody: the mass of its links and their colliders,
/// and — on the last — the racket head's frame.
struct BodyParts {
    mass: MassProperties,
    /// Each collider, and whether it is the racket head's.
    colliders: Vec<(ColliderBuilder, bool)>,
    head_in_link: Option<Isometry3<f64>>,
}

impl SimArm {
    /// Builds the arm of `urdf` (its chain up to `racket_head`) at `config.mount`, in
    /// its rest posture.
    pub fn build(
        world: &mut PhysicsWorld,
        urdf: &str,
        config: &ArmConfig,
        racket: Racket,
        group: InteractionGroups,
    ) -> Result<Self, ArmError> {
        let model = Arm::from_urdf(urdf, rally_core::robot::RACKET_HEAD)?;
        check_rest(&model, &config.rest)?;
        let robot =
            urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse(e.to_string()))?;
        let mount = Isometry3::translation(config.mount[0], config.mount[1], config.mount[2]);
        // Bodies start where the rest posture puts them.
        let mut poses = vec![Isometry3::identity(); 7];
        model.joint_poses(&config.rest, &mut poses);
        let mut bodies = Vec::with_capacity(8);
        let (mut head_collider, mut head_in_link) = (None, Isometry3::identity());
        for index in 0..=7usize {
            let after = index.checked_sub(1);
            let parts = body_parts(&model, &robot, index, &racket)?;
            head_in_link = parts.head_in_link.unwrap_or(head_in_link);
            let pose = mount * after.map_or(Isometry3::identity(), |i| poses[i]);
            let (body, head) = insert_body(world, index, parts, &pose, &racket, group);
            head_collider = head.or(head_collider);
            bodies.push(body);
        }
        let joints = insert_joints(world, &model, &bodies)?;
        let arm = Self {
            model,
            bodies,
            joints,
            head_collider: head_collider
                .ok_or_else(|| ArmError::MissingLink(rally_core::robot::RACKET_HEAD.into()))?,
            head_in_link,
            stiffness: config.stiffness.clone(),
            damping: config.damping.clone(),
        };
        arm.set_positions(world, &config.rest);
        Ok(arm)
    }

    /// Scales every joint motor's torque limit by `factor` (the URDF's effort limits as
    /// this world's motors give them).
    pub fn scale_torque_limits(&self, world: &mut PhysicsWorld, factor: f64) {
        let Some((multibody, _)) = world.multibody_joints.get_mut(self.joints[0]) else {
            return;
        };
        for (k, joint) in self.model.joints.iter().enumerate() {
            if let Some(link) = multibody.link_mut(k + 1) {
                link.joint
                    .data
                    .set_motor_max_force(JointAxis::AngX, joint.effort * factor);
            }
        }
    }

    /// Puts the arm at `q` at rest (before a run; not during one).
    pub fn set_positions(&self, world: &mut PhysicsWorld, q: &[f64]) {
        let Some((multibody, _)) = world.multibody_joints.get_mut(self.joints[0]) else {
            return;
        };
        for (k, value) in q.iter().enumerate() {
            if let Some(link) = multibody.link_mut(k + 1) {
                let mut coords = link.joint.coords();
                let displacement = value - coords[3];
                coords[3] = *value;
                link.joint.apply_displacement(&[displacement]);
            }
        }
        multibody.generalized_velocity_mut().fill(0.0);
        multibody.forward_kinematics(&world.bodies, true);
        multibody.update_rigid_bodies(&mut world.bodies, false);
    }

    /// The joint angles and velocities now.
    pub fn state(&self, world: &PhysicsWorld) -> JointState {
        let mut state = JointState::default();
        if let Some((multibody, _)) = world.multibody_joints.get(self.joints[0]) {
            for k in 0..7 {
                if let Some(link) = multibody.link(k + 1) {
                    state.q[k] = link.joint.coords()[3];
                    state.qd[k] = multibody.joint_velocity(link)[0];
                }
            }
        }
        state
    }

    /// Drives every joint towards (q, q̇): the motors' implicit PD.
    pub fn set_targets(&self, world: &mut PhysicsWorld, q: &[f64; 7], qd: &[f64; 7]) {
        if let Some((multibody, _)) = world.multibody_joints.get_mut(self.joints[0]) {
            for k in 0..7 {
                if let Some(link) = multibody.link_mut(k + 1) {
                    link.joint.data.set_motor(
                        JointAxis::AngX,
                        q[k],
                        qd[k],
                        self.stiffness[k],
                        self.damping[k],
                    );
                }
            }
        }
        if let Some(body) = world.bodies.get_mut(self.bodies[7]) {
            body.wake_up(true);
        }
    }

    /// The racket head's pose in the world.
    pub fn head_pose(&self, world: &PhysicsWorld) -> Isometry3<f64> {
        let link = world.bodies[self.bodies[7]].position();
        from_pose(link) * self.head_in_link
    }

    /// The body carrying the racket.
    pub fn racket_body(&self) -> RigidBodyHandle {
        self.bodies[7]
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

/// A collider for a URDF shape at `local` (rapier's cylinders run along y, URDF's along z).
fn collider(geometry: &urdf_rs::Geometry, local: &Isometry3<f64>) -> Option<ColliderBuilder> {
    let builder = match geometry {
        urdf_rs::Geometry::Cylinder { radius, length } => {
            let along_z = UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::FRAC_PI_2,
            );
            let local = local * Isometry3::from_parts(nalgebra::Translation3::identity(), along_z);
            return Some(
                ColliderBuilder::cylinder(0.5 * length, *radius).position(to_pose(&local)),
            );
        }
        urdf_rs::Geometry::Sphere { radius } => ColliderBuilder::ball(*radius),
        urdf_rs::Geometry::Box { size } => {
            ColliderBuilder::cuboid(0.5 * size.0[0], 0.5 * size.0[1], 0.5 * size.0[2])
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            let along_z = UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::FRAC_PI_2,
            );
            let local = local * Isometry3::from_parts(nalgebra::Translation3::identity(), along_z);
            return Some(
                ColliderBuilder::capsule_y(0.5 * length, *radius).position(to_pose(&local)),
            );
        }
        urdf_rs::Geometry::Mesh { .. } => return None,
    };
    Some(builder.position(to_pose(local)))
}

pub fn vector(v: &nalgebra::Vector3<f64>) -> DVec3 {
    DVec3::new(v.x, v.y, v.z)
}

pub fn to_pose(p: &Isometry3<f64>) -> Pose {
    let q = p.rotation;
    Pose::from_parts(
        vector(&p.translation.vector),
        DQuat::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

pub fn from_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        nalgebra::Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// A 7-joint arm whose rest posture is within every joint's range.
fn check_rest(model: &Arm, rest: &[f64]) -> Result<(), ArmError> {
    if model.dof() != 7 {
        return Err(ArmError::Dof(model.dof()));
    }
    for (joint, (value, range)) in rest.iter().zip(&model.joints).enumerate() {
        if !(range.lower..=range.upper).contains(value) {
            return Err(ArmError::RestOutOfRange {
                joint,
                value: *value,
                lower: range.lower,
                upper: range.upper,
            });
        }
    }
    Ok(())
}

/// Body `index`'s parts (0 the fixed base, i the link after joint i): every chain link
/// whose frame rides on it — its own link and the fixed ones after it (the racket, its
/// head).
fn body_parts(
    model: &Arm,
    robot: &urdf_rs::Robot,
    index: usize,
    racket: &Racket,
) -> Result<BodyParts, ArmError> {
    let after = index.checked_sub(1);
    let mut parts = BodyParts {
        mass: MassProperties::default(),
        colliders: Vec::new(),
        head_in_link: None,
    };
    let on_body = model.frames.iter().filter(|f| f.after == after);
    for (k, frame) in on_body.enumerate() {
        // After the last joint, the frames beyond its own link (the first) are the
        // racket's, fixed to the flange as this world mounts it.
        let offset = if index == 7 && k > 0 {
            racket.mounting * frame.offset
        } else {
            frame.offset
        };
        let link = robot
            .links
            .iter()
            .find(|l| l.name == frame.name)
            .ok_or_else(|| ArmError::MissingLink(frame.name.clone()))?;
        parts.mass += link_mass(link, &offset);
        for collision in &link.collision {
            let local = offset * pose(&collision.origin);
            if let Some(shape) = collider(&collision.geometry, &local) {
                let is_head = frame.name == rally_core::robot::RACKET_HEAD;
                if is_head {
                    parts.head_in_link = Some(offset);
                }
                parts.colliders.push((shape, is_head));
            }
        }
    }
    Ok(parts)
}

/// A URDF link's mass and inertia, its frame at `offset` in its body's.
fn link_mass(link: &urdf_rs::Link, offset: &Isometry3<f64>) -> MassProperties {
    let inertial = offset * pose(&link.inertial.origin);
    let i = &link.inertial.inertia;
    let tensor = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    let rotation = inertial.rotation.to_rotation_matrix();
    let rotated = rotation * tensor * rotation.transpose();
    MassProperties::with_inertia_matrix(
        vector(&inertial.translation.vector),
        link.inertial.mass.value,
        DMat3::from_cols_slice(rotated.as_slice()),
    )
}

/// Body `index` with its colliders at `pose` (the base fixed, the links dynamic and free
/// of gravity); the racket head's collider, if it is on this body.
fn insert_body(
    world: &mut PhysicsWorld,
    index: usize,
    parts: BodyParts,
    pose: &Isometry3<f64>,
    racket: &Racket,
    group: InteractionGroups,
) -> (RigidBodyHandle, Option<ColliderHandle>) {
    let builder = if index == 0 {
        RigidBodyBuilder::fixed()
    } else {
        RigidBodyBuilder::dynamic()
            .gravity_scale(0.0)
            .additional_mass_properties(parts.mass)
    };
    let body = world.insert_body(builder.pose(to_pose(pose)));
    let mut head = None;
    for (shape, is_head) in parts.colliders {
        let shape = shape.density(0.0).collision_groups(group);
        if is_head {
            let shape = shape
                .restitution(racket.restitution)
                .friction(racket.friction)
                .restitution_combine_rule(CoefficientCombineRule::Max)
                .active_events(ActiveEvents::COLLISION_EVENTS);
            head = Some(world.insert_collider(shape, Some(body)));
        } else {
            world.insert_collider(shape, Some(body));
        }
    }
    (body, head)
}

/// The joints: joint i's frame is its origin in the parent body, and it turns about the
/// URDF axis, which rapier's revolute takes as the frames' x.
fn insert_joints(
    world: &mut PhysicsWorld,
    model: &Arm,
    bodies: &[RigidBodyHandle],
) -> Result<Vec<MultibodyJointHandle>, ArmError> {
    let mut joints = Vec::with_capacity(7);
    for (i, joint) in model.joints.iter().enumerate() {
        let to_x = UnitQuaternion::rotation_between(&nalgebra::Vector3::x(), &joint.axis)
            .unwrap_or_else(|| {
                UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), std::f64::consts::PI)
            });
        let frame1 = joint.origin * Isometry3::from_parts(nalgebra::Translation3::identity(), to_x);
        let frame2 = Isometry3::from_parts(nalgebra::Translation3::identity(), to_x);
        let generic = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(to_pose(&frame1))
            .local_frame2(to_pose(&frame2))
            .limits(JointAxis::AngX, [joint.lower, joint.upper])
            .motor_model(JointAxis::AngX, MotorModel::AccelerationBased)
            .motor_max_force(JointAxis::AngX, joint.effort)
            .build();
        let handle = world
            .multibody_joints
            .insert(bodies[i], bodies[i + 1], generic, true)
            .ok_or_else(|| ArmError::MissingLink(joint.name.clone()))?;
        joints.push(handle);
    }
    Ok(joints)
}
