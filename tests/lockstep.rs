//! rallyd with the real processes around it, in lockstep: rally-sim, rally tracker and
//! rallyd over shared memory under this test's own iceoryx2 prefix.

use std::time::Duration;

use rally_ipc::messages::EventKind;
use rally_ipc::services;
use rally_testkit::{Domain, launch, next, within};

/// A thrown ball is tracked, committed to and swung at, its episode reported; telemetry
/// flows; SIGTERM ends rallyd with exit 0.
#[test]
fn a_thrown_ball_is_tracked_committed_swung_at_and_reported() {
    let domain = Domain::new("lockstep");
    let node = domain.node();
    let episodes = services::EPISODES.subscriber(&node).unwrap();
    let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
    let mut stack = domain.stack();
    let launched = launch(&node, [0.0, 1.1], 5);
    let report = next(&episodes, Duration::from_secs(20)).expect("an episode report");
    assert_eq!(report.committed, 1, "reason {}", report.reason);
    // The commit came at this ball's horizon T, drawn from [0.6, 0.7] s before the
    // predicted crossing, which is the aim point (0, 1.1) on the plane x = 0.6.
    assert!(
        (0.59..=0.7).contains(&report.context[6]),
        "T = {}",
        report.context[6]
    );
    let p = report.predicted_position;
    // 0.6–0.7 s ahead, after 0.1–0.4 s of track, the prediction is off by a few cm
    // (2.6 cm in z for this ball; under 2 cm at 0.5–0.6 s): well inside the strings.
    assert!(p[1].abs() < 0.04 && (p[2] - 1.1).abs() < 0.04, "{p:?}");
    assert!(report.predicted_time_ns > launched.timestamp_ns);
    assert!(report.racket_at_hit.iter().all(|v| v.is_finite()) && report.cost.is_finite());
    // Telemetry, 10 Hz, counts the episode once it is published.
    let seen = within(Duration::from_secs(5), || {
        telemetry
            .receive()
            .unwrap()
            .map(|t| *t)
            .filter(|t| t.episodes >= 1)
    })
    .expect("telemetry counting the episode");
    assert!(seen.ticks > 100 && seen.faults == 0, "{seen:?}");
    let (status, took) = stack.rallyd.terminate();
    assert!(status.success(), "rallyd exits 0 on SIGTERM");
    assert!(took < Duration::from_secs(1), "it took {took:?}");
}

/// A ball let go (its crossing outside the hitting area) does not blind rallyd to the
/// next one, thrown as soon as the first has landed (as `rally demo` throws them).
#[test]
fn the_ball_after_one_let_go_is_swung_at() {
    let domain = Domain::new("let_go");
    let node = domain.node();
    let episodes = services::EPISODES.subscriber(&node).unwrap();
    let events = services::SIM_EVENTS.subscriber(&node).unwrap();
    let _stack = domain.stack();
    let next_report = || next(&episodes, Duration::from_secs(20)).expect("an episode report");
    // Aimed 0.3 m to the side of the area (1.2 m wide around y = 0).
    let wide = launch(&node, [0.9, 1.1], 11);
    let first = next_report();
    assert_eq!(
        (first.committed, first.reason),
        (0, 1),
        "let go: out of reach"
    );
    within(Duration::from_secs(20), || {
        events
            .receive()
            .unwrap()
            .map(|e| *e)
            .filter(|e| e.launch_id == wide.launch_id && e.kind() == Some(EventKind::Landing))
    })
    .expect("the first ball lands");
    launch(&node, [0.0, 1.1], 12);
    let second = next_report();
    assert_eq!(second.committed, 1, "reason {}", second.reason);
}
