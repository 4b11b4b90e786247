//! Service descriptors: everything about a service stated once, and the ports made from
//! it. Every rally process opens its services through these, so the settings can never
//! differ between the creator and the others. iceoryx2 opens a service whose settings
//! are at least what the opener asks for, so a process that created one first with more
//! room (two publishers of joint commands where the contract has one) would go
//! unnoticed; every open therefore checks the service as it exists against the contract
//! and refuses it, naming the processes on it.

use core::fmt::Debug;
use core::marker::PhantomData;

use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::PortFactory;

use crate::node::{IpcError, Node};

/// A publisher of `T` (iceoryx2's, over shared memory between processes).
pub type Publisher<T> = iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>;
/// A subscriber to `T`.
pub type Subscriber<T> = iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>;
/// A server that answers `Req` with `Res`.
pub type Server<Req, Res> = iceoryx2::port::server::Server<ipc::Service, Req, (), Res, ()>;
/// A client that sends `Req` and receives `Res`.
pub type Client<Req, Res> = iceoryx2::port::client::Client<ipc::Service, Req, (), Res, ()>;

type PubSubFactory<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
type RequestResponseFactory<Req, Res> =
    iceoryx2::service::port_factory::request_response::PortFactory<ipc::Service, Req, (), Res, ()>;

/// A publish-subscribe service of `T`. Safe overflow is always on: a slow subscriber
/// loses its oldest samples and never blocks a publisher (rallyd's loop publishes).
#[derive(Debug)]
pub struct PubSub<T> {
    /// The service's name (`rally/...`).
    pub name: &'static str,
    /// Samples a subscriber that joins late receives at once.
    pub history: usize,
    /// Samples a subscriber holds before its oldest is overwritten.
    pub buffer: usize,
    /// The most publishers the service takes.
    pub publishers: usize,
    /// The most subscribers the service takes.
    pub subscribers: usize,
    payload: PhantomData<fn() -> T>,
}

impl<T> PubSub<T> {
    /// The descriptor of service `name` with these settings.
    pub const fn new(
        name: &'static str,
        history: usize,
        buffer: usize,
        publishers: usize,
        subscribers: usize,
    ) -> Self {
        Self {
            name,
            history,
            buffer,
            publishers,
            subscribers,
            payload: PhantomData,
        }
    }
}

impl<T: Debug + ZeroCopySend + 'static> PubSub<T> {
    /// Opens the service, creating it with these settings if it does not exist yet.
    pub fn open(&self, node: &Node) -> Result<PubSubFactory<T>, IpcError> {
        let name: ServiceName = self
            .name
            .try_into()
            .map_err(|e| IpcError::new(format!("the service name {:?}", self.name), e))?;
        let factory = node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(self.publishers)
            .max_subscribers(self.subscribers)
            .history_size(self.history)
            .subscriber_max_buffer_size(self.buffer)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| IpcError::new(format!("opening {}", self.name), e))?;
        let found = factory.static_config();
        let settings = [
            ("publishers", found.max_publishers(), self.publishers),
            ("subscribers", found.max_subscribers(), self.subscribers),
            ("history", found.history_size(), self.history),
            ("buffer", found.subscriber_max_buffer_size(), self.buffer),
            ("safe overflow", usize::from(found.has_safe_overflow()), 1),
        ];
        refuse_foreign_settings(self.name, &settings, &factory)?;
        Ok(factory)
    }

    /// A publisher, connected to the subscribers there are.
    pub fn publisher(&self, node: &Node) -> Result<Publisher<T>, IpcError> {
        let publisher = self
            .open(node)?
            .publisher_builder()
            .create()
            .map_err(|e| IpcError::new(format!("publishing on {}", self.name), e))?;
        let _ = publisher.update_connections();
        Ok(publisher)
    }

    /// A subscriber, connected to the publishers there are (and so given their history).
    pub fn subscriber(&self, node: &Node) -> Result<Subscriber<T>, IpcError> {
        let subscriber = self
            .open(node)?
            .subscriber_builder()
            .create()
            .map_err(|e| IpcError::new(format!("subscribing to {}", self.name), e))?;
        let _ = subscriber.update_connections();
        Ok(subscriber)
    }
}

