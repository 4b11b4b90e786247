//! The bridge: its doors, the crossings its config names, and the loop that polls them.
//! On the local side it is one more subscriber and client of rallyd's services, so it
//! never slows rallyd down: a slow network loses the oldest samples of the bridge's own
//! subscriber buffers (iceoryx2's safe overflow), never a tick.

use std::collections::VecDeque;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rally_ipc::messages::{BRIDGE_PEERS, BridgeStatus, Telemetry};
use rally_ipc::{IpcError, Node, PubSub, Publisher, RequestResponse, Subscriber, services};
use zenoh::{Session, Wait};

use crate::answer::Retag;
use crate::answer::{Answer, Running};
use crate::config::{BridgeConfig, Command, Topic};
use crate::crossing::{Accept, Context, Crossing, Export, Forward, Import, Message, Refuse};
use crate::doors::{self, DoorError};
use crate::log::Counts;
use crate::versions::Versions;

/// How often the bridge publishes its status.
const STATUS_PERIOD: Duration = Duration::from_millis(500);

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Door(#[from] DoorError),
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error("declaring {key} on the network: {reason}")]
    Declare { key: String, reason: String },
}

pub struct Bridge {
    config: BridgeConfig,
    node: Node,
    open: Session,
    authenticated: Option<Session>,
    crossings: Vec<Box<dyn Crossing>>,
    telemetry: Subscriber<Telemetry>,
    status: Publisher<BridgeStatus>,
    status_out: Vec<zenoh::pubsub::Publisher<'static>>,
    running: Running,
    counts: Counts,
    versions: Versions,
    next_status: Instant,
}

impl Bridge {
    /// Opens the doors and every crossing of `config` in `node`'s domain.
    pub fn open(config: BridgeConfig, node: Node) -> Result<Self, BridgeError> {
        let open = doors::open_door(&config.open, &config.stack)?;
        let authenticated = match &config.authenticated {
            Some(door) => Some(doors::authenticated_door(door)?),
            None => None,
        };
        let many = config.remote == "*";
        let mut bridge = Self {
            telemetry: services::TELEMETRY.subscriber(&node)?,
            status: services::BRIDGE_STATUS.publisher(&node)?,
            status_out: Vec::new(),
            config,
            node,
            open,
            authenticated,
            crossings: Vec::new(),
            running: Running::default(),
            counts: Counts::new(),
            versions: Versions::new(many),
            next_status: Instant::now(),
        };
        bridge.status_out = bridge.publishers(services::BRIDGE_STATUS.name)?;
        for topic in bridge.config.export.clone() {
            let crossing = match topic {
                Topic::Telemetry => bridge.export(&services::TELEMETRY)?,
                Topic::Episodes => bridge.export(&services::EPISODES)?,
                Topic::Observations => bridge.export(&services::OBSERVATIONS)?,
            };
            bridge.crossings.push(crossing);
        }
        for topic in bridge.config.import.clone() {
            let crossing = match topic {
                Topic::Telemetry => bridge.import(&services::TELEMETRY, "telemetry")?,
                Topic::Episodes => bridge.import(&services::EPISODES, "episode report")?,
                Topic::Observations => bridge.import(&services::OBSERVATIONS, "observation")?,
            };
            bridge.crossings.push(crossing);
        }
        for command in [Command::Policy, Command::Target] {
            let forwarded = bridge.config.forward.contains(&command);
            match (command, forwarded) {
                (Command::Policy, true) => bridge.forward(&services::POLICY, "policy push")?,
                (Command::Target, true) => bridge.forward(&services::TARGET, "target change")?,
                (Command::Policy, false) => {
                    bridge.guard(command, &services::POLICY, "policy push")?
                }
                (Command::Target, false) => {
                    bridge.guard(command, &services::TARGET, "target change")?
                }
            }
        }
        Ok(bridge)
    }

    /// The doors, the authenticated one first.
    fn sessions(&self) -> impl Iterator<Item = (&'static str, &Session)> {
        let authenticated = self.authenticated.as_ref().map(|s| ("authenticated", s));
        authenticated.into_iter().chain([("open", &self.open)])
    }

    /// The door this side talks to another stack through: the authenticated one (the
    /// config takes `import` and `forward` only with one).
    fn outward(&self) -> &Session {
        self.authenticated.as_ref().unwrap_or(&self.open)
    }

