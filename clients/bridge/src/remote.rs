//! A stack on another machine, reached through its bridge without a bridge of one's own:
//! what `rally status`, `rally episodes`, `rally policy push`, `rally target` and `rally
//! learn --online` use with `--remote ENDPOINT`. A `tcp/` endpoint is the bridge's open
//! door, read-only: it shows what is exported, and a command is not even asked there; a
//! `tls/` one its authenticated door, with this machine's certificate from the lab's CA.
//! An answer is believed only from the stack asked (its reply's key is that stack's).

use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use rally_ipc::{PubSub, RequestResponse};
use zenoh::handlers::FifoChannelHandler;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::codec::{Malformed, decode, encode};
use crate::config::AuthenticatedDoor;
use crate::crossing::Message;
use crate::doors::{self, DoorError};

/// Why a remote exchange failed.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    #[error(transparent)]
    Door(#[from] DoorError),
    #[error("{endpoint} is not a tcp/HOST:PORT or tls/HOST:PORT endpoint")]
    Endpoint { endpoint: String },
    #[error("a tls/ endpoint needs --identity DIR/NAME (DIR/ca.pem, DIR/NAME.pem, DIR/NAME.key)")]
    NoIdentity,
    #[error("no bridge at {endpoint} within {seconds} s: is it running, and listening there?")]
    Unreachable { endpoint: String, seconds: f64 },
    #[error(
        "the bridge at {endpoint} refused this identity's TLS handshake: is {certificate} \
         signed by the bridge's lab CA, and {ca} that CA?"
    )]
    Refused {
        endpoint: String,
        certificate: String,
        ca: String,
    },
    #[error(
        "{endpoint} is a bridge's open door, which is read-only: commands go only through \
         its authenticated door (--remote tls/HOST:PORT --identity DIR/NAME)"
    )]
    OpenDoor { endpoint: String },
    #[error("{key}: {reason}")]
    Network { key: String, reason: String },
    /// The remote bridge's own error (rallyd did not answer it, a malformed request).
    #[error("the stack's bridge: {0}")]
    Bridge(String),
    #[error("no answer on {key} within {seconds} s: is the stack called {stack:?}?")]
    NoAnswer {
        key: String,
        stack: String,
        seconds: f64,
    },
    #[error(transparent)]
    Malformed(#[from] Malformed),
}

/// How a program fails on a remote error: what the user named is bad input (exit 2), a
/// command the open door never takes is refused (exit 3), the rest failed (exit 1).
impl From<RemoteError> for rally_program::Failure {
    fn from(error: RemoteError) -> Self {
        match error {
            RemoteError::Endpoint { .. } | RemoteError::NoIdentity => Self::BadInput(error.into()),
            RemoteError::Door(_) => Self::BadInput(error.into()),
            // Refused before it was asked: a command the open door never takes.
            RemoteError::OpenDoor { .. } => Self::Rejected(error.into()),
            _ => Self::Failed(error.into()),
        }
    }
}

/// A session with one stack's bridge.
pub struct Remote {
    session: Session,
    stack: String,
    endpoint: String,
    /// Through the authenticated door (a `tls/` endpoint).
    authenticated: bool,
}

/// `DIR/NAME`: the lab's CA `DIR/ca.pem`, this machine's `DIR/NAME.pem` and `DIR/NAME.key`.
pub fn identity(prefix: &Path, connect: &str) -> AuthenticatedDoor {
    let folder = prefix.parent().unwrap_or(Path::new("")).to_path_buf();
    let name = prefix.file_name().map(PathBuf::from).unwrap_or_default();
    let file = |extension: &str| folder.join(name.with_extension(extension));
    AuthenticatedDoor {
        listen: Vec::new(),
        connect: vec![connect.to_owned()],
        ca: folder.join("ca.pem"),
        certificate: file("pem"),
        key: file("key"),
    }
}

