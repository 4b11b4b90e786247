//! What the learner and the operator ask of a running rallyd, served off the control
//! path by one thread. `rally/daemon/policy`: every pushed policy is checked (sizes
//! against the task, finite values, σ > 0, feature parameters) and answered at once; an
//! accepted one goes through a mailbox to the loop, which swaps it in between episodes
//! without allocating, and the policy it replaces comes back here to be dropped.
//! `rally/daemon/target`: a new τ_des, checked and answered the same way.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::Duration;

use rally_core::hitting::{Committer, MAX_TARGET, valid_target};
use rally_core::policy::GaussianPolicy;
use rally_ipc::messages::{PolicyAnswer, PolicyMessage, TargetAnswer};
use rally_ipc::{IpcError, services};

use crate::mailbox::RequestSide;

/// How often the server looks for requests. Each wake-up is a timer interrupt, possibly
/// on the loop's CPU, that delays the loop by microseconds when it lands at a deadline;
/// pushes come between episodes, so waiting 10 ms for an answer costs nothing.
const POLL_PERIOD: Duration = Duration::from_millis(10);

/// Where accepted policies go besides the loop: the recorder (`--record`), which may
/// allocate.
pub type PolicyLog = mpsc::Sender<(u64, GaussianPolicy)>;

/// Starts the request thread (its node and ports are made on it: iceoryx2's ports stay
/// on their thread); the running policy is version 1, the target `target`.
pub fn serve(
    prefix: Option<&str>,
    mut mail: RequestSide,
    dof: usize,
    target: [f64; 2],
    log: Option<PolicyLog>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<()>, IpcError> {
    crate::worker::start(
        "requests",
        "rallyd-requests",
        prefix,
        |node| {
            Ok((
                services::POLICY.server(node)?,
                services::TARGET.server(node)?,
            ))
        },
        move |(policies, targets)| {
            let (mut version, mut target) = (1u64, target);
            while !stop.load(Ordering::SeqCst) {
                while let Ok(Some(request)) = policies.receive() {
                    let answer = match check(&request, dof) {
                        Ok(policy) if !mail.policies.is_full() => {
                            version += 1;
                            if let Some(log) = &log {
                                let _ = log.send((version, policy.clone()));
                            }
                            let _ = mail.policies.push((version, policy));
                            PolicyAnswer::accepted(version)
                        }
                        Ok(_) => PolicyAnswer::rejected(
                            version,
                            "two pushes already wait for the episode to end; push again later",
                        ),
                        Err(reason) => PolicyAnswer::rejected(version, &reason),
                    };
                    let _ = request.send_copy(answer);
                }
                while let Ok(Some(request)) = targets.receive() {
                    let [x, y] = request.target.map(rally_core::check::number);
                    let answer = if !valid_target(request.target) {
                        let reason = format!(
                            "τ_des ({x}, {y}) must be finite, x and y within {MAX_TARGET} m"
                        );
                        TargetAnswer::rejected(target, &reason)
                    } else if mail.targets.push(request.target).is_err() {
                        let reason =
                            "a target change already waits for the loop; set it again later";
                        TargetAnswer::rejected(target, reason)
                    } else {
                        target = request.target;
                        TargetAnswer::accepted(target)
                    };
                    let _ = request.send_copy(answer);
                }
                // Policies the loop replaced are dropped here.
                while mail.retired.pop().is_ok() {}
                std::thread::sleep(POLL_PERIOD);
            }
        },
    )
}

fn check(message: &PolicyMessage, dof: usize) -> Result<GaussianPolicy, String> {
    let policy = message.to_policy().map_err(|e| e.to_string())?;
    Committer::check(&policy, dof).map_err(|e| e.to_string())?;
    Ok(policy)
}
