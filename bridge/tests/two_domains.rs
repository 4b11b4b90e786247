//! Two stacks' worth of domains on one machine, joined only by Zenoh on the loopback: a
//! learner's domain pushes a policy through its bridge and the robot's to the robot's
//! rallyd, and the robot's episodes and telemetry come back; a peer at the open door (a
//! push and a target change), and one whose certificate another CA signed (its TLS
//! handshakes), are refused and counted, and rallyd's policy does not change.

use std::process::Output;
use std::time::Duration;

use rally_ipc::messages::BridgeStatus;
use rally_ipc::services;
use rally_testkit::{BridgeKeys, Domain, free_port, lab_ca, launch, next, within, workspace_root};

fn push(domain: &Domain) -> Output {
    let policy = workspace_root().join("testkit/corpus/policy-good.json");
    domain.rally(&[
        "policy",
        "push",
        &policy.to_string_lossy(),
        "--timeout",
        "5",
    ])
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn a_learner_pushes_through_two_bridges_and_only_authenticated_peers_command() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let lab = dir.path().join("lab");
    lab_ca(&lab, &["robot", "learner"]);
    let rogue = dir.path().join("rogue");
    lab_ca(&rogue, &["intruder"]);
    let (open, tls) = (free_port(), free_port());

    // The robot's domain: the simulated stack and a bridge that takes policy pushes from
    // authenticated peers.
    let robot = Domain::new("bridge_robot");
    let _stack = robot.stack();
    let robot_node = robot.node();
    let status = services::BRIDGE_STATUS.subscriber(&robot_node).unwrap();
    let _robot_bridge = robot.bridge(
        dir.path(),
        &BridgeKeys {
            stack: "wam",
            export: &["telemetry", "episodes"],
            accept: &["policy"],
            open_listen: vec![format!("tcp/127.0.0.1:{open}")],
            identity: Some((lab.clone(), "robot")),
            tls_listen: vec![format!("tls/127.0.0.1:{tls}")],
            ..BridgeKeys::default()
        },
    );
    // The learner's domain: no rallyd; its bridge serves the policy service and publishes
    // the robot's episodes and telemetry here.
    let learner = Domain::new("bridge_learner");
    let _learner_bridge = learner.bridge(
        dir.path(),
        &BridgeKeys {
            stack: "learner",
            import: &["episodes", "telemetry"],
            forward: &["policy"],
            identity: Some((lab.clone(), "learner")),
            tls_connect: vec![format!("tls/localhost:{tls}")],
            ..BridgeKeys::default()
        },
    );
    // A peer at the open door, and one with a certificate of another CA.
    let intruder = Domain::new("bridge_intruder");
    let _intruder_bridge = intruder.bridge(
        dir.path(),
        &BridgeKeys {
            stack: "intruder",
            forward: &["policy"],
            open_connect: vec![format!("tcp/127.0.0.1:{open}")],
            ..BridgeKeys::default()
        },
    );
    let impostor = Domain::new("bridge_impostor");
    let _impostor_bridge = impostor.bridge(
        dir.path(),
        &BridgeKeys {
            stack: "impostor",
            forward: &["policy"],
            identity: Some((rogue.clone(), "intruder")),
            tls_connect: vec![format!("tls/localhost:{tls}")],
            ..BridgeKeys::default()
        },
    );

    // The robot's bridge sees the learner at its TLS door and the intruder at its open
    // one; the impostor never connects.
    let connected = within(Duration::from_secs(20), || {
        let s: BridgeStatus = next(&status, Duration::from_millis(600))?;
        (s.authenticated_peers == 1 && s.open_peers == 1).then_some(s)
    });
    let seen = connected.expect("the learner and the intruder connect to the robot's bridge");
    assert_eq!(seen.peer_ids().count(), 2);

    let output = push(&learner);
    assert_eq!(output.status.code(), Some(0), "{}", text(&output.stderr));
    assert!(
        text(&output.stdout).contains("accepted: policy version 2"),
        "{}",
        text(&output.stdout)
    );

    // Telemetry and episodes come back: the learner's domain sees the robot's rallyd.
    let telemetry = services::TELEMETRY.subscriber(&learner.node()).unwrap();
    // The first sample may be one the bridge imported before the push took.
    let version = within(Duration::from_secs(5), || {
        next(&telemetry, Duration::from_millis(200))
            .map(|t| t.policy_version)
            .filter(|&v| v == 2)
    });
    assert_eq!(version, Some(2), "the robot's telemetry, imported");
    let episodes = services::EPISODES.subscriber(&learner.node()).unwrap();
    launch(&robot_node, [5.35, 0.0], 7);
    let episode = next(&episodes, Duration::from_secs(15)).expect("the robot's episode, imported");
    assert_eq!(episode.policy_version, 2);

    // Refused: at the open door with the reason, and without a lab certificate not at all.
    let output = push(&intruder);
    assert_eq!(output.status.code(), Some(3), "{}", text(&output.stderr));
    assert!(
        text(&output.stdout).contains("only from peers that authenticate")
            && text(&output.stdout).contains("version 2 keeps running"),
        "{}",
        text(&output.stdout)
    );
    // A target change straight at the open door: refused, with the bridge's reason.
    let open_door = format!("tcp/127.0.0.1:{open}");
    let output = intruder.rally(&["target", "1.0", "0.0", "--remote", &open_door]);
    assert_eq!(output.status.code(), Some(3), "{}", text(&output.stderr));
    assert!(
        text(&output.stdout)
            .contains("rejected: commands are taken only from peers that authenticate"),
        "{}",
        text(&output.stdout)
    );
    let output = push(&impostor);
    assert_eq!(
        output.status.code(),
        Some(3),
        "{}{}",
        text(&output.stdout),
        text(&output.stderr)
    );

    let refused = within(Duration::from_secs(5), || {
        let s: BridgeStatus = next(&status, Duration::from_millis(600))?;
        (s.refused >= 2 && s.refused_handshakes >= 1).then_some(s)
    })
    .expect("the robot's bridge counts the refusal");
    assert_eq!(
        refused.refused, 2,
        "one push and one target change reached the open door"
    );
    assert_eq!(
        refused.authenticated_peers, 1,
        "the impostor did not connect"
    );
    assert!(
        refused.refused_handshakes >= 1,
        "the impostor's handshakes are counted: {refused:?}"
    );
    let output = robot.rally(&["status", "--json"]);
    let status: serde_json::Value = serde_json::from_slice(&output.stdout).expect("status JSON");
    assert_eq!(
        status["policy_version"], 2,
        "rallyd kept the learner's policy"
    );
    assert_eq!(status["bridge"]["refused"], 2, "{status}");
    assert!(
        status["bridge"]["refused_handshakes"].as_u64() >= Some(1),
        "{status}"
    );
}
