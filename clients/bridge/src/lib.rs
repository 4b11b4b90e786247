//! rally beyond one machine: a bridge between a domain's iceoryx2 services and Zenoh.
//!
//! iceoryx2 ends at the machine's edge; the bridge carries chosen services across it,
//! both ways, under `rally/<stack>/…` keys:
//!
//! - a stack's **topics** (telemetry, episodes, observations) out to the network, or
//!   another stack's into this domain ([`crossing::Export`], [`crossing::Import`]);
//! - **commands** (policy pushes, target changes) from the network to this domain's
//!   rallyd, answered with rallyd's own accept or reject ([`crossing::Accept`]), or from
//!   this domain to another stack ([`crossing::Forward`]): a learner pushes to its local
//!   policy service as it would to a local rallyd.
//!
//! It listens at two doors ([`doors`]): the open one, where anyone who reaches it sees
//! what is exported and every command is refused ([`crossing::Refuse`]), logged and
//! counted; and the authenticated one, mutual TLS with the lab's CA, the only way a
//! command reaches rallyd — and only those the config's `accept` names. By default
//! nothing that commands the robot crosses.
//!
//! Messages cross in postcard ([`codec`]); what is refused and how many peers are
//! connected is published as `rally/bridge/status`, which `rally status` shows.

pub mod answer;
mod bridge;
pub mod codec;
pub mod config;
pub mod crossing;
pub mod doors;
pub mod handshakes;
mod log;
pub mod remote;
pub mod versions;

pub use bridge::{Bridge, BridgeError};
pub use config::BridgeConfig;
pub use log::Counts;
pub use remote::{Remote, RemoteError, RemoteSubscriber};
