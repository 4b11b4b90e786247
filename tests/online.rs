//! `rally learn --online` against rallyd in lockstep with rally-sim and rally tracker, all
//! real processes in this test's own iceoryx2 domain: the learner pushes its policy, waits
//! for the episodes rallyd plays with that version, updates and pushes again. The learner
//! starts first and waits for rallyd.

use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use rally_core::policy::GaussianPolicy;
use rally_ipc::messages::Phase;
use rally_ipc::services;
use rally_testkit::fixtures::{QUICK_PRIOR, learn_config};
use rally_testkit::{Domain, Process, binary, launch, next, within};

/// What one online run gave: the learner's output and the (policy version, committed) of
/// every episode report rallyd published meanwhile.
struct Run {
    learner: Output,
    reports: Vec<(u64, bool)>,
    /// The policy it started from (one iteration of offline learning) and the one it
    /// wrote, in a folder of the run's own.
    start: String,
    out: String,
    _dir: tempfile::TempDir,
}

/// The stack with rallyd exploring or not, and `rally learn --online` from an offline
/// policy (2 updates of 3 episodes); balls are thrown one after another until the
/// learner ends.
fn online(test: &str, explore: bool) -> Run {
    let dir = tempfile::tempdir().unwrap();
    let start = offline_policy(dir.path());
    let out = dir
        .path()
        .join("online.json")
        .to_string_lossy()
        .into_owned();
    let domain = Domain::new(test);
    let node = domain.node();
    let episodes = services::EPISODES.subscriber(&node).unwrap();
    let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
    let config = domain.rallyd_config(&format!("[hitting]\nexplore = {explore}\n"));
    let _sim = domain.sim();
    let _tracker = domain.tracker();
    let args = [
        "learn",
        "--online",
        "--from",
        &start,
        "--out",
        &out,
        "--iterations",
        "2",
        "--rollouts",
        "3",
        "--episode-timeout",
        "30",
        "--json",
        "--quiet",
    ];
    let mut learner = Process(
        domain
            .command("rally", &args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    // rallyd comes up after the learner, which waits for it.
    std::thread::sleep(Duration::from_millis(1000));
    let _rallyd = domain.start("rallyd", &["--lockstep", "--config", &config]);
    std::thread::sleep(Duration::from_millis(500));
    let mut reports = Vec::new();
    let started = Instant::now();
    for seed in 0.. {
        if matches!(learner.0.try_wait(), Ok(Some(_))) {
            break;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "the learner did not finish"
        );
        // Aim over the middle of the area; each ball once the last one's report is in.
        let target = [
            0.3 * ((seed % 5) as f64 - 2.0) / 2.0,
            1.0 + 0.05 * (seed % 4) as f64,
        ];
        launch(&node, target, seed);
        if let Some(report) = next(&episodes, Duration::from_secs(10)) {
            reports.push((report.policy_version, report.is_committed()));
            // The next ball once the arm is back at rest: one thrown during the retract
            // is not played, and gets no report.
            while telemetry.receive().ok().flatten().is_some() {}
            within(Duration::from_secs(10), || {
                next(&telemetry, Duration::from_millis(100))
                    .filter(|t| t.phase() == Some(Phase::Idle))
            });
        }
    }
    let status = learner.0.wait().unwrap();
    let read = |pipe: Option<&mut dyn std::io::Read>| {
        let mut text = Vec::new();
        if let Some(pipe) = pipe {
            pipe.read_to_end(&mut text).unwrap();
        }
        text
    };
    let stdout = read(learner.0.stdout.as_mut().map(|p| p as _));
    let stderr = read(learner.0.stderr.as_mut().map(|p| p as _));
    Run {
        learner: Output {
            status,
            stdout,
            stderr,
        },
        reports,
        start,
        out,
        _dir: dir,
    }
}

fn offline_policy(dir: &std::path::Path) -> String {
    let path = dir.join("start.json").to_string_lossy().into_owned();
    let learned = std::process::Command::new(binary("rally"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args([
            "learn",
            "--iterations",
            "1",
            "--features",
            "50",
            "--eval-balls",
            "10",
            "--config",
            &learn_config(dir, QUICK_PRIOR),
        ])
        .args(["--quiet", "--out", &path])
        .output()
        .unwrap();
    assert!(
        learned.status.success(),
        "{}",
        String::from_utf8_lossy(&learned.stderr)
    );
    path
}

fn read_policy(path: &str) -> GaussianPolicy {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn each_update_is_learnt_from_episodes_rallyd_played_with_the_version_before_it() {
    let run = online("online", true);
    let stderr = String::from_utf8_lossy(&run.learner.stderr);
    assert!(run.learner.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&run.learner.stdout);
    let summary: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).expect(&stdout);
    assert_eq!(summary["updates"], 2, "{summary}");
    assert_eq!(summary["episodes"], 6, "{summary}");
    // The start was pushed as version v, its update as v + 1, the last as v + 2; the
    // first two were each played for at least a batch of committed episodes.
    let last = summary["policy_version"].as_u64().unwrap();
    for version in [last - 2, last - 1] {
        let played = run
            .reports
            .iter()
            .filter(|&&(v, c)| v == version && c)
            .count();
        assert!(
            played >= 3,
            "version {version} played {played} times: {:?}",
            run.reports
        );
    }
    // The learnt policy keeps the start's features and moved its mean.
    let (before, after) = (read_policy(&run.start), read_policy(&run.out));
    assert_eq!(before.features(), after.features());
    assert!(after.validate().is_ok());
    let moved = (before.weights() - after.weights()).amax();
    assert!(
        moved > 0.0 && moved.is_finite(),
        "the mean moved by {moved}"
    );
}

#[test]
fn a_rallyd_that_does_not_explore_is_named_as_the_problem() {
    let run = online("online_mean", false);
    let stderr = String::from_utf8_lossy(&run.learner.stderr);
    assert_eq!(run.learner.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("explore = true"), "{stderr}");
    assert!(
        !std::path::Path::new(&run.out).exists(),
        "no policy written"
    );
}
