//! rallyd clocked by its backend (`--clocked-by-backend`), with this test as the backend:
//! it ticks once per state and answers each with a command computed from it, so a
//! command never names a state that was not sent, and states stopping is a fault.

mod common;

use std::collections::HashSet;
use std::time::Duration;

use common::{Domain, subscriber, timing};
use rally_core::ipc::messages::{JointCommand, JointState, Phase, Telemetry, faults};
use rally_core::ipc::{pub_sub, services};
use rallyd::config::RallydConfig;

#[test]
fn each_state_is_answered_by_a_command_of_its_own_and_silence_is_a_fault() {
    let _serial = timing();
    let domain = Domain::new("clocked");
    let node = domain.node();
    let states = pub_sub::<JointState>(&node, services::JOINT_STATE, 1)
        .unwrap()
        .publisher_builder()
        .create()
        .unwrap();
    let commands = subscriber::<JointCommand>(&node, services::JOINT_COMMAND, 0);
    let telemetry = subscriber::<Telemetry>(&node, services::TELEMETRY, 1);
    let _rallyd = domain.start(
        std::path::Path::new(env!("CARGO_BIN_EXE_rallyd")),
        &["--clocked-by-backend"],
    );
    let rest: [f64; 7] = std::array::from_fn(|j| RallydConfig::default().control.rest[j]);
    let (mut sent, mut answered) = (HashSet::new(), HashSet::new());
    let (mut strangers, mut twice) = (0, 0);
    // 2 s of states at 500 Hz, stamped 2 ms apart on the backend's own clock.
    for sequence in 1..=1000u64 {
        let stamp = 1_000_000_000 + sequence * 2_000_000;
        states
            .send_copy(JointState::tracking(sequence, stamp, rest, [0.0; 7], 0))
            .unwrap();
        sent.insert(stamp);
        std::thread::sleep(Duration::from_millis(2));
        while let Some(c) = commands.receive().unwrap() {
            if sent.contains(&c.timestamp_ns) {
                if !answered.insert(c.timestamp_ns) {
                    twice += 1;
                }
            } else {
                strangers += 1;
            }
        }
    }
    assert_eq!(strangers, 0, "commands for states never sent");
    // One tick per state: on its own 2 ms timer rallyd would answer some of these states,
    // sent a little over 2 ms apart, twice (only a stall past the 20 ms watchdog may here).
    assert!(twice <= 5, "{twice} states answered twice");
    // Once connected it answers every state (a VM may stall it for a few).
    assert!(
        answered.len() > 900,
        "{} of 1000 states answered",
        answered.len()
    );
    // The backend goes silent: past the 20 ms timeout rallyd holds and reports the fault.
    let fault = common::within(Duration::from_secs(2), || {
        telemetry
            .receive()
            .unwrap()
            .filter(|t| t.phase == Phase::Fault as u32)
            .map(|t| *t)
    })
    .expect("a fault once states stop");
    assert!(fault.faults & faults::BACKEND_STALE != 0);
}
