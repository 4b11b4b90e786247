//! `rally view --save` beside a short lockstep stack (rally-sim, rally tracker, rallyd,
//! in this test's own iceoryx2 domain), its recording read back with Rerun's own CLI
//! (`rerun rrd print`, from the `rerun-sdk` package on PyPI, of the SDK's version).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use rally_ipc::messages::{EpisodeReport, EventKind, Phase, SimEvent, Telemetry};
use rally_ipc::services;
use rally_ipc::{Node, Subscriber};
use rally_testkit::{Domain, launch, within};

const BALLS: u64 = 3;

/// The `rerun` program of the SDK's version, in target/rerun-venv.
fn rerun() -> PathBuf {
    let venv =
        rally_testkit::python::venv("rerun-venv", "rerun-sdk==0.36.3", &["rerun", "--version"]);
    venv.join("bin/rerun")
}

/// Rows logged per entity path, as `rerun rrd print` lists the recording's chunks
/// ("Chunk(…) with N rows (…) - /entity/path - data columns: […]").
/// Each entity has rows, and there is one commit marker per committed episode.
fn assert_shown(rows: &BTreeMap<String, u64>, committed: u64, entities: &[&str]) {
    for entity in entities {
        assert!(
            rows.get(*entity).is_some_and(|&n| n > 0),
            "no {entity} in {rows:#?}"
        );
    }
    assert!(committed >= 1, "no ball was committed to");
    assert_eq!(
        rows["/world/commit/crossing"], committed,
        "one commit marker per committed episode"
    );
}

fn rows_per_entity(rrd: &std::path::Path) -> BTreeMap<String, u64> {
    let printed = Command::new(rerun())
        .env("RERUN_ANALYTICS", "0")
        .args(["rrd", "print"])
        .arg(rrd)
        .output()
        .expect("rerun rrd print runs");
    rally_testkit::success("rerun rrd print", &printed);
    let mut rows = BTreeMap::new();
    for line in String::from_utf8_lossy(&printed.stdout).lines() {
        let Some(rest) = line.strip_prefix("Chunk(") else {
            continue;
        };
        let count = rest
            .split(" with ")
            .nth(1)
            .and_then(|s| s.split(' ').next())
            .and_then(|n| n.parse::<u64>().ok())
            .expect("a row count");
        let entity = rest.split(" - ").nth(1).expect("an entity path").to_owned();
        *rows.entry(entity).or_insert(0) += count;
    }
    rows
}

/// What a test watches of the stack: rallyd's reports and phase, the sim's events.
struct Watch {
    episodes: Subscriber<EpisodeReport>,
    events: Subscriber<SimEvent>,
    telemetry: Subscriber<Telemetry>,
}

impl Watch {
    fn new(node: &Node) -> Self {
        Self {
            episodes: services::EPISODES.subscriber(node).unwrap(),
            events: services::SIM_EVENTS.subscriber(node).unwrap(),
            telemetry: services::TELEMETRY.subscriber(node).unwrap(),
        }
    }

    /// Throws a ball and waits for rallyd's report on it, for its landing and for rallyd
    /// to be idle again (a ball thrown while the arm retracts is not swung at), calling
    /// `meanwhile` as it waits.
    fn throw(&self, node: &Node, seed: u64, meanwhile: &mut dyn FnMut()) -> EpisodeReport {
        let launched = launch(node, [0.0, 1.1], seed);
        let (mut report, mut landed, mut idle) = (None, false, false);
        within(Duration::from_secs(30), || {
            meanwhile();
            if let Ok(Some(r)) = self.episodes.receive() {
                report = Some(*r);
            }
            while let Ok(Some(e)) = self.events.receive() {
                landed |= e.launch_id == launched.launch_id && e.kind() == Some(EventKind::Landing);
            }
            while let Ok(Some(t)) = self.telemetry.receive() {
                idle = t.phase() == Some(Phase::Idle);
            }
            report.filter(|_| landed && idle)
        })
        .expect("the ball is reported on and lands, and rallyd is idle again")
    }
}

