//! rally-core: the pure algorithms of rally — ball flight, tracking and estimation,
//! policies, risk objectives and policy search, and the thesis's learning tasks. No I/O;
//! what runs in the control loop allocates nothing. The one use of threads is rayon for
//! a batch's rollouts, off the control path and optional.

pub mod ball;
pub mod check;
pub mod estimation;
pub mod hitting;
pub mod movement;
pub mod policy;
pub mod policy_search;
pub mod risk;
pub mod robot;
pub mod tasks;
pub mod tracking;
