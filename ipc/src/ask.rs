//! The wire as a program uses it: an iceoryx2 error as the program's [`Failure`], a
//! request sent and its answer awaited, and a poll until something comes.

use std::time::{Duration, Instant};

use iceoryx2::prelude::ZeroCopySend;
use rally_program::Failure;

use crate::{IpcError, RequestResponse, node::Node};

impl From<IpcError> for Failure {
    fn from(error: IpcError) -> Self {
        Self::Failed(error.into())
    }
}

/// An iceoryx2 error as a failure, with what was being done.
pub fn ipc_failure<E: std::error::Error + Send + Sync + 'static>(
    context: &'static str,
) -> impl Fn(E) -> Failure {
    move |e| Failure::Failed(anyhow::Error::new(e).context(context))
}

/// Sends `request` to rallyd's server of `service` from `node` and waits up to `timeout`
/// s for its answer; `what` names the exchange in errors.
pub fn ask<Request, Answer>(
    node: &Node,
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
    let pending = client.send_copy(request).map_err(ipc_failure(what))?;
    poll(Duration::from_secs_f64(timeout.max(0.0)), || {
        pending
            .receive()
            .map(|a| a.map(|a| *a))
            .map_err(ipc_failure(what))
    })?
    .ok_or_else(|| {
        Failure::Failed(anyhow::anyhow!(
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
