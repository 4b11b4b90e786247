//! What the backend says about rallyd's commands, read every tick: its FAULT bit, its
//! rejections, and the last command sequence it accepted. The command sequence is
//! continued from the backend's, so a restarted rallyd is accepted at its first command;
//! a backend that rejects rallyd's commands (its count of rejections grows) and accepts
//! none for `control.rejection_timeout`, or accepted one rallyd never sent, is a fault
//! with the backend's reason. Commands merely not yet read — a backend that stalled for
//! a few milliseconds, within the state timeout — are no rejection.

use rally_ipc::messages::{JointState, faults, status};

pub struct BackendMonitor {
    rejection_timeout_ns: u64,
    /// The last command sequence rallyd used.
    sent: u64,
    /// The last the backend accepted, and when that last advanced (or caught up).
    accepted: u64,
    progress_ns: u64,
    /// The backend's rejection count when its accepted sequence last advanced: a
    /// rejection fault needs it to have grown since.
    rejections_at_progress: u64,
    /// Bits of `faults` this monitor raises.
    faults: u32,
    /// A command rallyd never sent was accepted.
    foreign: bool,
    /// Rejections keep their fault this long after the last (holds are accepted, so
    /// without it the fault would flicker with every retry).
    rejection_hold_ns: u64,
    rejected_ns: Option<u64>,
    /// The newest state's status, last rejection and rejection count.
    pub status: u32,
    pub rejection: u32,
    pub rejections: u64,
}

impl BackendMonitor {
    pub fn new(rejection_timeout: f64, rejection_hold: f64) -> Self {
        Self {
            rejection_timeout_ns: rally_ipc::to_ns(rejection_timeout),
            rejection_hold_ns: rally_ipc::to_ns(rejection_hold),
            rejected_ns: None,
            sent: 0,
            accepted: 0,
            progress_ns: 0,
            rejections_at_progress: 0,
            faults: 0,
            foreign: false,
            status: 0,
            rejection: 0,
            rejections: 0,
        }
    }

    /// Reads a state taken in at `wall_ns`; `new_backend` for the first of a backend.
    /// Call [`Self::judge`] once after the tick's states.
    pub fn observe(&mut self, state: &JointState, wall_ns: u64, new_backend: bool) {
        self.status = state.status;
        self.rejections = state.rejected_commands;
        // The last reason the backend gave, kept while it accepts holds.
        if state.last_rejection != 0 {
            self.rejection = state.last_rejection;
        }
        let accepted = state.command_sequence;
        if new_backend {
            // Continue where the backend is: after a restart of rallyd the backend
            // accepts the next command at once. u64::MAX leaves no next command.
            self.sent = self.sent.max(accepted);
            self.progress_ns = wall_ns;
        } else if accepted > self.sent {
            self.foreign = true;
        }
        if accepted == u64::MAX {
            // No command can follow it: locked out until the backend restarts.
            self.foreign = true;
        }
        if accepted > self.accepted || accepted == self.sent || new_backend {
            self.progress_ns = wall_ns;
            self.rejections_at_progress = state.rejected_commands;
        }
        self.accepted = accepted;
    }

    /// Judges the tick's states, taken in at `wall_ns`, as a whole: the states that
    /// queued while rallyd was preempted show commands the backend has since accepted,
    /// so only the newest of them says whether it is refusing.
    pub fn judge(&mut self, wall_ns: u64) {
        let mut faults = 0;
        if self.sent > self.accepted
            && self.rejections > self.rejections_at_progress
            && wall_ns.saturating_sub(self.progress_ns) > self.rejection_timeout_ns
        {
            self.rejected_ns = Some(wall_ns);
        }
        if self
            .rejected_ns
            .is_some_and(|at| wall_ns.saturating_sub(at) <= self.rejection_hold_ns)
        {
            faults |= faults::COMMANDS_REJECTED;
        }
        if self.status & status::FAULT != 0 {
            faults |= faults::BACKEND_FAULT;
        }
        // A foreign command seen once keeps the fault until rallyd's own are accepted.
        self.foreign &= self.accepted != self.sent || self.accepted == u64::MAX;
        if self.foreign {
            faults |= faults::FOREIGN_COMMANDS;
        }
        self.faults = faults;
    }

    /// The fault bits the backend's states raise.
    pub fn faults(&self) -> u32 {
        self.faults
    }

    /// The sequence of the next command.
    pub fn next_sequence(&mut self) -> u64 {
        self.sent = self.sent.saturating_add(1);
        self.sent
    }

    pub fn sent(&self) -> u64 {
        self.sent
    }

