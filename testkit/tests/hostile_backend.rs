//! The kit's own process, `rally-hostile`, behaves as the tests that use it assume: as a
//! backend it publishes joint states at rest on its own clock and mirrors an accepted
//! command into them. (An integration test here also makes `cargo test --workspace`
//! build the kit's binary, which cargo builds only for a package with one.)

use std::time::Duration;

use rally_core::robot::{DOF, REST};
use rally_ipc::messages::JointCommand;
use rally_ipc::services;
use rally_testkit::{Domain, next, within};

#[test]
fn the_hostile_backend_starts_at_rest_and_follows_an_accepted_command() {
    let domain = Domain::new("kit_hostile");
    let _backend = domain.start("rally-hostile", &["--seconds", "5"]);
    let node = domain.node();
    let states = within(Duration::from_secs(10), || {
        services::JOINT_STATE.subscriber(&node).ok()
    })
    .expect("the hostile backend offers joint states");
    let first = next(&states, Duration::from_secs(5)).expect("a first joint state");
    assert_eq!(first.q, REST, "it starts at the rest posture");
    let second = next(&states, Duration::from_secs(1)).expect("a second joint state");
    assert!(second.sequence > first.sequence && second.timestamp_ns > first.timestamp_ns);

    let commands = services::JOINT_COMMAND
        .publisher(&node)
        .expect("a command publisher");
    let mut target = REST;
    target[0] += 0.01;
    let command = JointCommand::track(1, second.timestamp_ns, target, [0.0; DOF], [0.0; DOF]);
    commands.send_copy(command).expect("the command goes out");
    let followed = within(Duration::from_secs(2), || {
        next(&states, Duration::from_millis(50)).filter(|s| s.command_sequence == 1)
    })
    .expect("the command is accepted");
    assert_eq!(
        followed.q, target,
        "a mirror backend reports the commanded q"
    );
}