#[test]
fn the_view_records_each_entity_every_ball_truth_sample_and_one_commit_per_committed_episode() {
    let rerun_program = rerun();
    let domain = Domain::new("view");
    let rrd =
        rally_testkit::workspace_root().join(format!("target/test-logs/{}view.rrd", domain.prefix));
    let _ = std::fs::remove_file(&rrd);
    let node = domain.node();
    let watch = Watch::new(&node);
    let mut view = domain.start("rally-view", &["--save", &rrd.to_string_lossy()]);
    std::thread::sleep(Duration::from_millis(500));
    let mut stack = domain.stack();
    // The sim's own count of what it published with a ball in flight: its sequence
    // numbers, one per control period, from each launch's first sample to its last.
    let truth = services::BALL_TRUTH.subscriber(&node).unwrap();
    let mut spans: BTreeMap<u64, (u64, u64)> = BTreeMap::new();
    let mut drain_truth = || {
        while let Ok(Some(b)) = truth.receive() {
            if b.launch_id != 0 {
                let span = spans.entry(b.launch_id).or_insert((b.sequence, b.sequence));
                span.1 = span.1.max(b.sequence);
            }
        }
    };
    let mut committed = 0;
    for ball in 0..BALLS {
        committed += u64::from(watch.throw(&node, 40 + ball, &mut drain_truth).committed);
    }
    // The sim stops first, so the view has seen its last sample when it stops.
    drop(stack.tracker);
    stack.sim.terminate();
    drain_truth();
    std::thread::sleep(Duration::from_millis(300));
    let (status, _) = view.terminate();
    assert!(status.success(), "rally-view exits 0 on SIGTERM: {status}");
    drop(rerun_program);

    let rows = rows_per_entity(&rrd);
    assert_shown(
        &rows,
        committed,
        &[
            "/world/arm/link3",
            "/world/arm/racket_head",
            "/world/command/link3",
            "/world/ball/truth",
            "/world/ball/observations",
            "/world/ball/estimate",
            "/world/commit/crossing",
            "/world/commit/covariance",
            "/world/commit/racket",
            "/world/commit/spin",
            "/world/court/net",
            "/world/court/opponent",
            "/world/target",
            "/world/landing/sim",
            "/metrics/commit_max_us",
            "/metrics/faults",
            "/metrics/policy_version",
            "/episodes",
        ],
    );
    let published: u64 = spans.values().map(|(first, last)| last - first + 1).sum();
    assert_eq!(
        rows["/world/ball/truth"], published,
        "ball-truth samples logged, against those the sim published with a ball"
    );
}

#[test]
fn a_recording_of_rallyd_is_shown_as_its_replay_plays_it() {
    let domain = Domain::new("view_replay");
    let logs = rally_testkit::workspace_root().join("target/test-logs");
    let recording = logs.join(format!("{}run.jsonl", domain.prefix));
    let rrd = logs.join(format!("{}replay.rrd", domain.prefix));
    let node = domain.node();
    let watch = Watch::new(&node);
    let mut committed = 0;
    {
        let mut stack = domain.stack_with(&["--record", &recording.to_string_lossy()]);
        for ball in 0..2 {
            committed += u64::from(watch.throw(&node, 60 + ball, &mut || ()).committed);
        }
        let (status, _) = stack.rallyd.terminate();
        assert!(status.success());
    }
    let shown = domain
        .command(
            "rally-view",
            &[
                "--replay",
                &recording.to_string_lossy(),
                "--save",
                &rrd.to_string_lossy(),
            ],
        )
        .output()
        .expect("rally-view runs");
    rally_testkit::success("rally-view", &shown);
    let rows = rows_per_entity(&rrd);
    assert_shown(
        &rows,
        committed,
        &[
            "/world/arm/racket_head",
            "/world/command/link3",
            "/world/ball/observations",
            "/world/ball/estimate",
            "/episodes",
        ],
    );
}
