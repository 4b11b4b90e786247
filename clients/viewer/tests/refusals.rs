//! rally-view refuses what it cannot draw at start: exit 2, naming the file, once.

use rally_testkit::Domain;

#[test]
fn a_replay_or_a_scene_it_cannot_read_is_named() {
    let domain = Domain::new("view-refusals");
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("view.rrd");
    let rrd = rrd.to_str().unwrap();
    let missing = dir.path().join("no-such-recording.jsonl");
    let (code, stderr) = domain.exit_of(
        "rally-view",
        &["--replay", missing.to_str().unwrap(), "--save", rrd],
    );
    assert_eq!(code, Some(2), "{stderr}");
    assert_eq!(
        stderr.matches("no-such-recording.jsonl").count(),
        1,
        "{stderr}"
    );
    assert_eq!(stderr.matches("os error 2").count(), 1, "{stderr}");

    let scene = dir.path().join("sim.toml");
    std::fs::write(&scene, "[physics]\ncontrol_period = -1.0\n").unwrap();
    let (code, stderr) = domain.exit_of(
        "rally-view",
        &[
            "--sim-config",
            scene.to_str().unwrap(),
            "--save",
            rrd,
            "--seconds",
            "1",
        ],
    );
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("control_period"), "{stderr}");
}