/// A request-response service: requests `Req`, answers `Res`.
#[derive(Debug)]
pub struct RequestResponse<Req, Res> {
    /// The service's name (`rally/...`).
    pub name: &'static str,
    /// The most servers the service takes.
    pub servers: usize,
    /// The most clients the service takes.
    pub clients: usize,
    payload: PhantomData<fn() -> (Req, Res)>,
}

impl<Req, Res> RequestResponse<Req, Res> {
    /// The descriptor of service `name` with these settings.
    pub const fn new(name: &'static str, servers: usize, clients: usize) -> Self {
        Self {
            name,
            servers,
            clients,
            payload: PhantomData,
        }
    }
}

impl<Req, Res> RequestResponse<Req, Res>
where
    Req: Debug + ZeroCopySend + 'static,
    Res: Debug + ZeroCopySend + 'static,
{
    /// Opens the service, creating it with these settings if it does not exist yet.
    pub fn open(&self, node: &Node) -> Result<RequestResponseFactory<Req, Res>, IpcError> {
        let name: ServiceName = self
            .name
            .try_into()
            .map_err(|e| IpcError::new(format!("the service name {:?}", self.name), e))?;
        let factory = node
            .service_builder(&name)
            .request_response::<Req, Res>()
            .max_servers(self.servers)
            .max_clients(self.clients)
            .open_or_create()
            .map_err(|e| IpcError::new(format!("opening {}", self.name), e))?;
        let found = factory.static_config();
        let settings = [
            ("servers", found.max_servers(), self.servers),
            ("clients", found.max_clients(), self.clients),
        ];
        refuse_foreign_settings(self.name, &settings, &factory)?;
        Ok(factory)
    }

    /// A server of the service, which is opened or created with the contract's settings
    /// (and refused if another process made it with other ones).
    pub fn server(&self, node: &Node) -> Result<Server<Req, Res>, IpcError> {
        self.open(node)?
            .server_builder()
            .create()
            .map_err(|e| IpcError::new(format!("serving {}", self.name), e))
    }

    /// A client of the service.
    pub fn client(&self, node: &Node) -> Result<Client<Req, Res>, IpcError> {
        self.open(node)?
            .client_builder()
            .create()
            .map_err(|e| IpcError::new(format!("a client of {}", self.name), e))
    }
}

/// A service whose settings are not the contract's: another process created it first.
#[derive(Debug, thiserror::Error)]
#[error(
    "it exists with settings the contract does not give it ({wrong}): another process \
     created it first ({who}); stop it, or use a domain of your own (RALLY_IOX2_PREFIX)"
)]
pub(crate) struct ForeignService {
    /// The settings that differ, as found against the contract's.
    pub wrong: String,
    /// The processes on the service, by node name and pid.
    pub who: String,
}

/// Refuses `service` (named `name`) unless every (setting, found, contract) agrees.
fn refuse_foreign_settings<F: PortFactory>(
    name: &str,
    settings: &[(&str, usize, usize)],
    service: &F,
) -> Result<(), IpcError> {
    let wrong: Vec<String> = settings
        .iter()
        .filter(|(_, found, contract)| found != contract)
        .map(|(setting, found, contract)| format!("{setting} {found}, not {contract}"))
        .collect();
    if wrong.is_empty() {
        return Ok(());
    }
    let mut who = Vec::new();
    let _ = service.nodes(|state| {
        if let iceoryx2::node::NodeState::Alive(node) = state {
            use iceoryx2::node::NodeView;
            match node.details() {
                Some(details) => who.push(format!(
                    "{} pid {}",
                    details.name().as_str(),
                    details.process_id().value()
                )),
                None => who.push(format!("a node of another user ({:?})", node.id())),
            }
        }
        CallbackProgression::Continue
    });
    let who = if who.is_empty() {
        "no process of it is alive now".to_owned()
    } else {
        who.join(", ")
    };
    Err(IpcError::new(
        format!("opening {name}"),
        ForeignService {
            wrong: wrong.join(", "),
            who,
        },
    ))
}
