//! The arm as a serial chain read from a URDF (urdf-rs): its revolute joints from the
//! root to a tool link, and the named frames fixed on the way.

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

/// One revolute joint: its fixed origin in the previous joint's frame (the fixed joints
/// before it folded in), its axis, and its limits.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// The joint's name in the URDF.
    pub name: String,
    /// Its origin in the frame of the joint before it (fixed joints folded in).
    pub origin: Isometry3<f64>,
    /// Its axis, in its own frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position range, rad.
    pub lower: f64,
    /// Its upper limit, rad.
    pub upper: f64,
    /// |q̇| limit, rad/s.
    pub velocity: f64,
    /// |τ| limit, N·m.
    pub effort: f64,
}

/// A link's frame: fixed `offset` from the frame of joint `after` (None: the root).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The link's name in the URDF.
    pub name: String,
    /// The joint it follows; None: the root.
    pub after: Option<usize>,
    /// Its fixed offset from that joint's frame.
    pub offset: Isometry3<f64>,
}

/// The mass of one moving link: its centre-of-mass frame fixed `offset` from the frame of
/// joint `after`, its mass and its inertia about the centre of mass in that frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Body {
    pub after: usize,
    pub offset: Isometry3<f64>,
    pub mass: f64,
    pub inertia: Matrix3<f64>,
}

/// The chain from the URDF's root link to a tool link.
#[derive(Clone, Debug, PartialEq)]
pub struct Arm {
    /// The root link's name.
    pub root: String,
    /// The revolute joints from the root out, fixed joints folded in.
    pub joints: Vec<Joint>,
    /// Every link on the chain, the root and the tool included.
    pub frames: Vec<Frame>,
    /// The links that move, with their inertials (links without one weigh nothing).
    pub bodies: Vec<Body>,
}

/// Why a URDF is not a robot model rally can use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// It does not parse: the parser's message.
    #[error("the URDF does not parse: {0}")]
    Parse(String),
    /// It has no link of the name.
    #[error("the URDF has no link named `{0}`")]
    NoSuchLink(String),
    /// A joint is neither revolute nor fixed.
    #[error("joint `{joint}` is of type {kind}: only revolute and fixed joints are supported")]
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A joint's axis is zero.
    #[error("joint `{joint}` has a zero axis")]
    ZeroAxis {
        /// The joint.
        joint: String,
    },
    /// A joint's lower limit is above its upper.
    #[error("joint `{joint}` has limits lower {lower} > upper {upper}")]
    BadLimits {
        /// The joint.
        joint: String,
        /// Its lower limit, rad.
        lower: f64,
        /// Its upper limit, rad.
        upper: f64,
    },
}

impl Arm {
    /// The chain from the URDF's root to `tool`, parsed from the URDF text.
    pub fn from_urdf(text: &str, tool: &str) -> Result<Self, ModelError> {
        let robot =
            urdf_rs::read_from_string(text).map_err(|e| ModelError::Parse(e.to_string()))?;
        if !robot.links.iter().any(|l| l.name == tool) {
            return Err(ModelError::NoSuchLink(tool.to_owned()));
        }
        // Walk up from the tool to the root, then replay downwards.
        let mut path = Vec::new();
        let mut link = tool.to_owned();
        while let Some(joint) = robot.joints.iter().find(|j| j.child.link == link) {
            path.push(joint);
            link = joint.parent.link.clone();
        }
        path.reverse();
        let mut joints = Vec::new();
        let mut frames = vec![Frame {
            name: link.clone(),
            after: None,
            offset: Isometry3::identity(),
        }];
        // A fixed joint's origin carries on into the next joint's.
        let mut pending = Isometry3::identity();
        for joint in path {
            let origin = pending * pose(&joint.origin);
            match joint.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    joints.push(revolute(joint, origin)?);
                    pending = Isometry3::identity();
                    frames.push(Frame {
                        name: joint.child.link.clone(),
                        after: Some(joints.len() - 1),
                        offset: Isometry3::identity(),
                    });
                }
                urdf_rs::JointType::Fixed => {
                    pending = origin;
                    frames.push(Frame {
                        name: joint.child.link.clone(),
                        after: joints.len().checked_sub(1),
                        offset: pending,
                    });
                }
                ref other => {
                    return Err(ModelError::UnsupportedJoint {
                        joint: joint.name.clone(),
                        kind: format!("{other:?}"),
                    });
                }
            }
        }
        let bodies = bodies(&robot, &frames);
        Ok(Self {
            root: link,
            joints,
            frames,
            bodies,
        })
    }

    /// Revolute joints of the chain.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Every joint's name and range, as movement primitives check via points against.
    pub fn joint_ranges(&self) -> Vec<crate::movement::JointRange> {
        self.joints
            .iter()
            .map(|j| crate::movement::JointRange {
                name: j.name.clone(),
                lower: j.lower,
                upper: j.upper,
            })
            .collect()
    }

    /// The frame of the link `name`, if the chain has it.
    pub fn frame(&self, name: &str) -> Option<&Frame> {
        self.frames.iter().find(|f| f.name == name)
    }

    /// The joint whose range `q` leaves first, with its index.
    pub fn out_of_range(&self, q: &[f64]) -> Option<(usize, &Joint)> {
        self.joints
            .iter()
            .enumerate()
            .find(|(i, j)| !(q[*i] >= j.lower && q[*i] <= j.upper))
    }
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// A revolute or continuous URDF joint at `origin` in its parent's moving frame.
fn revolute(joint: &urdf_rs::Joint, origin: Isometry3<f64>) -> Result<Joint, ModelError> {
    let [x, y, z] = joint.axis.xyz.0;
    let axis = Unit::try_new(Vector3::new(x, y, z), 1e-12).ok_or_else(|| ModelError::ZeroAxis {
        joint: joint.name.clone(),
    })?;
    let continuous = joint.joint_type == urdf_rs::JointType::Continuous;
    let (lower, upper) = if continuous {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        (joint.limit.lower, joint.limit.upper)
    };
    if lower > upper {
        return Err(ModelError::BadLimits {
            joint: joint.name.clone(),
            lower,
            upper,
        });
    }
    Ok(Joint {
        name: joint.name.clone(),
        origin,
        axis,
        lower,
        upper,
        velocity: joint.limit.velocity,
        effort: joint.limit.effort,
    })
}

/// The links with mass that move (after a joint), with their inertia in their frame.
fn bodies(robot: &urdf_rs::Robot, frames: &[Frame]) -> Vec<Body> {
    frames
        .iter()
        .filter_map(|frame| {
            let after = frame.after?;
            let link = robot.links.iter().find(|l| l.name == frame.name)?;
            let i = &link.inertial.inertia;
            (link.inertial.mass.value > 0.0).then(|| Body {
                after,
                offset: frame.offset * pose(&link.inertial.origin),
                mass: link.inertial.mass.value,
                inertia: Matrix3::new(
                    i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
                ),
            })
        })
        .collect()
}
