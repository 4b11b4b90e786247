//! rallyd when things go wrong, with real processes: the sim killed mid-swing, SIGTERM
//! mid-swing, rallyd itself killed and restarted.

use std::time::{Duration, Instant};

use rally_ipc::messages::{Phase, Telemetry, faults};
use rally_ipc::{Node, Subscriber, services};
use rally_testkit::{Domain, launch};

struct Watcher {
    node: Node,
    telemetry: Subscriber<Telemetry>,
}

impl Watcher {
    fn new(domain: &Domain) -> Self {
        let node = domain.node();
        let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
        Self { node, telemetry }
    }

    /// Waits (wall clock) for telemetry that satisfies `done`; the time it took.
    fn until(
        &self,
        within: Duration,
        done: impl Fn(&Telemetry) -> bool,
    ) -> Option<(Telemetry, Duration)> {
        let start = Instant::now();
        while start.elapsed() < within {
            while let Some(t) = self.telemetry.receive().unwrap() {
                let t = *t;
                if done(&t) {
                    return Some((t, start.elapsed()));
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        None
    }

    /// Throws a ball at the area's centre and waits until rallyd swings at it.
    fn launch_and_wait_for_the_swing(&self) {
        launch(&self.node, [0.0, 1.1], 9);
        self.until(Duration::from_secs(20), |t| t.phase() == Some(Phase::Swing))
            .expect("rallyd swings");
    }
}

/// The sim killed with SIGKILL mid-swing: the sim clock stops, rallyd's wall-clock
/// watchdog puts it into fault within its lockstep timeout and 50 ms, and it recovers
/// when a new sim starts.
#[test]
fn a_sim_killed_mid_swing_is_a_fault_rallyd_recovers_from() {
    let _serial = Domain::timing();
    let domain = Domain::new("kill_sim");
    let watcher = Watcher::new(&domain);
    let mut stack = domain.stack();
    watcher.launch_and_wait_for_the_swing();
    stack.sim.kill();
    let (fault, took) = watcher
        .until(Duration::from_secs(2), |t| t.phase() == Some(Phase::Fault))
        .expect("rallyd faults");
    assert!(fault.faults & faults::BACKEND_STALE != 0);
    eprintln!("fault {took:?} after the kill");
    let timeout = rallyd::config::ControlConfig::default().lockstep_state_timeout;
    assert!(
        took < Duration::from_secs_f64(timeout + 0.05),
        "fault after {took:?}"
    );
    let _again = domain.sim();
    watcher
        .until(Duration::from_secs(10), |t| {
            t.faults == 0 && t.phase() != Some(Phase::Fault)
        })
        .expect("rallyd recovers with a new sim");
}

/// SIGTERM mid-swing: rallyd finishes the swing, retracts to rest and exits 0 — promptly:
/// in real time that is the rest of the swing and the 1 s retract; in lockstep it takes
/// as long as the sim needs for them, well under a second on a quiet machine, so the
/// bound only catches a daemon that hangs (a VM whose host steals CPU slows lockstep).
#[test]
fn sigterm_mid_swing_ends_at_rest_with_exit_zero() {
    let _serial = Domain::timing();
    let domain = Domain::new("sigterm");
    let watcher = Watcher::new(&domain);
    let mut stack = domain.stack();
    watcher.launch_and_wait_for_the_swing();
    let (status, took) = stack.rallyd.terminate();
    assert!(status.success(), "{status}");
    assert!(took < Duration::from_secs(5), "took {took:?}");
    // It left only once back at rest: its last word was idle.
    let mut last = None;
    while let Some(t) = watcher.telemetry.receive().unwrap() {
        last = Some(t.phase);
    }
    assert_eq!(last, Some(Phase::Idle as u32));
}

/// rallyd killed with SIGKILL and started again: no manual clean-up, it runs.
#[test]
fn a_restart_after_kill_nine_just_works() {
    let _serial = Domain::timing();
    let domain = Domain::new("restart");
    let watcher = Watcher::new(&domain);
    let _sim = domain.sim();
    let mut first = domain.rallyd(&[]);
    watcher
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("rallyd runs");
    first.kill();
    let _ = first.0.wait();
    // Whatever the first one published is old news.
    while watcher.telemetry.receive().unwrap().is_some() {}
    let _second = domain.rallyd(&[]);
    watcher
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("the restarted rallyd runs");
}
