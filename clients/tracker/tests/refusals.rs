//! rally-tracker refuses a noise model it cannot run, a replay without its file and a
//! world file out of range before it publishes: exit 2, naming what is wrong. (Its
//! NatNet and sim sources run against real processes in the whole-stack tests.)

use rally_testkit::Domain;

#[test]
fn a_noise_value_out_of_range_is_named() {
    let domain = Domain::new("tracker-noise");
    for (flag, value) in [("--sigma", "-0.1"), ("--dropout", "1.5"), ("--rate", "0")] {
        let (code, stderr) = domain.exit_of("rally-tracker", &["--source", "sim", flag, value]);
        assert_eq!(code, Some(2), "{flag} {value}: {stderr}");
        assert!(stderr.contains(flag), "{flag} {value}: {stderr}");
    }
}

#[test]
fn a_replay_without_its_file_is_refused() {
    let domain = Domain::new("tracker-no-file");
    let (code, stderr) = domain.exit_of("rally-tracker", &["--source", "replay"]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("FILE"), "{stderr}");
}

#[test]
fn a_world_key_out_of_range_is_named() {
    let domain = Domain::new("tracker-world");
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("world.toml");
    std::fs::write(&world, "[world]\ntracker_delay_ms = -5.0\n").unwrap();
    let world = world.to_str().unwrap();
    let (code, stderr) = domain.exit_of("rally-tracker", &["--source", "sim", "--world", world]);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("tracker_delay_ms"), "{stderr}");
}
