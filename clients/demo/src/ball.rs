//! One ball as the demo scores it: the sim's events of its launch and rallyd's episode
//! report folded into a [`Ball`], the scoreboard's row.

use rally_ipc::messages::{EpisodeReason, EpisodeReport, EventKind, ReturnFate, SimEvent};
use rally_ipc::to_seconds;
use serde::Serialize;

/// One ball, as the sim saw it and rallyd reported it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Ball {
    pub ball: usize,
    /// The true crossing of the hitting plane (y, z), if the ball got there.
    pub crossing: Option<[f64; 2]>,
    /// rallyd's predicted crossing at the commit, and whether it committed.
    pub predicted: Option<[f64; 2]>,
    pub committed: bool,
    /// Why rallyd let the ball go, when it did.
    pub let_go: Option<&'static str>,
    /// The racket sent the ball back (a sim contact with the ball leaving towards +x).
    pub hit: bool,
    /// The sim judged its landing in the opponent's half.
    pub returned: bool,
    /// It touched the net.
    pub net: bool,
    /// τ_des rallyd aimed this ball at.
    pub target: Option<[f64; 2]>,
    /// Where the ball first touched the floor.
    pub landing: Option<[f64; 3]>,
    /// rallyd's cost of the episode (eq. 5.5).
    pub cost: Option<f64>,
    /// rallyd's own judgement from the outgoing track: returned or not, and where it
    /// says the ball lands (None: not judged).
    pub judged_returned: Option<bool>,
    pub judged_landing: Option<[f64; 3]>,
    /// The policy version rallyd swung with.
    pub policy_version: Option<u64>,
}

impl Ball {
    /// Ball number `index` (from 1), aimed at `target`.
    pub fn new(index: usize, target: [f64; 2]) -> Self {
        Self {
            ball: index,
            target: Some(target),
            ..Self::default()
        }
    }

    /// One of the sim's events of this ball's launch.
    pub fn on_event(&mut self, e: &SimEvent) {
        match e.kind() {
            Some(EventKind::Crossing) => {
                self.crossing = Some([e.position[1], e.position[2]]);
            }
            Some(EventKind::Contact) if e.velocity[0] > 0.0 => self.hit = true,
            Some(EventKind::Net) => self.net = true,
            Some(EventKind::In) => self.returned = true,
            // The first touch of the floor is the landing; the bounces after it are not.
            Some(EventKind::Landing) if self.landing.is_none() => {
                self.landing = Some(e.position);
            }
            _ => {}
        }
    }

    /// rallyd's report of an episode. It is this ball's if it predicts a crossing after
    /// the launch (at `launched_at`, s); a ball let go — say, the previous one bouncing
    /// back — counts only while no swing is known.
    pub fn on_report(&mut self, report: &EpisodeReport, launched_at: f64) {
        if to_seconds(report.predicted_time_ns) < launched_at || self.committed {
            return;
        }
        self.committed = report.is_committed();
        self.let_go = (!report.is_committed())
            .then(|| report.reason().map_or("unknown", EpisodeReason::name));
        self.predicted = Some([report.predicted_position[1], report.predicted_position[2]]);
        self.cost = Some(report.cost);
        self.policy_version = Some(report.policy_version);
        if report.fate().is_some_and(|f| f != ReturnFate::Unjudged) {
            self.judged_returned = Some(report.is_returned());
            self.judged_landing = report.judged_landing[0]
                .is_finite()
                .then_some(report.judged_landing);
        }
    }
}
