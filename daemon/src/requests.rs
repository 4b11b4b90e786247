//! What the learner and the operator ask of a running rallyd, served off the control
//! path by one thread. `rally/daemon/policy`: every pushed policy is checked (sizes
//! against the task, finite values, σ > 0, feature parameters) and answered at once; an
//! accepted one waits in the slot until the loop is between episodes and swaps it in
//! without allocating, and the policy it replaces comes back here to be dropped.
//! `rally/daemon/target`: a new τ_des, checked and answered the same way, taken by the
//! loop at its next tick for the next commit.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::anyhow;
use iceoryx2::prelude::*;
use rally_core::hitting::{Committer, valid_target};
use rally_core::ipc::messages::{TargetAnswer, TargetRequest};
use rally_core::ipc::open_node;
use rally_core::ipc::policy::{PolicyAnswer, PolicyMessage};
use rally_core::ipc::services;
use rally_core::policy::GaussianPolicy;

/// How often the server looks for a pushed policy. Each wake-up is a timer interrupt,
/// possibly on the loop's CPU, that delays the loop by microseconds when it lands at a
/// deadline; pushes come between episodes, so waiting 10 ms for an answer costs nothing.
const POLL_PERIOD: Duration = Duration::from_millis(10);

#[derive(Default)]
pub struct Slot {
    /// An accepted policy and its version, not yet in use.
    pub pending: Mutex<Option<(u64, GaussianPolicy)>>,
    /// The policy last replaced, to be dropped here.
    pub retired: Mutex<Option<GaussianPolicy>>,
    /// The last version handed out.
    pub version: AtomicU64,
    /// Where accepted policies go when rallyd records (`--record`).
    pub recorded: Mutex<Option<std::sync::mpsc::Sender<(u64, GaussianPolicy)>>>,
    /// An accepted τ_des (x, y), not yet taken by the loop.
    pub target: Mutex<Option<[f64; 2]>>,
}

/// Starts the request server thread (its node and ports are made on it: iceoryx2's
/// ports stay on their thread); the running policy is version 1, the target `target`.
pub fn serve(
    slot: Arc<Slot>,
    dof: usize,
    target: [f64; 2],
    stop: Arc<AtomicBool>,
) -> anyhow::Result<std::thread::JoinHandle<()>> {
    slot.version.store(1, Ordering::SeqCst);
    let (ready, started) = std::sync::mpsc::channel::<Result<(), String>>();
    let worker = move || {
        let setup = || -> anyhow::Result<_> {
            let node = open_node("rallyd-policy")?;
            let server = serve_requests::<PolicyMessage, PolicyAnswer>(&node, services::POLICY)?;
            let targets = serve_requests::<TargetRequest, TargetAnswer>(&node, services::TARGET)?;
            Ok((node, server, targets))
        };
        let mut target = target;
        let (node, server, targets) = match setup() {
            Ok(ports) => {
                let _ = ready.send(Ok(()));
                ports
            }
            Err(e) => {
                let _ = ready.send(Err(format!("{e:#}")));
                return;
            }
        };
        while !stop.load(Ordering::SeqCst) {
            while let Ok(Some(request)) = server.receive() {
                let answer = match check(&request, dof) {
                    Ok(policy) => {
                        let version = slot.version.fetch_add(1, Ordering::SeqCst) + 1;
                        if let Ok(recorded) = slot.recorded.lock()
                            && let Some(recorder) = recorded.as_ref()
                        {
                            let _ = recorder.send((version, policy.clone()));
                        }
                        if let Ok(mut pending) = slot.pending.lock() {
                            *pending = Some((version, policy));
                        }
                        PolicyAnswer::accepted(version)
                    }
                    Err(reason) => {
                        PolicyAnswer::rejected(slot.version.load(Ordering::SeqCst), &reason)
                    }
                };
                let _ = request.send_copy(answer);
            }
            while let Ok(Some(request)) = targets.receive() {
                let accepted = valid_target(request.target)
                    && slot
                        .target
                        .lock()
                        .map(|mut pending| *pending = Some(request.target))
                        .is_ok();
                if accepted {
                    target = request.target;
                }
                let _ = request.send_copy(TargetAnswer {
                    accepted: u32::from(accepted),
                    target,
                });
            }
            if let Ok(mut retired) = slot.retired.lock() {
                retired.take();
            }
            std::thread::sleep(POLL_PERIOD);
        }
        drop((server, targets));
        drop(node);
    };
    let handle = std::thread::Builder::new()
        .name("policy".into())
        .spawn(worker)?;
    started
        .recv()
        .map_err(|_| anyhow!("the policy thread died at start"))?
        .map_err(|e| anyhow!("the policy service: {e}"))?;
    Ok(handle)
}

/// The server of the request-response `service`.
fn serve_requests<Request, Answer>(
    node: &Node<ipc::Service>,
    service: &str,
) -> anyhow::Result<iceoryx2::port::server::Server<ipc::Service, Request, (), Answer, ()>>
where
    Request: core::fmt::Debug + Copy + ZeroCopySend + 'static,
    Answer: core::fmt::Debug + Copy + ZeroCopySend + 'static,
{
    let name: ServiceName = service.try_into().map_err(|e| anyhow!("{e:?}"))?;
    node.service_builder(&name)
        .request_response::<Request, Answer>()
        .max_clients(16)
        .open_or_create()
        .map_err(|e| anyhow!("{service}: {e:?}"))?
        .server_builder()
        .create()
        .map_err(|e| anyhow!("{service}: {e:?}"))
}

fn check(message: &PolicyMessage, dof: usize) -> Result<GaussianPolicy, String> {
    let policy = message.to_policy().map_err(|e| e.to_string())?;
    Committer::check(&policy, dof).map_err(|e| e.to_string())?;
    Ok(policy)
}
