//! The IPC benchmark between real processes: every round trip of every transport completes
//! and is counted, and it leaves no shared memory behind.

use std::process::{Command, Stdio};

use serde_json::Value;

#[test]
fn every_round_trip_is_counted_and_nothing_is_left_behind() {
    let child = Command::new(env!("CARGO_BIN_EXE_ipc"))
        .args(["--round-trips", "3000", "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the benchmark starts");
    // Its iceoryx2 domain is named after its pid.
    let prefix = format!("rally_ipc_{}_", child.id());
    let run = child.wait_with_output().expect("the benchmark runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let stdout = String::from_utf8_lossy(&run.stdout);
    let report: Value = serde_json::from_str(stdout.trim()).expect("one JSON object");
    for transport in ["iceoryx2", "uds", "pipe"] {
        let l = &report[transport];
        assert_eq!(l["samples"].as_u64(), Some(3000), "{transport}: {l}");
        let (p50, p99, max) = (
            l["p50_us"].as_f64().unwrap(),
            l["p99_us"].as_f64().unwrap(),
            l["max_us"].as_f64().unwrap(),
        );
        assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{transport}: {l}");
    }
    let left: Vec<_> = std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(&prefix))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