    fn declare_error(key: &str) -> impl Fn(zenoh::Error) -> BridgeError + '_ {
        move |e| BridgeError::Declare {
            key: key.to_owned(),
            reason: e.to_string(),
        }
    }

    /// A publisher of this stack's `service` at every door.
    fn publishers(
        &self,
        service: &str,
    ) -> Result<Vec<zenoh::pubsub::Publisher<'static>>, BridgeError> {
        let key = doors::key(&self.config.stack, service);
        self.sessions()
            .map(|(_, session)| {
                let publisher = session.declare_publisher(key.clone()).wait();
                publisher.map_err(Self::declare_error(&key))
            })
            .collect()
    }

    fn export<T: Message>(&self, service: &PubSub<T>) -> Result<Box<dyn Crossing>, BridgeError> {
        Ok(Box::new(Export {
            subscriber: service.subscriber(&self.node)?,
            publishers: self.publishers(service.name)?,
        }))
    }

    fn import<T: Message + Retag>(
        &self,
        service: &PubSub<T>,
        what: &'static str,
    ) -> Result<Box<dyn Crossing>, BridgeError> {
        let key = doors::key(&self.config.remote, service.name);
        let subscriber = self.outward().declare_subscriber(key.clone()).wait();
        Ok(Box::new(Import {
            subscriber: subscriber.map_err(Self::declare_error(&key))?,
            publisher: service.publisher(&self.node)?,
            what,
        }))
    }

    fn forward<Req: Message, Res: Message + Answer>(
        &mut self,
        service: &RequestResponse<Req, Res>,
        what: &'static str,
    ) -> Result<(), BridgeError> {
        let crossing = Forward {
            server: service.server(&self.node)?,
            session: self.outward().clone(),
            key: doors::key(&self.config.remote, service.name),
            timeout: Duration::from_secs_f64(self.config.timeout),
            what,
            pending: Vec::new(),
        };
        self.crossings.push(Box::new(crossing));
        Ok(())
    }

    /// A command of this stack at each door: refused at the open one; at the
    /// authenticated one taken to rallyd if the config accepts it, else refused.
    fn guard<Req: Message, Res: Message + Answer>(
        &mut self,
        command: Command,
        service: &RequestResponse<Req, Res>,
        what: &'static str,
    ) -> Result<(), BridgeError> {
        let key = doors::key(&self.config.stack, service.name);
        let accepted = self.config.accept.contains(&command);
        let mut crossings: Vec<Box<dyn Crossing>> = Vec::new();
        for (door, session) in self.sessions() {
            let queryable = session
                .declare_queryable(key.clone())
                .wait()
                .map_err(Self::declare_error(&key))?;
            if door == "authenticated" && accepted {
                crossings.push(Box::new(Accept {
                    queryable,
                    key: key.clone(),
                    client: service.client(&self.node)?,
                    timeout: Duration::from_secs_f64(self.config.timeout),
                    what,
                    waiting: VecDeque::new(),
                    pending: Vec::new(),
                }));
            } else {
                let reason = if door == "open" {
                    "commands are taken only from peers that authenticate, at the bridge's TLS door"
                } else {
                    "this bridge does not accept it: its config's accept does not name it"
                };
                crossings.push(Box::new(Refuse::<Res> {
                    queryable,
                    key: key.clone(),
                    door,
                    what,
                    reason,
                    answer: PhantomData,
                }));
            }
        }
        self.crossings.extend(crossings);
        Ok(())
    }

    /// Polls every crossing once; true when something moved.
    pub fn step(&mut self) -> bool {
        let now = Instant::now();
        while let Ok(Some(telemetry)) = self.telemetry.receive() {
            self.running = Running::from_telemetry(&telemetry);
        }
        let mut moved = false;
        let mut cx = Context {
            now,
            running: &self.running,
            counts: &mut self.counts,
            versions: &mut self.versions,
        };
        for crossing in &mut self.crossings {
            moved |= crossing.pump(&mut cx);
        }
        if now >= self.next_status {
            self.next_status = now + STATUS_PERIOD;
            self.publish_status();
        }
        moved
    }

    /// Steps until `stop` is set, sleeping `poll` whenever nothing moved.
    pub fn run(&mut self, stop: &AtomicBool) {
        let idle = Duration::from_secs_f64(self.config.poll);
        while !stop.load(Ordering::Relaxed) {
            if !self.step() {
                std::thread::sleep(idle);
            }
        }
    }

    /// The counts so far, and the peers at each door now.
    pub fn status(&self) -> BridgeStatus {
        let mut status = self.counts.status;
        status.refused_handshakes = crate::handshakes::refused();
        status.open_peers = 0;
        status.authenticated_peers = 0;
        let mut named = 0;
        for (door, session) in self.sessions() {
            for id in session.info().peers_zid().wait() {
                if door == "open" {
                    status.open_peers += 1;
                } else {
                    status.authenticated_peers += 1;
                }
                if named < BRIDGE_PEERS {
                    let text = id.to_string();
                    let bytes = text.as_bytes();
                    let n = bytes.len().min(32);
                    status.peers[named] = [0; 32];
                    status.peers[named][..n].copy_from_slice(&bytes[..n]);
                    named += 1;
                }
            }
        }
        status
    }

    /// In this domain, and at every door (`rally status --remote` shows it).
    fn publish_status(&mut self) {
        self.counts.status.sequence += 1;
        let status = self.status();
        if self.status.send_copy(status).is_err() {
            self.counts.ipc_errors += 1;
        }
        let bytes = crate::codec::encode(&status);
        for publisher in &self.status_out {
            if publisher.put(bytes.clone()).wait().is_err() {
                self.counts.network_errors += 1;
            }
        }
    }

    /// Failed iceoryx2 sends and receives, and failed Zenoh puts and queries, so far.
    pub fn errors(&self) -> (u64, u64) {
        (self.counts.ipc_errors, self.counts.network_errors)
    }

    /// The endpoints each door listens at, for the log.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        parts.push(format!("open door at {:?}", self.config.open.listen));
        if let Some(door) = &self.config.authenticated {
            parts.push(format!("authenticated door at {:?}", door.listen));
        }
        parts.push(format!(
            "stack {:?}: export {:?}, accept {:?}, import {:?} and forward {:?} of {:?}",
            self.config.stack,
            self.config.export,
            self.config.accept,
            self.config.import,
            self.config.forward,
            self.config.remote
        ));
        parts.join("; ")
    }
}
