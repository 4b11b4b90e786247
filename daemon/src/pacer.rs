//! When the loop ticks. Three ways behind one interface:
//!
//! - [`OwnTimer`]: rallyd's own 500 Hz on absolute CLOCK_MONOTONIC deadlines; missed
//!   ticks are counted and skipped, never run back to back. What a robot runs.
//! - [`StateClocked::lockstep`]: one tick per new joint state, on the sim's clock (the
//!   sim advances one period per command); tests and demos, deterministic on a loaded
//!   machine.
//! - [`StateClocked::by_backend`]: one tick per new joint state in real time, as a
//!   robot's bus clocks libfranka's loop: it spins from `spin_us` before the next state
//!   is due.
//!
//! The per-state pacer still ticks once a period when states stop, on the wall clock,
//! so that the watchdog runs with the backend dead.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use rally_program::clock::{Deadlines, monotonic_ns};

/// A tick that is due.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Wake {
    /// CLOCK_MONOTONIC at the wake, ns.
    pub wall_ns: u64,
    /// How late against its deadline (own timer only).
    pub late_ns: Option<u64>,
    /// Deadlines missed before this one (own timer only).
    pub missed: u64,
}

pub trait Pacer {
    /// Waits for the next tick; `state_waiting` says whether a new joint state has
    /// arrived. None when `stop` was set while waiting.
    fn wait(&mut self, state_waiting: &mut dyn FnMut() -> bool, stop: &AtomicBool) -> Option<Wake>;

    /// Whether the backend's clock stands still between its states (a tick's time is
    /// the newest state's stamp), rather than running on with the wall clock.
    fn follows_states(&self) -> bool;

    fn name(&self) -> &'static str;
}

/// rallyd's own timer.
pub struct OwnTimer {
    deadlines: Deadlines,
}

impl OwnTimer {
    pub fn new(period_ns: u64, spin_ns: u64) -> Self {
        Self {
            deadlines: Deadlines::new(period_ns, spin_ns),
        }
    }
}

impl Pacer for OwnTimer {
    fn wait(&mut self, _: &mut dyn FnMut() -> bool, stop: &AtomicBool) -> Option<Wake> {
        let deadline = self.deadlines.wait(stop)?;
        Some(Wake {
            wall_ns: deadline.wall_ns,
            late_ns: Some(deadline.late_ns),
            missed: deadline.missed,
        })
    }

    fn follows_states(&self) -> bool {
        false
    }

    fn name(&self) -> &'static str {
        "real-time"
    }
}

/// How often a per-state pacer looks for a state while none is due.
const POLL: Duration = Duration::from_micros(20);

/// The watchdog of the per-state pacers: with states overdue, a tick once a period.
struct Watchdog {
    period_ns: u64,
    timeout_ns: u64,
    last_state_ns: u64,
    next_ns: u64,
}

impl Watchdog {
    fn new(period_ns: u64, timeout_ns: u64) -> Self {
        let now = monotonic_ns();
        Self {
            period_ns,
            timeout_ns,
            last_state_ns: now,
            next_ns: now,
        }
    }

    /// A tick for a state that arrived at `wall_ns`.
    fn state(&mut self, wall_ns: u64) -> Wake {
        self.last_state_ns = wall_ns;
        Wake {
            wall_ns,
            late_ns: None,
            missed: 0,
        }
    }

    /// A tick without a state, if states are overdue and a period has passed.
    fn overdue(&mut self, wall_ns: u64) -> Option<Wake> {
        if wall_ns.saturating_sub(self.last_state_ns) <= self.timeout_ns || wall_ns < self.next_ns {
            return None;
        }
        self.next_ns = wall_ns + self.period_ns;
        Some(Wake {
            wall_ns,
            late_ns: None,
            missed: 0,
        })
    }
}

/// One tick per new joint state: in lockstep on the sim's clock (the sim waits for each
/// command, so nothing is gained by spinning), or in real time as a robot's bus clocks
/// it, sleeping until `spin_ns` before the next state is due (a period after the last)
/// and spinning for it, so a state's command follows within the tick's own time.
pub struct StateClocked {
    watchdog: Watchdog,
    spin_ns: u64,
    name: &'static str,
}

impl StateClocked {
    /// Lockstep with the sim: `timeout_ns` without a state is a stale backend.
    pub fn lockstep(period_ns: u64, timeout_ns: u64) -> Self {
        Self {
            watchdog: Watchdog::new(period_ns, timeout_ns),
            spin_ns: 0,
            name: "lockstep",
        }
    }

    /// Clocked by a real-time backend's states.
    pub fn by_backend(period_ns: u64, timeout_ns: u64, spin_ns: u64) -> Self {
        Self {
            watchdog: Watchdog::new(period_ns, timeout_ns),
            spin_ns,
            name: "real-time, clocked by the backend,",
        }
    }
}

impl Pacer for StateClocked {
    fn wait(&mut self, state_waiting: &mut dyn FnMut() -> bool, stop: &AtomicBool) -> Option<Wake> {
        while !stop.load(Ordering::Relaxed) {
            let wall = monotonic_ns();
            if state_waiting() {
                return Some(self.watchdog.state(wall));
            }
            if let Some(wake) = self.watchdog.overdue(wall) {
                return Some(wake);
            }
            let due = self.watchdog.last_state_ns + self.watchdog.period_ns;
            if wall + self.spin_ns >= due && wall < due + self.spin_ns {
                std::hint::spin_loop();
            } else {
                std::thread::sleep(POLL);
            }
        }
        None
    }

    fn follows_states(&self) -> bool {
        true
    }

    fn name(&self) -> &'static str {
        self.name
    }
}
