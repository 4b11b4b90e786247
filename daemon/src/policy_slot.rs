//! The policy slot: a thread serves `rally/daemon/policy`, checks every pushed policy
//! (sizes against the task, finite values, σ > 0, feature parameters) and answers at
//! once; an accepted policy waits in the slot until the loop is between episodes and
//! swaps it in without allocating. The policy it replaces goes back for this thread to
//! drop, off the control path.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::anyhow;
use iceoryx2::prelude::*;
use rally_core::hitting::Committer;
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
}

/// Starts the policy server thread (its node and port are made on it: iceoryx2's ports
/// stay on their thread); the running policy is version 1.
pub fn serve(
    slot: Arc<Slot>,
    dof: usize,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<std::thread::JoinHandle<()>> {
    slot.version.store(1, Ordering::SeqCst);
    let (ready, started) = std::sync::mpsc::channel::<Result<(), String>>();
    let worker = move || {
        let setup = || -> anyhow::Result<_> {
            let node = open_node("rallyd-policy")?;
            let name: ServiceName = services::POLICY.try_into().map_err(|e| anyhow!("{e:?}"))?;
            let server = node
                .service_builder(&name)
                .request_response::<PolicyMessage, PolicyAnswer>()
                .max_clients(16)
                .open_or_create()
                .map_err(|e| anyhow!("{e:?}"))?
                .server_builder()
                .create()
                .map_err(|e| anyhow!("{e:?}"))?;
            Ok((node, server))
        };
        let (node, server) = match setup() {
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
            if let Ok(mut retired) = slot.retired.lock() {
                retired.take();
            }
            std::thread::sleep(POLL_PERIOD);
        }
        drop(server);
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

fn check(message: &PolicyMessage, dof: usize) -> Result<GaussianPolicy, String> {
    let policy = message.to_policy().map_err(|e| e.to_string())?;
    Committer::check(&policy, dof).map_err(|e| e.to_string())?;
    Ok(policy)
}
