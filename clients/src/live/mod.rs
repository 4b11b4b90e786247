//! Commands that talk to running processes over iceoryx2: `rally launch`, `rally tracker`.

pub mod launch;
pub mod policy;
pub mod status;
pub mod tracker;

use std::time::{Duration, Instant};

use anyhow::anyhow;
use iceoryx2::prelude::*;
use rally_core::ipc::{IpcError, open_node};

use crate::failure::Failure;

pub type IpcNode = Node<ipc::Service>;

pub fn node(name: &str) -> Result<IpcNode, Failure> {
    open_node(name).map_err(|e: IpcError| Failure::Failed(anyhow!(e)))
}

/// An iceoryx2 error as a failure, with what was being done.
pub fn ipc_failure(context: &'static str) -> impl Fn(&dyn core::fmt::Debug) -> Failure {
    move |e| Failure::Failed(anyhow!("{context}: {e:?}"))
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
