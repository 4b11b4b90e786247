//! What the controller knows between ticks, apart from the room it works in: the
//! episode under way, a swing whose ball is still watched, the pause after a ball, τ_des,
//! the exploration's random stream and the counts. The estimators and the safety layer
//! keep their own state; the committer, the trajectory and the finished reports are
//! buffers, rewritten as they are used.

use rand::SeedableRng;
use rand::rngs::SmallRng;

use super::episode::{Episode, Pending};

/// The controller's state between ticks.
#[derive(Clone, Debug)]
pub(super) struct State {
    pub(super) episode: Episode,
    /// A played swing whose ball is still watched (hit, landing).
    pub(super) pending: Option<Pending>,
    /// Observations before this belong to a ball let go or hit, not to a new one.
    pub(super) ignore_until: f64,
    /// τ_des of the next commit, x and y on the floor (z is the config's).
    pub(super) target: [f64; 2],
    /// The exploration's draws and each ball's T.
    pub(super) rng: SmallRng,
    pub(super) policy_version: u64,
    /// The newest observation taken in, whatever became of it (for latency tracing).
    pub(super) observation_sequence: u64,
    /// The EKF's ball, position, velocity and k (NaN when not tracking).
    pub(super) estimate: [f64; 7],
    /// The spin that estimate flies with, rad/s (NaN with it).
    pub(super) spin: [f64; 3],
    /// Observations the outgoing filter has taken for the ball now watched.
    pub(super) outgoing_seen: usize,
    pub(super) counts: Counts,
}

/// What the controller has done since it started.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Counts {
    /// Episodes reported.
    pub(super) episodes: u64,
    /// Of those, balls returned (over the net and in).
    pub(super) returned: u64,
    /// Swings committed to.
    pub(super) commits: u64,
    /// Strokes under way aimed anew.
    pub(super) reaims: u64,
}

impl State {
    /// Held (no joint state yet), policy version 1, aiming at `target`, exploring from
    /// `seed`.
    pub(super) fn new(target: [f64; 2], seed: u64) -> Self {
        Self {
            episode: Episode::Held,
            pending: None,
            ignore_until: f64::NEG_INFINITY,
            target,
            rng: SmallRng::seed_from_u64(seed),
            policy_version: 1,
            observation_sequence: 0,
            estimate: [f64::NAN; 7],
            spin: [f64::NAN; 3],
            outgoing_seen: 0,
            counts: Counts::default(),
        }
    }
}
