//! The hitting task of the thesis (ch. 5.3, Algorithm 1): the state a hit is chosen in,
//! the meta-parameters ρ = [q_hit; q̇_hit] the policy's θ maps to (eqs. 5.6–5.7), the
//! commit that turns a predicted crossing into a conditioned ProMP, the cost (5.5), and
//! the task the policy is learned on, with its kinematic contact model, and when to
//! commit (the timing of a hit, chosen per ball).

mod commit;
mod contact;
mod cost;
mod meta;
mod task;
mod timing;

pub use commit::{CommitError, Committer};
pub use contact::{Strike, strike};
pub use cost::{HitOutcome, cost};
pub use meta::{MetaParameterBounds, meta_parameters};
pub use task::{HittingTask, HittingWorld, Stroke, TaskConfig, TaskError};
pub use timing::Timing;

use crate::ball::Crossing;

/// The state's dimension: ball position and velocity at the plane, and T.
pub const CONTEXT_DIM: usize = 7;

/// s = [x_b; ẋ_b; T]: the predicted ball at the plane and the time until it gets there.
pub fn context(crossing: &Crossing, horizon: f64) -> [f64; CONTEXT_DIM] {
    let (p, v) = (crossing.position, crossing.velocity);
    [p.x, p.y, p.z, v.x, v.y, v.z, horizon]
}