impl Remote {
    /// Connects to the bridge at `endpoint` as a peer, and waits up to `within` for the
    /// connection.
    pub fn connect(
        endpoint: &str,
        stack: &str,
        identity_prefix: Option<&Path>,
        within: Duration,
    ) -> Result<Self, RemoteError> {
        let session = if endpoint.starts_with("tls/") {
            let prefix = identity_prefix.ok_or(RemoteError::NoIdentity)?;
            doors::authenticated_door(&identity(prefix, endpoint))?
        } else if endpoint.starts_with("tcp/") {
            doors::open_client(endpoint)?
        } else {
            return Err(RemoteError::Endpoint {
                endpoint: endpoint.to_owned(),
            });
        };
        let until = Instant::now() + within;
        while session.info().peers_zid().wait().next().is_none() {
            if Instant::now() >= until {
                return Err(not_connected(endpoint, identity_prefix, within));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(Self {
            session,
            stack: stack.to_owned(),
            endpoint: endpoint.to_owned(),
            authenticated: endpoint.starts_with("tls/"),
        })
    }

    /// Asks the stack's `service` (a command: through the authenticated door only) and
    /// waits up to `timeout` for its answer — an answer from the stack asked.
    pub fn ask<Req: Message, Res: Message>(
        &self,
        service: &RequestResponse<Req, Res>,
        request: &Req,
        timeout: Duration,
    ) -> Result<Res, RemoteError> {
        if !self.authenticated {
            return Err(RemoteError::OpenDoor {
                endpoint: self.endpoint.clone(),
            });
        }
        let key = doors::key(&self.stack, service.name);
        let network = |reason: String| RemoteError::Network {
            key: key.clone(),
            reason,
        };
        let replies = self
            .session
            .get(&key)
            .payload(encode(request))
            .attachment(self.session.zid().to_string())
            .timeout(timeout)
            .wait()
            .map_err(|e| network(e.to_string()))?;
        let until = Instant::now() + timeout;
        loop {
            let left = until.saturating_duration_since(Instant::now());
            let reply =
                replies
                    .recv_timeout(left)
                    .ok()
                    .flatten()
                    .ok_or_else(|| RemoteError::NoAnswer {
                        key: key.clone(),
                        stack: self.stack.clone(),
                        seconds: timeout.as_secs_f64(),
                    })?;
            match reply.into_result() {
                // Another stack's answer (a peer answering for it) is not believed.
                Ok(sample) if sample.key_expr().as_str() != key => continue,
                Ok(sample) => return Ok(decode(&sample.payload().to_bytes(), "answer")?),
                Err(error) => {
                    return Err(RemoteError::Bridge(
                        error
                            .payload()
                            .try_to_string()
                            .map_or_else(|_| "an error without text".into(), |s| s.into_owned()),
                    ));
                }
            }
        }
    }

    /// The stack's samples of `service`, from now on (the network keeps no history).
    pub fn subscribe<T: Message>(
        &self,
        service: &PubSub<T>,
    ) -> Result<RemoteSubscriber<T>, RemoteError> {
        let key = doors::key(&self.stack, service.name);
        let subscriber = self
            .session
            .declare_subscriber(key.clone())
            .wait()
            .map_err(|e| RemoteError::Network {
                key,
                reason: e.to_string(),
            })?;
        Ok(RemoteSubscriber {
            subscriber,
            payload: PhantomData,
        })
    }
}

/// A remote topic, received as a local subscriber's is.
pub struct RemoteSubscriber<T> {
    subscriber: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    payload: PhantomData<fn() -> T>,
}

impl<T: Message> RemoteSubscriber<T> {
    /// The next sample, if one is waiting.
    pub fn receive(&self) -> Result<Option<T>, RemoteError> {
        match self.subscriber.try_recv() {
            Ok(Some(sample)) => Ok(Some(decode(&sample.payload().to_bytes(), "sample")?)),
            Ok(None) => Ok(None),
            Err(e) => Err(RemoteError::Network {
                key: self.subscriber.key_expr().to_string(),
                reason: e.to_string(),
            }),
        }
    }
}

/// Why no bridge came at `endpoint`: at a `tls/` endpoint whose port takes a TCP
/// connection, the bridge is there and refused the identity's handshake.
fn not_connected(endpoint: &str, identity_prefix: Option<&Path>, within: Duration) -> RemoteError {
    let address = endpoint
        .split_once('/')
        .map_or(endpoint, |(_, address)| address);
    let listening = std::net::ToSocketAddrs::to_socket_addrs(address)
        .ok()
        .and_then(|mut addresses| addresses.next())
        .is_some_and(|socket| {
            std::net::TcpStream::connect_timeout(&socket, Duration::from_secs(1)).is_ok()
        });
    match identity_prefix {
        Some(prefix) if listening && endpoint.starts_with("tls/") => {
            let door = identity(prefix, endpoint);
            RemoteError::Refused {
                endpoint: endpoint.to_owned(),
                certificate: door.certificate.display().to_string(),
                ca: door.ca.display().to_string(),
            }
        }
        _ => RemoteError::Unreachable {
            endpoint: endpoint.to_owned(),
            seconds: within.as_secs_f64(),
        },
    }
}
