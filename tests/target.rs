//! τ_des moved while rallyd runs (`rally target`): accepted targets reach the next
//! commit's state and its cost, refused ones leave the old target in place; all real
//! processes in this test's own iceoryx2 domain.

use std::process::Output;
use std::time::Duration;

use nalgebra::Vector3;
use rally_core::hitting::TARGET_INDICES;
use rally_testkit::{Domain, launch, next, within};

use rally_ipc::services;

fn set_target(domain: &Domain, x: &str, y: &str) -> Output {
    domain.rally(&["target", x, y])
}

#[test]
fn a_new_target_reaches_the_next_commit_and_a_bad_one_is_refused() {
    let domain = Domain::new("target");
    let node = domain.node();
    let episodes = services::EPISODES.subscriber(&node).unwrap();
    let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
    let _stack = domain.stack();
    let told = [1.25, -0.375];
    let output = set_target(&domain, "1.25", "-0.375");
    let text = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "{text}");
    assert!(text.contains("accepted"), "{text}");
    let shown = || {
        within(Duration::from_secs(3), || {
            telemetry
                .receive()
                .unwrap()
                .map(|t| t.target)
                .filter(|t| *t == told)
        })
    };
    assert_eq!(shown(), Some(told), "telemetry shows the new target");
    for (x, y, shown) in [
        ("nan", "0", "NaN"),
        ("1.0", "1e9", "1e9"),
        ("1e300", "0", "1e300"),
    ] {
        let output = set_target(&domain, x, y);
        let text = String::from_utf8_lossy(&output.stdout);
        assert_eq!(output.status.code(), Some(3), "{text}");
        // The reason whole, its numbers as written (1e300, not three hundred digits).
        assert!(
            text.contains("rejected: τ_des")
                && text.contains(shown)
                && text.contains("must be finite")
                && text.contains("keeps (1.25, -0.375)"),
            "{text}"
        );
    }
    launch(&node, [0.0, 1.1], 5);
    let report = next(&episodes, Duration::from_secs(20)).expect("an episode report");
    assert_eq!(report.committed, 1, "reason {}", report.reason);
    assert_eq!(
        report.context[TARGET_INDICES], told,
        "τ_des in the committed state"
    );
    // Eq. 5.5 against the new target (on the floor, z = 0 as configured).
    let miss: f64 = (Vector3::from(report.ball_at_hit) - Vector3::from(report.racket_at_hit))
        .abs()
        .sum();
    let landing_cost = if report.seen_landing().is_some() {
        (Vector3::new(told[0], told[1], 0.0) - Vector3::from(report.landing))
            .abs()
            .sum()
    } else {
        10.0
    };
    assert!(
        (report.cost - (100.0 * miss + landing_cost)).abs() < 1e-9,
        "{report:?}"
    );
}
