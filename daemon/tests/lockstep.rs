//! rallyd with the real processes around it, in lockstep: rally-sim, rally tracker and
//! rallyd over shared memory under this test's own iceoryx2 prefix.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rally_core::ipc::messages::{EpisodeReport, LaunchRequest, LaunchResponse, Telemetry};
use rally_core::ipc::{PREFIX_VARIABLE, open_node_with_prefix, pub_sub, remove_domain, services};

struct Domain(String);

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = remove_domain(&self.0);
    }
}

struct Process(Child);

impl Process {
    fn start(domain: &Domain, program: &Path, args: &[&str]) -> Self {
        assert!(
            program.exists(),
            "{} is missing: build the workspace",
            program.display()
        );
        Self(
            Command::new(program)
                .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
                .args(args)
                .env(PREFIX_VARIABLE, &domain.0)
                .stderr(Stdio::null())
                .stdout(Stdio::null())
                .spawn()
                .expect("the process starts"),
        )
    }

    fn terminate(&mut self) -> (std::process::ExitStatus, Duration) {
        let start = Instant::now();
        let _ = Command::new("kill")
            .args(["-TERM", &self.0.id().to_string()])
            .status();
        let status = self.0.wait().unwrap();
        (status, start.elapsed())
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn sibling(name: &str) -> PathBuf {
    Path::new(env!("CARGO_BIN_EXE_rallyd")).with_file_name(name)
}

/// A thrown ball is tracked, committed to and swung at, its episode reported; telemetry
/// flows; SIGTERM ends rallyd with exit 0.
#[test]
fn a_thrown_ball_is_tracked_committed_swung_at_and_reported() {
    let domain = Domain(format!("rally_d_{}_lockstep_", std::process::id()));
    let node = open_node_with_prefix("test", Some(&domain.0)).unwrap();
    let episodes = pub_sub::<EpisodeReport>(&node, services::EPISODES, 16)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let telemetry = pub_sub::<Telemetry>(&node, services::TELEMETRY, 1)
        .unwrap()
        .subscriber_builder()
        .create()
        .unwrap();
    let _sim = Process::start(&domain, &sibling("rally-sim"), &["--lockstep"]);
    let mut rallyd = Process::start(
        &domain,
        Path::new(env!("CARGO_BIN_EXE_rallyd")),
        &["--lockstep"],
    );
    let _tracker = Process::start(
        &domain,
        &sibling("rally"),
        &["tracker", "--source", "sim", "--dropout", "0"],
    );
    std::thread::sleep(Duration::from_millis(500));
    let name: ServiceName = services::LAUNCH.try_into().unwrap();
    let launcher = node
        .service_builder(&name)
        .request_response::<LaunchRequest, LaunchResponse>()
        .max_clients(16)
        .open_or_create()
        .unwrap()
        .client_builder()
        .create()
        .unwrap();
    let pending = launcher
        .send_copy(LaunchRequest {
            speed: 0.0,
            target: [0.0, 1.1],
            has_target: 1,
            has_seed: 1,
            seed: 5,
        })
        .unwrap();
    let until = Instant::now() + Duration::from_secs(5);
    let mut launch = None;
    while launch.is_none() && Instant::now() < until {
        launch = pending.receive().unwrap().map(|r| *r);
        std::thread::sleep(Duration::from_millis(1));
    }
    let launch = launch.expect("the sim answers the launch");
    let until = Instant::now() + Duration::from_secs(20);
    let mut report = None;
    while report.is_none() && Instant::now() < until {
        report = episodes.receive().unwrap().map(|r| *r);
        std::thread::sleep(Duration::from_millis(2));
    }
    let report = report.expect("an episode report");
    assert_eq!(report.committed, 1, "reason {}", report.reason);
    // The commit came at the horizon, 0.45 s before the predicted crossing, which is the
    // aim point (0, 1.1) on the plane x = 0.6.
    assert!(
        (report.context[6] - 0.45).abs() < 0.01,
        "T = {}",
        report.context[6]
    );
    assert!(
        (report.predicted_position[1]).abs() < 0.02
            && (report.predicted_position[2] - 1.1).abs() < 0.02,
        "{:?}",
        report.predicted_position
    );
    assert!(report.predicted_time_ns > launch.timestamp_ns);
    assert!(report.racket_at_hit.iter().all(|v| v.is_finite()) && report.cost.is_finite());
    // Telemetry, 10 Hz, counts the episode once it is published.
    let until = Instant::now() + Duration::from_secs(5);
    let mut seen = None;
    while Instant::now() < until && seen.is_none_or(|t: Telemetry| t.episodes < 1) {
        if let Some(t) = telemetry.receive().unwrap() {
            seen = Some(*t);
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let seen = seen.expect("telemetry");
    assert!(
        seen.ticks > 100 && seen.episodes >= 1 && seen.faults == 0,
        "{seen:?}"
    );
    let (status, took) = rallyd.terminate();
    assert!(status.success(), "rallyd exits 0 on SIGTERM");
    assert!(took < Duration::from_secs(1), "it took {took:?}");
}
