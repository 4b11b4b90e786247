//! Joining a domain: the node every process opens, and removing a domain's last file
//! once nothing of it runs.

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// An iceoryx2 node of this crate's service type (shared memory between processes).
pub type Node = iceoryx2::node::Node<ipc::Service>;

/// The environment variable that sets the iceoryx2 file prefix, so that parallel tests
/// (and parallel rally set-ups) never see each other's shared memory.
pub const PREFIX_VARIABLE: &str = "RALLY_IOX2_PREFIX";

/// An iceoryx2 operation that failed: what was being done, and iceoryx2's error.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {source}")]
pub struct IpcError {
    /// What was being done.
    pub what: String,
    /// iceoryx2's error (or rally's own refusal).
    #[source]
    pub source: Box<dyn std::error::Error + Send + Sync>,
}

impl IpcError {
    /// What was being done (`what`) and its error.
    pub fn new(
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> Self {
        Self {
            what: what.into(),
            source: Box::new(source),
        }
    }
}

/// A refusal of this crate's own (not iceoryx2's).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct Refused(String);

/// The iceoryx2 config: the defaults with file prefix `prefix`.
fn config(prefix: Option<&str>) -> Result<Config, IpcError> {
    let mut config = Config::default();
    if let Some(prefix) = prefix {
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| {
                IpcError::new(
                    format!(
                        "the prefix {prefix:?} (a file-name part: letters, digits, '_', '-', '.', not empty)"
                    ),
                    e,
                )
            })?;
    }
    Ok(config)
}

/// Opens this process's node in the domain of `RALLY_IOX2_PREFIX` (iceoryx2's default
/// when unset or empty), after removing what dead processes left behind, so a restart after
/// `kill -9` needs no manual clean-up. iceoryx2's own signal handling is off: rally's
/// processes handle SIGINT and SIGTERM themselves.
pub fn open_node(name: &str) -> Result<Node, IpcError> {
    open_node_with_prefix(name, prefix_from_env().as_deref())
}

/// The domain `RALLY_IOX2_PREFIX` names, if it is set and not empty.
pub fn prefix_from_env() -> Option<String> {
    std::env::var(PREFIX_VARIABLE)
        .ok()
        .filter(|p| !p.is_empty())
}

/// [`open_node`] in the domain `prefix` (None: iceoryx2's default).
pub fn open_node_with_prefix(name: &str, prefix: Option<&str>) -> Result<Node, IpcError> {
    let config = config(prefix)?;
    let node = NodeBuilder::new()
        .name(
            &NodeName::new(name)
                .map_err(|e| IpcError::new(format!("the node name {name:?}"), e))?,
        )
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::new(format!("creating the node {name:?}"), e))?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// Removes the one file an iceoryx2 domain keeps after its last node is gone, so a test
/// or a demo under its own prefix leaves no shared memory behind. Refused while any
/// node of the domain is alive (dead ones are cleaned up first).
pub fn remove_domain(prefix: &str) -> Result<(), IpcError> {
    let config = config(Some(prefix))?;
    // A node of our own removes what dead processes left; then none may be alive.
    drop(open_node_with_prefix("rally-cleanup", Some(prefix))?);
    let mut alive = 0usize;
    Node::list(&config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new("listing the domain's nodes", e))?;
    if alive > 0 {
        return Err(IpcError::new(
            format!("removing the domain {prefix:?}"),
            Refused(format!("{alive} of its nodes are still alive")),
        ));
    }
    // SAFETY: no node of this domain is alive (checked just above), so nothing maps
    // the segment; a process that joins from now on creates it anew.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .map(|_| ())
        .map_err(|e| IpcError::new(format!("removing the domain {prefix:?}"), e))
}
