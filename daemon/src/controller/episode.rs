//! Where an episode stands: each phase carries what it needs, and only that.

use rally_core::robot::DOF;
use rally_ipc::messages::{EpisodeReport, Phase};

/// The episode state machine: idle → tracking → swing → retract → idle, or held.
// The swing carries its report, which makes it the large variant; boxing it would
// allocate at every commit, inside the tick.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug)]
pub enum Episode {
    /// At rest, no ball.
    Idle,
    /// A ball is tracked; it is hit at this T before its crossing.
    Tracking { horizon: f64 },
    /// Playing the conditioned stroke.
    Swing(Swing),
    /// Going back to rest along a smooth path.
    Retract(Retract),
    /// The arm is told to hold: a fault, or no joint state yet. Leaving it means
    /// starting again from the arm as measured.
    Held,
}

#[derive(Clone, Copy, Debug)]
pub struct Swing {
    /// When the stroke started and how long it lasts (backend clock), s.
    pub start: f64,
    pub duration: f64,
    /// When the racket meets the ball (the stroke's hit phase), s.
    pub hit_time: f64,
    /// The arm's posture less the stroke's start: faded out over the start blend.
    pub offset: [f64; DOF],
    /// Whether this is the commit's own tick (observable as `Phase::Committed`).
    pub first_tick: bool,
    /// Whether the hitting time has passed (ball and racket recorded).
    pub hit_recorded: bool,
    /// The ball's least x seen after the hitting time: a ball moving back from it was hit.
    pub least_x: f64,
    pub report: EpisodeReport,
}

#[derive(Clone, Copy, Debug)]
pub struct Retract {
    pub from: [f64; DOF],
    pub start: f64,
    pub duration: f64,
}

/// A swing played, its report open until the ball has landed or is gone.
#[derive(Clone, Copy, Debug)]
pub struct Pending {
    pub report: EpisodeReport,
    /// The ball's least x seen after the hitting time: a ball moving back from it was hit.
    pub least_x: f64,
    /// After this, the ball is no longer watched and the report goes out, s.
    pub until: f64,
}

impl Episode {
    pub fn phase(&self) -> Phase {
        match self {
            Episode::Idle => Phase::Idle,
            Episode::Tracking { .. } => Phase::Tracking,
            Episode::Swing(swing) if swing.first_tick => Phase::Committed,
            Episode::Swing(_) => Phase::Swing,
            Episode::Retract(_) => Phase::Retract,
            Episode::Held => Phase::Fault,
        }
    }
}
