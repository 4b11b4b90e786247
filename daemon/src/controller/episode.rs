//! Where an episode stands: each phase carries what it needs, and only that.

use rally_core::movement::Handover;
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
    /// A ball is tracked; rallyd commits once its crossing is `lead` s ahead or less
    /// (this ball's T, drawn from `[hitting] horizon`; a timing may commit earlier).
    Tracking { lead: f64 },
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
    /// The crossing the stroke is aimed at (its time is `hit_time`), m.
    pub aimed: [f64; 3],
    /// The last re-aim's hand-over from the stroke before it (in the stroke's time).
    pub handover: Handover<DOF>,
    /// Whether this is the commit's own tick (observable as `Phase::Committed`).
    pub first_tick: bool,
    /// Whether the hitting time has passed (ball and racket recorded).
    pub hit_recorded: bool,
    /// The ball after the hitting time.
    pub watch: Watch,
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
    pub watch: Watch,
    /// After this, the ball is no longer watched and the report goes out, s.
    pub until: f64,
}

/// What the tracker shows of a ball after the hitting time: whether it turned back (was
/// hit), and where its outgoing track crossed the net's line.
#[derive(Clone, Copy, Debug)]
pub struct Watch {
    /// The least x seen: a ball moving back from it was hit.
    pub least_x: f64,
    /// The hit ball's previous observation (NaN before the first).
    pub previous: [f64; 3],
    /// Where the outgoing track crossed the net's line, (y, z) interpolated between the
    /// observations either side (NaN: not seen crossing it).
    pub at_net: [f64; 2],
}

impl Watch {
    pub const NOTHING_SEEN: Self = Self {
        least_x: f64::INFINITY,
        previous: [f64::NAN; 3],
        at_net: [f64::NAN; 2],
    };

    /// Takes an observation `p` of the hit ball; `net_x`, the net's line.
    pub fn outgoing(&mut self, p: [f64; 3], net_x: f64) {
        let [x0, y0, z0] = self.previous;
        if self.at_net[0].is_nan() && x0 < net_x && p[0] >= net_x {
            let s = (net_x - x0) / (p[0] - x0);
            self.at_net = [y0 + s * (p[1] - y0), z0 + s * (p[2] - z0)];
        }
        self.previous = p;
    }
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
