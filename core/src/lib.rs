//! rally-core: the pure algorithms of rally — ball flight, tracking and estimation. No
//! I/O, no threads; what runs in the control loop allocates nothing.

pub mod ball;
pub mod estimation;
pub mod tracking;
