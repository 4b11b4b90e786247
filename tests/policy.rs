//! Pushing policies to a running rallyd: a good one is accepted and takes effect between
//! episodes; malformed ones (wrong dimensions, NaN, negative σ) are rejected with the
//! reason while the old one keeps running.

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use nalgebra::DVector;
use rally_core::hitting::CONTEXT_DIM;
use rally_core::policy::{Features, GaussianPolicy, RandomFourierFeatures};
use rally_ipc::messages::PolicyMessage;
use rally_ipc::{PREFIX_VARIABLE, services};
use rally_testkit::{Domain, binary, within};
use rand::SeedableRng;
use rand::rngs::SmallRng;

/// `rally policy push FILE`, waiting long for rallyd's answer: what it answers is under
/// test, not how fast (on a loaded machine rallyd, just started, answered after 2 s).
fn push_file(domain: &Domain, file: &Path) -> Output {
    Command::new(binary("rally"))
        .args(["policy", "push", "--timeout", "20"])
        .arg(file)
        .env(PREFIX_VARIABLE, &domain.prefix)
        .output()
        .unwrap()
}

fn policy(actions: usize) -> GaussianPolicy {
    policy_over(CONTEXT_DIM, actions)
}

fn policy_over(state: usize, actions: usize) -> GaussianPolicy {
    let mut rng = SmallRng::seed_from_u64(4);
    let rff = RandomFourierFeatures::new(100, state, 1.0, &mut rng);
    GaussianPolicy::contextual(
        Features::RandomFourier(rff),
        &DVector::zeros(actions),
        &DVector::from_element(actions, 0.2),
    )
}

#[test]
fn good_policies_are_taken_and_bad_ones_refused_with_the_reason() {
    let domain = Domain::new("policy");
    let _sim = domain.sim();
    let _rallyd = domain.rallyd(&[]);
    std::thread::sleep(Duration::from_millis(500));
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.json");
    std::fs::write(&good, serde_json::to_string(&policy(14)).unwrap()).unwrap();
    let output = push_file(&domain, &good);
    assert_eq!(
        output.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(String::from_utf8_lossy(&output.stdout).contains("accepted: policy version 2"));
    let wrong = dir.path().join("wrong.json");
    std::fs::write(&wrong, serde_json::to_string(&policy(5)).unwrap()).unwrap();
    let output = push_file(&domain, &wrong);
    assert_eq!(output.status.code(), Some(3));
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        text.contains("rejected")
            && text.contains("14")
            && text.contains("version 2 keeps running"),
        "{text}"
    );
    // Policies of the states before τ_des joined it, [x_b; ẋ_b; T], and before the spin
    // did, [x_b; ẋ_b; T; τ_des].
    for before in [7, 9] {
        let old = dir.path().join(format!("old-{before}.json"));
        std::fs::write(
            &old,
            serde_json::to_string(&policy_over(before, 14)).unwrap(),
        )
        .unwrap();
        let output = push_file(&domain, &old);
        let text = String::from_utf8_lossy(&output.stdout);
        assert_eq!(output.status.code(), Some(3));
        assert!(
            text.contains(&format!("{before}-dimensional state")) && text.contains("has 12"),
            "{text}"
        );
    }
    // Finite, well-formed, and NaN for states the task has: refused at the push.
    let huge = rally_testkit::workspace_root().join("testkit/corpus/policy-projection-1e308.json");
    let output = push_file(&domain, &huge);
    let text = String::from_utf8_lossy(&output.stdout);
    assert_eq!(output.status.code(), Some(3), "{text}");
    assert!(
        text.contains("feature 3 overflows") && text.contains("version 2 keeps running"),
        "{text}"
    );
    // NaN and a negative σ, straight into the message (JSON carries neither).
    let node = domain.node();
    let client = services::POLICY.client(&node).unwrap();
    let message = PolicyMessage::from_policy(&policy(14)).unwrap();
    let ask = |m: &PolicyMessage| {
        let pending = client.send_copy(*m).unwrap();
        within(Duration::from_secs(3), || {
            pending.receive().unwrap().map(|a| *a)
        })
        .expect("an answer")
    };
    let mut nan = message.clone();
    nan.weights[7] = f64::NAN;
    let answer = ask(&nan);
    assert_eq!(answer.accepted, 0);
    assert!(
        answer.reason().contains("not finite"),
        "{}",
        answer.reason()
    );
    let mut negative = message;
    negative.sigma[2] = -0.5;
    let answer = ask(&negative);
    assert!(
        answer.accepted == 0 && answer.reason().contains("σ"),
        "{}",
        answer.reason()
    );
    assert_eq!(answer.version, 2);
    // The accepted one is running (rallyd is idle, so it took it at once).
    let telemetry = services::TELEMETRY.subscriber(&node).unwrap();
    let running = within(Duration::from_secs(3), || {
        telemetry
            .receive()
            .unwrap()
            .map(|t| t.policy_version)
            .filter(|v| *v == 2)
    });
    assert_eq!(running, Some(2));
}
