//! `rally-sim` as a process: real iceoryx2 shared memory between it and this test, each
//! test under its own file prefix so they run in parallel and leave nothing behind.

use std::time::{Duration, Instant};

use rally_ipc::messages::{
    CommandMode, CommandRejection, EventKind, JointCommand, JointState, LaunchRequest,
    LaunchResponse, SimEvent, status,
};
use rally_ipc::{Node, Publisher, Subscriber, services};
use rally_testkit::{Domain, Process, within};

const REST: [f64; 7] = rally_core::robot::REST;

/// rally-sim, driven by this test as its controller.
struct Sim {
    process: Process,
    node: Node,
    commands: Publisher<JointCommand>,
    states: Subscriber<JointState>,
    events: Subscriber<SimEvent>,
    sequence: u64,
    last: Option<JointState>,
}

impl Sim {
    fn start(domain: &Domain, mode: &str) -> Self {
        let node = domain.node();
        let mut sim = Self {
            commands: services::JOINT_COMMAND.publisher(&node).unwrap(),
            states: services::JOINT_STATE.subscriber(&node).unwrap(),
            events: services::SIM_EVENTS.subscriber(&node).unwrap(),
            process: domain.start("rally-sim", &[mode]),
            node,
            sequence: 0,
            last: None,
        };
        sim.last = Some(
            sim.next_state(Duration::from_secs(10))
                .expect("the sim's first state"),
        );
        sim
    }

    /// The next state newer than the last one seen.
    fn next_state(&mut self, within: Duration) -> Option<JointState> {
        let until = Instant::now() + within;
        let newest = self.last.map_or(0, |s| s.sequence);
        while Instant::now() < until {
            while let Some(sample) = self.states.receive().unwrap() {
                if sample.sequence > newest {
                    self.last = Some(*sample);
                    return self.last;
                }
            }
            std::thread::sleep(Duration::from_micros(50));
        }
        None
    }

    /// The newest state queued now, without waiting.
    fn newest_state(&mut self) -> Option<JointState> {
        while let Some(sample) = self.states.receive().unwrap() {
            self.last = Some(*sample);
        }
        self.last
    }

    fn now(&self) -> u64 {
        self.last.map_or(0, |s| s.timestamp_ns)
    }

    /// Sends `command` and, in lockstep, waits for the period it buys.
    fn send(&mut self, mut command: JointCommand) -> JointState {
        if command.sequence == 0 {
            self.sequence += 1;
            command.sequence = self.sequence;
        }
        self.commands.send_copy(command).unwrap();
        self.next_state(Duration::from_secs(5))
            .expect("a state per command")
    }

    fn track(&mut self, q: [f64; 7]) -> JointState {
        let command = JointCommand::track(0, self.now(), q, [0.0; 7], [0.0; 7]);
        self.send(command)
    }

    fn launch(&self, request: LaunchRequest) -> LaunchResponse {
        let client = services::LAUNCH.client(&self.node).unwrap();
        let pending = client.send_copy(request).unwrap();
        within(Duration::from_secs(5), || {
            pending.receive().unwrap().map(|r| *r)
        })
        .expect("a launch response")
    }

    fn stop(mut self) -> std::process::ExitStatus {
        self.process.terminate().0
    }
}

