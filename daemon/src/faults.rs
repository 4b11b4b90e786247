//! Which faults hold the arm. A fault is entered the tick its cause is seen and left once
//! the cause has been gone for `control.fault_clear`: a cause that flickers (stamps bad
//! every other state) holds one fault, not one per tick. Every entry and exit is counted
//! and queued for the log, which a thread off the loop writes; nothing here allocates.

use rally_ipc::messages::faults::{self, FAULT_KINDS};

/// Faults entered and left at one tick, for the log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FaultChange {
    /// The backend's clock at the tick, ns.
    pub at_ns: u64,
    /// Bits entered at this tick, and bits left.
    pub entered: u32,
    pub left: u32,
    /// The bits that hold after it.
    pub active: u32,
}

/// Changes the log has not taken yet, at most this many (older ones are dropped and
/// counted: the log falls behind only if its thread is starved for seconds).
const QUEUED: usize = 16;

pub struct Faults {
    clear_ns: u64,
    /// When each kind's cause was last seen, wall clock ns (None: not active).
    seen_ns: [Option<u64>; FAULT_KINDS],
    active: u32,
    /// Times each kind was entered since rallyd started.
    entered: [u64; FAULT_KINDS],
    queue: [FaultChange; QUEUED],
    queued: usize,
    /// Changes dropped because the log fell behind.
    pub unlogged: u64,
}

impl Faults {
    pub fn new(clear: f64) -> Self {
        Self {
            clear_ns: rally_ipc::to_ns(clear),
            seen_ns: [None; FAULT_KINDS],
            active: 0,
            entered: [0; FAULT_KINDS],
            queue: [FaultChange {
                at_ns: 0,
                entered: 0,
                left: 0,
                active: 0,
            }; QUEUED],
            queued: 0,
            unlogged: 0,
        }
    }

    /// The causes seen at a tick at `wall_ns` (the backend's clock `now_ns`); returns
    /// the faults that hold after it.
    pub fn update(&mut self, causes: u32, wall_ns: u64, now_ns: u64) -> u32 {
        let before = self.active;
        for (kind, seen) in self.seen_ns.iter_mut().enumerate() {
            let bit = 1u32 << kind;
            if causes & bit != 0 {
                *seen = Some(wall_ns);
            } else if seen.is_some_and(|at| wall_ns.saturating_sub(at) > self.clear_ns) {
                *seen = None;
            }
        }
        self.active = (0..FAULT_KINDS)
            .filter(|kind| self.seen_ns[*kind].is_some())
            .fold(0, |bits, kind| bits | 1 << kind);
        let (entered, left) = (self.active & !before, before & !self.active);
        for kind in 0..FAULT_KINDS {
            if entered & (1 << kind) != 0 {
                self.entered[kind] += 1;
            }
        }
        if entered != 0 || left != 0 {
            self.queue_change(FaultChange {
                at_ns: now_ns,
                entered,
                left,
                active: self.active,
            });
        }
        self.active
    }

    fn queue_change(&mut self, change: FaultChange) {
        if self.queued == QUEUED {
            self.queue.rotate_left(1);
            self.queued -= 1;
            self.unlogged += 1;
        }
        self.queue[self.queued] = change;
        self.queued += 1;
    }

    /// The oldest change the log has not taken.
    pub fn take_change(&mut self) -> Option<FaultChange> {
        if self.queued == 0 {
            return None;
        }
        let first = self.queue[0];
        self.queue.rotate_left(1);
        self.queued -= 1;
        Some(first)
    }

    /// The faults that hold ([`faults`] bits).
    pub fn active(&self) -> u32 {
        self.active
    }

    /// Times each kind was entered, by bit position.
    pub fn entered(&self) -> [u64; FAULT_KINDS] {
        self.entered
    }
}

/// `change` as a line of rallyd's log: "fault at 12.345 s: entered backend_stale; holding:
/// backend_stale".
pub fn describe(change: &FaultChange) -> String {
    let names = |bits: u32| faults::names(bits).collect::<Vec<_>>().join(", ");
    let mut line = format!("fault at {:.3} s:", rally_ipc::to_seconds(change.at_ns));
    if change.entered != 0 {
        line += &format!(" entered {}", names(change.entered));
    }
    if change.left != 0 {
        line += &format!(
            "{} left {}",
            if change.entered != 0 { ";" } else { "" },
            names(change.left)
        );
    }
    if change.active == 0 {
        line += "; none holds: the arm resumes from where it stopped";
    } else {
        line += &format!("; holding: {}", names(change.active));
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;
    use rally_ipc::messages::faults::{BACKEND_STALE, COMMANDS_REJECTED};

    const MS: u64 = 1_000_000;

    /// A cause that comes and goes every other tick for 100 ms is one fault, entered
    /// once and left once, 50 ms after the cause was last seen.
    #[test]
    fn a_flickering_cause_is_one_fault_left_once_it_has_been_gone_for_the_clear_time() {
        let mut faults = Faults::new(0.05);
        let mut changes = Vec::new();
        let mut active_at = Vec::new();
        for tick in 0..200u64 {
            let wall = tick * 2 * MS;
            let cause = if tick < 50 && tick % 2 == 0 {
                BACKEND_STALE
            } else {
                0
            };
            active_at.push(faults.update(cause, wall, wall) != 0);
            while let Some(change) = faults.take_change() {
                changes.push(change);
            }
        }
        assert_eq!(changes.len(), 2, "{changes:?}");
        assert_eq!(changes[0].entered, BACKEND_STALE);
        assert_eq!(changes[1].left, BACKEND_STALE);
        // Last seen at tick 48 (96 ms): left at the first tick more than 50 ms later.
        assert_eq!(changes[1].at_ns, 148 * MS);
        assert_eq!(faults.entered()[0], 1);
        assert!(active_at[..74].iter().all(|a| *a) && !active_at[74]);
        assert!(describe(&changes[0]).contains("entered backend_stale"));
        assert!(describe(&changes[1]).contains("none holds"));
    }

    #[test]
    fn each_kind_is_counted_by_itself() {
        let mut faults = Faults::new(0.0);
        faults.update(BACKEND_STALE | COMMANDS_REJECTED, 0, 0);
        faults.update(0, 10 * MS, 10 * MS);
        faults.update(COMMANDS_REJECTED, 20 * MS, 20 * MS);
        let entered = faults.entered();
        assert_eq!((entered[0], entered[3]), (1, 2));
    }
}
