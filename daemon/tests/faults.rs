//! rallyd when things go wrong, with real processes: the sim killed mid-swing, SIGTERM
//! mid-swing, rallyd itself killed and restarted.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rally_core::ipc::messages::{LaunchRequest, LaunchResponse, Phase, Telemetry, faults};
use rally_core::ipc::{PREFIX_VARIABLE, open_node_with_prefix, pub_sub, remove_domain, services};

struct Domain(String);

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = remove_domain(&self.0);
    }
}

struct Process(Child);

impl Process {
    fn signal(&mut self, signal: &str) {
        let _ = Command::new("kill")
            .args([signal, &self.0.id().to_string()])
            .status();
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn sibling(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_rallyd")).with_file_name(name)
}

fn start(domain: &Domain, program: &Path, args: &[&str]) -> Process {
    Process(
        Command::new(program)
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .args(args)
            .env(PREFIX_VARIABLE, &domain.0)
            .stderr(Stdio::null())
            .stdout(Stdio::null())
            .spawn()
            .expect("starts"),
    )
}

fn rallyd(domain: &Domain) -> Process {
    start(
        domain,
        Path::new(env!("CARGO_BIN_EXE_rallyd")),
        &["--lockstep"],
    )
}

struct Watcher {
    node: Node<ipc::Service>,
    telemetry: Subscriber<ipc::Service, Telemetry, ()>,
}

impl Watcher {
    fn new(domain: &Domain) -> Self {
        let node = open_node_with_prefix("test", Some(&domain.0)).unwrap();
        let telemetry = pub_sub::<Telemetry>(&node, services::TELEMETRY, 1)
            .unwrap()
            .subscriber_builder()
            .create()
            .unwrap();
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
                if done(&t) {
                    return Some((*t, start.elapsed()));
                }
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        None
    }

    fn launch(&self) {
        let name: ServiceName = services::LAUNCH.try_into().unwrap();
        let client = self
            .node
            .service_builder(&name)
            .request_response::<LaunchRequest, LaunchResponse>()
            .max_clients(16)
            .open_or_create()
            .unwrap()
            .client_builder()
            .create()
            .unwrap();
        let pending = client
            .send_copy(LaunchRequest {
                speed: 0.0,
                target: [0.0, 1.1],
                has_target: 1,
                has_seed: 1,
                seed: 9,
            })
            .unwrap();
        let until = Instant::now() + Duration::from_secs(5);
        while Instant::now() < until {
            if pending.receive().unwrap().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        panic!("no launch answer");
    }
}

fn domain(test: &str) -> Domain {
    Domain(format!("rally_f_{}_{test}_", std::process::id()))
}

fn swinging(t: &Telemetry) -> bool {
    t.phase == Phase::Swing as u32
}

/// The sim killed with SIGKILL mid-swing: the sim clock stops, rallyd's wall-clock
/// watchdog puts it into fault within 50 ms, and it recovers when a new sim starts.
#[test]
fn a_sim_killed_mid_swing_is_a_fault_rallyd_recovers_from() {
    let domain = domain("kill_sim");
    let watcher = Watcher::new(&domain);
    let mut sim = start(&domain, &sibling("rally-sim"), &["--lockstep"]);
    let _rallyd = rallyd(&domain);
    let _tracker = start(
        &domain,
        &sibling("rally"),
        &["tracker", "--source", "sim", "--dropout", "0"],
    );
    std::thread::sleep(Duration::from_millis(500));
    watcher.launch();
    watcher
        .until(Duration::from_secs(20), swinging)
        .expect("rallyd swings");
    sim.signal("-KILL");
    let (fault, took) = watcher
        .until(Duration::from_secs(2), |t| t.phase == Phase::Fault as u32)
        .expect("rallyd faults");
    assert!(fault.faults & faults::BACKEND_STALE != 0);
    eprintln!("fault {took:?} after the kill");
    assert!(took < Duration::from_millis(50), "fault after {took:?}");
    let _again = start(&domain, &sibling("rally-sim"), &["--lockstep"]);
    watcher
        .until(Duration::from_secs(10), |t| {
            t.faults == 0 && t.phase != Phase::Fault as u32
        })
        .expect("rallyd recovers with a new sim");
}

/// SIGTERM mid-swing: rallyd finishes the swing, retracts to rest and exits 0 within 1 s.
#[test]
fn sigterm_mid_swing_ends_at_rest_with_exit_zero() {
    let domain = domain("sigterm");
    let watcher = Watcher::new(&domain);
    let _sim = start(&domain, &sibling("rally-sim"), &["--lockstep"]);
    let mut daemon = rallyd(&domain);
    let _tracker = start(
        &domain,
        &sibling("rally"),
        &["tracker", "--source", "sim", "--dropout", "0"],
    );
    std::thread::sleep(Duration::from_millis(500));
    watcher.launch();
    watcher
        .until(Duration::from_secs(20), swinging)
        .expect("rallyd swings");
    let start_time = Instant::now();
    daemon.signal("-TERM");
    let status = daemon.0.wait().unwrap();
    assert!(status.success(), "{status}");
    assert!(
        start_time.elapsed() < Duration::from_secs(1),
        "took {:?}",
        start_time.elapsed()
    );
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
    let domain = domain("restart");
    let watcher = Watcher::new(&domain);
    let _sim = start(&domain, &sibling("rally-sim"), &["--lockstep"]);
    let mut first = rallyd(&domain);
    watcher
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("rallyd runs");
    first.signal("-KILL");
    let _ = first.0.wait();
    // Whatever the first one published is old news.
    while watcher.telemetry.receive().unwrap().is_some() {}
    let _second = rallyd(&domain);
    watcher
        .until(Duration::from_secs(10), |t| t.ticks > 100)
        .expect("the restarted rallyd runs");
}
