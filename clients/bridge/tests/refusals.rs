//! rally-bridge refuses at start, before it opens a service or a door, a config that
//! would let the open door take something in and a config it cannot read: exit 2,
//! naming the key or the file.

use rally_testkit::Domain;

/// rally-bridge with `config`: its exit code and what it said.
fn bridge(domain: &Domain, config: &std::path::Path) -> (Option<i32>, String) {
    domain.exit_of("rally-bridge", &["--config", config.to_str().unwrap()])
}

#[test]
fn the_open_door_taking_anything_in_is_refused_naming_the_key() {
    let domain = Domain::new("bridge-refusals");
    let dir = tempfile::tempdir().unwrap();
    for (keys, named) in [
        ("export = []\nimport = [\"observations\"]\n", "import"),
        ("accept = [\"policy\"]\n", "accept"),
        ("forward = [\"policy\"]\n", "forward"),
    ] {
        let config = dir.path().join("bridge.toml");
        std::fs::write(&config, keys).unwrap();
        let (code, stderr) = bridge(&domain, &config);
        assert_eq!(code, Some(2), "{keys}: {stderr}");
        assert!(
            stderr.contains(named) && stderr.contains("[authenticated]"),
            "{keys}: {stderr}"
        );
        assert!(!stderr.contains("ready"), "{keys}: {stderr}");
    }
}

#[test]
fn a_config_that_is_not_there_is_named() {
    let domain = Domain::new("bridge-missing");
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no-such-bridge.toml");
    let (code, stderr) = bridge(&domain, &missing);
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("no-such-bridge.toml"), "{stderr}");
}
