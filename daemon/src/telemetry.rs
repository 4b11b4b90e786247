//! Telemetry: the loop's timing and the step's status in one message, assembled after
//! the tick's command is out (never inside the timed part), 10 Hz and at once when the
//! phase or the faults change.

use hdrhistogram::Histogram;
use rally_ipc::messages::{Phase, Telemetry};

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

    /// Whether telemetry is due this tick: every `EVERY` ticks (10 Hz), and at once when the
    /// phase or the faults change. Asked before the step's telemetry is assembled, so
    /// the ticks that send none build none.
    pub fn due(&mut self, phase: Phase, faults: u32) -> bool {
        let now = (phase as u32, faults);
        if !self.ticks.is_multiple_of(EVERY) && self.last_reported == Some(now) {
            return false;
        }
        self.last_reported = Some(now);
        true
    }

    /// The step's `telemetry` with the loop's timing added, numbered.
    pub fn stamp(&mut self, mut telemetry: Telemetry) -> Telemetry {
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
        telemetry.sequence = self.sequence;
        telemetry.ticks = self.ticks;
        telemetry.overruns = self.overruns;
        telemetry.jitter_p50_us = late(0.5);
        telemetry.jitter_p99_us = late(0.99);
        telemetry.jitter_p999_us = late(0.999);
        telemetry.jitter_max_us = late(1.0);
        telemetry.commit_p99_us = commit(0.99);
        telemetry.commit_max_us = commit(1.0);
        telemetry.loop_allocations = crate::allocator::loop_allocations();
        telemetry
    }
}
