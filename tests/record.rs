//! Record and replay with the real processes: rallyd records two balls in lockstep,
//! with a policy pushed and τ_des moved between them; `rallyd --replay` reproduces every
//! report it sent bit for bit from the file alone, and a recording with one observation
//! moved by a centimetre departs from it.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use nalgebra::DVector;
use rally_core::hitting::TARGET_INDICES;
use rally_core::policy::GaussianPolicy;
use rally_ipc::messages::EpisodeReport;
use rally_ipc::{PREFIX_VARIABLE, services};
use rally_testkit::{Domain, binary, launch, next};
use serde_json::Value;

fn replay(file: &Path) -> std::process::Output {
    Command::new(binary("rallyd"))
        .arg("--replay")
        .arg(file)
        .output()
        .expect("rallyd --replay runs")
}

#[test]
fn a_recorded_run_replays_bit_for_bit_and_a_changed_one_departs() {
    let domain = Domain::new("record");
    let dir = tempfile::tempdir().unwrap();
    let recording = dir.path().join("run.jsonl");
    let node = domain.node();
    let episodes = services::EPISODES.subscriber(&node).unwrap();
    let _sim = domain.sim();
    let mut rallyd = domain.start(
        "rallyd",
        &["--lockstep", "--record", &recording.to_string_lossy()],
    );
    let _tracker = domain.tracker();
    std::thread::sleep(Duration::from_millis(500));
    let next_report = || next(&episodes, Duration::from_secs(20)).expect("an episode report");
    launch(&node, [0.0, 1.1], 5);
    let first = next_report();
    // A second policy, pushed between the episodes: its mean moves θ off the ProMP's.
    let policy = GaussianPolicy::episodic(
        &DVector::from_element(14, 0.05),
        &DVector::from_element(14, 0.2),
    );
    let file = dir.path().join("policy.json");
    std::fs::write(&file, serde_json::to_string(&policy).unwrap()).unwrap();
    let pushed = Command::new(binary("rally"))
        .args(["policy", "push"])
        .arg(&file)
        .env(PREFIX_VARIABLE, &domain.prefix)
        .output()
        .unwrap();
    assert_eq!(pushed.status.code(), Some(0), "{pushed:?}");
    let moved = Command::new(binary("rally"))
        .args(["target", "1.25", "0.5"])
        .env(PREFIX_VARIABLE, &domain.prefix)
        .output()
        .unwrap();
    assert_eq!(moved.status.code(), Some(0), "{moved:?}");
    std::thread::sleep(Duration::from_millis(300));
    launch(&node, [0.1, 1.0], 6);
    // The second ball's report is the first played with the pushed policy. A report of
    // the first ball's remains (say, one that fell off the net back towards the robot and
    // was let go) can come before it, from the policy before the push.
    let mut reports = vec![first];
    let second = loop {
        let report = next_report();
        reports.push(report);
        if report.policy_version != 1 {
            break report;
        }
    };
    assert_eq!(second.policy_version, 2);
    assert_eq!(second.context[TARGET_INDICES], [1.25, 0.5]);
    let (status, _) = rallyd.terminate();
    assert!(status.success());
    // And whatever it sent after it, up to its exit.
    while let Some(report) = next(&episodes, Duration::from_millis(200)) {
        reports.push(report);
    }

    let output = replay(&recording);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "{stderr}");
    let replayed: Vec<EpisodeReport> = String::from_utf8_lossy(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).expect("a report"))
        .collect();
    // As JSON: a field not measured is NaN, which equals nothing, and null in JSON.
    let json = |reports: &[EpisodeReport]| serde_json::to_string(reports).unwrap();
    assert_eq!(json(&replayed), json(&reports));

    // One observation of the first ball a centimetre off: the filter, the commit and
    // every command after it change.
    let text = std::fs::read_to_string(&recording).unwrap();
    let mut moved = false;
    let changed: Vec<String> = text
        .lines()
        .map(|line| {
            let mut value: Value = serde_json::from_str(line).unwrap();
            if !moved
                && value["kind"] == "tick"
                && value["observations"]
                    .as_array()
                    .is_some_and(|o| !o.is_empty())
            {
                let position = &mut value["observations"][0]["message"]["position"][0];
                let x = position.as_f64().unwrap();
                *position = Value::from(x + 0.01);
                moved = true;
            }
            value.to_string()
        })
        .collect();
    let tampered = dir.path().join("tampered.jsonl");
    std::fs::write(&tampered, changed.join("\n") + "\n").unwrap();
    let output = replay(&tampered);
    assert_eq!(output.status.code(), Some(3), "{output:?}");
    assert!(String::from_utf8_lossy(&output.stderr).contains("departs"));
}
