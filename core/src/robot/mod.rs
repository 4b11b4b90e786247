//! The robot: the arm's kinematic chain from its URDF, forward kinematics, the geometric
//! Jacobian, inverse kinematics and inverse dynamics, the racket on it, and a joint's motion stepped
//! and braked to rest.

mod dynamics;
mod hitting;
mod ik;
mod kinematics;
mod model;
mod motion;
mod racket;
mod stop;

pub use dynamics::DynamicsScratch;
pub use hitting::HittingArea;
pub use ik::{IkFailed, IkOptions, IkSolution};
pub use model::{Arm, Frame, Joint, ModelError};
pub use motion::{BrakeLimits, JointMotion};
pub use racket::Racket;
pub use stop::StopPlanner;

/// The WAM's joint count.
pub const DOF: usize = 7;

/// The ready posture every stroke starts and ends in: the mean posture of the aimed
/// demonstrations at the hit, drawn back along their mean joint velocity for 0.15 s, so
/// a stroke's joints travel little and a stroke fits the 0.6–0.7 s between rallyd's
/// commit and the hit.
pub const REST: [f64; DOF] = [1.28, 0.95, -0.03, 2.51, -1.2, 0.98, -0.16];

/// The frame of the racket's head (the strings' centre) in config/wam7.urdf.
pub const RACKET_HEAD: &str = "racket_head";
