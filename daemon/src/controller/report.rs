//! Episode reports: an empty one (nothing measured yet), the cost of a finished one, and
//! the few a tick may finish.

use nalgebra::Vector3;
use rally_core::hitting::{ACTION_DIM, CONTEXT_DIM, HitOutcome, TARGET, cost as thesis_cost};
use rally_ipc::messages::EpisodeReport;

/// A report with nothing measured: every measurement NaN, no hit, no landing.
pub fn empty() -> EpisodeReport {
    EpisodeReport {
        sequence: 0,
        timestamp_ns: 0,
        committed: 0,
        reason: 0,
        policy_version: 0,
        context: [f64::NAN; CONTEXT_DIM],
        theta: [f64::NAN; ACTION_DIM],
        rho: [f64::NAN; ACTION_DIM],
        predicted_time_ns: 0,
        predicted_position: [f64::NAN; 3],
        ball_at_hit: [f64::NAN; 3],
        racket_at_hit: [f64::NAN; 3],
        hit: 0,
        has_landing: 0,
        landing: [f64::NAN; 3],
        cost: f64::NAN,
    }
}

/// The thesis's cost (eq. 5.5) to the target in the episode's state; NaN when ball or
/// racket at the hit were not measured (a ball let go, a swing cut short).
pub fn cost(report: &EpisodeReport, target_z: f64) -> f64 {
    let target = Vector3::new(
        report.context[TARGET.start],
        report.context[TARGET.start + 1],
        target_z,
    );
    let outcome = HitOutcome {
        ball_at_hit: Vector3::from(report.ball_at_hit),
        racket_at_hit: Vector3::from(report.racket_at_hit),
        landing: (report.has_landing == 1).then(|| Vector3::from(report.landing)),
        // Eq. 5.5 as the thesis has it scores any landing, returned or not.
        returned: false,
    };
    thesis_cost(&outcome, &target)
}

/// The reports finished in one tick (rarely more than one: a fault can end a swing's
/// open report and a tracked ball at once), taken in order.
#[derive(Clone, Copy, Debug)]
pub struct Finished {
    reports: [EpisodeReport; Self::CAPACITY],
    len: usize,
}

impl Finished {
    const CAPACITY: usize = 4;

    pub fn new() -> Self {
        Self {
            reports: [empty(); Self::CAPACITY],
            len: 0,
        }
    }

    /// Queues `report`; beyond the capacity the oldest waiting one is dropped (a tick
    /// never finishes more than two).
    pub fn push(&mut self, report: EpisodeReport) {
        if self.len == Self::CAPACITY {
            self.reports.rotate_left(1);
            self.len -= 1;
        }
        self.reports[self.len] = report;
        self.len += 1;
    }

    /// The oldest waiting report.
    pub fn pop(&mut self) -> Option<EpisodeReport> {
        if self.len == 0 {
            return None;
        }
        let first = self.reports[0];
        self.reports.rotate_left(1);
        self.len -= 1;
        Some(first)
    }
}
