//! What rally's processes say to each other over iceoryx2: the message types
//! (`messages`), the service names and the one way every process opens its node.

pub mod messages;
pub mod policy;

use iceoryx2::config::Config;
use iceoryx2::prelude::*;

/// The service names.
pub mod services {
    pub const JOINT_COMMAND: &str = "rally/backend/command";
    pub const JOINT_STATE: &str = "rally/backend/state";
    pub const BALL_TRUTH: &str = "rally/sim/ball";
    pub const SIM_EVENTS: &str = "rally/sim/events";
    pub const SIM_CLOCK: &str = "rally/sim/clock";
    pub const LAUNCH: &str = "rally/sim/launch";
    pub const OBSERVATIONS: &str = "rally/tracker/observations";
    pub const TELEMETRY: &str = "rally/daemon/telemetry";
    pub const EPISODES: &str = "rally/daemon/episodes";
    pub const POLICY: &str = "rally/daemon/policy";
    pub const TARGET: &str = "rally/daemon/target";
}

/// The environment variable that sets the iceoryx2 file prefix, so that parallel tests
/// (and parallel rally setups) never see each other's shared memory.
pub const PREFIX_VARIABLE: &str = "RALLY_IOX2_PREFIX";

#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {0}")]
pub struct IpcError(pub String);

impl IpcError {
    pub fn of(context: &str, error: impl core::fmt::Debug) -> Self {
        Self(format!("{context}: {error:?}"))
    }
}

/// The iceoryx2 config: the defaults with file prefix `prefix`.
pub fn config(prefix: Option<&str>) -> Result<Config, IpcError> {
    let mut config = Config::default();
    if let Some(prefix) = prefix {
        config.global.prefix = FileName::new(prefix.as_bytes())
            .map_err(|e| IpcError::of(&format!("prefix {prefix}"), e))?;
    }
    Ok(config)
}

/// Opens this process's node, with the prefix of `RALLY_IOX2_PREFIX` if set
/// (iceoryx2's signal handling off: processes handle SIGINT
/// and SIGTERM themselves) after removing what dead processes left behind, so a
/// restart after `kill -9` needs no manual cleanup. The one function of core that touches
/// the system: every process needs it the same way.
pub fn open_node(name: &str) -> Result<Node<ipc::Service>, IpcError> {
    open_node_with_prefix(name, std::env::var(PREFIX_VARIABLE).ok().as_deref())
}

/// [`open_node`] with the iceoryx2 file prefix given (None: iceoryx2's default).
pub fn open_node_with_prefix(
    name: &str,
    prefix: Option<&str>,
) -> Result<Node<ipc::Service>, IpcError> {
    let config = config(prefix)?;
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| IpcError::of(name, e))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| IpcError::of("creating the node", e))?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// A publish-subscribe service of `T` named `name`, with room for `subscribers` and a
/// history of `history` samples for late joiners, safe overflow on (a slow subscriber
/// never blocks the publisher).
pub fn pub_sub<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    history: usize,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    IpcError,
> {
    let service_name: ServiceName = name.try_into().map_err(|e| IpcError::of(name, e))?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .max_publishers(4)
        .max_subscribers(16)
        .history_size(history)
        .subscriber_max_buffer_size(history.max(64))
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| IpcError::of(name, e))
}

/// Removes the one file an iceoryx2 domain keeps after its last node is gone, so a test
/// under its own prefix leaves no shared memory behind. Call it only when no process of
/// that domain runs any more (the tests call it after their processes have exited).
pub fn remove_domain(prefix: &str) -> Result<(), IpcError> {
    let config = config(Some(prefix))?;
    // Safety: the caller guarantees no process of this domain is alive.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) }
        .map(|_| ())
        .map_err(|e| IpcError::of("removing the domain", e))
}
