//! The robot: the arm's kinematic chain from its URDF, forward kinematics, the geometric
//! Jacobian, inverse kinematics and inverse dynamics, and the racket on it.

mod dynamics;
mod hitting;
mod ik;
mod kinematics;
mod model;
mod racket;

pub use dynamics::DynamicsScratch;
pub use hitting::HittingArea;
pub use ik::{IkFailed, IkOptions, IkSolution};
pub use model::{Arm, Frame, Joint, ModelError};
pub use racket::Racket;
