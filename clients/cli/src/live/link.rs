//! Where the live commands talk to: this machine's domain over iceoryx2, or with
//! `--remote ENDPOINT` a stack on another machine through its bridge (Zenoh). The
//! commands are written once against [`Link`] and print the same either way.
//!
//! The remote side is the `remote` feature (on by default): without it, as the quick
//! first build makes the CLI, nothing of Zenoh is linked and `--remote` says how to get
//! it.

use std::path::PathBuf;
#[cfg(feature = "remote")]
use std::time::Duration;

#[cfg(feature = "remote")]
use anyhow::anyhow;
use rally_ipc::messages::Message;
use rally_ipc::{Node, ask, ipc_failure, open_node};
use rally_ipc::{PubSub, RequestResponse, Subscriber};
use rally_program::failure::Failure;
#[cfg(feature = "remote")]
use {rally_bridge::Remote, rally_bridge::RemoteSubscriber};

/// The options that send a live command to another machine.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct RemoteArgs {
    /// A stack on another machine, through its bridge: `tcp/HOST:7447` (its open door,
    /// read-only: what it exports; no command goes there) or `tls/HOST:7448` (its
    /// authenticated door, with --identity).
    #[arg(long, value_name = "ENDPOINT")]
    pub remote: Option<String>,
    /// The remote stack's name (its bridge's `stack`).
    #[arg(long, value_name = "NAME", default_value = "wam", requires = "remote")]
    pub stack: String,
    /// For a tls/ endpoint, DIR/NAME: this machine's certificate DIR/NAME.pem and key
    /// DIR/NAME.key, and the lab's CA DIR/ca.pem (deploy/bridge/make-lab-ca.sh makes them).
    #[arg(long, value_name = "DIR/NAME", requires = "remote")]
    pub identity: Option<PathBuf>,
}

/// How long a remote command waits for the connection to the bridge.
#[cfg(feature = "remote")]
const CONNECT: Duration = Duration::from_secs(3);

/// This machine's domain, or a session with a remote stack's bridge.
pub enum Link {
    /// A node in this machine's domain.
    Local(Node),
    /// A session with another machine's bridge.
    #[cfg(feature = "remote")]
    Remote(Remote),
}

impl Link {
    /// A node of `name` in this domain, or a session with the remote stack's bridge.
    pub fn open(args: &RemoteArgs, name: &str) -> Result<Self, Failure> {
        match &args.remote {
            None => Ok(Self::Local(open_node(name)?)),
            Some(endpoint) => Self::remote(endpoint, args),
        }
    }

    #[cfg(feature = "remote")]
    fn remote(endpoint: &str, args: &RemoteArgs) -> Result<Self, Failure> {
        Ok(Self::Remote(Remote::connect(
            endpoint,
            &args.stack,
            args.identity.as_deref(),
            CONNECT,
        )?))
    }

    #[cfg(not(feature = "remote"))]
    fn remote(endpoint: &str, _: &RemoteArgs) -> Result<Self, Failure> {
        Err(Failure::BadInput(anyhow::anyhow!(
            "--remote {endpoint}: this program was built without the link to bridges \
             (its `remote` feature); `cargo build --release -p rally-cli -p rally-learner` \
             builds it with"
        )))
    }

    /// Sends `request` to `service`'s server and waits up to `timeout` s for its answer;
    /// `what` names the exchange in errors.
    pub fn ask<Req: Message, Res: Message>(
        &self,
        service: &RequestResponse<Req, Res>,
        request: Req,
        timeout: f64,
        what: &'static str,
    ) -> Result<Res, Failure> {
        match self {
            Self::Local(node) => ask(node, service, request, timeout, what),
            #[cfg(feature = "remote")]
            Self::Remote(remote) => remote
                .ask(service, &request, Duration::from_secs_f64(timeout.max(0.0)))
                .map_err(|e| Failure::from(e).context(what)),
        }
    }

    /// `service`'s samples: here with the history the service keeps, remotely from now on.
    pub fn subscribe<T: Message>(&self, service: &PubSub<T>) -> Result<Feed<T>, Failure> {
        match self {
            Self::Local(node) => Ok(Feed::Local(service.subscriber(node)?)),
            #[cfg(feature = "remote")]
            Self::Remote(remote) => Ok(Feed::Remote(remote.subscribe(service)?)),
        }
    }

    /// Whether `service` has a publisher now (remotely: always maybe, so true).
    pub fn has_publisher<T: Message>(&self, service: &PubSub<T>) -> Result<bool, Failure> {
        use rally_ipc::iceoryx2::service::port_factory::PortFactory as _;
        match self {
            Self::Local(node) => {
                Ok(service.open(node)?.dynamic_config().number_of_publishers() > 0)
            }
            #[cfg(feature = "remote")]
            Self::Remote(_) => Ok(true),
        }
    }
}

/// A subscriber of either kind.
pub enum Feed<T: Message> {
    /// An iceoryx2 subscriber here.
    Local(Subscriber<T>),
    /// A Zenoh subscriber through the remote stack's bridge.
    #[cfg(feature = "remote")]
    Remote(RemoteSubscriber<T>),
}

impl<T: Message> Feed<T> {
    /// The next sample, if one is waiting.
    pub fn receive(&self, what: &'static str) -> Result<Option<T>, Failure> {
        match self {
            Self::Local(subscriber) => subscriber
                .receive()
                .map(|s| s.map(|s| *s))
                .map_err(ipc_failure(what)),
            #[cfg(feature = "remote")]
            Self::Remote(subscriber) => subscriber
                .receive()
                .map_err(|e| Failure::Failed(anyhow!(e).context(what))),
        }
    }
}
