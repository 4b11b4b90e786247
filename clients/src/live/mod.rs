//! Commands that talk to running processes over iceoryx2: `rally launch`, `rally tracker`
//! (with its NatNet source), `rally status`, `rally policy push`, `rally target`.

pub mod launch;
pub mod natnet;
pub mod policy;
pub mod status;
pub mod target;
pub mod tracker;

use std::time::{Duration, Instant};

use anyhow::anyhow;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rally_core::ipc::{IpcError, open_node, pub_sub};

use crate::failure::Failure;

pub type IpcNode = Node<ipc::Service>;

pub fn node(name: &str) -> Result<IpcNode, Failure> {
    open_node(name).map_err(|e: IpcError| Failure::Failed(anyhow!(e)))
}

/// A subscriber to `service` with `history` samples of the past; errors name the service.
pub fn subscriber<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    service: &str,
    history: usize,
) -> Result<Subscriber<ipc::Service, T, ()>, Failure> {
    pub_sub::<T>(node, service, history)
        .map_err(|e| Failure::Failed(anyhow!(e)))?
        .subscriber_builder()
        .create()
        .map_err(|e| Failure::Failed(anyhow!("subscribing to {service}: {e:?}")))
}

/// An iceoryx2 error as a failure, with what was being done.
pub fn ipc_failure(context: &'static str) -> impl Fn(&dyn core::fmt::Debug) -> Failure {
    move |e| Failure::Failed(anyhow!("{context}: {e:?}"))
}

/// Sends `request` to rallyd's server of `service` (request-response) from `node` and waits
/// up to `timeout` s for its answer; `what` names the exchange in errors.
pub fn ask<Request, Answer>(
    node: &IpcNode,
    service: &str,
    request: Request,
    timeout: f64,
    what: &'static str,
) -> Result<Answer, Failure>
where
    Request: core::fmt::Debug + Copy + ZeroCopySend + 'static,
    Answer: core::fmt::Debug + Copy + ZeroCopySend + 'static,
{
    let failed = |e: &dyn core::fmt::Debug| Failure::Failed(anyhow!("{what}: {e:?}"));
    let name: ServiceName = service.try_into().map_err(|e| failed(&e))?;
    let client = node
        .service_builder(&name)
        .request_response::<Request, Answer>()
        .max_clients(16)
        .open_or_create()
        .map_err(|e| failed(&e))?
        .client_builder()
        .create()
        .map_err(|e| failed(&e))?;
    let pending = client.send_copy(request).map_err(|e| failed(&e))?;
    poll(Duration::from_secs_f64(timeout.max(0.0)), || {
        pending
            .receive()
            .map(|a| a.map(|a| *a))
            .map_err(|e| failed(&e))
    })?
    .ok_or_else(|| {
        Failure::Failed(anyhow!(
            "{what}: rallyd did not answer within {timeout} s: is it running?"
        ))
    })
}

/// Polls `f` every 100 µs until it yields or `within` passes.
pub fn poll<T>(
    within: Duration,
    mut f: impl FnMut() -> Result<Option<T>, Failure>,
) -> Result<Option<T>, Failure> {
    let until = Instant::now() + within;
    loop {
        if let Some(value) = f()? {
            return Ok(Some(value));
        }
        if Instant::now() >= until {
            return Ok(None);
        }
        std::thread::sleep(Duration::from_micros(100));
    }
}
