//! Many stacks, one learner: two simulated stacks in lockstep, each in its own domain
//! behind its own bridge, and `rally learn --online` in a third domain whose bridge
//! imports every stack's episodes and pushes each policy to every stack (`remote = "*"`).
//! The learner learns from both stacks' episodes, each stack runs every policy it pushed,
//! and the versions the learner sees are its own.

use std::process::{Output, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rally_ipc::services;
use rally_testkit::{
    BridgeKeys, BridgedStack, Domain, Process, free_port, lab_ca, next, thrower, within,
    workspace_root,
};

#[test]
fn one_learner_learns_from_two_stacks_and_pushes_to_both() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let lab = dir.path().join("lab");
    lab_ca(&lab, &["wam1", "wam2", "learner"]);
    let ports = [free_port(), free_port()];
    let robots: Vec<BridgedStack> = ["wam1", "wam2"]
        .iter()
        .zip(ports)
        .enumerate()
        .map(|(i, (name, port))| {
            let keys = format!("[hitting]\nexplore = true\nseed = {}\n", i + 1);
            BridgedStack::start(dir.path(), &lab, name, port, &keys)
        })
        .collect();
    let learner = Domain::new("many_learner");
    let _learner_bridge = learner.bridge(
        dir.path(),
        &BridgeKeys::learner_of_every_stack(&lab, &ports),
    );
    for robot in &robots {
        robot.await_peers(1);
    }

    let out = dir.path().join("online.json");
    let start = workspace_root().join("testkit/corpus/policy-good.json");
    let args = [
        "learn",
        "--online",
        "--from",
        &start.to_string_lossy(),
        "--out",
        &out.to_string_lossy(),
        "--iterations",
        "2",
        "--rollouts",
        "4",
        "--episode-timeout",
        "30",
        "--json",
        "--quiet",
    ];
    let mut run = Process(
        learner
            .command("rally", &args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the learner starts"),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let throwers: Vec<_> = robots
        .iter()
        .enumerate()
        .map(|(i, robot)| thrower(robot.domain.prefix.clone(), stop.clone(), 100 * i as u64))
        .collect();
    let started = Instant::now();
    while matches!(run.0.try_wait(), Ok(None)) {
        assert!(
            started.elapsed() < Duration::from_secs(180),
            "the learner did not finish"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    stop.store(true, Ordering::Relaxed);
    let played: Vec<Vec<u64>> = throwers.into_iter().map(|t| t.join().unwrap()).collect();
    let status = run.0.wait().unwrap();
    let mut stdout = String::new();
    let mut stderr = String::new();
    use std::io::Read as _;
    if let Some(pipe) = run.0.stdout.as_mut() {
        pipe.read_to_string(&mut stdout).unwrap();
    }
    if let Some(pipe) = run.0.stderr.as_mut() {
        pipe.read_to_string(&mut stderr).unwrap();
    }
    let output = Output {
        status,
        stdout: stdout.clone().into_bytes(),
        stderr: stderr.clone().into_bytes(),
    };
    assert!(output.status.success(), "{stderr}");
    let summary: serde_json::Value = serde_json::from_str(stdout.trim()).expect("one JSON line");
    assert_eq!(summary["episodes"], 8);
    // The learner's own versions: its first push and two updates.
    assert_eq!(summary["policy_version"], 3, "{summary}");
    for (robot, versions) in robots.iter().zip(&played) {
        let domain = &robot.domain;
        // Each stack takes every push (its own first policy is version 1); the last
        // runs once the loop is between episodes, so its telemetry may lag the answer.
        let telemetry = services::TELEMETRY.subscriber(&domain.node()).unwrap();
        let running = within(Duration::from_secs(10), || {
            next(&telemetry, Duration::from_millis(200))
                .map(|t| t.policy_version)
                .filter(|&v| v == 4)
        });
        assert_eq!(running, Some(4), "{}", domain.prefix);
        // ... and played for the learner with the policies it pushed before the last.
        assert!(
            versions.iter().any(|v| (2..=3).contains(v)),
            "{}: {versions:?}",
            domain.prefix
        );
    }
}