    pub fn accepted(&self) -> u64 {
        self.accepted
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rally_core::robot::REST;

    const MS: u64 = 1_000_000;

    fn state(accepted: u64) -> JointState {
        JointState::tracking(1, 0, REST, [0.0; 7], accepted)
    }

    impl BackendMonitor {
        /// One tick that takes `states` at `wall_ns`.
        fn tick(&mut self, states: &[JointState], wall_ns: u64, new_backend: bool) {
            for s in states {
                self.observe(s, wall_ns, new_backend);
            }
            self.judge(wall_ns);
        }
    }

    #[test]
    fn a_restarted_rallyd_continues_the_backends_sequence() {
        let mut monitor = BackendMonitor::new(0.01, 0.5);
        monitor.tick(&[state(5_300)], 0, true);
        assert_eq!(monitor.next_sequence(), 5_301);
        assert_eq!(monitor.faults(), 0);
    }

    #[test]
    fn rejections_for_longer_than_the_timeout_are_a_fault() {
        let mut monitor = BackendMonitor::new(0.01, 0.5);
        monitor.tick(&[state(0)], 0, true);
        for tick in 1..=10u64 {
            monitor.next_sequence();
            let mut rejected = state(0);
            rejected.status |= status::REJECTED;
            rejected.rejected_commands = tick;
            monitor.tick(&[rejected], tick * 2 * MS, false);
        }
        assert_eq!(monitor.faults(), faults::COMMANDS_REJECTED);
        // Accepted again: the fault holds for its half second, then clears.
        monitor.next_sequence();
        monitor.tick(&[state(monitor.sent())], 22 * MS, false);
        assert_eq!(monitor.faults(), faults::COMMANDS_REJECTED);
        monitor.next_sequence();
        monitor.tick(&[state(monitor.sent())], 600 * MS, false);
        assert_eq!(monitor.faults(), 0);
    }

    #[test]
    fn states_queued_while_rallyd_was_preempted_are_no_rejection() {
        let mut monitor = BackendMonitor::new(0.01, 0.5);
        monitor.tick(&[state(0)], 0, true);
        let sent = monitor.next_sequence();
        // rallyd stalls 15 ms; the backend published one state before it read the
        // command and then accepted it.
        monitor.tick(&[state(0), state(sent)], 15 * MS, false);
        assert_eq!(monitor.faults(), 0);
        // A backend that shows no progress in the newest state of the tick and counts
        // rejections refuses.
        monitor.next_sequence();
        let mut refusing = state(sent);
        refusing.rejected_commands = 1;
        monitor.tick(&[state(sent), refusing], 30 * MS, false);
        assert_eq!(monitor.faults(), faults::COMMANDS_REJECTED);
    }

    /// A backend that stalled 10–15 ms (within the state timeout) shows, in its first
    /// state after the stall, none of the commands rallyd sent meanwhile: it has not
    /// read them yet, and rejected none. No fault.
    #[test]
    fn a_stalled_backend_that_rejects_nothing_is_no_rejection() {
        let mut monitor = BackendMonitor::new(0.01, 0.5);
        monitor.tick(&[state(0)], 0, true);
        let mut wall = 0;
        for gap_ms in [10, 12, 15, 10, 14] {
            let accepted = monitor.next_sequence();
            wall += 2 * MS;
            monitor.tick(&[state(accepted)], wall, false);
            // Commands go out every 2 ms while the backend is silent.
            for _ in 0..gap_ms / 2 {
                monitor.next_sequence();
            }
            wall += gap_ms * MS;
            monitor.tick(&[state(accepted)], wall, false);
            assert_eq!(monitor.faults(), 0, "after a {gap_ms} ms stall");
        }
    }

    #[test]
    fn a_command_rallyd_never_sent_is_a_foreign_controller() {
        let mut monitor = BackendMonitor::new(0.01, 0.5);
        monitor.tick(&[state(0)], 0, true);
        monitor.next_sequence();
        monitor.tick(&[state(1)], 2 * MS, false);
        monitor.tick(&[state(u64::MAX)], 4 * MS, false);
        assert_eq!(
            monitor.faults() & faults::FOREIGN_COMMANDS,
            faults::FOREIGN_COMMANDS
        );
        // A backend left at u64::MAX locks any controller out: a fault from the start.
        let mut fresh = BackendMonitor::new(0.01, 0.5);
        fresh.tick(&[state(u64::MAX)], 0, true);
        assert_eq!(
            fresh.faults() & faults::FOREIGN_COMMANDS,
            faults::FOREIGN_COMMANDS
        );
    }
}
