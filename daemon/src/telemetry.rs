//! Telemetry: the loop's timing and the step's status in one message, assembled after
//! the tick's command is out (never inside the timed part), 10 Hz and at once when the
//! phase or the faults change.

use hdrhistogram::Histogram;
use rally_ipc::messages::Telemetry;

use crate::step::Status;

/// Ticks between two telemetry messages: 10 Hz at 500 Hz.
const EVERY: u64 = 50;

/// The loop's own measurements.
pub struct LoopTiming {
    /// Tick-start lateness against the deadline, ns (own timer only).
    lateness: Histogram<u64>,
    /// The duration of the ticks that committed, ns.
    commits: Histogram<u64>,
    measures_lateness: bool,
    pub ticks: u64,
    pub overruns: u64,
    sequence: u64,
    last_reported: Option<(u32, u32)>,
}

impl LoopTiming {
    /// `measures_lateness`: the pacer has deadlines (rallyd's own timer).
    pub fn new(measures_lateness: bool) -> Self {
        let histogram = || {
            Histogram::<u64>::new_with_bounds(1, 1_000_000_000, 3)
                .expect("1 ns to 1 s at 3 digits is a valid histogram")
        };
        Self {
            lateness: histogram(),
            commits: histogram(),
            measures_lateness,
            ticks: 0,
            overruns: 0,
            sequence: 0,
            last_reported: None,
        }
    }

    pub fn lateness(&mut self, late_ns: u64) {
        let _ = self.lateness.record(late_ns.max(1));
    }

    pub fn commit(&mut self, took_ns: u64) {
        let _ = self.commits.record(took_ns.max(1));
    }

    /// Telemetry for this tick, if it is due.
    pub fn due(&mut self, status: &Status) -> Option<Telemetry> {
        let now = (status.phase as u32, status.faults);
        if !self.ticks.is_multiple_of(EVERY) && self.last_reported == Some(now) {
            return None;
        }
        self.last_reported = Some(now);
        self.sequence += 1;
        let (lateness, measured) = (&self.lateness, self.measures_lateness);
        let late = |q: f64| {
            if measured && !lateness.is_empty() {
                lateness.value_at_quantile(q) as f64 / 1e3
            } else {
                f64::NAN
            }
        };
        let commits = &self.commits;
        let commit = |q: f64| {
            if !commits.is_empty() {
                commits.value_at_quantile(q) as f64 / 1e3
            } else {
                f64::NAN
            }
        };
        Some(Telemetry {
            sequence: self.sequence,
            timestamp_ns: status.timestamp_ns,
            phase: status.phase as u32,
            faults: status.faults,
            policy_version: status.policy_version,
            ticks: self.ticks,
            overruns: self.overruns,
            jitter_p50_us: late(0.5),
            jitter_p99_us: late(0.99),
            jitter_p999_us: late(0.999),
            jitter_max_us: late(1.0),
            commit_p99_us: commit(0.99),
            commit_max_us: commit(1.0),
            episodes: status.episodes,
            ball: status.ball,
            target: status.target,
            backend_status: status.backend_status,
            backend_rejection: status.backend_rejection,
            backend_rejections: status.backend_rejections,
            command_sequence: status.command_sequence,
            accepted_sequence: status.accepted_sequence,
            dropped_states: status.dropped_states,
            dropped_observations: status.dropped_observations,
            ipc_errors: status.ipc_errors,
            loop_allocations: crate::allocator::loop_allocations(),
        })
    }
}
