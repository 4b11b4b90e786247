//! A helper thread of rallyd's with iceoryx2 ports of its own (the outbox, the request
//! server): it opens its own node — iceoryx2's ports stay on the thread that made them —
//! and rallyd starts only once they are open, or says why they could not be.

use std::sync::mpsc;
use std::thread::JoinHandle;

use rally_ipc::{IpcError, Node, open_node_with_prefix};

/// Starts thread `name`: on it, a node `node_name` in the domain `prefix`, the ports
/// `open` makes on it, then `run` with them (the node lives as long as `run`). Returns
/// when the ports are open, with the thread's handle, or with why they are not.
pub fn start<P>(
    name: &'static str,
    node_name: &'static str,
    prefix: Option<&str>,
    open: impl FnOnce(&Node) -> Result<P, IpcError> + Send + 'static,
    run: impl FnOnce(P) + Send + 'static,
) -> Result<JoinHandle<()>, IpcError> {
    let (ready, started) = mpsc::channel::<Result<(), IpcError>>();
    let prefix = prefix.map(str::to_owned);
    let worker = move || {
        let opened = open_node_with_prefix(node_name, prefix.as_deref())
            .and_then(|node| open(&node).map(|ports| (node, ports)));
        match opened {
            Ok((_node, ports)) => {
                let _ = ready.send(Ok(()));
                run(ports);
            }
            Err(e) => {
                let _ = ready.send(Err(e));
            }
        }
    };
    let handle = std::thread::Builder::new()
        .name(name.into())
        .spawn(worker)
        .map_err(|e| IpcError::new(format!("starting the {name} thread"), e))?;
    match started.recv() {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => Err(e),
        Err(e) => Err(IpcError::new(format!("the {name} thread died at start"), e)),
    }
}