/// Lockstep: each command advances the sim clock by exactly one period; bad commands are
/// rejected, counted and named, the arm keeping its last good one.
#[test]
fn lockstep_advances_one_period_per_command_and_rejects_bad_ones() {
    let domain = Domain::new("lockstep");
    let mut sim = Sim::start(&domain, "--lockstep");
    let start = sim.now();
    for k in 1..=50u64 {
        let state = sim.track(REST);
        assert_eq!(state.timestamp_ns, start + k * 2_000_000, "period {k}");
        assert!(state.status & status::TRACKING != 0);
    }
    let mut bad = JointCommand::track(0, sim.now(), REST, [0.0; 7], [0.0; 7]);
    bad.q[1] = f64::NAN;
    let state = sim.send(bad);
    assert_eq!(state.last_rejection, CommandRejection::NonFinite as u32);
    let mut bad = JointCommand::track(0, sim.now(), REST, [0.0; 7], [0.0; 7]);
    bad.mode = 9;
    assert_eq!(
        sim.send(bad).last_rejection,
        CommandRejection::UnknownMode as u32
    );
    let stale = JointCommand::track(
        0,
        sim.now().saturating_sub(1_000_000_000),
        REST,
        [0.0; 7],
        [0.0; 7],
    );
    let state = sim.send(stale);
    assert_eq!(state.last_rejection, CommandRejection::Stale as u32);
    assert_eq!(state.rejected_commands, 3);
    assert!(state.status & status::REJECTED != 0);
    let state = sim.track(REST);
    assert_eq!(
        state.status & status::REJECTED,
        0,
        "a good command clears the flag"
    );
    let mut hold = JointCommand::track(0, sim.now(), REST, [0.0; 7], [0.0; 7]);
    hold.mode = CommandMode::Hold as u32;
    assert!(sim.send(hold).status & status::HOLDING != 0);
    assert!(sim.stop().success(), "SIGTERM ends it cleanly");
}

/// A launch is answered, and its events arrive on the sim clock as the sim runs.
#[test]
fn a_launched_ball_crosses_and_lands() {
    let domain = Domain::new("launch");
    let mut sim = Sim::start(&domain, "--lockstep");
    let response = sim.launch(LaunchRequest {
        target: [-0.4, 0.9],
        has_target: 1,
        has_seed: 1,
        seed: 3,
        ..LaunchRequest::LAUNCHERS
    });
    assert_eq!(response.launch_id, 1);
    assert!(response.drag > 0.1 && response.radius == 0.02);
    let mut kinds = Vec::new();
    let mut crossing = None;
    for _ in 0..1500 {
        sim.track(REST);
        while let Some(event) = sim.events.receive().unwrap() {
            if event.launch_id == response.launch_id {
                kinds.push(event.kind);
                if event.kind() == Some(EventKind::Crossing) {
                    crossing = Some(*event);
                }
            }
        }
        if kinds.contains(&(EventKind::Landing as u32)) {
            break;
        }
    }
    assert_eq!(
        kinds.first(),
        Some(&(EventKind::Launch as u32)),
        "{kinds:?}"
    );
    let crossing = crossing.expect("the ball crosses the hitting plane");
    // It was aimed at (−0.4, 0.9) on the plane x = 0.6, half a metre from the racket at rest.
    assert!((crossing.position[0] - 0.6).abs() < 1e-9);
    assert!(
        (crossing.position[1] + 0.4).abs() < 0.01 && (crossing.position[2] - 0.9).abs() < 0.01,
        "{:?}",
        crossing.position
    );
    assert!(kinds.contains(&(EventKind::Landing as u32)), "{kinds:?}");
}

/// Real time: when commands stop the arm holds and the state says so; it resumes.
#[test]
fn when_commands_stop_the_arm_holds_and_resumes() {
    let domain = Domain::new("timeout");
    let mut sim = Sim::start(&domain, "--realtime");
    for _ in 0..20 {
        let state = sim.track(REST);
        assert_eq!(state.status & status::COMMAND_TIMEOUT, 0);
    }
    std::thread::sleep(Duration::from_millis(200));
    let quiet = sim.newest_state().expect("states keep coming");
    assert!(
        quiet.status & status::COMMAND_TIMEOUT != 0 && quiet.status & status::HOLDING != 0,
        "{:b}",
        quiet.status
    );
    let resumed = sim.track(REST);
    let resumed = if resumed.status & status::TRACKING != 0 {
        resumed
    } else {
        sim.next_state(Duration::from_secs(1)).unwrap()
    };
    assert!(
        resumed.status & status::TRACKING != 0,
        "{:b}",
        resumed.status
    );
    assert!(sim.stop().success());
}
