//! Two stacks' worth of domains on one machine, joined only by Zenoh on the loopback: a
//! learner's domain pushes a policy through its bridge and the robot's to the robot's
//! rallyd, and the robot's episodes and telemetry come back; a peer at the open door (its
//! queries for a push), and one whose certificate another CA signed (its TLS
//! handshakes), are refused and counted, and rallyd's policy does not change. And the
//! open door is read-only: a certificate-less peer's observations, replayed telemetry
//! and fake policy service reach no one.

use std::process::Output;
use std::time::Duration;

use rally_ipc::messages::{BallObservation, BridgeStatus};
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
    // A peer at the open door asking for pushes, and one with a certificate of another CA.
    let open_door = format!("tcp/127.0.0.1:{open}");
    let _intruder = robot.start(
        "rally-intruder",
        &["--connect", &open_door, "--ask", "--seconds", "60"],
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

    // The robot's bridge sees the learner at its TLS door (the intruder is a Zenoh client
    // of its open one: not a peer); the impostor never connects.
    let connected = within(Duration::from_secs(20), || {
        let s: BridgeStatus = next(&status, Duration::from_millis(600))?;
        (s.authenticated_peers == 1).then_some(s)
    });
    let seen = connected.expect("the learner connects to the robot's bridge");
    assert_eq!(seen.peer_ids().count(), 1);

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

    // Refused: at the open door before it is even asked (exit 3, the reason), and without
    // a lab certificate not at all.
    let policy = workspace_root().join("testkit/corpus/policy-good.json");
    let output = learner.rally(&[
        "policy",
        "push",
        &policy.to_string_lossy(),
        "--remote",
        &open_door,
    ]);
    assert_eq!(output.status.code(), Some(3), "{}", text(&output.stderr));
    assert!(
        text(&output.stderr).contains("read-only"),
        "{}",
        text(&output.stderr)
    );
    let output = learner.rally(&["target", "1.0", "0.0", "--remote", &open_door]);
    assert_eq!(output.status.code(), Some(3), "{}", text(&output.stderr));
    assert!(
        text(&output.stderr).contains("read-only"),
        "{}",
        text(&output.stderr)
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
    .expect("the robot's bridge counts the refusals");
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
    assert!(status["bridge"]["refused"].as_u64() >= Some(2), "{status}");
    assert!(
        status["bridge"]["refused_handshakes"].as_u64() >= Some(1),
        "{status}"
    );
}

/// Observations a domain received, and whether any was the intruder's (displaced 10 m
/// along y).
fn observed(subscriber: &rally_ipc::Subscriber<BallObservation>, seconds: u64) -> (usize, usize) {
    let (mut real, mut phantom) = (0, 0);
    let until = std::time::Instant::now() + Duration::from_secs(seconds);
    while std::time::Instant::now() < until {
        while let Ok(Some(o)) = subscriber.receive() {
            if o.position[1].abs() > 5.0 {
                phantom += 1;
            } else {
                real += 1;
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    (real, phantom)
}

/// A peer without a certificate at the open doors does what a hostile lab peer would:
/// publishes observations of phantom balls (at the robot's bridge, and at a bridge that
/// imports the robot's observations), replays telemetry of a running rallyd at policy
/// version 4242, and serves a fake policy service answering "accepted 4242". None of it
/// reaches anyone: the observer's domain receives the robot's real observations only,
/// `rally status --remote` at the open door shows the real rallyd, a push through the
/// authenticated door gets rallyd's own answer, and rallyd swings at nothing.
#[test]
fn the_open_door_is_read_only_and_relays_no_ones_samples_or_answers() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let lab = dir.path().join("lab");
    lab_ca(&lab, &["robot", "learner", "observer"]);
    let (open, tls, observer_open) = (free_port(), free_port(), free_port());
    let robot = Domain::new("door_robot");
    let _stack = robot.stack();
    let _robot_bridge = robot.bridge(
        dir.path(),
        &BridgeKeys {
            stack: "wam",
            export: &["telemetry", "episodes", "observations"],
            accept: &["policy"],
            open_listen: vec![format!("tcp/127.0.0.1:{open}")],
            identity: Some((lab.clone(), "robot")),
            tls_listen: vec![format!("tls/127.0.0.1:{tls}")],
            ..BridgeKeys::default()
        },
    );
    // A domain that takes the robot's observations through the authenticated door, and
    // has an open door of its own.
    let observer = Domain::new("door_observer");
    let observations = services::OBSERVATIONS.subscriber(&observer.node()).unwrap();
    let _observer_bridge = observer.bridge(
        dir.path(),
        &BridgeKeys {
            stack: "observer",
            import: &["observations"],
            open_listen: vec![format!("tcp/127.0.0.1:{observer_open}")],
            identity: Some((lab.clone(), "observer")),
            tls_connect: vec![format!("tls/localhost:{tls}")],
            ..BridgeKeys::default()
        },
    );
    let robot_door = format!("tcp/127.0.0.1:{open}");
    let observer_door = format!("tcp/127.0.0.1:{observer_open}");
    let _at_the_robot = robot.start(
        "rally-intruder",
        &[
            "--connect",
            &robot_door,
            "--observations",
            "--telemetry",
            "--answer",
            "--seconds",
            "60",
        ],
    );
    let _at_the_observer = observer.start(
        "rally-intruder",
        &[
            "--connect",
            &observer_door,
            "--observations",
            "--seconds",
            "60",
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    launch(&robot.node(), [0.0, 1.1], 3);
    let (real, phantom) = observed(&observations, 4);
    assert_eq!(phantom, 0, "phantom observations crossed an open door");
    assert!(
        real > 20,
        "the robot's own observations cross the TLS door: {real}"
    );
    // The telemetry seen at the open door is the real rallyd's, every sample of it.
    for _ in 0..5 {
        let output = robot.rally(&["status", "--json", "--remote", &robot_door]);
        let shown: serde_json::Value = serde_json::from_slice(&output.stdout)
            .unwrap_or_else(|_| panic!("status JSON: {}", text(&output.stderr)));
        assert_eq!(shown["policy_version"], 1, "{shown}");
    }
    // A push through the authenticated door gets rallyd's answer, not the fake one's.
    let policy = workspace_root().join("testkit/corpus/policy-good.json");
    let identity = lab.join("learner");
    let tls_door = format!("tls/localhost:{tls}");
    let output = robot.rally(&[
        "policy",
        "push",
        &policy.to_string_lossy(),
        "--remote",
        &tls_door,
        "--identity",
        &identity.to_string_lossy(),
    ]);
    assert_eq!(output.status.code(), Some(0), "{}", text(&output.stderr));
    assert!(
        text(&output.stdout).contains("accepted: policy version 2"),
        "{}",
        text(&output.stdout)
    );
    // Only the one ball thrown was played: no phantom ball reached rallyd.
    let output = robot.rally(&["status", "--json"]);
    let status: serde_json::Value = serde_json::from_slice(&output.stdout).expect("status JSON");
    assert!(status["episodes"].as_u64() <= Some(1), "{status}");
}
