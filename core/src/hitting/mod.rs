//! The hitting task of the thesis (ch. 5.3, Algorithm 1): the state a hit is chosen in,
//! the meta-parameters ρ = [q_hit; q̇_hit] the policy's θ maps to (eqs. 5.6–5.7), the
//! commit that turns a predicted crossing into a conditioned ProMP, the cost (5.5), and
//! the task the policy is learned on, with its kinematic contact model, and when to
//! commit (the timing of a hit, chosen per ball), and what a world unlike the model
//! asks for: the correction of the aim, and the calibration of the model's unknowns.

mod aim;
mod calibration;
mod commit;
mod contact;
mod cost;
mod demonstrations;
mod meta;
mod prior;
mod task;
mod timing;

pub use aim::{Aim, AimError, AimFit, Landing};
pub use calibration::{Calibrated, CalibrationError, CalibrationFit, Trial, UNKNOWNS, calibrate};
pub use commit::{CommitError, Committer};
pub use contact::{Incoming, Rebound, Strike, StringContact, strike};
pub use cost::{HitOutcome, cost, return_cost};
pub use demonstrations::{AIMED_COUNT, aimed_promp, aimed_strokes, aimed_targets};
pub use meta::{MetaParameterBounds, meta_parameters, meta_parameters_inverse};
pub use prior::{ContactPrior, NoPlan, RacketState, ReturnPlan};
pub use task::{CostKind, HittingTask, HittingWorld, Stroke, TaskConfig, TaskError};
pub use timing::Timing;

use nalgebra::Vector3;

use crate::ball::Crossing;

/// The state's dimension: ball position and velocity at the plane, T, τ_des on the
/// floor, and the ball's spin.
pub const CONTEXT_DIM: usize = 12;

/// θ's (and ρ's) dimension: a joint angle and velocity at the hit per joint.
pub const ACTION_DIM: usize = 2 * crate::robot::DOF;

/// The most features a hitting policy may have: rallyd sets aside room for this many at
/// start, so that swapping in any policy a push can bring never allocates.
pub const MAX_FEATURES: usize = 1024;

/// The largest |sⱼ| of a hitting state: positions in the room (30 m, 20 m up), speeds a
/// thrown ball has (50 m/s), T (5 s), τ_des within [`MAX_TARGET`] and spins a struck ball
/// has (1000 rad/s: human shots' p99). A policy must be finite for every state within
/// it ([`crate::policy::GaussianPolicy::check_bounded`]).
pub const STATE_BOUND: [f64; CONTEXT_DIM] = [
    30.0, 30.0, 20.0, 50.0, 50.0, 50.0, 5.0, MAX_TARGET, MAX_TARGET, 1000.0, 1000.0, 1000.0,
];

/// How finely each dimension of a state is known when rallyd meets it: about the error
/// of the estimate it comes from at a commit (positions and speeds from the filter, T
/// and τ_des exactly, the spin — read off a few tenths of a second of flight — to some
/// 30 rad/s). A policy's features resolve no dimension finer than this
/// (`rally_learner::initial_policy`), so that a state the estimate moves by its own
/// error stays where the policy was fitted.
pub const STATE_RESOLUTION: [f64; CONTEXT_DIM] = [
    0.005, 0.005, 0.005, 0.05, 0.05, 0.05, 0.001, 0.01, 0.01, 30.0, 30.0, 30.0,
];

/// How far a return clears the net by, at least, unless told otherwise, m: 0.2 and
/// 0.4 m left balls slower than planned in the net (the simulated arm lags the harder
/// strokes, those at the hitting area's edges most).
pub const CLEARANCE: f64 = 0.6;

/// The clearance the shipped demonstrations (config/demos, and config/promp.json fitted
/// to them) were made with, m: `rally promp demos`'s default.
pub const DEMO_CLEARANCE: f64 = 0.4;

/// ρ spans ±`WIDTH` σ of the ProMP at the hit (eqs. 5.6–5.7). The thesis takes 3; at 3
/// the deep returns of high balls that a stiff, late arm needs lay beyond the edge and
/// landed short, while 4 still keeps the via point among what the demonstrations cover.
/// A policy's θ means a stroke only through this width, so the learner and rallyd share
/// it as one constant rather than each reading a setting.
pub const WIDTH: f64 = 4.0;

/// Where T, the time until the ball reaches the plane, sits in the state.
pub const TO_GO_INDEX: usize = 6;

/// Where τ_des sits in the state (x and y; it lies on the floor).
pub const TARGET_INDICES: std::ops::Range<usize> = 7..9;

/// Where the ball's spin sits in the state, rad/s (world frame; zero when the filter
/// flies without spin).
pub const SPIN_INDICES: std::ops::Range<usize> = 9..12;

/// The furthest τ_des may lie from the world's origin in x or y, m: a target further
/// than any ball can fly is a typing error.
pub const MAX_TARGET: f64 = 100.0;

/// Whether τ_des = (x, y) is a target at all: finite, within [`MAX_TARGET`].
pub fn valid_target(target: [f64; 2]) -> bool {
    target
        .iter()
        .all(|v| v.is_finite() && v.abs() <= MAX_TARGET)
}

/// s = [x_b; ẋ_b; T; τ_des; ω_b]: the predicted ball at the plane, the time until it
/// gets there, where the returned ball should land (thesis ch. 5.6: one policy for
/// several targets), and the ball's spin (the strings' friction turns it into a change
/// of the return's velocity).
pub fn context(crossing: &Crossing, to_go: f64, target: [f64; 2]) -> [f64; CONTEXT_DIM] {
    let (p, v, w) = (crossing.position, crossing.velocity, crossing.spin);
    [
        p.x, p.y, p.z, v.x, v.y, v.z, to_go, target[0], target[1], w.x, w.y, w.z,
    ]
}

/// The ball a state s meets the strings with: its crossing's position, velocity and spin.
pub fn incoming_of(context: &[f64]) -> Incoming {
    let at = |i: usize| Vector3::new(context[i], context[i + 1], context[i + 2]);
    Incoming {
        position: at(0),
        velocity: at(3),
        spin: at(SPIN_INDICES.start),
    }
}
