//! rally-core: the pure algorithms of rally — ball flight, tracking and estimation, the
//! robot's kinematics, movement primitives, policies, risk objectives and policy search,
//! the thesis's learning tasks, the hitting task, the court and the scene the simulator
//! builds. No
//! I/O and no IPC (the wire is rally-ipc); what runs in the control loop allocates
//! nothing. The one use of threads is rayon for a batch's rollouts, off the control path
//! and optional.

#![warn(missing_docs, unreachable_pub)]

pub mod ball;
pub mod check;
pub mod court;
pub mod estimation;
pub mod hitting;
pub mod movement;
pub mod policy;
pub mod policy_search;
pub mod risk;
pub mod robot;
pub mod scene;
pub mod tasks;
pub mod tracking;
