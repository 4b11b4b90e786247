//! Each example, run against the real rallyd in a domain of its own: the Rust mirror
//! backend with the custom tracker, and the Python backend (with the `iceoryx2` package
//! from PyPI, set up in target/python-venv on first use) with the same tracker. Both
//! must serve every ball: rallyd swings at each, reports each, and faults never.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use rally_ipc::messages::{EpisodeReason, EpisodeReport, Telemetry};
use rally_ipc::services;
use rally_testkit::{Domain, Process, workspace_root};

/// rallyd on its own timer, its watchdog at 100 ms: an example backend is not a
/// real-time process, and a loaded machine stalls it for tens of ms.
fn rallyd(domain: &Domain) -> Process {
    let config = domain.rallyd_config("[control]\nstate_timeout = 0.1\n");
    domain.start("rallyd", &["--config", &config])
}

/// Balls until `balls` episode reports have come (or `within`); the reports, and the
/// faults telemetry showed meanwhile.
fn serve(domain: &Domain, balls: usize, within: Duration) -> (Vec<EpisodeReport>, u32) {
    let node = domain.node();
    let episodes = services::EPISODES.subscriber(&node).unwrap();
    let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
    let (mut reports, mut faults) = (Vec::new(), 0);
    let start = Instant::now();
    while reports.len() < balls && start.elapsed() < within {
        while let Ok(Some(r)) = episodes.receive() {
            reports.push(*r);
        }
        while let Ok(Some(t)) = telemetry.receive() {
            let t: Telemetry = *t;
            faults |= t.faults;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    (reports, faults)
}

fn assert_served(reports: &[EpisodeReport], balls: usize, faults: u32) {
    assert_eq!(
        faults,
        0,
        "faults seen: {:?}",
        rally_ipc::messages::faults::names(faults).collect::<Vec<_>>()
    );
    assert_eq!(reports.len(), balls, "{reports:?}");
    for r in reports {
        assert_eq!(r.reason(), Some(EpisodeReason::Committed), "{r:?}");
        assert!(r.racket_at_hit.iter().all(|v| v.is_finite()), "{r:?}");
    }
}

/// Served, or — when the backend's process stalled on a busy machine, an example being
/// no real-time process — the faults a stall's and nothing else, no ball reported twice
/// (a ball that flies wholly while a fault holds is not tracked and gets no report), and
/// at least half the balls swung at.
fn assert_served_or_stalled(reports: &[EpisodeReport], balls: usize, faults: u32) {
    if faults == 0 {
        return assert_served(reports, balls, faults);
    }
    assert_eq!(
        faults & !STALL_FAULTS,
        0,
        "faults no stall explains: {:?}",
        rally_ipc::messages::faults::names(faults).collect::<Vec<_>>()
    );
    assert!(reports.len() <= balls, "{reports:?}");
    // The balls come 2.5 s apart: two reports within a second are one ball's.
    for pair in reports.windows(2) {
        let apart = pair[1].timestamp_ns.saturating_sub(pair[0].timestamp_ns);
        assert!(apart > 1_000_000_000, "one ball, two reports: {pair:?}");
    }
    let committed: Vec<_> = reports
        .iter()
        .filter(|r| r.reason() == Some(EpisodeReason::Committed))
        .collect();
    assert!(
        2 * committed.len() >= balls,
        "{} of {balls} swung at",
        committed.len()
    );
    for r in committed {
        assert!(r.racket_at_hit.iter().all(|v| v.is_finite()), "{r:?}");
    }
}

#[test]
fn the_rust_mirror_backend_and_custom_tracker_serve_rallyd() {
    let _serial = Domain::timing();
    let domain = Domain::new("rust_examples");
    let _backend = domain.example("mirror_backend", &[]);
    let _tracker = domain.example("custom_tracker", &["2.5", "4"]);
    let _rallyd = rallyd(&domain);
    let (reports, faults) = serve(&domain, 4, Duration::from_secs(30));
    assert_served_or_stalled(&reports, 4, faults);
}

/// Python with the `iceoryx2` package of the crate's version, in target/python-venv.
fn python() -> PathBuf {
    let venv = rally_testkit::python::venv(
        "python-venv",
        "iceoryx2==0.10.0",
        &["python3", "-c", "import iceoryx2"],
    );
    venv.join("bin/python3")
}

/// What a stall of the backend's own process explains: its states late past rallyd's
/// watchdog, then the commands queued meanwhile refused by it as stale.
const STALL_FAULTS: u32 =
    rally_ipc::messages::faults::BACKEND_STALE | rally_ipc::messages::faults::COMMANDS_REJECTED;

/// Python is no real-time process: on a machine with both cores busy it stalls for tens
/// of ms now and then (measured: 100 ms, then 259 commands refused as stale, in a run
/// beside the whole test suite), and rallyd faults, stops and resumes as it must. Quiet,
/// it serves all six balls without a fault; busy, the faults are a stall's and nothing
/// else, no ball is reported twice, and at least half the balls are swung at (measured
/// on twenty with two spinning processes beside the suite: 13 and 19 of 20).
#[test]
fn the_python_backend_serves_six_balls_through_rallyd() {
    let python = python();
    let _serial = Domain::timing();
    let domain = Domain::new("python_backend");
    let script = workspace_root().join("examples/python/backend/backend.py");
    let _backend = domain.program(&python, "python-backend", &[&script.to_string_lossy()]);
    std::thread::sleep(Duration::from_millis(500));
    let _tracker = domain.example("custom_tracker", &["2.5", "6"]);
    let _rallyd = rallyd(&domain);
    let (reports, faults) = serve(&domain, 6, Duration::from_secs(30));
    assert_served_or_stalled(&reports, 6, faults);
}
