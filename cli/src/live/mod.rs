//! Commands that talk to running processes over iceoryx2: `rally launch`,
//! `rally status`, `rally episodes`, `rally policy push`, `rally target` — the last four
//! also to a stack on another machine, through its bridge ([`link`]).

pub mod launch;
pub mod link;
pub mod policy;
pub mod status;
pub mod target;

use std::time::{Duration, Instant};

use anyhow::anyhow;
use rally_ipc::iceoryx2::prelude::ZeroCopySend;
use rally_ipc::{IpcError, Node, PubSub, RequestResponse, Subscriber, open_node};

use crate::failure::Failure;

pub type IpcNode = Node;

impl From<IpcError> for Failure {
    fn from(error: IpcError) -> Self {
        Self::Failed(error.into())
    }
}

pub fn node(name: &str) -> Result<IpcNode, Failure> {
    Ok(open_node(name)?)
}

/// A subscriber to `service`; errors name the service.
pub fn subscriber<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &IpcNode,
    service: &PubSub<T>,
) -> Result<Subscriber<T>, Failure> {
    Ok(service.subscriber(node)?)
}

/// Sends `request` to rallyd's server of `service` from `node` and waits up to `timeout`
/// s for its answer; `what` names the exchange in errors.
pub fn ask<Request, Answer>(
    node: &IpcNode,
    service: &RequestResponse<Request, Answer>,
    request: Request,
    timeout: f64,
    what: &'static str,
) -> Result<Answer, Failure>
where
    Request: core::fmt::Debug + Copy + ZeroCopySend + 'static,
    Answer: core::fmt::Debug + Copy + ZeroCopySend + 'static,
{
    let client = service.client(node)?;
    let pending = client
        .send_copy(request)
        .map_err(|e| Failure::Failed(anyhow::Error::new(e).context(what)))?;
    poll(Duration::from_secs_f64(timeout.max(0.0)), || {
        pending
            .receive()
            .map(|a| a.map(|a| *a))
            .map_err(|e| Failure::Failed(anyhow::Error::new(e).context(what)))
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

/// An iceoryx2 error as a failure, with what was being done.
pub fn ipc_failure<E: std::error::Error + Send + Sync + 'static>(
    context: &'static str,
) -> impl Fn(E) -> Failure {
    move |e| Failure::Failed(anyhow::Error::new(e).context(context))
}
