//! rally's wire: what its processes say to each other over iceoryx2.
//!
//! - [`messages`]: every payload, `#[repr(C)]`, fixed-size and `Copy`, with a stable
//!   type name (`rally::v1::JointCommand`, …) that any language can declare: iceoryx2
//!   matches payloads by that name, their size and their alignment.
//! - [`services`]: one descriptor per service — name, payload, pattern, history, buffer,
//!   publishers, subscribers — the only place they are stated. Every process opens its
//!   ports through them, so no two can disagree.
//! - [`open_node`]: the one way a process joins a domain (the iceoryx2 prefix of
//!   `RALLY_IOX2_PREFIX`), after removing what dead processes left behind.
//! - [`ask`] and [`poll`]: a request and its awaited answer, and a poll until something
//!   comes, failing as a program's [`rally_program::Failure`].
//! - [`children`]: programs started as children in a domain of their own, and stopped.
//!
//! The sizes the wire carries (policy features, the hitting state, θ) are defined by the
//! algorithms in `rally-core` and only checked here.

#![warn(missing_docs, unreachable_pub)]

mod ask;
pub mod children;
pub mod messages;
mod node;
mod service;
pub mod services;
mod time;

pub use ask::{ask, ipc_failure, poll};
pub use iceoryx2;
pub use node::{
    IpcError, Node, PREFIX_VARIABLE, open_node, open_node_with_prefix, prefix_from_env,
    remove_domain,
};
pub use service::{Client, PubSub, Publisher, RequestResponse, Server, Subscriber};
pub use time::{to_ns, to_seconds};
