//! Time for real-time loops — rallyd's and a backend's: the wall clock, absolute
//! deadlines a period apart (clock_nanosleep with TIMER_ABSTIME, woken early and spun
//! to the deadline; a missed one counted and skipped, never run back to back), and the
//! real-time set-up. Written on libc: std has no absolute sleep, and these are a few
//! system calls.

use std::sync::atomic::{AtomicBool, Ordering};

/// CLOCK_MONOTONIC now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid out-pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The longest single sleep: a stop request is seen within this, whatever the signal
/// interrupted (it may be delivered to another thread and interrupt nothing).
const LONGEST_SLEEP_NS: u64 = 10_000_000;

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC: the kernel wakes the thread `spin_ns`
/// early, and it spins the rest, since the kernel's wake-up is late by tens to hundreds
/// of µs on a loaded machine. Returns how late it woke, ns, or None when `stop` was set
/// while it slept: a signal ends the sleep, never turns it into a spin.
pub fn sleep_until(deadline_ns: u64, spin_ns: u64, stop: &AtomicBool) -> Option<u64> {
    let early = deadline_ns.saturating_sub(spin_ns);
    loop {
        if stop.load(Ordering::Relaxed) {
            return None;
        }
        let now = monotonic_ns();
        if now >= early {
            break;
        }
        let until = early.min(now + LONGEST_SLEEP_NS);
        let ts = libc::timespec {
            tv_sec: (until / 1_000_000_000) as libc::time_t,
            tv_nsec: (until % 1_000_000_000) as libc::c_long,
        };
        // SAFETY: a valid timespec; an interrupted sleep returns EINTR and the loop
        // looks at `stop` before sleeping again.
        unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            );
        }
    }
    loop {
        let now = monotonic_ns();
        if now >= deadline_ns {
            return Some(now - deadline_ns);
        }
        std::hint::spin_loop();
    }
}

/// Deadlines a period apart on CLOCK_MONOTONIC, the first a period after the start.
#[derive(Clone, Copy, Debug)]
pub struct Deadlines {
    period_ns: u64,
    spin_ns: u64,
    next_ns: u64,
}

/// A deadline met.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Deadline {
    /// CLOCK_MONOTONIC at the wake, ns.
    pub wall_ns: u64,
    /// How late against the deadline, ns.
    pub late_ns: u64,
    /// Deadlines missed (skipped) before the next one.
    pub missed: u64,
}

impl Deadlines {
    /// Deadlines every `period_ns`, each woken `spin_ns` early and spun to.
    pub fn new(period_ns: u64, spin_ns: u64) -> Self {
        Self {
            period_ns,
            spin_ns,
            next_ns: monotonic_ns() + period_ns,
        }
    }

    /// Sleeps until the next deadline; None when `stop` was set while it slept. Once
    /// past it, deadlines already missed are counted and skipped: the next is the first
    /// still ahead.
    pub fn wait(&mut self, stop: &AtomicBool) -> Option<Deadline> {
        let late_ns = sleep_until(self.next_ns, self.spin_ns, stop)?;
        self.next_ns += self.period_ns;
        let now = monotonic_ns();
        let mut missed = 0;
        if now > self.next_ns {
            missed = (now - self.next_ns) / self.period_ns + 1;
            self.next_ns += missed * self.period_ns;
        }
        Some(Deadline {
            wall_ns: now,
            late_ns,
            missed,
        })
    }
}

/// What the real-time set-up achieved; every refusal is a warning, never an exit.
#[derive(Debug, Default)]
pub struct RealtimeReport {
    pub warnings: Vec<String>,
}

/// SCHED_FIFO at `priority` (0: skip), mlockall, CPU pinning, 1 ns timer slack.
pub fn setup_realtime(priority: i32, lock_memory: bool, cpu: Option<usize>) -> RealtimeReport {
    let mut report = RealtimeReport::default();
    let errno = std::io::Error::last_os_error;
    // SAFETY: plain system calls on the calling thread / process with valid arguments;
    // `cpu` is below CPU_SETSIZE (the config checks it).
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0);
        if lock_memory && libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) != 0 {
            report.warnings.push(format!(
                "mlockall refused ({}): memory may be paged",
                errno()
            ));
        }
        if priority > 0 {
            let param = libc::sched_param {
                sched_priority: priority,
            };
            if libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) != 0 {
                report.warnings.push(format!(
                    "SCHED_FIFO {priority} refused ({}): running SCHED_OTHER, expect more jitter",
                    errno()
                ));
            }
        }
        if let Some(cpu) = cpu.filter(|cpu| *cpu < libc::CPU_SETSIZE as usize) {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                report
                    .warnings
                    .push(format!("pinning to CPU {cpu} refused ({})", errno()));
            }
        }
    }
    report
}
